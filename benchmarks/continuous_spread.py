"""mpe-spread with continuous actions: the two Box policy heads at the mpe-spread preset's budget.

Each run is ``a3c2 train --preset mpe-spread --env-arg continuous_actions=true --action-dist HEAD
--seed S`` (the preset's settings and its 12M env steps; the native port, which takes mpe2's
``Box(0, 1, (5,))`` actions bit for bit) and then ``a3c2 eval RUN --episodes N --json``, greedy.
The heads are a3c2/net/gaussian_head.py and a3c2/net/kumaraswamy_head.py (docs/OWN_ENV.md).

    python benchmarks/continuous_spread.py --heads kumaraswamy gaussian --seeds 1 2 3 \
        --machine epyc-2c --out runs/continuous-spread

A run whose ``OUT/spread-HEAD-sS/eval.json`` exists is reused, so a sweep stopped part way goes
on where it stopped. Writes OUT/continuous-spread.json, a record in the format of docs/results/
(a3c2/tools/results.py): the command, commit, date, machine id and each run's values; copy it to
docs/results/ and run ``python -m a3c2.tools.results`` to render RESULTS from it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from a3c2.config import config_from_preset
from a3c2.tools.policy_bounds import measure
from a3c2.tools.results import provenance

A3C2 = [sys.executable, "-m", "a3c2"]
TRAIN = ["train", "--preset", "mpe-spread", "--env-arg", "continuous_actions=true"]
COLUMNS = [{"key": "return", "label": "greedy return"},
           {"key": "env/min_dist_sum", "label": "min_dist_sum (per step)", "digits": 3},
           {"key": "env/final_min_dist_sum", "label": "final_min_dist_sum", "digits": 3},
           {"key": "env/occupied_final", "label": "occupied_final (of 3)"},
           {"key": "env/assignment_optimal", "label": "assignment_optimal"},
           {"key": "env/collisions", "label": "collisions (pairs)"},
           {"key": "wall_s", "label": "wall (s)", "digits": 0}]


def run_dir(out: Path, head: str, seed: int) -> Path:
    return out / f"spread-{head}-s{seed}"


def trained_and_evaluated(out: Path, head: str, seed: int, episodes: int) -> dict:
    """The run's eval (with its wall time), trained and evaluated now unless it was before."""
    run = run_dir(out, head, seed)
    done = run / "eval.json"
    if done.is_file():
        result = json.loads(done.read_text())
        return {"wall_s": training_clock(run), **result}
    start = time.monotonic()
    subprocess.run([*A3C2, *TRAIN, "--action-dist", head, "--seed", str(seed), "--out", str(run), "--no-progress"],
                   check=True, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - start
    result = json.loads(subprocess.run([*A3C2, "eval", str(run), "--episodes", str(episodes), "--json"],
                                       check=True, capture_output=True, text=True).stdout)
    result["wall_s"] = wall
    done.write_text(json.dumps(result))
    return result


def training_clock(run: Path) -> float:
    """The seconds training took by its own clock (metrics.jsonl's last ``time``): the wall time of
    a run trained outside this script, whose eval.json has none."""
    lines = [x for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    return float(json.loads(lines[-1])["time"])


def random_policy(episodes: int, seed: int = 12345) -> dict:
    """Uniform draws in each Box on the same env, counted as ``a3c2 eval`` counts (``a3c2 bounds``)."""
    env = config_from_preset("mpe-spread").env
    return measure(env.name, "random", episodes, seed, **{**env.kwargs, "continuous_actions": True})


def record(results: dict, episodes: int, machine: str, rand: dict | None = None) -> dict:
    """One group per head, one dict per run with the columns' values; the random policy's beside them."""
    where = provenance(machine)
    groups = {}
    for head, runs in results.items():
        groups[head] = {
            "label": f"{head} head", **where, "episodes": episodes,
            "command": f"a3c2 {' '.join(TRAIN)} --action-dist {head} --seed S --out DIR "
                       f"&& a3c2 eval DIR --episodes {episodes} --json",
            "runs": [{"seed": seed, "return": r["return_mean"],
                      **{c["key"]: r[c["key"]] for c in COLUMNS[1:] if c["key"] in r}} for seed, r in runs]}
    if rand is not None:
        groups["random"] = {
            "label": "random policy", **where, "episodes": episodes,
            "command": f"a3c2 bounds --preset mpe-spread --env-arg continuous_actions=true --policy random "
                       f"--episodes {episodes} --json",
            "runs": [{"return": rand["return_mean"], **{c["key"]: rand[c["key"]] for c in COLUMNS[1:-1]}}]}
    return {"env_steps": 12_000_000, "columns": COLUMNS, "groups": groups}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heads", nargs="+", default=["kumaraswamy", "gaussian"], choices=["kumaraswamy", "gaussian"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--machine", default="unrecorded", help="an id of docs/results/machines.json")
    ap.add_argument("--no-random", action="store_true", help="leave the random policy's row out")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    for head in args.heads:
        for seed in args.seeds:
            r = trained_and_evaluated(args.out, head, seed, args.episodes)
            results.setdefault(head, []).append((seed, r))
            print(f"{head} seed {seed}: greedy min_dist_sum {r['env/min_dist_sum']:.3f}, "
                  f"final {r['env/final_min_dist_sum']:.3f}, return {r['return_mean']:.2f}", flush=True)
    path = args.out / "continuous-spread.json"
    rand = None if args.no_random else random_policy(args.episodes)
    path.write_text(json.dumps(record(results, args.episodes, args.machine, rand), indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
