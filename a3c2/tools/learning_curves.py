"""Learning curves from run directories: read metrics.jsonl, group seeds, mean and std, draw
(docs/INTERNALS.md, "a3c2/tools/learning_curves.py")."""

from __future__ import annotations

import functools
import json
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import envs
from a3c2.algo.env_shape import EnvShape
from a3c2.config import Config, ConfigError, dotted_fields

X_AXES = {"env_steps": "env steps (millions)", "episodes": "episodes (thousands)", "time": "wall time (s)"}
X_SCALE = {"env_steps": 1e6, "episodes": 1e3, "time": 1.0}  # the x axis in the unit its label names
LEGEND_INSIDE_MAX = 6
# The y axis in words: every curve is read from the training episodes, whose actions are sampled.
METRIC_WORDS = {
    "return_mean": "training return", "env/min_dist_sum": "distance sum to the landmarks, per step",
    "env/final_min_dist_sum": "distance sum to the landmarks, last step", "env/collisions": "touching pairs an episode",
    "env/crashes": "crashes an episode", "env/touches": "prey touches an episode", "env/final_dist": "final distance",
    "env/found": "share of episodes the cell is found", "env/covered": "beacons covered at the end",
    "env/prey_captured": "prey caught an episode",
}


def metric_label(metric: str) -> str:
    """A metric's axis label in words, saying that the training episodes sample their actions."""
    return METRIC_WORDS.get(metric, metric.removeprefix("env/").replace("_", " ")) + ", sampled actions"


def default_title(groups: list[Group]) -> str:
    """The preset the first run trained (and its environment), else the environment."""
    config = groups[0].runs[0].config
    env = config.get("env", {}).get("name", "")
    preset = config.get("preset")
    return f"preset {preset}" + (f" ({env})" if env and env != preset else "") if preset else env
SHORT_NAMES = {"model.comm_channels": "CC"}  # in a label; any other field is the last part of its name


class CurveError(ValueError):
    """A run directory or metric the user named cannot be plotted (one line, exit code 2)."""


@dataclass
class Run:
    path: Path
    config: dict
    lines: list[dict]

    def series(self, x: str, metric: str) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) over the logging intervals that report ``metric`` as a finite number."""
        pairs = [(line[x], line[metric]) for line in self.lines
                 if isinstance(line.get(metric), (int, float)) and np.isfinite(line[metric]) and x in line]
        if not pairs:
            raise CurveError(f"{self.path}: no metrics line reports {metric!r}; "
                             f"it has {', '.join(sorted(self.metric_names()))}")
        xs, ys = map(np.asarray, zip(*pairs))
        return xs.astype(float), ys.astype(float)

    def metric_names(self) -> set[str]:
        return {k for line in self.lines for k, v in line.items() if isinstance(v, (int, float))}


@dataclass
class Group:
    label: str
    runs: list[Run] = field(default_factory=list)

    def curve(self, x: str, metric: str, points: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(grid, mean over seeds, std over seeds) on the x range that every run covers."""
        series = [run.series(x, metric) for run in self.runs]
        if len(series) == 1:
            xs, ys = series[0]
            return xs, ys, np.zeros_like(ys)
        lo, hi = max(s[0][0] for s in series), min(s[0][-1] for s in series)
        if hi <= lo:
            raise CurveError(f"the runs of {self.label!r} share no range of {x}")
        grid = np.linspace(lo, hi, points)
        values = np.stack([np.interp(grid, xs, ys) for xs, ys in series])
        return grid, values.mean(axis=0), values.std(axis=0)


def load_run(path: Path) -> Run:
    config_file, metrics_file = path / "config.json", path / "metrics.jsonl"
    if not config_file.is_file() or not metrics_file.is_file():
        raise CurveError(f"{path} is not a run directory (it needs config.json and metrics.jsonl)")
    try:
        config = json.loads(config_file.read_text())
        lines = [json.loads(line) for line in metrics_file.read_text().splitlines() if line.strip()]
    except json.JSONDecodeError as e:
        raise CurveError(f"{path}: unreadable run file ({e})") from None
    return Run(path, config, lines)


# Model fields that only shape a Box action's head: a run of a discrete env ignores them, so a run
# written before one existed (action_dist read as "gaussian") is the same curve as today's ("auto").
BOX_ONLY = ("action_dist", "action_squash", "action_log_std")


@functools.lru_cache(maxsize=None)
def _has_box_action(env_name: str, env_kwargs_json: str) -> bool:
    """Whether that env has a Box action; an env that cannot be built here is taken to have one."""
    try:
        with closing(envs.make_vec(env_name, 1, seed=0, **json.loads(env_kwargs_json))) as vec:
            return any(EnvShape.of(vec).continuous)
    except Exception:  # an imported env that is not installed here, or arguments it refuses
        return True


