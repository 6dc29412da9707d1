"""A team: the parameter groups' networks and which agent uses which group, called on arrays over
all J agents (docs/INTERNALS.md, "a3c2/algo/team_networks.py")."""

from __future__ import annotations

import numpy as np
import torch

from a3c2.algo.channel_draws import message_dim, rc_dim
from a3c2.algo.env_shape import EnvShape
from a3c2.config import Config
from a3c2.net.gaussian_head import log_std_caps
from a3c2.net.networks import GroupNets, GroupSpec
from envs.box_actions import unbounded_box_entry


def group_specs(cfg: Config, shape: EnvShape) -> list[GroupSpec]:
    """Groups by role (agents of a role share networks) or one per agent, each sized from the
    env's shape (a Box agent gets a head of ``num_actions[j]`` values, of ``cfg.model.action_dist``)."""
    n = shape.num_agents
    keys = [f"agent{j}" for j in range(n)] if cfg.model.sharing == "agent" else list(shape.roles)
    cc = cfg.model.comm_channels
    heard = rc_dim(cfg.channel, n, cc, shape.graph_roles)
    # The critic reads the messages heard first (--critic-hears; one size for every group), then the
    # group's observation or the global state, so each group's slice of critic_in is a prefix.
    critic_heard = heard if cfg.model.critic_hears else 0
    specs = []
    for key in dict.fromkeys(keys):
        members = tuple(j for j in range(n) if keys[j] == key)
        dims = {shape.obs_dims[j] for j in members}
        acts = {(shape.num_actions[j], shape.continuous[j]) for j in members}
        if len(dims) != 1 or len(acts) != 1:
            raise ValueError(f"agents of group {key!r} differ in observation or action size")
        obs_dim = dims.pop()
        n_actions, is_box = acts.pop()
        specs.append(GroupSpec(
            name=key, agents=members, obs_dim=obs_dim, num_actions=n_actions, continuous=is_box,
            log_std_caps=group_log_std_caps(shape, members, cfg.model.action_squash) if is_box else (),
            action_dist=box_head(cfg, shape) if is_box else "gaussian",
            critic_dim=critic_heard + (shape.state_dim if cfg.model.centralized_critic else obs_dim),
            rc_dim=heard,
            message_dim=message_dim(cfg.channel, n, cc),
        ))
    return specs


def box_head(cfg: Config, shape: EnvShape) -> str:
    """The Box head of the team (ModelConfig.action_dist), auto resolved from every agent's Box:
    one head for all groups, as acting and the loss take one per team."""
    if cfg.model.action_dist != "auto":
        return cfg.model.action_dist
    bounded = unbounded_box_entry(shape.action_boxes) is None
    return "kumaraswamy" if bounded and cfg.model.action_squash == "clip" else "gaussian"


def group_log_std_caps(shape: EnvShape, members, squash: str = "clip") -> tuple[float, ...]:
    """A Box group's log std caps: the tightest of its agents' Boxes, value by value."""
    caps = [log_std_caps(shape.action_boxes[j].low, shape.action_boxes[j].high, squash) for j in members]
    return tuple(min(values) for values in zip(*caps))


# Logit of the actions a group does not have (a speaker with one action beside a listener with
# five). Finite on purpose: its probability is exactly 0 in float32, and unlike -inf it keeps
# 0 * log(0) terms of the entropy's gradient finite.
PAD_LOGIT = -1e9


