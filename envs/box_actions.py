"""Continuous actions: the record of an agent's ``Box`` action space, clipping into its bounds and the
validation of a batch of float actions (the discrete counterpart is ``envs.action_check``).

A team's float actions travel as one array [..., J, A] with A the largest action vector; an agent
with a smaller Box uses its first ``dim`` entries (the rest are padding, never looked at).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from envs.action_check import check_action_keys


@dataclass(frozen=True)
class BoxActions:
    """One agent's Box action space as numbers (a frozen record, so it can sit in EnvShape)."""

    low: tuple[float, ...]  # flattened, one per action value (-inf where unbounded)
    high: tuple[float, ...]
    shape: tuple[int, ...]  # the space's own shape: a flat action is reshaped to it for the env

    @classmethod
    def of(cls, space: spaces.Box) -> "BoxActions":
        low = np.broadcast_to(space.low, space.shape).astype(np.float64).ravel()
        high = np.broadcast_to(space.high, space.shape).astype(np.float64).ravel()
        return cls(tuple(low.tolist()), tuple(high.tolist()), tuple(int(s) for s in space.shape))

    @property
    def dim(self) -> int:
        return len(self.low)

    def clip(self, action) -> np.ndarray:
        """The first ``dim`` values of ``action`` clipped into the bounds, as float32."""
        flat = np.asarray(action, np.float64).ravel()[: self.dim]
        return np.clip(flat, self.low, self.high).astype(np.float32)

    def centre(self) -> np.ndarray:
        """What an agent does when it has no action of its own (deploy's missed step): 0 clipped in."""
        return self.clip(np.zeros(self.dim))


def team_bounds(boxes, width: int) -> tuple[np.ndarray, np.ndarray]:
    """low, high [J, width] of a team's Box agents (padding entries: unbounded)."""
    low = np.full((len(boxes), width), -np.inf)
    high = np.full((len(boxes), width), np.inf)
    for j, box in enumerate(boxes):
        if box is not None:
            low[j, : box.dim], high[j, : box.dim] = box.low, box.high
    return low, high


def clip_team_actions(actions: np.ndarray, boxes) -> np.ndarray:
    """[..., J, A] float actions clipped into each agent's bounds (float32)."""
    low, high = team_bounds(boxes, actions.shape[-1])
    return np.clip(actions, low, high).astype(np.float32)


def squash_team_actions(actions: np.ndarray, boxes) -> np.ndarray:
    """[..., J, A] float samples u as low + (high - low) * sigmoid(u) where both bounds are finite,
    clipped elsewhere (float32; a sigmoid that rounds to 0 or 1 lands on the bound, inside the Box)."""
    low, high = team_bounds(boxes, actions.shape[-1])
    bounded = np.isfinite(low) & np.isfinite(high)
    width = np.where(bounded, high - low, 0.0)
    sigmoid = 0.5 * (1.0 + np.tanh(0.5 * actions.astype(np.float64)))  # no overflow for large |u|
    squashed = np.where(bounded, np.where(bounded, low, 0.0) + width * sigmoid, actions)
    return np.clip(squashed, low, high).astype(np.float32)


def scale_unit_actions(actions: np.ndarray, boxes) -> np.ndarray:
    """[..., J, A] samples x in [0, 1] (a Kumaraswamy head's) as low + (high - low) * x, float32,
    clipped into the Box against rounding. Padding entries are left as they are; every real entry
    has finite bounds (``unbounded_box_entry`` is refused before a team is built)."""
    low, high = team_bounds(boxes, actions.shape[-1])
    bounded = np.isfinite(low) & np.isfinite(high)
    scaled = np.where(bounded, np.where(bounded, low, 0.0) + np.where(bounded, high - low, 0.0) * actions, actions)
    return np.clip(scaled, low, high).astype(np.float32)


def unbounded_box_entry(boxes) -> tuple[int, int] | None:
    """(agent, value) of the first Box entry with an infinite bound, None where every bound is finite."""
    for j, box in enumerate(boxes):
        if box is not None:
            for i, (lo, h) in enumerate(zip(box.low, box.high)):
                if not np.isfinite(lo) or not np.isfinite(h):
                    return j, i
    return None


def to_env_actions(actions: np.ndarray, boxes, squash: str = "clip") -> np.ndarray:
    """A continuous team's samples as the env takes them (``ModelConfig.action_squash``)."""
    return squash_team_actions(actions, boxes) if squash == "sigmoid" else clip_team_actions(actions, boxes)


def check_box_actions(env_name: str, actions: np.ndarray, boxes, alive: np.ndarray, agent_names) -> None:
    """Raise ValueError naming the agent if a live agent's action is not finite or outside its Box.

    ``actions`` is [B, J, A] of floats (A at least every agent's dim); absent agents' entries are
    not looked at. As for discrete actions, a wrong action is an error: the policy clips, the env
    never does."""
    b, j = alive.shape
    width = max(box.dim for box in boxes)
    if actions.ndim != 3 or actions.shape[:2] != (b, j) or actions.shape[2] < width:
        raise ValueError(f"{env_name}: continuous actions must have shape {(b, j, width)} (envs, agents, values), "
                         f"got {actions.shape}")
    if actions.dtype.kind != "f":
        raise ValueError(f"{env_name}: continuous actions must be floats, got dtype {actions.dtype}")
    low, high = team_bounds(boxes, actions.shape[2])
    valid = np.ones(low.shape, bool)
    for k, box in enumerate(boxes):
        valid[k, box.dim:] = False
    values = actions.astype(np.float64)
    bad = (~np.isfinite(values) | (values < low) | (values > high)) & valid & alive[..., None]
    if bad.any():
        env_i, agent_i, value_i = np.argwhere(bad)[0]
        box = boxes[agent_i]
        raise ValueError(f"{env_name}: action value {float(actions[env_i, agent_i, value_i])} (entry {value_i}) for "
                         f"agent {agent_names[agent_i]} (env copy {env_i}) is outside its Box "
                         f"[{box.low[value_i]}, {box.high[value_i]}] or not finite")


def box_action_dict(env_name: str, actions, live: list[str], boxes: dict) -> dict[str, np.ndarray]:
    """A ParallelEnv step's Box actions, checked (every live agent, known agents only, each a finite
    float vector of its Box's size inside the bounds), as flat float32 vectors."""
    check_action_keys(env_name, actions, live, boxes, lambda agent: f"it acts in a Box of {boxes[agent].dim} values")
    return {a: one_box_action(env_name, a, actions[a], boxes[a]) for a in live}


def one_box_action(env_name: str, agent: str, action, box: BoxActions) -> np.ndarray:
    """``action`` as a flat float32 vector, or a ValueError naming the agent and its Box."""
    arr = np.asarray(action)
    if arr.dtype.kind not in "fiu" or arr.size != box.dim:
        raise ValueError(f"{env_name}: action for {agent} must be {box.dim} floats (shape {box.shape}), got {action!r}")
    flat = arr.astype(np.float64).ravel()
    bad = ~np.isfinite(flat) | (flat < box.low) | (flat > box.high)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{env_name}: action value {flat[i]} (entry {i}) for agent {agent} is outside its Box "
                         f"[{box.low[i]}, {box.high[i]}] or not finite")
    return arr.astype(np.float32).ravel()
