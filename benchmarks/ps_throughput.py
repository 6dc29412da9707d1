"""The server's sustained updates/s with 1, 2 and 4 synthetic workers: separate processes that
push precomputed gradients (with want_params, as real workers sync) as fast as the server
answers. Updates/s is read from ps/status over a window after a warm-up.

On a 2-core machine the synthetic workers and the server share the cores, so with more
workers than cores the number measures the machine as much as the server.

    python benchmarks/ps_throughput.py --workers 1 2 4 --seconds 10
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from a3c2 import transport, wire
from a3c2.keys import RunKeys
from a3c2.service import GradientPush
from worker.zenoh_service import ZenohParameterService

WARMUP_S = 3.0


def synthetic_worker(run: str, endpoint: str, worker_id: str) -> None:
    """Push the same gradients again and again until SIGTERM."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with transport.open_session([endpoint], connect_timeout_s=10) as session:
        service = ZenohParameterService(session, run, worker_id, stop, lambda text: None)
        snapshot = service.fetch()
        rng = np.random.default_rng(0)
        grads = {g: {n: (rng.standard_normal(a.shape) * 1e-3).astype(np.float32) for n, a in t.items()}
                 for g, t in snapshot.params.items()}
        version, push_id = snapshot.version, 0
        while not stop.is_set():
            push_id += 1
            reply = service.push(GradientPush(worker_id, push_id, version, grads))
            version = reply.version
        service.close()


def status(session, run: str) -> dict:
    result = transport.query(session, RunKeys(run).ps_status, None, 10)
    return wire.decode_message(result.payload, "status", run, 1 << 24)


def measure(preset: str, workers: int, seconds: float) -> dict:
    run, endpoint = f"bench-tp-{os.getpid()}-{workers}", transport.loopback_endpoint(transport.free_tcp_port())
    server = subprocess.Popen(
        [sys.executable, "-m", "a3c2", "server", "--preset", preset, "--run", run, "--listen", endpoint,
         "--max-steps", str(10**12), "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    pushers = []
    try:
        assert server.stdout.readline().startswith(b"serving")
        pushers = [subprocess.Popen([sys.executable, __file__, "--synthetic", run, endpoint, f"s{i}"])
                   for i in range(workers)]
        with transport.open_session([endpoint], connect_timeout_s=10) as session:
            while not all(status(session, run)["workers"].get(f"s{i}", {}).get("updates_applied", 0)
                          for i in range(workers)):
                time.sleep(0.2)
            time.sleep(WARMUP_S)
            first, t0 = status(session, run), time.monotonic()
            time.sleep(seconds)
            last, t1 = status(session, run), time.monotonic()
            load = os.getloadavg()[0]
    finally:
        for p in pushers:
            p.send_signal(signal.SIGTERM)
        for p in pushers:
            p.wait(timeout=30)
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    return {"preset": preset, "workers": workers,
            "updates_per_s": (last["updates_applied"] - first["updates_applied"]) / (t1 - t0),
            "refused": sum(last["updates_rejected"].values()), "load_1min": load}


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--synthetic":
        synthetic_worker(*sys.argv[2:5])
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="hidden-reward")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    rows = [measure(args.preset, w, args.seconds) for w in args.workers]
    for r in rows:
        print(json.dumps(r))
    print("\n| preset | synthetic workers | updates/s | refused | 1-min load |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['preset']} | {r['workers']} | {r['updates_per_s']:,.0f} | {r['refused']} | {r['load_1min']:.2f} |")


if __name__ == "__main__":
    main()
