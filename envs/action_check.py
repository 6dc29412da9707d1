"""Validation of discrete actions, a batch or one step's dict: a wrong action is an error, never clipped
(Box actions: envs/box_actions.py)."""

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


def one_action(env_name: str, agent: str, action, num_actions: int) -> int:
    """``action`` as an int, or a ValueError naming the agent and its valid range."""
    arr = np.asarray(action)
    if arr.shape != () or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{env_name}: action for {agent} must be one integer in 0..{num_actions - 1}, "
                         f"got {action!r}")
    value = int(arr)
    if not 0 <= value < num_actions:
        raise ValueError(f"{env_name}: action {value} for agent {agent} is out of range; "
                         f"valid actions are 0..{num_actions - 1}")
    return value


def action_dict(env_name: str, actions, live: list[str], num_actions: dict[str, int]) -> dict[str, int]:
    """A ParallelEnv step's actions, checked: a dict with an action for every live agent and no
    agent the env does not have (``num_actions``: every possible agent's action count)."""
    check_action_keys(env_name, actions, live, num_actions,
                      lambda agent: f"valid actions are 0..{num_actions[agent] - 1}")
    return {a: one_action(env_name, a, actions[a], num_actions[a]) for a in live}


def check_action_keys(env_name: str, actions, live: list[str], known, valid) -> None:
    """A step's actions are a dict naming every live agent and only agents in ``known``;
    ``valid(agent)`` says what a missing agent's action could have been."""
    if not isinstance(actions, dict):
        raise ValueError(f"{env_name}: actions must be a dict agent -> action, got {type(actions).__name__}")
    unknown = [a for a in actions if a not in known]
    if unknown:
        raise ValueError(f"{env_name}: unknown agent(s) {unknown}; agents are {list(known)}")
    missing = [a for a in live if a not in actions]
    if missing:
        raise ValueError(f"{env_name}: no action for live agent {missing[0]}; {valid(missing[0])}")
