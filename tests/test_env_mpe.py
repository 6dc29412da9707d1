"""The MPE environments: PettingZoo API, seeding, silenced built-in comm, metrics, vectorized form.

Tests that only use the public API run on both backends: the default (the native numpy port, or
the mpe2 adapter it falls back to for arguments it does not implement) and ``backend="mpe2"``.
Tests that read or set mpe2's world (``env.world``, ``env.raw``) run on ``backend="mpe2"``; the
native port is held to it step for step in tests/test_mpe_native.py.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs
from envs.mpe.tag_mpe2 import EvadeNearestPredator

CONFIGS = [
    ("mpe-spread", {}),
    ("mpe-spread", {"builtin_comm": True}),
    ("mpe-spread", {"local_ratio": 0.0, "num_agent_neighbors": 1}),
    ("mpe-speaker-listener", {}),
    ("mpe-speaker-listener", {"builtin_comm": True}),
    ("mpe-reference", {}),
    ("mpe-reference", {"builtin_comm": True}),
    ("mpe-tag", {}),
]
IDS = [f"{n}-{kw}" for n, kw in CONFIGS]
NAMES = ["mpe-spread", "mpe-speaker-listener", "mpe-reference", "mpe-tag"]
BACKENDS = [None, "mpe2"]  # None: the default (native)


def rel(entity, agent):
    return entity.state.p_pos - agent.state.p_pos


def dist(a, b):
    return float(np.linalg.norm(a.state.p_pos - b.state.p_pos))


def noop(env):
    return {a: 0 for a in env.agents}


# --- PettingZoo API and seeding ------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name,kw", CONFIGS, ids=IDS)
def test_parallel_api(name, kw, backend):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test only warns about missing or extra keys
        parallel_api_test(envs.make(name, backend=backend, **kw), num_cycles=60)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name,kw", CONFIGS, ids=IDS)
def test_parallel_seed(name, kw, backend):
    parallel_seed_test(lambda: envs.make(name, backend=backend, **kw), num_cycles=30)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name,kw", CONFIGS, ids=IDS)
def test_spaces_are_cached_float32_boxes_and_observations_fit(name, kw, backend):
    env = envs.make(name, backend=backend, **kw)
    obs, _ = env.reset(seed=0)
    for a in env.possible_agents:
        space = env.observation_space(a)
        assert space is env.observation_space(a) and env.action_space(a) is env.action_space(a)
        assert isinstance(space, spaces.Box) and space.dtype == np.float32
        assert isinstance(env.action_space(a), spaces.Discrete)
        assert obs[a].dtype == np.float32 and space.contains(obs[a])


@pytest.mark.parametrize("backend", BACKENDS)
def test_action_spaces_and_roles(backend):
    def make(name, **kw):
        return envs.make(name, backend=backend, **kw)

    sl = make("mpe-speaker-listener")
    assert sl.possible_agents == ["speaker_0", "listener_0"]
    assert sl.action_space("speaker_0") == spaces.Discrete(1)
    assert sl.action_space("listener_0") == spaces.Discrete(5)
    assert sl.roles == ("speaker", "listener") and sl.shared_reward
    assert make("mpe-speaker-listener", builtin_comm=True).action_space("speaker_0") == spaces.Discrete(3)
    ref = make("mpe-reference")
    assert ref.action_space("agent_0") == spaces.Discrete(5) and ref.roles == ("agent", "agent")
    assert make("mpe-reference", builtin_comm=True).action_space("agent_1") == spaces.Discrete(50)
    assert not ref.shared_reward and make("mpe-reference", local_ratio=0.0).shared_reward
    sp = make("mpe-spread")
    assert sp.roles == ("agent",) * 3 and not sp.shared_reward
    assert make("mpe-spread", N=4, local_ratio=0.0).roles == ("agent",) * 4
    tag = make("mpe-tag")
    assert tag.possible_agents == ["adversary_0", "adversary_1", "adversary_2"]
    assert tag.roles == ("adversary",) * 3 and tag.shared_reward
    for name in NAMES:
        if name == "mpe-spread":  # the one scenario with Box actions (mpe2's, 5 move weights)
            assert make(name, continuous_actions=True).action_space("agent_0") == spaces.Box(0, 1, (5,))
            continue
        with pytest.raises(ValueError, match="discrete"):
            make(name, continuous_actions=True)
    with pytest.raises(ValueError, match="one prey"):
        make("mpe-tag", num_good=2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_max_cycles_default_and_passthrough(backend):
    env = envs.make("mpe-reference", backend=backend)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step(noop(env))
        steps += 1
    assert steps == 25 and all(trunc.values()) and not any(term.values())
    env = envs.make("mpe-spread", backend=backend, max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        env.step(noop(env))
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step({})


# --- observations: exactly the non-comm entries ------------------------------------------------
def expected_obs(name, env, agent_name):
    w = env.world
    me = next(a for a in w.agents if a.name == agent_name)
    if name == "mpe-spread":
        others = [a for a in w.agents if a is not me]
        parts = [me.state.p_vel, me.state.p_pos] + [rel(lm, me) for lm in w.landmarks] + [rel(o, me) for o in others]
    elif name == "mpe-speaker-listener":
        if agent_name == "speaker_0":
            parts = [me.goal_b.color]
        else:
            parts = [me.state.p_vel] + [rel(lm, me) for lm in w.landmarks]
    elif name == "mpe-reference":
        parts = [me.state.p_vel] + [rel(lm, me) for lm in w.landmarks] + [me.goal_b.color]
    else:
        others = [a for a in w.agents if a is not me]
        prey = [a for a in w.agents if not a.adversary]
        parts = ([me.state.p_vel, me.state.p_pos] + [rel(lm, me) for lm in w.landmarks]
                 + [rel(o, me) for o in others] + [p.state.p_vel for p in prey])
    return np.concatenate(parts).astype(np.float32)


@pytest.mark.parametrize("name", NAMES)
def test_default_observation_is_exactly_the_non_comm_entries(name):
    env = envs.make(name, backend="mpe2")
    rng = np.random.default_rng(0)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        for _ in range(4):
            for a in env.possible_agents:
                np.testing.assert_array_equal(obs[a], expected_obs(name, env, a))
            obs, *_ = env.step({a: int(rng.integers(env.action_space(a).n)) for a in env.agents})


@pytest.mark.parametrize("builtin_comm", [False, True])
def test_spread_without_observing_agents_sees_itself_and_the_landmarks_only(builtin_comm):
    # The paper's Cooperative Navigation (Fig. 9d): no teammate positions; moving a teammate
    # changes nothing an agent observes, and the critic's state still holds every position.
    env = envs.make("mpe-spread", backend="mpe2", observe_agents=False, builtin_comm=builtin_comm)
    assert env.observation_space("agent_0").shape == (10 + 4 * builtin_comm,)
    obs, _ = env.reset(seed=2)
    w = env.world
    me = w.agents[0]
    head = np.concatenate([me.state.p_vel, me.state.p_pos] + [rel(lm, me) for lm in w.landmarks])
    np.testing.assert_array_equal(obs["agent_0"][:10], head.astype(np.float32))
    if builtin_comm:
        np.testing.assert_array_equal(obs["agent_0"][10:], np.zeros(4, np.float32))
    w.agents[1].state.p_pos = w.agents[1].state.p_pos + np.array([0.5, -0.25])
    np.testing.assert_array_equal(env._observe("agent_0"), obs["agent_0"])
    assert not np.array_equal(env._observe("agent_1"), obs["agent_1"])
    state = env.state()
    np.testing.assert_array_equal(state[10 + 4 * builtin_comm:][2:4], w.agents[1].state.p_pos.astype(np.float32))
    with pytest.raises(ValueError, match="observe_agents is true or false"):
        envs.make("mpe-spread", observe_agents="no")


def test_spread_agent_radius_shows_only_the_teammates_closer_than_it():
    # Local sensing: agent 1 stands 0.4 from agent 0, agent 2 stands 0.6 away (and 1.0 from
    # agent 1); with agent_radius 0.5 agent 0 sees agent 1's offset, and (0, 0) for agent 2.
    env = envs.make("mpe-spread", backend="mpe2", agent_radius=0.5)
    full = envs.make("mpe-spread", backend="mpe2")
    for e in (env, full):
        e.reset(seed=4)
        for agent, xy in zip(e.world.agents, [(0.1, 0.2), (0.1, 0.6), (0.1, -0.4)]):
            agent.state.p_pos = np.array(xy)
    a0, a1, a2 = (env._observe(f"agent_{i}") for i in range(3))
    seen = full._observe("agent_0")
    np.testing.assert_array_equal(a0[:10], seen[:10])  # velocity, position, every landmark
    np.testing.assert_allclose(a0[10:14], [0.0, 0.4, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(a1[10:14], [0.0, -0.4, 0.0, 0.0], atol=1e-7)  # agent 0, not agent 2
    np.testing.assert_array_equal(a2[10:14], np.zeros(4, np.float32))  # both 0.6 or more away
    np.testing.assert_array_equal(full._observe("agent_2")[10:14], np.float32([0.0, 0.6, 0.0, 1.0]))
    with pytest.raises(ValueError, match="agent_radius takes the place of mpe2's num_agent_neighbors"):
        envs.make("mpe-spread", agent_radius=0.5, num_agent_neighbors=1)


@pytest.mark.parametrize("name", ["mpe-spread", "mpe-speaker-listener", "mpe-reference"])
def test_builtin_comm_keeps_mpe2_observations_and_state(name):
    env = envs.make(name, backend="mpe2", builtin_comm=True)
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        for a in env.possible_agents:
            np.testing.assert_array_equal(obs[a], env.raw.observe(a))
        np.testing.assert_array_equal(env.state(), env.raw.state())
        obs, *_ = env.step({a: env.action_space(a).n - 1 for a in env.agents})


@pytest.mark.parametrize("name", NAMES)
def test_state_is_the_concatenated_adapter_observations(name):
    env = envs.make(name, backend="mpe2")
    assert env.state().dtype == np.float32  # before any reset, as ParallelVecEnv asks for its size
    obs, _ = env.reset(seed=2)
    hidden = [env.raw.observe(a) for a in env.raw.possible_agents if a not in env.possible_agents]
    expected = np.concatenate([obs[a] for a in env.possible_agents] + hidden)
    np.testing.assert_array_equal(env.state(), expected)
    assert envs.make_vec(name, 2, seed=0).state_dim == expected.size  # the default backend's too
    assert envs.make(name).state().dtype == np.float32


# --- the listener (and each reference agent) gets no trace of its goal -----------------------
def set_goal(env, holder: int, k: int) -> None:
    """Make landmark k the goal that agent ``holder`` sees (mpe2's goal_b; the native core's goal)."""
    if hasattr(env, "world"):
        env.world.agents[holder].goal_b = env.world.landmarks[k]
    elif env.core.goal.ndim == 1:  # speaker-listener: the speaker's goal, one per copy
        env.core.goal[0] = k
    else:  # reference: goal[i, copy], agent i's goal_b
        env.core.goal[holder, 0] = k


def run_with_goals(name, goal_holder, kw, backend, steps=8):
    """Same seed, same moves, only the goal differs, and its holder says it whenever it can.

    The holder (the speaker, or the reference agent that sees the other's goal) picks word k for
    goal k where its action space has that word, so a channel left open would show in the other
    agent's observations. Returns the observations of each run, step by step.
    """
    runs = []
    for k in range(3):
        env = envs.make(name, backend=backend, **kw)
        env.reset(seed=11)
        set_goal(env, goal_holder, k)
        holder = env.possible_agents[goal_holder]
        words = env.action_space(holder).n // (1 if name == "mpe-speaker-listener" else 5)
        trace = []
        rng = np.random.default_rng(3)
        for _ in range(steps):
            actions = {a: int(rng.integers(5)) for a in env.agents}
            # mpe2's encoding: a speaker's action is its word; a reference agent's is move + 5 * word.
            word = k % words
            actions[holder] = word if name == "mpe-speaker-listener" else actions[holder] + 5 * word
            obs, *_ = env.step(actions)
            trace.append(obs)
        runs.append(trace)
    return runs


@pytest.mark.parametrize("backend", BACKENDS)
def test_listener_observation_is_independent_of_the_goal(backend):
    runs = run_with_goals("mpe-speaker-listener", 0, {}, backend)
    for t in range(len(runs[0])):
        for k in (1, 2):
            np.testing.assert_array_equal(runs[k][t]["listener_0"], runs[0][t]["listener_0"])
    assert not np.array_equal(runs[0][0]["speaker_0"], runs[1][0]["speaker_0"])  # the goal did differ
    # Control: the same probe sees the goal once the speaker may say it on the built-in channel.
    leak = run_with_goals("mpe-speaker-listener", 0, {"builtin_comm": True}, backend)
    assert not np.array_equal(leak[0][1]["listener_0"], leak[1][1]["listener_0"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_reference_agent_observation_is_independent_of_its_own_goal(backend):
    # agent_0's goal is agent_1's goal_b; only agent_1 may see it.
    runs = run_with_goals("mpe-reference", 1, {}, backend)
    for t in range(len(runs[0])):
        for k in (1, 2):
            np.testing.assert_array_equal(runs[k][t]["agent_0"], runs[0][t]["agent_0"])
    assert not np.array_equal(runs[0][0]["agent_1"], runs[1][0]["agent_1"])
    leak = run_with_goals("mpe-reference", 1, {"builtin_comm": True}, backend)
    assert not np.array_equal(leak[0][1]["agent_0"], leak[1][1]["agent_0"])


def test_silenced_speaker_actions_leave_no_trace_across_seeds():
    # Many seeded resets draw different goals; the listener's observation never holds more than
    # its velocity and the landmarks relative to it.
    env = envs.make("mpe-speaker-listener", backend="mpe2")
    goals = set()
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        goals.add(env.world.landmarks.index(env.world.agents[0].goal_b))
        obs, *_ = env.step({"speaker_0": 0, "listener_0": seed % 5})
        np.testing.assert_array_equal(obs["listener_0"], expected_obs("mpe-speaker-listener", env, "listener_0"))
    assert goals == {0, 1, 2}


# --- metrics against the world state ------------------------------------------------------------
def test_spread_metrics_and_reward_by_hand():
    env = envs.make("mpe-spread", backend="mpe2")
    env.reset(seed=4)
    w = env.world
    w.agents[1].state.p_pos = w.agents[0].state.p_pos + np.array([0.1, 0.0])  # in contact (< 0.3)
    sums, collisions = [], 0
    for _ in range(3):
        _, rewards, *_ = env.step({"agent_0": 0, "agent_1": 0, "agent_2": 4})
        pos = np.array([a.state.p_pos for a in w.agents])
        lms = np.array([lm.state.p_pos for lm in w.landmarks])
        d = np.linalg.norm(pos[:, None, :] - lms[None, :, :], axis=-1)  # [agent, landmark]
        sums.append(d.min(axis=0).sum())
        pair = np.linalg.norm(pos[:, None] - pos[None, :], axis=-1)
        touching = (pair < 0.3) & ~np.eye(3, dtype=bool)
        collisions += int(np.triu(touching, 1).sum())
        for i, a in enumerate(env.possible_agents):  # local_ratio 0.5
            assert rewards[a] == pytest.approx(0.5 * -sums[-1] + 0.5 * -touching[i].sum())
    m = env.episode_metrics()
    assert collisions >= 1
    assert m["collisions"] == collisions
    assert m["min_dist_sum"] == pytest.approx(np.mean(sums))
    assert m["final_min_dist_sum"] == pytest.approx(sums[-1])
    assert m["min_dist_per_landmark"] == pytest.approx(np.mean(sums) / 3)
    assert m["final_min_dist_per_landmark"] == pytest.approx(sums[-1] / 3)
    # MADDPG's benchmark_data: each agent counts every agent it touches, itself included.
    assert m["collisions_benchmark"] == 3 * 3 + 2 * collisions
    assert m["occupied_final"] == int((d.min(axis=0) < 0.1).sum())
    w.agents[2].state.p_pos = w.landmarks[1].state.p_pos + np.array([0.05, 0.0])  # occupy landmark 1
    occupied = env.episode_metrics()["occupied_final"]
    assert occupied >= 1 and occupied == int((np.linalg.norm(
        np.array([a.state.p_pos for a in w.agents])[:, None] - lms[None], axis=-1).min(axis=0) < 0.1).sum())


@pytest.mark.parametrize("backend", ["mpe2", "native"])
def test_spread_assignment_metric_against_every_pairing_by_hand(backend):
    for seed in range(6):
        env = envs.make("mpe-spread", backend=backend)
        env.reset(seed=seed)
        world = env.world if backend == "mpe2" else None
        if world is not None:
            pos = np.array([a.state.p_pos for a in world.agents])
            lms = np.array([lm.state.p_pos for lm in world.landmarks])
        else:
            pos, lms = env.core.pos[:3, :, 0].copy(), env.core.pos[3:, :, 0].copy()
        d = np.linalg.norm(pos[:, None] - lms[None], axis=-1)  # [agent, landmark] at the start
        best = min(itertools.permutations(range(3)), key=lambda p: sum(d[i, p[i]] for i in range(3)))
        for pairing, expected in ((best, 1.0), (best[1:] + best[:1], 0.0)):
            for i, lm in enumerate(pairing):  # agent i onto its landmark of ``pairing``
                if world is not None:
                    world.agents[i].state.p_pos = lms[lm].copy()
                else:
                    env.core.pos[i, :, 0] = lms[lm]
            assert env.episode_metrics()["assignment_optimal"] == expected


def test_speaker_listener_metrics_by_hand():
    env = envs.make("mpe-speaker-listener", backend="mpe2")
    env.reset(seed=5)
    speaker, listener = env.world.agents
    _, rewards, *_ = env.step({"speaker_0": 0, "listener_0": 2})
    d = dist(listener, speaker.goal_b)
    assert d > 0.115
    assert env.episode_metrics() == {"final_dist": pytest.approx(d), "final_sq_dist": pytest.approx(d * d),
                                     "reached": 0.0, "reached_any": 0.0}
    assert rewards["speaker_0"] == rewards["listener_0"] == pytest.approx(-d * d)
    listener.state.p_pos = speaker.goal_b.state.p_pos + np.array([0.1, 0.0])
    listener.state.p_vel = np.zeros(2)
    env.step({"speaker_0": 0, "listener_0": 0})
    assert env.episode_metrics() == {"final_dist": pytest.approx(0.1), "final_sq_dist": pytest.approx(0.01),
                                     "reached": 1.0, "reached_any": 1.0}
    listener.state.p_pos = speaker.goal_b.state.p_pos + np.array([0.5, 0.0])
    env.step({"speaker_0": 0, "listener_0": 0})  # left again: reached at some step, not at the end
    assert env.episode_metrics()["reached"] == 0.0 and env.episode_metrics()["reached_any"] == 1.0


def test_reference_metrics_by_hand():
    env = envs.make("mpe-reference", backend="mpe2")
    env.reset(seed=6)
    a0, a1 = env.world.agents
    for _ in range(2):
        _, rewards, *_ = env.step({"agent_0": 1, "agent_1": 4})
    d0, d1 = dist(a0, a1.goal_b), dist(a1, a0.goal_b)  # each one's goal is held by the other
    m = env.episode_metrics()
    assert m == {"final_dist_agent_0": pytest.approx(d0), "final_dist_agent_1": pytest.approx(d1),
                 "final_dist": pytest.approx((d0 + d1) / 2)}
    # mpe2 gives each agent, as its local part, the distance of the OTHER agent to the goal it sees.
    assert rewards["agent_0"] == pytest.approx(0.5 * -(d0 + d1) / 2 + 0.5 * -d1)
    assert rewards["agent_1"] == pytest.approx(0.5 * -(d0 + d1) / 2 + 0.5 * -d0)


def test_tag_touches_by_hand():
    env = envs.make("mpe-tag", backend="mpe2")
    env.reset(seed=7)
    w = env.world
    prey = env.prey()
    w.agents[0].state.p_pos = prey.state.p_pos + np.array([0.05, 0.0])  # in contact (< 0.125)
    touches = 0
    for _ in range(4):
        _, rewards, *_ = env.step(noop(env))
        now = sum(dist(adv, prey) < 0.125 for adv in w.agents if adv.adversary)
        touches += now
        assert set(rewards.values()) == {10.0 * now}
    assert touches >= 1
    assert env.episode_metrics() == {"touches": touches}


@pytest.mark.parametrize("backend", BACKENDS)
def test_metrics_reach_final_infos_and_vector_records(backend):
    env = envs.make("mpe-tag", backend=backend, max_cycles=5)
    env.reset(seed=8)
    while env.agents:
        *_, infos = env.step(noop(env))
    assert all(info == env.episode_metrics() for info in infos.values())
    vec = envs.make_vec("mpe-spread", 2, seed=0, backend=backend, local_ratio=0.0, max_cycles=5)
    vec.reset()
    for _ in range(5):
        step = vec.step(np.zeros((2, 3), np.int64))
    assert step.done.all() and step.truncated.all() and len(step.episodes) == 2
    for rec in step.episodes:
        # With a team reward of -min_dist_sum per step, counted once, the two must agree.
        assert rec["return"] == pytest.approx(-rec["min_dist_sum"] * rec["length"], rel=1e-5)
        assert rec["length"] == 5 and "collisions" in rec


# --- the prey ----------------------------------------------------------------------------------
def prey_obs(pos, predators, vel=(0.0, 0.0)):
    obstacles = [(5.0, 5.0), (-5.0, 5.0)]
    return np.array([*vel, *pos, *np.ravel(obstacles), *np.ravel(predators)], np.float32)


def test_scripted_prey_runs_from_the_nearest_predator_and_stays_inside():
    evade = EvadeNearestPredator()
    assert evade(prey_obs((0, 0), [(0.2, 0.0), (0.0, 0.9), (-0.7, -0.7)])) == 1  # flee to -x
    assert evade(prey_obs((0, 0), [(0.9, 0.0), (0.0, -0.3), (-0.7, -0.7)])) == 4  # flee to +y
    assert evade(prey_obs((0.98, 0.0), [(-0.5, 0.0), (0.0, 0.9), (0.0, -0.9)])) == 1  # turn back in
    assert evade(prey_obs((0.0, -0.99), [(0.3, 0.3), (0.9, 0.9), (0.9, -0.9)])) == 4
    # It looks where its momentum carries it: inside now, but coasting out at full speed.
    chased = [(-0.5, 0.0), (0.0, 0.9), (0.0, -0.9)]
    assert evade(prey_obs((0.45, 0.0), chased)) == 2
    assert evade(prey_obs((0.45, 0.0), chased, vel=(1.3, 0.0))) == 1


def test_custom_prey_policy_drives_the_hidden_prey():
    seen = []

    def go_right(obs):
        seen.append(obs.copy())
        return 2

    env = envs.make("mpe-tag", prey_policy=go_right)  # a callable: the default falls back to mpe2
    env.reset(seed=9)
    w = env.world
    apart = [(-0.8, -0.8), (-0.8, 0.8), (0.8, -0.8), (0.0, 0.0), (0.8, 0.8), (0.0, -0.8)]  # prey at 0, 0
    for entity, p in zip(w.agents + w.landmarks, apart):
        entity.state.p_pos = np.array(p, float)
    before = env.raw.observe("agent_0")
    env.step(noop(env))
    assert len(seen) == 1 and seen[0].shape == (14,)
    np.testing.assert_array_equal(seen[0], before)
    np.testing.assert_allclose(env.prey().state.p_vel, [0.4, 0.0], atol=1e-6)  # accel 4 * dt 0.1

    env = envs.make("mpe-tag", prey_policy=lambda obs: 7)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"agent_0.*0\.\.4"):
        env.step(noop(env))


# --- bad actions ---------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bad,pattern", [
    ({"agent_0": 5, "agent_1": 0}, r"action 5 for agent agent_0 is out of range; valid actions are 0\.\.4"),
    ({"agent_0": -1, "agent_1": 0}, r"agent_0.*0\.\.4"),
    ({"agent_0": 1.0, "agent_1": 0}, r"agent_0 must be one integer in 0\.\.4"),
    ({"agent_0": np.array([1, 2]), "agent_1": 0}, r"agent_0 must be one integer"),
    ({"agent_0": True, "agent_1": 0}, r"agent_0 must be one integer"),
    ({"agent_0": 0, "agent_1": 0, "intruder": 0}, r"unknown agent.*intruder"),
    ({"agent_0": 0}, r"no action for live agent agent_1"),
])
def test_bad_actions_raise_naming_agent_and_range(bad, pattern, backend):
    env = envs.make("mpe-reference", backend=backend)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=pattern):
        env.step(bad)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_speaker_action_and_bad_batches(backend):
    env = envs.make("mpe-speaker-listener", backend=backend)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"speaker_0.*0\.\.0"):
        env.step({"speaker_0": 1, "listener_0": 0})
    vec = envs.make_vec("mpe-speaker-listener", 2, seed=0, backend=backend)
    vec.reset()
    with pytest.raises(ValueError, match=r"speaker_0.*0\.\.0"):
        vec.step(np.array([[0, 0], [1, 0]]))
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 3), np.int64))
    with pytest.raises(ValueError, match="integers"):
        vec.step(np.zeros((2, 2)))


# --- vectorized form == single env -------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", NAMES)
def test_vectorized_matches_single_envs(name, backend):
    num, seed, cycles = 3, 20, 4
    vec = envs.make_vec(name, num, seed=seed, backend=backend, max_cycles=cycles)
    singles = [envs.make(name, backend=backend, max_cycles=cycles) for _ in range(num)]
    first = vec.reset()
    obs = [s.reset(seed=seed + b)[0] for b, s in enumerate(singles)]
    rng = np.random.default_rng(1)

    def check(step_obs, obs):
        for b in range(num):
            for j, a in enumerate(vec.agent_names):
                n = obs[b][a].size
                np.testing.assert_array_equal(step_obs[b, j, :n], obs[b][a])
                assert not step_obs[b, j, n:].any()

    check(first.obs, obs)
    records, vec_records = [], []
    for _ in range(2 * cycles + 1):  # across an auto-reset
        actions = rng.integers(0, np.array(vec.num_actions)[None, :], size=(num, vec.num_agents))
        step = vec.step(actions)
        for b, s in enumerate(singles):
            o, r, term, trunc, infos = s.step({a: int(actions[b, j]) for j, a in enumerate(vec.agent_names)})
            assert [r[a] for a in vec.agent_names] == pytest.approx(step.rewards[b].tolist())
            assert step.done[b] == (not s.agents)
            if not s.agents:
                records.append(infos[vec.agent_names[0]])
                o, _ = s.reset()
            obs[b] = o
        np.testing.assert_array_equal(vec.state(), np.stack([s.state() for s in singles]))
        check(step.obs, obs)
        vec_records += step.episodes
    # The vector's episode records carry the singles' final metrics (same episodes, same order).
    assert len(vec_records) == len(records) == 2 * num
    for rec, info in zip(vec_records, records):
        assert {k: rec[k] for k in info} == info
