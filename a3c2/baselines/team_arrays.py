"""B copies of a native core seen as BenchMARL's fixed team, in numpy: what ``FixedTeamEnv`` makes
of one copy, for all B copies in one call (no torch here; ``batched_env.py`` turns it into TensorDicts).

The conventions are ``FixedTeamEnv``'s (fixed_team.py), copy by copy, so the batched route and the
PettingZooWrapper route give the same numbers for the same seeds and actions (tested):

- agents are grouped by role (a3c2 shares networks by role); a group's arrays are [B, n, ...];
- every agent is in the team until the copy's episode ends, and it ends for every agent at once:
  terminated = the episode ended by the task, truncated = by the time limit;
- with ``pad_team`` an agent not in the core's team now gets a zero observation, reward 0, an
  "absent" flag appended to its observation and an action mask that allows only action 0; at the
  step that ends an episode (and so before its reset) nobody is absent, as PettingZoo's empty
  ``agents`` says;
- a copy's finished episode goes to ``sink`` as a3c2 counts it (``envs.vector.EpisodeBook``'s rule).

A finished copy is not reset here: TorchRL asks for that (``reset(idx)``) after reading the
step's last observation, and each copy then continues its own generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.core import BatchedCore

from .fixed_team import EpisodeSink


@dataclass(frozen=True)
class Group:
    """Agents that share a role: their indices in the core, observation size and action count."""

    name: str
    agents: tuple[int, ...]
    agent_names: tuple[str, ...]
    obs_dim: int  # the core's observation size (the absent flag is one more where the team is padded)
    num_actions: int


@dataclass(frozen=True)
class TeamStep:
    """One step of all copies, per group: observations [B, n, D], rewards [B, n], action masks
    [B, n, A] (None without ``pad_team``); terminated and truncated [B]."""

    obs: dict[str, np.ndarray]
    rewards: dict[str, np.ndarray]
    masks: dict[str, np.ndarray] | None
    terminated: np.ndarray
    truncated: np.ndarray


def role_groups(core: BatchedCore) -> list[Group]:
    """The core's agents grouped by role, in the order each role first appears."""
    by_role: dict[str, list[int]] = {}
    for j, role in enumerate(core.roles):
        by_role.setdefault(role, []).append(j)
    groups = []
    for role, agents in by_role.items():
        dims = {core.obs_dims[j] for j in agents}
        actions = {core.num_actions[j] for j in agents}
        if len(dims) != 1 or len(actions) != 1:
            raise ValueError(f"{core.name}: agents of role {role!r} differ in observation or action size")
        names = tuple(core.agent_names[j] for j in agents)
        groups.append(Group(role, tuple(agents), names, dims.pop(), actions.pop()))
    return groups


class TeamArrays:
    def __init__(self, core: BatchedCore, *, pad_team: bool, sink: EpisodeSink | None = None):
        self.core = core
        self.pad_team = pad_team
        self.sink = sink
        self.groups = role_groups(core)
        self._returns = np.zeros(core.num_envs, np.float64)
        self._lengths = np.zeros(core.num_envs, np.int64)
        self._alive = np.ones((core.num_envs, core.num_agents), bool)

    @property
    def num_envs(self) -> int:
        return self.core.num_envs

    def reset(self, idx: np.ndarray, seeds=None) -> None:
        """New episodes in copies ``idx`` (each seeded first where ``seeds`` is given)."""
        self.core.reset_copies(idx, seeds)
        self._returns[idx] = 0.0
        self._lengths[idx] = 0
        self._alive = self.core.alive().copy()

    def current(self) -> TeamStep:
        """The observations and masks of the copies as they are (after a reset: nothing ended)."""
        over = np.zeros(self.num_envs, bool)
        return TeamStep(self._observations(self._alive, over), {}, self._masks(over), over, over)

    def step(self, actions: np.ndarray) -> TeamStep:
        """Actions [B, J] (core order; absent agents' are ignored) for every copy."""
        acting = self._alive
        result = self.core.step(actions)
        done = result.done
        truncated = done & result.truncated
        exact = np.where(acting, result.rewards.astype(np.float64), 0.0)
        self._count(exact)
        rewards = exact.astype(np.float32)
        self._alive = self.core.alive().copy()
        if self.sink is not None:
            self.sink.agent_steps += int(acting.sum())
            self._report(np.flatnonzero(done))
        seen = acting | (self._alive & ~done[:, None])  # who the single env reports observations of
        return TeamStep(self._observations(seen, done), self._per_group(rewards), self._masks(done),
                        done & ~truncated, truncated)

    def _count(self, rewards: np.ndarray) -> None:
        """a3c2's episode return: a team reward handed to every agent is counted once, other rewards
        are summed; in float64, as the single env's Python floats are (the MPE cores compute in it)."""
        self._returns += rewards.max(axis=1) if self.core.shared_reward else rewards.sum(axis=1)
        self._lengths += 1

    def _report(self, finished: np.ndarray) -> None:
        if not finished.size:
            return
        metrics = self.core.episodes_metrics(finished)
        for b, m in zip(finished.tolist(), metrics):
            self.sink.add({"return": float(self._returns[b]), "length": int(self._lengths[b]), **m}, b)

    def _absent(self, over: np.ndarray) -> np.ndarray:
        """[B, J]: out of the team now, in a copy whose episode goes on with someone in it."""
        going_on = ~over & self._alive.any(axis=1)
        return ~self._alive & going_on[:, None]

    def _observations(self, seen: np.ndarray, over: np.ndarray) -> dict[str, np.ndarray]:
        obs = self.core.observe() * seen[..., None]
        absent = self._absent(over)
        out = {}
        for g in self.groups:
            part = obs[:, list(g.agents), : g.obs_dim].astype(np.float32)
            if self.pad_team:
                flag = absent[:, list(g.agents), None].astype(np.float32)
                part = np.concatenate([part, flag], axis=2)
            out[g.name] = part
        return out

    def _per_group(self, values: np.ndarray) -> dict[str, np.ndarray]:
        return {g.name: values[:, list(g.agents)] for g in self.groups}

    def _masks(self, over: np.ndarray) -> dict[str, np.ndarray] | None:
        if not self.pad_team:
            return None
        absent = self._absent(over)
        masks = {}
        for g in self.groups:
            mask = np.ones((self.num_envs, len(g.agents), g.num_actions), bool)
            mask[..., 1:] = ~absent[:, list(g.agents), None]
            masks[g.name] = mask
        return masks
