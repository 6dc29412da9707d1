"""benchmarks/fig12.py: the commands it runs and the training return it reads off metrics lines."""

from __future__ import annotations

import json
from pathlib import Path

import fig12  # benchmarks/ (pyproject: pytest pythonpath)
import pytest


def write_metrics(run_dir: Path, rows) -> None:
    """metrics.jsonl from (env_steps, episodes in the window, return or None, found or None)."""
    run_dir.mkdir(parents=True)
    lines = []
    for steps, episodes, ret, found in rows:
        line = {"time": steps / 100, "env_steps": steps, "episodes_in_interval": episodes}
        if ret is not None:
            line |= {"return_mean": ret, "env/found": found}
        lines.append(json.dumps(line))
    (run_dir / "metrics.jsonl").write_text("\n".join(lines) + "\n")


def test_final_window_weights_the_last_tenth_of_the_budget_by_episodes(tmp_path):
    write_metrics(tmp_path / "r", [(50_000, 10, 1.0, 0.1), (89_000, 10, 5.0, 0.5),
                                   (90_000, 1, 10.0, 1.0), (95_000, 0, None, None), (100_000, 3, 2.0, 0.0)])
    final = fig12.final_window(tmp_path / "r", 100_000, "env/found")
    assert final["return"] == pytest.approx((1 * 10.0 + 3 * 2.0) / 4)
    assert final["metric"] == pytest.approx(0.25)
    assert final["episodes"] == 4 and final["env_steps"] == 100_000


def test_final_window_of_a_run_short_of_its_budget_is_its_last_line(tmp_path):
    write_metrics(tmp_path / "r", [(10_000, 5, 1.0, 0.2), (20_000, 4, 3.0, 0.4)])
    final = fig12.final_window(tmp_path / "r", 100_000, None)
    assert final == {"return": 3.0, "metric": None, "episodes": 4, "env_steps": 20_000}


def test_a_baseline_gets_the_presets_env_arguments_and_discount(tmp_path):
    cmd = fig12.Run("pursuit", "qmix", 2, 100_000, tmp_path).command()
    assert cmd[1:6] == [str(fig12.BASELINES_SCRIPT), "qmix", "--model", "mlp", "--env"]
    assert "--env-arg=num_agents=3" in cmd and "--set=experiment.gamma=0.95" in cmd
    assert cmd[cmd.index("--max-steps") + 1] == "100000" and cmd[cmd.index("--seed") + 1] == "2"
    listener = fig12.Run("mpe-speaker-listener", "maddpg", 1, 60_000, tmp_path).command()
    assert "--env-arg=builtin_comm=true" in listener  # the speaker's own words, as the paper's MADDPG had
    reference = fig12.Run("mpe-reference", "maddpg", 1, 60_000, tmp_path).command()
    assert "--env-arg=builtin_comm=true" in reference  # MPE's own words: each goal is known only to the other
    a3c2 = fig12.Run("mpe-reference", "a3c2", 1, 60_000, tmp_path).command()
    assert not any("builtin_comm" in x for x in a3c2)  # A3C2 talks through its own channel


@pytest.mark.parametrize("small", [True, False])
def test_a3c2_and_a3c_differ_only_by_the_channel(tmp_path, small):
    a3c2 = fig12.Run("traffic", "a3c2", 1, 20_000, tmp_path, small=small).command()
    a3c = fig12.Run("traffic", "a3c", 1, 20_000, tmp_path, small=small).command()
    assert a3c2[a3c2.index("train") + 1:][:2] == ["--preset", "traffic"]
    assert [x for x in a3c if x not in a3c2] == ["--comm-channels", "0", str(tmp_path / "traffic-a3c-s1")]
    # the small budgets' short rollouts; at the preset budgets the preset as it is
    assert all(flag in a3c2 for flag in fig12.A3C2_SMALL_BUDGET) == small


def test_preset_budgets_are_the_presets_or_five_million_env_steps():
    assert fig12.budget_of("traffic", "preset", None) == 5_000_000  # its preset trains 2M
    assert fig12.budget_of("hidden-reward", "preset", None) == 24_000_000
    assert fig12.budget_of("hidden-reward", "small", None) == 100_000
    assert fig12.budget_of("pursuit", "preset", 1234) == 1234


def test_a_recurrent_baseline_runs_benchmarl_with_the_gru_and_a_time_limit(tmp_path):
    cmd = fig12.Run("navigation", "mappo-gru", 1, 10_000_000, tmp_path, max_time=600).command()
    assert cmd[2:5] == ["mappo", "--model", "gru"]
    assert cmd[cmd.index("--max-time") + 1] == "600"
    assert fig12.label("mappo-gru") == "MAPPO (GRU)" and fig12.label("qmix") == "QMIX"
    assert fig12.Run("navigation", "mappo", 1, 100, tmp_path).command()[2:5] == ["mappo", "--model", "mlp"]


