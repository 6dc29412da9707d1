"""The reference bounds of every preset as a record: ``docs/results/bounds.json``.

For each preset, ``a3c2 bounds --preset P --episodes N --seed 12345 --json`` (the random policy,
the scripted team where the env has one, the oracle), counted as ``a3c2 eval`` counts. The record
holds the command, the commit, the date, the machine id (docs/RESULTS.md, "Machines") and every
number the command printed; ``python -m a3c2.tools.results`` renders the docs' tables from it.

    python benchmarks/bounds_record.py --machine epyc-2c --out docs/results/bounds.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from a3c2.config import preset_names
from a3c2.tools.results import provenance

A3C2 = [sys.executable, "-m", "a3c2"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=preset_names(), choices=preset_names())
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--machine", required=True, help="the machine's id in docs/RESULTS.md, 'Machines'")
    ap.add_argument("--out", type=Path, default=Path("docs/results/bounds.json"))
    args = ap.parse_args()
    command = f"a3c2 bounds --preset P --episodes {args.episodes} --seed {args.seed} --json"
    record = {"name": "bounds", "what": "the random policy, the scripted team and the oracle of every preset",
              "command": command, **provenance(args.machine), "episodes": args.episodes, "presets": {}}
    for preset in args.presets:
        out = subprocess.run([*A3C2, "bounds", "--preset", preset, "--episodes", str(args.episodes),
                              "--seed", str(args.seed), "--json"], check=True, capture_output=True, text=True).stdout
        record["presets"][preset] = json.loads(out)
        print(preset, {k: round(v["return_mean"], 2) for k, v in record["presets"][preset].items()}, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
