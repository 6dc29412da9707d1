"""``a3c2 worker``: one worker process of a run, on any machine that reaches the server; its config
comes from the server, and it waits while the server is away (docs/DISTRIBUTED.md)."""

from __future__ import annotations

import os
import re
import socket
import threading
import time

import click

from a3c2.cli.errors import UserError, user_errors
from a3c2.cli.options import checked_run_name, zenoh_options
from a3c2.cli.server import install_stop_signals
from a3c2.config import ConfigError
from a3c2.wire.keys import validate_name
from a3c2.wire.transport import TransportError
from envs import UnknownEnvError
from worker.process import open_worker_session, run_worker, say_on_stderr
from worker.zenoh_service import StopRequested


def default_worker_id() -> str:
    host = re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname()) or "host"
    return f"{host}-{os.getpid()}"


@click.command("worker")
@zenoh_options(listen=False)
@click.option("--id", "worker_id", default=None, help="worker id, unique in the run (default: <host>-<pid>)")
@click.option("--envs-per-worker", type=click.IntRange(min=1), default=None,
              help="B, vectorized env copies (default: the run's)")
@click.option("--accumulate", type=click.IntRange(min=1), default=None, metavar="K",
              help="sum K rollouts' gradients, computed on the same parameters, into one push (default: the run's)")
@click.option("--seed", type=int, default=None, help="seed (default: the run's seed + a number from the id)")
@click.option("--relay", default=None, metavar="ID",
              help="push through the relay ID (a3c2 relay) and ask the server itself while it does not answer")
@click.option("--quiet-start", type=click.FloatRange(min=0), default=0.0, metavar="SECONDS",
              help="say nothing of a server that does not answer in the first SECONDS (one starting beside it)")
def worker(run, connect, zenoh_config, worker_id, envs_per_worker, accumulate, seed, relay, quiet_start):
    """Act in B environments, push gradients to the run's server, receive its parameters."""
    run = checked_run_name(run)
    with user_errors(ValueError):
        worker_id = validate_name(worker_id or default_worker_id(), "worker id")
        relay = None if relay is None else validate_name(relay, "relay id")
    stop = threading.Event()
    install_stop_signals(lambda _reason: stop.set())
    say = say_on_stderr(worker_id)
    quiet_until = time.monotonic() + quiet_start
    try:
        with user_errors(TransportError):
            session = open_worker_session(list(connect), zenoh_config, stop, say, quiet_until)
    except StopRequested:
        return
    with session:
        try:
            reason = run_worker(session, run, worker_id, stop, envs_per_worker, seed, quiet_until, accumulate, relay)
        except (ConfigError, UnknownEnvError) as e:
            raise UserError(f"the server's config does not fit this worker: {e}") from None
    say(f"stopped ({reason})")
