"""Every preset as it stands, against its CC=0 twin and the random policy.

Each run is a real ``a3c2 train --preset P --out D --seed S`` (server + worker processes, the
preset's own budget, no other flag) and its ``--comm-channels 0`` twin, then ``a3c2 eval D
--json`` of each checkpoint (greedy). The random policy is evaluated over the same number of
episodes with the same episode-fair counting (every env copy contributes equally).

    python benchmarks/preset_table.py --seeds 1 2 3 --episodes 500 --machine epyc-2c --out runs/presets

A run whose ``OUT/P-KIND-sS/measured.json`` exists (its eval and wall time, written when it
finished) is reused, so a sweep stopped part way goes on where it stopped; ``--kinds cc`` trains
the channel only (a CC=0 run finished before still counts in the table and the record).

Prints a markdown table (preset, budget, wall time, return CC>0, CC=0, random, the preset's key
metric), writes every number to OUT/results.jsonl, and writes one record per preset,
OUT/preset-P.json, in the format of docs/results/ (a3c2/tools/results.py): the command, the
commit, the date, the machine id (``--machine``, an id of docs/results/machines.json) and each
run's values. Copy a record into docs/results/ (keeping its ``table`` and ``expected`` texts) and
run ``python -m a3c2.tools.results`` to render the README, RESULTS and presets.toml from it.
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

from a3c2.config import config_from_preset, preset_names
from a3c2.tools.policy_bounds import measure
from a3c2.tools.results import provenance

A3C2 = [sys.executable, "-m", "a3c2"]
# The metric each environment is judged by beside the return (None: the return alone).
KEY_METRIC = {
    "hidden-reward": "env/found", "traffic": "env/crashes", "pursuit": "env/prey_captured",
    "navigation": "env/covered", "mpe-spread": "env/min_dist_sum", "mpe-speaker-listener": "env/final_dist",
    "mpe-reference": "env/final_dist", "mpe-tag": "env/touches", "mpe-tag-duel": "env/touches",
}


def key_metric(preset: str) -> str | None:
    """The key metric of the preset's environment (two presets may share one: mpe-spread-local)."""
    return KEY_METRIC.get(config_from_preset(preset).env.name)


