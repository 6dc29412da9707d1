"""How many updates/s one ``a3c2 server`` sustains, and where it saturates.

Synthetic workers push precomputed gradients (with ``want_params``, as real workers sync) as
fast as the server answers, each in a closed loop (one push in flight per worker). For each
worker count, after a warm-up, over a window of ``--seconds`` it reports:

* updates/s applied (the server's ``ps/status``, two samples bracketing the window);
* the push round trip as the synthetic workers see it (encode, query, reply, decode): median
  and p99 over every push that ended in the window;
* staleness: the server's mean over the window (from its cumulative ``staleness_mean``) and
  the max over the window (the ``staleness`` the replies carried);
* CPU: the server process (``/proc/PID/stat``, in cores) and its busiest thread (the update
  thread once it saturates), the synthetic workers' processes, and the whole machine
  (``/proc/stat``), so what else ran on the cores is visible.

``--hosts 0`` runs everything on loopback. ``--hosts N`` (N >= 1, root, Linux) builds network
namespaces with ``tests/netns_hosts.py`` (a bridge, 10.213.0.0/24): the server on one host, the
synthetic worker processes spread round-robin over N worker hosts, real TCP between them. The
namespaces and every process started here are removed at the end, pass or fail.

``--coalesce 1 8`` starts one server per value (each its own run and port) and measures them one
after the other at every worker count, so the setups of a row share the machine's load alike and
their ratio is what to read; ``--accumulate 1 4`` makes every synthetic push the sum of that many
rollouts' gradients (the rollouts are not run: a push costs the server the same whatever K, and
carries K rollouts). Pushes applied/s (the server's ``updates_applied``) are worker gradients;
Adam steps/s (its ``version``) are fewer where pushes were coalesced. The servers serve the whole
sweep (fresh runs; each worker count and K uses fresh worker ids), so importing torch is paid once.

Synthetic workers are threads: ``--threads-per-process`` (default 8) per process, each thread
with its own ``ZenohParameterService`` on the process's one Zenoh session. 32 Python processes
on 2 cores would spend more CPU on their own sessions and interpreters than the server spends on
updates; threads share one session and wait on replies with the GIL released. With more workers
than cores the numbers measure the machine as much as the server (docs/SCALING.md).

``--cost`` instead times, in-process and without Zenoh, each step of one push as the server and
a worker do it (``a3c2/wire/protocol/training.py``, ``ParameterServerCore``).

    python -m benchmarks.ps_throughput                               # loopback, 1..32 workers
    python -m benchmarks.ps_throughput --hosts 2 --out hosts2.json   # namespaces, 2 worker hosts
    python -m benchmarks.ps_throughput --coalesce 1 8 --accumulate 1 4   # before/after, one run
    python -m benchmarks.ps_throughput --cost

It is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import secrets
import signal
import statistics
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

from a3c2.wire import transport
from a3c2.wire.service import GradientPush, PushReply, Snapshot

ROOT = Path(__file__).resolve().parent.parent  # the checkout: tests/ holds the namespace hosts

PORT = 7447  # namespace hosts each have their own ports
WARMUP_S = 2.0
START_TIMEOUT_S = 120.0  # importing torch on two shared cores
JOIN_TIMEOUT_S = 60.0
STATUS_PERIOD_S = 0.25
QUIET_THREADS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
CLK_TCK = os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------------------------------------
# The synthetic workers (a process of them: ``--synthetic-host RUN ENDPOINT RELAY K ID...``; RELAY "-": none)


def gradients_like(params: dict, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {g: {n: (rng.standard_normal(a.shape) * 1e-3).astype(np.float32) for n, a in t.items()}
            for g, t in params.items()}


def team_shapes(config: dict) -> dict:
    """The parameter shapes of the run's team, which ``connect`` checks the parameters against."""
    from a3c2.algo.build_team import build_team
    from a3c2.algo.env_shape import EnvShape
    from a3c2.config import Config

    cfg = Config.from_dict(config).check()
    return build_team(cfg, EnvShape.probe(cfg)).shapes()


