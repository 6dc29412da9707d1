"""Validation of a batch of discrete actions: a wrong action is an error, never clipped."""

from __future__ import annotations

import numpy as np


def check_actions(env_name: str, actions: np.ndarray, num_actions, alive: np.ndarray, agent_names) -> None:
    """Raise ValueError naming the agent and its valid range if any live agent's action is bad.

    ``actions`` is [B, J] of integers; entries of absent agents are not looked at.
    """
    b, j = alive.shape
    if actions.shape != (b, j):
        raise ValueError(f"{env_name}: actions must have shape {(b, j)} (envs, agents), got {actions.shape}")
    if actions.dtype.kind not in "iu":  # np.integer (bool is not)
        raise ValueError(f"{env_name}: actions must be integers, got dtype {actions.dtype}")
    limits = np.asarray(num_actions)[None, :]
    bad = alive & ((actions < 0) | (actions >= limits))
    if bad.any():
        env_i, agent_i = np.argwhere(bad)[0]
        raise ValueError(
            f"{env_name}: action {int(actions[env_i, agent_i])} for agent {agent_names[agent_i]} "
            f"(env copy {env_i}) is out of range; valid actions are 0..{int(limits[0, agent_i]) - 1}"
        )
