"""The batched core every native environment implements, and the PettingZoo view of one copy.

B copies in numpy arrays stepped in lockstep, each with its own generator; how the adapters
drive it: docs/ENVIRONMENTS.md, "How an environment is built".
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.action_check import action_dict
from envs.box_actions import box_action_dict
from envs.hearing_graph import heard_roles, heard_senders
from envs.space_seeding import seed_agent_spaces


class UnsupportedArguments(ValueError):
    """Constructor arguments this native core does not implement (the reference backend does)."""


@dataclass(frozen=True)
class StepResult:
    """What one lockstep step of a core returns (arrays over the B copies)."""

    # [B, J] float32, or float64 for a core that computes in float64 (the MPE ports; the single
    # env reports those exactly, NativeVecEnv rounds them to float32 as ParallelVecEnv does):
    # each agent's reward for this step (0 for absent agents)
    rewards: np.ndarray
    agent_done: np.ndarray  # [B, J] bool: the agent's part ends at this step (left or episode over)
    done: np.ndarray  # [B] bool: the episode of this copy is over
    truncated: np.ndarray  # [B] bool: it ended by the time limit rather than by the task


class BatchedCore:
    """B copies of one environment. Subclasses fill the attributes and the five methods."""

    name: str = ""
    num_envs: int
    num_agents: int
    obs_dims: tuple[int, ...]
    num_actions: tuple[int, ...]
    roles: tuple[str, ...]
    state_dim: int
    obs_low: float = -np.inf
    obs_high: float = np.inf
    has_graph: bool = False  # True where hearing is restricted (a per-step communication graph)
    graph_roles: int = 0  # R > 0 where the graph names each neighbour's role (values 1..R)
    shared_reward: bool = False  # every agent receives the same team reward (counted once)
    # Each agent's Box actions (envs/box_actions.py), None where Discrete; () for an all-Discrete
    # core. A core with Box agents takes float actions [B, J, A] in ``step``, A = max(num_actions).
    action_boxes: tuple = ()

    def __init__(self, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.rngs = [np.random.default_rng() for _ in range(num_envs)]

    @property
    def agent_names(self) -> list[str]:
        """Agent j's name: ``{role}_{j}`` unless a core names its agents otherwise."""
        return [f"{self.roles[j]}_{j}" for j in range(self.num_agents)]

    def seed_copies(self, idx: np.ndarray, seeds) -> None:
        if seeds is None:
            return
        for b, s in zip(idx, seeds):
            self.rngs[b] = np.random.default_rng(s)

    # --- to implement -------------------------------------------------------------------
    def reset_copies(self, idx: np.ndarray, seeds=None) -> None:
        """Start a new episode in copies ``idx`` (seeding each first when ``seeds`` is given)."""
        raise NotImplementedError

    def observe(self) -> np.ndarray:
        """Observations [B, J, max(obs_dims)] float32, zero-padded and zero for absent agents."""
        raise NotImplementedError

    def alive(self) -> np.ndarray:
        """[B, J] bool: which agents are in the team now (and must act)."""
        raise NotImplementedError

    def step(self, actions: np.ndarray) -> StepResult:
        """Apply actions [B, J] (ints; floats [B, J, A] where ``action_boxes``; ignored for absent
        agents) in every copy."""
        raise NotImplementedError

    def state(self) -> np.ndarray:
        """The full state of every copy, [B, state_dim] float32."""
        raise NotImplementedError

    # --- optional -----------------------------------------------------------------------
    def graph(self) -> np.ndarray | None:
        """[B, J, J] hears[b, receiver, sender] for the current step, nonzero where the receiver
        hears the sender (bool, or the sender's role 1..R where ``graph_roles``); None = everyone."""
        return None

    def teams(self) -> dict[str, list[str]] | None:
        """{team name: [agent names]} where some agents are opponents of others (only a sender's
        teammates' losses train its messages); None: all agents are one team."""
        return None

    def copied(self) -> "BatchedCore":
        """A copy whose state arrays are its own, so stepping either leaves the other as it was
        (for look-ahead and for pictures of a step); other attributes, generators included, are shared."""
        twin = copy.copy(self)
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray):
                setattr(twin, name, value.copy())
        return twin

    def episode_metrics(self, b: int) -> dict:
        """Environment-specific metrics of copy b's episode, read when it has just ended."""
        return {}

    def episodes_metrics(self, idx: np.ndarray) -> list[dict]:
        """``episode_metrics`` of each copy in ``idx`` (a core may compute them all at once)."""
        return [self.episode_metrics(int(b)) for b in idx]