def synthetic_host(run: str, endpoint: str, accumulate: int, relay: str, ids: list[str]) -> None:
    """One thread per id, each pushing again and again until SIGTERM, every push the sum of
    ``accumulate`` rollouts' gradients (``summed_gradients``, as a worker with ``--accumulate``
    adds them; the rollouts themselves are not run), through ``relay`` unless it is "-"; then one
    JSON line: per id, [monotonic end time, round trip s, staleness] of every applied push."""
    from a3c2.algo.gradients import summed_gradients
    from worker.zenoh_service import ZenohParameterService

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    samples: dict[str, list] = {i: [] for i in ids}
    with transport.open_session([endpoint], connect_timeout_s=30) as session:
        def pusher(worker_id: str) -> None:
            service = ZenohParameterService(session, run, worker_id, stop, lambda text: None,
                                            relay=None if relay == "-" else relay)
            try:
                snapshot = service.connect(team_shapes).snapshot
            except Exception:  # StopRequested: stopped before the server answered
                return
            rollouts = [gradients_like(snapshot.params, seed) for seed in range(accumulate)]
            version, push_id, out = snapshot.version, 0, samples[worker_id]
            incarnation = secrets.token_hex(8)
            while not stop.is_set():
                push_id += 1
                started = time.monotonic()
                grads = summed_gradients(rollouts)
                reply = service.push(GradientPush(worker_id, incarnation, push_id, version, grads))
                ended = time.monotonic()
                if reply.accepted:
                    out.append((ended, ended - started, reply.staleness))
                version = reply.version
            service.close()

        threads = [threading.Thread(target=pusher, args=(i,), daemon=True) for i in ids]
        for t in threads:
            t.start()
        stop.wait()
        for t in threads:
            t.join(timeout=30)
    print(json.dumps(samples), flush=True)


# ---------------------------------------------------------------------------------------------
# CPU counters


def process_cpu(pid: int) -> tuple[float, dict[int, tuple[str, float]]]:
    """(CPU seconds of the process, {tid: (thread name, CPU seconds)})."""
    def ticks(path: Path) -> float:
        fields = path.read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime

    base = Path(f"/proc/{pid}")
    threads = {}
    for task in (base / "task").iterdir():
        try:
            threads[int(task.name)] = ((task / "comm").read_text().strip(), ticks(task / "stat"))
        except (FileNotFoundError, ProcessLookupError):
            pass  # a thread that ended
    return ticks(base / "stat"), threads


def machine_cpu() -> tuple[float, float]:
    """(busy CPU seconds, total CPU seconds) of the machine since boot."""
    fields = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = fields[3] + fields[4]
    return (sum(fields[:8]) - idle) / CLK_TCK, sum(fields[:8]) / CLK_TCK


def cpu_sample(server_pid: int, pushers: list[int], relays: list[int] = ()) -> dict:
    server, threads = process_cpu(server_pid)
    return {"t": time.monotonic(), "server": server, "threads": threads, "pushers": cpu_of(pushers),
            "relays": cpu_of(relays), "machine": machine_cpu()}


def cpu_of(pids) -> float:
    total = 0.0
    for pid in pids:
        try:
            total += process_cpu(pid)[0]
        except FileNotFoundError:
            pass
    return total


def cpu_between(a: dict, b: dict) -> dict:
    dt = b["t"] - a["t"]
    busy = sorted(((b["threads"][tid][1] - a["threads"][tid][1], b["threads"][tid][0])
                   for tid in b["threads"] if tid in a["threads"]), reverse=True) or [(0.0, "?")]
    busiest = busy[0]
    machine = (b["machine"][0] - a["machine"][0]) / dt
    return {
        "server_cpu_cores": (b["server"] - a["server"]) / dt,
        "server_top_thread_cores": busiest[0] / dt,
        "server_top_thread": busiest[1],
        "pushers_cpu_cores": (b["pushers"] - a["pushers"]) / dt,
        "relays_cpu_cores": (b.get("relays", 0.0) - a.get("relays", 0.0)) / dt,
        "server_threads_cores": [[name, round(c / dt, 3)] for c, name in busy[:5]],
        "machine_busy_cores": machine,
        # what else ran: the status watch, and whatever else shares the machine
        "rest_cpu_cores": machine - (b["server"] - a["server"] + b["pushers"] - a["pushers"]
                                     + b.get("relays", 0.0) - a.get("relays", 0.0)) / dt,
        "machine_cores": (b["machine"][1] - a["machine"][1]) / dt,
    }


