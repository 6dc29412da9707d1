"""What a3c2 would make of an environment, before any training (``a3c2 check-env``).

For the run's config on the env: each agent's spaces, the parameter groups and the teams (and
where each comes from), who hears whom at reset, the state size, the exact parameter count of the
networks the team builder makes, an estimate of training memory, and the env's speed under a
random policy over a bounded second. An env that training would refuse (an image observation,
say) is still described as far as its spaces, with the one line that refuses it.

The memory figure is an estimate, not a measurement of a run (``memory_estimate`` says how it is
counted); the parts it measures (a process's base size, the B env copies) are measured here.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from contextlib import closing

import numpy as np
import torch

import envs
from a3c2.algo.build_team import build_team
from a3c2.algo.channel_draws import topology_mask
from a3c2.algo.credit_teams import hearing_mask, warn_about_teams
from a3c2.algo.env_shape import EnvShape
from a3c2.config import Config
from envs import contract
from envs.random_policy import random_policy

SPEED_SECONDS = 1.0  # the random run: long enough for a steady rate, short enough to wait for
FLOAT_BYTES = 4
# Tensors the server keeps per parameter: the weights, the summed gradient and Adam's two moments.
SERVER_COPIES = 4
# A worker's: its copy of the weights and the gradient it computes.
WORKER_COPIES = 2
# Autograd keeps each layer's input and output for the backward pass, which makes their gradients.
AUTOGRAD_FACTOR = 2


def check_env(cfg: Config, seconds: float = SPEED_SECONDS) -> dict:
    """The report of ``cfg``'s env under ``cfg`` (a dict, what ``--json`` prints). An env that
    cannot be built at all raises (``envs.UnknownEnvError``, ``TypeError``); one that builds but
    that training refuses gets ``"refused"``: its one-line reason."""
    env = cfg.env
    report = {"env": env.name, "kind": "import path" if envs.imported.is_import_path(env.name) else "registry",
              "config": run_config(cfg),
              "agents": agent_rows(envs.agent_spaces(env.name, **env.kwargs))}
    try:
        shape = EnvShape.probe(cfg)
    except envs.EnvSpecError as e:
        return {**report, "refused": str(e)}
    with closing(envs.make(env.name, **env.kwargs)) as single:
        roles_source = contract.roles_source(single)
    teams = shape.teams(cfg)
    team = build_team(cfg, shape, seed=0)
    report.update(groups=[{"name": s.name, "agents": [shape.agent_names[j] for j in s.agents]} for s in team.specs],
                  groups_source=("--sharing agent: one group per agent" if cfg.model.sharing == "agent"
                                 else roles_source),
                  teams=[{"name": n, "agents": [shape.agent_names[j] for j in m]}
                         for n, m in zip(teams.names, teams.members)],
                  teams_source=teams.source, state_size=shape.state_dim, parameters=parameter_counts(team),
                  box_head=box_head_of(cfg, team))
    base = resident_bytes()
    start = time.monotonic()
    with closing(envs.make_vec(env.name, cfg.train.envs_per_worker, seed=cfg.train.seed, **env.kwargs)) as vec:
        built_s = time.monotonic() - start
        env_bytes = max(resident_bytes() - base, 0)
        first = vec.reset()
        report["hearing"] = hearing(cfg, vec, first.graph, teams)
        report["speed"] = {**random_speed(vec, cfg.train.seed, seconds), "build_s": built_s,
                           "generic_wrapper": isinstance(vec, envs.ParallelVecEnv)}
    report["memory"] = memory_estimate(cfg, team, base, env_bytes)
    with contextlib.redirect_stderr(io.StringIO()):  # the lines go into the report, not twice to the terminal
        report["warnings"] = warn_about_teams(cfg)
    return report


def run_config(cfg: Config) -> dict:
    """The values of the run that the report's numbers depend on."""
    m, c, t = cfg.model, cfg.channel, cfg.train
    return {"preset": cfg.preset, "env_kwargs": dict(cfg.env.kwargs), "comm_channels": m.comm_channels,
            "size_x": m.size_x, "sharing": m.sharing, "topology": c.topology, "hear": c.hear, "receive": c.receive,
            "workers": t.workers, "envs_per_worker": t.envs_per_worker, "t_max": t.t_max}