class Team(torch.nn.Module):
    """Every group's networks, called on arrays over all J agents (each agent's slice to its group)."""

    def __init__(self, cfg: Config, specs: list[GroupSpec], num_agents: int):
        super().__init__()
        self.specs = specs
        self.num_agents = num_agents
        self.groups = torch.nn.ModuleDict(
            {s.name: GroupNets(s, cfg.model.size_x, cfg.model.message, cfg.model.actor_gru,
                               rc_weights=cfg.model.rc_weights,
                               action_log_std=cfg.model.action_log_std,
                               critic_memory=cfg.model.critic_memory)
             for s in specs})
        self.max_actions = max(s.num_actions for s in specs)
        if len({s.continuous for s in specs}) > 1:
            raise ValueError("a team's agents must all act in Box spaces or all in Discrete ones (envs/imported.py)")
        self.continuous = specs[0].continuous  # a Box head: float actions
        self.action_dist = specs[0].action_dist  # which Box head (GroupSpec.action_dist)
        self.action_squash = cfg.model.action_squash  # how a Gaussian sample reaches the env (envs/box_actions.py)
        self.message_dim = specs[0].message_dim
        self.gru_size = next(iter(self.groups.values())).gru_size
        self.single = len(specs) == 1
        self._index = [torch.tensor(s.agents) for s in specs]
        order = np.concatenate([s.agents for s in specs])
        self._inverse = torch.from_numpy(np.argsort(order))
        # Walking the module tree costs more than a small rollout's arithmetic; the parameters
        # never change identity (loading copies into them), so they are listed once.
        self._named = [(g, n, p) for g, nets in self.groups.items() for n, p in nets.named_parameters()]

    def messages(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., J, D] -> [..., J, message_dim]."""
        if self.message_dim == 0:
            return obs.new_zeros(*obs.shape[:-1], 0)
        if self.single:
            s = self.specs[0]
            return self.groups[s.name].messages(obs[..., : s.obs_dim])
        outs = [self.groups[s.name].messages(obs.index_select(-2, idx)[..., : s.obs_dim])
                for s, idx in zip(self.specs, self._index)]
        return torch.cat(outs, dim=-2).index_select(-2, self._inverse)

    def logits(self, obs: torch.Tensor, rc: torch.Tensor, hidden: torch.Tensor | None = None):
        """[..., J, D], [..., J, rc] -> logits [..., J, max_actions] (padded with PAD_LOGIT), next hidden.
        A continuous team's are the Gaussian means instead, or a Kumaraswamy head's raw concentrations
        [..., J, 2 * max_actions] (padded with 0: see ``padded_head`` and ``action_mask``)."""
        if self.single:
            s = self.specs[0]
            return self.groups[s.name].logits(obs[..., : s.obs_dim], rc, hidden)
        outs, hiddens = [], []
        for s, idx in zip(self.specs, self._index):
            h = hidden.index_select(-2, idx) if hidden is not None else None
            lg, h2 = self.groups[s.name].logits(obs.index_select(-2, idx)[..., : s.obs_dim],
                                                rc.index_select(-2, idx), h)
            outs.append(self.padded_head(lg, s))
            hiddens.append(h2)
        logits = torch.cat(outs, dim=-2).index_select(-2, self._inverse)
        h_next = torch.cat(hiddens, dim=-2).index_select(-2, self._inverse) if hidden is not None else None
        return logits, h_next

    def logits_sequence(self, obs: torch.Tensor, rc: torch.Tensor, hidden0: torch.Tensor,
                        keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A GRU team's logits [T, ..., J, max_actions] over a rollout and the GRU states entering
        steps 0..T [T+1, ..., J, H] (GroupNets.logits_sequence): ``obs`` [T, ..., J, D], ``rc``
        [T, ..., J, rc], ``hidden0`` [..., J, H], ``keep`` [T, ..., J]."""
        if self.single:
            s = self.specs[0]
            return self.groups[s.name].logits_sequence(obs[..., : s.obs_dim], rc, hidden0, keep)
        outs, states = [], []
        for s, idx in zip(self.specs, self._index):
            head, entering = self.groups[s.name].logits_sequence(
                obs.index_select(-2, idx)[..., : s.obs_dim], rc.index_select(-2, idx),
                hidden0.index_select(-2, idx), keep.index_select(-1, idx))
            outs.append(self.padded_head(head, s))
            states.append(entering)
        return (torch.cat(outs, dim=-2).index_select(-2, self._inverse),
                torch.cat(states, dim=-2).index_select(-2, self._inverse))

    def padded_head(self, head: torch.Tensor, spec: GroupSpec) -> torch.Tensor:
        """A group's head outputs widened to the team's ``max_actions`` values: logits with
        PAD_LOGIT, a Box head's with 0; a Kumaraswamy head's raw a's and raw b's each apart, so the
        team's keep the layout of ``kumaraswamy_head.concentrations``."""
        missing = self.max_actions - spec.num_actions
        if missing == 0:
            return head
        if spec.kumaraswamy:
            return torch.nn.functional.pad(head.unflatten(-1, (2, spec.num_actions)), (0, missing)).flatten(-2)
        return torch.nn.functional.pad(head, (0, missing), value=0.0 if self.continuous else PAD_LOGIT)

    def action_log_std(self) -> torch.Tensor:
        """A continuous team's log standard deviations [J, max_actions], each agent's its group's
        (padding entries 0: ``action_mask`` keeps them out of every sum)."""
        rows = [None] * self.num_agents
        for s in self.specs:
            log_std = torch.nn.functional.pad(self.groups[s.name].log_std(), (0, self.max_actions - s.num_actions))
            for j in s.agents:
                rows[j] = log_std
        return torch.stack(rows)

    def action_mask(self) -> torch.Tensor:
        """[J, max_actions] 1.0 on the entries of each agent's Box action, 0.0 on the padding."""
        mask = torch.zeros(self.num_agents, self.max_actions)
        for s in self.specs:
            mask[list(s.agents), : s.num_actions] = 1.0
        return mask

    def values(self, critic_in: torch.Tensor, memory: torch.Tensor | None = None) -> torch.Tensor:
        """[..., J, C] -> [..., J] (C = obs size, or state size broadcast to every agent); ``memory``
        [..., J, H] the GRU states a critic with ``critic_memory`` reads."""
        if self.single:
            s = self.specs[0]
            return self.groups[s.name].value(critic_in[..., : s.critic_dim], memory)
        outs = [self.groups[s.name].value(critic_in.index_select(-2, idx)[..., : s.critic_dim],
                                          memory.index_select(-2, idx) if memory is not None else None)
                for s, idx in zip(self.specs, self._index)]
        return torch.cat(outs, dim=-1).index_select(-1, self._inverse)

    # --- parameters as numpy (the wire and checkpoints see only this) ---------------------
    def param_list(self) -> list[torch.nn.Parameter]:
        return [p for _, _, p in self._named]

    def param_arrays(self) -> dict[str, dict[str, np.ndarray]]:
        out: dict[str, dict[str, np.ndarray]] = {g: {} for g in self.groups}
        for g, n, p in self._named:
            out[g][n] = p.detach().numpy().copy()
        return out

    def grad_arrays(self) -> dict[str, dict[str, np.ndarray]]:
        out: dict[str, dict[str, np.ndarray]] = {g: {} for g in self.groups}
        for g, n, p in self._named:
            out[g][n] = p.grad.numpy().copy() if p.grad is not None else np.zeros(p.shape, np.float32)
        return out

    def load_param_arrays(self, arrays: dict[str, dict[str, np.ndarray]]) -> None:
        with torch.no_grad():
            for g, n, p in self._named:
                p.copy_(torch.from_numpy(np.asarray(arrays[g][n])))

    def shapes(self) -> dict[str, dict[str, tuple[tuple[int, ...], str]]]:
        return {g: {n: (tuple(p.shape), "float32") for n, p in nets.named_parameters()}
                for g, nets in self.groups.items()}
