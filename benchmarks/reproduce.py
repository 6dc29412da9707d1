"""Reproduce the paper's POC figures: Fig. 10 (amount of CC), Fig. 11 (the Traffic protocol) and
Fig. 14 (communication noise), each from real ``a3c2 train`` / ``a3c2 eval`` / ``a3c2 plot`` runs.

    python benchmarks/reproduce.py fig10 --env hidden-reward --seeds 3 --out runs/repro
    python benchmarks/reproduce.py fig14 --env navigation --seeds 3 --out runs/repro
    python benchmarks/reproduce.py fig11 --seeds 2 --stages 10 --out runs/repro
    python benchmarks/reproduce.py fig10 --env hidden-reward --seeds 1 --max-time 20 --out /tmp/repro-demo

What each figure shows:

- **fig10**: the preset of ``--env`` trained with CC in {0, 1, 5, 10, 20} (``--cc`` picks others),
  seeds 1..K, the preset's values otherwise. ``OUT/fig10-ENV.png`` holds the training return
  against training episodes (the paper's axis; ``--x`` changes it), one curve per CC, the mean
  over seeds with a band of one standard deviation; ``OUT/fig10-ENV-METRIC.png`` the env's key
  metric the same way. ``OUT/fig10-ENV.md`` / ``.json`` tabulate per CC the greedy and the
  sampled ``a3c2 eval`` return and key metric of the final checkpoints (mean ± std over seeds,
  standard error), the env steps and wall time per run, and the reference policies of
  ``a3c2 bounds`` (random, the scripted team where the env has one, the oracle), also drawn as
  dashed lines.
- **fig14**: the preset (its own CC) with a noiseless channel, P_loss = 0.5, Gaussian noise
  0.5, P_jumble = 0.5, all three together, and CC = 0 (Section 5.4's values); the same outputs
  as ``fig14-ENV.*``, plus a dashed line at the noiseless runs' final training return (the
  paper's dashed plot). Every run is evaluated with the channel it was trained with.
  ``--variants loss cc0`` runs only those (keys: none, loss, noise, jumble, all, cc0).
- **fig11**: Traffic, CC = 1, two populations (seeds 1 and 2). Each is trained in ``--stages``
  stages of equal env steps: ``a3c2 train`` for the first, then ``a3c2 server --resume`` with
  its workers (``run_processes`` of ``a3c2 train``) up to the next step count; after every
  stage the checkpoint is copied to ``OUT/traffic-fig11-sS-snapshots/NN/`` and probed
  (``a3c2.tools.message_probe``: greedy episodes, the message of every car on an approach cell,
  split by its turn intent). ``OUT/fig11.png`` has one panel per population: the mean ± std of
  the message for "turns" and "straight" against env steps; ``OUT/fig11.json`` every number.

Budget: by default the preset's (``a3c2 presets``); ``--max-steps`` / ``--max-time`` replace it
for every run (for fig11, the whole training of one population: each stage gets its share).
``--jobs J`` trains J runs at once (each ``a3c2 train`` uses a server and 2 worker processes, so
on 2 cores keep 1). Run directories are ``OUT/ENV-VARIANT-sS`` (fig10: ``OUT/ENV-ccX-sS``); a
run whose directory holds ``eval.json`` is done and is reused, so an interrupted reproduction
continues where it stopped (a run whose flags changed is an error: use another ``--out``).
The output of every train, eval and probe command goes to ``OUT/logs/`` (``a3c2 plot`` runs in this
process, through its click command). Standard deviations are over seeds with ddof=1,
standard errors std/sqrt(seeds); a single seed has neither.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from preset_table import key_metric  # benchmarks/, this script's folder

from a3c2.config import config_from_preset, preset_names

A3C2 = [sys.executable, "-m", "a3c2"]
PROBE = [sys.executable, "-m", "a3c2.tools.message_probe"]
FIG10_CC = (0, 1, 5, 10, 20)  # Section 5.1 / Fig. 10
# Section 5.4 (Effects of Communication Noise): "P_loss = 0.5", "Gaussian noise N(0, 0.5)",
# "P_jumble = 0.5", each alone and all three together ("All"). The paper writes N(0, V_noise),
# which could be read as a variance; 0.5 is passed as it stands, as --noise 0.5 (our sigma), which
# is what the authors' code does: np.random.normal(0, comm_gaussian_noise), whose second argument
# is the standard deviation (david-simoes-93/A3C2, Navigation/A3CSlave.py).
PAPER_P_LOSS, PAPER_NOISE, PAPER_P_JUMBLE = 0.5, 0.5, 0.5
FIG11_CC = 1  # Fig. 11: "two separate 1-channel communication protocols"
FIG11_SEEDS = 2  # "using two separate agent populations"
EVAL_EPISODES, PROBE_EPISODES = 200, 16
FIG11_STAGE_SEED_STRIDE = 10_000  # stage k's workers use seed + k * stride (+ 1000 per worker)
_print_lock = threading.Lock()


def say(text: str) -> None:
    with _print_lock:
        print(text, flush=True)


# --- what to run ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Variant:
    key: str  # part of the run directory's name
    label: str  # legend and table label
    flags: tuple[str, ...]  # train flags beside the preset and the budget


@dataclass(frozen=True)
class RunSpec:
    variant: Variant
    seed: int
    run_dir: Path
    train_flags: tuple[str, ...]  # every flag after `a3c2 train`, --out excepted


def fig10_variants(ccs) -> list[Variant]:
    return [Variant(f"cc{cc}", f"CC={cc}", ("--comm-channels", str(cc))) for cc in dict.fromkeys(ccs)]


FIG14_KEYS = ("none", "loss", "noise", "jumble", "all", "cc0")


def fig14_variants(preset: str) -> list[Variant]:
    cc = config_from_preset(preset).model.comm_channels
    loss, noise, jumble = (("--p-loss", str(PAPER_P_LOSS)), ("--noise", str(PAPER_NOISE)),
                           ("--p-jumble", str(PAPER_P_JUMBLE)))
    # --noise-mode / --jumble-mode stay at their defaults, the paper's.
    return [
        Variant("none", f"no noise (CC={cc})", ()),
        Variant("loss", f"loss P={PAPER_P_LOSS:g}", loss),
        Variant("noise", f"noise N(0, {PAPER_NOISE:g})", noise),
        Variant("jumble", f"jumble P={PAPER_P_JUMBLE:g}", jumble),
        Variant("all", "all", loss + noise + jumble),
        Variant("cc0", "CC=0", ("--comm-channels", "0")),
    ]


def budget_flags(args) -> tuple[str, ...]:
    flags = ()
    if args.max_steps is not None:
        flags += ("--max-steps", str(args.max_steps))
    if args.max_time is not None:
        flags += ("--max-time", str(args.max_time))
    return flags


def logging_flags(args) -> tuple[str, ...]:
    """--log-interval, when given: a denser curve for a short run (logging only, not learning)."""
    return ("--log-interval", str(args.log_interval)) if args.log_interval is not None else ()


def run_specs(args, variants: list[Variant]) -> list[RunSpec]:
    specs = []
    for variant in variants:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            flags = ("--preset", args.env, *variant.flags, "--seed", str(seed), *budget_flags(args),
                     *logging_flags(args))
            if args.in_process:
                flags += ("--in-process",)
            specs.append(RunSpec(variant, seed, args.out / f"{args.env}-{variant.key}-s{seed}", flags))
    return specs


# --- one run: train, then greedy and sampled eval ---------------------------------------------

class RunFailed(RuntimeError):
    pass


def run_command(cmd: list[str], log: Path) -> str:
    """Run ``cmd``; its stderr goes to ``log``, its stdout is returned (and logged)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as err:
        err.write(f"$ {' '.join(cmd)}\n")
        err.flush()
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL, text=True)
        err.write(proc.stdout)
    if proc.returncode != 0:
        tail = "".join(log.read_text().splitlines(keepends=True)[-5:])
        raise RunFailed(f"{' '.join(cmd[2:5])}... exited with {proc.returncode} (log {log}):\n{tail}")
    return proc.stdout


