"""Sample efficiency and wall time to a return, for rollout configurations of one preset.

Each configuration (B envs per worker, t_max, lr; optionally K, N and W below) is trained with
real ``a3c2 train`` runs (a server and W worker processes, 2 unless given, one seed after another,
nothing else running), each for ``--seconds``. From every run's metrics.jsonl (``--log-interval`` windows) it reads:

- the env steps and seconds at which the sampled training return (the window's mean over its
  finished episodes) first reaches each of ``--targets``;
- the return at 30, 60, 120 and 180 s (the last window that ended by then);
- the median env-steps/s over the windows after the first.

Medians over seeds are printed as a markdown table and written with every run's numbers to
``OUT/sample_efficiency.json``. ``--reference FILE`` adds the reference implementation's row
from a side-by-side anchor file (``env_steps_to_first_reach_return``, ``return_at_wall_s``,
``env_steps_per_s_aggregate`` of each of its runs), so the table compares like with like.

    python benchmarks/sample_efficiency.py --configs 64x25@1e-3 32x5@3e-3 160x1@3e-3 \\
        --seeds 1 2 3 --seconds 60 --out /tmp/se --plot /tmp/se/curves.png

``--plot FILE`` draws the return against env steps and against wall time (each configuration's
mean over seeds, the reference's curve from ``--reference``); ``--plot-only`` draws the runs
already in ``--out`` without training.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

A3C2 = [sys.executable, "-m", "a3c2"]
CHECK_TIMES = (30, 60, 120, 180)


@dataclass(frozen=True)
class RolloutConfig:
    envs: int
    t_max: int
    lr: float
    accumulate: int = 1  # rollouts summed into one push (``--accumulate``)
    coalesce: int = 1  # queued pushes the server applies as one step (``--coalesce``)
    workers: int = 2  # worker processes (``--workers``)

    @classmethod
    def parse(cls, text: str) -> "RolloutConfig":
        """``BxT@LR``, then optionally ``+aK`` (accumulate K), ``+cN`` (coalesce N) and ``+wW`` (W workers,
        default 2): ``32x5@3e-3+a4``, ``16x6@4e-3+w8+c8``."""
        try:
            head, *options = text.split("+")
            shape, lr = head.split("@")
            b, t = shape.split("x")
            extra = {"a": 1, "c": 1, "w": 2}
            for option in options:
                if option[:1] not in extra:
                    raise ValueError(option)
                extra[option[0]] = int(option[1:])
            return cls(int(b), int(t), float(lr), extra["a"], extra["c"], extra["w"])
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not BxT@LR[+aK][+cN][+wW] (e.g. 32x5@3e-3+a4)") from None

    @property
    def key(self) -> str:
        extra = f"+a{self.accumulate}" if self.accumulate != 1 else ""
        extra += f"+c{self.coalesce}" if self.coalesce != 1 else ""
        extra += f"+w{self.workers}" if self.workers != 2 else ""
        return f"{self.envs}x{self.t_max}@{self.lr:g}{extra}"

    def flags(self) -> list[str]:
        return ["--envs-per-worker", str(self.envs), "--t-max", str(self.t_max), "--lr", str(self.lr),
                "--accumulate", str(self.accumulate), "--coalesce", str(self.coalesce), "--workers", str(self.workers)]


def train(preset: str, cfg: RolloutConfig, seed: int, seconds: float, interval: float, out: Path) -> list[dict]:
    run_dir = out / f"{cfg.key}-s{seed}"
    cmd = [*A3C2, "train", "--preset", preset, *cfg.flags(), "--max-time", str(seconds), "--max-steps", str(10**12),
           "--log-interval", str(interval), "--seed", str(seed), "--out", str(run_dir), "--no-progress"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]


def first_reach(lines: list[dict], target: float) -> dict | None:
    for line in lines:
        if line.get("return_mean") is not None and line["return_mean"] >= target:
            return {"env_steps": line["env_steps"], "seconds": line["time"]}
    return None


def return_at(lines: list[dict], seconds: float) -> float | None:
    """The return of the last window that ended by ``seconds`` (None if the run stopped before)."""
    if not lines or lines[-1]["time"] < seconds - 1.0:
        return None
    done = [line["return_mean"] for line in lines if line["time"] <= seconds and line.get("return_mean") is not None]
    return done[-1] if done else None


def measure(lines: list[dict], targets: list[float]) -> dict:
    rates = [line["env_steps_per_s"] for line in lines[2:] if line.get("env_steps_per_s")]
    return {
        "reach": {str(t): first_reach(lines, t) for t in targets},
        "return_at_s": {str(s): return_at(lines, s) for s in CHECK_TIMES},
        "env_steps_per_s": statistics.median(rates) if rates else None,
        "env_steps": lines[-1]["env_steps"],
        # worker pushes per Adam step over the run (above 1 where the server coalesced)
        "pushes_per_step": lines[-1].get("updates", 0) / max(lines[-1].get("version", 0), 1),
    }


def median_of(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def summarize(runs: list[dict], targets: list[float]) -> dict:
    """Medians over seeds; a target some seed never reached is reported with how many did."""
    row = {"env_steps_per_s": median_of(r["env_steps_per_s"] for r in runs),
           "pushes_per_step": median_of(r.get("pushes_per_step") for r in runs)}
    for t in targets:
        hits = [r["reach"][str(t)] for r in runs if r["reach"][str(t)] is not None]
        row[f"steps_to_{t:g}"] = median_of(h["env_steps"] for h in hits) if len(hits) == len(runs) else None
        row[f"seconds_to_{t:g}"] = median_of(h["seconds"] for h in hits) if len(hits) == len(runs) else None
        row[f"reached_{t:g}"] = f"{len(hits)}/{len(runs)}"
    for s in CHECK_TIMES:
        row[f"return_at_{s}"] = median_of(r["return_at_s"][str(s)] for r in runs)
    return row


def reference_row(path: Path, targets: list[float]) -> dict:
    """The reference's medians over its side-by-side runs, in this table's columns."""
    runs = json.loads(path.read_text())["peer"].values()
    row = {"env_steps_per_s": median_of(r.get("env_steps_per_s_aggregate") for r in runs)}
    for t in targets:
        steps = [r.get("env_steps_to_first_reach_return", {}).get(f"{t:g}") for r in runs]
        row[f"steps_to_{t:g}"] = median_of(steps) if all(s is not None for s in steps) else None
        row[f"seconds_to_{t:g}"] = None
        row[f"reached_{t:g}"] = f"{sum(s is not None for s in steps)}/{len(steps)}"
    for s in CHECK_TIMES:
        row[f"return_at_{s}"] = median_of((r.get("return_at_wall_s", {}).get(str(s)) or {}).get("mean") for r in runs)
    return row


def fmt(value, kind: str) -> str:
    if value is None:
        return "-"
    if kind == "steps":
        return f"{value / 1000:.0f}k"
    if kind == "rate":
        return f"{value / 1000:.1f}k"
    if kind == "r2":
        return f"{value:.2f}"
    return f"{value:.1f}"


def markdown(rows: dict[str, dict], targets: list[float]) -> str:
    head = ["config (BxT@lr)", "env-steps/s", "pushes a step"]
    head += [f"env steps to {t:g}" for t in targets] + [f"s to {t:g}" for t in targets]
    head += [f"return at {s} s" for s in CHECK_TIMES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, row in rows.items():
        cells = [key, fmt(row["env_steps_per_s"], "rate"), fmt(row.get("pushes_per_step"), "r2")]
        cells += [f"{fmt(row[f'steps_to_{t:g}'], 'steps')} ({row[f'reached_{t:g}']})" for t in targets]
        cells += [fmt(row[f"seconds_to_{t:g}"], "s") for t in targets]
        cells += [fmt(row[f"return_at_{s}"], "r") for s in CHECK_TIMES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reference_curves(path: Path) -> dict[str, list[tuple[float, float]]]:
    """The reference's return against env steps (its 5k-step windows) and against wall time (its
    20 s bins, drawn at their centres), from its first run in the anchor file."""
    run = next(iter(json.loads(path.read_text())["peer"].values()))
    return {"env_steps": [(float(x), float(y)) for x, y in run.get("return_curve_5k_env_step_windows", [])],
            "time": [(20.0 * k + 10.0, float(y)) for k, y in enumerate(run.get("return_20s_bins", []))]}


def plot_curves(out_png: Path, groups: dict[str, list[Path]], reference: Path | None) -> None:
    """Two panels, the training return against env steps and against wall time (log axes, so the
    reference's 100 s and our seconds fit one figure): each configuration's mean over seeds with a
    band of one standard deviation, and the reference's curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from a3c2.tools.learning_curves import Group, load_run

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), dpi=120)
    ref = reference_curves(reference) if reference else {}
    for ax, x in zip(axes, ("env_steps", "time")):
        for key, dirs in groups.items():
            grid, mean, std = Group(key, [load_run(d) for d in dirs]).curve(x, "return_mean")
            keep = grid > 0
            (line,) = ax.plot(grid[keep], mean[keep], label=key, linewidth=1.5)
            ax.fill_between(grid[keep], (mean - std)[keep], (mean + std)[keep], color=line.get_color(),
                            alpha=0.15, linewidth=0)
        if ref.get(x):
            xs, ys = zip(*ref[x])
            ax.plot(xs, ys, "k--", marker="o", markersize=3, label="reference (2 threads)")
        ax.axhline(20, color="grey", linewidth=0.7)
        ax.set_xscale("log")
        ax.set_xlabel("env steps (log scale)" if x == "env_steps" else "wall time (s, log scale)")
        ax.set_ylabel("training return, sampled actions")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle("hidden-reward, CC = 20: return against env steps and wall time (BxT@lr, 2 workers)")
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="hidden-reward")
    ap.add_argument("--configs", type=RolloutConfig.parse, nargs="+", required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--log-interval", type=float, default=0.25)
    ap.add_argument("--targets", type=float, nargs="+", default=[10.0, 20.0, 25.0])
    ap.add_argument("--reference", type=Path, help="side-by-side anchor json of the reference's runs")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--plot", type=Path, help="also draw the curves into this .png")
    ap.add_argument("--plot-only", action="store_true", help="draw the runs already in --out, train nothing")
    args = ap.parse_args(argv)
    run_dirs = {cfg.key: [args.out / f"{cfg.key}-s{seed}" for seed in args.seeds] for cfg in args.configs}
    if args.plot_only:
        plot_curves(args.plot or args.out / "sample_efficiency.png", run_dirs, args.reference)
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    results, rows = {}, {}
    if args.reference:
        rows["reference"] = reference_row(args.reference, args.targets)
    for cfg in args.configs:
        runs = []
        for seed in args.seeds:
            start = time.monotonic()
            run = measure(train(args.preset, cfg, seed, args.seconds, args.log_interval, args.out), args.targets)
            run.update(seed=seed, wall_s=time.monotonic() - start)
            print(json.dumps({"config": cfg.key, **run}), flush=True)
            runs.append(run)
        results[cfg.key] = runs
        rows[cfg.key] = summarize(runs, args.targets)
    (args.out / "sample_efficiency.json").write_text(json.dumps({"runs": results, "medians": rows}, indent=2))
    print(markdown(rows, args.targets))
    if args.plot:
        plot_curves(args.plot, run_dirs, args.reference)
    return 0


if __name__ == "__main__":
    sys.exit(main())
