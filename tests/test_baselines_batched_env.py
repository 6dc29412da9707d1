"""The batched TorchRL env (a3c2/baselines/batched_env.py) against the route it replaces: a SerialEnv
of TorchRL PettingZooWrappers around FixedTeamEnv, step for step through resets, on every native env.
Skipped where the "baselines" extra (torchrl) is not installed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("torchrl")
from torchrl.envs import SerialEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import envs  # noqa: E402
from a3c2.baselines.batched_env import BatchedCoreEnv  # noqa: E402
from a3c2.baselines.fixed_team import EpisodeSink  # noqa: E402
from a3c2.baselines.task import VARYING_TEAMS, A3C2EnvTask, wrapped_copy  # noqa: E402

# Short episodes, so a few hundred steps cross several resets in every copy.
SHORT = {"hidden-reward": {"search_limit": 8, "gather_limit": 4}, "traffic": {"step_limit": 40},
         "pursuit": {"step_limit": 15},
         "navigation": {"step_limit": 10}, "mpe-spread": {"max_cycles": 9}, "mpe-speaker-listener": {"max_cycles": 9},
         "mpe-reference": {"max_cycles": 9}, "mpe-tag": {"max_cycles": 9}, "mpe-tag-duel": {"max_cycles": 9}}
B, SEED = 3, 11


def wrapper_route(name: str, sink: EpisodeSink) -> SerialEnv:
    return SerialEnv(B, [lambda k=k: wrapped_copy(name, SHORT[name], SEED + k, sink=sink, copy=k) for k in range(B)])


def batched_route(name: str, sink: EpisodeSink, num_envs: int = B, **kwargs) -> BatchedCoreEnv:
    return BatchedCoreEnv(envs.native_core(name, num_envs, **SHORT[name]), pad_team=name in VARYING_TEAMS,
                          seed=SEED, sink=sink, **kwargs)


def random_actions(env, rng: np.random.Generator, td) -> None:
    """A random action per agent; an agent the mask rules out (traffic's absent cars) takes 0."""
    for group in env.group_map:
        spec = env.full_action_spec[group, "action"]
        n = int(spec.space.n)
        action = torch.from_numpy(rng.integers(0, n, size=tuple(spec.shape)))
        mask = td.get((group, "action_mask"), None)
        if mask is not None:
            action = torch.where(mask.all(-1), action, torch.zeros_like(action))
        td.set((group, "action"), action)


def compared(td, groups) -> dict[str, torch.Tensor]:
    keys = [("state",)] + [(g, k) for g in groups for k in ("observation", "action_mask")]
    nxt = [("next", g, k) for g in groups for k in ("observation", "reward", "done", "terminated", "truncated",
                                                     "action_mask")]
    nxt += [("next", k) for k in ("done", "terminated", "truncated", "state")]
    return {"/".join(k): td.get(k) for k in keys + nxt if td.get(k, None) is not None}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_batched_env_steps_as_the_wrapper_route_does(name):
    sinks = EpisodeSink(), EpisodeSink()
    routes = wrapper_route(name, sinks[0]), batched_route(name, sinks[1])
    groups = list(routes[1].group_map)
    tds = [env.reset() for env in routes]
    rng = np.random.default_rng(5)
    resets = 0
    for t in range(60):
        random_actions(routes[1], rng, tds[1])
        for g in groups:
            tds[0].set((g, "action"), tds[1].get((g, "action")).clone())
        steps = []
        for i, env in enumerate(routes):
            out, tds[i] = env.step_and_maybe_reset(tds[i])
            steps.append(out)
        a, b = compared(steps[0], groups), compared(steps[1], groups)
        assert a.keys() == b.keys(), (t, a.keys() ^ b.keys())
        for key in a:
            assert torch.equal(a[key].to(b[key].dtype), b[key]), (name, t, key)
        for key, value in compared(tds[0], groups).items():  # after the reset of finished copies
            if not key.startswith("next"):
                assert torch.equal(value.to(tds[1].get(tuple(key.split("/"))).dtype),
                                   tds[1].get(tuple(key.split("/")))), (name, t, "reset", key)
        resets += int(steps[1]["next", "done"].sum())
    assert resets >= B, "the test should cross resets in every copy"
    assert sinks[0].agent_steps == sinks[1].agent_steps > 0
    # The same finished episodes, as a3c2 counts them (the order within a step may differ; a
    # return is summed over the agents in another order, so it may differ in its last bits).
    assert len(sinks[1].episodes) == resets
    order = lambda episodes: sorted(episodes, key=lambda e: (e["env"], e["length"], round(e["return"], 6)))  # noqa: E731
    for serial, batched in zip(order(sinks[0].episodes), order(sinks[1].episodes)):
        assert batched == pytest.approx(serial, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", sorted(SHORT))
@pytest.mark.parametrize("continuous", [False, True])
def test_check_env_specs_passes(name, continuous):
    check_env_specs(batched_route(name, EpisodeSink(), continuous_actions=continuous), seed=None)


def test_traffic_pads_its_team_and_masks_absent_cars():
    env = batched_route("traffic", EpisodeSink(), num_envs=8)
    td = env.reset()
    rng = np.random.default_rng(0)
    seen_absent = False
    was_absent = torch.zeros(8, 40, dtype=torch.bool)
    for _ in range(40):
        random_actions(env, rng, td)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next", "car"]
        absent = nxt["observation"][..., -1].bool()
        going_on = ~out["next", "done"].squeeze(-1)
        assert not absent[~going_on].any()  # the step that ends an episode has nobody absent
        mask = nxt["action_mask"]
        assert torch.equal(mask[..., 1:].any(-1), ~absent)  # an absent car may only take action 0
        assert mask[..., 0].all()
        assert (nxt["observation"][..., :-1][absent] == 0).all()
        assert (nxt["reward"][was_absent & absent] == 0).all()  # a car that just left has its last reward
        seen_absent |= bool(absent.any())
        was_absent = td["car", "observation"][..., -1].bool()
    assert seen_absent


def test_the_task_builds_the_batched_env_with_num_envs_copies():
    task = A3C2EnvTask("hidden-reward", {"kwargs": {}})
    assert task.route == "batched"
    env = task.get_env_fun(num_envs=16, continuous_actions=False, seed=1, device="cpu")()
    assert isinstance(env, BatchedCoreEnv) and env.batch_size == torch.Size([16])
    assert task.observation_spec(env)["agent", "observation"].shape == torch.Size([4, env.team.groups[0].obs_dim])
    assert task.action_spec(env)["agent", "action"].shape == torch.Size([4])
    assert task.state_spec(env)["state"].shape == torch.Size([env.team.core.state_dim])
    assert task.action_mask_spec(env) is None
    assert A3C2EnvTask("traffic", {"kwargs": {}}).action_mask_spec(
        A3C2EnvTask("traffic", {"kwargs": {}}).get_env_fun(2, False, 1, "cpu")())["car", "action_mask"].shape[0] > 0


def test_envs_without_a_native_core_take_the_wrapper_route():
    assert A3C2EnvTask("mpe-spread", {"kwargs": {"local_ratio": 0.5, "N": 3}}).route in ("batched", "pettingzoo")
    assert A3C2EnvTask("tests.own_env_fixture:make_env", {"kwargs": {}}).route == "pettingzoo"
    with pytest.raises(ValueError, match="unknown route"):
        A3C2EnvTask("hidden-reward", {"kwargs": {}, "route": "nope"})