def write_json(path: Path, data) -> None:
    temp = path.with_name(f".tmp-{path.name}")
    temp.write_text(json.dumps(data, indent=2))
    os.replace(temp, path)


def checkpoint_counters(run_dir: Path) -> dict:
    """The env-step and episode counters the final checkpoint's meta.json records."""
    return json.loads((run_dir / "checkpoint" / "meta.json").read_text())["meta"].get("counters", {})


def train_and_eval(spec: RunSpec, episodes: int, logs: Path) -> dict:
    """The run's result: its greedy and sampled evals, wall time and env steps (reused when already done)."""
    train_file = spec.run_dir / "train.json"
    log = logs / f"{spec.run_dir.name}.log"
    done_before = (spec.run_dir / "eval.json").is_file() and train_file.is_file()
    if train_file.is_file():
        trained = json.loads(train_file.read_text())
        if trained["flags"] != list(spec.train_flags):
            raise RunFailed(f"{spec.run_dir} was trained with {' '.join(trained['flags'])}; "
                            "choose another --out for other flags")
    else:  # never finished training: start it over
        shutil.rmtree(spec.run_dir, ignore_errors=True)
        start = time.monotonic()
        run_command([*A3C2, "train", *spec.train_flags, "--out", str(spec.run_dir), "--no-progress"], log)
        trained = {"flags": list(spec.train_flags), "wall_s": time.monotonic() - start,
                   "env_steps": int(checkpoint_counters(spec.run_dir).get("env_steps", 0))}
        write_json(train_file, trained)
    greedy, sampled = (evaluation(spec.run_dir, episodes, log, sample) for sample in (False, True))
    return {"variant": spec.variant.key, "label": spec.variant.label, "seed": spec.seed, "run": str(spec.run_dir),
            "wall_s": trained["wall_s"], "env_steps": trained["env_steps"], "eval": greedy, "eval_sample": sampled,
            "reused": done_before}


