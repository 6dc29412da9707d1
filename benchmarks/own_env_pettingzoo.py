"""A3C2 on PettingZoo's own environments (nobody here wrote them), with and without the channel.

Each run is a real ``a3c2 train --env MODULE:FACTORY --env-arg ... --seed S`` (server + worker
processes, the generic preset, the flags below) and its ``--comm-channels 0`` twin, then ``a3c2
eval D --episodes N --json`` (greedy). The random policy (uniform actions) is measured over the
same number of episodes with eval's counting (every env copy contributes equally) and seed.

    python benchmarks/own_env_pettingzoo.py --envs pursuit kaz --seeds 1 2 --out runs/pettingzoo
    python benchmarks/own_env_pettingzoo.py --envs crypto adversary --kinds cc cc0 broadcast \
        --seeds 1 2 3 --out runs/mixed
    python benchmarks/own_env_pettingzoo.py --envs speaker-listener-continuous spread-continuous \
        --seeds 1 2 3 --out runs/continuous

Kinds: ``cc`` (the channel, with the env's flags: on the mixed-motive envs its teams and a private
channel, ``--hear team``), ``cc0`` (its silent twin), ``eavesdrop`` (the teams, but everyone hears
everyone: credit stays in the team, the opponent still reads the messages) and ``broadcast`` (the
channel with every agent in one team, everyone hearing: each agent's loss trains every sender's
messages, opponents' included, which is what a3c2 did before teams). On the mixed-motive envs the
table also gives the good team's return (``GOOD``: the sum of its groups' returns).

Prints a markdown table and writes every number (commands and wall times included) to
OUT/results.jsonl; a run already there is not trained again.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from a3c2.tools.policy_bounds import measure

A3C2 = [sys.executable, "-m", "a3c2"]
EVAL_SEED = 12345  # a3c2 eval's default

# name -> (factory, its arguments, training flags)
ENVS = {
    # SISL Pursuit, small: 4 pursuers, 4 randomly moving evaders on 8 x 8; an evader is caught when
    # 2 pursuers stand on it (surround=False), 5 each; -0.1 per pursuer and step; 100 steps.
    "pursuit": ("pettingzoo.sisl.pursuit_v6:parallel_env",
                {"x_size": 8, "y_size": 8, "n_pursuers": 4, "n_evaders": 4, "n_catch": 2, "surround": False,
                 "max_cycles": 100, "obs_range": 5},
                ["--envs-per-worker", "16", "--max-steps", "250000", "--max-time", "290"]),
    # Butterfly Knights Archers Zombies, its defaults (2 archers, 2 knights, vector observations,
    # 27 x 5 per agent); agents die when a zombie touches them, the episode ends when a zombie
    # reaches the bottom. Archers and knights get their own networks (roles from the names).
    "kaz": ("pettingzoo.butterfly.knights_archers_zombies_v11:parallel_env", {},
            ["--envs-per-worker", "16", "--max-steps", "250000", "--max-time", "290"]),
    # mpe2 Simple Adversary: 2 good agents (one team by their names, "agent") who know the target
    # landmark, and an adversary who does not and is rewarded for nearing it.
    "adversary": ("mpe2.simple_adversary_v3:parallel_env", {},
                  ["--workers", "1", "--max-steps", "2000000", "--max-time", "300", "--hear", "team"]),
    # mpe2 Simple Crypto: Alice sends Bob a message that Eve must not decode; by their names the
    # three are three teams, so Alice and Bob are made one.
    "crypto": ("mpe2.simple_crypto_v3:parallel_env", {},
               ["--workers", "1", "--max-steps", "2000000", "--max-time", "300", "--team", "good=alice_0,bob_0",
                "--hear", "team"]),
    # mpe2 Simple Speaker Listener with continuous actions: the speaker sees the goal's colour, the
    # listener moves (Box(0, 1, (5,))); the env's own speaker action (Box(0, 1, (3,))) is a message
    # trained by reward alone, the A3C2 channel one trained by the listener's loss. One team.
    "speaker-listener-continuous": (
        "mpe2.simple_speaker_listener_v4:parallel_env", {"continuous_actions": True},
        ["--workers", "1", "--max-steps", "750000", "--max-time", "1800", "--team", "team=speaker_0,listener_0"]),
    # The same with the bounded Kumaraswamy head in place of the Gaussian (docs/OWN_ENV.md).
    "speaker-listener-kumaraswamy": (
        "mpe2.simple_speaker_listener_v4:parallel_env", {"continuous_actions": True},
        ["--workers", "1", "--max-steps", "750000", "--max-time", "1800", "--team", "team=speaker_0,listener_0",
         "--action-dist", "kumaraswamy"]),
    # mpe2 Simple Spread with continuous actions: 3 agents (one team by their names) cover 3 landmarks.
    "spread-continuous": ("mpe2.simple_spread_v4:parallel_env", {"continuous_actions": True},
                          ["--workers", "1", "--max-steps", "750000", "--max-time", "1800"]),
}
# The good team's groups (roles) on the mixed-motive envs.
GOOD = {"adversary": ("agent",), "crypto": ("alice", "bob")}
ALL_AGENTS = {"adversary": "adversary_0,agent_0,agent_1", "crypto": "eve_0,bob_0,alice_0"}
KINDS = ("cc", "cc0", "eavesdrop", "broadcast")


def train_command(name: str, kind: str, seed: int, run_dir: Path) -> list[str]:
    factory, kwargs, flags = ENVS[name]
    env_args = [x for k, v in kwargs.items() for x in ("--env-arg", f"{k}={json.dumps(v)}")]
    if kind in ("eavesdrop", "broadcast"):
        flags = without(flags, "--hear")
    if kind == "broadcast":
        flags = [*without(flags, "--team"), "--team", f"all={ALL_AGENTS[name]}"]
    cc_flag = ["--comm-channels", "0"] if kind == "cc0" else []
    return [*A3C2, "train", "--env", factory, *env_args, *flags, *cc_flag, "--seed", str(seed),
            "--out", str(run_dir), "--no-progress"]


def without(flags: list[str], flag: str) -> list[str]:
    """``flags`` less ``flag`` and its value."""
    return [f for i, f in enumerate(flags) if f != flag and (i == 0 or flags[i - 1] != flag)]


def good_return(name: str, evaluation: dict) -> float | None:
    """The good team's greedy return: the sum of its groups' (None on envs without opponents)."""
    if name not in GOOD:
        return None
    return float(sum(evaluation[f"return/group/{g}_mean"] for g in GOOD[name]))


def train(cmd: list[str], run_dir: Path) -> float:
    shutil.rmtree(run_dir, ignore_errors=True)
    start = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.monotonic() - start


def evaluate(run_dir: Path, episodes: int) -> dict:
    out = subprocess.run([*A3C2, "eval", str(run_dir), "--episodes", str(episodes), "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def env_steps(run_dir: Path) -> int:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return int(json.loads(lines[-1])["env_steps"])


def random_policy(name: str, episodes: int) -> dict:
    factory, kwargs, _ = ENVS[name]
    return measure(factory, "random", episodes, seed=EVAL_SEED, **kwargs)


def table(results: list[dict]) -> str:
    """Markdown: per env, the greedy return (mean +- std over seeds of the 100-episode means) with
    and without the channel, the random policy's, and the env steps and wall time per run."""
    lines = ["| env | return | kind | seeds | greedy return, mean ± std (se) | "
             "each seed | env steps per run | wall per run |",
             "|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["env"] for r in results):
        for what in (["good team", "all agents"] if name in GOOD else ["all agents"]):
            for kind in (*KINDS, "random"):
                runs = [r for r in results if r["env"] == name and r["kind"] == kind]
                if runs:
                    lines.append(f"| {name} | {what} | {kind} | {row(name, what, runs)} |")
    return "\n".join(lines)


def row(name: str, what: str, runs: list[dict]) -> str:
    v = [good_return(name, r["eval"]) if what == "good team" else r["eval"]["return_mean"] for r in runs]
    std = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")  # over seeds, as RESULTS.md counts
    se = std / np.sqrt(len(v))
    trained = [r for r in runs if "env_steps" in r]
    steps = f"{min(r['env_steps'] for r in trained):,} to {max(r['env_steps'] for r in trained):,}" if trained else "-"
    wall = f"{min(r['wall_s'] for r in trained):.0f} to {max(r['wall_s'] for r in trained):.0f} s" if trained else "-"
    return (f"{len(v)} | {np.mean(v):.2f} ± {std:.2f} ({se:.2f}) | {', '.join(f'{x:.2f}' for x in v)} "
            f"| {steps} | {wall}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--table", type=Path, default=None, help="only print the table of a results.jsonl")
    ap.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--kinds", nargs="+", default=["cc", "cc0"], choices=KINDS)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("runs/pettingzoo"))
    args = ap.parse_args()
    if args.table is not None:
        print(table([json.loads(line) for line in args.table.read_text().splitlines()]))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    results_file = args.out / "results.jsonl"
    done = {(r["env"], r["kind"], r.get("seed")) for r in map(json.loads, results_file.read_text().splitlines())
            } if results_file.is_file() else set()
    for seed in args.seeds:
        for name in args.envs:
            for kind in args.kinds:
                if (name, kind, seed) in done:
                    continue
                run_dir = args.out / f"{name}-{kind}-s{seed}"
                cmd = train_command(name, kind, seed, run_dir)
                wall = train(cmd, run_dir)
                result = {"env": name, "kind": kind, "seed": seed, "command": " ".join(cmd[2:]), "wall_s": wall,
                          "env_steps": env_steps(run_dir), "eval": evaluate(run_dir, args.episodes)}
                print(json.dumps(result), flush=True)
                with open(args.out / "results.jsonl", "a") as f:
                    f.write(json.dumps(result) + "\n")
    for name in args.envs:
        if (name, "random", None) in done:
            continue
        result = {"env": name, "kind": "random", "eval": random_policy(name, args.episodes)}
        print(json.dumps(result), flush=True)
        with open(args.out / "results.jsonl", "a") as f:
            f.write(json.dumps(result) + "\n")
    print(table([json.loads(line) for line in (args.out / "results.jsonl").read_text().splitlines()]))


if __name__ == "__main__":
    main()
