"""A worker as a process: Zenoh session, liveliness token, stop subscription, and the worker loop
over ``ZenohParameterService``.

The worker needs no preset of its own: the run's config comes with the parameters from
``ps/params``; only B (``--envs-per-worker``), the rollouts per push (``--accumulate``) and the seed
are the worker's to choose. It stops,
exiting 0, on a ``ctl/stop`` publication of its run, on a ``stopping`` reply, or on SIGTERM /
SIGINT (then without waiting for the server).
"""

from __future__ import annotations

import sys
import threading
from typing import Callable

import zenoh

from a3c2.algo.seeding import id_stream, stream_seed
from a3c2.config import Config, ConfigError
from a3c2.wire.asking import ServerWait
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol.control import is_stop
from a3c2.wire.transport import TransportError, is_refusal, open_session
from worker.loop import WorkerLoop
from worker.zenoh_service import StopRequested, ZenohParameterService

CONNECT_TIMEOUT_S = 2.0


def say_on_stderr(worker_id: str) -> Callable[[str], None]:
    return lambda text: print(f"worker {worker_id}: {text}", file=sys.stderr, flush=True)


def open_worker_session(connect: list[str], config_file: str | None, stop: threading.Event,
                        say: Callable[[str], None], quiet_until: float = 0.0) -> zenoh.Session:
    """A session connected to ``connect`` (or the config file's endpoints), waiting with backoff
    while nobody listens there; refused credentials and bad settings raise TransportError."""
    timeout = CONNECT_TIMEOUT_S if connect or config_file else None
    waiting = ServerWait(say, stop, quiet_until)
    while True:
        try:
            session = open_session(connect, (), config_file, connect_timeout_s=timeout)
        except TransportError as error:
            message = str(error)
            # A refused handshake (credentials, TLS) is the user's to fix, not to wait out.
            if not message.startswith("cannot connect") or is_refusal(message):
                raise
            waiting.wait(message)
            if stop.is_set():
                raise StopRequested("stopped while waiting to connect") from None
            continue
        waiting.answered()
        return session


def run_worker(session: zenoh.Session, run: str, worker_id: str, stop: threading.Event,
               envs_per_worker: int | None = None, seed: int | None = None, quiet_until: float = 0.0,
               accumulate: int | None = None, relay: str | None = None) -> str:
    """Train until told to stop; returns why it stopped."""
    keys = RunKeys(run)
    say = say_on_stderr(worker_id)
    token = session.liveliness().declare_token(keys.alive_worker(worker_id))
    stop_sub = session.declare_subscriber(keys.ctl_stop, lambda sample: _on_stop(sample, run, stop))
    service = ZenohParameterService(session, run, worker_id, stop, say, quiet_until, relay)

    def configure(config: dict) -> tuple[Config, int]:
        cfg = worker_config(config, envs_per_worker, accumulate)
        return cfg, stream_seed(cfg.train.seed, id_stream(worker_id)) if seed is None else seed

    loop = None
    try:
        loop = WorkerLoop(service, worker_id, configure)
        loop.stop_event = stop
        loop.run()
        return "told to stop"
    except StopRequested as stopped:
        return str(stopped)
    finally:
        if loop is not None:
            loop.close()
        service.close()
        stop_sub.undeclare()
        token.undeclare()


def worker_config(config: dict, envs_per_worker: int | None, accumulate: int | None = None) -> Config:
    """The run's config as the server sent it, with this worker's B and accumulation where given;
    one this build cannot run is a ConfigError."""
    cfg = Config.from_dict(config)
    if envs_per_worker is not None:
        cfg.train.envs_per_worker = envs_per_worker
    if accumulate is not None:
        cfg.train.accumulate = accumulate
    try:
        return cfg.check()
    except (TypeError, ValueError) as error:  # a field of the wrong type (ConfigError is a ValueError)
        raise ConfigError(str(error)) from None


def _on_stop(sample: zenoh.Sample, run: str, stop: threading.Event) -> None:
    if is_stop(sample.payload.to_bytes(), run):
        stop.set()