def evaluation(run_dir: Path, episodes: int, log: Path, sample: bool) -> dict:
    """``a3c2 eval`` of the run, greedy or sampled, kept in the run directory and reused from there.

    Both are tabulated: a memoryless greedy policy can loop or deadlock where the sampled one,
    the policy that was trained, gets through (traffic's CC = 0), so the two can order the
    variants differently."""
    path = run_dir / ("eval-sample.json" if sample else "eval.json")
    if path.is_file():
        return json.loads(path.read_text())
    cmd = [*A3C2, "eval", str(run_dir), "--episodes", str(episodes), "--json", *(["--sample"] if sample else [])]
    result = json.loads(run_command(cmd, log))
    write_json(path, result)
    return result


def run_all(tasks: list, jobs: int, describe) -> tuple[list, list[str]]:
    """Run ``tasks`` (callables) ``jobs`` at a time; one progress line per finished task."""
    results, failures = [], []
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {pool.submit(task): i for i, task in enumerate(tasks)}
        for n, future in enumerate(as_completed(futures), 1):
            try:
                result = future.result()
            except RunFailed as e:
                failures.append(str(e))
                say(f"[{n}/{len(tasks)}] FAILED {e}")
                continue
            results.append((futures[future], result))
            say(f"[{n}/{len(tasks)}] {describe(result)}")
    return [r for _, r in sorted(results, key=lambda item: item[0])], failures


# --- bounds, statistics, table, figure ----------------------------------------------------------