def agent_rows(agent_spaces: dict) -> list[dict]:
    rows = []
    for agent, (obs, act) in agent_spaces.items():
        shape = tuple(getattr(obs, "shape", None) or ())
        rows.append({"agent": agent, "observation": str(obs), "observation_shape": list(shape),
                     "observation_values": int(np.prod(shape)) if shape else None, "action": str(act),
                     "actions": int(act.n) if hasattr(act, "n") else None})
    return rows


def parameter_counts(team) -> dict:
    """Parameters of every group's actor, critic and communication network, as the server holds them."""
    groups = {name: sum(p.numel() for p in nets.parameters()) for name, nets in team.groups.items()}
    return {"total": sum(groups.values()), "groups": groups}


def hearing(cfg: Config, vec, graph, teams) -> dict:
    """Who hears whom at reset, by the run's topology on the env's graph (and ``--hear team``)."""
    names = vec.agent_names
    if cfg.model.comm_channels == 0:
        return {"rule": "no channel (--comm-channels 0)", "everyone": False, "hears": {a: [] for a in names}}
    j = vec.num_agents
    mask = topology_mask(cfg.channel, j, None if graph is None else graph[:1], 1, hearing_mask(cfg, teams))[0]
    everyone = bool((mask | np.eye(j, dtype=bool)).all())
    rule = {"broadcast": "--topology broadcast",
            "local": "--topology local: the env's communication graph at reset" if vec.has_graph else
                     "--topology local, but the env has no communication graph",
            "unicast": "--topology unicast: agent i hears agent i - 1"}[cfg.channel.topology]
    if cfg.channel.hear == "team":
        rule += "; --hear team: only teammates"
    if vec.has_graph and cfg.channel.topology != "local":
        rule += " (the env has a communication graph: --topology local uses it)"
    return {"rule": rule, "everyone": everyone,
            "hears": {names[r]: [names[s] for s in np.flatnonzero(mask[r])] for r in range(j)}}


def random_speed(vec, seed: int, seconds: float) -> dict:
    """Env steps per second of the B copies under uniformly random actions, over about ``seconds``."""
    act = random_policy(vec, seed)
    steps, agent_steps, alive = 0, 0, vec.reset().alive
    start = time.monotonic()
    while steps == 0 or time.monotonic() - start < seconds:
        actions = act(vec)  # a Box team's are in bounds for every agent, present or not
        alive = vec.step(actions if vec.continuous else np.where(alive, actions, 0)).alive
        steps += vec.num_envs
        agent_steps += int(alive.sum())
    elapsed = max(time.monotonic() - start, 1e-9)
    return {"env_steps": steps, "seconds": elapsed, "env_steps_per_s": steps / elapsed,
            "agent_steps_per_s": agent_steps / elapsed, "copies": vec.num_envs}


def memory_estimate(cfg: Config, team, base_bytes: int, env_bytes: int) -> dict:
    """Training memory, estimated: every process (the server and each worker; one process
    ``--in-process``) costs ``base_bytes``, this process's resident size after loading torch and
    the env; the server keeps SERVER_COPIES float32 copies of the parameters; each worker keeps
    WORKER_COPIES, its B env copies (``env_bytes``, measured by building them here) and the
    rollout's autograd values: (t_max + 1) steps x B copies x each agent's layer widths (the
    inputs and outputs of its group's layers) x 4 bytes x AUTOGRAD_FACTOR."""
    params = sum(p.numel() for p in team.parameters())
    widths = sum(layer_widths(team.groups[s.name]) * len(s.agents) for s in team.specs)
    t = cfg.train
    rollout = (t.t_max + 1) * t.envs_per_worker * widths * FLOAT_BYTES * AUTOGRAD_FACTOR
    server = SERVER_COPIES * params * FLOAT_BYTES
    worker = WORKER_COPIES * params * FLOAT_BYTES + env_bytes + rollout
    return {"estimate": True, "processes_bytes": (1 + t.workers) * base_bytes + server + t.workers * worker,
            "in_process_bytes": base_bytes + server + t.workers * worker, "process_base_bytes": base_bytes,
            "server_tensors_bytes": server, "worker_bytes": worker, "env_copies_bytes": env_bytes,
            "rollout_bytes": rollout, "workers": t.workers}


def box_head_of(cfg: Config, team) -> str | None:
    """The policy head a Box team gets (``--action-dist``, auto resolved), None for Discrete actions."""
    if not team.continuous:
        return None
    if cfg.model.action_dist != "auto":
        return team.action_dist
    why = "every bound is finite" if team.action_dist == "kumaraswamy" else "a bound is infinite, or --action-squash"
    return f"{team.action_dist} (--action-dist auto: {why})"


