"""``a3c2 train``: one command, one machine, no other service to start.

By default it starts ``a3c2 server`` and ``--workers`` ``a3c2 worker`` processes on loopback, on
a fresh run name and a free port, and stops them together; the run directory is the server's.
``--in-process`` (``run_in_process``) keeps the server core and the worker loops as threads of
one process instead (A3C style, no Zenoh): the baseline the distributed form is measured
against, and the fast path of tests.
"""

from __future__ import annotations

import json
import os
import secrets
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import click
import torch

from a3c2.cli.errors import UserError
from a3c2.cli.options import BOOLEAN_FLAGS, TRAINING_FLAGS, _param_name, config_from_options, training_options
from a3c2.config import Config, ConfigError
from a3c2.run_log import RunLog
from a3c2.team_builder import EnvShape
from a3c2.trained_team import CONFIG_FILE
from a3c2.transport import free_tcp_port, loopback_endpoint
from envs import UnknownEnvError
from parameter_server.checkpointing import write_checkpoint
from parameter_server.core import ParameterServerCore
from parameter_server.local_service import InProcessService
from worker.loop import WorkerLoop, run_worker_thread


def worker_seed(cfg: Config, index: int) -> int:
    return cfg.train.seed + 1000 * (index + 1)


def prepare_run_dir(out: Path, cfg: Config) -> None:
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out} already holds files; choose a new --out directory")
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG_FILE).write_text(cfg.to_json())


def run_in_process(cfg: Config, out: Path | None, progress: bool = True, on_line=None) -> dict:
    """Train until the step or time limit; returns the last metrics line (each goes to on_line)."""
    torch.set_num_threads(1)
    core = ParameterServerCore(cfg, EnvShape.probe(cfg))
    log = RunLog(out, cfg.train.max_steps, cfg.to_dict(), progress, on_line=on_line)
    service = InProcessService(core, log.add)
    loops = [WorkerLoop(cfg, service, f"w{i}", worker_seed(cfg, i), overlap_push=False)
             for i in range(cfg.train.workers)]
    errors: list[Exception] = []
    threads = [run_worker_thread(loop, errors) for loop in loops]
    start = last_log = time.monotonic()
    last_ckpt = 0
    try:
        while not errors and log.env_steps < cfg.train.max_steps:
            if cfg.train.max_time and time.monotonic() - start >= cfg.train.max_time:
                break
            time.sleep(0.02)
            if time.monotonic() - last_log >= cfg.train.log_interval:
                last_log = time.monotonic()
                log.flush(_server_stats(core))
            if out is not None and core.updates_applied - last_ckpt >= cfg.train.checkpoint_interval:
                last_ckpt = core.updates_applied
                write_checkpoint(out, core, _run_counters(log))
    except KeyboardInterrupt:
        click.echo("interrupted: stopping workers and writing a checkpoint", err=True)
    finally:
        service.stopping.set()
        for loop, th in zip(loops, threads):
            loop.stop_event.set()
            th.join(timeout=30)
            loop.close()
    line = log.flush(_server_stats(core))
    if out is not None:
        write_checkpoint(out, core, _run_counters(log))
    log.close()
    if errors:
        raise errors[0]
    return line


# --- one server and N worker processes on loopback ---------------------------------------------

SERVER_START_TIMEOUT_S = 180.0  # importing torch on two busy cores is slow
SERVER_STOP_TIMEOUT_S = 120.0  # the final checkpoint is written before it exits
WORKER_STOP_TIMEOUT_S = 20.0
POLL_S = 0.2


def run_processes(cfg: Config, flags: list[str], out: Path, progress: bool) -> dict:
    """Train with ``a3c2 server`` + ``a3c2 worker`` processes; returns the last metrics line.

    The children ignore SIGINT, so Ctrl-C reaches only this process, which stops the server
    (SIGTERM: it refuses new pushes, publishes ctl/stop, writes its checkpoint) and the workers
    then stop on ctl/stop, not on a signal race."""
    run = f"train-{os.getpid()}-{secrets.token_hex(3)}"
    endpoint = loopback_endpoint(free_tcp_port())
    server = _spawn(["server", *flags, "--run", run, "--listen", endpoint, "--out", str(out),
                     "--progress" if progress else "--no-progress"], stdout=subprocess.PIPE)
    workers: list[subprocess.Popen] = []
    failure = ""
    previous_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        _wait_until_serving(server)
        for i in range(cfg.train.workers):  # one by one: a Ctrl-C meanwhile still stops those started
            workers.append(_spawn(["worker", "--run", run, "--connect", endpoint, "--id", f"w{i}",
                                   "--seed", str(worker_seed(cfg, i))]))
        failure = _supervise(server, workers)
    except KeyboardInterrupt:
        click.echo("interrupted: stopping the server (it writes a checkpoint) and the workers", err=True)
    except ServerFailed as e:
        failure = str(e)
    finally:
        # A second Ctrl-C must not cut the shutdown short: the server is writing the checkpoint.
        previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            _stop_all(server, workers)
        finally:
            signal.signal(signal.SIGINT, previous_int)
            signal.signal(signal.SIGTERM, previous_term)
    if failure or server.returncode != 0:
        raise click.ClickException(failure or f"the server exited with code {server.returncode}")
    return last_metrics_line(out)