def env_arg_flags(env_args: dict) -> list[str]:
    """``--env-arg=KEY=JSON`` flags, as ``a3c2`` and benchmarks/baselines.py read them."""
    return [f"--env-arg={k}={json.dumps(v)}" for k, v in env_args.items()]


def bounds(preset: str, episodes: int, out: Path, env_args: dict | None = None, name: str | None = None) -> dict:
    """{policy: eval-like dict} from ``a3c2 bounds`` of the preset's env with ``env_args`` added
    (cached in OUT as NAME-bounds-EPISODES.json, NAME the preset's by default), or {} where it
    does not exist."""
    name = name or preset
    cache = out / f"{name}-bounds-{episodes}.json"
    if cache.is_file():
        return json.loads(cache.read_text())
    from a3c2.cli import main as cli

    if "bounds" not in cli.list_commands(None):  # the group loads its commands lazily: .commands is empty
        say("a3c2 bounds is not available here: no random/oracle bounds")
        return {}
    try:
        raw = json.loads(run_command([*A3C2, "bounds", "--preset", preset, *env_arg_flags(env_args or {}),
                                      "--episodes", str(episodes),
                                      "--json"], out / "logs" / f"{name}-bounds.log"))
    except (RunFailed, json.JSONDecodeError) as e:
        say(f"a3c2 bounds failed, no bounds: {str(e).splitlines()[0]}")
        return {}
    found = _policies(raw)
    write_json(cache, found)
    return found


def _policies(raw) -> dict:
    """Accept {policy: result}, {"policies": {...}} or [{"policy": name, ...}]: the policies with a return."""
    if isinstance(raw, dict) and isinstance(raw.get("policies"), (dict, list)):
        raw = raw["policies"]
    if isinstance(raw, list):
        raw = {item.get("policy", f"policy{i}"): item for i, item in enumerate(raw) if isinstance(item, dict)}
    if not isinstance(raw, dict):
        return {}
    return {name: r for name, r in raw.items()
            if isinstance(r, dict) and isinstance(r.get("return_mean"), (int, float))}