def layer_widths(nets: torch.nn.Module) -> int:
    """The values one agent's pass through its group's networks produces and keeps: each linear
    layer's input and output, a GRU cell's input and its three gates and state."""
    total = 0
    for module in nets.modules():
        if isinstance(module, torch.nn.Linear):
            total += module.in_features + module.out_features
        elif isinstance(module, torch.nn.GRUCell):
            total += module.input_size + 4 * module.hidden_size
    return total


def resident_bytes() -> int:
    """This process's resident memory now (Linux's /proc); its peak elsewhere."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


# --- the human form -------------------------------------------------------------------------------


def describe(report: dict) -> str:
    """``a3c2 check-env``'s text: one block per part of the report."""
    c = report["config"]
    lines = [f"env {report['env']} ({report['kind']}); config: preset {c['preset']}, CC {c['comm_channels']}, "
             f"size_x {c['size_x']}, {c['workers']} workers x B={c['envs_per_worker']} env copies, t_max {c['t_max']}",
             f"agents ({len(report['agents'])}):"]
    width = max(len(a["agent"]) for a in report["agents"])
    for a in report["agents"]:
        values = f" -> {a['observation_values']:,} values" if a["observation_values"] is not None else ""
        lines.append(f"  {a['agent']:<{width}}  observes {a['observation']}{values}; acts in {a['action']}")
    if "refused" in report:  # its one line follows on stderr, as every user error's
        return "\n".join(lines)
    lines.append(f"parameter groups ({report['groups_source']}): {parts(report['groups'])}")
    if report["box_head"]:
        lines.append(f"Box policy head: {report['box_head']}")
    lines.append(f"teams ({report['teams_source']}): {parts(report['teams'])}")
    lines += hearing_lines(report["hearing"])
    state = report["state_size"]
    lines.append(f"state size: {state}" + (" (--centralized-critic can use it)" if state else
                                           " (the env has no state(): no --centralized-critic)"))
    p = report["parameters"]
    groups = ", ".join(f"{name} {n:,}" for name, n in p["groups"].items())
    lines.append(f"parameters: {p['total']:,} ({groups}): actor, critic and communication networks")
    lines += memory_lines(report["memory"], c)
    s = report["speed"]
    lines.append(f"env speed (random policy, {s['copies']} copies, {s['seconds']:.1f} s): "
                 f"{s['env_steps_per_s']:,.0f} env steps/s, {s['agent_steps_per_s']:,.0f} agent steps/s; "
                 f"the copies took {s['build_s']:.2f} s to build"
                 + ("; the generic wrapper steps them one after another: the env's own rate" if s["generic_wrapper"]
                    else ""))
    lines += [f"warning: {w}" for w in report["warnings"]]
    return "\n".join(lines)


def parts(named: list[dict]) -> str:
    return " | ".join(f"{g['name']} ({', '.join(g['agents'])})" for g in named)


def hearing_lines(h: dict) -> list[str]:
    if h["everyone"]:
        return [f"who hears whom ({h['rule']}): everyone hears everyone"]
    heard = "; ".join(f"{r} hears {', '.join(s) if s else 'nobody'}" for r, s in h["hears"].items())
    return [f"who hears whom ({h['rule']}): {heard}"]


def memory_lines(m: dict, c: dict) -> list[str]:
    mb = 1024 * 1024
    return [f"training memory at B={c['envs_per_worker']} (an estimate): {m['processes_bytes'] / mb:,.0f} MB with "
            f"a server and {m['workers']} worker processes, {m['in_process_bytes'] / mb:,.0f} MB --in-process",
            f"  counted as: {m['process_base_bytes'] / mb:,.0f} MB per process (this one's resident size with torch "
            f"and the env loaded), the server's parameters, gradient and Adam moments "
            f"({m['server_tensors_bytes'] / mb:,.1f} MB), and per worker {m['worker_bytes'] / mb:,.1f} MB: parameters "
            f"and gradient, the env copies ({m['env_copies_bytes'] / mb:,.1f} MB, measured) and the rollout's "
            f"autograd values ({m['rollout_bytes'] / mb:,.1f} MB: (t_max + 1) x B x layer widths x 4 bytes x 2)"]
