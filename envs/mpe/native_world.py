"""The world the native MPE ports share: B copies of an mpe2 world as numpy arrays, mpe2's physics.

It reproduces mpe2 operation for operation in float64 (docs/ENVIRONMENTS.md, "The native port,
operation by operation"). Arguments only the mpe2 backend implements raise
``UnsupportedArguments``: ``envs.make`` then builds the mpe2 backend instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.core import BatchedCore, UnsupportedArguments

DT = 0.1
DAMPING = 0.25
CONTACT_FORCE = 1e2
CONTACT_MARGIN = 1e-3
DEFAULT_SENSITIVITY = 5.0
NUM_MOVES = 5  # mpe2: move = action % 5, word = action // 5 for an agent that moves and speaks
# simple_env._set_action: the unit force of each move before it is scaled by the sensitivity.
UNIT_MOVES = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
# Below this, exp() underflows to 0 and mpe2's logaddexp(0, x) is exactly 0.0 (skipped, same value).
_NO_CONTACT = -800.0


@dataclass(frozen=True)
class Body:
    """One mpe2 entity's physical properties (mpe2's defaults: size 0.05, no accel, no max speed)."""

    size: float = 0.05
    movable: bool = False
    collide: bool = True
    accel: float | None = None
    max_speed: float | None = None


def refuse_unported(name: str, continuous_actions: bool = False, render_mode=None, curriculum: bool = False,
                    num_agent_neighbors=None, num_landmark_neighbors=None, radius=None,
                    knn_mode: str = "compact") -> None:
    """The arguments of mpe2's scenarios that the native cores do not implement.

    ``continuous_actions`` is refused by both backends of a scenario that does not implement it
    (ValueError; mpe-spread does and passes False here); the others only the mpe2 backend
    implements (``UnsupportedArguments``, on which ``envs.make`` falls back to it).
    ``knn_mode`` only matters under partial observability.
    """
    if continuous_actions:
        raise ValueError(f"{name}: only discrete actions are supported (continuous_actions=False)")
    if knn_mode not in ("compact", "masked"):
        raise ValueError(f"{name}: knn_mode must be 'compact' or 'masked', got {knn_mode!r}")
    given = {"render_mode": render_mode, "curriculum": curriculum, "num_agent_neighbors": num_agent_neighbors,
             "num_landmark_neighbors": num_landmark_neighbors, "radius": radius}
    unported = [k for k, v in given.items() if v is not None and v is not False]
    if unported:
        raise UnsupportedArguments(f"{name}: the native backend does not implement {', '.join(unported)}; "
                                   f"backend='mpe2' does")


class MPECore(BatchedCore):
    """B copies of one mpe2 world. Scenarios fill the spaces and implement the scenario parts.

    Layout: copies last, so that every array operation runs over B contiguous numbers:
    ``pos[e, c, b]`` and ``vel[e, c, b]`` (entity, coordinate x/y, copy); observations are
    assembled as [agent, entry, B] in float64 and cast to float32 [B, agent, entry] once.

    A scenario subclass calls ``_build_world`` in its constructor and implements ``_draw`` (the
    reset draws of some copies), ``_world_obs_t`` (every world agent's observation), ``step``
    (with ``_move`` and ``_end``) and ``episodes_metrics`` (the metrics of the copies that just
    finished, all at once; ``episode_metrics(b)`` is one of them). The trained agents are the first
    ``num_agents`` world agents; any further one is hidden (driven inside the core).
    """

    def _build_world(self, agents: list[Body], landmarks: list[Body], max_cycles: int,
                     terminate_on_success: bool = False) -> None:
        bodies = agents + landmarks
        self.num_world_agents = len(agents)
        self.num_landmarks = len(landmarks)
        self.max_cycles = int(max_cycles)
        self.terminate_on_success = bool(terminate_on_success)
        b, e = self.num_envs, len(bodies)
        self.pos = np.zeros((e, 2, b))
        self.vel = np.zeros((e, 2, b))
        self.t = np.zeros(b, np.int64)
        movable = [j for j, body in enumerate(bodies) if body.movable]
        if movable and (movable != list(range(movable[0], movable[-1] + 1)) or movable[-1] >= len(agents)):
            raise AssertionError("the movable entities must be consecutive agents")
        self._moving = slice(movable[0], movable[-1] + 1) if movable else slice(0, 0)
        moving = [bodies[j] for j in movable]
        sensitivity = np.array([DEFAULT_SENSITIVITY if m.accel is None else m.accel for m in moving])
        # _set_action's u = unit * sensitivity, per moving agent and move: [M, 5] for x and for y.
        self._push_x = UNIT_MOVES[None, :, 0] * sensitivity[:, None]
        self._push_y = UNIT_MOVES[None, :, 1] * sensitivity[:, None]
        self._push_rows = np.arange(len(moving))[:, None]
        self._sensitivity = sensitivity[:, None]  # [M, 1]
        speeds = [m.max_speed for m in moving]
        self._max_speed = (None if all(s is None for s in speeds)
                           else np.array([np.nan if s is None else s for s in speeds])[:, None])
        # World.apply_environment_force visits a < b; a pair acts if both collide and one moves.
        first = self._moving.start
        self._pairs = []
        for i in range(e):
            for j in range(i + 1, e):
                if bodies[i].collide and bodies[j].collide and (bodies[i].movable or bodies[j].movable):
                    self._pairs.append((i, j, i - first if bodies[i].movable else None,
                                        j - first if bodies[j].movable else None))
        self._pair_a = np.array([p[0] for p in self._pairs], np.int64)
        self._pair_b = np.array([p[1] for p in self._pairs], np.int64)
        self._pair_min = np.array([bodies[i].size + bodies[j].size for i, j, _, _ in self._pairs])[:, None]
        self._alive = np.ones((b, self.num_agents), bool)

    # --- resets ------------------------------------------------------------------------
    def reset_copies(self, idx, seeds=None):
        idx = np.asarray(idx, np.int64)
        self.seed_copies(idx, seeds)
        self._draw(idx, [self.rngs[b] for b in idx])
        self.vel[:, :, idx] = 0.0
        self.t[idx] = 0
        self._start_episodes(idx)

    def _draw(self, idx: np.ndarray, rngs: list) -> None:
        """The reset draws of copies ``idx`` (their Generators ``rngs``): mpe2's calls in mpe2's
        order, one copy after the other; positions go to ``self.pos[:, :, idx]``."""
        raise NotImplementedError

    def _place(self, idx: np.ndarray, entities: slice, draws: list, low: float | None = None) -> None:
        """Put per-copy position draws, each [n, 2] (mpe2's entity by entity, x then y), in place.

        With ``low`` the draws are ``rng.random`` numbers u and the positions are U(low, -low)
        as ``Generator.uniform`` makes them, low + (high - low) * u, for all copies at once.
        """
        if not len(draws):
            return
        drawn = np.array(draws).transpose(1, 2, 0)
        self.pos[entities, :, idx] = drawn if low is None else low + (-low - low) * drawn

    def _start_episodes(self, idx: np.ndarray) -> None:
        """Clear the per-episode state (metrics, words) of copies ``idx``."""

    # --- physics -----------------------------------------------------------------------
    def _action_force(self, moves: np.ndarray) -> np.ndarray:
        """[M, 2, B]: each moving agent's action force (mpe2's u, no noise), from ``moves`` [M, B]
        (discrete moves 0..4) or [M, B, 5] (continuous_actions: five values in [0, 1])."""
        force = np.empty((moves.shape[0], 2, self.num_envs))
        if moves.ndim == 3:
            # _set_action: u[0] += a[2] - a[1], u[1] += a[4] - a[3] (differences in the action's
            # own dtype, added to a float64 zero), then u *= sensitivity.
            force[:, 0] = (0.0 + (moves[..., 2] - moves[..., 1]).astype(np.float64)) * self._sensitivity
            force[:, 1] = (0.0 + (moves[..., 4] - moves[..., 3]).astype(np.float64)) * self._sensitivity
        else:
            force[:, 0] = self._push_x[self._push_rows, moves]
            force[:, 1] = self._push_y[self._push_rows, moves]
        return force

    def _move(self, moves: np.ndarray) -> None:
        """One mpe2 world step of every copy; ``moves`` as ``_action_force`` takes them."""
        force = self._action_force(moves)
        if self._pairs:
            delta = self.pos[self._pair_a] - self.pos[self._pair_b]  # [P, 2, B]
            dist = np.sqrt(np.square(delta[:, 0]) + np.square(delta[:, 1]))
            x = -(dist - self._pair_min) / CONTACT_MARGIN
            near = x > _NO_CONTACT
            if near.all():
                penetration = np.logaddexp(0, x) * CONTACT_MARGIN
            else:
                penetration = np.zeros_like(x)
                penetration[near] = np.logaddexp(0, x[near]) * CONTACT_MARGIN
            push = CONTACT_FORCE * delta / dist[:, None] * penetration[:, None]
            for p, (_, _, ma, mb) in enumerate(self._pairs):  # mpe2's order of accumulation
                if ma is not None:
                    force[ma] += push[p]
                if mb is not None:
                    force[mb] -= push[p]
        pos = self.pos[self._moving]  # views: the updates below are in place
        vel = self.vel[self._moving]
        pos += vel * DT
        vel *= 1 - DAMPING
        vel += force * DT  # force / mass (1.0) * dt
        if self._max_speed is not None:
            speed = np.sqrt(np.square(vel[:, 0]) + np.square(vel[:, 1]))
            fast = speed > self._max_speed
            if fast.any():
                limited = vel / np.where(fast, speed, 1.0)[:, None] * self._max_speed[:, None]
                np.copyto(vel, limited, where=fast[:, None])

    def _end(self, terminal: np.ndarray | None):
        """Count the step; (done, truncated) by mpe2's rule: success first, then the time limit."""
        self.t += 1
        limit = self.t >= self.max_cycles
        if terminal is None or not self.terminate_on_success:
            return limit, limit.copy()
        return terminal | limit, limit & ~terminal

    def episode_metrics(self, b):
        return self.episodes_metrics(np.array([b]))[0]

    def _agent_done(self, done: np.ndarray) -> np.ndarray:
        return np.repeat(done[:, None], self.num_agents, axis=1)

    @staticmethod
    def _per_copy(rows_t: np.ndarray) -> np.ndarray:
        """[J, B] -> [B, J], C-contiguous."""
        return np.ascontiguousarray(rows_t.T)

    # --- observations --------------------------------------------------------------------
    def _world_obs_t(self) -> np.ndarray:
        """[world agents, max obs size, B] float64: every world agent's observation, zero-padded."""
        raise NotImplementedError

    def _world_obs(self) -> np.ndarray:
        """[B, world agents, max obs size] float32 (mpe2's ``observe``: float64, cast once)."""
        return self._world_obs_t().transpose(2, 0, 1).astype(np.float32, order="C")

    def observe(self):
        obs = self._world_obs()
        if self.num_world_agents == self.num_agents:
            return obs
        return np.ascontiguousarray(obs[:, : self.num_agents, : max(self.obs_dims)])

    def alive(self):
        return self._alive

    def state(self):
        """mpe2's state: every world agent's observation (a hidden one's included), concatenated."""
        obs = self._world_obs()
        return np.concatenate([obs[:, a, :d] for a, d in enumerate(self.world_obs_dims)], axis=1)

    # --- distances as mpe2 computes them ---------------------------------------------------
    @staticmethod
    def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """sqrt(sum(square(a - b))) over the coordinate axis (-2: [..., 2, B]), broadcasting."""
        d = a - b
        return np.sqrt(np.square(d[..., 0, :]) + np.square(d[..., 1, :]))