def stats(values) -> dict:
    """Mean, std over seeds (ddof=1) and standard error; std and se are None for one value."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if v.size == 0:
        return {"mean": None, "std": None, "se": None, "n": 0, "values": []}
    std = float(v.std(ddof=1)) if v.size > 1 else None
    return {"mean": float(v.mean()), "std": std, "se": std / math.sqrt(v.size) if std is not None else None,
            "n": int(v.size), "values": [float(x) for x in v]}


def summarize(variants: list[Variant], results: list[dict], metric: str | None) -> list[dict]:
    rows = []
    for variant in variants:
        runs = [r for r in results if r["variant"] == variant.key]
        if not runs:
            continue
        rows.append({
            "variant": variant.key, "label": variant.label, "flags": list(variant.flags),
            "seeds": [r["seed"] for r in runs],
            "return": stats(r["eval"]["return_mean"] for r in runs),
            "metric": stats(r["eval"].get(metric) for r in runs) if metric else None,
            "sampled_return": stats(r["eval_sample"]["return_mean"] for r in runs),
            "sampled_metric": stats(r["eval_sample"].get(metric) for r in runs) if metric else None,
            "env_steps": stats(r["env_steps"] for r in runs),
            "wall_s": stats(r["wall_s"] for r in runs),
            "runs": [{k: r[k] for k in ("seed", "run", "wall_s", "env_steps")} | {
                "return_mean": r["eval"]["return_mean"], "metric": r["eval"].get(metric) if metric else None,
                "sampled_return_mean": r["eval_sample"]["return_mean"],
                "sampled_metric": r["eval_sample"].get(metric) if metric else None}
                for r in runs],
        })
    return rows


def _cell(s: dict | None, digits: int = 2) -> str:
    if not s or s["mean"] is None:
        return "–"
    text = f"{s['mean']:.{digits}f}"
    if s["std"] is not None:
        text += f" ± {s['std']:.{digits}f} (se {s['se']:.{digits}f})"
    return text


def markdown(title: str, rows: list[dict], metric: str | None, bound: dict, episodes: int) -> str:
    name = metric[4:] if metric else "metric"
    lines = [f"# {title}", "",
             f"Greedy and sampled `a3c2 eval` of each final checkpoint ({episodes} episodes each); mean ± std "
             "over seeds (ddof=1) and standard error.", "",
             f"| variant | seeds | greedy return | {name} | sampled return | sampled {name} "
             "| env steps per run | wall per run (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['label']} | {len(row['seeds'])} | {_cell(row['return'])} | {_cell(row['metric'])} "
                     f"| {_cell(row['sampled_return'])} | {_cell(row['sampled_metric'])} "
                     f"| {row['env_steps']['mean']:,.0f} | {row['wall_s']['mean']:.0f} |")
    for policy, result in bound.items():  # a reference policy is evaluated one way only
        value = result.get(metric) if metric else None
        lines.append(f"| {policy} policy | – | {result['return_mean']:.2f} | "
                     f"{'–' if value is None else f'{value:.2f}'} | – | – | – | – |")
    return "\n".join(lines) + "\n"


def plot(run_dirs: list[str], labels: list[str], out: Path, x: str, metric: str, lines: dict, title: str) -> None:
    """``a3c2 plot`` with these arguments, run in this process (it needs no process of its own)."""
    import click

    from a3c2.cli.plot import plot_command

    args = [*run_dirs, "--out", str(out), "--x", x, "--metric", metric, "--title", title]
    for label in labels:
        args += ["--label", label]
    for name, value in lines.items():
        args += ["--bound", f"{name}={value}"]
    try:
        plot_command.main(args, prog_name="a3c2 plot", standalone_mode=False)
    except click.ClickException as e:
        raise RunFailed(f"a3c2 plot {out.name}: {e.format_message()}") from None


def final_training_return(run_dirs: list[str]) -> float | None:
    """Mean over runs of the last logged training return (the paper's Fig. 14 dashed line)."""
    values = []
    for run in run_dirs:
        lines = [json.loads(x) for x in (Path(run) / "metrics.jsonl").read_text().splitlines() if x.strip()]
        last = [line["return_mean"] for line in lines if isinstance(line.get("return_mean"), (int, float))]
        if last:
            values.append(last[-1])
    return float(np.mean(values)) if values else None


def figure(fig: str, args, variants: list[Variant]) -> int:
    """fig10 or fig14: train and evaluate every run, then the figures and the table."""
    metric = key_metric(args.env)
    specs = run_specs(args, variants)
    episodes = args.episodes or EVAL_EPISODES
    logs = args.out / "logs"
    say(f"{fig} on {args.env}: {len(specs)} runs ({len(variants)} variants x {args.seeds} seeds), "
        f"{args.jobs} at a time")

    def describe(r: dict) -> str:
        m = f", {metric[4:]} {r['eval'].get(metric, float('nan')):.2f}" if metric else ""
        return (f"{Path(r['run']).name}: greedy return {r['eval']['return_mean']:.2f}{m}, "
                f"sampled {r['eval_sample']['return_mean']:.2f}, "
                f"{r['env_steps']:,} env steps, {r['wall_s']:.0f} s" + (" (done before)" if r["reused"] else ""))

    results, failures = run_all([lambda s=s: train_and_eval(s, episodes, logs) for s in specs], args.jobs, describe)
    if not results:
        return 1
    bound = bounds(args.env, episodes, args.out)
    rows = summarize(variants, results, metric)
    stem = args.out / f"{fig}-{args.env}"
    lines = {name: r["return_mean"] for name, r in bound.items()}
    runs = [r["run"] for r in results]
    if fig == "fig14":
        baseline = final_training_return([r["run"] for r in results if r["variant"] == "none"])
        if baseline is not None:
            lines["no noise, end of training"] = baseline
    title = f"{'Fig. 10: amount of CC' if fig == 'fig10' else 'Fig. 14: communication noise'} ({args.env})"
    labels = [row["label"] for row in rows]
    wanted = [(stem.with_suffix(".png"), "return_mean", lines)]
    if metric:
        metric_lines = {name: r[metric] for name, r in bound.items() if isinstance(r.get(metric), (int, float))}
        wanted.append((args.out / f"{stem.name}-{metric[4:]}.png", metric, metric_lines))
    figures = []
    for png, y, y_lines in wanted:
        try:
            plot(runs, labels, png, args.x, y, y_lines, title)
            figures.append(str(png))
        except RunFailed as e:  # very short runs: seeds that share no logged range; the table still holds
            failures.append(str(e))
            say(f"no figure {png.name}: {e}")
    table = {"figure": fig, "env": args.env, "metric": metric, "eval_episodes": episodes, "x": args.x,
             "budget_flags": list(budget_flags(args)), "rows": rows, "bounds": bound, "figures": figures,
             "plot_lines": lines, "failures": failures}
    write_json(stem.with_suffix(".json"), table)
    stem.with_suffix(".md").write_text(markdown(title, rows, metric, bound, episodes))
    say(f"wrote {', '.join(figures + [str(stem.with_suffix('.md')), str(stem.with_suffix('.json'))])}")
    say(stem.with_suffix(".md").read_text())
    return 1 if failures else 0


# --- fig11: staged training and the message probe --------------------------------------------

def stage_limits(args, stages: int) -> tuple[list[int], float | None]:
    """Total env steps after each stage, and each stage's time limit (None: none)."""
    total = args.max_steps if args.max_steps is not None else config_from_preset("traffic").train.max_steps
    steps = [max(1, round(total * k / stages)) for k in range(1, stages + 1)]
    return steps, (args.max_time / stages if args.max_time is not None else None)


def copy_run(src: Path, dst: Path) -> None:
    """config.json and checkpoint/ of ``src`` into ``dst`` (a loadable run directory), atomically."""
    temp = dst.with_name(f".tmp-{dst.name}")
    shutil.rmtree(temp, ignore_errors=True)
    temp.mkdir(parents=True)
    shutil.copy2(src / "config.json", temp / "config.json")
    shutil.copytree(src / "checkpoint", temp / "checkpoint")
    shutil.rmtree(dst, ignore_errors=True)
    os.replace(temp, dst)


def population(seed: int, args, stages: int, logs: Path) -> dict:
    """Train one Traffic population in stages, snapshot and probe each; its probes in order."""
    run = args.out / f"traffic-fig11-s{seed}"
    snaps = args.out / f"traffic-fig11-s{seed}-snapshots"
    steps, stage_time = stage_limits(args, stages)
    time_flags = ["--max-time", str(stage_time)] if stage_time else []
    log = logs / f"{run.name}.log"
    probes = []
    for k, limit in enumerate(steps, 1):
        snap = snaps / f"{k:02d}"
        if not (snap / "probe.json").is_file():
            if not (snap / "checkpoint").is_dir():
                start = time.monotonic()
                if k == 1:
                    shutil.rmtree(run, ignore_errors=True)
                    run_command([*A3C2, "train", "--preset", "traffic", "--comm-channels", str(FIG11_CC),
                                 "--seed", str(seed), "--max-steps", str(limit), *time_flags, *logging_flags(args),
                                 "--out", str(run), "--no-progress"], log)
                else:  # continue from the previous snapshot, whatever a stopped stage left behind
                    shutil.rmtree(run / "checkpoint", ignore_errors=True)
                    shutil.copytree(snaps / f"{k - 1:02d}" / "checkpoint", run / "checkpoint")
                    run_command([sys.executable, __file__, "resume-stage", str(run), "--max-steps", str(limit),
                                 "--stage", str(k), *time_flags], log)
                wall = time.monotonic() - start
                copy_run(run, snap)
                write_json(snap / "stage.json", {"stage": k, "max_steps": limit, "wall_s": wall})
            probe = json.loads(run_command([*PROBE, str(snap), "--episodes", str(args.episodes or PROBE_EPISODES),
                                            "--json"], log))
            write_json(snap / "probe.json", probe)
        probe = json.loads((snap / "probe.json").read_text())
        probe["stage"] = k
        probe["wall_s"] = (json.loads((snap / "stage.json").read_text())["wall_s"]
                           if (snap / "stage.json").is_file() else None)
        probes.append(probe)
        say(f"  traffic s{seed} stage {k}/{stages}: {probe['env_steps']:,} env steps, message turn "
            f"{probe['turn']['mean']:+.3f} ({probe['turn']['count']}), straight {probe['straight']['mean']:+.3f} "
            f"({probe['straight']['count']})")
    return {"seed": seed, "run": str(run), "snapshots": str(snaps), "probes": probes}


def resume_stage(argv) -> None:
    """Continue the run in RUN up to --max-steps: ``a3c2 server --resume`` and its workers, as
    ``a3c2 train`` starts them (new worker seeds each stage, so no stage replays another's envs)."""
    ap = argparse.ArgumentParser(prog="reproduce.py resume-stage")
    ap.add_argument("run", type=Path)
    ap.add_argument("--max-steps", type=int, required=True)
    ap.add_argument("--max-time", type=float, default=None)
    ap.add_argument("--stage", type=int, required=True)
    args = ap.parse_args(argv)
    from a3c2.config import Config
    from a3c2.runners.process_training import run_processes

    cfg = Config.from_dict(json.loads((args.run / "config.json").read_text()))
    cfg.train.max_steps = args.max_steps
    if args.max_time is not None:
        cfg.train.max_time = args.max_time
    line = run_processes(cfg, args.run, progress=False, resume=True,
                         workers_seed=cfg.train.seed + args.stage * FIG11_STAGE_SEED_STRIDE)
    print(f"stage {args.stage}: {line.get('env_steps', 0)} env steps")


def plot_fig11(populations: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(populations), figsize=(5.5 * len(populations), 4), dpi=120, squeeze=False)
    for ax, pop in zip(axes[0], populations):
        x = np.array([p["env_steps"] for p in pop["probes"]], float) / 1e6
        for group, label in (("turn", "turns (obs[0] = +1)"), ("straight", "straight (obs[0] = -1)")):
            mean = np.array([p[group]["mean"] for p in pop["probes"]], float)
            std = np.array([p[group]["std"] for p in pop["probes"]], float)
            (line,) = ax.plot(x, mean, marker="o", markersize=3, label=label)
            ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_ylim(-1.05, 1.05)
        ax.axhline(0, color="grey", linewidth=0.6)
        ax.set_title(f"population {pop['seed']} (seed {pop['seed']})")
        ax.set_xlabel("env steps (millions)")
        ax.set_ylabel("message (CC=1), greedy probe\non an approach cell")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 11: the Traffic car's message by turn intent over training")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def fig11(args) -> int:
    if args.env != "traffic":
        raise SystemExit("fig11 is the Traffic protocol: --env traffic")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    logs = args.out / "logs"
    say(f"fig11 on traffic: {len(seeds)} populations x {args.stages} stages, {args.jobs} at a time")
    results, failures = run_all([lambda s=s: population(s, args, args.stages, logs) for s in seeds], args.jobs,
                                lambda r: f"population {r['seed']}: {len(r['probes'])} snapshots probed")
    if not results:
        return 1
    plot_fig11(results, args.out / "fig11.png")
    write_json(args.out / "fig11.json", {"figure": "fig11", "env": "traffic", "comm_channels": FIG11_CC,
                                          "stages": args.stages, "budget_flags": list(budget_flags(args)),
                                          "probe_episodes": args.episodes or PROBE_EPISODES,
                                          "populations": results, "failures": failures})
    say(f"wrote {args.out / 'fig11.png'} and {args.out / 'fig11.json'}")
    for pop in results:
        last = pop["probes"][-1]
        say(f"population {pop['seed']}: at {last['env_steps']:,} env steps the message is "
            f"{last['turn']['mean']:+.3f} ± {last['turn']['std']:.3f} turning, "
            f"{last['straight']['mean']:+.3f} ± {last['straight']['std']:.3f} straight")
    return 1 if failures else 0


# --- command line -----------------------------------------------------------------------------

def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("figure", choices=("fig10", "fig11", "fig14"))
    ap.add_argument("--env", choices=preset_names(), default=None,
                    help="the preset to reproduce on (fig11: traffic, its default)")
    ap.add_argument("--seeds", type=int, default=None,
                    help="K seeds from --first-seed on (default 3; fig11: 2 populations)")
    ap.add_argument("--first-seed", type=int, default=1,
                    help="the first seed (fig11: more populations beside earlier ones)")
    ap.add_argument("--max-time", type=float, default=None, help="seconds of training per run (fig11: per population)")
    ap.add_argument("--max-steps", type=int, default=None, help="env steps per run (fig11: per population)")
    ap.add_argument("--out", type=Path, default=Path("runs/reproduce"))
    ap.add_argument("--episodes", type=int, default=None,
                    help=f"eval episodes per run, greedy and sampled each (default {EVAL_EPISODES}; "
                         f"fig11: probe episodes, {PROBE_EPISODES})")
    ap.add_argument("--jobs", type=int, default=1, help="trainings at once (each uses 3 processes)")
    ap.add_argument("--cc", type=int, nargs="+", default=list(FIG10_CC), help="fig10: the CC values")
    ap.add_argument("--variants", nargs="+", default=None, metavar="KEY",
                    help=f"fig14: only these variants, of {' '.join(FIG14_KEYS)} (default: all)")
    ap.add_argument("--stages", type=int, default=10, help="fig11: snapshots per population")
    ap.add_argument("--x", choices=("episodes", "env_steps", "time"), default="episodes",
                    help="fig10/fig14 figure axis (the paper's: training episodes)")
    ap.add_argument("--log-interval", type=float, default=None,
                    help="seconds between metrics lines of every run (default: the trainer's, 5)")
    ap.add_argument("--in-process", action="store_true",
                    help="fig10/fig14: train with `a3c2 train --in-process` (threads, no Zenoh)")
    args = ap.parse_args(argv)
    args.env = args.env or ("traffic" if args.figure == "fig11" else "hidden-reward")
    args.seeds = args.seeds or (FIG11_SEEDS if args.figure == "fig11" else 3)
    if args.seeds < 1 or args.jobs < 1 or args.stages < 1 or (args.episodes is not None and args.episodes < 1):
        ap.error("--seeds, --jobs, --stages and --episodes must be >= 1")
    if args.variants is not None:
        unknown = [v for v in args.variants if v not in FIG14_KEYS]
        if args.figure != "fig14" or unknown:
            ap.error(f"--variants is for fig14 and takes {' '.join(FIG14_KEYS)}"
                     + (f", not {' '.join(unknown)}" if unknown else ""))
    return args


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["resume-stage"]:
        resume_stage(argv[1:])
        return 0
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.figure == "fig11":
        return fig11(args)
    return figure(args.figure, args, chosen_variants(args))


def chosen_variants(args) -> list[Variant]:
    """fig10: one variant per --cc value; fig14: the paper's six, or those --variants names."""
    if args.figure == "fig10":
        return fig10_variants(args.cc)
    return [v for v in fig14_variants(args.env) if args.variants is None or v.key in args.variants]


if __name__ == "__main__":
    sys.exit(main())