class CoreParallelEnv(ParallelEnv):
    """A PettingZoo ParallelEnv over one copy of a ``BatchedCore``."""

    metadata = {"render_modes": [], "name": "a3c2_core_env"}

    def __init__(self, core: BatchedCore):
        if core.num_envs != 1:
            raise ValueError("CoreParallelEnv runs exactly one copy")
        self.core = core
        self.metadata = {"render_modes": [], "name": core.name}
        self.possible_agents = list(core.agent_names)
        self._index = {a: j for j, a in enumerate(self.possible_agents)}
        self._num_actions = {a: core.num_actions[j] for a, j in self._index.items()}
        self._boxes = dict(zip(self.possible_agents, core.action_boxes)) if core.action_boxes else {}
        self.agents: list[str] = []
        self._over = True

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        j = self._index[agent]
        return spaces.Box(self.core.obs_low, self.core.obs_high, (self.core.obs_dims[j],), np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        box = self._boxes.get(agent)
        if box is not None:
            return spaces.Box(np.array(box.low, np.float32), np.array(box.high, np.float32), box.shape, np.float32)
        return spaces.Discrete(self.core.num_actions[self._index[agent]])

    def _batch(self, actions: dict, live: list[str]) -> np.ndarray:
        """The live agents' checked actions as the core's one-copy batch: [1, J] ints or [1, J, A] floats."""
        if self._boxes:
            chosen = box_action_dict(self.core.name, actions, live, self._boxes)
            batch = np.zeros((1, self.core.num_agents, max(self.core.num_actions)), np.float32)
        else:
            chosen = action_dict(self.core.name, actions, live, self._num_actions)
            batch = np.zeros((1, self.core.num_agents), dtype=np.int64)
        for agent, action in chosen.items():
            batch[0, self._index[agent]] = action
        return batch

    def reset(self, seed=None, options=None):
        self.core.reset_copies(np.array([0]), None if seed is None else [seed])
        if seed is not None:
            seed_agent_spaces(self, seed)
        self._over = False
        self.agents = self._live_agents()
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict):
        if self._over:
            raise RuntimeError(f"{self.core.name}: step() called after the episode ended; call reset()")
        before = self.agents
        result = self.core.step(self._batch(actions, before))
        obs = self.core.observe()[0]
        rewards = {a: float(result.rewards[0, self._index[a]]) for a in before}
        over = bool(result.done[0])
        trunc = over and bool(result.truncated[0])
        left = {a: bool(result.agent_done[0, self._index[a]]) for a in before}
        terminations = {a: (left[a] and not trunc) for a in before}
        truncations = {a: trunc for a in before}
        infos = {a: {} for a in before}
        if over:
            self._over = True
            metrics = self.core.episode_metrics(0)
            for a in before:
                infos[a] = dict(metrics)
        self.agents = [] if over else self._live_agents()
        joined = [a for a in self.agents if a not in rewards]
        observations = {a: obs[self._index[a], : self.core.obs_dims[self._index[a]]].copy() for a in before}
        for a in joined:  # agents entering mid-episode (traffic) appear with a first observation
            observations[a] = obs[self._index[a], : self.core.obs_dims[self._index[a]]].copy()
            rewards[a], terminations[a], truncations[a], infos[a] = 0.0, False, False, {}
        return observations, rewards, terminations, truncations, infos

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.core.roles)

    @property
    def shared_reward(self) -> bool:
        return bool(self.core.shared_reward)

    def state(self) -> np.ndarray:
        return self.core.state()[0].copy()

    def teams(self) -> dict[str, list[str]] | None:
        return self.core.teams()

    def episode_metrics(self) -> dict:
        """The current episode's metrics (the one just finished, after its last step)."""
        return self.core.episode_metrics(0)

    @property
    def has_graph(self) -> bool:
        return bool(self.core.has_graph)

    @property
    def graph_roles(self) -> int:
        return int(self.core.graph_roles)

    def communication_roles(self) -> dict[str, dict[str, int]]:
        """For each live agent, the agents it hears at the current step and each one's role
        (0..R-1: for traffic the car before, the car after, the crossing car)."""
        return heard_roles(self.core.graph()[0], self._index, self.agents)

    def communication_graph(self) -> dict[str, list[str]]:
        """For each live agent, the agents it hears at the current step."""
        graph = self.core.graph()
        return heard_senders(None if graph is None else graph[0], self._index, self.agents)

    def _live_agents(self) -> list[str]:
        alive = self.core.alive()[0]
        return [a for j, a in enumerate(self.possible_agents) if alive[j]]

    def _observations(self) -> dict:
        obs = self.core.observe()[0]
        return {a: obs[self._index[a], : self.core.obs_dims[self._index[a]]].copy() for a in self.agents}

