"""A BenchMARL baseline on one of our environments, logged as an a3c2 run (config.json, metrics.jsonl).

    python benchmarks/baselines.py mappo --env hidden-reward --max-steps 200000 --seed 1 --out runs/mappo-hr
    python benchmarks/baselines.py qmix --env traffic --env-arg step_limit=200 --max-steps 100000 \\
        --seed 1 --out runs/qmix-traffic --set experiment.lr=1e-3

Algorithms: mappo, ippo, qmix, vdn, maddpg, iddpg; ``--model gru`` gives each a recurrent layer. Needs the "baselines"
extra in a venv of its own (a3c2/baselines/__init__.py says how, and how each environment is adapted);
``a3c2 plot A3C2_RUN BASELINE_RUN... --out fig.png`` overlays the curves.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _pairs(items: list[str], flag: str) -> dict:
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"error: {flag} needs KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algorithm", help="mappo, ippo, qmix, vdn, maddpg or iddpg")
    parser.add_argument("--env", required=True, help="an environment name (a3c2 envs)")
    parser.add_argument("--env-arg", action="append", default=[], metavar="K=V",
                        help="an argument of the environment (JSON value, else a string); repeatable")
    parser.add_argument("--max-steps", type=int, required=True, help="env-step budget")
    parser.add_argument("--max-time", type=float, default=0.0,
                        help="seconds after which the run stops at the end of a batch (0: no limit)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="run directory to write")
    parser.add_argument("--log-interval", type=float, default=5.0, help="seconds between metrics lines")
    parser.add_argument("--model", default="mlp", help="mlp, or gru (a recurrent layer before the MLP)")
    parser.add_argument("--route", default=None,
                        help="batched (one TorchRL env of B copies; the default where the env has a native core) "
                             "or pettingzoo (TorchRL's PettingZooWrapper, one copy per env)")
    parser.add_argument("--eval-episodes", type=int, default=0,
                        help="after training, episodes of the policy without exploration (as a3c2 eval "
                             "measures a checkpoint), written to OUT/eval.json; 0: none")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=V",
                        help="a BenchMARL config field (experiment., algorithm. or model.); repeatable")
    args = parser.parse_args(argv)

    from a3c2.baselines.runner import BaselineError, BaselineRun, run_baseline

    run = BaselineRun(algorithm=args.algorithm.lower(), env=args.env, max_steps=args.max_steps, seed=args.seed,
                      out=args.out, env_kwargs=_pairs(args.env_arg, "--env-arg"),
                      log_interval=args.log_interval, overrides=_pairs(args.set, "--set"),
                      model=args.model, route=args.route, max_time=args.max_time,
                      eval_episodes=args.eval_episodes)
    try:
        line = run_baseline(run)
    except BaselineError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
