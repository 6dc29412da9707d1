"""The paper's Table 2 on this machine: Cooperative Navigation (mpe-spread) and Cooperative
Communication (mpe-speaker-listener), each trained with the learned channel and without it.

Every run is a real ``a3c2 train`` (server + worker processes) with the same wall-clock budget
and seed, then ``a3c2 eval --json`` of its checkpoint (greedy and sampled, 1000 episodes). The
table puts the paper's A3C2 / MADDPG / DDPG rows beside ours.

    python benchmarks/mpe_table2.py --seconds 360 --out runs/table2

Metric definitions (docs/ENVIRONMENTS.md): spread ``min_dist_sum`` is the per-step sum over
landmarks of the closest agent's distance, averaged over the episode's steps; ``collisions`` is
the number of touching agent pairs summed over the steps. Speaker-listener ``final_dist`` is the
listener's distance to its goal after the last step, ``reached`` whether the discs overlap then.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

A3C2 = [sys.executable, "-m", "a3c2"]
# (preset, metric shown as "distance", metric shown second, its heading)
TASKS = {
    "mpe-spread": ("env/min_dist_sum", "env/collisions", "collisions"),
    "mpe-speaker-listener": ("env/final_dist", "env/reached", "reached"),
}
PAPER = {  # Table 2 of the paper: (distance, second metric)
    "mpe-spread": {"A3C2": (0.219, 1.223), "MADDPG": (1.767, 0.209), "DDPG": (1.858, 0.375)},
    "mpe-speaker-listener": {"A3C2": (0.007, 0.996), "MADDPG": (0.133, 0.840), "DDPG": (0.456, 0.320)},
}


def train(preset: str, cc: int, args, run_dir: Path) -> dict:
    shutil.rmtree(run_dir, ignore_errors=True)
    subprocess.run([*A3C2, "train", "--preset", preset, "--comm-channels", str(cc),
                    "--gamma", str(args.gamma), "--lr", str(args.lr), "--workers", str(args.workers),
                    "--envs-per-worker", str(args.envs), "--max-time", str(args.seconds),
                    "--seed", str(args.seed), "--out", str(run_dir), "--no-progress"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return json.loads((run_dir / "metrics.jsonl").read_text().splitlines()[-1])


def evaluate(run_dir: Path, sampled: bool) -> dict:
    flags = ["--sample"] if sampled else []
    out = subprocess.run([*A3C2, "eval", str(run_dir), "--episodes", "1000", "--seed", "99", "--json", *flags],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=360.0, help="training wall clock per run")
    ap.add_argument("--presets", nargs="+", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--cc", type=int, nargs="+", default=[10, 0])
    ap.add_argument("--gamma", type=float, default=0.9)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/table2"))
    args = ap.parse_args()
    rows = []
    for preset in args.presets:
        for cc in args.cc:
            run_dir = args.out / f"{preset}-cc{cc}"
            last = train(preset, cc, args, run_dir)
            row = {"preset": preset, "cc": cc, "env_steps": last["env_steps"], "wall_s": last["time"],
                   "greedy": evaluate(run_dir, sampled=False), "sampled": evaluate(run_dir, sampled=True)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    print_table(rows)


def print_table(rows: list[dict]) -> None:
    for preset in dict.fromkeys(r["preset"] for r in rows):
        dist, second, heading = TASKS[preset]
        print(f"\n{preset}\n\n| who | env steps | return | distance | {heading} |\n|---|---|---|---|---|")
        for r in (r for r in rows if r["preset"] == preset):
            for policy in ("greedy", "sampled"):
                e = r[policy]
                print(f"| a3c2 CC={r['cc']} {policy} | {r['env_steps']:,} | {e['return_mean']:.2f} | "
                      f"{e[dist]:.3f} | {e[second]:.3f} |")
        for who, (d, s) in PAPER[preset].items():
            print(f"| paper {who} | | | {d:.3f} | {s:.3f} |")


if __name__ == "__main__":
    main()
