"""A native core as a batched TorchRL environment: ``batch_size=[B]``, one numpy step for all B copies.

``BatchedCoreEnv`` is what a TorchRL ``SerialEnv`` of B ``PettingZooWrapper(FixedTeamEnv(...))``
copies is, in one call per step instead of B (the team conventions: team_arrays.py):

- each role is a group, its entries under the group's key with shape [B, n, ...]: ``observation``,
  ``action`` (categorical; or a Box(-1, 1) relaxation whose argmax is taken, for MADDPG and
  IDDPG), ``reward``, ``done``/``terminated``/``truncated`` [B, n, 1] and, where the team is
  padded (traffic), ``action_mask``;
- the root holds ``state`` [B, S] (the core's global state) and ``done``/``terminated``/
  ``truncated`` [B, 1], as the wrapper aggregates them;
- a copy whose episode ended is reset when TorchRL asks (``_reset`` entries, as collectors and
  ``step_and_maybe_reset`` do), and only that copy; a reset with no ``_reset`` entry resets all.

Seeding is the wrapper route's: with ``seed`` s, copy b is reset once with seed s + b when the
env is built, and every later episode continues that copy's own generator.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from envs.core import BatchedCore

from .fixed_team import EpisodeSink
from .team_arrays import TeamArrays, TeamStep

DONE_KEYS = ("done", "terminated", "truncated")


class BatchedCoreEnv(EnvBase):
    def __init__(self, core: BatchedCore, *, pad_team: bool = False, continuous_actions: bool = False,
                 seed: int | None = None, sink: EpisodeSink | None = None, device="cpu"):
        super().__init__(device=device, batch_size=torch.Size([core.num_envs]))
        self.team = TeamArrays(core, pad_team=pad_team, sink=sink)
        self.continuous_actions = continuous_actions
        self.group_map = {g.name: list(g.agent_names) for g in self.team.groups}
        self._make_specs()
        self._set_seed(seed)

    # --- specs --------------------------------------------------------------------------
    def _make_specs(self) -> None:
        b = self.batch_size
        core = self.team.core
        obs, actions, rewards = Composite(shape=b), Composite(shape=b), Composite(shape=b)
        dones = Composite({key: _flag(b + (1,)) for key in DONE_KEYS}, shape=b)
        for g in self.team.groups:
            shape = b + (len(g.agents),)
            dim = g.obs_dim + self.team.pad_team
            obs[g.name] = Composite({"observation": _observation(shape + (dim,), core, self.team.pad_team)},
                                    shape=shape)
            if self.team.pad_team and not self.continuous_actions:
                obs[g.name, "action_mask"] = _flag(shape + (g.num_actions,))
            actions[g.name] = Composite({"action": self._action(shape, g.num_actions)}, shape=shape)
            rewards[g.name] = Composite({"reward": Unbounded(shape + (1,), dtype=torch.float32)}, shape=shape)
            dones[g.name] = Composite({key: _flag(shape + (1,)) for key in DONE_KEYS}, shape=shape)
        obs["state"] = Unbounded(b + (core.state_dim,), dtype=torch.float32)
        self.observation_spec = obs
        self.action_spec = actions
        self.reward_spec = rewards
        self.done_spec = dones

    def _action(self, shape: torch.Size, n: int):
        if self.continuous_actions:
            return Bounded(-1.0, 1.0, shape + (n,), dtype=torch.float32)
        return Categorical(n, shape, dtype=torch.int64)

    # --- stepping -----------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            idx = np.arange(self.team.num_envs)
            self.team.reset(idx, [seed + int(b) for b in idx])

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.team.reset(self._copies_to_reset(tensordict))
        return self._output(self.team.current(), with_rewards=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        core = self.team.core
        actions = np.zeros((core.num_envs, core.num_agents), np.int64)
        for g in self.team.groups:
            chosen = tensordict.get((g.name, "action")).detach().cpu().numpy()
            actions[:, list(g.agents)] = chosen.argmax(-1) if self.continuous_actions else chosen
        return self._output(self.team.step(actions), with_rewards=True)

    def _copies_to_reset(self, tensordict: TensorDictBase | None) -> np.ndarray:
        """The copies a reset asks for: every ``_reset`` entry (root [B, 1], groups [B, n, 1])."""
        n = self.team.num_envs
        if tensordict is None:
            return np.arange(n)
        wanted, asked = np.zeros(n, bool), False
        for key in [("_reset",)] + [(g, "_reset") for g in self.group_map]:
            value = tensordict.get(key if len(key) > 1 else key[0], None)
            if value is not None:
                asked = True
                wanted |= value.reshape(n, -1).any(dim=1).cpu().numpy()
        return np.flatnonzero(wanted) if asked else np.arange(n)

    def _output(self, step: TeamStep, with_rewards: bool) -> TensorDict:
        b = self.batch_size
        out = TensorDict({}, batch_size=b, device=self.device)
        for g in self.team.groups:
            n = len(g.agents)
            entry = {"observation": torch.from_numpy(step.obs[g.name])}
            if step.masks is not None and not self.continuous_actions:
                entry["action_mask"] = torch.from_numpy(step.masks[g.name])
            if with_rewards:
                entry["reward"] = torch.from_numpy(step.rewards[g.name]).unsqueeze(-1)
                entry.update(_done_entries(step, (n, 1)))
            out[g.name] = TensorDict(entry, batch_size=b + (n,), device=self.device)
        out["state"] = torch.from_numpy(np.asarray(self.team.core.state(), np.float32))
        if with_rewards:
            out.update(_done_entries(step, (1,)))
        return out


def _done_entries(step: TeamStep, shape: tuple[int, ...]) -> dict[str, torch.Tensor]:
    """done / terminated / truncated of every copy, repeated to ``shape`` per copy."""
    terminated = torch.from_numpy(step.terminated)
    truncated = torch.from_numpy(step.truncated)
    b = terminated.shape[0]
    grow = (b,) + (1,) * len(shape)
    return {key: value.reshape(grow).expand((b,) + shape).clone()
            for key, value in (("done", terminated | truncated), ("terminated", terminated), ("truncated", truncated))}


def _flag(shape) -> Categorical:
    return Categorical(2, shape, dtype=torch.bool)


def _observation(shape, core: BatchedCore, padded: bool):
    """The observation spec: the core's bounds where it has finite ones (the absent flag lies in
    [0, 1], inside them), else unbounded."""
    if np.isfinite(core.obs_low) and np.isfinite(core.obs_high):
        return Bounded(float(min(core.obs_low, 0.0) if padded else core.obs_low),
                       float(max(core.obs_high, 1.0) if padded else core.obs_high), shape, dtype=torch.float32)
    return Unbounded(shape, dtype=torch.float32)
