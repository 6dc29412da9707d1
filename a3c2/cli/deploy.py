"""``a3c2 deploy``: run a trained team as Zenoh nodes, one per agent, over a lossy channel.

``a3c2 deploy DIR [flags]`` is short for ``a3c2 deploy run DIR [flags]``: the world node here and
one process per agent on loopback. ``a3c2 deploy world DIR`` and ``a3c2 deploy agent --id ID DIR``
run one node each, for teams spread over machines (same ``--run`` everywhere).
"""

from __future__ import annotations

import json
import math
import signal
from pathlib import Path

import click
import torch

import envs
from a3c2.cli.errors import UserError
from a3c2.config import Config, ConfigError, channel_overrides
from a3c2.keys import validate_name
from a3c2.team_builder import EnvShape
from a3c2.trained_team import load_run, team_from_run
from a3c2.transport import TransportError
from deploy.agent_core import AgentCore
from a3c2.seeding import stream_seed
from deploy.agent_node import AgentNode, AgentNodeOptions, NodeError
from deploy.launch import Deployment, LaunchError, LaunchOptions
from deploy.policy import load_agent_policy
from deploy.serial import run_serial
from deploy.summary import describe, summarize
from deploy.team_layout import layout_of, make_env, team_layout
from deploy.world_core import WorldCore, check_miss_action
from deploy.world_node import WorldNode, WorldNodeOptions

DEFAULT_RUN = "deploy"
# In peer mode nobody forwards for others: an agent must accept its teammates' connections (which
# Zenoh's gossip sets up) for messages to go agent to agent. Any interface, any free port.
AGENT_DEFAULT_LISTEN = "tcp/0.0.0.0:0"


