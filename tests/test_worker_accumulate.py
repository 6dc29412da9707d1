"""``--accumulate K``: a worker's push is the sum of K rollouts' gradients on the same parameters;
K = 1 pushes one rollout's gradient exactly as computed."""

import pytest
import torch

import envs
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.gradients import rollout_gradients
from a3c2.algo.rollout import RolloutCollector
from a3c2.config import config_from_preset
from a3c2.wire.service import PushReply
from parameter_server.core import ParameterServerCore
from parameter_server.local_service import InProcessService
from worker.loop import WorkerLoop
from worker.process import worker_config

SEED = 7


class KeepingService(InProcessService):
    """Keeps every push and applies none, so every rollout of a loop acts on the first parameters."""

    def __init__(self, core):
        super().__init__(core, lambda report: None)
        self.pushes = []

    def push(self, push):
        self.pushes.append(push)
        return PushReply(True, self.core.version)


def small(accumulate: int):
    return config_from_preset("hidden-reward", {"model.size_x": 1, "model.comm_channels": 2, "train.t_max": 5,
                                                "train.envs_per_worker": 4, "train.accumulate": accumulate}).check()


def pushes_of(cfg, rollouts_run: int) -> list:
    torch.set_num_threads(1)
    service = KeepingService(ParameterServerCore(cfg, EnvShape.probe(cfg)))
    loop = WorkerLoop(service, "w0", lambda _config: (cfg, SEED), overlap_push=False)
    try:
        for _ in range(rollouts_run):
            assert loop.run_once()
    finally:
        loop.close()
    return service.pushes


def as_bytes(grads):
    return {(g, n): a.tobytes() for g, t in grads.items() for n, a in t.items()}


def test_a_push_of_two_rollouts_is_the_sum_of_their_two_gradients():
    one, two = pushes_of(small(1), 2), pushes_of(small(2), 1)
    assert len(one) == 2 and len(two) == 1
    first, second = one[0].grads, one[1].grads
    assert as_bytes(first) != as_bytes(second)  # two different rollouts
    summed = {g: {n: a + second[g][n] for n, a in t.items()} for g, t in first.items()}
    assert as_bytes(two[0].grads) == as_bytes(summed)
    assert (two[0].push_id, two[0].base_version) == (1, 0)


def test_one_rollout_per_push_pushes_that_rollouts_gradient_unchanged():
    cfg = small(1)
    (pushed,) = pushes_of(cfg, 1)
    # today's learning step, by hand: the worker's envs, team and collector for its seed, the
    # server's first parameters, one rollout, its gradient
    core = ParameterServerCore(cfg, EnvShape.probe(cfg))
    vec = envs.make_vec(cfg.env.name, cfg.train.envs_per_worker, seed=SEED, **cfg.env.kwargs)
    shape = EnvShape.of(vec)
    team = build_team(cfg, shape, SEED)
    team.load_param_arrays(core.snapshot().params)
    ro = RolloutCollector(cfg, team, vec, SEED).collect(cfg.train.t_max)
    grads, _ = rollout_gradients(team, build_channel(cfg, shape), ro, cfg.train)
    vec.close()
    assert as_bytes(pushed.grads) == as_bytes(grads)


@pytest.mark.parametrize("given, expected", [(None, 3), (1, 1), (4, 4)])
def test_a_worker_takes_the_runs_accumulation_unless_it_is_given_its_own(given, expected):
    run_config = small(3).to_dict()
    assert worker_config(run_config, None, given).train.accumulate == expected
