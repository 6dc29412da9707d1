"""What a3c2 reads of an environment beyond PettingZoo's ``ParallelEnv``, in one place.

Every environment is a PettingZoo ParallelEnv. These optional parts tell a3c2 more; the
vectorized form (``envs/vector.py``), the deploy world (``deploy/world_core.py``) and the CLI
read them only through the functions here, so an environment means the same to all of them:

| attribute | meaning | when absent |
|---|---|---|
| ``roles`` | a role name per possible agent; agents of a role share networks | every agent ``"agent"`` |
| ``has_graph`` and ``communication_graph()`` | who hears whom at the current step (receiver -> senders) | everyone hears everyone |
| ``graph_roles`` and ``communication_roles()`` | the graph names each neighbour's role, 0..R-1 | no roles |
| ``shared_reward`` | every agent gets the same team reward, counted once in a return | rewards are summed |
| ``state()`` | the global state, for a centralized critic | no state (size 0) |
| ``episode_metrics()`` | numbers describing the episode that just ended | none |

The native cores' ``CoreParallelEnv`` (``envs/core.py``) has them all.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class A3C2ParallelEnv(Protocol):
    """The optional attributes above, for type checkers and readers (nothing checks them at run time)."""

    roles: tuple[str, ...]
    has_graph: bool
    graph_roles: int
    shared_reward: bool

    def communication_graph(self) -> dict[str, list[str]]: ...
    def communication_roles(self) -> dict[str, dict[str, int]]: ...
    def state(self) -> np.ndarray: ...
    def episode_metrics(self) -> dict: ...


def roles(env, num_agents: int) -> tuple[str, ...]:
    return tuple(getattr(env, "roles", None) or ["agent"] * num_agents)


def restricts_hearing(env) -> bool:
    return hasattr(env, "communication_graph") and bool(getattr(env, "has_graph", False))


def graph_roles(env) -> int:
    return int(getattr(env, "graph_roles", 0)) if restricts_hearing(env) else 0


def shared_reward(env) -> bool:
    return bool(getattr(env, "shared_reward", False))


def state_dim(env) -> int:
    """The size of ``state()``, 0 where the env has none (or its ``state`` refuses)."""
    if not hasattr(env, "state"):
        return 0
    try:
        return int(np.asarray(env.state()).size)
    except (NotImplementedError, AttributeError, TypeError):
        return 0


def episode_metrics(env, final_infos: dict | None = None) -> dict:
    """The metrics of the episode that just ended: ``episode_metrics()``, else (where the caller
    passes them) the first non-empty info of the final step, else none."""
    if hasattr(env, "episode_metrics"):
        return dict(env.episode_metrics())
    return dict(next((i for i in (final_infos or {}).values() if i), {}))