class ServerFailed(Exception):
    pass


def _interrupt(*_args):
    raise KeyboardInterrupt


def _spawn(args: list[str], stdout=None) -> subprocess.Popen:
    # SIG_IGN survives exec, so the child starts with SIGINT ignored (handlers would not).
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return subprocess.Popen([sys.executable, "-m", "a3c2", *args], stdout=stdout, stdin=subprocess.DEVNULL)
    finally:
        signal.signal(signal.SIGINT, previous)


def _wait_until_serving(server: subprocess.Popen) -> None:
    """Block until the server prints its one 'serving' line; then drain its stdout in the back."""
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while time.monotonic() < deadline:
        ready, _, _ = select.select([server.stdout], [], [], POLL_S)
        if ready:
            if server.stdout.readline().startswith(b"serving"):
                threading.Thread(target=server.stdout.read, daemon=True).start()
                return
        if server.poll() is not None:
            raise ServerFailed(f"the server exited with code {server.returncode} before serving")
    raise ServerFailed(f"the server did not start serving within {SERVER_START_TIMEOUT_S:g} s")


def _supervise(server: subprocess.Popen, workers: list[subprocess.Popen]) -> str:
    """Wait for the server to finish the run; a worker that fails ends it (as in-process)."""
    while server.poll() is None:
        for i, w in enumerate(workers):
            if w.poll() not in (None, 0):
                return f"worker w{i} exited with code {w.returncode}"
        time.sleep(POLL_S)
    return ""


def _stop_all(server: subprocess.Popen, workers: list[subprocess.Popen]) -> None:
    if server.poll() is None:
        server.send_signal(signal.SIGTERM)
    _wait_or_kill(server, SERVER_STOP_TIMEOUT_S)
    deadline = time.monotonic() + WORKER_STOP_TIMEOUT_S
    for w in workers:  # they stop on ctl/stop; SIGTERM is for one that missed it
        _wait_or_kill(w, max(deadline - time.monotonic(), 0.1), terminate_first=True)


def _wait_or_kill(proc: subprocess.Popen, timeout: float, terminate_first: bool = False) -> None:
    try:
        proc.wait(timeout=timeout)
        return
    except subprocess.TimeoutExpired:
        pass
    if terminate_first:
        proc.terminate()
        try:
            proc.wait(timeout=5)
            return
        except subprocess.TimeoutExpired:
            pass
    proc.kill()
    proc.wait()


def server_flags(preset: str, env_args, options: dict) -> list[str]:
    """The training flags given to ``a3c2 train``, spelled again for ``a3c2 server``."""
    flags = ["--preset", preset] + (["--paper"] if options.get("paper") else [])
    for flag, *_ in TRAINING_FLAGS:
        value = options.get(_param_name(flag))
        if value is not None:
            flags += [flag, str(value)]
    for flag, *_ in BOOLEAN_FLAGS:
        value = options.get(_param_name(flag))
        if value is not None:
            on, off = flag.split("/")
            flags.append(on if value else off)
    for item in env_args:
        flags += ["--env-arg", item]
    return flags


def last_metrics_line(out: Path) -> dict:
    path = out / "metrics.jsonl"
    lines = path.read_text().splitlines() if path.is_file() else []
    return json.loads(lines[-1]) if lines else {}


def _server_stats(core: ParameterServerCore) -> dict:
    c = core.counters()
    return {"version": c["version"], "updates": c["updates_applied"],
            "updates_rejected": sum(c["updates_rejected"].values()), "staleness_mean": c["staleness_mean"]}


def _run_counters(log: RunLog) -> dict:
    return {"env_steps": log.env_steps, "agent_steps": log.agent_steps, "episodes": log.episodes}


@click.command("train")
@training_options
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path), help="run directory")
@click.option("--progress/--no-progress", default=True, help="show a progress bar")
@click.option("--in-process", is_flag=True,
              help="server core and worker loops as threads of this one process, without Zenoh")
def train(preset, env_args, out, progress, in_process, **options):
    """Train a team: a server and --workers worker processes on loopback (or --in-process)."""
    try:
        cfg = config_from_options(preset, env_args, options)
        EnvShape.probe(cfg)  # an unknown env or bad env argument fails before anything is written
        if in_process:
            prepare_run_dir(out, cfg)
        elif out.exists() and any(out.iterdir()):
            raise ConfigError(f"{out} already holds files; choose a new --out directory")
    except (ConfigError, UnknownEnvError) as e:
        raise UserError(str(e)) from None
    except (TypeError, ValueError) as e:
        raise UserError(f"environment {preset!r} rejected its arguments: {e}") from None
    if in_process:
        line = run_in_process(cfg, out, progress)
    else:
        line = run_processes(cfg, server_flags(preset, env_args, options), out, progress)
    click.echo(f"done: {line.get('env_steps', 0)} env steps, return {line.get('return_mean', float('nan')):.3f}, "
               f"checkpoint in {out}")