# ---------------------------------------------------------------------------------------------
# The sweep


class Bench:
    """Where the processes run: loopback, or a server host and N worker hosts (namespaces)."""

    def __init__(self, hosts: int, directory: Path):
        from tests.cli_process import Processes

        self.hosts, self.net = hosts, None
        if hosts == 0:
            self.procs = Processes(directory)
        else:
            from tests.netns_hosts import Network, why_unavailable

            reason = why_unavailable()
            if reason:
                raise SystemExit(f"--hosts {hosts}: {reason}")
            self.net = Network(directory)
            self.procs = self.net.procs
            try:
                self.net.open()
                self.server_host, *self.worker_hosts = self.net.add("server", *(f"w{i}" for i in range(hosts)))
            except BaseException:
                self.close(quiet=True)
                raise

    def server_endpoint(self, index: int) -> tuple[str, str]:
        """(where workers connect, where it listens) for the ``index``-th server of the run."""
        if self.net is None:
            endpoint = transport.loopback_endpoint(transport.free_tcp_port())
            return endpoint, endpoint
        return self.server_host.endpoint("tcp", PORT + index), f"tcp/0.0.0.0:{PORT + index}"

    def relay_endpoint(self, server_index: int, j: int) -> tuple[str, str]:
        """(where workers connect, where it listens) for relay ``j`` of the ``server_index``-th server."""
        if self.net is None:
            endpoint = transport.loopback_endpoint(transport.free_tcp_port())
            return endpoint, endpoint
        port = PORT + 100 + 16 * server_index + j
        return self.worker_hosts[j % self.hosts].endpoint("tcp", port), f"tcp/0.0.0.0:{port}"

    def start(self, name: str, host_index: int | None, argv: list[str]):
        """A process: on the server's host (None) or on worker host ``host_index``."""
        if self.net is None:
            return self.procs.start_argv(name, argv, env=dict(os.environ, **QUIET_THREADS))
        host = self.server_host if host_index is None else self.worker_hosts[host_index % self.hosts]
        return self.net.start(host, name, *argv)

    def close(self, quiet: bool) -> None:
        if quiet:  # the logs are only worth printing when something went wrong
            self.procs.show_logs = lambda *a, **k: None
        if self.net is not None:
            self.net.close()
        else:
            self.procs.kill_all()
            self.procs.show_logs()


def statuses(proc) -> list[tuple[float, dict]]:
    from tests.netns_status_watch import read

    return [(t, s) for t, s in read(proc.stdout()) if s is not None]


def wait_until(predicate, timeout: float, what: str, period: float = 0.1):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(period)
    return value


class Served:
    """One server of the sweep (its own run, port and status watch), at one ``--coalesce``, with
    ``relays`` relays in front of it (``a3c2 relay``; on namespace hosts, relay j on worker host j)."""

    def __init__(self, bench: Bench, index: int, preset: str, coalesce: int, relays: int = 0):
        self.coalesce, self.relays, self.run = coalesce, relays, f"bench-tp-{uuid.uuid4().hex[:8]}"
        self.endpoint, listen = bench.server_endpoint(index)
        self.proc = bench.start(f"server-c{coalesce}-r{relays}", None, [
            sys.executable, "-m", "a3c2", "server", "--preset", preset, "--run", self.run, "--listen", listen,
            "--max-steps", str(10**12), "--coalesce", str(coalesce), "--no-progress"])
        self.watch = None
        self.index, self.relay_procs, self.relay_endpoints = index, [], []

    def start_relays(self, bench: Bench) -> None:
        for j in range(self.relays):
            connect, listen = bench.relay_endpoint(self.index, j)
            proc = bench.start(f"relay-{self.index}-{j}", j, [
                sys.executable, "-m", "a3c2", "relay", "--run", self.run, "--connect", self.endpoint,
                "--listen", listen, "--id", f"r{j}"])
            wait_until(lambda p=proc: "relaying" in p.stdout() or not p.alive(), START_TIMEOUT_S, "a relay")
            if not proc.alive():
                raise RuntimeError(f"a relay exited: {proc.stderr()[-2000:]}")
            self.relay_procs.append(proc)
            self.relay_endpoints.append(connect)

    def route(self, j: int) -> tuple[str, str]:
        """(endpoint, relay id or "-") for synthetic worker process j."""
        if not self.relays:
            return self.endpoint, "-"
        return self.relay_endpoints[j % self.relays], f"r{j % self.relays}"

    def wait_serving(self, bench: Bench) -> None:
        proc = self.proc
        wait_until(lambda: "serving" in proc.stdout() or not proc.alive(), START_TIMEOUT_S, "the server")
        if not proc.alive():
            raise RuntimeError(f"the server exited: {proc.stderr()[-2000:]}")
        self.start_relays(bench)
        self.watch = bench.start(f"status-watch-c{self.coalesce}-r{self.relays}", None, [
            sys.executable, "-m", "tests.netns_status_watch", "--run", self.run, "--connect", self.endpoint,
            "--period", str(STATUS_PERIOD_S)])


