"""A finished ``a3c2 train`` run taken into a sweep (``fig12.py --adopt``) in place of training the
same configuration again: the sweep's own command must give exactly the config the run trained
with, field by field, except its log cadence, so an adopted run is a run the sweep would have made.

The copy keeps the run's config.json, metrics.jsonl and checkpoint; its result.json says where it
came from and that its wall time is the run's own (from its metrics), which may have shared the
machine with other work.

    python benchmarks/adopt_run.py docs/runs/hidden-reward-preset/gru-s1 -- \
        a3c2 train --preset hidden-reward --seed 1 --out X
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from a3c2.cli.options import config_from_options
from a3c2.cli.train import train
from a3c2.config import Config

# Fields that change how often a run logs, not what it learns.
IGNORED = {("train", "log_interval")}
# ``a3c2 train`` parameters that say where a run goes and what it shows, not what it trains.
RUN_ONLY = ("out", "progress", "in_process")


def config_of_command(command: list[str]) -> dict:
    """The config.json an ``a3c2 train`` command line would write, built without training."""
    args = command[command.index("train") + 1:]
    params = {k: v for k, v in train.make_context("train", args).params.items() if k not in RUN_ONLY}
    cfg = config_from_options(params.pop("preset"), params.pop("env_args"), params, params.pop("env_name"),
                              params.pop("config_file"))
    return cfg.to_dict()


def differences(want: dict, have: dict) -> list[str]:
    """``section.field`` of every field in which two config dicts differ (IGNORED aside); ``have``
    read as the project reads a run's config.json (a field added since has its default)."""
    have = Config.from_dict(have).to_dict()
    out = []
    for section in sorted(set(want) | set(have)):
        a, b = want.get(section), have.get(section)
        if not isinstance(a, dict) or not isinstance(b, dict):
            if a != b:
                out.append(section)
            continue
        out += [f"{section}.{k}" for k in sorted(set(a) | set(b))
                if (section, k) not in IGNORED and a.get(k) != b.get(k)]
    return out


def training_seconds(run_dir: Path) -> float:
    """The run's own training time: the last metrics line's clock."""
    lines = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip()]
    return float(lines[-1]["time"])


def copy_run(source: Path, target: Path) -> None:
    target.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "metrics.jsonl"):
        shutil.copy2(source / name, target / name)
    shutil.copytree(source / "checkpoint", target / "checkpoint", dirs_exist_ok=True)


def main(argv=None) -> int:
    """``adopt_run.py RUN -- a3c2 train ...``: whether RUN trained with the config the command gives."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("run", type=Path)
    parser.add_argument("command", nargs=argparse.REMAINDER, help="an `a3c2 train` command line, after --")
    args = parser.parse_args(argv)
    command = [c for c in args.command if c != "--"]
    if "train" not in command:
        parser.error("give an `a3c2 train ...` command after --")
    diff = differences(config_of_command(command), json.loads((args.run / "config.json").read_text()))
    print("the same config" if not diff else "differs in " + ", ".join(diff))
    return 1 if diff else 0


if __name__ == "__main__":
    raise SystemExit(main())