def write_timed(run_dir: Path, rows) -> None:
    """metrics.jsonl from (time, env_steps, episodes in the window, return)."""
    run_dir.mkdir(parents=True)
    (run_dir / "metrics.jsonl").write_text("".join(
        json.dumps({"time": t, "env_steps": n, "episodes_in_interval": e, "return_mean": r}) + "\n"
        for t, n, e, r in rows))


def test_checkpoints_read_the_return_at_equal_steps_and_at_equal_wall_time(tmp_path):
    # budget 1000 env steps; A3C2 took 100 s
    write_timed(tmp_path / "r", [(5, 100, 2, 1.0), (10, 200, 0, None), (45, 500, 1, 4.0), (50, 500, 3, 6.0),
                                 (95, 950, 1, 9.0), (100, 1000, 1, 7.0), (200, 1000, 2, 8.0)])
    points = fig12.checkpoints({"run": str(tmp_path / "r"), "budget": 1000}, a3c2_wall=100.0)
    assert points["steps"] == [1.0, pytest.approx((4.0 + 3 * 6.0) / 4), pytest.approx((9.0 + 7.0 + 2 * 8.0) / 4)]
    assert points["time"] == [1.0, pytest.approx((4.0 + 3 * 6.0) / 4), 8.0]
    assert fig12.checkpoints({"run": str(tmp_path / "r"), "budget": 1000}, None)["time"] == [None, None, None]


def test_the_lead_is_the_difference_of_seed_means_in_standard_errors():
    ours = fig12.stats([3.0, 5.0])  # mean 4, se 1
    theirs = fig12.stats([1.0, 1.0, 1.0, 1.0])  # mean 1, se 0
    assert fig12.lead(ours, theirs) == pytest.approx(3.0)
    assert fig12.lead(fig12.stats([4.0]), theirs) is None  # one seed has no standard error


def test_each_suite_gets_its_own_baselines():
    assert fig12.algorithms_for("navigation", None) == ["qmix", "vdn", "mappo", "ippo", "qmix-gru", "vdn-gru",
                                                        "mappo-gru", "ippo-gru", "a3c2", "a3c"]
    assert fig12.algorithms_for("mpe-spread", None) == ["maddpg", "iddpg", "a3c2", "a3c"]
    assert fig12.algorithms_for("mpe-spread", ["mappo", "a3c"]) == ["a3c"]


def test_a_run_trained_by_hand_has_the_config_of_the_sweeps_run_with_its_seed(tmp_path):
    from adopt_run import config_of_command, differences

    by_hand = config_of_command(["a3c2", "train", "--preset", "hidden-reward", "--seed", "1", "--out", "x"])
    sweep = {seed: fig12.Run("hidden-reward", "a3c2", seed, 24_000_000, tmp_path) for seed in (1, 2)}
    assert differences(config_of_command(sweep[1].command()), by_hand) == []
    assert differences(config_of_command(sweep[2].command()), by_hand) == ["train.seed"]
    silent = fig12.Run("hidden-reward", "a3c", 1, 24_000_000, tmp_path).command()
    assert differences(config_of_command(silent), by_hand) == ["model.comm_channels"]


def test_adopting_a_run_copies_it_and_takes_its_own_training_time(tmp_path, monkeypatch):
    from adopt_run import config_of_command

    source = tmp_path / "by-hand"
    write_metrics(source, [(12_000_000, 10, 50.0, 0.9), (24_000_000, 10, 80.0, 0.95)])
    (source / "checkpoint").mkdir()
    (source / "checkpoint" / "meta.json").write_text("{}")
    cfg = config_of_command(["a3c2", "train", "--preset", "hidden-reward", "--seed", "2", "--out", "x"])
    (source / "config.json").write_text(json.dumps(cfg))
    monkeypatch.setattr(fig12, "run_command", lambda cmd, log: json.dumps({"return_mean": 88.0, "cmd": cmd}))
    runs = [fig12.Run("hidden-reward", a, s, 24_000_000, tmp_path / "sweep") for s in (1, 2) for a in ("a3c2", "a3c")]
    result = fig12.adopt(source, runs, 300, tmp_path / "logs")
    target = tmp_path / "sweep" / "hidden-reward-a3c2-s2"
    assert result["seed"] == 2 and result["algorithm"] == "a3c2" and result["wall_s"] == 240_000.0
    assert result["final"]["return"] == 80.0 and result["greedy"]["return_mean"] == 88.0
    assert result["greedy"]["cmd"][-5:] == ["eval", str(target), "--episodes", "300", "--json"]
    assert json.loads((target / "result.json").read_text())["adopted_from"] == str(source)
    assert (target / "checkpoint" / "meta.json").is_file() and (target / "config.json").is_file()
    with pytest.raises(SystemExit) as stop:  # its one run is taken now
        fig12.adopt(source, runs, 300, tmp_path / "logs")
    assert stop.value.code == 2


