"""Figures drawn from the records alone (docs/results/*.json): what the result tables hold, as a
picture that any clone can draw again.

A record may declare ``figures``: ``{NAME: spec}``, drawn to ``docs/figures/NAME.png``. A spec has
a ``title``, ``entries`` (``{"group": "RECORD.GROUP", "label": ...}``, one column each, in order),
``panels`` (one axis each: ``quantity``, the key a group's runs or ``recorded`` hold; ``ylabel``
in words; optional ``bounds``, ``[{"preset", "policy", "key"}]`` read from bounds.json, or
``{"label", "value", "source"}`` for a published number; ``lower_is_better``; ``scale``:
``linear`` or ``symlog``), and an optional ``note`` printed under the axes.

Each column shows every run's value as a dot and their mean with a bar of one standard error;
a group that kept only a mean ± std (``recorded``) shows that mean as a hollow square with a
bar of one standard deviation, and the legend says so.

    python -m a3c2.tools.results_figures            # draw every declared figure
    python -m a3c2.tools.results_figures --only fig14-navigation --out-dir /tmp/figs
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from pathlib import Path

from a3c2.tools.results import ROOT, _mean, _std, load_records, quantity, resolve

FIGURES = Path("docs/figures")
BOUND_STYLES = {"random": ("grey", ":"), "scripted": ("tab:green", "--"), "oracle": ("black", "--")}


def declared_figures(records: dict[str, dict]) -> dict[str, dict]:
    """Every figure the records declare, by name; a name declared twice is an error."""
    found: dict[str, dict] = {}
    for rname, rec in records.items():
        for name, spec in rec.get("figures", {}).items():
            if name in found:
                raise ValueError(f"figure {name!r} is declared twice (record {rname})")
            found[name] = spec
    return found


def column(entry: dict, key: str, records: dict[str, dict]) -> dict:
    """One entry's values of ``key``: {"values": [...]} per run, or the recorded {"mean", "std"}."""
    group = resolve(entry["group"], {}, records)
    q = quantity(group, key)
    if "values" not in q and "mean" not in q:
        raise KeyError(f"{entry['group']}: {key!r} is recorded only as a range")
    return q


def bound(spec: dict, key: str, records: dict[str, dict]) -> tuple[str, float]:
    """A reference line: a policy of bounds.json, or a published value with its source."""
    if "value" in spec:
        return spec["label"], float(spec["value"])
    by = records["bounds"]["presets"][spec["preset"]][spec["policy"]]
    return spec.get("label", spec["policy"]), float(by[spec.get("key", key)])


def mean_and_bar(q: dict) -> tuple[float, float, bool]:
    """The mean, its bar (se over runs, else the recorded std) and whether runs were kept."""
    vals = q.get("values")
    if vals:
        se = _std(vals) / math.sqrt(len(vals)) if len(vals) > 1 else 0.0
        return _mean(vals), se, True
    return float(q["mean"]), float(q.get("std", 0.0)), False


def draw_panel(ax, panel: dict, entries: list[dict], records: dict[str, dict]) -> None:
    key = panel["quantity"]
    hollow = dotted = False
    for i, entry in enumerate(entries):
        q = column(entry, key, records)
        mean, bar, per_run = mean_and_bar(q)
        dotted |= per_run
        if per_run:
            vals = q["values"]
            offsets = [(k - (len(vals) - 1) / 2) * 0.06 for k in range(len(vals))]
            ax.scatter([i + o for o in offsets], vals, s=14, color="tab:blue", alpha=0.55, zorder=3)
            ax.errorbar(i, mean, yerr=bar, fmt="_", color="black", markersize=18, capsize=4, zorder=4)
        else:
            hollow = True
            ax.errorbar(i, mean, yerr=bar, fmt="s", mfc="none", color="black", capsize=4, zorder=4)
    for b in panel.get("bounds", []):
        label, value = bound(b, key, records)
        color, style = BOUND_STYLES.get(b.get("policy", ""), ("tab:red", "-."))
        ax.axhline(value, color=color, linestyle=style, linewidth=1, label=f"{label} ({value:.3g})")
    ax.set_xticks(range(len(entries)), [e["label"] for e in entries], rotation=20, ha="right")
    ax.set_xlim(-0.6, len(entries) - 0.4)
    ylabel = panel["ylabel"] + ("\n(lower is better)" if panel.get("lower_is_better") else "")
    ax.set_ylabel(ylabel)
    if panel.get("scale") == "symlog":
        ax.set_yscale("symlog", linthresh=panel.get("linthresh", 10.0))
    ax.grid(axis="y", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if hollow:
        from matplotlib.lines import Line2D
        handles.append(Line2D([], [], marker="s", mfc="none", color="black", linestyle="none"))
        labels.append("mean ± std as recorded (runs not kept)")
    if dotted:
        handles.insert(0, ax.scatter([], [], s=14, color="tab:blue", alpha=0.55))
        labels.insert(0, "one run; bar: mean ± se")
    ax.legend(handles, labels, fontsize=7, loc="best")


def draw(spec: dict, records: dict[str, dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # headless: no display is needed or used
    import matplotlib.pyplot as plt

    panels = spec["panels"]
    width = max(4.0, 0.6 * len(spec["entries"]) + 1.6)
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), 4.2), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        draw_panel(ax, panel, spec["entries"], records)
    # about 11 characters of an 11-point title fit an inch of figure
    fig.suptitle(textwrap.fill(spec["title"], int(11 * width * len(panels))), fontsize=11)
    if spec.get("note"):
        fig.text(0.5, 0.01, spec["note"], ha="center", fontsize=7, wrap=True)
    fig.tight_layout(rect=(0, 0.05 if spec.get("note") else 0, 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="draw the figures the records under docs/results declare")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these figures, not every one")
    ap.add_argument("--out-dir", type=Path, default=ROOT / FIGURES)
    args = ap.parse_args(argv)
    records = load_records()
    figures = declared_figures(records)
    unknown = sorted(set(args.only or ()) - set(figures))
    if unknown:
        print(f"error: no record declares the figure(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    for name in args.only or figures:
        draw(figures[name], records, args.out_dir / f"{name}.png")
        print(f"drew {args.out_dir / f'{name}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