class DefaultToRun(click.Group):
    """A group whose first argument, when it is not a subcommand, goes to ``run``."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


@click.group("deploy", cls=DefaultToRun)
def deploy():
    """Run a trained team as Zenoh nodes, one per agent.

    `a3c2 deploy CHECKPOINT_DIR [flags]` is `a3c2 deploy run CHECKPOINT_DIR [flags]`: everything on
    loopback. `world` and `agent` run one node each (agents on other machines; same --run).
    """


def _checkpoint_arg(fn):
    return click.argument("run_dir", metavar="CHECKPOINT_DIR", type=click.Path(path_type=Path))(fn)


def _fault_options(fn):
    fn = click.option("--p-jumble", type=float, default=None, help="override the jumble probability")(fn)
    fn = click.option("--noise", type=float, default=None, help="override the message noise sigma")(fn)
    return click.option("--p-loss", type=float, default=None,
                        help="override the message loss probability (dropped at the receiver, on top of the network)")(fn)


def _policy_options(fn):
    fn = click.option("--sample/--greedy", default=False, help="sample actions instead of taking the most likely")(fn)
    return click.option("--seed", default=12345, show_default=True, type=int,
                        help="environment seed; agent j uses seed + 1000 (j + 1)")(fn)


def _zenoh_options(listen_help: str):
    def decorate(fn):
        fn = click.option("--zenoh-config", type=click.Path(dir_okay=False), default=None,
                          help="a Zenoh config file (mode, routers, TLS, user/password); flags apply on top")(fn)
        fn = click.option("--listen", multiple=True, metavar="ENDPOINT", help=listen_help)(fn)
        fn = click.option("--connect", multiple=True, metavar="ENDPOINT",
                          help="a Zenoh endpoint to connect to, e.g. tcp/HOST:7447 (repeatable)")(fn)
        return click.option("--run", default=DEFAULT_RUN, show_default=True,
                            help="run name: every key lives under a3c2/<run>/")(fn)
    return decorate


def _world_timing_options(fn):
    fn = click.option("--miss-action", default="last", show_default=True,
                      help="action for an agent whose action is missing: 'last' (its last one this episode, "
                           "else 0) or an action index")(fn)
    return click.option("--step-deadline", default=200.0, show_default=True, type=float,
                        help="milliseconds the world waits for the actions of a step")(fn)


def _loaded(run_dir: Path, p_loss, noise, p_jumble) -> tuple[Config, dict, dict]:
    try:
        cfg, params, meta = load_run(run_dir)
        return channel_overrides(cfg, p_loss, noise, p_jumble), params, meta
    except (ConfigError, envs.UnknownEnvError) as e:
        raise UserError(str(e)) from None


def _checked(episodes: int, step_deadline: float, miss_action: str) -> str | int:
    if episodes < 1:
        raise UserError("--episodes must be >= 1")
    if not step_deadline > 0:
        raise UserError("--step-deadline must be > 0 milliseconds")
    if miss_action != "last" and not miss_action.isdigit():
        raise UserError(f"--miss-action must be 'last' or an action index, got {miss_action!r}")
    return miss_action if miss_action == "last" else int(miss_action)


def _echo(result: dict, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(_json_safe(result)))
    else:
        click.echo("\n".join(describe(result)))


def _json_safe(value):
    # NaN (no latency without messages) is not JSON; null says "not measured".
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


# --- everything on loopback ----------------------------------------------------------------------


@deploy.command("run")
@_checkpoint_arg
@click.option("--episodes", default=100, show_default=True, type=int)
@_fault_options
@_world_timing_options
@_policy_options
@click.option("--msg-wait", default=20.0, show_default=True, type=float,
              help="milliseconds an agent waits for a teammate's late message")
@click.option("--start-timeout", default=120.0, show_default=True, type=float, help="seconds for the nodes to come up")
@click.option("--serial", is_flag=True, help="every node in this process, in lockstep, without Zenoh (fast checks)")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def run_command(run_dir, episodes, p_loss, noise, p_jumble, step_deadline, miss_action, seed, sample, msg_wait,
                start_timeout, serial, as_json):
    """Start the world node and one process per agent on loopback, run N episodes, stop them all."""
    miss = _checked(episodes, step_deadline, miss_action)
    cfg, params, meta = _loaded(run_dir, p_loss, noise, p_jumble)
    try:
        team_from_run(cfg, params, meta)  # a checkpoint that does not fit fails here, not in J processes
        check_miss_action(team_layout(cfg), miss)
    except (ConfigError, ValueError) as e:
        raise UserError(str(e)) from None
    torch.set_num_threads(1)
    if serial:
        _echo(run_serial(cfg, params, episodes, seed, greedy=not sample, miss_action=miss), as_json)
        return
    options = LaunchOptions(episodes=episodes, seed=seed, greedy=not sample, step_deadline_s=step_deadline / 1000,
                            msg_wait_s=msg_wait / 1000, miss_action=miss, start_timeout_s=start_timeout)
    try:
        with Deployment(run_dir, cfg, options) as deployment:
            result = deployment.run()
    except (LaunchError, TransportError) as e:
        raise UserError(str(e)) from None
    _echo(result, as_json)


# --- one node each -------------------------------------------------------------------------------


@deploy.command("world")
@_checkpoint_arg
@_zenoh_options("a Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7448 (repeatable)")
@click.option("--episodes", default=100, show_default=True, type=int)
@_world_timing_options
@click.option("--seed", default=12345, show_default=True, type=int, help="environment seed")
@click.option("--agents", "wait_for", type=int, default=None,
              help="start once this many agent nodes are up (default: the whole team)")
@click.option("--start-timeout", default=600.0, show_default=True, type=float,
              help="seconds to wait for them; then start with those that came")
@click.option("--settle", default=1.0, show_default=True, type=float,
              help="seconds between the last node coming up and the first step (links between agents)")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def world_command(run_dir, run, connect, listen, zenoh_config, episodes, step_deadline, miss_action, seed, wait_for,
                  start_timeout, settle, as_json):
    """Run the world node: the environment, stepping with the agent nodes that are there.

    Ctrl-C or SIGTERM ends the run after the step under way and prints the episodes finished."""
    miss = _checked(episodes, step_deadline, miss_action)
    cfg, _, _ = _loaded(run_dir, None, None, None)
    run = _checked_name(run)
    env = make_env(cfg)
    team = layout_of(env, cfg)
    try:
        core = WorldCore(env, team, seed, miss)
    except ValueError as e:
        raise UserError(str(e)) from None
    options = WorldNodeOptions(run=run, listen=list(listen), connect=list(connect), config_file=zenoh_config,
                               step_deadline_s=step_deadline / 1000, settle_s=settle)
    wanted = len(team.agents) if wait_for is None else wait_for
    try:
        with WorldNode(core, options) as world:
            # SIGINT / SIGTERM end the run after the step under way, with the summary of the
            # episodes finished and the agents told to stop (a world across hosts runs long).
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, lambda *_: world.request_stop())
            world.wait_for_agents(set(range(len(team.agents))), start_timeout,
                                  still_starting=lambda: len(world.present) < wanted and not world.stop_requested)
            record = world.run(episodes)
            world.stop_agents()
    except TransportError as e:
        raise UserError(str(e)) from None
    nodes = sorted({x["agent"] for x in record.joined})
    _echo(summarize(cfg, record, core.counters, None, run, nodes), as_json)


@deploy.command("agent")
@click.option("--id", "agent_id", required=True, help="the agent: its name (e.g. agent_0) or index")
@_checkpoint_arg
@_zenoh_options("a Zenoh endpoint to listen on, so teammates connect straight to this node (repeatable; "
                f"default {AGENT_DEFAULT_LISTEN} unless --zenoh-config is given)")
@_fault_options
@_policy_options
@click.option("--msg-wait", default=20.0, show_default=True, type=float,
              help="milliseconds to wait for a teammate's late message")
@click.option("--start-timeout", default=600.0, show_default=True, type=float, help="seconds to wait for the world")
@click.option("--world-grace", default=60.0, show_default=True, type=click.FloatRange(min=0),
              help="seconds to wait for a world node that went away to come back before leaving (a network "
                   "partition longer than Zenoh's 10 s lease looks the same as a world that ended)")
def agent_command(agent_id, run_dir, run, connect, listen, zenoh_config, p_loss, noise, p_jumble, seed, sample,
                  msg_wait, start_timeout, world_grace):
    """Run one agent node: its actor and communication network only."""
    cfg, _, _ = _loaded(run_dir, p_loss, noise, p_jumble)
    run = _checked_name(run)
    torch.set_num_threads(1)
    team = team_layout(cfg)
    try:
        agent = team.resolve(agent_id)
        policy = load_agent_policy(run_dir, cfg, EnvShape.probe(cfg), agent)
    except (ValueError, ConfigError) as e:
        raise UserError(str(e)) from None
    core = AgentCore(cfg, team, agent, policy, stream_seed(seed, agent), greedy=not sample)
    if not listen and zenoh_config is None:
        listen = [AGENT_DEFAULT_LISTEN]
    node = AgentNode(core, AgentNodeOptions(run=run, connect=list(connect), listen=list(listen),
                                            config_file=zenoh_config, msg_wait_s=msg_wait / 1000,
                                            start_timeout_s=start_timeout, world_grace_s=world_grace))
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: node.inbox.request_stop())
    try:
        node.run()
    except (NodeError, TransportError) as e:
        raise UserError(str(e)) from None


def _checked_name(run: str) -> str:
    try:
        return validate_name(run, "run name")
    except ValueError as e:
        raise UserError(str(e)) from None
