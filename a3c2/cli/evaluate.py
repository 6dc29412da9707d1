"""``a3c2 eval``: run a checkpoint's policy with the training channel settings (overridable)."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np
import torch

from a3c2.cli.errors import UserError
from a3c2.cli.options import channel_overrides
from a3c2.config import Config, ConfigError
from a3c2.rollout import RolloutCollector
from a3c2.run_log import mean_metrics
from a3c2.team import Team
from a3c2.trained_team import load_run, team_from_run
import envs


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


@click.command("eval")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--episodes", default=100, show_default=True, type=int)
@click.option("--seed", default=12345, show_default=True, type=int)
@click.option("--sample/--greedy", default=False, help="sample actions instead of taking the most likely")
@click.option("--p-loss", type=float, default=None, help="override the message loss probability")
@click.option("--noise", type=float, default=None, help="override the message noise sigma")
@click.option("--p-jumble", type=float, default=None, help="override the jumble probability")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def evaluate_command(run_dir, episodes, seed, sample, p_loss, noise, p_jumble, as_json):
    """Evaluate the checkpoint in RUN_DIR."""
    if episodes < 1:
        raise UserError("--episodes must be >= 1")
    try:
        cfg, params, meta = load_run(run_dir)
        cfg = channel_overrides(cfg, p_loss, noise, p_jumble)
        team, _ = team_from_run(cfg, params, meta)
    except (ConfigError, envs.UnknownEnvError) as e:
        raise UserError(str(e)) from None
    torch.set_num_threads(1)
    result = evaluate(cfg, team, episodes, seed, greedy=not sample)
    result["checkpoint_version"] = meta.get("version")
    if as_json:
        click.echo(json.dumps(result))
        return
    click.echo(f"{result['env']}: {result['episodes']} episodes ({result['policy']}), "
               f"return {result['return_mean']:.3f} +- {result['return_std']:.3f}, "
               f"length {result['length_mean']:.1f}")
    for key, value in result.items():
        if key.startswith("env/"):
            click.echo(f"  {key[4:]}: {value:.4f}")