def measure(bench: Bench, served: Served, workers: int, accumulate: int, seconds: float, per_process: int) -> dict:
    server, watch = served.proc, served.watch
    ids = [f"n{workers}k{accumulate}-{i}" for i in range(workers)]
    count = max(math.ceil(workers / per_process), min(workers, max(bench.hosts, 1)))
    groups = [ids[j::count] for j in range(count)]  # worker i in process i % count
    pushers = [bench.start(f"pushers-c{served.coalesce}-r{served.relays}-k{accumulate}-{workers}-{j}", j, [
        sys.executable, __file__, "--synthetic-host", served.run, *served.route(j), str(accumulate), *group])
        for j, group in enumerate(groups)]
    relay_pids = [p.pid for p in served.relay_procs]
    try:
        def all_pushing():
            assert server.alive(), server.stderr()[-2000:]
            assert all(p.alive() for p in pushers), [p.stderr()[-2000:] for p in pushers if not p.alive()]
            series = statuses(watch)
            return series and all(series[-1][1]["workers"].get(i, {}).get("updates_applied", 0) for i in ids)

        wait_until(all_pushing, JOIN_TIMEOUT_S, f"{workers} synthetic workers to push")
        time.sleep(WARMUP_S)
        cpu0, t0 = cpu_sample(server.pid, [p.pid for p in pushers], relay_pids), time.monotonic()
        time.sleep(seconds)
        cpu1, t1 = cpu_sample(server.pid, [p.pid for p in pushers], relay_pids), time.monotonic()
        load = os.getloadavg()[0]
        wait_until(lambda: statuses(watch)[-1][0] > t1, 10, "a status after the window")
    finally:
        for p in pushers:
            p.signal(signal.SIGTERM)
        for p in pushers:
            p.wait(30)
    series = statuses(watch)
    (ta, first), (tb, last) = [s for s in series if s[0] >= t0][0], [s for s in series if s[0] <= t1][-1]
    applied = last["updates_applied"] - first["updates_applied"]
    steps = last["version"] - first["version"]
    samples = [s for p in pushers for rows in json.loads(p.stdout().splitlines()[-1]).values() for s in rows
               if t0 <= s[0] <= t1]
    rtt = np.asarray([s[1] for s in samples]) * 1e3
    stale = [s[2] for s in samples]
    cpu = cpu_between(cpu0, cpu1)
    pushes_per_s = applied / (tb - ta)
    return {
        "coalesce": served.coalesce, "relays": served.relays, "accumulate": accumulate, "workers": workers,
        "processes": count,
        # a push is one worker gradient: ``updates_applied`` counts pushes, the version counts Adam steps
        "updates_per_s": pushes_per_s,
        "rollout_gradients_per_s": accumulate * pushes_per_s,
        "steps_per_s": steps / (tb - ta),
        "pushes_per_step": applied / max(steps, 1),
        "server_cpu_ms_per_push": 1e3 * cpu["server_cpu_cores"] / max(pushes_per_s, 1e-9),
        "pushes_per_s_workers": len(samples) / (t1 - t0),
        "rtt_median_ms": float(np.median(rtt)), "rtt_p99_ms": float(np.percentile(rtt, 99)),
        "staleness_mean": (last["staleness_mean"] * last["updates_applied"]
                           - first["staleness_mean"] * first["updates_applied"]) / max(applied, 1),
        "staleness_max": max(stale, default=0), "staleness_max_run": last["staleness_max"],
        "refused": sum(last["updates_rejected"].values()),
        **cpu, "load_1min": load,
    }


