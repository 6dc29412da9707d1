"""MPE Cooperative Navigation (mpe2 ``simple_spread_v3/v4``): N agents cover N landmarks.

Spaces, rewards and Table 2's metrics: docs/ENVIRONMENTS.md, "mpe-spread".
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

# The scenario's own module: its path has no version suffix, which mpe2 bumps (v3 -> v4 in 1.2.0).
from mpe2.simple_spread.simple_spread import raw_env as mpe2_raw_env

from envs.mpe.mpe2_adapter import MPEAdapter
from envs.mpe.spread_native import (
    CAPTURE_RADIUS,
    check_agent_radius,
    check_collision_penalty,
    check_observe_agents,
    check_reward,
    least_travel,
    seen_within,
    spread_metrics,
)


class SpreadEnv(MPEAdapter):
    def __init__(self, N: int = 3, local_ratio: float = 0.5, max_cycles: int = 25,
                 continuous_actions: bool = False, builtin_comm: bool = False, reward: str = "mpe2",
                 observe_agents: bool = True, collision_penalty: float = 1.0, agent_radius: float | None = None,
                 **scenario_kwargs):
        check_reward(reward)
        self.reward = reward
        self.collision_penalty = check_collision_penalty(collision_penalty, reward)
        self._agent_radius = check_agent_radius(agent_radius, check_observe_agents(observe_agents))
        if self._agent_radius is not None and (scenario_kwargs.get("num_agent_neighbors") is not None
                                               or scenario_kwargs.get("radius") is not None):
            raise ValueError("mpe-spread: agent_radius takes the place of mpe2's num_agent_neighbors and radius; "
                             "give one or the other")
        raw = mpe2_raw_env(N=N, local_ratio=local_ratio, max_cycles=max_cycles,
                           continuous_actions=bool(continuous_actions), **scenario_kwargs)
        # Under partial observability mpe2 keeps one comm slot per observed neighbour.
        neighbours = scenario_kwargs.get("num_agent_neighbors") or N - 1
        comm = raw.world.dim_c * neighbours
        super().__init__(raw, name="mpe-spread", roles=("agent",) * N,
                         shared_reward=local_ratio == 0 or reward == "team_sum",
                         builtin_comm=builtin_comm, comm_entries={a: comm for a in raw.possible_agents})
        # observe_agents=False (the paper's reading) cuts the other agents' positions out of the
        # middle of mpe2's observation: [vel 2, pos 2, landmarks 2N, others 2K, comm].
        self._unseen = None if check_observe_agents(observe_agents) else slice(4 + 2 * N, 4 + 2 * N + 2 * neighbours)
        if self._unseen is not None:
            self._obs_len = {a: n - 2 * neighbours for a, n in self._obs_len.items()}
            self.observation_spaces = {a: spaces.Box(-np.inf, np.inf, (self._obs_len[a],), np.float32)
                                       for a in self.possible_agents}
        sizes = np.array([a.size for a in raw.world.agents])
        self._contact = sizes[:, None] + sizes[None, :]

    def _observe(self, agent: str) -> np.ndarray:
        if self._agent_radius is not None:
            return self._observe_near(agent)
        if self._unseen is None:
            return super()._observe(agent)
        obs = self.raw.observe(agent)
        return np.concatenate([obs[: self._unseen.start], obs[self._unseen.stop:]])[: self._obs_len[agent]]

    def _observe_near(self, agent: str) -> np.ndarray:
        """mpe2's observation with the teammates at ``agent_radius`` or farther read as (0, 0),
        their slots rewritten from the world's float64 positions as mpe2 computes them."""
        obs = super()._observe(agent).copy()
        me = self.raw._index_map[agent]
        pos = np.array([a.state.p_pos for a in self.world.agents])
        offsets = seen_within(np.delete(pos, me, axis=0) - pos[me], self._agent_radius, axis=1)  # world order
        start = 4 + 2 * len(self.world.landmarks)
        obs[start: start + offsets.size] = offsets.ravel()
        return obs

    def _start_episode(self) -> None:
        self._steps = 0
        self._min_dist_total = 0.0
        self._collisions = 0
        self._last = None
        pairing = least_travel(self._agent_landmark()[None])
        self._pairing = None if pairing is None else pairing[0]

    def _after_step(self) -> None:
        min_dist_sum, collisions = self._now()
        self._last = (min_dist_sum, collisions)
        self._steps += 1
        self._min_dist_total += min_dist_sum
        self._collisions += collisions

    def _rewards(self, acted: list[str]) -> dict:
        if self.reward == "mpe2":
            return super()._rewards(acted)
        # The original MPE's: agent i earns -(distance sum) - (agents touching i); every agent
        # gets the team's sum, N * -(distance sum) - 2 * (touching pairs).
        min_dist_sum, pairs = self._last
        team = len(self.possible_agents) * (0.0 - min_dist_sum) - 2.0 * self.collision_penalty * pairs
        return {a: team for a in acted}

    def _agent_landmark(self) -> np.ndarray:
        """[agents, landmarks]: every agent's distance to every landmark, now (mpe2's formula)."""
        pos = np.array([a.state.p_pos for a in self.world.agents])
        landmarks = np.array([lm.state.p_pos for lm in self.world.landmarks])
        return np.sqrt(np.sum(np.square(pos[:, None, :] - landmarks[None, :, :]), axis=-1))

    def _closest(self) -> np.ndarray:
        """[landmarks]: the closest agent's distance to each landmark, now."""
        return self._agent_landmark().min(axis=0)

    def _now(self) -> tuple[float, int]:
        """(sum over landmarks of the closest agent's distance, colliding agent pairs), now.

        One array computation: mpe2's per-pair calls cost about 15% of a step. The formulas are
        those of mpe2's reward and ``is_collision``.
        """
        pos = np.array([a.state.p_pos for a in self.world.agents])
        apart = np.sqrt(np.sum(np.square(pos[:, None, :] - pos[None, :, :]), axis=-1))
        touching = np.triu(apart < self._contact, k=1)
        return float(self._closest().sum()), int(touching.sum())

    def episode_metrics(self) -> dict:
        # Before any step there is no step to average over: report the initial state instead.
        final = self._last[0] if self._last is not None else self._now()[0]
        mean = self._min_dist_total / self._steps if self._steps else final
        occupied = int((self._closest() < CAPTURE_RADIUS).sum())
        optimal = (None if self._pairing is None
                   else bool((self._agent_landmark().argmin(axis=1) == self._pairing).all()))
        return spread_metrics(len(self.possible_agents), float(mean), float(final), int(self._collisions),
                              self._steps, occupied, optimal)

