"""The PettingZoo ParallelEnv adapter the four MPE environments share, over mpe2's scenarios.

One ``step`` is one mpe2 world step; the adapter silences mpe2's built-in channel, hides
fixed-policy agents and reports the metrics (docs/ENVIRONMENTS.md, "MPE environments").
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.action_check import action_dict, one_action
from envs.box_actions import BoxActions, box_action_dict
from envs.space_seeding import seed_agent_spaces

HiddenPolicy = Callable[[np.ndarray], int]


class MPEAdapter(ParallelEnv):
    """One mpe2 scenario as a ParallelEnv with silenced comm, hidden agents and metrics.

    Subclasses build the raw env and say, per agent, how many trailing observation entries are
    built-in communication and how many actions remain when it is silenced; they override
    ``_start_episode``, ``_after_step`` and ``episode_metrics`` for their metrics.
    """

    metadata = {"render_modes": [], "name": "mpe"}

    def __init__(self, raw, *, name: str, roles: tuple[str, ...], shared_reward: bool,
                 builtin_comm: bool = False, comm_entries: dict[str, int] | None = None,
                 silent_actions: dict[str, int] | None = None,
                 hidden: dict[str, HiddenPolicy] | None = None):
        self.raw = raw
        # mpe2 allocates a 700x700 render surface per env (~2 MB, ~0.5 GB at B=256); these
        # adapters never render, and a None screen is the state mpe2's own close() leaves,
        # which also keeps close() from calling pygame.quit() under the other copies.
        raw.screen = None
        self.name = name
        self.metadata = {"render_modes": [], "name": name}
        self.builtin_comm = bool(builtin_comm)
        self.shared_reward = bool(shared_reward)
        self._hidden = dict(hidden or {})
        self.possible_agents = [a for a in raw.possible_agents if a not in self._hidden]
        if len(roles) != len(self.possible_agents):
            raise ValueError(f"{name}: {len(roles)} roles for agents {self.possible_agents}")
        self.roles = tuple(roles)
        self.agents: list[str] = []
        comm_entries = {} if self.builtin_comm else dict(comm_entries or {})
        silent_actions = {} if self.builtin_comm else dict(silent_actions or {})
        self._obs_len = {a: int(raw.observation_space(a).shape[0]) - comm_entries.get(a, 0)
                         for a in raw.possible_agents}
        self.observation_spaces = {
            a: spaces.Box(-np.inf, np.inf, (self._obs_len[a],), np.float32) for a in self.possible_agents
        }
        # continuous_actions=True (mpe-spread's silent movers): mpe2's own Box, passed through.
        self._boxes = {a: BoxActions.of(raw.action_space(a)) for a in self.possible_agents
                       if isinstance(raw.action_space(a), spaces.Box)}
        self.action_spaces = {
            a: raw.action_space(a) if a in self._boxes
            else spaces.Discrete(silent_actions.get(a, int(raw.action_space(a).n)))
            for a in self.possible_agents
        }
        self._hidden_actions = {a: int(raw.action_space(a).n) for a in self._hidden}
        self._num_actions = {a: int(space.n) for a, space in self.action_spaces.items() if a not in self._boxes}
        self._start_episode()  # episode_metrics() is defined before the first reset too

    @property
    def world(self):
        """mpe2's world (agents, landmarks and their state), read by metrics and tests."""
        return self.raw.world

    # --- PettingZoo API ----------------------------------------------------------------
    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    @property
    def max_cycles(self) -> int:
        return self.raw.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        # parallel_api_test sets it; the limit must reach mpe2, which enforces it.
        self.raw.max_cycles = int(value)

    def reset(self, seed=None, options=None):
        self.raw.reset(seed=seed)
        if seed is not None:
            seed_agent_spaces(self, seed)
        self.agents = self.possible_agents[:]
        self._start_episode()
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError(f"{self.name}: step() called with no live agents; call reset()")
        if self._boxes:
            chosen = box_action_dict(self.name, actions, self.agents, self._boxes)
        else:
            chosen = action_dict(self.name, actions, self.agents, self._num_actions)
        for a, policy in self._hidden.items():
            chosen[a] = self._hidden_action(a, policy)
        raw = self.raw
        for _ in range(len(raw.agents)):
            raw.step(chosen[raw.agent_selection])
        self._after_step()
        acted = self.agents
        observations = {a: self._observe(a) for a in acted}
        rewards = self._rewards(acted)
        terminations = {a: bool(raw.terminations[a]) for a in acted}
        truncations = {a: bool(raw.truncations[a]) for a in acted}
        if any(truncations.values()) and raw.scenario.is_terminal(raw.world):
            # A success on the final cycle: mpe2 < 1.2 called it a truncation, 1.2 (the _v4
            # scenarios) a termination. The adapters say termination on every version.
            terminations = {a: True for a in acted}
            truncations = {a: False for a in acted}
        infos = {a: {} for a in acted}
        if any(terminations.values()) or any(truncations.values()):
            metrics = self.episode_metrics()
            infos = {a: dict(metrics) for a in acted}
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return np.concatenate([self._observe(a) for a in self.raw.possible_agents])

    def close(self) -> None:
        self.raw.close()

    # --- metrics (overridden per environment) -----------------------------------------
    def episode_metrics(self) -> dict:
        return {}

    def _start_episode(self) -> None:
        pass

    def _after_step(self) -> None:
        pass

    def _rewards(self, acted: list[str]) -> dict:
        """This step's reward of each agent: mpe2's, unless a scenario defines its own reading."""
        return {a: float(self.raw.rewards[a]) for a in acted}

    # --- internals ----------------------------------------------------------------------
    def _observe(self, agent: str) -> np.ndarray:
        obs = self.raw.observe(agent)
        n = self._obs_len[agent]
        return obs if n == obs.shape[0] else obs[:n].copy()

    def _hidden_action(self, agent: str, policy: HiddenPolicy) -> int:
        return one_action(self.name, f"{agent} (hidden, its fixed policy)",
                                policy(self.raw.observe(agent)), self._hidden_actions[agent])


def distance(a, b) -> float:
    """Euclidean distance between two mpe2 entities' positions."""
    return float(np.sqrt(np.sum(np.square(a.state.p_pos - b.state.p_pos))))