def sweep(args) -> list[dict]:
    """Every worker count, and at each the setups (``--coalesce`` x ``--accumulate``) one after
    the other, so that what else the machine runs weighs on the setups of a row alike."""
    with tempfile.TemporaryDirectory(prefix="ps-throughput-") as directory:
        bench = Bench(args.hosts, Path(directory))
        ok = False
        try:
            setups = [(c, r) for c in args.coalesce for r in args.relays]
            servers = [Served(bench, i, args.preset, c, r) for i, (c, r) in enumerate(setups)]
            for served in servers:
                served.wait_serving(bench)
            rows = []
            for w in args.workers:
                for served in servers:
                    for k in args.accumulate:
                        rows.append(measure(bench, served, w, k, args.seconds, args.threads_per_process))
                        print(json.dumps(rows[-1]), flush=True)
            ok = True
            return rows
        finally:
            bench.close(quiet=ok)


def table(rows: list[dict], where: str) -> str:
    lines = [f"| {where}: synthetic workers (processes) | coalesce | relays | accumulate | pushes applied/s "
             "| rollout gradients/s | Adam steps/s (pushes a step) | server CPU ms a push | RTT median ms "
             "| RTT p99 ms | staleness mean / max | server CPU (cores) | busiest server thread "
             "| synthetic workers' CPU | relays' CPU | rest of machine | machine busy (of cores) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['workers']} ({r['processes']}) | {r['coalesce']} | {r.get('relays', 0)} | "
                     f"{r['accumulate']} | "
                     f"{r['updates_per_s']:,.0f} | {r['rollout_gradients_per_s']:,.0f} | "
                     f"{r['steps_per_s']:,.0f} ({r['pushes_per_step']:.2f}) | {r['server_cpu_ms_per_push']:.3f} | "
                     f"{r['rtt_median_ms']:.2f} | {r['rtt_p99_ms']:.2f} | "
                     f"{r['staleness_mean']:.2f} / {r['staleness_max']} | "
                     f"{r['server_cpu_cores']:.2f} | {r['server_top_thread_cores']:.2f} | "
                     f"{r['pushers_cpu_cores']:.2f} | {r.get('relays_cpu_cores', 0.0):.2f} | "
                     f"{r['rest_cpu_cores']:.2f} | "
                     f"{r['machine_busy_cores']:.2f} / {r['machine_cores']:.1f} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# --echo: the server's Zenoh shell alone


def echo_server(endpoint: str, key: str, reply_bytes: int) -> None:
    """The server's threading (callbacks enqueue, one thread answers) replying a fixed payload:
    what a query costs the server with no decode, Adam or packing. Runs until SIGTERM."""
    import queue

    stop, requests = threading.Event(), queue.Queue()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    blob = bytes(reply_bytes)
    with transport.open_session([], [endpoint]) as session:
        queryable = session.declare_queryable(key, lambda q: requests.put(q))

        def answer():
            while (q := requests.get()) is not None:
                with q:
                    q.payload.to_bytes() if q.payload is not None else b""
                    q.reply(key, blob)

        updater = threading.Thread(target=answer, daemon=True)
        updater.start()
        print("serving", flush=True)
        stop.wait()
        requests.put(None)
        updater.join(timeout=10)
        queryable.undeclare()


def echo(workers: list[int], seconds: float, request_bytes: int, reply_bytes: int) -> list[dict]:
    from tests.cli_process import Processes

    rows = []
    with tempfile.TemporaryDirectory(prefix="ps-echo-") as directory:
        procs = Processes(Path(directory))
        ok = False
        try:
            endpoint, key = transport.loopback_endpoint(transport.free_tcp_port()), "bench/echo"
            server = procs.start_argv("echo", [sys.executable, __file__,
                                               "--echo-server", endpoint, key, str(reply_bytes)])
            wait_until(lambda: "serving" in server.stdout() or not server.alive(), START_TIMEOUT_S, "the echo server")
            payload = bytes(request_bytes)
            with transport.open_session([endpoint], connect_timeout_s=10) as session:
                for w in workers:
                    stop, counts = threading.Event(), [0] * w

                    def client(i, stop=stop, counts=counts):
                        while not stop.is_set():
                            assert transport.query(session, key, payload, 10).ok
                            counts[i] += 1

                    threads = [threading.Thread(target=client, args=(i,), daemon=True) for i in range(w)]
                    for t in threads:
                        t.start()
                    time.sleep(WARMUP_S / 2)
                    n0, cpu0 = sum(counts), cpu_sample(server.pid, [os.getpid()])
                    time.sleep(seconds)
                    n1, cpu1 = sum(counts), cpu_sample(server.pid, [os.getpid()])
                    stop.set()
                    for t in threads:
                        t.join(timeout=30)
                    rows.append({"workers": w, "queries_per_s": (n1 - n0) / (cpu1["t"] - cpu0["t"]),
                                 **cpu_between(cpu0, cpu1)})
                    print(json.dumps(rows[-1]), flush=True)
            ok = True
        finally:
            if ok:
                procs.show_logs = lambda *a, **k: None
            procs.kill_all()
            procs.show_logs()
    return rows


# ---------------------------------------------------------------------------------------------
# --cost: one push's steps, in-process


def cost(preset: str, repeats: int) -> dict:
    """Median ms of each step of one push as the server and a worker do it (no Zenoh)."""
    import torch

    from a3c2.algo.env_shape import EnvShape
    from a3c2.config import config_from_preset
    from a3c2.wire import codec as wire
    from a3c2.wire.protocol import training as messages
    from parameter_server.core import ParameterServerCore, check_groups_of_arrays

    torch.set_num_threads(1)  # as a3c2 server does
    cfg = config_from_preset(preset).check()
    core = ParameterServerCore(cfg, EnvShape.probe(cfg))
    run, layouts = "bench", messages.group_layouts(core.expected)
    limit = messages.request_limit_bytes(core.expected)
    grads = gradients_like(core.snapshot().params)
    times: dict[str, list[float]] = {}

    def timed(name, fn, *a):
        started = time.perf_counter()
        out = fn(*a)
        times.setdefault(name, []).append(time.perf_counter() - started)
        return out

    def set_grads(g):
        for group, named in core._params.items():
            for n, p in named.items():
                p.grad = torch.from_numpy(np.ascontiguousarray(g[group][n], dtype=np.float32))

    for i in range(20 + repeats):
        base = core.version
        payload = timed("worker: encode_push (flatten + msgpack)", messages.encode_push, run,
                        GradientPush("w", "inc", 10**9 + i, base, grads))
        push = timed("server: decode_push (unpack, copy, unflatten)", messages.decode_push, payload, run,
                           limit, layouts)
        timed("server: validate (check_tensors)", lambda push=push: (check_groups_of_arrays(push.grads),
                                                                      wire.check_tensors(push.grads, core.expected)))
        timed("server: set .grad from arrays", set_grads, push.grads)
        timed("server: Adam step (fused kernel, a3c2.algo.optimizer)", core.optimizer.step)
        core.version += 1
        core.updates_applied += 1
        snapshot = Snapshot(core.version, timed("server: snapshot (copy parameters)", core.team.param_arrays))
        core._snapshot = snapshot
        timed("server: pack parameters (Snapshot.packed)", snapshot.packed)
        reply = timed("server: push_reply (splice)", messages.push_reply, run,
                      PushReply(True, core.version, 0, snapshot))
        timed("worker: decode reply (check shapes and finite, copy)", messages.decode_push_reply, reply, run,
              core.expected)
        # the whole server side as the update thread runs it, for a check of the sum
        started = time.perf_counter()
        push = messages.decode_push(payload, run, limit, layouts)
        done = core.push(GradientPush(f"total{i}", "inc", 1, core.version, push.grads))
        messages.push_reply(run, done)
        times.setdefault("server total: decode + core.push + pack + reply", []).append(time.perf_counter() - started)
    # the same kernel through torch.optim (its per-step Python: grouping, hooks, profiler records),
    # and torch.optim's foreach implementation
    for name, fused in (("Adam step, torch.optim.Adam(fused=True)", True), ("Adam step (foreach, not fused)", False)):
        opt = torch.optim.Adam(core.team.parameters(), lr=cfg.train.lr, foreach=not fused, fused=fused)
        for _ in range(20 + repeats):
            timed(f"server: {name}", opt.step)
    floats = sum(a.size for t in grads.values() for a in t.values())
    return {"preset": preset, "parameters": floats, "groups": len(grads), "request_bytes": len(payload),
            "reply_bytes": len(reply), "median_ms": {k: 1e3 * statistics.median(v[20:]) for k, v in times.items()}}


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--synthetic-host":
        synthetic_host(sys.argv[2], sys.argv[3], int(sys.argv[5]), sys.argv[4], sys.argv[6:])
        return
    if len(sys.argv) > 1 and sys.argv[1] == "--echo-server":
        echo_server(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="hidden-reward")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    ap.add_argument("--hosts", type=int, default=0, help="0: loopback; N: server host + N worker hosts (netns)")
    ap.add_argument("--seconds", type=float, default=6.0, help="measurement window per worker count")
    ap.add_argument("--threads-per-process", type=int, default=8)
    ap.add_argument("--coalesce", type=int, nargs="+", default=[1],
                    help="one server per value (its --coalesce), each measured at every worker count")
    ap.add_argument("--accumulate", type=int, nargs="+", default=[1],
                    help="rollouts summed into each synthetic push (as a worker's --accumulate)")
    ap.add_argument("--relays", type=int, nargs="+", default=[0],
                    help="relays in front of each server (a3c2 relay; 0: none), the synthetic workers spread over them")
    ap.add_argument("--cost", action="store_true", help="time one push's steps in-process instead")
    ap.add_argument("--repeats", type=int, default=500, help="--cost: pushes timed")
    ap.add_argument("--echo", action="store_true",
                    help="loopback queries to a server shell that only replies (hidden-reward's sizes)")
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args()
    if min(args.workers + args.coalesce + args.accumulate + [args.threads_per_process]) < 1 or args.hosts < 0 \
            or min(args.relays) < 0:
        ap.error("--workers, --coalesce, --accumulate, --threads-per-process must be >= 1, --hosts and --relays >= 0")
    # every process started here imports tests/ and the packages from this checkout, wherever it runs
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    print(f"load average before: {os.getloadavg()}", flush=True)
    if args.cost:
        result = cost(args.preset, args.repeats)
        print(f"\n{args.preset}: {result['parameters']:,} parameters in {result['groups']} group(s); push "
              f"{result['request_bytes']:,} B, reply {result['reply_bytes']:,} B\n\n| step | median ms |\n|---|---|")
        for name, ms in result["median_ms"].items():
            print(f"| {name} | {ms:.3f} |")
    elif args.echo:
        rows = echo(args.workers, args.seconds, 20_091, 20_754)  # hidden-reward's push and reply
        result = {"echo": True, "seconds": args.seconds, "rows": rows}
        print("\n| echo: client threads | queries/s | server CPU (cores) | busiest server thread | "
              "client CPU | machine busy |\n|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['workers']} | {r['queries_per_s']:,.0f} | {r['server_cpu_cores']:.2f} | "
                  f"{r['server_top_thread_cores']:.2f} | {r['pushers_cpu_cores']:.2f} | "
                  f"{r['machine_busy_cores']:.2f} |")
    else:
        started = time.monotonic()
        rows = sweep(args)
        where = "loopback" if args.hosts == 0 else f"{args.hosts} worker hosts"
        result = {"preset": args.preset, "hosts": args.hosts, "seconds": args.seconds, "coalesce": args.coalesce,
                  "relays": args.relays, "accumulate": args.accumulate,
                  "threads_per_process": args.threads_per_process, "cores": os.cpu_count(), "rows": rows,
                  "wall_s": time.monotonic() - started}
        print(f"\n{args.preset}, {where}, {args.seconds:g} s windows, {os.cpu_count()} cores, "
              f"{result['wall_s']:.0f} s in all\n\n{table(rows, where)}")
    print(f"\nload average after: {os.getloadavg()}")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
