"""benchmarks/hidden_reward_gathering.py: the gather phase of one scripted episode, read against
hand-counted positions and against the env's own rewards."""

import json
from types import SimpleNamespace

import hidden_reward_gathering as gathering  # benchmarks/ is on pytest's pythonpath (pyproject.toml)
import numpy as np
import pytest

from a3c2.tools import results
from envs.poc.hidden_reward import HiddenRewardCore

UP, DOWN, LEFT, STAY = 0, 1, 3, 4
# Cell (2, 2). Agent 0 steps onto it at t = 0; agents 1 and 2 are 2 cells away, hear of it at t = 2;
# agent 1 walks straight in (on at gather step 3 = 1 + 2), agent 2 waits a step (on at 4).
ACTIONS = [[UP, STAY, STAY], [STAY, STAY, STAY], [STAY, LEFT, DOWN], [STAY, LEFT, STAY], [STAY, STAY, DOWN]]


def play_episode(extra_steps: int) -> tuple[gathering.GatherLog, float]:
    core = HiddenRewardCore(num_envs=1, num_agents=3, size=5)
    core.reset_copies(np.array([0]), [0])
    core.goal[0] = (2, 2)
    core.pos[0] = [(2, 1), (4, 2), (2, 4)]
    log, paid = gathering.GatherLog(core), 0.0
    for t in range(9 + extra_steps):  # the phase ends at step 8; the core does not reset itself
        actions = np.array([ACTIONS[t] if t < len(ACTIONS) else [STAY] * 3])
        log.observe(actions)
        step = core.step(actions)
        paid += float(step.rewards.sum()) if t < 9 else 0.0
    return log, paid


def test_one_episode_counts_the_agents_on_the_cell_and_how_late_they_come():
    log, paid = play_episode(extra_steps=3)
    assert len(log.episodes) == 1  # steps after the end add no second record
    episode = log.episodes[0]
    assert episode["found"] and episode["apart"] == 4 and episode["away"] == episode["heard"] == [0, 2, 2]
    assert episode["on_cell"] == [1, 1, 1, 2, 3, 3, 3, 3, 3]
    assert episode["arrive"] == [0, 3, 4]
    assert episode["return"] == 1 + 1 + 1 + 4 + 5 * 9 == paid  # n agents on the cell earn n x n
    row = gathering.summarize(log.episodes, agents=3, phase=log.phase)
    assert row["late_mean"] == pytest.approx(0.5) and row["on_time"] == pytest.approx(0.5)
    assert row["everyone_on_cell"] == 1.0 and row["first_step_everyone_on"] == 4.0
    assert row["on_cell_by_step"] == [1.0, 1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 3.0, 3.0]


def test_an_agent_that_never_comes_counts_as_one_step_after_the_phase():
    hit = [{"heard": [0, 2], "arrive": [0, -1]}]
    assert gathering.late_steps(hit, phase=9).tolist() == [9 - 1 - 2]


def test_the_record_renders_as_a_results_table():
    log, _ = play_episode(extra_steps=0)
    table = {"scripted team": gathering.summarize(log.episodes, agents=3, phase=log.phase)}
    args = SimpleNamespace(runs=[], episodes=1, machine="epyc-2c", group=None, label="preset (CC = 20)")
    rec = gathering.results_record(table, args, "python benchmarks/hidden_reward_gathering.py --episodes 1")
    assert all(key in rec["groups"]["scripted"] for key in results.REQUIRED)
    rendered = results.runs_table(rec, {"machines": {"machines": []}})
    assert "| scripted team | – | – | – | – | 52.00 | 1.000 | 4.00 | 0.50 | 0.500 | 2.00 | 3.00 | 1.000 |" in rendered


def test_a_named_group_joins_the_existing_record_and_leaves_its_other_groups(tmp_path):
    log, _ = play_episode(extra_steps=0)
    table = {"scripted team": gathering.summarize(log.episodes, agents=3, phase=log.phase)}
    path = tmp_path / "gathering.json"
    args = SimpleNamespace(runs=[], episodes=1, machine="epyc-2c", group=None, label="preset (CC = 20)", record=path)
    path.write_text(json.dumps(gathering.results_record(table, args, "first")))
    args.group, args.label, args.episodes = "gru", "GRU actor", 2
    rec = gathering.results_record(table, args, "second")
    assert list(rec["groups"]) == ["scripted", "learned", "gru"]
    assert rec["groups"]["learned"]["command"] == "first" and rec["groups"]["scripted"]["command"] == "first"
    assert rec["groups"]["gru"]["command"] == "second" and rec["groups"]["gru"]["label"] == "GRU actor"


def test_the_training_return_at_a_milestone_is_the_mean_of_the_million_steps_before_it(tmp_path):
    rows = [{"env_steps": 4_900_000, "return_mean": 99.0}, {"env_steps": 5_200_000, "return_mean": 10.0},
            {"env_steps": 6_000_000, "return_mean": 20.0}, {"env_steps": 6_000_001, "return_mean": 99.0}]
    (tmp_path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    assert gathering.training_return_at(tmp_path, 6_000_000) == 15.0
    assert gathering.training_return_at(tmp_path, 20_000_000) is None
