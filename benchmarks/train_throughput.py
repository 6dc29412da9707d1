"""Training throughput of the in-process trainer (agent-steps/s, each agent once).

For every (backend, workers, B) it trains for --seconds and reports the median agent-steps/s
over the logging intervals after the first (start-up excluded). ``--backends native mpe2``
compares the MPE backends in one run, ``--actors mlp gru`` the feed-forward actor with the GRU one.

    python benchmarks/train_throughput.py --workers 1 2 --envs 1 8 32 64 --seconds 12
    python benchmarks/train_throughput.py --preset mpe-spread --cc 10 --envs 32 --backends native mpe2
    python benchmarks/train_throughput.py --workers 2 --envs 64 --actors mlp gru --seconds 30
"""

from __future__ import annotations

import argparse
import json
import statistics

from a3c2.config import config_from_preset
from a3c2.runners.local_training import run_in_process


def measure(workers: int, num_envs: int, seconds: float, cc: int, preset: str, backend: str | None,
            actor: str = "mlp") -> dict:
    cfg = config_from_preset(preset, {
        "model.comm_channels": cc, "model.actor_gru": actor == "gru",
        "train.workers": workers, "train.envs_per_worker": num_envs,
        "train.max_steps": 10**12, "train.max_time": seconds, "train.log_interval": 1.0, "train.lr": 1e-3})
    if backend:
        cfg.env.kwargs["backend"] = backend
    cfg.check()
    rates: list[dict] = []
    run_in_process(cfg, None, progress=False, on_line=rates.append)
    steady = rates[1:-1] or rates
    return {
        "preset": preset, "backend": backend or "default", "actor": actor, "workers": workers,
        "envs_per_worker": num_envs, "cc": cc,
        "agent_steps_per_s": statistics.median(r["agent_steps_per_s"] for r in steady),
        "env_steps_per_s": statistics.median(r["env_steps_per_s"] for r in steady),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="hidden-reward")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 8, 32, 64])
    ap.add_argument("--cc", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--backends", nargs="+", default=[None], help="env backends (native, mpe2); default: the env's")
    ap.add_argument("--actors", nargs="+", choices=["mlp", "gru"], default=["mlp"],
                    help="the actor's kind: feed-forward (mlp) or with a GRU layer (--actor-gru)")
    args = ap.parse_args()
    rows = [measure(w, b, args.seconds, args.cc, args.preset, backend, actor)
            for backend in args.backends for actor in args.actors for w in args.workers for b in args.envs]
    for r in rows:
        print(json.dumps(r))
    print("\n| backend | actor | workers | B | agent-steps/s | env-steps/s |\n|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['backend']} | {r['actor']} | {r['workers']} | {r['envs_per_worker']} "
              f"| {r['agent_steps_per_s']:,.0f} | {r['env_steps_per_s']:,.0f} |")


if __name__ == "__main__":
    main()
