"""The paper's Fig. 12, Fig. 13 and Table 2 baselines redone: BenchMARL's QMIX, VDN, MAPPO and IPPO
(each with an MLP and with a GRU) on the POC suite, and MADDPG and IDDPG on the MPE envs, beside
A3C2 (CC > 0) and A3C (CC = 0), every algorithm with the same env-step budget and seeds.

    python benchmarks/fig12.py --seeds 2 --jobs 2 --out runs/fig12
    python benchmarks/fig12.py --envs navigation --algorithms mappo a3c2 a3c --seeds 2 --out runs/fig12
    python benchmarks/fig12.py --budgets small --envs hidden-reward --seeds 1 --budget 20000 --out /tmp/f12

Run it in the venv with the "baselines" extra (a3c2/baselines/__init__.py): the baselines
run through ``benchmarks/baselines.py`` and A3C2 through ``a3c2 train`` in that venv's Python.

- **Budget** (``--budgets``, or ``--budget N`` for every env):
  - ``preset`` (the default, ``preset_budget``): the A3C2 preset's budget, or 5M env steps where
    that is larger, and A3C2 and A3C run their presets unchanged. BenchMARL steps our envs through
    the batched TorchRL env (a3c2/baselines/batched_env.py) at thousands of env steps a second;
    a baseline still short of the budget after ``--max-time`` (90 minutes) stops at the end of a
    batch and is marked as cut in the tables.
  - ``small`` (``SMALL_BUDGETS``, the earlier sweep that fitted in 2 hours when BenchMARL stepped
    our envs one copy at a time): 1e5 env steps on hidden reward, 6e4 on navigation and pursuit,
    1.5e4 on traffic and 4e4 on the MPE envs, and A3C2 with short rollouts
    (``A3C2_SMALL_BUDGET``: 16 envs per worker, t_max 5, lr 2e-3).
- **Shared settings**: every run gets the preset's env arguments (Pursuit's 3 predators,
  spread's shared team reward) and its discount. The baselines on speaker-listener get the
  env's built-in channel (``builtin_comm=true``: the speaker's 3 words, as in the paper's MADDPG
  row), and so do they on Cooperative Reference (each agent's 10 words, MPE's own channel: the
  goal of each agent is known only to the other), A3C2 its own.
- **Numbers**: the *training return*, the same for every algorithm: the mean return of the
  episodes that ended in the last 10 % of the budget (as metrics.jsonl logs them: sampled
  actions for A3C2 and the policy-gradient baselines, epsilon-greedy for QMIX/VDN, exploration
  noise for MADDPG/IDDPG), and the env's key metric the same way. A3C2 runs also get a greedy
  ``a3c2 eval`` (``--episodes``), and each baseline an evaluation of its policy without its
  exploration after training, counted the same way (a3c2/baselines/final_eval.py; runs made
  before it have none). Mean ± std over seeds (ddof = 1).
- **Outputs**: ``OUT/ENV-ALGO-sS/`` per run (reused when its ``result.json`` exists),
  ``OUT/fig12-ENV.png`` (training return against env steps, one curve per algorithm, the
  random and oracle policies of ``a3c2 bounds`` dashed), ``OUT/fig12.md`` and ``OUT/fig12.json``;
  ``--table-only`` writes these from the runs already done, training nothing. The tables also give
  every algorithm's training return at 10 %, 50 % and 100 % of the budget (equal env steps) and at
  10 %, 50 % and 100 % of A3C2's wall time (equal wall time), and A3C2's lead over each in
  standard errors of the difference of the seed means.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from adopt_run import config_of_command, copy_run, differences, training_seconds  # benchmarks/
from preset_table import KEY_METRIC
from reproduce import A3C2, RunFailed, bounds, env_arg_flags, plot, run_all, run_command, say, stats, write_json

from a3c2.config import config_from_preset

BASELINES_SCRIPT = Path(__file__).resolve().parent / "baselines.py"
POC = ("hidden-reward", "navigation", "pursuit", "traffic")
# Table 2's pair, then Fig. 13's: Cooperative Reference and Tag against the learned prey.
MPE = ("mpe-spread", "mpe-speaker-listener", "mpe-reference", "mpe-tag-duel", "mpe-tag-learned-prey")
# An env of the sweep that is a preset with env arguments of its own: Fig. 13's Tag against a
# learned prey is the mpe-tag preset with its prey frozen from a self-play run of mpe-tag-duel
# (docs/RESULTS.md, "Tag with a learned prey"), every algorithm training predators against it.
# Paths are from the repository's root, where fig12.py runs.
SCENARIOS = {"mpe-tag-learned-prey": ("mpe-tag", {"prey_policy": "docs/runs/mixed-motive/tag-learned-prey/prey1"})}
RECURRENT = "-gru"  # an algorithm key with it runs BenchMARL's GRU model (benchmarks/baselines.py --model gru)
POC_ALGORITHMS = ("qmix", "vdn", "mappo", "ippo", "qmix-gru", "vdn-gru", "mappo-gru", "ippo-gru")
MPE_ALGORITHMS = ("maddpg", "iddpg")
OURS = ("a3c2", "a3c")
# A3C2 with an option a baseline has (the "what that baseline has and A3C2 lacks"): run
# only when named in --algorithms, labelled by the suffix.
OUR_VARIANTS = {"a3c2": (), "a3c": ("--comm-channels", "0"), "a3c2-gae": ("--gae-lambda", "0.95"),
                "a3c2-central": ("--centralized-critic",), "a3c2-gru": ("--actor-gru",),
                # the paper's fixed entropy weight where the preset holds the entropy (hidden reward)
                "a3c2-fixedbeta": ("--entropy-target", "0"),
                "a3c-fixedbeta": ("--comm-channels", "0", "--entropy-target", "0"),
                # the paper's feed-forward actor (and fixed weight) where the preset has a GRU (hidden reward)
                "a3c2-ff": ("--no-actor-gru", "--entropy-target", "0"),
                "a3c-ff": ("--comm-channels", "0", "--no-actor-gru", "--entropy-target", "0"),
                # 4x the updates per env step (MAPPO reuses each sample 12 times): B = 16, not 64
                "a3c2-b16": ("--envs-per-worker", "16")}
SMALL_BUDGETS = {"hidden-reward": 100_000, "navigation": 60_000, "pursuit": 60_000, "traffic": 15_000,
                 "mpe-spread": 40_000, "mpe-speaker-listener": 40_000, "mpe-reference": 40_000,
                 "mpe-tag-duel": 40_000, "mpe-tag-learned-prey": 40_000}
MIN_PRESET_BUDGET = 5_000_000
BASELINE_ENV_ARGS = {"mpe-speaker-listener": {"builtin_comm": True}, "mpe-reference": {"builtin_comm": True}}
A3C2_SMALL_BUDGET = ("--envs-per-worker", "16", "--t-max", "5", "--lr", "2e-3")
BASE_LABELS = {"a3c2": "A3C2 (CC>0)", "a3c": "A3C (CC=0)", "qmix": "QMIX", "vdn": "VDN", "mappo": "MAPPO",
               "ippo": "IPPO", "maddpg": "MADDPG", "iddpg": "IDDPG"}
MODEL_LABELS = {"ff": "feed-forward", "fixedbeta": "GRU, fixed entropy weight", "central": "centralized critic"}
FINAL_FRACTION = 0.1  # the training return is read over the last 10 % of the budget
CHECKPOINTS = (0.1, 0.5, 1.0)  # fractions of the budget, and of A3C2's wall time, in the tables
MAX_TIME = 5400.0  # seconds a baseline may train before it is cut (the 90 minutes)


def label(algorithm: str) -> str:
    base, _, model = algorithm.partition("-")
    return BASE_LABELS[base] + (f" ({MODEL_LABELS.get(model, model.upper())})" if model else "")


def preset_of(env: str) -> str:
    """The preset an env of the sweep runs: itself, or a scenario's."""
    return SCENARIOS.get(env, (env, {}))[0]


