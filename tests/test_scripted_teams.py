"""Scripted teams: they follow their protocol, know nothing a learned team does not, and land
between the random policy and the privileged oracle."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

from a3c2.cli import main
from a3c2.policy_bounds import measure
from envs.hidden_reward import HiddenRewardCore
from envs.mpe_native_spread import SpreadCore
from envs.oracle_poc import DOWN, LEFT, RIGHT, STAY
from envs.scripted_teams import HiddenRewardSearchTeam, SpreadFixedPairingTeam


def hidden_reward_copy(goal, positions) -> HiddenRewardCore:
    core = HiddenRewardCore(num_envs=1, num_agents=len(positions))
    core.reset_copies(np.array([0]), [0])
    core.goal[0], core.pos[0] = goal, positions
    return core


def test_the_sweep_visits_all_25_cells_in_25_steps_from_any_start():
    for start in [(0, 0), (3, 1), (4, 4)]:
        core = hidden_reward_copy((9, 9), [start])  # a goal off the map: nobody ever finds it
        team, seen = HiddenRewardSearchTeam(core), set()
        for _ in range(25):
            seen.add(tuple(core.pos[0, 0]))
            core.step(team(core))
        assert len(seen) == 25 and tuple(core.pos[0, 0]) == start


def test_the_others_follow_the_leader_in_rows_above_it_and_sweep_more_cells():
    core = hidden_reward_copy((9, 9), [(0, 0), (3, 3), (1, 4), (4, 1)])
    team = HiddenRewardSearchTeam(core)
    for _ in range(6):
        core.step(team(core))
    # Agents 1 and 2 reached their rows above the leader; agent 3, off in x when the leader
    # moved on, trails it in the leader's own row (one speed for all).
    leader = core.pos[0, 0]
    assert [tuple(p) for p in core.pos[0]] == [tuple((leader + d) % 5) for d in [(0, 0), (0, 1), (0, 2), (0, 0)]]
    covered, alone = set(), set()
    for _ in range(7):
        covered |= {tuple(p) for p in core.pos[0]}
        alone.add(tuple(core.pos[0, 0]))
        core.step(team(core))
    assert len(alone) == 7 and len(covered) >= 2 * len(alone)


def test_the_finder_stays_and_the_others_walk_to_it_one_step_after_hearing():
    core = hidden_reward_copy((2, 2), [(2, 2), (0, 2), (4, 2), (2, 4)])
    team = HiddenRewardSearchTeam(core)
    first = team(core)  # step 0: nothing was heard yet, so all but the finder sweep
    assert first[0, 0] == STAY and first[0, 1:].tolist() == [RIGHT, RIGHT, RIGHT]
    core.step(first)
    core.pos[0, 1:] = [(0, 2), (4, 2), (2, 4)]  # put them back to read the walk
    second = team(core)
    assert second[0].tolist() == [STAY, RIGHT, LEFT, DOWN]  # each the short way round


def test_actions_depend_on_observations_only_never_on_the_hidden_cell():
    # Two copies whose observations are identical (nobody on the cell) but whose cells differ.
    a = hidden_reward_copy((4, 0), [(0, 0), (1, 1), (2, 2), (3, 3)])
    b = hidden_reward_copy((0, 4), [(0, 0), (1, 1), (2, 2), (3, 3)])
    ta, tb = HiddenRewardSearchTeam(a), HiddenRewardSearchTeam(b)
    for _ in range(3):
        assert np.array_equal(a.observe(), b.observe())
        acts = ta(a)
        assert np.array_equal(acts, tb(b))
        a.step(acts), b.step(acts)


def test_scripted_team_lies_between_random_and_the_oracle_on_hidden_reward():
    rand, scripted, oracle = (measure("hidden-reward", p, 400, seed=5) for p in ("random", "scripted", "oracle"))
    assert rand["return_mean"] + 10 * rand["return_std"] < scripted["return_mean"] < oracle["return_mean"]
    assert scripted["env/found"] > rand["env/found"] and scripted["env/found_at"] < rand["env/found_at"]


def test_bounds_command_lists_the_scripted_team_where_the_env_has_one():
    res = CliRunner().invoke(main, ["bounds", "--preset", "hidden-reward", "--episodes", "16", "--json"])
    assert res.exit_code == 0, res.output
    assert list(json.loads(res.output)) == ["random", "scripted", "oracle"]
    res = CliRunner().invoke(main, ["bounds", "--preset", "navigation", "--episodes", "4", "--json"])
    assert list(json.loads(res.output)) == ["random", "oracle"]


# --- mpe-spread: a fixed pairing ----------------------------------------------------------------
def test_spread_team_takes_landmark_i_for_agent_i_whatever_the_layout():
    core = SpreadCore(num_envs=32, reward="team_sum")
    core.reset_copies(np.arange(32), list(range(32)))
    team = SpreadFixedPairingTeam(core)
    for _ in range(25):
        core.step(team(core))
    agents, landmarks = core.pos[:3], core.pos[3:]
    d = np.sqrt(np.square(agents[:, None] - landmarks[None]).sum(axis=2))  # [agent, landmark, B]
    assert (d.argmin(axis=1) == np.arange(3)[:, None]).mean() > 0.9  # agent i ends at landmark i
    # The same layout seen from a pairing other than the least-travel one: the metric says so.
    optimal = [m["assignment_optimal"] for m in core.episodes_metrics(np.arange(32))]
    assert sum(optimal) < 16


def test_spread_team_reads_its_own_observation_only():
    # Two copies that differ only in another agent's velocity (which no agent observes) act alike.
    core = SpreadCore(num_envs=2, reward="team_sum")
    core.reset_copies(np.arange(2), [3, 3])
    core.vel[1, :, 1] = [0.5, -0.5]
    obs = core.observe()  # [B, agent, features]
    assert np.array_equal(obs[0, 0], obs[1, 0]) and not np.array_equal(obs[0, 1], obs[1, 1])
    acts = SpreadFixedPairingTeam(core)(core)
    assert acts[0, 0] == acts[1, 0]


def test_spread_fixed_pairing_lies_between_random_and_the_oracle():
    kw = {"reward": "team_sum"}
    rand, scripted, oracle = (measure("mpe-spread", p, 160, seed=5, **kw) for p in ("random", "scripted", "oracle"))
    assert oracle["env/min_dist_sum"] < scripted["env/min_dist_sum"] < rand["env/min_dist_sum"]
    assert scripted["env/final_min_dist_sum"] < 0.4 < rand["env/final_min_dist_sum"]
    # A fixed pairing is the least-travel one in about 1 of the 3! layouts; the oracle's mostly is.
    assert scripted["env/assignment_optimal"] < 0.35 < 0.6 < oracle["env/assignment_optimal"]
