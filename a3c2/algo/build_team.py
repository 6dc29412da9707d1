"""Build a team's networks and channel for an environment and a config (seeded, reproducible)."""

from __future__ import annotations

import torch

from a3c2.algo.channel import Channel
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.team_networks import Team, group_specs
from a3c2.config import Config


def build_team(cfg: Config, shape: EnvShape, seed: int | None = None) -> Team:
    if seed is not None:
        torch.manual_seed(seed)
    if cfg.model.centralized_critic and shape.state_dim <= 0:
        raise ValueError(f"{shape.name} has no global state for a centralized critic")
    specs = group_specs(cfg, shape)
    return Team(cfg, specs, shape.num_agents)


def build_channel(cfg: Config, shape: EnvShape) -> Channel:
    """The channel the loss differentiates through: credit stops at the team's edge."""
    return Channel(cfg.channel, shape.num_agents, cfg.model.comm_channels, shape.graph_roles,
                   shape.teams(cfg).index)
