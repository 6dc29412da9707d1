"""A3C2 on PettingZoo's own environments (nobody here wrote them), with and without the channel.

Each run is a real ``a3c2 train --env MODULE:FACTORY --env-arg ... --seed S`` (server + worker
processes, the generic preset, the flags below) and its ``--comm-channels 0`` twin, then ``a3c2
eval D --episodes N --json`` (greedy). The random policy (uniform actions) is measured over the
same number of episodes with eval's counting (every env copy contributes equally) and seed.

    python benchmarks/own_env_pettingzoo.py --envs pursuit kaz --seeds 1 2 --out runs/pettingzoo

Prints a markdown table and writes every number (commands and wall times included) to
OUT/results.jsonl.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from a3c2.policy_bounds import measure

A3C2 = [sys.executable, "-m", "a3c2"]
EVAL_SEED = 12345  # a3c2 eval's default

# name -> (factory, its arguments, training flags)
ENVS = {
    # SISL Pursuit, small: 4 pursuers, 4 randomly moving evaders on 8 x 8; an evader is caught when
    # 2 pursuers stand on it (surround=False), 5 each; -0.1 per pursuer and step; 100 steps.
    "pursuit": ("pettingzoo.sisl.pursuit_v6:parallel_env",
                {"x_size": 8, "y_size": 8, "n_pursuers": 4, "n_evaders": 4, "n_catch": 2, "surround": False,
                 "max_cycles": 100, "obs_range": 5},
                ["--envs-per-worker", "16", "--max-steps", "250000", "--max-time", "290"]),
    # Butterfly Knights Archers Zombies, its defaults (2 archers, 2 knights, vector observations,
    # 27 x 5 per agent); agents die when a zombie touches them, the episode ends when a zombie
    # reaches the bottom. Archers and knights get their own networks (roles from the names).
    "kaz": ("pettingzoo.butterfly.knights_archers_zombies_v11:parallel_env", {},
            ["--envs-per-worker", "16", "--max-steps", "250000", "--max-time", "290"]),
}


def train_command(name: str, cc: int | None, seed: int, run_dir: Path) -> list[str]:
    factory, kwargs, flags = ENVS[name]
    env_args = [x for k, v in kwargs.items() for x in ("--env-arg", f"{k}={json.dumps(v)}")]
    cc_flag = ["--comm-channels", str(cc)] if cc is not None else []
    return [*A3C2, "train", "--env", factory, *env_args, *flags, *cc_flag, "--seed", str(seed),
            "--out", str(run_dir), "--no-progress"]


def train(cmd: list[str], run_dir: Path) -> float:
    shutil.rmtree(run_dir, ignore_errors=True)
    start = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.monotonic() - start


def evaluate(run_dir: Path, episodes: int) -> dict:
    out = subprocess.run([*A3C2, "eval", str(run_dir), "--episodes", str(episodes), "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def env_steps(run_dir: Path) -> int:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return int(json.loads(lines[-1])["env_steps"])


def random_policy(name: str, episodes: int) -> dict:
    factory, kwargs, _ = ENVS[name]
    return measure(factory, "random", episodes, seed=EVAL_SEED, **kwargs)


def table(results: list[dict]) -> str:
    """Markdown: per env, the greedy return (mean +- std over seeds of the 100-episode means) with
    and without the channel, the random policy's, and the env steps and wall time per run."""
    lines = ["| env | return CC=10 | return CC=0 | random | env steps per run | wall per run |",
             "|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["env"] for r in results):
        runs = {kind: [r for r in results if r["env"] == name and r["kind"] == kind] for kind in ("cc", "cc0")}
        rand = [r for r in results if r["env"] == name and r["kind"] == "random"]

        def ret(rs):
            v = [r["eval"]["return_mean"] for r in rs]
            return f"{np.mean(v):.2f} ± {np.std(v):.2f} ({', '.join(f'{x:.2f}' for x in v)})" if v else "-"

        trained = runs["cc"] + runs["cc0"]
        steps = f"{min(r['env_steps'] for r in trained):,} to {max(r['env_steps'] for r in trained):,}"
        wall = f"{min(r['wall_s'] for r in trained):.0f} to {max(r['wall_s'] for r in trained):.0f} s"
        lines.append(f"| {name} | {ret(runs['cc'])} | {ret(runs['cc0'])} | "
                     f"{rand[0]['eval']['return_mean']:.2f} ± {rand[0]['eval']['return_std']:.2f} | {steps} | {wall} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--table", type=Path, default=None, help="only print the table of a results.jsonl")
    ap.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("runs/pettingzoo"))
    args = ap.parse_args()
    if args.table is not None:
        print(table([json.loads(line) for line in args.table.read_text().splitlines()]))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        for name in args.envs:
            for kind, cc in (("cc", None), ("cc0", 0)):
                run_dir = args.out / f"{name}-{kind}-s{seed}"
                cmd = train_command(name, cc, seed, run_dir)
                wall = train(cmd, run_dir)
                result = {"env": name, "kind": kind, "seed": seed, "command": " ".join(cmd[2:]), "wall_s": wall,
                          "env_steps": env_steps(run_dir), "eval": evaluate(run_dir, args.episodes)}
                print(json.dumps(result), flush=True)
                with open(args.out / "results.jsonl", "a") as f:
                    f.write(json.dumps(result) + "\n")
    for name in args.envs:
        result = {"env": name, "kind": "random", "eval": random_policy(name, args.episodes)}
        print(json.dumps(result), flush=True)
        with open(args.out / "results.jsonl", "a") as f:
            f.write(json.dumps(result) + "\n")
    print(table([json.loads(line) for line in (args.out / "results.jsonl").read_text().splitlines()]))


if __name__ == "__main__":
    main()
