"""The scripted prey of mpe-tag, for one observation (the mpe2 backend) or a batch (the native one).

Kept apart from both backends (and free of mpe2) so that the two drive the prey with the same
object: ``EvadeNearestPredator()(obs)`` decides for one prey observation, ``.batch(obs)`` for
B of them, with decisions equal to the single form's for every row (tested).
"""

from __future__ import annotations

import numpy as np

from envs.frozen_actor import FrozenActor

# mpe2's discrete moves: action k pushes along MOVE_DIRECTIONS[k - 1].
MOVE_DIRECTIONS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


class EvadeNearestPredator:
    """Scripted prey: move straight away from the nearest predator, turned back near the edge.

    The wish is the unit vector away from the nearest predator plus, in each coordinate where
    the point the prey would coast to (position + velocity * dt / damping = + 0.4 * velocity in
    mpe2) lies beyond ``edge``, a push towards the centre growing linearly to 2 at |x| = 1. The
    prey is fast and keeps its momentum, so looking at the coasting point rather than the
    position keeps it inside the area (mpe2 penalizes it beyond 0.9) in most episodes. The move
    is the one of the four directions with the largest dot product with the wish.
    Deterministic and RNG-free, so seeding the env alone fixes the episode.
    """

    def __init__(self, num_obstacle_slots: int = 2, num_predator_slots: int = 3, edge: float = 0.5,
                 coast: float = 0.4):
        self.first = 4 + 2 * num_obstacle_slots
        self.slots = num_predator_slots
        self.edge = edge
        self.coast = coast

    def __repr__(self) -> str:  # stable across processes (test ids, logs), unlike the default's address
        return (f"EvadeNearestPredator(num_obstacle_slots={(self.first - 4) // 2}, num_predator_slots={self.slots}, "
                f"edge={self.edge}, coast={self.coast})")

    def __call__(self, obs: np.ndarray) -> int:
        obs = np.asarray(obs, np.float64)
        vel, pos = obs[0:2], obs[2:4]
        rel = obs[self.first: self.first + 2 * self.slots].reshape(self.slots, 2)
        dist = np.linalg.norm(rel, axis=1)
        present = dist > 0  # partial observability pads absent predators with exact zeros
        wish = np.zeros(2)
        if present.any():
            k = np.flatnonzero(present)[np.argmin(dist[present])]
            wish -= rel[k] / dist[k]
        ahead = pos + self.coast * vel
        over = np.clip((np.abs(ahead) - self.edge) / (1.0 - self.edge), 0.0, None)
        wish -= np.sign(ahead) * over * 2.0
        if not wish.any():
            return 0
        return int(np.argmax(MOVE_DIRECTIONS @ wish)) + 1

    def batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions [B] int64 for prey observations [B, D]: row b's is ``self(obs[b])``.

        The same float64 operations in the same order as ``__call__``, over the copies at once
        (fastest when ``obs`` is the transpose of a C-contiguous [D, B] array). A dot product
        with a move direction (one coordinate +-1, the other 0) is exactly +-that coordinate of
        the wish, so the argmax is taken over those four (first maximum on ties, as np.argmax).
        """
        o = np.asarray(obs, np.float64).T  # [D, B]
        n = o.shape[1]
        vel, pos = o[0:2], o[2:4]
        rel = o[self.first: self.first + 2 * self.slots].reshape(self.slots, 2, n)
        dist = np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1])  # np.linalg.norm(rel, axis=1)
        present = dist > 0
        seen = present.any(axis=0)
        k = np.where(present, dist, np.inf).argmin(axis=0)  # the first nearest present one
        cols = np.arange(n)
        away = rel[k, :, cols].T / np.where(seen, dist[k, cols], 1.0)  # [2, B]
        wish = np.zeros((2, n))
        wish -= np.where(seen, away, 0.0)
        ahead = pos + self.coast * vel
        over = np.clip((np.abs(ahead) - self.edge) / (1.0 - self.edge), 0.0, None)
        wish -= np.sign(ahead) * over * 2.0
        w0, w1 = wish
        move = np.argmax(np.stack([-w0, w0, -w1, w1]), axis=0) + 1
        return np.where(wish.any(axis=0), move, 0).astype(np.int64)


def prey_from(prey_policy, num_obstacle_slots: int, num_predator_slots: int):
    """The prey's policy: the scripted one by default, a frozen learned actor for a directory's path."""
    if prey_policy is None:
        return EvadeNearestPredator(num_obstacle_slots, num_predator_slots)
    if isinstance(prey_policy, str):
        return FrozenActor(prey_policy)
    return prey_policy
