"""Build a team's networks and channel for an environment and a config (seeded, reproducible)."""

from __future__ import annotations

from contextlib import closing
from dataclasses import dataclass

import torch

import envs
from a3c2.channel import Channel
from a3c2.config import Config, ConfigError
from a3c2.team import Team, group_specs


@dataclass(frozen=True)
class EnvShape:
    """What the networks need to know of an environment."""

    name: str
    num_agents: int
    obs_dims: tuple[int, ...]
    num_actions: tuple[int, ...]
    roles: tuple[str, ...]
    state_dim: int
    graph_roles: int = 0  # neighbour roles the env's graph names (receive=roles has one slot each)

    @classmethod
    def of(cls, vec) -> "EnvShape":
        return cls(vec.name, vec.num_agents, tuple(vec.obs_dims), tuple(vec.num_actions), tuple(vec.roles),
                   int(vec.state_dim), int(vec.graph_roles))

    @classmethod
    def probe(cls, cfg: Config) -> "EnvShape":
        """The shape of ``cfg``'s environment; a ConfigError where the config asks for what it lacks."""
        with closing(envs.make_vec(cfg.env.name, 1, seed=0, **cfg.env.kwargs)) as vec:
            shape = cls.of(vec)
        if cfg.channel.receive == "roles" and cfg.model.comm_channels and not shape.graph_roles:
            raise ConfigError(f"--receive roles needs an environment whose graph names neighbour roles "
                              f"(traffic); {shape.name} names none")
        return shape


def build_team(cfg: Config, shape: EnvShape, seed: int | None = None) -> Team:
    if seed is not None:
        torch.manual_seed(seed)
    if cfg.model.centralized_critic and shape.state_dim <= 0:
        raise ValueError(f"{shape.name} has no global state for a centralized critic")
    specs = group_specs(cfg, shape.num_agents, shape.roles, shape.obs_dims, shape.num_actions, shape.state_dim,
                        shape.graph_roles)
    return Team(cfg, specs, shape.num_agents)


def build_channel(cfg: Config, shape: EnvShape) -> Channel:
    return Channel(cfg.channel, shape.num_agents, cfg.model.comm_channels, shape.graph_roles)
