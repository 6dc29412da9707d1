"""The batched env's numpy core (a3c2/baselines/team_arrays.py) against B FixedTeamEnv copies, the
single-env view it batches, step for step through resets on every native env. No torch, no
TorchRL: this runs where the "baselines" extra is not installed."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from a3c2.baselines.fixed_team import EpisodeSink, FixedTeamEnv
from a3c2.baselines.team_arrays import TeamArrays, role_groups

# Short episodes, so 60 steps cross several resets in every copy.
SHORT = {"hidden-reward": {"search_limit": 8, "gather_limit": 4}, "traffic": {"step_limit": 40},
         "pursuit": {"step_limit": 15}, "navigation": {"step_limit": 10}, "mpe-spread": {"max_cycles": 9},
         "mpe-speaker-listener": {"max_cycles": 9}, "mpe-reference": {"max_cycles": 9}, "mpe-tag": {"max_cycles": 9},
         "mpe-tag-duel": {"max_cycles": 9}}
B, SEED = 3, 11


def single_copies(name: str, sink: EpisodeSink) -> list[FixedTeamEnv]:
    copies = [FixedTeamEnv(envs.make(name, **SHORT[name]), pad_team=name == "traffic", continuous_actions=False,
                           sink=sink, copy=b) for b in range(B)]
    for b, env in enumerate(copies):
        env.reset(seed=SEED + b)  # as TorchRL's wrapper does when it is built with seed SEED + b
    return copies


def per_group(team: TeamArrays, values: dict) -> dict[str, np.ndarray]:
    """{agent: array} of one copy as the batched view's {group: [n, ...]}."""
    return {g.name: np.stack([np.asarray(values[a]) for a in g.agent_names]) for g in team.groups}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_team_arrays_step_as_fixed_team_copies_do(name):
    sinks = EpisodeSink(), EpisodeSink()
    singles = single_copies(name, sinks[0])
    team = TeamArrays(envs.native_core(name, B, **SHORT[name]), pad_team=name == "traffic", sink=sinks[1])
    team.reset(np.arange(B), [SEED + b for b in range(B)])
    starts = [env.reset() for env in singles]  # both routes then start with a reset that continues the generator
    team.reset(np.arange(B))
    first = team.current()
    for b, (obs, _) in enumerate(starts):
        for g, value in per_group(team, obs).items():
            np.testing.assert_array_equal(first.obs[g][b], value)
    rng = np.random.default_rng(5)
    names = team.core.agent_names
    ends = 0
    for t in range(60):
        actions = np.stack([rng.integers(0, team.core.num_actions) for _ in range(B)])
        step = team.step(actions)
        for b, env in enumerate(singles):
            obs, rewards, terms, truncs, infos = env.step({a: int(actions[b, j]) for j, a in enumerate(names)})
            for g in team.groups:
                np.testing.assert_array_equal(step.obs[g.name][b], per_group(team, obs)[g.name], err_msg=f"{t} {g}")
                np.testing.assert_array_equal(step.rewards[g.name][b],
                                              per_group(team, rewards)[g.name].astype(np.float32))
                if step.masks is not None:
                    masks = {a: i["action_mask"] for a, i in infos.items()}
                    np.testing.assert_array_equal(step.masks[g.name][b], per_group(team, masks)[g.name])
            assert step.terminated[b] == all(terms.values()) and step.truncated[b] == all(truncs.values())
            if not env.agents:  # the episode ended: each route starts the next from the copy's own generator
                env.reset()
        finished = np.flatnonzero(step.terminated | step.truncated)
        team.reset(finished)
        ends += finished.size
    assert ends >= B
    assert sinks[0].agent_steps == sinks[1].agent_steps > 0
    order = lambda episodes: sorted(episodes, key=lambda e: (e["env"], e["length"], round(e["return"], 6)))  # noqa: E731
    assert len(sinks[0].episodes) == len(sinks[1].episodes) == ends
    for single, batched in zip(order(sinks[0].episodes), order(sinks[1].episodes)):
        assert batched == pytest.approx(single, rel=1e-12, abs=1e-12)


def test_agents_are_grouped_by_role_in_order():
    groups = role_groups(envs.native_core("mpe-speaker-listener", 2))
    assert [(g.name, g.agents) for g in groups] == [("speaker", (0,)), ("listener", (1,))]
    duel = role_groups(envs.native_core("mpe-tag-duel", 1))
    assert [(g.name, len(g.agents)) for g in duel] == [("adversary", 3), ("prey", 1)]


def test_an_env_without_a_native_core_says_so():
    assert envs.has_native_core("hidden-reward")
    assert not envs.has_native_core("tests.own_env_fixture:make_env")
    with pytest.raises(ValueError, match="no native core"):
        envs.native_core("tests.own_env_fixture:make_env", 2)
