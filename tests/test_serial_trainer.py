"""The serial reference trainer is the spec of the distributed one: with one worker and the push
not overlapped, the server's networks after N pushes are the serial trainer's after N updates,
bit for bit; and it learns."""

import math

import numpy as np
import pytest
import torch

from a3c2.algo.env_shape import EnvShape
from a3c2.algo.seeding import stream_seed
from a3c2.config import config_from_preset
from a3c2.runners.serial import train_serial
from parameter_server.core import ParameterServerCore
from parameter_server.local_service import InProcessService
from worker.loop import WorkerLoop

UPDATES = 3


def small(preset: str, **overrides):
    fields = {"train.workers": 1, "train.envs_per_worker": 4, "train.t_max": 5, "train.seed": 5, **overrides}
    return config_from_preset(preset, fields).check()


def pushed_through_the_server(cfg, updates: int) -> dict:
    """The parameter server's networks after ``updates`` pushes of one worker (in-process service).
    Each rollout's report reaches the server before the next push, so the server's lr schedule
    follows the env steps push by push, as the serial trainer's does (a running worker reports
    every 0.1 s, so there the schedule lags by a few rollouts)."""
    torch.set_num_threads(1)  # as the worker's thread runs (and the serial trainer): one summation order
    core = ParameterServerCore(cfg, EnvShape.probe(cfg))
    steps = []

    def on_report(report):
        steps.append(report.env_steps)
        core.follow_progress(sum(steps))

    seed = stream_seed(cfg.train.seed, 0)
    loop = WorkerLoop(InProcessService(core, on_report), "w0", lambda _config: (cfg, seed), overlap_push=False)
    try:
        for _ in range(updates):
            assert loop.run_once()
            loop.flush_report()
    finally:
        loop.close()
    return core.team.param_arrays()


@pytest.mark.parametrize("preset, overrides", [
    ("hidden-reward", {"channel.p_loss": 0.3, "channel.noise": 0.2, "channel.p_jumble": 0.2}),
    ("hidden-reward", {"model.actor_gru": True, "train.comm_lr_scale": 0.5}),
    ("traffic", {}),  # cars join and leave: absent agents, a role missing from a rollout
    ("hidden-reward", {"train.lr_schedule": "linear", "train.max_steps": 200}),
    ("hidden-reward", {"train.entropy_target": 2.0, "train.entropy_beta_rate": 1.0}),
], ids=["noisy-channel", "gru-comm-lr", "traffic", "linear-lr", "entropy-target"])
def test_serial_updates_are_the_servers_bit_for_bit(preset, overrides):
    cfg = small(preset, **overrides)
    serial = train_serial(cfg, updates=UPDATES).team.param_arrays()
    server = pushed_through_the_server(cfg, UPDATES)
    assert serial.keys() == server.keys()
    for group in serial:
        for name in serial[group]:
            np.testing.assert_array_equal(serial[group][name], server[group][name], err_msg=f"{group}/{name}")


def test_serial_updates_change_the_networks_and_count_env_steps():
    cfg = small("hidden-reward")
    start = train_serial(cfg, updates=0).team.param_arrays()
    run = train_serial(cfg, updates=UPDATES)
    assert run.updates == UPDATES and run.env_steps == UPDATES * 4 * 5
    assert [h["env_steps"] for h in run.history] == [20, 40, 60]
    moved = [not np.array_equal(start[g][n], a) for g, named in run.team.param_arrays().items()
             for n, a in named.items()]
    assert all(moved)  # every parameter took Adam steps (the messages' gradient reaches comm too)


def test_serial_training_stops_at_the_step_budget():
    run = train_serial(small("hidden-reward", **{"train.max_steps": 50}))
    assert run.env_steps == 60 and run.updates == 3  # whole rollouts of 20 env steps, the last past 50


def test_an_entropy_target_above_the_policys_entropy_raises_beta_every_update():
    # ln 5 = 1.61 nats is the most a hidden-reward agent's policy can have: a target of 2 is never met
    cfg = small("hidden-reward", **{"train.entropy_target": 2.0, "train.entropy_beta_rate": 1.0})
    run = train_serial(cfg, updates=UPDATES)
    betas = [h["loss/entropy_beta"] for h in run.history]
    expected, beta = [], cfg.train.entropy_beta
    for h in run.history:  # each update's loss used the beta that the updates before it left
        expected.append(beta)
        beta *= math.exp(1.0 * (2.0 - h["loss/entropy"]))
    assert betas == pytest.approx(expected) and betas[0] == 0.01 and betas[1] > betas[0]
    fixed = train_serial(small("hidden-reward"), updates=UPDATES).team.param_arrays()
    adapted = run.team.param_arrays()
    assert any(not np.array_equal(fixed[g][n], adapted[g][n]) for g in fixed for n in fixed[g])
