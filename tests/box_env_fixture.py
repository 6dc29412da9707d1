"""A small PettingZoo ParallelEnv with Box (continuous) actions, where the channel matters.

Echo: each episode draws a target in [-1, 1]^2 for each of two agents; an agent observes its own
target and must act (a Box(-1, 1, (2,))) the target of the other agent. Both are paid the same team
reward each step: minus the mean squared error of the two guesses (``shared_reward``: counted once
in the return). A message sent at step t arrives at t + 1, so from step 1 on a team that talks can
be exact; a silent team's best is to act 0 (an expected error of 1/3 a step), a uniformly random one
errs 2/3 a step. Over ``length`` steps: random about -0.67 x length, silent -0.33 x length, a
perfect talking team -0.33 (its step 0 only). ``unbounded``: the actions are in all of R^2 instead
(the bounds a Kumaraswamy head needs are missing).
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

AGENTS = ("echo_0", "echo_1")
DIM = 2


class Echo(ParallelEnv):
    metadata = {"render_modes": [], "name": "echo"}
    shared_reward = True

    def __init__(self, length: int = 5, unbounded: bool = False):
        self.length = length
        self.bound = np.inf if unbounded else 1.0
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.rng = np.random.default_rng()
        self.targets = np.zeros((2, DIM), np.float32)
        self.t = 0

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Box(-1.0, 1.0, (DIM,), np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Box(-self.bound, self.bound, (DIM,), np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.targets = self.rng.uniform(-1.0, 1.0, (2, DIM)).astype(np.float32)
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: self.targets[i].copy() for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions):
        guesses = np.stack([np.asarray(actions[a], np.float32) for a in AGENTS])
        reward = -float(np.mean((guesses - self.targets[::-1]) ** 2))
        self.t += 1
        over = self.t >= self.length
        obs = {a: self.targets[i].copy() for i, a in enumerate(AGENTS)}
        rewards = {a: reward for a in AGENTS}
        terms = {a: False for a in AGENTS}
        truncs = {a: over for a in AGENTS}
        self.agents = [] if over else list(AGENTS)
        return obs, rewards, terms, truncs, {a: {} for a in AGENTS}

    def state(self):
        return self.targets.ravel().copy()


def make(**kwargs) -> Echo:
    return Echo(**kwargs)
