"""a3c2/baselines/final_eval.py: a trained baseline's policy without exploration, counted as
``a3c2 eval`` counts episodes. Skipped where the "baselines" extra (benchmarl) is not installed."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("benchmarl")
from a3c2.baselines.final_eval import evaluate_policy  # noqa: E402
from a3c2.baselines.runner import BaselineError, BaselineRun, build_experiment, run_baseline  # noqa: E402

TINY = {"experiment.on_policy_collected_frames_per_batch": 128, "experiment.off_policy_collected_frames_per_batch": 128,
        "experiment.on_policy_n_minibatch_iters": 1, "experiment.off_policy_n_optimizer_steps": 2,
        "experiment.off_policy_train_batch_size": 64}


def trained(algorithm: str, env: str, tmp_path, **kwargs):
    """An Experiment as run_baseline builds it, after one batch of training."""
    run = BaselineRun(algorithm, env, max_steps=128, seed=3, out=tmp_path / algorithm, overrides=TINY, **kwargs)
    experiment = build_experiment(run)
    experiment.run()
    return experiment


@pytest.mark.parametrize("algorithm", ["mappo", "maddpg"])
def test_both_routes_give_the_same_episodes_as_many_from_every_copy(tmp_path, algorithm):
    experiment = trained(algorithm, "hidden-reward", tmp_path)  # episodes of every length: equal shares matter
    batched = evaluate_policy(experiment, episodes=24, seed=7, copies=8)
    again = evaluate_policy(experiment, episodes=24, seed=7, copies=8)
    experiment.task.route = "pettingzoo"  # a SerialEnv of 8 wrapped copies, reset with seeds 7..14 as above
    serial = evaluate_policy(experiment, episodes=24, seed=7, copies=8)
    assert batched["episodes"] == serial["episodes"] == 24 and batched["policy"] == "deterministic"
    # without exploration the policy is a function of its input: MADDPG's Gaussian noise (and the
    # categorical sample of MAPPO) would draw anew in the second evaluation
    assert again == batched
    numbers = lambda r: {k: v for k, v in r.items() if isinstance(v, float)}  # noqa: E731
    assert {k: v for k, v in serial.items() if k not in numbers(serial)} == {
        k: v for k, v in batched.items() if k not in numbers(batched)}
    assert numbers(serial) == pytest.approx(numbers(batched), rel=1e-9)
    assert set(batched) >= {"return_mean", "return_std", "length_mean", "env/found"}
    other = evaluate_policy(experiment, episodes=24, seed=8, copies=8)
    assert other["seed"] == 8 and other != serial


def test_a_run_with_eval_episodes_writes_eval_json(tmp_path):
    out = tmp_path / "maddpg"
    run_baseline(BaselineRun("maddpg", "mpe-tag", max_steps=128, seed=1, out=out, overrides=TINY, eval_episodes=10))
    result = json.loads((out / "eval.json").read_text())
    assert result["episodes"] == 10 and result["policy"] == "deterministic" and result["env"] == "mpe-tag"
    assert result["length_mean"] == 25.0  # mpe-tag's max_cycles
    assert 0 <= result["env/touches"] <= 25
    assert json.loads((out / "timing.json").read_text())["env_steps"] == 128  # the evaluation is not training
    assert not (tmp_path / "none" / "eval.json").exists()


def test_a_recurrent_policy_is_evaluated_with_its_hidden_state(tmp_path):
    experiment = trained("mappo", "navigation", tmp_path, model="gru")
    result = evaluate_policy(experiment, episodes=6, seed=1, copies=3)
    assert result["episodes"] == 6 and "env/covered" in result


def test_negative_eval_episodes_is_a_user_error(tmp_path):
    with pytest.raises(BaselineError, match="--eval-episodes must be >= 0"):
        run_baseline(BaselineRun("mappo", "hidden-reward", 100, 1, tmp_path / "a", eval_episodes=-1))
