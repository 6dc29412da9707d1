"""Hidden Reward and Navigation: the rules on hand-built situations, API, seeding, vectorization."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs
from envs.poc.hidden_reward import HiddenRewardCore
from envs.poc.navigation import NavigationCore
from envs.scripted_teams import HiddenRewardSearchTeam

STAY, UP, RIGHT = 4, 0, 2


@pytest.mark.parametrize("name", ["hidden-reward", "navigation"])
def test_pettingzoo_api_and_seeding(name):
    parallel_api_test(envs.make(name), num_cycles=200)
    parallel_seed_test(lambda: envs.make(name))


def hidden(num_envs=1):
    core = HiddenRewardCore(num_envs)
    core.reset_copies(np.arange(num_envs), seeds=list(range(num_envs)))
    return core


def test_hidden_reward_counts_agents_on_the_cell():
    core = hidden()
    core.goal[0] = [2, 2]
    core.pos[0] = [[2, 1], [2, 1], [1, 2], [0, 0]]
    # Agents 0 and 1 move up onto the cell, agent 2 moves right onto it, agent 3 stays away.
    r = core.step(np.array([[UP, UP, RIGHT, STAY]]))
    assert r.rewards[0].tolist() == [3.0, 3.0, 3.0, 0.0]
    obs = core.observe()[0]
    assert obs[:, 0].tolist() == [1.0, 1.0, 1.0, 0.0]
    assert obs[3, 1:].tolist() == [0.0, 0.0]


def test_hidden_reward_onehot_position_is_the_same_cell_spelled_out():
    raw, onehot = hidden(), HiddenRewardCore(1, position="onehot")
    onehot.reset_copies(np.arange(1), seeds=[0])
    for core in (raw, onehot):
        core.goal[0] = [2, 2]
        core.pos[0] = [[2, 2], [4, 0], [0, 3], [1, 1]]
    obs = onehot.observe()[0]
    assert obs.shape == (4, 11) and onehot.obs_dims == (11,) * 4
    # agent 0 on the cell at (2, 2); agent 1 at x = 4, y = 0
    assert obs[0].tolist() == [1.0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0]
    assert obs[1].tolist() == [0.0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0]
    np.testing.assert_array_equal(onehot.cell_observation(), raw.observe())
    # the same moves, rewards and end in both encodings
    for actions in ([[UP, STAY, RIGHT, RIGHT]], [[STAY, UP, UP, STAY]]):
        a, b = raw.step(np.array(actions)), onehot.step(np.array(actions))
        np.testing.assert_array_equal(a.rewards, b.rewards)
        np.testing.assert_array_equal(a.done, b.done)
    np.testing.assert_array_equal(raw.pos, onehot.pos)


def test_hidden_reward_refuses_an_unknown_position_encoding():
    with pytest.raises(ValueError, match="raw, onehot"):
        HiddenRewardCore(1, position="polar")


def test_hidden_reward_draws_the_cell_then_the_agents_from_each_copy_s_seed():
    core = HiddenRewardCore(num_envs=3, num_agents=4, size=5)
    core.reset_copies(np.arange(3), [7, 8, 9])
    for b, seed in enumerate([7, 8, 9]):
        rng = np.random.default_rng(seed)
        np.testing.assert_array_equal(core.goal[b], rng.integers(0, 5, 2))
        np.testing.assert_array_equal(core.pos[b], rng.integers(0, 5, (4, 2)))


def test_hidden_reward_moves_wrap_around_the_torus():
    core = hidden()
    core.goal[0] = [4, 4]
    core.pos[0] = [[0, 4], [4, 0], [0, 0], [2, 2]]
    core.step(np.array([[UP, 3, 1, STAY]]))  # up from y=4, left from x=4, down from y=0
    assert core.pos[0].tolist() == [[0, 0], [3, 0], [0, 4], [2, 2]]


def run_until_done(core, actions):
    steps = 0
    while True:
        steps += 1
        if core.step(actions).done[0]:
            return steps


def test_hidden_reward_times_out_after_16_steps_when_nobody_finds_the_cell():
    core = hidden()
    core.goal[0] = [4, 4]
    core.pos[0] = [[0, 0]] * 4
    assert run_until_done(core, np.full((1, 4), STAY)) == 16  # ends at t = 15 (3 * size)


def test_hidden_reward_ends_7_5_steps_after_the_first_find():
    core = hidden()
    core.goal[0] = [0, 1]
    core.pos[0] = [[0, 0]] * 4
    core.step(np.full((1, 4), STAY))  # t=0, t=1, t=2: nobody there
    core.step(np.full((1, 4), STAY))
    r = core.step(np.array([[UP, STAY, STAY, STAY]]))  # found at t_f = 2
    assert not r.done[0] and r.rewards[0, 0] == 1.0
    # Ends at the first t >= t_f + 7.5, i.e. t = 10: eight more steps (t = 3..10).
    assert run_until_done(core, np.full((1, 4), STAY)) == 8


def test_hidden_reward_episode_lengths_span_9_to_24():
    vec = envs.make_vec("hidden-reward", 64, seed=0)
    vec.reset()
    rng = np.random.default_rng(0)
    lengths = []
    for _ in range(600):
        lengths += [e["length"] for e in vec.step(rng.integers(0, 5, (64, 4))).episodes]
    assert min(lengths) == 9 and max(lengths) == 24


def nav():
    core = NavigationCore(1)
    core.reset_copies(np.array([0]), seeds=[0])
    return core


def test_navigation_beacon_reward_at_the_last_step_only():
    core = nav()
    core.beacons[0] = [[0, 0], [14, 14]]
    core.pos[0] = [[0, 2], [10, 10]]
    r = core.step(np.full((1, 2), STAY))
    assert not r.done[0] and r.rewards[0].tolist() == [0.0, 0.0]
    for _ in range(29):
        r = core.step(np.full((1, 2), STAY))
        assert not r.done[0]
    r = core.step(np.full((1, 2), STAY))  # t = 30: the 31st step ends it
    assert r.done[0]
    # Beacon (0,0): closest agent at distance 2; beacon (14,14): distance 8 (not wrapped).
    expected = (7.5 - 2) / 7.5 + (7.5 - 8) / 7.5
    assert r.rewards[0].tolist() == pytest.approx([expected, expected])


@pytest.mark.parametrize("floor, far_term", [(True, -1.0), (False, (7.5 - 24) / 7.5)])
def test_navigation_far_beacon_term_is_floored_as_in_the_reference(floor, far_term):
    core = NavigationCore(1, floor=floor)
    core.reset_copies(np.array([0]), seeds=[0])
    core.beacons[0] = [[0, 0], [14, 14]]
    core.pos[0] = [[0, 0], [2, 2]]  # beacon (14, 14) is 24 cells away from both (not wrapped)
    core.t[0] = core.step_limit
    r = core.step(np.full((1, 2), STAY))
    assert r.done[0] and r.rewards[0, 0] == pytest.approx(1.0 + far_term)


def test_navigation_ends_when_every_beacon_is_covered():
    core = nav()
    core.beacons[0] = [[3, 3], [5, 5]]
    core.pos[0] = [[3, 2], [5, 5]]
    r = core.step(np.array([[UP, STAY]]))
    assert r.done[0] and r.rewards[0].tolist() == pytest.approx([2.0, 2.0])


def test_navigation_starts_on_distinct_cells():
    core = NavigationCore(200, num_agents=3, size=4)
    core.reset_copies(np.arange(200), seeds=list(range(200)))
    cells = np.concatenate([core.beacons, core.pos], axis=1)
    flat = cells[..., 0] * 4 + cells[..., 1]
    assert all(len(set(row)) == 6 for row in flat.tolist())


@pytest.mark.parametrize("name", ["hidden-reward", "navigation"])
def test_single_and_vectorized_forms_match(name):
    b, seed = 3, 11
    vec = envs.make_vec(name, b, seed=seed)
    first = vec.reset()
    singles = [envs.make(name) for _ in range(b)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(80):
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(np.stack([obs[i][a] for a in env.possible_agents]), first.obs[i])
        actions = rng.integers(0, 5, (b, vec.num_agents))
        first = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, term, trunc, _ = env.step({a: int(actions[i, j]) for j, a in enumerate(env.possible_agents)})
            assert [r[a] for a in env.possible_agents] == first.rewards[i].tolist()
            assert all(term.values()) == bool(first.done[i])
            obs[i] = o
            if first.done[i]:
                obs[i] = env.reset()[0]  # the vectorized copy continues its own RNG stream too
                resets += 1
    assert resets > 0


@pytest.mark.parametrize("name", envs.names())
def test_wrong_actions_are_refused_with_the_agent_and_range(name):
    env = envs.make(name)
    env.reset(seed=0)
    agent = env.agents[0]
    n = env.action_space(agent).n
    good = {a: 0 for a in env.agents}
    with pytest.raises(ValueError, match=rf"{agent}.*0\.\.{n - 1}"):
        env.step({**good, agent: n})
    with pytest.raises(ValueError, match=agent):
        env.step({**good, agent: -1})
    with pytest.raises(ValueError, match="nobody"):
        env.step({**good, "nobody": 0})
    with pytest.raises(ValueError, match=agent):
        env.step({**good, agent: np.array([0, 1])})
    vec = envs.make_vec(name, 2, seed=0)
    vec.reset()
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, vec.num_agents), np.int64))
    bad = np.zeros((2, vec.num_agents), np.int64)
    bad[1, 0] = vec.num_actions[0]
    with pytest.raises(ValueError, match=rf"{vec.agent_names[0]}.*0\.\.{vec.num_actions[0] - 1}"):
        vec.step(bad)
    vec.close()


def test_cli_envs_lists_every_environment():
    from click.testing import CliRunner

    from a3c2.cli import main

    out = CliRunner().invoke(main, ["envs"]).output
    for name in envs.names():
        assert name in out
    assert "agent_0(obs 3, act 5)" in out


def test_the_scripted_team_plays_alike_in_either_position_encoding():
    cores = [HiddenRewardCore(16, position=p) for p in ("raw", "onehot")]
    for core in cores:
        core.reset_copies(np.arange(16), seeds=list(range(100, 116)))
    teams = [HiddenRewardSearchTeam(core) for core in cores]
    total = np.zeros(2)
    for _ in range(20):
        actions = [team(core) for team, core in zip(teams, cores)]
        np.testing.assert_array_equal(actions[0], actions[1])
        total += [core.step(a).rewards.sum() for core, a in zip(cores, actions)]
    assert total[0] == total[1] > 0