def _without_seed(config: dict) -> str:
    """What a curve's runs share: the config with every field a3c2 has filled in (a run written
    before a field existed had its default), less the seed and the time limit, which only says
    when a run stopped (a run stopped early shortens the curve: it covers what every run covers),
    and less the Box-only fields where the env has no Box action."""
    try:
        cfg = Config.from_dict(config)
        trimmed = cfg.to_dict()
        if not _has_box_action(cfg.env.name, json.dumps(cfg.env.kwargs, sort_keys=True)):
            for field_name in BOX_ONLY:
                trimmed["model"].pop(field_name, None)
    except (ConfigError, TypeError, ValueError, KeyError):  # not an a3c2 run (a baseline's config)
        trimmed = json.loads(json.dumps(config))
    for field_name in ("seed", "max_time"):
        trimmed.get("train", {}).pop(field_name, None)
    return json.dumps(trimmed, sort_keys=True)


def group_runs(runs: list[Run], labels: list[str] | None = None) -> list[Group]:
    """Runs that differ only by seed, in order of first appearance; labelled by what sets them apart."""
    groups: dict[str, Group] = {}
    for run in runs:
        groups.setdefault(_without_seed(run.config), Group(label="")).runs.append(run)
    result = list(groups.values())
    if labels and len(labels) != len(result):
        raise CurveError(f"{len(labels)} --label for {len(result)} curves (runs that differ only by seed "
                         "are one curve)")
    for group, label in zip(result, labels or _distinguishing_labels([g.runs[0].config for g in result])):
        group.label = label + run_count(group.runs)
    return result


def run_count(runs: list[Run]) -> str:
    """The count in a curve's label: "(3 seeds)", or "(9 runs, 4 seeds)" where runs repeat a seed
    (the workers' asynchrony makes them differ); nothing for one run."""
    if len(runs) < 2:
        return ""
    seeds = len({json.dumps(run.config.get("train", {}).get("seed")) for run in runs})
    return f" ({len(runs)} seeds)" if seeds == len(runs) else f" ({len(runs)} runs, {seeds} seeds)"


def _distinguishing_labels(configs: list[dict]) -> list[str]:
    """Each config's preset plus the fields (seed aside) whose values differ between the configs."""
    flats = [dotted_fields(c, whole=("kwargs",)) for c in configs]
    keys = sorted({k for f in flats for k in f} - {"train.seed"})
    differing = [k for k in keys if len({json.dumps(f.get(k)) for f in flats}) > 1 and k != "preset"]
    labels = []
    for config, flat in zip(configs, flats):
        parts = [f"{SHORT_NAMES.get(k, k.split('.')[-1])}={flat.get(k)}" for k in differing]
        labels.append(" ".join([config.get("preset", "run")] + parts))
    return labels


def draw_groups(groups: list[Group], x: str, metric: str, title: str | None = None,
                bounds: dict[str, float] | None = None, ylim: tuple[float, float] | None = None):
    """A matplotlib figure of every group's curve and horizontal reference lines ``bounds``;
    ``ylim`` fixes the y range (a curve that ends near 0 after starting far above it)."""
    import matplotlib

    matplotlib.use("Agg")  # headless: no display is needed or used
    import matplotlib.pyplot as plt

    # Past this many curves a legend inside the axes hides some of them: it goes beside the axes.
    outside = len(groups) > LEGEND_INSIDE_MAX
    fig, ax = plt.subplots(figsize=(10 if outside else 7, 4.5), dpi=120)
    for group in groups:
        grid, mean, std = group.curve(x, metric)
        grid = grid / X_SCALE[x]
        (line,) = ax.plot(grid, mean, label=group.label, linewidth=1.6)
        if len(group.runs) > 1:
            ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
    for name, value in (bounds or {}).items():
        if ylim is not None and not ylim[0] <= value <= ylim[1]:
            continue  # a label drawn outside the axes would float over the title
        ax.axhline(value, linestyle="--", linewidth=1, color="grey")
        ax.annotate(name, (1.0, value), xycoords=("axes fraction", "data"), ha="right", va="bottom",
                    fontsize=8, color="dimgrey")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel(metric_label(metric))
    ax.ticklabel_format(axis="both", style="plain", useOffset=False)  # no "1e7" above an axis
    ax.set_title(title or default_title(groups))
    ax.grid(alpha=0.3)
    if outside:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    else:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_groups(groups: list[Group], x: str, metric: str, out: Path, title: str | None = None,
                bounds: dict[str, float] | None = None, ylim: tuple[float, float] | None = None) -> None:
    """``draw_groups`` into the file ``out`` (its suffix picks the format)."""
    fig = draw_groups(groups, x, metric, title, bounds, ylim)
    import matplotlib.pyplot as plt  # after draw_groups has chosen the headless backend

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
