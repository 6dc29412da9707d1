"""How fast BenchMARL's baselines collect on our envs: the batched TorchRL env against the
PettingZooWrapper route it replaces, in one run; then BenchMARL end to end with its time split.

    .venv-baselines/bin/python benchmarks/baseline_env_throughput.py --env hidden-reward --batch 4 64 256
    .venv-baselines/bin/python benchmarks/baseline_env_throughput.py --end-to-end mappo qmix --steps 200000
    .venv-baselines/bin/python benchmarks/baseline_env_throughput.py --env pursuit --batch 4 \
        --end-to-end mappo ippo qmix vdn --models mlp gru --steps 100000000 --max-time 60

Collection: a TorchRL ``SyncDataCollector`` with uniform random actions (``RandomPolicy``)
collecting batches of 50 steps of every copy, env steps (copies x steps) per second of wall time,
the median of --repeats batches after one warm-up batch. The route "pettingzoo" is what
BenchMARL builds without the batched env: a ``SerialEnv`` of B ``PettingZooWrapper`` copies
(only at the smallest --batch: it costs B times one copy). One torch thread, as the runs use.

End to end (--end-to-end ALGO...): a BenchMARL run of --steps env steps (or --max-time seconds,
whichever comes first) per algorithm and --models entry, with the runner's layout for the batched
route (a3c2/baselines/runner.py, ``LAYOUTS``): its env steps per second and its wall time split
between collecting and training (timing.json of the run).

Needs the "baselines" extra (a3c2/baselines/__init__.py). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch
from torchrl.collectors import SyncDataCollector
from torchrl.envs import SerialEnv
from torchrl.envs.utils import RandomPolicy

import envs
from a3c2.baselines.batched_env import BatchedCoreEnv
from a3c2.baselines.runner import BaselineRun, run_baseline
from a3c2.baselines.task import VARYING_TEAMS, wrapped_copy

STEPS_PER_BATCH = 50


def batched_env(name: str, b: int):
    return BatchedCoreEnv(envs.native_core(name, b), pad_team=name in VARYING_TEAMS, seed=1)


def serial_env(name: str, b: int):
    return SerialEnv(b, [lambda k=k: wrapped_copy(name, {}, 1 + k) for k in range(b)])


def collection_rate(env, repeats: int) -> float:
    """Median env steps per second of a random-action collector over ``repeats`` batches."""
    frames = env.batch_size.numel() * STEPS_PER_BATCH
    collector = SyncDataCollector(env, RandomPolicy(env.full_action_spec), frames_per_batch=frames, total_frames=-1)
    batches = iter(collector)
    next(batches)  # warm-up: the first batch builds caches
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        batch = next(batches)
        rates.append(batch.numel() / (time.perf_counter() - t))
    collector.shutdown()
    return statistics.median(rates)


def end_to_end(algorithm: str, model: str, name: str, steps: int, max_time: float, out: Path) -> dict:
    run_baseline(BaselineRun(algorithm, name, max_steps=steps, seed=1, out=out, log_interval=5.0, model=model,
                             max_time=max_time))
    timing = json.loads((out / "timing.json").read_text())
    return {"algorithm": algorithm, "model": model, "env_steps_per_s": timing["env_steps"] / timing["wall_s"],
            "collect_share": timing["collect_s"] / timing["wall_s"],
            "train_share": timing["train_s"] / timing["wall_s"], **timing}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="hidden-reward", help="an environment with a native core")
    parser.add_argument("--batch", type=int, nargs="+", default=[4, 64, 256], help="copies B of the batched env")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--end-to-end", nargs="*", default=[], metavar="ALGO",
                        help="BenchMARL algorithms to run end to end (mappo, ippo, qmix, vdn, ...)")
    parser.add_argument("--models", nargs="+", default=["mlp"], help="mlp and/or gru, for each end-to-end algorithm")
    parser.add_argument("--steps", type=int, default=200_000, help="env steps of each end-to-end run")
    parser.add_argument("--max-time", type=float, default=0.0, help="seconds of each end-to-end run (0: none)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    smallest = min(args.batch)
    serial = collection_rate(serial_env(args.env, smallest), args.repeats)
    rows = {b: collection_rate(batched_env(args.env, b), args.repeats) for b in args.batch}
    result = {"env": args.env, "steps_per_batch": STEPS_PER_BATCH, "repeats": args.repeats,
              "pettingzoo_route": {"copies": smallest, "env_steps_per_s": serial},
              "batched": [{"copies": b, "env_steps_per_s": r, "vs_pettingzoo_route": r / serial}
                          for b, r in rows.items()]}
    with tempfile.TemporaryDirectory() as tmp:
        result["end_to_end"] = [end_to_end(a, m, args.env, args.steps, args.max_time, Path(tmp) / f"{a}-{m}")
                                for a in args.end_to_end for m in args.models]
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
