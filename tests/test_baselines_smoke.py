"""benchmarks/baselines.py: BenchMARL's MAPPO on hidden-reward for 400 env steps writes a run that
``a3c2 plot`` reads. Skipped where the "baselines" extra (benchmarl) is not installed."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("benchmarl")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from baselines.runner import BaselineRun, run_baseline  # noqa: E402  (benchmarks/ is no package)

from a3c2.learning_curves import load_run  # noqa: E402


def test_mappo_on_hidden_reward_writes_a3c2_metrics(tmp_path):
    out = tmp_path / "mappo"
    run = BaselineRun("mappo", "hidden-reward", max_steps=400, seed=1, out=out, log_interval=0.0,
                      overrides={"experiment.on_policy_collected_frames_per_batch": 100,
                                 "experiment.on_policy_n_minibatch_iters": 2})
    run_baseline(run)

    config = json.loads((out / "config.json").read_text())
    assert config["env"] == {"name": "hidden-reward", "kwargs": {}}
    assert config["train"]["seed"] == 1 and config["benchmarl"]["algorithm"] == "mappo"
    assert {"benchmarl", "torchrl", "tensordict", "torch"} <= set(config["versions"])
    assert config["benchmarl"]["experiment_config"]["on_policy_collected_frames_per_batch"] == 100

    lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == 4  # one line per batch of 100 frames (log_interval 0)
    for line in lines:
        assert {"env_steps", "time", "agent_steps", "episodes", "env_steps_per_s"} <= set(line)
    assert [line["env_steps"] for line in lines] == [100, 200, 300, 400]
    assert all(b["time"] >= a["time"] for a, b in zip(lines, lines[1:]))
    with_returns = [line for line in lines if "return_mean" in line]
    assert with_returns, "no episode ended in 400 steps of hidden-reward"
    for line in with_returns:
        assert math.isfinite(line["return_mean"]) and math.isfinite(line["return_std"])
        assert line["agent_steps"] == 4 * line["env_steps"]  # hidden-reward: a fixed team of 4
        assert "env/found" in line  # the env's own episode metrics, named as a3c2 names them

    xs, ys = load_run(out).series("env_steps", "return_mean")  # what `a3c2 plot` reads
    assert len(xs) == len(with_returns)
