"""The ``a3c2`` command group and its commands (``a3c2.cli:main`` is the console script)."""

from __future__ import annotations

import importlib
import sys

import click
import numpy as np

import envs
from a3c2.cli.errors import user_errors
from a3c2.cli.options import ENV_HELP
from envs.random_policy import random_policy

# Each command's module, imported when the command runs: ``a3c2 train`` or ``a3c2 status`` then
# loads what it uses and not torch, matplotlib and the deploy package besides (``--help`` of the
# group still loads them all, for the commands' one-line help).
LAZY_COMMANDS = {
    "train": "a3c2.cli.train:train",
    "check-env": "a3c2.cli.check_env:check_env_command",
    "eval": "a3c2.cli.evaluate:evaluate_command",
    "bounds": "a3c2.cli.bounds:bounds_command",
    "plot": "a3c2.cli.plot:plot_command",
    "freeze": "a3c2.cli.freeze:freeze_command",
    "presets": "a3c2.cli.presets:presets_command",
    "render": "a3c2.cli.render:render_command",
    "deploy": "a3c2.cli.deploy:deploy",
    "server": "a3c2.cli.server:server",
    "worker": "a3c2.cli.worker:worker",
    "relay": "a3c2.cli.relay:relay",
    "status": "a3c2.cli.status:status",
}


class LazyGroup(click.Group):
    """click's group, with the commands of ``LAZY_COMMANDS`` imported on first use."""

    def list_commands(self, ctx):
        return sorted([*super().list_commands(ctx), *LAZY_COMMANDS])

    def get_command(self, ctx, name):
        if name not in LAZY_COMMANDS:
            return super().get_command(ctx, name)
        module, _, attribute = LAZY_COMMANDS[name].partition(":")
        return getattr(importlib.import_module(module), attribute)


@click.group(cls=LazyGroup)
@click.version_option(package_name="a3c2")
def main():
    """A3C2: multi-agent actor-critic with learned communication, distributed over Zenoh."""


@main.command("envs")
def list_envs():
    """List every environment with its agents, observation and action sizes."""
    rows = []
    for name in envs.names():
        vec = envs.make_vec(name, 1, seed=0)
        agents = ", ".join(f"{n}(obs {d}, act {a})" for n, d, a in zip(vec.agent_names, vec.obs_dims, vec.num_actions))
        summary = envs.registry.entry(name).summary
        rows.append(f"{name}\n  {summary}\n  {vec.num_agents} agents: {_compact(agents)}")
        vec.close()
    click.echo("\n".join(rows))


def _compact(agents: str) -> str:
    parts = agents.split(", ")
    return ", ".join(parts[:3] + ["...", parts[-1]]) if len(parts) > 6 else agents


@main.command("rollout")
@click.option("--env", "env_name", required=True, metavar="ENV", help=ENV_HELP)
@click.option("--episodes", default=100, show_default=True, type=click.IntRange(min=1))
@click.option("--envs-per-worker", "num_envs", default=16, show_default=True, type=click.IntRange(min=1))
@click.option("--seed", default=0, show_default=True, type=int)
def rollout(env_name, episodes, num_envs, seed):
    """Run a uniformly random policy and print the episode return and length."""
    with user_errors(envs.UnknownEnvError):
        vec = envs.make_vec(env_name, num_envs, seed=seed)
    act = random_policy(vec, seed)
    vec.reset()
    finished = []
    while len(finished) < episodes:
        finished += vec.step(act(vec)).episodes
    finished = finished[:episodes]
    returns = np.array([e["return"] for e in finished])
    lengths = np.array([e["length"] for e in finished])
    click.echo(f"{env_name}: {episodes} random-policy episodes: return {returns.mean():.3f} +- {returns.std():.3f}, "
               f"length {lengths.mean():.1f} +- {lengths.std():.1f}")
    vec.close()


if __name__ == "__main__":
    sys.exit(main())
