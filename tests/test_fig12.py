"""benchmarks/fig12.py: the commands it runs and the training return it reads off metrics lines."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fig12  # noqa: E402  (benchmarks/ is no package)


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
    assert cmd[1:4] == [str(fig12.BASELINES_SCRIPT), "qmix", "--env"]
    assert "--env-arg=num_agents=3" in cmd and "--set=experiment.gamma=0.95" in cmd
    assert cmd[cmd.index("--max-steps") + 1] == "100000" and cmd[cmd.index("--seed") + 1] == "2"
    listener = fig12.Run("mpe-speaker-listener", "maddpg", 1, 60_000, tmp_path).command()
    assert "--env-arg=builtin_comm=true" in listener  # the speaker's own words, as the paper's MADDPG had


def test_a3c2_and_a3c_differ_only_by_the_channel(tmp_path):
    a3c2 = fig12.Run("traffic", "a3c2", 1, 20_000, tmp_path).command()
    a3c = fig12.Run("traffic", "a3c", 1, 20_000, tmp_path).command()
    assert a3c2[a3c2.index("train") + 1:][:2] == ["--preset", "traffic"]
    assert [x for x in a3c if x not in a3c2] == ["--comm-channels", "0", str(tmp_path / "traffic-a3c-s1")]
    assert all(flag in a3c2 for flag in fig12.A3C2_SMALL_BUDGET)


def test_each_suite_gets_its_own_baselines():
    assert fig12.algorithms_for("navigation", None) == ["qmix", "vdn", "mappo", "ippo", "a3c2", "a3c"]
    assert fig12.algorithms_for("mpe-spread", None) == ["maddpg", "iddpg", "a3c2", "a3c"]
    assert fig12.algorithms_for("mpe-spread", ["mappo", "a3c"]) == ["a3c"]