def train(preset: str, cc: int | None, seed: int, run_dir: Path, extra: list[str]) -> float:
    """Train with the preset's defaults (CC overridden when given); returns the wall time in s."""
    shutil.rmtree(run_dir, ignore_errors=True)
    flags = ["--comm-channels", str(cc)] if cc is not None else []
    start = time.monotonic()
    subprocess.run([*A3C2, "train", "--preset", preset, "--seed", str(seed), *flags, *extra,
                    "--out", str(run_dir), "--no-progress"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.monotonic() - start


def measured(preset: str, cc: int | None, seed: int, run_dir: Path, extra: list[str], episodes: int):
    """(wall time, eval) of one run: the finished run's own record when there is one, else trained now."""
    done = run_dir / "measured.json"
    if done.is_file():
        m = json.loads(done.read_text())
        return m["wall_s"], m["eval"]
    wall = train(preset, cc, seed, run_dir, extra)
    result = evaluate(run_dir, episodes)
    done.write_text(json.dumps({"wall_s": wall, "eval": result}))
    return wall, result


def evaluate(run_dir: Path, episodes: int) -> dict:
    out = subprocess.run([*A3C2, "eval", str(run_dir), "--episodes", str(episodes), "--seed", "99", "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def random_policy(preset: str, episodes: int, seed: int = 99) -> dict:
    """Uniform random actions on the preset's env, with eval's episode-fair counting."""
    cfg = config_from_preset(preset)
    result = measure(cfg.env.name, "random", episodes, seed, **cfg.env.kwargs)
    metric = key_metric(preset)
    return {"return_mean": result["return_mean"], metric: result.get(metric, float("nan"))}


def row(preset: str, results: list[dict], rand: dict) -> str:
    cfg = config_from_preset(preset)
    metric = key_metric(preset)

    def mean(kind: str, key: str) -> str:
        vals = [r[kind][key] for r in results if kind in r]
        if not vals:
            return "–"
        return f"{np.mean(vals):.2f}" + (f" ± {np.std(vals, ddof=1):.2f}" if len(vals) > 1 else "")

    wall = np.median([r[f"wall_{k}"] for r in results for k in ("cc", "cc0") if f"wall_{k}" in r])
    return (f"| {preset} | {cfg.train.max_steps:,} | {wall:.0f} s | {mean('cc', 'return_mean')} "
            f"| {mean('cc0', 'return_mean')} | {rand['return_mean']:.2f} "
            f"| {metric[4:]}: {mean('cc', metric)} / {mean('cc0', metric)} / {rand[metric]:.2f} |")


def record(preset: str, results: list[dict], episodes: int, machine: str, extra: list[str]) -> dict:
    """The preset's record (docs/results/ format): one group per kind, one dict per run."""
    cfg = config_from_preset(preset)
    metric = key_metric(preset)
    where = provenance(machine)
    flags = " ".join(extra)
    groups = {}
    for kind, label, cc in (("channel", "preset", ""), ("silent", "CC = 0", " --comm-channels 0")):
        key = "cc" if kind == "channel" else "cc0"
        if not any(key in r for r in results):
            continue
        groups[kind] = {
            "label": label, **where, "episodes": episodes,
            "command": f"a3c2 train --preset {preset} --seed S{cc}{' ' + flags if flags else ''} --out DIR "
                       f"&& a3c2 eval DIR --episodes {episodes} --seed 99 --json",
            "runs": [{"seed": r["seed"], "return": r[key]["return_mean"],
                      **({metric: r[key][metric]} if metric and metric in r[key] else {}),
                      "wall_alone_s": r[f"wall_{key}"]} for r in results if key in r]}
    return {"preset": preset, "env_steps": cfg.train.max_steps,
            "columns": [{"key": "return", "label": "greedy return"},
                        *([{"key": metric, "label": metric[4:]}] if metric else []),
                        {"key": "wall_alone_s", "label": "wall (s)", "digits": 0}],
            "groups": groups}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=preset_names(), choices=preset_names())
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--kinds", nargs="+", default=["cc", "cc0"], choices=["cc", "cc0"],
                    help="the channel (cc) and its CC=0 twin (cc0), or one of them")
    ap.add_argument("--out", type=Path, default=Path("runs/presets"))
    ap.add_argument("--machine", required=True, help="this machine's id in docs/results/machines.json")
    ap.add_argument("--extra", nargs=argparse.REMAINDER, default=[],
                    help="flags added to every train command (e.g. --max-steps 100000 for a smoke run)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    lines = ["| preset | budget (env steps) | wall (median) | return CC>0 | return CC=0 | random "
             "| key metric CC>0 / CC=0 / random |", "|---|---|---|---|---|---|---|"]
    for preset in args.presets:
        results = []
        for seed in args.seeds:
            result = {"preset": preset, "seed": seed}
            for kind, cc in (("cc", None), ("cc0", 0)):
                run_dir = args.out / f"{preset}-{kind}-s{seed}"
                # A kind not asked for still counts where an earlier sweep finished it.
                if kind in args.kinds or (run_dir / "measured.json").is_file():
                    wall, result[kind] = measured(preset, cc, seed, run_dir, args.extra, args.episodes)
                    result[f"wall_{kind}"] = wall
            results.append(result)
            with open(args.out / "results.jsonl", "a") as f:
                f.write(json.dumps(result) + "\n")
        rand = random_policy(preset, args.episodes)
        with open(args.out / f"preset-{preset}.json", "w") as f:
            json.dump(record(preset, results, args.episodes, args.machine, args.extra), f, indent=1)
        lines.append(row(preset, results, rand))
        print(lines[-1], flush=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
