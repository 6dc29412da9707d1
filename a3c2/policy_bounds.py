"""Reference bounds of an environment: a uniformly random policy, a scripted team and an oracle.

Both are measured with the episode statistics of ``a3c2 eval`` (``a3c2.cli.evaluate.evaluate``):
each of the B env copies contributes the same number of episodes (taking the first N episodes
to finish would favour the short ones), and the result is the same dict: return mean and std,
length mean and the ``env/<metric>`` means of ``a3c2.episode_stats.mean_metrics``.

A policy here is a callable ``act(vec) -> actions [B, J] int64`` called before every step;
``random_policy`` samples each agent's valid actions uniformly, ``oracle_policy`` is the env's
scripted oracle (``envs.oracles``), which reads the native core's state (``vec.core``), and
``scripted_policy`` the env's hand-written team (``envs.scripted_teams``), which knows only what
a learned team knows (its observations, its teammates' one step late).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

import envs
from a3c2.episode_stats import mean_metrics
from envs.oracles import oracle_for
from envs.scripted_teams import SCRIPTED_TEAMS

POLICIES = ("random", "scripted", "oracle")
Policy = Callable[[envs.VecEnv], np.ndarray]


def random_policy(vec: envs.VecEnv, seed: int) -> Policy:
    """Uniform actions: agent j's from 0 .. vec.num_actions[j] - 1, drawn from one seeded generator."""
    rng = np.random.default_rng(seed)
    limits = np.asarray(vec.num_actions)

    def act(vec: envs.VecEnv) -> np.ndarray:
        return (rng.random((vec.num_envs, vec.num_agents)) * limits).astype(np.int64)

    return act


def oracle_policy(vec: envs.VecEnv) -> Policy:
    """The env's scripted oracle over its native core (ValueError for another backend)."""
    core = getattr(vec, "core", None)
    if core is None:
        raise ValueError(f"{vec.name}: the oracle reads the native core's state; this env runs another backend")
    oracle = oracle_for(vec.name)
    return lambda vec: oracle(core)


def scripted_policy(vec: envs.VecEnv) -> Policy:
    """The env's scripted team over its native core (ValueError where it has none)."""
    core = getattr(vec, "core", None)
    if core is None or vec.name not in SCRIPTED_TEAMS:
        raise ValueError(f"{vec.name}: no scripted team here; they exist for the native cores of "
                         f"{', '.join(SCRIPTED_TEAMS)}")
    team = SCRIPTED_TEAMS[vec.name](core)
    return lambda vec: team(core)


def run_episodes(vec: envs.VecEnv, act: Policy, episodes: int) -> list[dict]:
    """The records of ``episodes`` episodes of ``act`` on ``vec``; every copy contributes equally."""
    per_copy = -(-episodes // vec.num_envs)
    done: dict[int, list] = {b: [] for b in range(vec.num_envs)}
    vec.reset()
    while any(len(v) < per_copy for v in done.values()):
        for ep in vec.step(act(vec)).episodes:
            if len(done[ep["env"]]) < per_copy:
                done[ep["env"]].append(ep)
    return [ep for b in range(vec.num_envs) for ep in done[b]][:episodes]


def policy_episodes(name: str, policy: str, episodes: int, seed: int = 0, num_envs: int = 16,
                    backend: str | None = None, **kwargs) -> list[dict]:
    """``episodes`` episode records of one of POLICIES on env ``name``.

    The vector is seeded with ``seed`` (copy b with seed + b), the random policy's generator too.
    """
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
    vec = envs.make_vec(name, min(num_envs, episodes), seed=seed, backend=backend, **kwargs)
    try:
        if policy == "random":
            act = random_policy(vec, seed)
        else:
            act = oracle_policy(vec) if policy == "oracle" else scripted_policy(vec)
        return run_episodes(vec, act, episodes)
    finally:
        vec.close()


def summarize(name: str, policy: str, finished: list[dict]) -> dict:
    """The ``evaluate``-shaped result of finished episodes."""
    returns = np.array([ep["return"] for ep in finished])
    result = {
        "env": name, "episodes": len(finished), "policy": policy,
        "return_mean": float(returns.mean()), "return_std": float(returns.std()),
        "length_mean": float(np.mean([ep["length"] for ep in finished])),
    }
    result.update(mean_metrics(finished))
    return result


def measure(name: str, policy: str, episodes: int, seed: int = 0, num_envs: int = 16,
            backend: str | None = None, **kwargs) -> dict:
    """Mean/std return, mean length and env metrics of ``policy`` over ``episodes`` episodes."""
    return summarize(name, policy, policy_episodes(name, policy, episodes, seed, num_envs, backend, **kwargs))
