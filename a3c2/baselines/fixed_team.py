"""One of our PettingZoo ParallelEnvs as the fixed team with one kind of action that BenchMARL expects.

``FixedTeamEnv`` wraps any ParallelEnv of ``envs`` (numpy only, no torch):

- every possible agent is in ``agents`` from reset until the episode ends, and every step's five
  dicts name all of them; the episode ends for everyone at once (PettingZoo's empty ``agents``);
- with ``pad_team`` (teams whose members join and leave, as traffic's cars do) an agent that is
  not in the inner team gets a zero observation, a reward of 0, and an "absent" flag appended to
  every observation (1.0 absent, 0.0 present); with discrete actions, its info also carries an
  ``action_mask`` that allows only action 0, the no-op (the inner env ignores absent agents'
  actions anyway); a present agent may take any action;
- with ``continuous_actions`` (for BenchMARL's MADDPG and IDDPG, which only act in boxes) a
  Discrete(n) action becomes a Box(-1, 1, (n,)) whose argmax is the discrete action;
- ``state()`` is the inner env's global state (envs/contract.py), for mixers and critics.

Each finished episode goes to ``sink`` as a3c2 counts it (``envs.vector.EpisodeBook``): the
return sums the agents' rewards of every step, a team reward (``shared_reward``) counted once,
with the env's ``episode_metrics()`` beside it, so the metrics line has a3c2's keys and meaning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs import contract


@dataclass
class EpisodeSink:
    """What the training envs report: finished episodes (drained by the metrics writer) and the
    number of steps taken by agents that were in the team. A record carries the env copy it ran
    in as "env", as a3c2's own episode records do, so an evaluation can take as many episodes from
    every copy (``a3c2.algo.episode_stats.equal_share``)."""

    episodes: list[dict] = field(default_factory=list)
    agent_steps: int = 0

    def add(self, record: dict, copy: int | None) -> None:
        self.episodes.append(record if copy is None else {**record, "env": copy})

    def drain(self) -> list[dict]:
        done, self.episodes = self.episodes, []
        return done


class FixedTeamEnv(ParallelEnv):
    def __init__(self, env, *, pad_team: bool, continuous_actions: bool, sink: EpisodeSink | None = None,
                 copy: int | None = None):
        self.env = env
        self.copy = copy  # which copy of a SerialEnv this is, for the sink's records
        self.pad_team = pad_team
        self.continuous_actions = continuous_actions
        self.sink = sink
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self.metadata = {"render_modes": [], "name": f"fixed_team_{env.metadata.get('name', 'env')}"}
        self.render_mode = None
        self._shared = contract.shared_reward(env)
        self._n = {a: int(env.action_space(a).n) for a in self.possible_agents}
        self._obs_spaces = {a: self._observation_space(env.observation_space(a)) for a in self.possible_agents}
        self._act_spaces = {a: (spaces.Box(-1.0, 1.0, (self._n[a],), np.float32) if continuous_actions
                                else spaces.Discrete(self._n[a])) for a in self.possible_agents}
        self._masked = pad_team and not continuous_actions
        self._return, self._length = 0.0, 0

    def _observation_space(self, inner: spaces.Box) -> spaces.Box:
        if not self.pad_team:
            return inner
        low = np.append(np.broadcast_to(inner.low, inner.shape), 0.0).astype(np.float32)
        high = np.append(np.broadcast_to(inner.high, inner.shape), 1.0).astype(np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return self._act_spaces[agent]

    def state(self) -> np.ndarray:
        return np.asarray(self.env.state(), dtype=np.float32)

    def reset(self, seed=None, options=None):
        obs, _ = self.env.reset(seed=seed, options=options)
        self._return, self._length = 0.0, 0
        self.agents = list(self.possible_agents)
        return self._observations(obs), self._infos()

    def step(self, actions: dict):
        acting = list(self.env.agents)
        inner = {a: self._discrete(a, actions[a]) for a in acting}
        obs, rewards, terminations, truncations, infos = self.env.step(inner)
        over = not self.env.agents
        if not over and not self.pad_team and len(self.env.agents) != len(self.possible_agents):
            raise RuntimeError(f"{self.metadata['name']}: agents left mid-episode; build it with pad_team=True")
        if rewards:
            values = list(rewards.values())
            self._return += max(values) if self._shared else sum(values)
        self._length += 1
        if self.sink is not None:
            self.sink.agent_steps += len(acting)
        truncated = over and any(truncations.values())
        out_rewards = {a: float(rewards.get(a, 0.0)) for a in self.possible_agents}
        out_term = {a: over and not truncated for a in self.possible_agents}
        out_trunc = {a: truncated for a in self.possible_agents}
        if over:
            self.agents = []
            if self.sink is not None:
                record = {"return": self._return, "length": self._length}
                record.update(contract.episode_metrics(self.env, infos))
                self.sink.add(record, self.copy)
        return self._observations(obs), out_rewards, out_term, out_trunc, self._infos()

    def _discrete(self, agent: str, action) -> int:
        if self.continuous_actions:
            return int(np.argmax(np.asarray(action, dtype=np.float32)))
        return int(np.asarray(action).reshape(()))

    def _observations(self, obs: dict) -> dict:
        out = {}
        for a in self.possible_agents:
            space = self._obs_spaces[a]
            if a in obs:
                o = np.asarray(obs[a], dtype=np.float32).reshape(-1)
            else:
                o = np.zeros(space.shape[0] - self.pad_team, dtype=np.float32)
            if self.pad_team:
                o = np.append(o, np.float32(a not in self.env.agents and bool(self.env.agents)))
            out[a] = o
        return out

    def _infos(self) -> dict:
        if not self._masked:
            return {a: {} for a in self.possible_agents}
        present = set(self.env.agents) or set(self.possible_agents)
        infos = {}
        for a in self.possible_agents:
            mask = np.ones(self._n[a], dtype=bool)
            if a not in present:
                mask[1:] = False
            infos[a] = {"action_mask": mask}
        return infos
