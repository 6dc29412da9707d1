"""The vectorized form used for training: B copies stepped in lockstep, arrays shaped [B, J, ...].

Two implementations share one interface (``VecEnv``):
- ``NativeVecEnv`` drives a numpy ``BatchedCore`` (the POC environments) with no Python loop
  over copies on the step path;
- ``ParallelVecEnv`` wraps B PettingZoo ParallelEnvs (the MPE adapters, or any ParallelEnv).
Both auto-reset finished copies: the observation returned for a finished copy is the first one of
its next episode, and ``done`` says the episode ended at that step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces

from envs import contract
from envs.action_check import check_actions
from envs.box_actions import BoxActions, check_box_actions
from envs.core import BatchedCore
from envs.hearing_graph import hears_array


@dataclass
class VecStep:
    obs: np.ndarray  # [B, J, D] float32, after auto-reset of finished copies
    rewards: np.ndarray  # [B, J] float32, rewards of the step just taken
    agent_done: np.ndarray  # [B, J] bool, an agent's part ended at this step (no bootstrap after it)
    done: np.ndarray  # [B] bool, the copy's episode ended at this step (and the copy was reset)
    truncated: np.ndarray  # [B] bool, the episode ended by its time limit
    alive: np.ndarray  # [B, J] bool, agents present in ``obs`` (they act next)
    graph: np.ndarray | None  # [B, J, J] hears[receiver, sender] for ``obs`` (nonzero: hears; the role
    # 1..R where the env names roles); None = all hear all
    episodes: list[dict] = field(default_factory=list)  # one record per episode finished at this step

    @classmethod
    def first(cls, obs: np.ndarray, alive: np.ndarray, graph: np.ndarray | None) -> VecStep:
        """The step a reset returns: observations, and nothing taken or ended yet."""
        b, j = alive.shape
        return cls(obs, np.zeros((b, j), np.float32), np.zeros((b, j), bool), np.zeros(b, bool),
                   np.zeros(b, bool), alive, graph)


class VecEnv:
    """Interface of the vectorized environments (attributes are fixed after construction)."""

    name: str
    num_envs: int
    num_agents: int
    obs_dims: tuple[int, ...]  # true observation size per agent (obs arrays are padded to the max)
    num_actions: tuple[int, ...]  # outputs of each agent's policy head: its Discrete count, or the
    # size of its action vector where ``action_boxes`` says it acts in a Box
    action_boxes: tuple[BoxActions | None, ...]  # each agent's Box actions, None where Discrete
    roles: tuple[str, ...]  # agents with the same role may share networks
    state_dim: int
    has_graph: bool
    graph_roles: int  # R > 0 where the graph names neighbour roles
    shared_reward: bool  # the episode return counts a team reward once, not once per agent
    agent_names: list[str]
    teams: dict[str, list[str]] | None  # the env's teams (envs/contract.py), None: it declares none
    teams_source: str  # who made ``teams``: the env, or a rule of the wrapper (envs/imported.py)

    @property
    def obs_dim(self) -> int:
        return max(self.obs_dims)

    @property
    def continuous(self) -> bool:
        """The team acts with float vectors [B, J, A] (Box actions), not integers [B, J]."""
        return any(box is not None for box in self.action_boxes)

    def reset(self, seed: int | None = None) -> VecStep:
        raise NotImplementedError

    def step(self, actions: np.ndarray) -> VecStep:
        raise NotImplementedError

    def state(self) -> np.ndarray:
        raise NotImplementedError

    def close(self) -> None:
        pass


class EpisodeBook:
    """Running team return, each agent's own return and length of every copy; emits a record when
    an episode ends (``agent_returns``: what a3c2 splits into per-team and per-group returns)."""

    def __init__(self, num_envs: int, shared_reward: bool = False):
        self.shared_reward = shared_reward
        self.returns = np.zeros(num_envs, dtype=np.float64)
        self.lengths = np.zeros(num_envs, dtype=np.int64)
        self.agent_returns: np.ndarray | None = None  # [B, J], sized by the first rewards

    def add(self, rewards: np.ndarray) -> None:
        # A team reward handed to every agent is one reward, not J of them.
        self.returns += rewards.max(axis=1) if self.shared_reward else rewards.sum(axis=1)
        if self.agent_returns is None:
            self.agent_returns = np.zeros(rewards.shape, np.float64)
        self.agent_returns += rewards
        self.lengths += 1

    def close(self, b: int, metrics: dict) -> dict:
        """The record of copy b's episode, which has just ended; its counters start again."""
        return self.close_many(np.array([b]), [metrics])[0]

    def close_many(self, idx: np.ndarray, metrics: list[dict]) -> list[dict]:
        """``close`` for each copy in ``idx`` (with its metrics), at once."""
        agents = self.agent_returns[idx].tolist() if self.agent_returns is not None else [[] for _ in idx]
        records = [{"env": b, "return": r, "length": n, "agent_returns": a, **m} for b, r, n, a, m in
                   zip(idx.tolist(), self.returns[idx].tolist(), self.lengths[idx].tolist(), agents, metrics)]
        self.returns[idx] = 0.0
        self.lengths[idx] = 0
        if self.agent_returns is not None:
            self.agent_returns[idx] = 0.0
        return records


