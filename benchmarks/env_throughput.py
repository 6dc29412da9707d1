"""Environment numbers: random-policy return/length and vectorized steps per second.

    python benchmarks/env_throughput.py --episodes 2000 --batch 1 32 256

Random policy: uniform actions, mean and std of the episode team return and length over
--episodes episodes (each copy of a B=16 vector contributes equally). Throughput: env steps
(copies x lockstep steps) per second with precomputed random actions, median of 5 runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import envs


def random_policy(name: str, episodes: int, num_envs: int = 16, seed: int = 0) -> dict:
    vec = envs.make_vec(name, num_envs, seed=seed)
    per_copy = -(-episodes // num_envs)
    rng = np.random.default_rng(seed)
    limits = np.asarray(vec.num_actions)
    done: dict[int, list] = {b: [] for b in range(num_envs)}
    vec.reset()
    while any(len(v) < per_copy for v in done.values()):
        for ep in vec.step((rng.random((num_envs, vec.num_agents)) * limits).astype(np.int64)).episodes:
            if len(done[ep["env"]]) < per_copy:
                done[ep["env"]].append(ep)
    vec.close()
    eps = [e for b in done for e in done[b]][:episodes]
    returns = np.array([e["return"] for e in eps])
    lengths = np.array([e["length"] for e in eps])
    return {"env": name, "episodes": len(eps), "return_mean": float(returns.mean()), "return_std": float(returns.std()),
            "length_mean": float(lengths.mean()), "length_std": float(lengths.std())}


def steps_per_second(name: str, num_envs: int, seconds: float = 1.0, repeats: int = 5) -> float:
    vec = envs.make_vec(name, num_envs, seed=0)
    vec.reset()
    rng = np.random.default_rng(0)
    limits = np.asarray(vec.num_actions)
    actions = [(rng.random((num_envs, vec.num_agents)) * limits).astype(np.int64) for _ in range(64)]
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            vec.step(actions[n % 64])
            n += 1
        rates.append(n * num_envs / (time.perf_counter() - start))
    vec.close()
    return statistics.median(rates)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", nargs="+", default=["hidden-reward", "traffic", "pursuit", "navigation"])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256])
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    rows = []
    for name in args.envs:
        row = random_policy(name, args.episodes)
        row.update({f"steps_per_s_B{b}": steps_per_second(name, b, args.seconds) for b in args.batch})
        rows.append(row)
        print(json.dumps(row), flush=True)
    head = " | ".join(f"steps/s B={b}" for b in args.batch)
    print(f"\n| env | return | length | {head} |\n|---|---|---|" + "---|" * len(args.batch))
    for r in rows:
        rates = " | ".join(f"{r[f'steps_per_s_B{b}']:,.0f}" for b in args.batch)
        print(f"| {r['env']} | {r['return_mean']:.2f} +- {r['return_std']:.2f} | "
              f"{r['length_mean']:.1f} +- {r['length_std']:.1f} | {rates} |")


if __name__ == "__main__":
    main()
