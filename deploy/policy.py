"""One agent's deployed networks: its group's actor and communication network, nothing else.

An agent node never holds the critic (it is only a training device) nor another group's
networks: ``load_agent_policy`` keeps the ``actor*`` and ``comm.*`` tensors of the agent's group
and refuses a checkpoint that lacks any of them or has them in another shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from a3c2.algo.env_shape import EnvShape
from a3c2.algo.team_networks import group_specs
from a3c2.config import Config
from a3c2.net.networks import GroupNets, GroupSpec
from a3c2.run import directory as run_dir
from envs.box_actions import BoxActions

# Parameter prefixes of the networks an agent executes with (the GRU actor has three parts).
ACTING_PREFIXES = ("actor.", "actor_body.", "actor_gru_cell.", "actor_head.", "actor_log_std", "comm.")


@dataclass
class AgentPolicy:
    """The networks ``a3c2.algo.acting.act_step`` acts with, for this agent alone ([1, ...] arrays)."""

    spec: GroupSpec
    nets: GroupNets  # without its critic
    gru_size: int
    box: BoxActions | None = None  # the agent's Box actions (a Gaussian or Kumaraswamy head), None where Discrete
    action_squash: str = "clip"  # how its Gaussian sample reaches the env (ModelConfig.action_squash)

    @property
    def continuous(self) -> bool:
        return self.box is not None

    @property
    def action_dist(self) -> str:
        """Its Box head's distribution, as its group's (GroupSpec.action_dist)."""
        return self.spec.action_dist

    @torch.no_grad()
    def messages(self, obs: torch.Tensor) -> torch.Tensor:
        """[1, D] -> [1, message_dim] (empty without communication)."""
        if self.spec.message_dim == 0:
            return obs.new_zeros(1, 0)
        return self.nets.messages(obs)

    @torch.no_grad()
    def logits(self, obs: torch.Tensor, rc: torch.Tensor, hidden: torch.Tensor | None):
        return self.nets.logits(obs, rc, hidden)

    def action_log_std(self) -> torch.Tensor:
        """A Box agent's Gaussian log standard deviations [A]."""
        return self.nets.log_std()


def policy_from_params(cfg: Config, shape: EnvShape, agent: int, params: dict) -> AgentPolicy:
    """The agent's policy from parameter arrays by group: its group's actor and communication
    tensors are copied in; one that is missing or of another shape is a ConfigError."""
    specs = group_specs(cfg, shape)
    spec = next(s for s in specs if agent in s.agents)
    nets = GroupNets(spec, cfg.model.size_x, cfg.model.message, cfg.model.actor_gru, with_critic=False)
    box = shape.action_boxes[agent] if shape.action_boxes else None
    acting = {n: a for n, a in params.get(spec.name, {}).items() if n.startswith(ACTING_PREFIXES)}
    expected = {spec.name: {n: (tuple(p.shape), "float32") for n, p in nets.named_parameters()}}
    run_dir.check_params({spec.name: acting}, expected, groups_must_match=False)
    with torch.no_grad():
        for name, p in nets.named_parameters():
            p.copy_(torch.from_numpy(np.array(acting[name], np.float32)))
    nets.eval()
    return AgentPolicy(spec, nets, nets.gru_size, box, cfg.model.action_squash)


def load_agent_policy(path: Path, cfg: Config, shape: EnvShape, agent: int) -> AgentPolicy:
    """The agent's policy from a run directory (``cfg`` is the run's config, overrides applied).

    The checkpoint file is read and verified whole (its sha256 covers all of it); only the
    group's acting tensors are kept."""
    _, params, meta = run_dir.load_run(path)
    run_dir.check_env(meta, cfg)
    return policy_from_params(cfg, shape, agent, params)
