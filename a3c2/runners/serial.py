"""The reference trainer: A3C2 in one process, top to bottom, with no server, no Zenoh, no threads.

Read this file first. It is one worker's loop and the parameter server's Adam, written as one:

1. **Collect** a rollout of ``t_max`` steps in B copies of the env (``a3c2/algo/rollout.py``). At
   every step each actor reads the messages the others sent at the step before, each
   communication network writes the messages of the next, and the channel's random draws
   (which messages are lost, their noise, who is jumbled) are recorded with the step.
2. **Loss** (``a3c2/algo/loss.py``): the messages are recomputed from the stored observations with
   autograd and passed through the channel again with the same draws, so each receiver's policy
   loss reaches the sender's communication network: the exact communication gradient of the
   paper's Algorithm 1, lines 25-28, as one backward pass.
3. **Adam**: clip the gradient's global norm and take one step.

With one worker and ``overlap_push`` off, the distributed trainer applies exactly these updates
(``tests/test_serial_trainer.py`` pins it bit for bit): the parameter server applies what this
loop computes, only asynchronously and for many workers at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

import envs
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.entropy_weight import EntropyWeight
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.gradients import backward_clipped
from a3c2.algo.optimizer import FusedAdam, team_optimizer, update_learning_rate
from a3c2.algo.rollout import RolloutCollector
from a3c2.algo.seeding import stream_seed
from a3c2.algo.team_networks import Team
from a3c2.config import Config


@dataclass
class SerialRun:
    """What a serial run leaves: the trained team and, per update, its env steps and losses."""

    team: Team
    env_steps: int = 0
    updates: int = 0
    history: list[dict] = field(default_factory=list)
    episodes: list[dict] = field(default_factory=list)  # every finished episode's record


def train_serial(cfg: Config, updates: int | None = None, on_update=None) -> SerialRun:
    """Train ``cfg`` for ``updates`` rollouts, or to ``cfg.train.max_steps`` env steps."""
    torch.set_num_threads(1)
    worker_seed = stream_seed(cfg.train.seed, 0)  # the first worker's streams, as the trainers use
    vec = envs.make_vec(cfg.env.name, cfg.train.envs_per_worker, seed=worker_seed, **cfg.env.kwargs)
    shape = EnvShape.of(vec)
    # The server's initial networks (its seed), acted on with the worker's random streams.
    team = build_team(cfg, shape, cfg.train.seed)
    channel = build_channel(cfg, shape)  # the loss's channel: credit stops at a team's edge
    collector = RolloutCollector(cfg, team, vec, worker_seed)
    optimizer = team_optimizer(team, cfg.train)
    entropy_weight = EntropyWeight(cfg.train)
    run = SerialRun(team)
    try:
        while not finished(cfg, run, updates):
            rollout = collector.collect(cfg.train.t_max)
            losses = entropy_weight.after_rollout(learn(team, channel, rollout, optimizer, cfg, entropy_weight.beta))
            run.env_steps += rollout.env_steps
            run.updates += 1
            run.episodes += rollout.episodes
            run.history.append({"env_steps": run.env_steps, **losses})
            update_learning_rate(optimizer, cfg.train, run.env_steps)
            if on_update is not None:
                on_update(run)
    finally:
        vec.close()
    return run


def finished(cfg: Config, run: SerialRun, updates: int | None) -> bool:
    if updates is not None:
        return run.updates >= updates
    return run.env_steps >= cfg.train.max_steps


def learn(team: Team, channel, rollout, optimizer: FusedAdam, cfg: Config,
          entropy_beta: float | None = None) -> dict[str, float]:
    """One update from one rollout: the loss, its gradient clipped (as a worker computes it), one
    Adam step."""
    losses = backward_clipped(team, channel, rollout, cfg.train, entropy_beta)
    for p in team.param_list():
        # A parameter the loss never reaches (a role absent from this rollout) still takes Adam's
        # step on a zero gradient, as on the server, which receives zeros for it.
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    optimizer.step()
    return losses