def scenario_args(env: str) -> dict:
    """Env arguments a scenario adds to its preset's ({} for a preset)."""
    return SCENARIOS.get(env, (env, {}))[1]


def key_metric(env: str) -> str | None:
    return KEY_METRIC.get(config_from_preset(preset_of(env)).env.name)


def preset_budget(env: str) -> int:
    """The A3C2 preset's env steps, or MIN_PRESET_BUDGET where that is larger."""
    return max(config_from_preset(preset_of(env)).train.max_steps, MIN_PRESET_BUDGET)


def budget_of(env: str, budgets: str, fixed: int | None) -> int:
    if fixed:
        return fixed
    return SMALL_BUDGETS[env] if budgets == "small" else preset_budget(env)


@dataclass(frozen=True)
class Run:
    env: str
    algorithm: str
    seed: int
    budget: int
    out: Path
    small: bool = False  # the "small" budgets: A3C2 with short rollouts, fine-grained logging
    max_time: float = MAX_TIME
    eval_episodes: int = 300  # a baseline's policy without exploration after training (its eval.json)

    @property
    def run_dir(self) -> Path:
        return self.out / f"{self.env}-{self.algorithm}-s{self.seed}"

    def command(self) -> list[str]:
        preset = config_from_preset(preset_of(self.env))
        extra = scenario_args(self.env)
        if self.algorithm in OUR_VARIANTS:
            rollouts = A3C2_SMALL_BUDGET if self.small else ()
            return [*A3C2, "train", "--preset", preset_of(self.env), *env_arg_flags(extra),
                    *OUR_VARIANTS[self.algorithm], *rollouts,
                    "--max-steps", str(self.budget), "--seed", str(self.seed),
                    "--log-interval", "0.1" if self.small else "5", "--out", str(self.run_dir), "--no-progress"]
        algorithm, _, model = self.algorithm.partition("-")
        env_args = {**preset.env.kwargs, **extra, **BASELINE_ENV_ARGS.get(self.env, {})}
        return [sys.executable, str(BASELINES_SCRIPT), algorithm, "--model", model or "mlp", "--env", preset.env.name,
                *env_arg_flags(env_args),
                "--max-steps", str(self.budget), "--max-time", f"{self.max_time:g}", "--seed", str(self.seed),
                "--eval-episodes", str(self.eval_episodes),
                "--log-interval", "2" if self.small else "10",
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
    if result_file.is_file():  # its run directory is where it lies now (a sweep's runs may be moved)
        return json.loads(result_file.read_text()) | {"reused": True, "run": str(run.run_dir)}
    log = logs / f"{run.run_dir.name}.log"
    start = time.monotonic()
    run_command(run.command(), log)
    wall = time.monotonic() - start
    timing = run.run_dir / "timing.json"
    cut = json.loads(timing.read_text()).get("cut", False) if timing.is_file() else False
    return record_result(run, wall, cut, episodes, log) | {"reused": False}


def record_result(run: Run, wall: float, cut: bool, episodes: int, log: Path, **extra) -> dict:
    """The finished run's result.json: its final training window, and A3C2's greedy eval."""
    result = {"env": run.env, "algorithm": run.algorithm, "seed": run.seed, "budget": run.budget,
              "run": str(run.run_dir), "wall_s": wall, "command": run.command(), **extra, "cut": cut,
              "final": final_window(run.run_dir, run.budget, key_metric(run.env))}
    if run.algorithm in OUR_VARIANTS:
        result["greedy"] = json.loads(run_command([*A3C2, "eval", str(run.run_dir), "--episodes", str(episodes),
                                                   "--json"], log))
    elif (run.run_dir / "eval.json").is_file():  # the baseline without its exploration (final_eval.py)
        result["greedy"] = json.loads((run.run_dir / "eval.json").read_text())
    write_json(run.run_dir / "result.json", result)
    return result


def adopt(source: Path, runs: list[Run], episodes: int, logs: Path) -> dict:
    """``source``, a finished ``a3c2 train`` run, as the result of the first run of the sweep that
    is not done yet and whose command gives exactly its config (benchmarks/adopt_run.py)."""
    have = json.loads((source / "config.json").read_text())
    for run in runs:
        if run.algorithm not in OUR_VARIANTS or (run.run_dir / "result.json").is_file():
            continue
        if differences(config_of_command(run.command()), have):
            continue
        copy_run(source, run.run_dir)
        result = record_result(run, training_seconds(run.run_dir), False, episodes,
                               logs / f"{run.run_dir.name}.log", adopted_from=str(source))
        say(f"{source} adopted as {run.run_dir.name}")
        return result
    print(f"error: --adopt {source}: no run of this sweep left to do has its config", file=sys.stderr)
    raise SystemExit(2)


def describe(r: dict) -> str:
    final = r["final"]
    greedy = f", greedy {r['greedy']['return_mean']:.2f}" if "greedy" in r else ""
    cut = " (cut: short of the budget)" if r.get("cut") else ""
    return (f"{Path(r['run']).name}: training return {final['return']:.2f} over {final['episodes']} episodes"
            f"{greedy}, {final['env_steps']:,} env steps in {r['wall_s']:.0f} s{cut}"
            + (" (done before)" if r["reused"] else ""))


def window_return(run_dir: Path, key: str, low: float, high: float) -> float | None:
    """Episode-weighted mean training return of the metrics lines with ``key`` (env_steps or time)
    in (low, high]; None where none has episodes there."""
    lines = [json.loads(x) for x in (Path(run_dir) / "metrics.jsonl").read_text().splitlines() if x.strip()]
    window = [x for x in lines if low < x[key] <= high and x.get("episodes_in_interval")
              and x.get("return_mean") is not None]
    if not window:
        return None
    return float(np.average([x["return_mean"] for x in window], weights=[x["episodes_in_interval"] for x in window]))


def checkpoints(result: dict, a3c2_wall: float | None) -> dict:
    """The run's training return over the 10 % of the budget (of A3C2's wall time) that ends at
    each of CHECKPOINTS: {"steps": [...], "time": [...]} (None where the run has no episodes there,
    or never got that far)."""
    budget = result["budget"]
    steps = [window_return(result["run"], "env_steps", (f - FINAL_FRACTION) * budget, f * budget) for f in CHECKPOINTS]
    times = [window_return(result["run"], "time", (f - FINAL_FRACTION) * a3c2_wall, f * a3c2_wall)
             if a3c2_wall else None for f in CHECKPOINTS]
    return {"steps": steps, "time": times}


def lead(ours: dict, theirs: dict) -> float | None:
    """A3C2's lead over a baseline in standard errors of the difference of the seed means."""
    if ours["mean"] is None or theirs["mean"] is None or ours["se"] is None or theirs["se"] is None:
        return None
    spread = math.hypot(ours["se"], theirs["se"])
    return (ours["mean"] - theirs["mean"]) / spread if spread > 0 else None


def rows_of(env: str, algorithms: list[str], results: list[dict]) -> list[dict]:
    ours = [r for r in results if r["env"] == env and r["algorithm"] == "a3c2"]
    a3c2_wall = float(np.mean([r["wall_s"] for r in ours])) if ours else None
    rows = []
    for algorithm in algorithms:
        runs = [r for r in results if r["env"] == env and r["algorithm"] == algorithm]
        if runs:
            points = [checkpoints(r, a3c2_wall) for r in runs]
            rows.append({"algorithm": algorithm, "label": label(algorithm), "seeds": [r["seed"] for r in runs],
                         "return": stats(r["final"]["return"] for r in runs),
                         "metric": stats(r["final"]["metric"] for r in runs),
                         "greedy_return": stats(r["greedy"]["return_mean"] for r in runs if "greedy" in r),
                         "wall_s": stats(r["wall_s"] for r in runs),
                         "env_steps_per_s": stats(r["final"]["env_steps"] / r["wall_s"] for r in runs),
                         "cut": [r["final"]["env_steps"] for r in runs if r.get("cut")],
                         "at_steps": [stats(p["steps"][i] for p in points) for i in range(len(CHECKPOINTS))],
                         "at_time": [stats(p["time"][i] for p in points) for i in range(len(CHECKPOINTS))],
                         "runs": [r["run"] for r in runs]})
    mine = next((row for row in rows if row["algorithm"] == "a3c2"), None)
    for row in rows:
        row["lead_se"] = {kind: [lead(m, t) for m, t in zip(mine[kind], row[kind])] if mine else []
                          for kind in ("at_steps", "at_time")}
    return rows


def _cell(s: dict, digits: int = 2) -> str:
    if s["mean"] is None:
        return "–"
    return f"{s['mean']:.{digits}f}" + (f" ± {s['std']:.{digits}f}" if s["std"] is not None else "")


def markdown(tables: dict, episodes: int) -> str:
    out = ["# Fig. 12: baselines beside A3C2 at one env-step budget", "",
           f"Training return over the last {FINAL_FRACTION:.0%} of the budget; beside it the greedy return: "
           f"A3C2's `a3c2 eval` over {episodes} episodes, a baseline's policy without its exploration over as "
           f"many (where its run has an eval.json). Mean ± std over seeds.", ""]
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
        cut = [f"{row['label']} (seeds stopped at {', '.join(f'{n:,}' for n in row['cut'])} env steps)"
               for row in table["rows"] if row["cut"]]
        if cut:
            out += ["", "Cut at the time limit, short of the budget: " + "; ".join(cut) + "."]
        out += ["", checkpoint_table(table), ""]
    return "\n".join(out)


def checkpoint_table(table: dict) -> str:
    """Training return at 10/50/100 % of the budget and of A3C2's wall time, with A3C2's lead in se."""
    heads = [f"{f:.0%} steps" for f in CHECKPOINTS] + [f"{f:.0%} A3C2 time" for f in CHECKPOINTS]
    out = ["| algorithm | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]
    for row in table["rows"]:
        cells = []
        for kind in ("at_steps", "at_time"):
            for s, lead_se in zip(row[kind], row["lead_se"][kind] or [None] * len(CHECKPOINTS)):
                mark = "" if lead_se is None or row["algorithm"] == "a3c2" else f" ({lead_se:+.1f} se)"
                cells.append(_cell(s) + mark)
        out.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return ("Training return at equal env steps and at equal wall time (A3C2's lead over each, in standard "
            "errors, in brackets):\n\n" + "\n".join(out))


def figure(env: str, rows: list[dict], bound: dict, out: Path) -> str | None:
    runs = [run for row in rows for run in row["runs"]]
    lines = {name: r["return_mean"] for name, r in bound.items()}
    png = out / f"fig12-{env}.png"
    try:
        plot(runs, [row["label"] for row in rows], png, "env_steps", "return_mean", lines,
             f"Fig. 12, preset {env}: the baselines beside A3C2")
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
    parser.add_argument("--budgets", choices=("preset", "small"), default="preset",
                        help="preset: the A3C2 preset's budget or 5M env steps, whichever is larger; small: the "
                             "earlier 1e4-1e5 sweep")
    parser.add_argument("--budget", type=int, default=None, help="env steps per run for every env")
    parser.add_argument("--max-time", type=float, default=MAX_TIME,
                        help="seconds after which a baseline stops short of its budget, marked as cut")
    parser.add_argument("--episodes", type=int, default=300,
                        help="greedy eval episodes of every run (a baseline's: its policy without exploration)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (each baseline uses one core)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--table-only", action="store_true", help="tables and figures of the runs already in --out")
    parser.add_argument("--adopt", nargs="+", type=Path, default=[],
                        help="finished `a3c2 train` runs to take as this sweep's A3C2 runs of the same config "
                             "(their own wall time), instead of training those again")
    return parser.parse_args(argv)


def algorithms_for(env: str, wanted) -> list[str]:
    own = [*(POC_ALGORITHMS if env in POC else MPE_ALGORITHMS), *OURS]
    if wanted is None:
        return own
    return [a for a in [*own, *(v for v in OUR_VARIANTS if v not in OURS)] if a in wanted]


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    # seed by seed, so that an interrupted sweep has every algorithm at the first seeds
    runs = [Run(env, algorithm, seed, budget_of(env, args.budgets, args.budget), args.out,
                small=args.budgets == "small", max_time=args.max_time, eval_episodes=args.episodes)
            for seed in range(1, args.seeds + 1) for env in args.envs
            for algorithm in algorithms_for(env, args.algorithms)]
    say(f"fig12: {len(runs)} runs, {args.jobs} at a time")
    logs = args.out / "logs"
    for source in args.adopt:
        adopt(source, runs, args.episodes, logs)
    if args.table_only:
        results, failures = [json.loads((r.run_dir / "result.json").read_text()) | {"run": str(r.run_dir)}
                             for r in runs if (r.run_dir / "result.json").is_file()], []
    else:
        results, failures = run_all([lambda r=r: train_one(r, args.episodes, logs) for r in runs], args.jobs,
                                    describe)
    tables = {}
    for env in args.envs:
        rows = rows_of(env, algorithms_for(env, args.algorithms), results)
        if not rows:
            continue
        bound = bounds(preset_of(env), 1000, args.out, scenario_args(env), name=env)
        tables[env] = {"budget": budget_of(env, args.budgets, args.budget), "metric": key_metric(env), "rows": rows,
                       "bounds": bound, "figure": figure(env, rows, bound, args.out)}
    write_json(args.out / "fig12.json", {"tables": tables, "failures": failures, "eval_episodes": args.episodes})
    (args.out / "fig12.md").write_text(markdown(tables, args.episodes))
    say((args.out / "fig12.md").read_text())
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
