"""POC Hidden Reward: J agents on a toroidal grid look for one hidden cell and gather on it.

Spaces, reward and end: docs/ENVIRONMENTS.md, "hidden-reward".
"""

from __future__ import annotations

import numpy as np

from envs.core import BatchedCore, StepResult
from envs.poc.grid_moves import NUM_MOVES, move_toroidal

# How a position is observed: "raw", the paper's two integer coordinates; "onehot", each coordinate
# as a one-hot of `size` entries. The same information: what changes is whether a small actor must
# build the torus's geometry (which way round is shorter) out of two raw integers, or can read it.
POSITIONS = ("raw", "onehot")


class HiddenRewardCore(BatchedCore):
    name = "hidden-reward"
    obs_low, obs_high = 0.0, np.inf

    def __init__(self, num_envs: int = 1, num_agents: int = 4, size: int = 5,
                 search_limit: float | None = None, gather_limit: float | None = None,
                 position: str = "raw"):
        super().__init__(num_envs)
        if num_agents < 1 or size < 1:
            raise ValueError("hidden-reward needs num_agents >= 1 and size >= 1")
        if position not in POSITIONS:
            raise ValueError(f"hidden-reward's position is one of {', '.join(POSITIONS)}, not {position!r}")
        self.num_agents, self.size = num_agents, size
        self.search_limit = 3 * size if search_limit is None else search_limit
        self.gather_limit = 1.5 * size if gather_limit is None else gather_limit
        self.position = position
        self._one_hot = np.eye(size, dtype=np.float32)  # row k: coordinate k, for position="onehot"
        self.obs_dims = ((3 if position == "raw" else 1 + 2 * size),) * num_agents
        self.num_actions = (NUM_MOVES,) * num_agents
        self.roles = ("agent",) * num_agents
        self.state_dim = 2 + 2 * num_agents + 2
        self.pos = np.zeros((num_envs, num_agents, 2), np.int64)
        self.goal = np.zeros((num_envs, 2), np.int64)
        self.t = np.zeros(num_envs, np.int64)
        self.found = np.zeros(num_envs, bool)
        self.found_at = np.zeros(num_envs, np.int64)
        self._alive = np.ones((num_envs, num_agents), bool)

    def reset_copies(self, idx, seeds=None):
        self.seed_copies(idx, seeds)
        # One draw per copy: the same numbers, in the same order, as the goal's then the positions'.
        for b in idx:
            cells = self.rngs[b].integers(0, self.size, 2 + 2 * self.num_agents)
            self.goal[b] = cells[:2]
            self.pos[b] = cells[2:].reshape(self.num_agents, 2)
        self.t[idx] = 0
        self.found[idx] = False
        self.found_at[idx] = 0

    def on_goal(self) -> np.ndarray:
        return (self.pos == self.goal[:, None, :]).all(axis=-1)

    def cell_observation(self) -> np.ndarray:
        """[B, J, 3]: (on the cell, x, y), the observation of ``position="raw"`` whatever the
        encoding (what a scripted team reads)."""
        obs = np.empty((self.num_envs, self.num_agents, 3), np.float32)
        obs[..., 0] = self.on_goal()
        obs[..., 1:] = self.pos
        return obs

    def observe(self):
        if self.position == "raw":
            return self.cell_observation()
        return np.concatenate([self.on_goal()[..., None].astype(np.float32), self._one_hot[self.pos[..., 0]],
                               self._one_hot[self.pos[..., 1]]], axis=-1)

    def alive(self):
        return self._alive

    def step(self, actions):
        self.pos = move_toroidal(self.pos, actions, self.size)
        on = self.on_goal()
        count = on.sum(axis=1)
        rewards = (on * count[:, None]).astype(np.float32)
        newly = ~self.found & (count > 0)
        self.found_at[newly] = self.t[newly]
        self.found |= newly
        done = self.episode_over(self.found, self.found_at, self.t)
        self.t += 1
        agent_done = np.repeat(done[:, None], self.num_agents, axis=1)
        return StepResult(rewards, agent_done, done, truncated=np.zeros_like(done))

    def episode_over(self, found: np.ndarray, found_at: np.ndarray, t: np.ndarray) -> np.ndarray:
        """[B] whether a step taken at ``t`` ends the episode: nobody found the cell within the
        search limit, or the gather phase since ``found_at`` is over."""
        return (~found & (t >= self.search_limit)) | (found & (t >= found_at + self.gather_limit))

    def state(self):
        return np.concatenate([
            self.goal, self.pos.reshape(self.num_envs, -1), self.found[:, None], self.t[:, None],
        ], axis=1).astype(np.float32)

    def episode_metrics(self, b):
        # found_at only exists for episodes where the cell was found, so its mean is over those.
        if not self.found[b]:
            return {"found": False}
        return {"found": True, "found_at": int(self.found_at[b])}