class NativeVecEnv(VecEnv):
    def __init__(self, core: BatchedCore, seed: int | None = None):
        self.core = core
        self.name = core.name
        self.num_envs = core.num_envs
        self.num_agents = core.num_agents
        self.obs_dims = tuple(core.obs_dims)
        self.num_actions = tuple(core.num_actions)
        self.action_boxes = tuple(core.action_boxes) or (None,) * self.num_agents
        self.roles = tuple(core.roles)
        self.state_dim = core.state_dim
        self.has_graph = core.has_graph
        self.graph_roles = int(core.graph_roles)
        self.shared_reward = core.shared_reward
        self.agent_names = list(core.agent_names)
        self.teams = core.teams()
        self.teams_source = contract.DECLARED
        self._book = EpisodeBook(self.num_envs, self.shared_reward)
        self._seed = seed

    def reset(self, seed: int | None = None) -> VecStep:
        seed = self._seed if seed is None else seed
        idx = np.arange(self.num_envs)
        self.core.reset_copies(idx, None if seed is None else [seed + b for b in idx])
        self._book = EpisodeBook(self.num_envs, self.shared_reward)
        return VecStep.first(self.core.observe(), self.core.alive().copy(), self.core.graph())

    def step(self, actions: np.ndarray) -> VecStep:
        actions = np.asarray(actions)
        if self.continuous:
            check_box_actions(self.name, actions, self.action_boxes, self.core.alive(), self.agent_names)
        else:
            check_actions(self.name, actions, self.num_actions, self.core.alive(), self.agent_names)
        result = self.core.step(actions)
        rewards = result.rewards.astype(np.float32, copy=False)  # a float64 core's, as ParallelVecEnv
        self._book.add(rewards)
        episodes = []
        finished = np.flatnonzero(result.done)
        if finished.size:
            episodes = self._book.close_many(finished, self.core.episodes_metrics(finished))
            self.core.reset_copies(finished)
        return VecStep(
            obs=self.core.observe(),
            rewards=rewards,
            agent_done=result.agent_done,
            done=result.done,
            truncated=result.truncated,
            alive=self.core.alive().copy(),
            graph=self.core.graph(),
            episodes=episodes,
        )

    def state(self) -> np.ndarray:
        return self.core.state()


