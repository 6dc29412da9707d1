"""``a3c2 relay``: one host's relay between its workers and the run's server; it sums the pushes
its workers make while its last forward is under way into one push (docs/SCALING.md, "Relays")."""

from __future__ import annotations

import socket

import click

from a3c2.cli.errors import user_errors
from a3c2.cli.options import checked_run_name, zenoh_options
from a3c2.cli.server import install_stop_signals
from a3c2.wire.keys import validate_name
from a3c2.wire.transport import TransportError, open_session
from parameter_server.relay_process import RelayProcess

CONNECT_TIMEOUT_S = 10.0


@click.command("relay")
@zenoh_options(listen=True, listen_help="a Zenoh endpoint the host's workers connect to, e.g. tcp/0.0.0.0:7450")
@click.option("--id", "relay_id", default=None, help="relay id, unique in the run (default: the host name); "
              "its workers run with --relay ID")
@click.option("--max-batch", type=click.IntRange(min=1), default=256, show_default=True,
              help="worker pushes one forward may carry at most")
@click.option("--mode", type=click.Choice(["router", "peer"]), default="router", show_default=True,
              help="Zenoh mode: a router also carries its workers' statistics and liveliness to the server")
def relay(run, listen, connect, zenoh_config, relay_id, max_batch, mode):
    """Relay a host's workers' pushes to the run's server, summed into one push per round trip."""
    run = checked_run_name(run)
    with user_errors(ValueError):
        relay_id = validate_name(relay_id or socket.gethostname(), "relay id")
    with user_errors(TransportError):
        session = open_session(connect, listen, zenoh_config, mode,
                               connect_timeout_s=CONNECT_TIMEOUT_S if connect else None)
    with session:
        process = RelayProcess(session, run, relay_id, max_batch)
        install_stop_signals(lambda _reason: process.stop.set())
        where = ", ".join(listen) or "the Zenoh config's endpoints"
        reason = process.serve(ready=lambda: click.echo(f"relaying run {run} as {relay_id} on {where}"))
    core = process.core
    forwards, pushes = (core.forwards_applied, core.gradients_applied) if core is not None else (0, 0)
    click.echo(f"relay {relay_id} stopped: {reason}; {forwards} forwards of {pushes} worker pushes applied")
