"""What every node of a deployment knows of the team: agent names in the environment's order,
observation sizes, action counts and the message size. Both ends build it from the run's config,
so nothing of it travels on the wire. ``NodeOptions``: how a node joins the run."""

from __future__ import annotations

from dataclasses import dataclass, field

import envs
from a3c2.algo.channel_draws import message_dim
from a3c2.algo.env_shape import EnvShape
from a3c2.config import Config, DeployConfig
from a3c2.wire.codec import WireError
from envs.box_actions import BoxActions


@dataclass
class NodeOptions:
    """A world or agent node's run name, Zenoh endpoints and config file, and deploy options."""

    run: str
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    config_file: str | None = None
    deploy: DeployConfig = field(default_factory=DeployConfig)


@dataclass(frozen=True)
class TeamLayout:
    """The env's shape (a3c2/algo/env_shape.py, the one record of it) and the message size."""

    shape: EnvShape
    message_dim: int

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(self.shape.agent_names)

    @property
    def obs_dims(self) -> tuple[int, ...]:
        return self.shape.obs_dims

    @property
    def num_actions(self) -> tuple[int, ...]:
        """Discrete counts, or a Box agent's number of action values."""
        return self.shape.num_actions

    @property
    def graph_roles(self) -> int:
        """Neighbour roles the environment's graph names (0: none)."""
        return self.shape.graph_roles

    @property
    def action_boxes(self) -> tuple[BoxActions | None, ...]:
        """Each agent's Box actions, None where Discrete; () where all are."""
        return self.shape.action_boxes if any(b is not None for b in self.shape.action_boxes) else ()

    def box(self, agent: int) -> BoxActions | None:
        """The agent's Box actions (its action travels as a float32 vector), or None (an int)."""
        return self.action_boxes[agent] if self.action_boxes else None

    def index(self, name) -> int:
        """The index of an agent named in a payload; any other value is a WireError."""
        if not isinstance(name, str) or name not in self.agents:
            raise WireError("unknown_agent", f"agent {name!r} is not one of the team's")
        return self.agents.index(name)

    def resolve(self, agent_id: str) -> int:
        """The index of ``agent_id``: an agent name, or its index in the environment's order."""
        if agent_id in self.agents:
            return self.agents.index(agent_id)
        if agent_id.isdigit() and int(agent_id) < len(self.agents):
            return int(agent_id)
        raise ValueError(f"unknown agent {agent_id!r}; agents are {', '.join(self.agents)} "
                         f"(or 0..{len(self.agents) - 1})")


def layout_of(env, cfg: Config) -> TeamLayout:
    return TeamLayout(EnvShape.of_env(env, cfg.env.name),
                      message_dim(cfg.channel, len(env.possible_agents), cfg.model.comm_channels))


def make_env(cfg: Config):
    return envs.make(cfg.env.name, **cfg.env.kwargs)


def team_layout(cfg: Config) -> TeamLayout:
    env = make_env(cfg)
    try:
        return layout_of(env, cfg)
    finally:
        env.close()