class ParallelVecEnv(VecEnv):
    """B PettingZoo ParallelEnvs in lockstep: the generic vectorized form for any ParallelEnv.

    Observations of agents with different sizes are zero-padded to the largest; an env may offer
    ``communication_graph()`` (dict receiver -> senders it hears) and ``state()``.
    """

    def __init__(self, factory, num_envs: int, seed: int | None = None, name: str = ""):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.envs = [factory() for _ in range(num_envs)]
        first = self.envs[0]
        self.name = name or first.metadata.get("name", "env")
        self.num_envs = num_envs
        self.agent_names = list(first.possible_agents)
        self.num_agents = len(self.agent_names)
        self._index = {a: j for j, a in enumerate(self.agent_names)}
        self.obs_dims = tuple(int(np.prod(first.observation_space(a).shape)) for a in self.agent_names)
        self.action_boxes = tuple(BoxActions.of(first.action_space(a)) if isinstance(first.action_space(a), spaces.Box)
                                  else None for a in self.agent_names)
        self.num_actions = tuple(box.dim if box is not None else int(first.action_space(a).n)
                                 for a, box in zip(self.agent_names, self.action_boxes))
        self.roles = contract.roles(first, self.num_agents)
        self.has_graph = contract.restricts_hearing(first)
        self.graph_roles = contract.graph_roles(first)
        self.shared_reward = contract.shared_reward(first)
        self.teams = contract.teams(first)
        self.teams_source = contract.teams_source(first)
        self._seed = seed
        self._obs = np.zeros((num_envs, self.num_agents, max(self.obs_dims)), np.float32)
        self._alive = np.zeros((num_envs, self.num_agents), bool)
        self._book = EpisodeBook(num_envs, self.shared_reward)
        self.state_dim = contract.state_dim(first)

    def reset(self, seed: int | None = None) -> VecStep:
        seed = self._seed if seed is None else seed
        for b in range(self.num_envs):
            self._reset_copy(b, None if seed is None else seed + b)
        self._book = EpisodeBook(self.num_envs, self.shared_reward)
        return VecStep.first(self._obs.copy(), self._alive.copy(), self._graph())

    def step(self, actions: np.ndarray) -> VecStep:
        actions = np.asarray(actions)
        if self.continuous:
            check_box_actions(self.name, actions, self.action_boxes, self._alive, self.agent_names)
        else:
            check_actions(self.name, actions, self.num_actions, self._alive, self.agent_names)
        b_, j_ = self.num_envs, self.num_agents
        rewards = np.zeros((b_, j_), np.float32)
        agent_done = np.zeros((b_, j_), bool)
        done = np.zeros(b_, bool)
        truncated = np.zeros(b_, bool)
        episodes = []
        for b, env in enumerate(self.envs):
            acts = {a: self._env_action(actions[b, self._index[a]], a) for a in env.agents}
            obs, rew, term, trunc, infos = env.step(acts)
            self._obs[b] = 0.0
            self._alive[b] = False
            for a, r in rew.items():
                rewards[b, self._index[a]] = r
                agent_done[b, self._index[a]] = term.get(a, False) or trunc.get(a, False)
            for a in env.agents:
                self._store_obs(b, a, obs[a])
            if not env.agents:
                done[b] = True
                truncated[b] = any(trunc.values()) and not any(term.values())
        self._book.add(rewards)
        for b in np.flatnonzero(done):
            env = self.envs[b]
            episodes.append(self._book.close(b, contract.episode_metrics(env)))
            self._reset_copy(b, None)
        return VecStep(self._obs.copy(), rewards, agent_done, done, truncated, self._alive.copy(),
                       self._graph(), episodes)

    def state(self) -> np.ndarray:
        return np.stack([np.asarray(env.state(), np.float32).ravel() for env in self.envs])

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _env_action(self, action: np.ndarray, agent: str):
        """One agent's action as its space takes it: an int, or its float vector in the Box's shape."""
        box = self.action_boxes[self._index[agent]]
        if box is None:
            return int(action)
        return np.asarray(action[: box.dim], np.float32).reshape(box.shape)

    def _reset_copy(self, b: int, seed: int | None) -> None:
        obs, _ = self.envs[b].reset(seed=seed)
        self._obs[b] = 0.0
        self._alive[b] = False
        for a in self.envs[b].agents:
            self._store_obs(b, a, obs[a])

    def _store_obs(self, b: int, agent: str, value) -> None:
        j = self._index[agent]
        flat = np.asarray(value, np.float32).ravel()
        self._obs[b, j, : flat.size] = flat
        self._alive[b, j] = True

    def _graph(self) -> np.ndarray | None:
        if not self.has_graph:
            return None
        return np.stack([hearing(env, self._index, self.graph_roles) for env in self.envs])


def hearing(env, index: dict[str, int], graph_roles: int) -> np.ndarray:
    """[J, J] uint8 hears[receiver, sender] of a ParallelEnv now (``envs.hearing_graph``): from
    ``communication_roles()`` where the env names roles, else from ``communication_graph()``."""
    return hears_array(env.communication_roles() if graph_roles else env.communication_graph(), index)
