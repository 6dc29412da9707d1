"""The optional parts of the environment contract (envs/contract.py), read the same everywhere."""

from __future__ import annotations

import numpy as np

import envs
from envs import contract


class Bare:
    """A ParallelEnv's attributes that a3c2 reads, and none of the optional ones."""

    possible_agents = ["a", "b"]


class Refusing(Bare):
    has_graph = True  # without communication_graph() this restricts nothing
    graph_roles = 3

    def state(self):
        raise NotImplementedError


def test_a_bare_env_gets_every_default():
    for env in (Bare(), Refusing()):
        assert contract.roles(env, 2) == ("agent", "agent")
        assert not contract.restricts_hearing(env) and contract.graph_roles(env) == 0
        assert not contract.shared_reward(env) and contract.state_dim(env) == 0
        assert contract.episode_metrics(env) == {}
    assert contract.episode_metrics(Bare(), {"a": {}, "b": {"hits": 2}}) == {"hits": 2}


def test_a_native_env_declares_its_own():
    traffic = envs.make("traffic")
    traffic.reset(seed=0)
    assert contract.restricts_hearing(traffic) and contract.graph_roles(traffic) == 3
    assert contract.state_dim(traffic) == np.asarray(traffic.state()).size > 0
    speaker = envs.make("mpe-speaker-listener")
    speaker.reset(seed=0)
    assert contract.roles(speaker, 2) == ("speaker", "listener") and contract.shared_reward(speaker)
    assert set(contract.episode_metrics(speaker)) >= {"final_dist", "reached"}
    hidden = envs.make("hidden-reward")
    assert not contract.restricts_hearing(hidden) and contract.graph_roles(hidden) == 0
