"""The native MPE ports (envs/mpe/*_native.py) against their reference, the adapters over mpe2.

Both backends run from the same seeds with the same random actions, vectorized (a few copies,
so the batched step, per-copy auto-resets and per-copy RNG streams are all exercised) and as
single envs, and must agree exactly: observations (float32) and dones bit for bit, rewards
(float64 in the single env, float32 in the vectorized form) to 1e-9 and in fact exactly, the
same episode records and metrics, the same state(), the same Generator state after each reset.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import envs
from envs.core import CoreParallelEnv, UnsupportedArguments
from envs.mpe.spread_native import SpreadCore
from envs.mpe.tag_native import TagCore
from envs.mpe.tag_prey import EvadeNearestPredator

COPIES = 4
# (name, kwargs, lockstep steps): 400 steps x 4 copies = 1,600 env steps, 64 episodes of 25, each
# copy through 16 auto-resets: the same code paths as 1,000 steps in 40 % of the time.
LONG = [
    ("mpe-spread", {}, 400),
    ("mpe-spread", {"builtin_comm": True}, 400),
    ("mpe-speaker-listener", {}, 400),
    ("mpe-speaker-listener", {"builtin_comm": True}, 400),
    ("mpe-reference", {}, 400),
    ("mpe-reference", {"builtin_comm": True}, 400),
    ("mpe-tag", {}, 400),  # tag has no built-in comm: one mode
    ("mpe-spread", {"continuous_actions": True}, 400),  # Box(0, 1, (5,)) actions
]
# Other arguments, shorter: early ends (copies out of step), many agents (numpy's pairwise sums
# from 8 landmarks on), other world sizes, a team reward, a differently tuned scripted prey.
SHORT = [
    ("mpe-tag", {"terminate_on_success": True}, 500),
    ("mpe-spread", {"N": 9, "local_ratio": 0.3, "max_cycles": 10}, 300),
    ("mpe-spread", {"N": 1, "local_ratio": 0.0, "terminate_on_success": True}, 500),
    ("mpe-tag", {"num_adversaries": 2, "num_obstacles": 3, "max_cycles": 30}, 400),
    ("mpe-tag", {"prey_policy": EvadeNearestPredator(edge=0.3, coast=0.2)}, 300),
    ("mpe-reference", {"local_ratio": 0.0, "max_cycles": 7}, 300),
    ("mpe-spread", {"reward": "team_sum"}, 500),
    ("mpe-spread", {"reward": "team_sum", "N": 4, "builtin_comm": True}, 300),
    ("mpe-spread", {"reward": "team_sum", "observe_agents": False}, 500),
    ("mpe-spread", {"N": 4, "builtin_comm": True, "observe_agents": False}, 300),
    ("mpe-spread", {"reward": "team_sum", "observe_agents": False, "collision_penalty": 5.0}, 300),
    ("mpe-spread", {"reward": "team_sum", "agent_radius": 0.5, "collision_penalty": 5.0}, 500),
    ("mpe-spread", {"N": 5, "builtin_comm": True, "agent_radius": 0.9}, 300),
    ("mpe-spread", {"continuous_actions": True, "reward": "team_sum", "observe_agents": False}, 500),
    ("mpe-spread", {"continuous_actions": True, "N": 4, "builtin_comm": True, "local_ratio": 0.2}, 300),
]


def ids(configs):
    return [f"{n}-{kw}-{steps}" for n, kw, steps in configs]


def random_actions(rng, vec):
    if vec.continuous:  # uniform in [0, 1], with the Box's edges 0 and 1 exactly among them
        actions = rng.random((vec.num_envs, vec.num_agents, max(vec.num_actions)), dtype=np.float32)
        return np.where(rng.random(actions.shape) < 0.1, np.round(actions), actions).astype(np.float32)
    return rng.integers(0, np.array(vec.num_actions)[None, :], size=(vec.num_envs, vec.num_agents))


def random_action(rng, space):
    """One agent's random action in its space (Discrete: an int; Box: float32 values in the bounds)."""
    if hasattr(space, "n"):
        return int(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(np.float32)


@pytest.mark.parametrize("name,kw,steps", LONG + SHORT, ids=ids(LONG + SHORT))
def test_vectorized_native_equals_mpe2_step_for_step(name, kw, steps):
    seed = 1000 + 17 * len(name) + steps
    native = envs.make_vec(name, COPIES, seed=seed, **kw)
    ref = envs.make_vec(name, COPIES, seed=seed, backend="mpe2", **kw)
    assert hasattr(native, "core") and not hasattr(ref, "core")  # NativeVecEnv, ParallelVecEnv
    for attr in ("agent_names", "obs_dims", "num_actions", "action_boxes", "roles", "state_dim", "has_graph",
                 "shared_reward"):
        assert getattr(native, attr) == getattr(ref, attr), attr
    a, b = native.reset(), ref.reset()
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(native.state(), ref.state())
    rng = np.random.default_rng(seed)
    episodes = terminated = 0
    for t in range(steps):
        actions = random_actions(rng, native)
        a, b = native.step(actions), ref.step(actions)
        assert a.obs.dtype == b.obs.dtype == np.float32 and a.rewards.dtype == b.rewards.dtype == np.float32
        np.testing.assert_array_equal(a.obs, b.obs, err_msg=f"observations, step {t}")
        np.testing.assert_allclose(a.rewards, b.rewards, rtol=0, atol=1e-9, err_msg=f"rewards, step {t}")
        np.testing.assert_array_equal(a.rewards, b.rewards)
        for field in ("done", "truncated", "agent_done", "alive"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{field}, step {t}")
        assert a.graph is None and b.graph is None
        assert a.episodes == b.episodes, f"episode records, step {t}"
        episodes += len(a.episodes)
        terminated += int((a.done & ~a.truncated).sum())
        if t % 10 == 0:
            np.testing.assert_array_equal(native.state(), ref.state(), err_msg=f"state, step {t}")
    assert episodes >= COPIES * (steps // kw.get("max_cycles", 25))  # through many auto-resets
    if kw.get("terminate_on_success"):
        assert terminated > 0  # the early-end path (copies resetting at different steps) was taken


SINGLE = [(n, kw) for n, kw, _ in LONG] + [("mpe-tag", {"terminate_on_success": True})]


@pytest.mark.parametrize("name,kw", SINGLE, ids=[f"{n}-{kw}" for n, kw in SINGLE])
def test_single_env_native_equals_mpe2_with_float64_rewards(name, kw):
    native, ref = envs.make(name, **kw), envs.make(name, backend="mpe2", **kw)
    assert isinstance(native, CoreParallelEnv) and not isinstance(ref, CoreParallelEnv)
    assert native.possible_agents == ref.possible_agents
    assert all(native.action_space(a) == ref.action_space(a) for a in native.possible_agents)
    rng = np.random.default_rng(7)
    for episode in range(12):
        seed = 40 + episode if episode % 3 == 0 else None  # seeded, then continuing the stream
        (oa, ia), (ob, ib) = native.reset(seed=seed), ref.reset(seed=seed)
        assert ia == ib and oa.keys() == ob.keys()
        for agent in oa:
            np.testing.assert_array_equal(oa[agent], ob[agent])
        # Call for call: the generator is where mpe2's is after its reset draws.
        assert native.core.rngs[0].bit_generator.state == ref.raw.np_random.bit_generator.state
        assert native.episode_metrics() == ref.episode_metrics()  # before any step: the initial state's
        while native.agents:
            assert native.agents == ref.agents
            actions = {agent: random_action(rng, native.action_space(agent)) for agent in native.agents}
            oa, ra, ta, ua, ia = native.step(actions)
            ob, rb, tb, ub, ib = ref.step(actions)
            for agent in oa:
                assert oa[agent].dtype == np.float32
                np.testing.assert_array_equal(oa[agent], ob[agent])
            assert ra.keys() == rb.keys()
            for agent in ra:
                assert isinstance(ra[agent], float)
                assert abs(ra[agent] - rb[agent]) <= 1e-9 and ra[agent] == rb[agent]
            assert (ta, ua, ia) == (tb, ub, ib)
            np.testing.assert_array_equal(native.state(), ref.state())
            assert native.episode_metrics() == ref.episode_metrics()
        assert ref.agents == []


@pytest.mark.parametrize("name", ["mpe-spread", "mpe-speaker-listener", "mpe-reference", "mpe-tag"])
def test_reset_draws_leave_every_copy_generator_where_mpe2_leaves_its_own(name):
    vec = envs.make_vec(name, 3, seed=5)
    vec.reset()
    for b in range(3):
        raw = envs.make(name, backend="mpe2").raw
        raw.reset(seed=5 + b)
        assert vec.core.rngs[b].bit_generator.state == raw.np_random.bit_generator.state
        for _ in range(3):  # auto-resets draw on from the same stream
            raw.reset()
            vec.core.reset_copies(np.array([b]))
            assert vec.core.rngs[b].bit_generator.state == raw.np_random.bit_generator.state


def test_batched_prey_decides_as_the_scalar_prey():
    rng = np.random.default_rng(0)
    policy = EvadeNearestPredator()
    obs = rng.uniform(-1.5, 1.5, (4000, 14)).astype(np.float32)
    obs[:500, 8:] = 0.0  # no predator present (exact zeros)
    obs[500:1000, 8:10] = 0.0  # one absent
    obs[1000:1500, 10:12] = obs[1000:1500, 8:10]  # two equally near: the first wins
    obs[1500:2000, :4] = 0.0  # at rest at the centre
    obs[2000:2100] = 0.0  # nothing at all: action 0
    obs[2100:2200, 8:14] = np.array([0.3, 0.0, 0.0, 0.3, -0.3, 0.0], np.float32)  # a tie in the wish
    got = policy.batch(obs)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, [policy(o) for o in obs])
    tuned = EvadeNearestPredator(num_obstacle_slots=3, num_predator_slots=2, edge=0.7, coast=0.1)
    obs = rng.uniform(-2, 2, (1000, 14)).astype(np.float32)
    np.testing.assert_array_equal(tuned.batch(obs), [tuned(o) for o in obs])


def place_agents_on_landmarks(env) -> None:
    if isinstance(env, CoreParallelEnv):
        core = env.core
        core.pos[: core.N, :, 0] = core.pos[core.N:, :, 0]
        core.vel[: core.N, :, 0] = 0.0
    else:
        for agent, landmark in zip(env.world.agents, env.world.landmarks):
            agent.state.p_pos = landmark.state.p_pos.copy()
            agent.state.p_vel = np.zeros(2)


@pytest.mark.parametrize("max_cycles,placed_at", [(2, 1), (5, 0)])
def test_a_success_terminates_as_on_mpe2_also_on_the_final_cycle(max_cycles, placed_at):
    results = []
    for backend in ("native", "mpe2"):
        env = envs.make("mpe-spread", backend=backend, max_cycles=max_cycles, terminate_on_success=True)
        env.reset(seed=4)
        steps = []
        for t in range(max_cycles):
            if t == placed_at:
                place_agents_on_landmarks(env)
            _, rewards, term, trunc, infos = env.step({a: 0 for a in env.agents})
            steps.append((rewards, term, trunc, infos))
            if not env.agents:
                break
        results.append(steps)
    assert results[0] == results[1]
    _, term, trunc, infos = results[0][-1]
    assert all(term.values()) and not any(trunc.values()) and "min_dist_sum" in infos["agent_0"]
    assert len(results[0]) == placed_at + 1


def test_backend_switch_default_reference_and_fallback():
    assert isinstance(envs.make("mpe-spread").core, SpreadCore)
    assert type(envs.make("mpe-spread", backend="native").core) is SpreadCore
    assert type(envs.make("mpe-spread", backend="mpe2")).__name__ == "SpreadEnv"
    assert type(envs.make_vec("mpe-tag", 2, backend="mpe2")).__name__ == "ParallelVecEnv"
    assert isinstance(envs.make_vec("mpe-tag", 2).core, TagCore)
    for make in (lambda **kw: envs.make("mpe-spread", **kw), lambda **kw: envs.make_vec("mpe-spread", 2, **kw)):
        with pytest.raises(ValueError, match=r"^mpe-spread: unknown backend 'gpu'; its backends are 'native', "
                                             r"'mpe2'$"):
            make(backend="gpu")
    with pytest.raises(ValueError, match=r"^navigation: unknown backend 'mpe2'; its backends are 'native'$"):
        envs.make("navigation", backend="mpe2")
    assert envs.make("navigation", backend="native").core.name == "navigation"
    # Arguments only mpe2 implements: the default builds the mpe2 backend, backend="native" refuses.
    for name, kw in [("mpe-spread", {"num_agent_neighbors": 1}), ("mpe-spread", {"curriculum": True}),
                     ("mpe-tag", {"num_landmark_neighbors": 1}), ("mpe-tag", {"prey_policy": lambda obs: 0}),
                     ("mpe-tag", {"prey_policy": EvadeNearestPredator(num_obstacle_slots=3)})]:
        assert not isinstance(envs.make(name, **kw), CoreParallelEnv)
        assert not hasattr(envs.make_vec(name, 2, **kw), "core")
        with pytest.raises(UnsupportedArguments, match=f"^{name}: the native backend"):
            envs.make(name, backend="native", **kw)
    # Refused by both backends.
    for backend in ("native", "mpe2"):
        with pytest.raises(ValueError, match="discrete"):
            envs.make("mpe-reference", continuous_actions=True, backend=backend)
    with pytest.raises(TypeError):
        envs.make("mpe-tag", builtin_comm=True)  # tag has no built-in comm, on either backend
    for name in envs.names():
        summary = envs.registry.entry(name).summary
        with_mpe2 = name.startswith("mpe-") and name != "mpe-tag-duel"  # the self-play world is native only
        assert "backend: native" in summary and (("backend='mpe2'" in summary) == with_mpe2)


def test_native_single_env_extras_match_the_adapters():
    env = envs.make("mpe-tag", max_cycles=3)
    assert env.state().dtype == np.float32 and env.state().shape == (62,)  # before any reset, as mpe2
    env.reset(seed=3)
    assert env.episode_metrics() == {"touches": 0}
    while env.agents:
        *_, infos = env.step({a: 0 for a in env.agents})
    assert all(info == env.episode_metrics() for info in infos.values())
    with pytest.raises(RuntimeError):
        env.step({})
    vec = envs.make_vec("mpe-speaker-listener", 2, seed=0)
    step = vec.reset()
    assert vec.agent_names == ["speaker_0", "listener_0"] and step.obs.shape == (2, 2, 8)
    assert not step.obs[:, 0, 3:].any()  # the speaker's 3 entries, zero-padded


@pytest.mark.parametrize("penalty", [1.0, 5.0, 0.0])
def test_team_sum_reward_on_a_hand_built_state(penalty):
    env = envs.make("mpe-spread", backend="mpe2", reward="team_sum", collision_penalty=penalty)
    env.reset(seed=0)
    agents, landmarks = env.world.agents, env.world.landmarks
    for a, xy in zip(agents, [(0.0, 0.0), (0.2, 0.0), (0.9, 0.9)]):
        a.state.p_pos, a.state.p_vel = np.array(xy), np.zeros(2)
    for lm, xy in zip(landmarks, [(0.0, 0.5), (0.2, -0.5), (-0.9, 0.9)]):
        lm.state.p_pos = np.array(xy)
    _, rewards, *_ = env.step({a: 0 for a in env.agents})
    pos = np.array([a.state.p_pos for a in agents])
    dist_sum = sum(min(np.linalg.norm(pos - lm.state.p_pos, axis=1)) for lm in landmarks)
    assert np.linalg.norm(pos[0] - pos[1]) < 0.3 and np.linalg.norm(pos[0] - pos[2]) > 0.3
    # one touching pair: -1 to each of its two agents, times the penalty, in every agent's sum
    assert list(rewards.values()) == [pytest.approx(3 * -dist_sum - 2.0 * penalty, abs=1e-12)] * 3


def test_unknown_reward_is_refused_by_both_backends():
    for backend in (None, "mpe2"):
        with pytest.raises(ValueError, match="reward must be one of mpe2, team_sum"):
            envs.make("mpe-spread", backend=backend, reward="sum")


@pytest.mark.parametrize("kw,match", [
    ({"reward": "mpe2", "collision_penalty": 2.0}, "collision_penalty applies to reward='team_sum', not 'mpe2'"),
    ({"reward": "team_sum", "collision_penalty": -1.0}, "collision_penalty is a number >= 0, got -1.0"),
    ({"reward": "team_sum", "collision_penalty": "5"}, "collision_penalty is a number >= 0, got '5'"),
    ({"reward": "team_sum", "collision_penalty": True}, "collision_penalty is a number >= 0, got True"),
])
def test_bad_collision_penalty_is_refused_by_both_backends(kw, match):
    for backend in (None, "mpe2"):
        with pytest.raises(ValueError, match=re.escape(match)):
            envs.make("mpe-spread", backend=backend, **kw)


@pytest.mark.parametrize("kw,match", [
    ({"agent_radius": 0}, "agent_radius is a distance > 0, got 0"),
    ({"agent_radius": -0.5}, "agent_radius is a distance > 0, got -0.5"),
    ({"agent_radius": float("nan")}, "agent_radius is a distance > 0, got nan"),
    ({"agent_radius": "0.5"}, "agent_radius is a distance > 0, got '0.5'"),
    ({"agent_radius": True}, "agent_radius is a distance > 0, got True"),
    ({"agent_radius": 0.5, "observe_agents": False}, "agent_radius needs observe_agents=true"),
])
def test_bad_agent_radius_is_refused_by_both_backends(kw, match):
    for backend in (None, "mpe2"):
        with pytest.raises(ValueError, match=re.escape(match)):
            envs.make("mpe-spread", backend=backend, **kw)


@pytest.mark.parametrize("backend", ["native", "mpe2"])
def test_continuous_spread_refuses_actions_outside_its_box_in_one_line(backend):
    env = envs.make("mpe-spread", continuous_actions=True, backend=backend)
    env.reset(seed=0)
    good = {a: np.full(5, 0.5, np.float32) for a in env.agents}
    with pytest.raises(ValueError, match=r"^mpe-spread: action value 1.5 \(entry 2\) for agent agent_1 is outside "
                                         r"its Box \[0.0, 1.0\] or not finite$"):
        env.step(good | {"agent_1": np.array([0, 0, 1.5, 0, 0], np.float32)})
    with pytest.raises(ValueError, match=r"^mpe-spread: action for agent_0 must be 5 floats"):
        env.step(good | {"agent_0": 3})
    with pytest.raises(ValueError, match=r"^mpe-spread: no action for live agent agent_2; it acts in a Box of 5"):
        env.step({a: good[a] for a in ("agent_0", "agent_1")})
    env.step(good)  # the refusals left the episode where it was


def test_continuous_spread_moves_by_the_weights_difference_times_the_sensitivity():
    """Hand-computed: from rest, a = (0, 0.25, 1, 0, 0.5) pushes by u = (1 - 0.25, 0.5 - 0) * 5, so
    after one step (dt 0.1, damping applied to the zero velocity) the velocity is u * 0.1."""
    core = SpreadCore(num_envs=1, continuous_actions=True, N=1)
    core.pos[:] = [[[0.0], [0.0]], [[0.9], [0.9]]]  # the agent at the origin, its landmark far
    core.vel[:] = 0.0
    actions = np.array([[[0.0, 0.25, 1.0, 0.0, 0.5]]], np.float32)
    core.step(actions)
    np.testing.assert_allclose(core.vel[0, :, 0], [0.75 * 5 * 0.1, 0.5 * 5 * 0.1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.pos[0, :, 0], [0.0, 0.0], atol=0)  # position moves by the old velocity
