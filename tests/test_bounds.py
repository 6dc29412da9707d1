"""Reference bounds: each oracle on a hand-built state, oracles against the random policy, the
episode-fair loop and `a3c2 bounds`."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from click.testing import CliRunner

import envs
from a3c2.cli import main
from a3c2.tools.policy_bounds import measure, policy_episodes
from envs.mpe.reference_native import ReferenceCore
from envs.mpe.speaker_listener_native import SpeakerListenerCore
from envs.mpe.spread_native import SpreadCore
from envs.mpe.tag_native import TagCore
from envs.oracles import ORACLES, oracle_for
from envs.poc.hidden_reward import HiddenRewardCore
from envs.poc.navigation import NavigationCore
from envs.poc.oracles import LEFT, RIGHT, STAY, UP, best_assignment
from envs.poc.pursuit import PursuitCore
from envs.poc.traffic import DRIVING, GO, STOP, TrafficCore
from envs.poc.traffic import LEFT as GONE
from envs.random_policy import random_policy

EAST, SOUTH = 0, 1
NOOP, MINUS_X, PLUS_X, MINUS_Y, PLUS_Y = range(5)  # mpe2's moves


def test_every_environment_has_an_oracle():
    assert sorted(ORACLES) == sorted(envs.names())
    with pytest.raises(envs.UnknownEnvError):
        oracle_for("nope")


# --- each oracle on a hand-built state ----------------------------------------------------------
def test_hidden_reward_agents_wait_next_to_the_cell_and_step_in_together():
    core = HiddenRewardCore(num_envs=1)
    core.reset_copies(np.array([0]), [0])
    core.goal[0] = (2, 2)
    core.pos[0] = [(2, 2), (2, 3), (0, 0), (4, 2)]  # on the cell, next to it, 4 away, 2 away (-x)
    actions = ORACLES["hidden-reward"](core)
    assert actions[0].tolist() == [RIGHT, STAY, RIGHT, LEFT]  # step off; wait; walk; walk the short way
    total, done = 0.0, False
    while not done:
        result = core.step(ORACLES["hidden-reward"](core))
        total += result.rewards.sum()
        done = bool(result.done[0])
    # The first find is all four at once, then every step of the gathering window pays 4 x 4.
    assert core.found_at[0] >= 2 and total == 16 * 9


def test_navigation_takes_the_assignment_with_the_least_summed_distance():
    core = NavigationCore(num_envs=1)
    core.reset_copies(np.array([0]), [0])
    core.pos[0] = [(0, 0), (5, 0)]
    core.beacons[0] = [(4, 0), (1, 0)]  # the nearest beacon of agent 0 is beacon 1, of agent 1 beacon 0
    assert ORACLES["navigation"](core)[0].tolist() == [RIGHT, LEFT]
    core.pos[0] = [(0, 0), (7, 7)]
    core.beacons[0] = [(14, 0), (7, 9)]  # beacon 0 is one step away the other way round the torus
    assert ORACLES["navigation"](core)[0].tolist() == [LEFT, UP]


def test_best_assignment_is_the_optimal_permutation_not_the_greedy_one():
    cost = np.array([[[1, 2, 9], [1, 9, 9], [9, 9, 1]]], float)  # greedy row by row: 1 + 9 + 1
    assert best_assignment(cost)[0].tolist() == [1, 0, 2]  # 2 + 1 + 1
    assert best_assignment(np.array([[[3.0, 1.0, 2.0]]]))[0].tolist() == [1]  # one agent, three targets
    assert sorted(best_assignment(np.array([[[5.0], [1.0], [3.0]]]))[0].tolist()) == [-1, -1, 0]


def _traffic(cars):
    """A TrafficCore whose only cars are ``cars`` {j: (x, y, heading, turn)}, all driving."""
    core = TrafficCore(num_envs=1)
    core.reset_copies(np.array([0]), [0])
    core.status[0], core.pos[0] = GONE, 30
    for j, (x, y, heading, turn) in cars.items():
        core.pos[0, j], core.heading[0, j], core.status[0, j] = (x, y), heading, DRIVING
        core.turns[0, j] = turn
    core.sync_occupancy()
    return core


@pytest.mark.parametrize("east, south", [(0, 1), (1, 0)])
def test_traffic_stops_a_car_whose_exit_the_crossing_car_with_priority_takes(east, south):
    # At intersection (5, 5) the east car going straight and the south car turning east both
    # aim at (6, 5); the lower index has priority.
    core = _traffic({east: (4, 5, EAST, False), south: (5, 4, SOUTH, True)})
    actions = ORACLES["traffic"](core)
    winner, loser = min(east, south), max(east, south)
    assert actions[0, winner] == GO and actions[0, loser] == STOP
    result = core.step(actions)
    assert result.rewards[0, winner] == pytest.approx(0.1) and result.rewards[0, loser] == -0.5
    assert core.episode_metrics(0)["crashes"] == 0


def test_traffic_goes_into_a_cell_its_occupant_leaves_and_stops_behind_a_stopped_car():
    core = _traffic({0: (3, 5, EAST, False), 1: (4, 5, EAST, False), 2: (10, 5, EAST, False)})
    assert ORACLES["traffic"](core)[0, :3].tolist() == [GO, GO, GO]  # the line moves together
    # Car 4 must give way at (8, 5) to car 0 turning into (9, 5); then car 3 on the exit behind
    # it, car 2 whose exit car 3 holds and car 1 behind car 2 can only stop.
    core = _traffic({0: (8, 4, SOUTH, True), 1: (3, 5, EAST, False), 2: (4, 5, EAST, False),
                     3: (6, 5, EAST, False), 4: (7, 5, EAST, False)})
    actions = ORACLES["traffic"](core)
    assert actions[0, :5].tolist() == [GO, STOP, STOP, STOP, STOP]
    result = core.step(actions)
    assert core.pos[0, 0].tolist() == [9, 5] and (result.rewards[0, 1:5] == -0.5).all()
    assert core.episode_metrics(0)["crashes"] == 0


def test_pursuit_steps_onto_an_adjacent_prey():
    core = PursuitCore(num_envs=1, num_agents=3)
    core.reset_copies(np.array([0]), [0])
    core.pred[0] = [(5, 5), (12, 12), (0, 10)]
    core.prey[0] = [(5, 6), (14, 2), (9, 0), (2, 14)]
    core.prey_alive[0] = True
    actions = ORACLES["pursuit"](core)
    assert actions[0, 0] == UP
    core.step(actions)
    assert not core.prey_alive[0, 0] and core.captured[0] == 1 and core.collisions[0] == 0


def _at_rest(core, entity: int, xy) -> None:
    core.pos[entity, :, 0] = xy
    core.vel[entity, :, 0] = 0.0


def test_mpe_steering_pushes_towards_the_target_and_brakes_before_it():
    core = SpeakerListenerCore(num_envs=1)
    core.goal[0] = 0
    for lm, xy in zip((2, 3, 4), [(0.0, 0.0), (5.0, 5.0), (-5.0, 5.0)]):
        _at_rest(core, lm, xy)
    _at_rest(core, 1, (-1.0, 0.0))
    assert ORACLES["mpe-speaker-listener"](core)[0].tolist() == [0, PLUS_X]  # the speaker says nothing
    core.vel[1, :, 0] = (1.0, 0.0)  # fast, 0.1 before the goal: push back
    core.pos[1, :, 0] = (-0.1, 0.0)
    assert ORACLES["mpe-speaker-listener"](core)[0, 1] == MINUS_X


def test_mpe_reference_agents_steer_to_the_goal_the_other_sees():
    core = ReferenceCore(num_envs=1)
    core.goal[:, 0] = (2, 0)  # agent 0 must reach the other's goal_b, landmark 0; agent 1 landmark 2
    for e, xy in zip(range(5), [(0.0, 0.0), (0.5, 0.5), (0.8, 0.0), (-0.8, 0.0), (0.5, -0.4)]):
        _at_rest(core, e, xy)
    assert ORACLES["mpe-reference"](core)[0].tolist() == [PLUS_X, MINUS_Y]


def test_mpe_spread_agents_take_the_best_landmarks_and_keep_apart():
    core = SpreadCore(num_envs=1, reward="team_sum")
    for e, xy in enumerate([(-0.6, 0.0), (0.0, 0.0), (0.6, 0.0), (0.0, -0.7), (-0.6, 0.7), (0.6, 0.7)]):
        _at_rest(core, e, xy)
    assert ORACLES["mpe-spread"](core)[0].tolist() == [PLUS_Y, MINUS_Y, PLUS_Y]
    for _ in range(25):
        core.step(ORACLES["mpe-spread"](core))
    assert core._closest()[:, 0].max() < 0.1
    assert core.episodes_metrics(np.array([0]))[0]["collisions"] == 0


def test_mpe_tag_predator_chases_the_prey():
    core = TagCore(num_envs=1, num_adversaries=1, num_obstacles=0)
    _at_rest(core, 0, (-0.3, 0.0))
    _at_rest(core, 1, (0.0, 0.0))  # the prey flees along +x
    assert ORACLES["mpe-tag"](core)[0].tolist() == [PLUS_X]


# --- oracles against the random policy --------------------------------------------------------
# (env, kwargs, episodes, key metric, oracle at least / at most)
CLEAR_MARGIN = [
    ("hidden-reward", {}, 32, "env/found", 1.0),
    ("navigation", {}, 32, "env/covered", 2.0),
    ("traffic", {}, 32, "env/crashes", 0.0),
    ("pursuit", {"num_agents": 3}, 16, "env/prey_captured", 3.5),
    ("mpe-spread", {"reward": "team_sum"}, 32, "env/min_dist_sum", 0.8),
    ("mpe-speaker-listener", {}, 32, "env/reached", 0.9),
    ("mpe-reference", {}, 32, "env/final_dist", 0.1),
    ("mpe-tag", {}, 16, "env/touches", 6.0),
]
LOWER_IS_BETTER = {"env/crashes", "env/min_dist_sum", "env/final_dist"}


@pytest.mark.parametrize("name, kwargs, episodes, metric, bound", CLEAR_MARGIN)
def test_oracle_beats_random_clearly(name, kwargs, episodes, metric, bound):
    rand = measure(name, "random", episodes, seed=3, **kwargs)
    oracle = measure(name, "oracle", episodes, seed=3, **kwargs)
    spread = max(rand["return_std"], 1e-6)
    assert oracle["return_mean"] > rand["return_mean"] + spread, (rand, oracle)
    if metric in LOWER_IS_BETTER:
        assert oracle[metric] <= bound < rand[metric]
    else:
        assert oracle[metric] >= bound > rand[metric]


# --- the episode-fair loop and the random policy ----------------------------------------------
def test_every_copy_contributes_the_same_number_of_episodes():
    finished = policy_episodes("hidden-reward", "random", 48, seed=1, num_envs=8)
    assert len(finished) == 48 and set(Counter(ep["env"] for ep in finished).values()) == {6}
    assert len(policy_episodes("hidden-reward", "random", 5, seed=1, num_envs=16)) == 5  # B = min(16, N)


def test_random_policy_samples_each_agents_valid_actions_uniformly():
    vec = envs.make_vec("mpe-speaker-listener", 64, seed=0)  # the speaker has 1 action, the listener 5
    act = random_policy(vec, seed=0)
    actions = np.concatenate([act(vec) for _ in range(50)])
    assert (actions[:, 0] == 0).all()
    counts = np.bincount(actions[:, 1], minlength=5)
    assert counts.size == 5 and counts.min() > 0.8 * len(actions) / 5


# --- a3c2 bounds ---------------------------------------------------------------------------------
def test_bounds_command_prints_both_policies_as_eval_does():
    res = CliRunner().invoke(main, ["bounds", "--preset", "navigation", "--episodes", "20", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert set(out) == {"random", "oracle"}
    for policy, result in out.items():
        assert result["policy"] == policy and result["episodes"] == 20 and result["env"] == "navigation"
        assert {"return_mean", "return_std", "length_mean", "env/covered", "env/final_reward"} <= set(result)
    assert out["oracle"]["return_mean"] == pytest.approx(2.0) and out["random"]["return_mean"] < 1.0


def test_bounds_takes_the_presets_env_arguments():
    res = CliRunner().invoke(main, ["bounds", "--preset", "pursuit", "--episodes", "2", "--policy", "random",
                                    "--env-arg", "step_limit=5", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["random"]["length_mean"] == 5


@pytest.mark.parametrize("args, needle", [
    (["--env", "nope"], "unknown environment"),
    (["--preset", "nope"], "unknown preset"),
    ([], "exactly one of --preset and --env"),
    (["--preset", "navigation", "--env", "navigation"], "exactly one of --preset and --env"),
    (["--env", "navigation", "--env-arg", "size=0"], "navigation"),
    (["--env", "mpe-tag", "--env-arg", "backend=mpe2", "--policy", "oracle"], "no oracle"),
    (["--env", "navigation", "--policy", "scripted"], "no scripted"),
    (["--env", "mpe-spread", "--env-arg", "continuous_actions=true", "--policy", "oracle"], "no oracle"),
])
def test_bounds_user_errors_are_one_line_and_exit_2(args, needle):
    res = CliRunner().invoke(main, ["bounds", *args, "--episodes", "2"])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0]


def test_bounds_of_a_box_env_is_its_random_policy():
    # The scripted policies choose Discrete moves: on mpe-spread's Box actions only random runs.
    res = CliRunner().invoke(main, ["bounds", "--env", "mpe-spread", "--env-arg", "continuous_actions=true",
                                    "--episodes", "4", "--json"])
    assert res.exit_code == 0, res.output
    assert list(json.loads(res.stdout)) == ["random"]
