"""``a3c2 bounds``: an environment's reference returns: the random policy, a scripted team and an oracle."""

from __future__ import annotations

import json

import click

import envs
from a3c2.cli.errors import UserError, user_errors
from a3c2.cli.options import ENV_HELP, apply_options, env_arg_option
from a3c2.config import Config, ConfigError, EnvConfig, config_from_preset, team_table
from a3c2.tools.evaluation import result_lines
from a3c2.tools.policy_bounds import POLICIES, measure
from envs.oracles import ORACLES
from envs.scripted_teams import SCRIPTED_TEAMS

SCRIPTED = {"oracle": ORACLES, "scripted": SCRIPTED_TEAMS}  # policy -> the envs that have one


def env_config(preset: str | None, env: str | None, env_args) -> EnvConfig:
    """The environment of ``--preset`` (its name and kwargs) or ``--env``, with ``--env-arg`` on top."""
    if (preset is None) == (env is None):
        raise UserError("give exactly one of --preset and --env")
    with user_errors(ConfigError):
        cfg = config_from_preset(preset) if preset is not None else Config(env=EnvConfig(name=env))
        return apply_options(cfg, env_args, {}).env


def native_env(env: EnvConfig) -> bool:
    """Build the environment once (an unknown one or arguments it refuses are user errors, caught
    before any episode runs); True when it runs a native core with Discrete actions, which the
    scripted policies read and choose from (they have no Box form)."""
    try:
        vec = envs.make_vec(env.name, 1, seed=0, **env.kwargs)
    except envs.UnknownEnvError as e:
        raise UserError(str(e).splitlines()[0]) from None
    except (TypeError, ValueError) as e:
        line = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UserError(line if line.startswith(env.name) else f"{env.name}: {line}") from None
    native = hasattr(vec, "core") and not any(getattr(vec.core, "action_boxes", ()))
    vec.close()
    return native


def chosen_policies(env: EnvConfig, policy: str) -> tuple[str, ...]:
    """The policies to measure: ``all`` is every one this env has; one named that it lacks is an error."""
    native = native_env(env)
    has = {name: native and env.name in envs_with for name, envs_with in SCRIPTED.items()}
    if policy == "all":
        return tuple(p for p in POLICIES if p == "random" or has[p])
    chosen = ("random", "oracle") if policy == "both" else (policy,)
    for p in chosen:
        if p != "random" and not has[p]:
            raise UserError(f"{env.name}: no {p} here; it exists for the native cores of "
                            f"{', '.join(SCRIPTED[p])} with Discrete actions (no --env-arg backend=mpe2, "
                            "no continuous_actions); --policy random runs on any env")
    return chosen


@click.command("bounds")
@click.option("--preset", default=None, help="take the environment and its arguments from a preset")
@click.option("--env", "env_name", default=None, metavar="ENV", help=ENV_HELP)
@env_arg_option
@click.option("--episodes", default=100, show_default=True, type=int)
@click.option("--seed", default=12345, show_default=True, type=int)
@click.option("--policy", default="all", show_default=True, type=click.Choice([*POLICIES, "both", "all"]),
              help="all: every policy the env has; both: random and oracle")
@click.option("--team", "team_specs", multiple=True, metavar="A,B",
              help="agents A and B form one team, for the return per team (repeatable, as for train)")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object: policy -> result")
def bounds_command(preset, env_name, env_args, episodes, seed, policy, team_specs, as_json):
    """The random policy (lower bound), a scripted team that knows what a learned team knows, and
    the scripted oracle with privileged information (upper bound), measured as `a3c2 eval` measures
    a checkpoint: mean/std return, mean length and every env metric."""
    if episodes < 1:
        raise UserError("--episodes must be >= 1")
    env = env_config(preset, env_name, env_args)
    chosen = chosen_policies(env, policy)
    with user_errors(ConfigError):
        teams = team_table(team_specs)
        results = {name: measure(env.name, name, episodes, seed, teams=teams, **env.kwargs) for name in chosen}
    lines = [line for result in results.values() for line in result_lines(result)]
    click.echo(json.dumps(results) if as_json else "\n".join(lines))
