"""Where a hidden-reward team loses its return: how far apart it stands when the cell is found,
and how many agents stand on the cell at each step of the gather phase.

The return is paid only in the gather phase, the 9 steps from the first step anyone stands on the
cell: n agents on it earn n x n a step. Two teams that find the cell equally often can therefore
score 70 or 90, depending on how close the others were at the find and how fast they come. This
script plays trained runs greedily (each with its own channel, as ``a3c2 eval`` does) and the
scripted team (``envs/scripted_teams.py``) from the same kind of random starts, and reports both:

    python benchmarks/hidden_reward_gathering.py RUN [RUN ...] --episodes 2000 --out gathering.json

``--record docs/results/hidden-reward-gathering.json --machine ID`` also writes the table as a
results record (docs/RESULTS.md renders it; ``python -m a3c2.tools.results``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

import envs
from a3c2.algo.rollout import RolloutCollector
from a3c2.config import ConfigError
from a3c2.run.directory import load_run
from a3c2.run.trained_team import team_from_run
from envs.poc.grid_moves import move_toroidal
from envs.poc.hidden_reward import HiddenRewardCore
from envs.poc.oracles import torus_offset
from envs.scripted_teams import HiddenRewardSearchTeam


class GatherLog:
    """Per-episode records of a batched hidden-reward core, fed the actions just before each step."""

    def __init__(self, core: HiddenRewardCore):
        self.core = core
        self.phase = math.ceil(core.gather_limit) + 1  # gather steps: k = 0 .. ceil(limit)
        b = core.num_envs
        self.on_cell = np.zeros((b, self.phase), np.int64)
        self.apart = np.full(b, -1)
        self.away = np.zeros((b, core.num_agents), np.int64)  # each agent's distance to the cell at the find
        self.heard = np.zeros((b, core.num_agents), np.int64)  # ... after gather step 1, when it hears of it
        self.arrive = np.full((b, core.num_agents), -1)  # the gather step it first stands on the cell
        # A core without auto-reset (the scripted team's) stays "done" after its episode: one record each.
        self.closed = np.zeros(b, bool)
        self.episodes: list[dict] = []

    def observe(self, actions: np.ndarray) -> None:
        core = self.core
        t, found_before = core.t.copy(), core.found.copy()
        pos = move_toroidal(core.pos, np.asarray(actions), core.size)
        count = (pos == core.goal[:, None, :]).all(axis=-1).sum(axis=1)
        fresh = t == 0
        self.on_cell[fresh], self.apart[fresh], self.closed[fresh], self.arrive[fresh] = 0, -1, False, -1
        newly = ~found_before & (count > 0)
        away = np.abs(torus_offset(pos, core.goal[:, None, :], core.size)).sum(axis=-1)
        self.away[newly], self.apart[newly] = away[newly], away[newly].sum(axis=-1)
        found = found_before | newly
        found_at = np.where(newly, t, core.found_at)
        k = np.clip(t - found_at, 0, self.phase - 1)
        rows = np.flatnonzero(found)
        self.on_cell[rows, k[rows]] = count[rows]
        hearing = found & (k == 1)
        self.heard[hearing] = away[hearing]
        first = found[:, None] & (self.arrive < 0) & (away == 0)
        self.arrive[first] = np.broadcast_to(k[:, None], first.shape)[first]
        done = core.episode_over(found, found_at, t) & ~self.closed
        self.closed |= done
        for b in np.flatnonzero(done):
            self.episodes.append({"found": bool(found[b]), "apart": int(self.apart[b]),
                                  "away": self.away[b].tolist(), "heard": self.heard[b].tolist(),
                                  "arrive": self.arrive[b].tolist(),
                                  "on_cell": self.on_cell[b].tolist(),
                                  "return": int((self.on_cell[b] ** 2).sum())})


def late_steps(hit: list[dict], phase: int) -> np.ndarray:
    """For each agent off the cell when it hears of the find: how many steps after the earliest it
    could stand there. The finder's message leaves at gather step 1 and is heard at step 2, so an
    agent d cells away after step 1 can be on the cell at step 1 + d; one that never comes counts
    as arriving one step after the phase."""
    heard = np.array([e["heard"] for e in hit])
    arrive = np.array([e["arrive"] for e in hit])
    arrive = np.where(arrive < 0, phase, arrive)
    return (arrive - 1 - heard)[heard > 0]


def summarize(episodes: list[dict], agents: int, phase: int) -> dict:
    """Return, finding rate, the team's summed distance to the cell at the find, agents on the
    cell at each gather step, and how late the others come (means over the episodes that found it)."""
    returns = np.array([e["return"] for e in episodes], float)
    hit = [e for e in episodes if e["found"]]
    on_cell = np.array([e["on_cell"] for e in hit], float)
    apart = np.array([e["apart"] for e in hit])
    full = on_cell == agents
    late = late_steps(hit, phase)
    return {"episodes": len(episodes), "return_mean": float(returns.mean()),
            "return_se": float(returns.std() / np.sqrt(len(returns))),
            "found": len(hit) / len(episodes),
            "return_when_found": float(returns[[e["found"] for e in episodes]].mean()),
            "apart_mean": float(apart.mean()),
            "apart_share": {int(d): float((apart == d).mean()) for d in np.unique(apart)},
            "on_cell_by_step": on_cell.mean(axis=0).round(3).tolist(),
            "everyone_on_cell": float(full.any(axis=1).mean()),
            "first_step_everyone_on": float(np.mean([np.argmax(row) for row in full if row.any()] or [np.nan])),
            "late_mean": float(late.mean()), "on_time": float((late <= 0).mean())}


def play_run(run_dir: Path, episodes: int, seed: int, copies: int = 64) -> dict:
    cfg, params, meta = load_run(run_dir)
    if cfg.env.name != "hidden-reward":
        raise ConfigError(f"{run_dir} is a {cfg.env.name} run; this script reads hidden-reward runs")
    team, _ = team_from_run(cfg, params, meta)
    vec = envs.make_vec(cfg.env.name, copies, seed=seed, **cfg.env.kwargs)
    log = GatherLog(vec.core)
    collector = RolloutCollector(cfg, team, vec, seed, greedy=True)
    while len(log.episodes) < episodes:
        collector.collect(cfg.train.t_max, on_step=lambda view: log.observe(view.actions))
    vec.close()
    return {"seed": cfg.train.seed, **summarize(log.episodes[:episodes], vec.num_agents, log.phase)}


def play_scripted(episodes: int, seed: int) -> dict:
    core = HiddenRewardCore(num_envs=episodes)
    core.reset_copies(np.arange(episodes), [seed * episodes + b for b in range(episodes)])
    team, log = HiddenRewardSearchTeam(core), GatherLog(core)
    while len(log.episodes) < episodes:
        actions = team(core)
        log.observe(actions)
        core.step(actions)
    return summarize(log.episodes, core.num_agents, log.phase)


COLUMNS = [("return", "greedy return", 2), ("found", "found", 3), ("apart_mean", "apart at the find", 2),
           ("late_mean", "steps late", 2), ("on_time", "on time", 3), ("on_cell_3", "on the cell, step 3", 2),
           ("on_cell_5", "on the cell, step 5", 2), ("everyone_on_cell", "everyone on it", 3)]
# When in training the runs part ways: the sampled training return (metrics.jsonl) over the 1M env
# steps before each of these.
MILESTONES = (6_000_000, 12_000_000, 18_000_000)


def training_return_at(run_dir: Path, env_steps: int, window: int = 1_000_000) -> float | None:
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]
    near = [r["return_mean"] for r in rows if env_steps - window < r.get("env_steps", -1) <= env_steps
            and r.get("return_mean") is not None]
    return float(np.mean(near)) if near else None


def record_row(row: dict) -> dict:
    by_step = row["on_cell_by_step"]
    return {"return": row["return_mean"], "found": row["found"], "apart_mean": row["apart_mean"],
            "late_mean": row["late_mean"], "on_time": row["on_time"], "on_cell_3": by_step[3],
            "on_cell_5": by_step[5], "everyone_on_cell": row["everyone_on_cell"]}


def results_record(table: dict, args, command: str) -> dict:
    """The table as a docs/results record: the scripted team, then one row per trained run. With
    ``--group`` the runs become that group of the record already at ``--record``, whose other groups
    (its scripted team among them) stay as they were: runs of another preset join the table."""
    from a3c2.tools.results import provenance

    where = {"command": command, **provenance(args.machine), "episodes": args.episodes}
    runs = []
    for run in args.runs:
        at = {f"train_{m // 1_000_000}M": training_return_at(run, m) for m in MILESTONES}
        runs.append({"seed": table[str(run)]["seed"], **at, **record_row(table[str(run)]), "note": str(run)})
    trained = [(f"train_{m // 1_000_000}M", f"training return at {m // 1_000_000}M", 1) for m in MILESTONES]
    learned = {"label": args.label, **where, "runs": runs}
    if args.group is not None and args.record.exists():
        record = json.loads(args.record.read_text())
        record["groups"][args.group] = learned
        return record
    return {"name": "hidden-reward-gathering", "what": __doc__.splitlines()[0],
            "columns": [{"key": k, "label": label, "digits": d} for k, label, d in trained + COLUMNS],
            "groups": {"scripted": {"label": "scripted team", **where, "runs": [record_row(table["scripted team"])]},
                       args.group or "learned": learned}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--record", type=Path, default=None, help="also write the table as a docs/results record")
    ap.add_argument("--machine", default="unrecorded", help="the machine id the record names (docs/RESULTS.md)")
    ap.add_argument("--group", default=None,
                    help="with --record: write the runs as this group of the existing record, keeping its others")
    ap.add_argument("--label", default="preset (CC = 20)", help="with --record: the runs' label in the table")
    args = ap.parse_args()
    table = {"scripted team": play_scripted(args.episodes, args.seed)}
    try:
        table.update({str(run): play_run(run, args.episodes, args.seed) for run in args.runs})
    except ConfigError as e:  # not a run, no checkpoint, another env: one line, as the a3c2 commands do
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    for name, row in table.items():
        print(f"{name}: return {row['return_mean']:.2f} (se {row['return_se']:.2f}), found {row['found']:.3f}, "
              f"apart at the find {row['apart_mean']:.2f}, everyone on the cell {row['everyone_on_cell']:.3f}, "
              f"late by {row['late_mean']:.2f} steps (on time {row['on_time']:.3f}), "
              f"on the cell by step {row['on_cell_by_step']}")
    if args.out is not None:
        args.out.write_text(json.dumps(table, indent=1))
    if args.record is not None:
        command = "python benchmarks/hidden_reward_gathering.py " + " ".join(sys.argv[1:])
        args.record.write_text(json.dumps(results_record(table, args, command), indent=1) + "\n")


if __name__ == "__main__":
    main()
