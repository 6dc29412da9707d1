"""Throughput of an environment given by import path, in the generic vectorized form.

``envs.vector.ParallelVecEnv`` steps its B copies one after the other in Python (a dict per copy
and step), so its rate is the env's own step rate, whatever B; a native ``envs.core.BatchedCore``
steps all copies as arrays. This measures both forms side by side (CPU time of this process, so
another job on the machine slows it less):

    python benchmarks/own_env_throughput.py --env relay:Relay --envs 32
    python benchmarks/own_env_throughput.py --env pettingzoo.sisl.pursuit_v6:parallel_env --envs 32
"""

from __future__ import annotations

import argparse
import json

from env_throughput import steps_per_second


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", required=True, help="package.module:factory, or a registry name")
    ap.add_argument("--env-arg", action="append", default=[], metavar="KEY=JSON")
    ap.add_argument("--envs", type=int, default=32, help="B, copies stepped in lockstep")
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--native", default="hidden-reward", help="a native env measured beside it")
    args = ap.parse_args()
    kwargs = {k: json.loads(v) for k, _, v in (a.partition("=") for a in args.env_arg)}
    rate = steps_per_second(args.env, None, args.envs, args.seconds, args.repeats, **kwargs)
    native = steps_per_second(args.native, None, args.envs, args.seconds, args.repeats)
    print(json.dumps({"env": args.env, "num_envs": args.envs, "env_steps_per_cpu_s": round(rate),
                      "native": args.native, "native_env_steps_per_cpu_s": round(native)}))


if __name__ == "__main__":
    main()