def test_adopt_run_says_whether_a_run_has_a_commands_config(tmp_path, capsys):
    import adopt_run

    run = tmp_path / "run"
    run.mkdir()
    cfg = adopt_run.config_of_command(["a3c2", "train", "--preset", "navigation", "--seed", "3", "--out", "x"])
    (run / "config.json").write_text(json.dumps(cfg))
    assert adopt_run.main([str(run), "--", "a3c2", "train", "--preset", "navigation", "--seed", "3", "--out", "y"]) == 0
    assert adopt_run.main([str(run), "--", "a3c2", "train", "--preset", "navigation", "--seed", "4", "--out", "y"]) == 1
    assert capsys.readouterr().out.splitlines() == ["the same config", "differs in train.seed"]


def test_tag_against_the_learned_prey_gives_every_algorithm_the_same_frozen_prey(tmp_path):
    prey = "docs/runs/mixed-motive/tag-learned-prey/prey1"
    assert (Path(__file__).resolve().parents[1] / prey / "actor.safetensors").is_file()
    maddpg = fig12.Run("mpe-tag-learned-prey", "maddpg", 1, 6_000_000, tmp_path).command()
    assert maddpg[maddpg.index("--env") + 1] == "mpe-tag" and f'--env-arg=prey_policy="{prey}"' in maddpg
    a3c = fig12.Run("mpe-tag-learned-prey", "a3c", 2, 6_000_000, tmp_path).command()
    assert a3c[a3c.index("--preset") + 1] == "mpe-tag" and f'--env-arg=prey_policy="{prey}"' in a3c
    # what `a3c2 train --preset mpe-tag --env-arg prey_policy=PREY` trains, the run of RESULTS' table
    from adopt_run import config_of_command, differences

    by_hand = config_of_command(["a3c2", "train", "--preset", "mpe-tag", "--env-arg", f"prey_policy={prey}",
                                 "--seed", "2", "--comm-channels", "0", "--out", "x"])
    assert differences(config_of_command(a3c), by_hand) == []
    assert fig12.budget_of("mpe-tag-learned-prey", "preset", None) == 6_000_000  # the mpe-tag preset's
    assert fig12.key_metric("mpe-tag-learned-prey") == "env/touches"
    assert fig12.key_metric("navigation") == "env/covered" and fig12.scenario_args("navigation") == {}


def test_the_bounds_of_a_scenario_are_measured_with_its_env_arguments(tmp_path, monkeypatch):
    import reproduce

    calls = []
    monkeypatch.setattr(reproduce, "run_command",
                        lambda cmd, log: calls.append(cmd) or json.dumps({"random": {"return_mean": 3.1}}))
    found = reproduce.bounds("mpe-tag", 10, tmp_path, {"prey_policy": "p/prey1"}, name="mpe-tag-learned-prey")
    assert found == {"random": {"return_mean": 3.1}}
    assert calls[0][calls[0].index("bounds"):] == ["bounds", "--preset", "mpe-tag", '--env-arg=prey_policy="p/prey1"',
                                                  "--episodes", "10", "--json"]
    assert (tmp_path / "mpe-tag-learned-prey-bounds-10.json").is_file()  # cached under the scenario's name
    assert reproduce.bounds("mpe-tag", 10, tmp_path, {"prey_policy": "p/prey1"}, name="mpe-tag-learned-prey") == found
    assert len(calls) == 1


def test_a_baselines_greedy_return_is_its_policy_without_exploration(tmp_path):
    run = fig12.Run("mpe-tag-learned-prey", "maddpg", 1, 100_000, tmp_path, eval_episodes=40)
    cmd = run.command()
    assert cmd[cmd.index("--eval-episodes") + 1] == "40"
    write_metrics(run.run_dir, [(100_000, 10, 20.0, None)])
    (run.run_dir / "eval.json").write_text(json.dumps({"return_mean": 31.0, "policy": "deterministic"}))
    result = fig12.record_result(run, 50.0, False, 40, tmp_path / "log")
    assert result["greedy"] == {"return_mean": 31.0, "policy": "deterministic"}
    assert result["final"]["return"] == 20.0
    (run.run_dir / "eval.json").unlink()  # a run made before the evaluation existed
    assert "greedy" not in fig12.record_result(run, 50.0, False, 40, tmp_path / "log")
