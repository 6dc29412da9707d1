"""The paper's Fig. 12 and Table 2 baselines redone: BenchMARL's QMIX, VDN, MAPPO and IPPO on the POC
suite and MADDPG and IDDPG on Cooperative Navigation and Communication, beside A3C2 (CC > 0) and
A3C (CC = 0), every algorithm with the same env-step budget and seeds.

    python benchmarks/fig12.py --seeds 2 --jobs 2 --out runs/fig12
    python benchmarks/fig12.py --envs hidden-reward --algorithms mappo a3c2 --seeds 1 --budget 20000 --out /tmp/f12

Run it in the venv with the "baselines" extra (a3c2/baselines/__init__.py): the baselines
run through ``benchmarks/baselines.py`` and A3C2 through ``a3c2 train`` in that venv's Python.

- **Budget** (``BUDGETS``, or ``--budget`` for all): BenchMARL steps our envs through TorchRL's
  wrapper at 70 to 400 env steps a second on one core, so that the sweep fits in about 2 hours
  of 2 cores every algorithm gets 1e5 env steps on hidden reward, 6e4 on navigation and pursuit,
  1.5e4 on traffic (40 cars to a step) and 4e4 on the MPE pair. A3C2 at that budget uses
  short rollouts (``A3C2_SMALL_BUDGET``: 16 envs per worker, t_max 5, lr 2e-3; its presets'
  64 x 25 rollouts take only a few dozen updates in 1e5 env steps); its presets' own results at
  their budgets are in docs/RESULTS.md (Fig. 10, Table 2).
- **Shared settings**: every run gets the preset's env arguments (Pursuit's 3 predators,
  spread's shared team reward) and its discount. The baselines on speaker-listener get the
  env's built-in channel (``builtin_comm=true``: the speaker's 3 words, as in the paper's MADDPG
  row), A3C2 its own.
- **Numbers**: the *training return*, the same for every algorithm: the mean return of the
  episodes that ended in the last 10 % of the budget (as metrics.jsonl logs them: sampled
  actions for A3C2 and the policy-gradient baselines, epsilon-greedy for QMIX/VDN, exploration
  noise for MADDPG/IDDPG), and the env's key metric the same way. A3C2 runs also get a greedy
  ``a3c2 eval`` (``--episodes``). Mean ± std over seeds (ddof = 1).
- **Outputs**: ``OUT/ENV-ALGO-sS/`` per run (reused when its ``result.json`` exists),
  ``OUT/fig12-ENV.png`` (training return against env steps, one curve per algorithm, the
  random and oracle policies of ``a3c2 bounds`` dashed), ``OUT/fig12.md`` and ``OUT/fig12.json``;
  ``--table-only`` writes these from the runs already done, training nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from a3c2.config import config_from_preset
from preset_table import KEY_METRIC  # benchmarks/, this script's folder
from reproduce import A3C2, RunFailed, bounds, plot, run_all, run_command, say, stats, write_json

BASELINES_SCRIPT = Path(__file__).resolve().parent / "baselines.py"
POC = ("hidden-reward", "navigation", "pursuit", "traffic")
MPE = ("mpe-spread", "mpe-speaker-listener")
POC_ALGORITHMS = ("qmix", "vdn", "mappo", "ippo")
MPE_ALGORITHMS = ("maddpg", "iddpg")
OURS = ("a3c2", "a3c")
BUDGETS = {"hidden-reward": 100_000, "navigation": 60_000, "pursuit": 60_000, "traffic": 15_000,
           "mpe-spread": 40_000, "mpe-speaker-listener": 40_000}
BASELINE_ENV_ARGS = {"mpe-speaker-listener": {"builtin_comm": True}}
A3C2_SMALL_BUDGET = ("--envs-per-worker", "16", "--t-max", "5", "--lr", "2e-3")
LABELS = {"a3c2": "A3C2 (CC>0)", "a3c": "A3C (CC=0)", "qmix": "QMIX", "vdn": "VDN", "mappo": "MAPPO",
          "ippo": "IPPO", "maddpg": "MADDPG", "iddpg": "IDDPG"}
FINAL_FRACTION = 0.1  # the training return is read over the last 10 % of the budget


@dataclass(frozen=True)
class Run:
    env: str
    algorithm: str
    seed: int
    budget: int
    out: Path

    @property
    def run_dir(self) -> Path:
        return self.out / f"{self.env}-{self.algorithm}-s{self.seed}"

    def command(self) -> list[str]:
        preset = config_from_preset(self.env)
        if self.algorithm in OURS:
            cc = () if self.algorithm == "a3c2" else ("--comm-channels", "0")
            return [*A3C2, "train", "--preset", self.env, *cc, *A3C2_SMALL_BUDGET, "--max-steps", str(self.budget),
                    "--seed", str(self.seed), "--log-interval", "0.1", "--out", str(self.run_dir), "--no-progress"]
        env_args = {**preset.env.kwargs, **BASELINE_ENV_ARGS.get(self.env, {})}
        return [sys.executable, str(BASELINES_SCRIPT), self.algorithm, "--env", preset.env.name,
                *[f"--env-arg={k}={json.dumps(v)}" for k, v in env_args.items()],
                "--max-steps", str(self.budget), "--seed", str(self.seed), "--log-interval", "2",
                f"--set=experiment.gamma={preset.train.gamma}", "--out", str(self.run_dir)]


def final_window(run_dir: Path, budget: int, metric: str | None) -> dict:
    """Episode-weighted mean return and metric of the metrics lines in the last FINAL_FRACTION."""
    lines = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip()]
    lines = [x for x in lines if x.get("episodes_in_interval") and x.get("return_mean") is not None]
    window = [x for x in lines if x["env_steps"] >= (1 - FINAL_FRACTION) * budget] or lines[-1:]
    weights = np.array([x["episodes_in_interval"] for x in window], float)

    def mean(key: str) -> float | None:
        values = [(x[key], w) for x, w in zip(window, weights) if isinstance(x.get(key), (int, float))]
        return float(np.average([v for v, _ in values], weights=[w for _, w in values])) if values else None

    return {"return": mean("return_mean"), "metric": mean(metric) if metric else None,
            "episodes": int(weights.sum()), "env_steps": int(lines[-1]["env_steps"]) if lines else 0}


def train_one(run: Run, episodes: int, logs: Path) -> dict:
    result_file = run.run_dir / "result.json"
    if result_file.is_file():
        return json.loads(result_file.read_text()) | {"reused": True}
    log = logs / f"{run.run_dir.name}.log"
    command = run.command()
    start = time.monotonic()
    run_command(command, log)
    wall = time.monotonic() - start
    metric = KEY_METRIC.get(run.env)
    result = {"env": run.env, "algorithm": run.algorithm, "seed": run.seed, "budget": run.budget,
              "run": str(run.run_dir), "wall_s": wall, "command": command,
              "final": final_window(run.run_dir, run.budget, metric)}
    if run.algorithm in OURS:
        result["greedy"] = json.loads(run_command([*A3C2, "eval", str(run.run_dir), "--episodes", str(episodes),
                                                   "--json"], log))
    write_json(result_file, result)
    return result | {"reused": False}


def describe(r: dict) -> str:
    final = r["final"]
    greedy = f", greedy {r['greedy']['return_mean']:.2f}" if "greedy" in r else ""
    return (f"{Path(r['run']).name}: training return {final['return']:.2f} over {final['episodes']} episodes"
            f"{greedy}, {final['env_steps']:,} env steps in {r['wall_s']:.0f} s" + (" (done before)" if r["reused"] else ""))


def rows_of(env: str, algorithms: list[str], results: list[dict]) -> list[dict]:
    rows = []
    for algorithm in algorithms:
        runs = [r for r in results if r["env"] == env and r["algorithm"] == algorithm]
        if runs:
            rows.append({"algorithm": algorithm, "label": LABELS[algorithm], "seeds": [r["seed"] for r in runs],
                         "return": stats(r["final"]["return"] for r in runs),
                         "metric": stats(r["final"]["metric"] for r in runs),
                         "greedy_return": stats(r["greedy"]["return_mean"] for r in runs if "greedy" in r),
                         "wall_s": stats(r["wall_s"] for r in runs),
                         "env_steps_per_s": stats(r["final"]["env_steps"] / r["wall_s"] for r in runs),
                         "runs": [r["run"] for r in runs]})
    return rows


def _cell(s: dict, digits: int = 2) -> str:
    if s["mean"] is None:
        return "–"
    return f"{s['mean']:.{digits}f}" + (f" ± {s['std']:.{digits}f}" if s["std"] is not None else "")


def markdown(tables: dict, episodes: int) -> str:
    out = ["# Fig. 12: baselines beside A3C2 at one env-step budget", "",
           f"Training return over the last {FINAL_FRACTION:.0%} of the budget; A3C2's greedy `a3c2 eval` "
           f"over {episodes} episodes beside it. Mean ± std over seeds.", ""]
    for env, table in tables.items():
        name = (table["metric"] or "metric")[4:]
        out += [f"## {env} ({table['budget']:,} env steps per run)", "",
                f"| algorithm | seeds | training return | {name} | greedy return | wall per run (s) | env steps/s |",
                "|---|---|---|---|---|---|---|"]
        for row in table["rows"]:
            out.append(f"| {row['label']} | {len(row['seeds'])} | {_cell(row['return'])} | {_cell(row['metric'])} "
                       f"| {_cell(row['greedy_return'])} | {row['wall_s']['mean']:.0f} "
                       f"| {row['env_steps_per_s']['mean']:,.0f} |")
        for policy, result in table["bounds"].items():
            value = result.get(table["metric"]) if table["metric"] else None
            out.append(f"| {policy} policy | – | {result['return_mean']:.2f} | "
                       f"{'–' if value is None else f'{value:.2f}'} | – | – | – |")
        out.append("")
    return "\n".join(out)


def figure(env: str, rows: list[dict], bound: dict, out: Path) -> str | None:
    runs = [run for row in rows for run in row["runs"]]
    lines = {name: r["return_mean"] for name, r in bound.items()}
    png = out / f"fig12-{env}.png"
    try:
        plot(runs, [row["label"] for row in rows], png, "env_steps", "return_mean", lines,
             f"Fig. 12: baselines and A3C2 ({env})")
    except RunFailed as e:
        say(f"no figure {png.name}: {e}")
        return None
    return str(png)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=[*POC, *MPE], choices=[*POC, *MPE])
    parser.add_argument("--algorithms", nargs="+", default=None,
                        help=f"default: {' '.join(POC_ALGORITHMS)} on the POC envs, {' '.join(MPE_ALGORITHMS)} on "
                             f"MPE, and {' '.join(OURS)} everywhere")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--budget", type=int, default=None, help="env steps per run for every env")
    parser.add_argument("--episodes", type=int, default=300, help="greedy eval episodes of the A3C2 runs")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (each baseline uses one core)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--table-only", action="store_true", help="tables and figures of the runs already in --out")
    return parser.parse_args(argv)


def algorithms_for(env: str, wanted) -> list[str]:
    own = [*(POC_ALGORITHMS if env in POC else MPE_ALGORITHMS), *OURS]
    return [a for a in own if wanted is None or a in wanted]


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    # seed by seed, so that an interrupted sweep has every algorithm at the first seeds
    runs = [Run(env, algorithm, seed, args.budget or BUDGETS[env], args.out)
            for seed in range(1, args.seeds + 1) for env in args.envs for algorithm in algorithms_for(env, args.algorithms)]
    say(f"fig12: {len(runs)} runs, {args.jobs} at a time")
    logs = args.out / "logs"
    if args.table_only:
        results, failures = [json.loads((r.run_dir / "result.json").read_text()) for r in runs
                             if (r.run_dir / "result.json").is_file()], []
    else:
        results, failures = run_all([lambda r=r: train_one(r, args.episodes, logs) for r in runs], args.jobs,
                                    describe)
    tables = {}
    for env in args.envs:
        rows = rows_of(env, algorithms_for(env, args.algorithms), results)
        if not rows:
            continue
        bound = bounds(env, 1000, args.out)
        tables[env] = {"budget": args.budget or BUDGETS[env], "metric": KEY_METRIC.get(env), "rows": rows,
                       "bounds": bound, "figure": figure(env, rows, bound, args.out)}
    write_json(args.out / "fig12.json", {"tables": tables, "failures": failures, "eval_episodes": args.episodes})
    (args.out / "fig12.md").write_text(markdown(tables, args.episodes))
    say((args.out / "fig12.md").read_text())
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
