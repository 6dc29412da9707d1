"""End-to-end agent-steps/s of ``a3c2 train`` as processes (server + N workers over Zenoh on
loopback) against the in-process threaded trainer (``--in-process``), same preset, same B.

Each configuration trains for --seconds. Once every worker is pushing (start-up, i.e. importing
torch and building the networks, excluded: both forms pay it once), the benchmark samples two
metrics lines --window seconds apart and, at the same instants, the CPU time (user + system,
from /proc) of the trainer and of each of its child processes. That gives, for the steady state:

* agent-steps/s (wall clock): what the issue asks for;
* cores used, and agent-steps per CPU-second: how much CPU each agent-step costs, which does
  not depend on how busy the (shared) machine is, and per process where the CPU goes (server
  vs workers).

The in-process baseline is run first and again last, so a change in the machine's load during
the run shows as a difference between the two.

    python benchmarks/train_processes.py --preset hidden-reward --envs 64 --seconds 40 --window 15
    python benchmarks/train_processes.py --plan i1 p1 i1 p1 i1 p1   # paired, to see the noise

A plan entry is ``i`` (in-process) or ``p`` (processes) followed by the number of workers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")
SETTLE_LINES = 2  # metrics lines after the last worker joined that may still hold start-up


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def sample_cpu(root: int) -> dict[str, float]:
    """CPU seconds of the trainer and of each child, by role (server, worker --run ... --id wN)."""
    out = {"trainer": cpu_seconds(root)}
    for pid in children(root):
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        role = argv[3].decode() if len(argv) > 3 else "child"
        if role == "worker":
            role += " " + argv[argv.index(b"--id") + 1].decode()
        out[role] = cpu_seconds(pid)
    return out


def metrics_lines(out: Path) -> list[dict]:
    path = out / "metrics.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def wait_for_line(out: Path, proc: subprocess.Popen, predicate, after: int) -> tuple[int, dict]:
    """The index and value of the first metrics line past ``after`` that satisfies ``predicate``."""
    while proc.poll() is None:
        lines = metrics_lines(out)
        for i in range(after + 1, len(lines)):
            if predicate(lines[i]):
                return i, lines[i]
        time.sleep(0.02)
    raise RuntimeError("training ended before the sample")


def train(preset: str, workers: int, envs: int, seconds: float, window: float, in_process: bool) -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-train-")) / "run"
    args = [sys.executable, "-m", "a3c2", "train", "--preset", preset, "--workers", str(workers),
            "--envs-per-worker", str(envs), "--lr", "1e-3", "--max-steps", str(10**12), "--max-time", str(seconds),
            "--log-interval", "1", "--no-progress", "--out", str(out)]
    if in_process:
        args.append("--in-process")
    load_before = os.getloadavg()[0]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # The server's clock starts before the workers have imported torch.
        full, _ = wait_for_line(out, proc, lambda line: in_process or line.get("workers_alive") == workers, -1)
        i0, first = wait_for_line(out, proc, lambda line: True, full + SETTLE_LINES - 1)
        cpu0 = sample_cpu(proc.pid)
        _, last = wait_for_line(out, proc, lambda line: line["time"] - first["time"] >= window, i0)
        cpu1 = sample_cpu(proc.pid)
    finally:
        proc.wait()
    dt = last["time"] - first["time"]
    steps = last["agent_steps"] - first["agent_steps"]
    cpu = {role: cpu1[role] - cpu0.get(role, 0.0) for role in cpu1}
    total_cpu = sum(cpu.values())
    return {"form": "in-process" if in_process else "processes", "workers": workers, "envs_per_worker": envs,
            "agent_steps_per_s": steps / dt, "cores_used": total_cpu / dt,
            "agent_steps_per_cpu_s": steps / total_cpu,
            "cores_by_process": {role: round(c / dt, 3) for role, c in cpu.items()},
            "updates": last.get("updates", 0) - first.get("updates", 0),
            "load_before": load_before, "load_after": os.getloadavg()[0]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="hidden-reward")
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--window", type=float, default=15.0)
    ap.add_argument("--plan", nargs="+", default=["i1", "p1", "p2", "i2", "i1"])
    args = ap.parse_args()
    rows = []
    for entry in args.plan:
        in_process, workers = entry[0] == "i", int(entry[1:])
        rows.append(train(args.preset, workers, args.envs, args.seconds, args.window, in_process))
        print(json.dumps(rows[-1]), flush=True)
    print("\n| form | workers | B | agent-steps/s | cores used | agent-steps per CPU-s | load before -> after |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['form']} | {r['workers']} | {r['envs_per_worker']} | {r['agent_steps_per_s']:,.0f} | "
              f"{r['cores_used']:.2f} | {r['agent_steps_per_cpu_s']:,.0f} | "
              f"{r['load_before']:.2f} -> {r['load_after']:.2f} |")


if __name__ == "__main__":
    main()
