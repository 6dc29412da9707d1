"""What the networks need to know of an environment: its agents, spaces, roles, graph and teams,
read once from one copy of it (numpy only, so a trainer can check an env before loading torch)."""

from __future__ import annotations

from contextlib import closing
from dataclasses import dataclass

import envs
from a3c2.algo.credit_teams import Teams, resolve_teams
from a3c2.config import Config, ConfigError
from envs.box_actions import BoxActions, unbounded_box_entry
from envs.vector import ParallelVecEnv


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
    agent_names: tuple[str, ...] = ()
    env_teams: tuple[tuple[str, tuple[str, ...]], ...] = ()  # the env's teams() as (name, agents); () none
    teams_source: str = ""  # where env_teams come from (envs/contract.py)
    # Each agent's Box action space, None where it acts in a Discrete one (then num_actions[j] is
    # the Discrete count, else the Box's number of values); () for an all-Discrete env.
    action_boxes: tuple[BoxActions | None, ...] = ()

    @property
    def continuous(self) -> tuple[bool, ...]:
        """Per agent: does it act in a Box (a Gaussian policy head)?"""
        return tuple(box is not None for box in self.action_boxes) or (False,) * self.num_agents

    @classmethod
    def of(cls, vec) -> "EnvShape":
        teams = tuple((name, tuple(agents)) for name, agents in (vec.teams or {}).items())
        return cls(vec.name, vec.num_agents, tuple(vec.obs_dims), tuple(vec.num_actions), tuple(vec.roles),
                   int(vec.state_dim), int(vec.graph_roles), tuple(vec.agent_names), teams, vec.teams_source,
                   tuple(vec.action_boxes))

    def teams(self, cfg: Config) -> Teams:
        """The run's teams on this env (``a3c2/algo/credit_teams.py``): ``--team``, else the env's, else one."""
        names = self.agent_names or tuple(f"agent_{j}" for j in range(self.num_agents))
        return resolve_teams(cfg.channel.teams, names, {n: list(a) for n, a in self.env_teams}, self.teams_source)

    @classmethod
    def of_env(cls, env, name: str = "") -> "EnvShape":
        """The shape of one PettingZoo ParallelEnv already built (a deployed world's): read through
        the vectorized wrapper's one reading of spaces, so it is the shape training saw."""
        return cls.of(ParallelVecEnv(lambda: env, 1, name=name))

    @classmethod
    def probe(cls, cfg: Config) -> "EnvShape":
        """The shape of ``cfg``'s environment; a ConfigError where the config asks for what it lacks."""
        with closing(envs.make_vec(cfg.env.name, 1, seed=0, **cfg.env.kwargs)) as vec:
            shape = cls.of(vec)
        if cfg.channel.receive == "roles" and cfg.model.comm_channels and not shape.graph_roles:
            raise ConfigError(f"--receive roles needs an environment whose graph names neighbour roles "
                              f"(traffic); {shape.name} names none")
        shape.teams(cfg)  # a --team naming an agent the env lacks is the user's error, found here
        check_bounded_for_kumaraswamy(cfg, shape)
        return shape


def check_bounded_for_kumaraswamy(cfg: Config, shape: EnvShape) -> None:
    """A ConfigError where ``--action-dist kumaraswamy`` meets a Box with an infinite bound: its
    sample x in [0, 1] reaches the env as low + (high - low) * x, which needs both bounds."""
    unbounded = unbounded_box_entry(shape.action_boxes) if cfg.model.action_dist == "kumaraswamy" else None
    if unbounded is not None:
        j, i = unbounded
        box = shape.action_boxes[j]
        name = shape.agent_names[j] if shape.agent_names else f"agent {j}"
        raise ConfigError(f"--action-dist kumaraswamy needs a Box with finite bounds; {name}'s action value {i} "
                          f"is in [{box.low[i]}, {box.high[i]}] (use --action-dist gaussian)")
