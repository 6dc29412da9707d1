"""Evaluate a team: mean/std return, length and environment metrics over N episodes.

What ``a3c2 eval`` prints and ``a3c2.api.evaluate`` returns, with the checkpoint's channel
settings (overridable by the caller).
"""

from __future__ import annotations

import numpy as np

import envs
from a3c2.config import Config
from a3c2.episode_stats import mean_metrics
from a3c2.rollout import RolloutCollector
from a3c2.team import Team


def evaluate(cfg: Config, team: Team, episodes: int, seed: int, greedy: bool, num_envs: int = 16) -> dict:
    """Mean/std return and metrics over ``episodes`` episodes.

    Each env copy contributes the same number of episodes, so short episodes are not
    over-represented (taking the first N to finish would favour them).
    """
    num_envs = min(num_envs, episodes)
    per_copy = -(-episodes // num_envs)
    vec = envs.make_vec(cfg.env.name, num_envs, seed=seed, **cfg.env.kwargs)
    collector = RolloutCollector(cfg, team, vec, seed, greedy=greedy)
    done: dict[int, list] = {b: [] for b in range(num_envs)}
    attempted = lost = 0
    while any(len(v) < per_copy for v in done.values()):
        ro = collector.collect(cfg.train.t_max)
        attempted += ro.messages_attempted
        lost += ro.messages_lost
        for ep in ro.episodes:
            if len(done[ep["env"]]) < per_copy:
                done[ep["env"]].append(ep)
    vec.close()
    finished = [ep for b in range(num_envs) for ep in done[b]][:episodes]
    returns = np.array([ep["return"] for ep in finished])
    result = {
        "env": cfg.env.name, "episodes": len(finished), "policy": "greedy" if greedy else "sampled",
        "return_mean": float(returns.mean()), "return_std": float(returns.std()),
        "length_mean": float(np.mean([ep["length"] for ep in finished])),
        "channel": {"p_loss": cfg.channel.p_loss, "noise": cfg.channel.noise, "p_jumble": cfg.channel.p_jumble,
                    "messages_attempted": attempted, "messages_lost": lost},
    }
    result.update(mean_metrics(finished))
    return result


def result_lines(result: dict) -> list[str]:
    """The lines ``a3c2 eval`` and ``a3c2 bounds`` print for one result: return, length, metrics."""
    lines = [f"{result['env']}: {result['episodes']} episodes ({result['policy']}), "
             f"return {result['return_mean']:.3f} +- {result['return_std']:.3f}, length {result['length_mean']:.1f}"]
    return lines + [f"  {key[4:]}: {value:.4f}" for key, value in result.items() if key.startswith("env/")]
