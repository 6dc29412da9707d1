"""Seeding every possible agent's spaces from the environment's seed.

PettingZoo's seed test (and any user who calls ``reset(seed=s)``) expects ``action_space(a)
.sample()`` to be reproducible for every agent, including one that joins after ``reset`` (a
traffic car entering the map), whose space nobody else seeds. ``reset(seed=s)`` therefore seeds
all of them, each from its own child of ``SeedSequence([s, j])`` so that no two agents' streams
are shifted copies of each other.
"""

from __future__ import annotations

import numpy as np


def seed_agent_spaces(env, seed: int) -> None:
    """Seed the action and observation space of every agent in ``env.possible_agents``."""
    for j, agent in enumerate(env.possible_agents):
        action_seed, observation_seed = np.random.SeedSequence([int(seed), j]).generate_state(2)
        env.action_space(agent).seed(int(action_seed))
        env.observation_space(agent).seed(int(observation_seed))
