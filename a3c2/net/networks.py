"""The three networks of a parameter group: actor pi(a | o, rc), critic V(o) and communication M(o),
sized as in Table 1 of the paper (docs/METHOD.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from a3c2.net.gaussian_head import capped_log_std, uncapped_log_std
from a3c2.net.kumaraswamy_head import START_RAW


class MLP(nn.Sequential):
    """Linear layers with ReLU between them, as ``nn.Sequential`` holds and names them
    (``0.weight``, ``2.weight``, ...); ``forward`` calls the ops directly, because at these
    sizes one module call per layer costs more than the layer's arithmetic."""

    def __init__(self, *layers: nn.Module):
        super().__init__(*layers)
        self._linears = [m for m in layers if isinstance(m, nn.Linear)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        *hidden, last = self._linears
        for linear in hidden:
            x = torch.relu(F.linear(x, linear.weight, linear.bias))
        return F.linear(x, last.weight, last.bias)


def glorot_mlp(sizes: list[int]) -> MLP:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        linear = nn.Linear(n_in, n_out)
        nn.init.xavier_uniform_(linear.weight)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return MLP(*layers)


def binary_straight_through(x: torch.Tensor) -> torch.Tensor:
    """Bits in {-1, +1} forward; the gradient of tanh backward (so messages stay trainable)."""
    soft = torch.tanh(x)
    hard = torch.where(soft >= 0, torch.ones_like(soft), -torch.ones_like(soft))
    return soft + (hard - soft).detach()


@dataclass(frozen=True)
class GroupSpec:
    """What a group's networks must fit: its agents and their sizes."""

    name: str
    agents: tuple[int, ...]
    obs_dim: int
    num_actions: int  # outputs of the policy head: Discrete logits, or a Box action's values
    critic_dim: int  # obs_dim, or the state size for a centralized critic
    rc_dim: int  # size of the received-communication input
    message_dim: int  # outputs of the communication network (CC, or CC per receiver)
    continuous: bool = False  # a Box head (Gaussian or Kumaraswamy: ``action_dist``), else a softmax
    # A Gaussian head's largest log std per action value (gaussian_head.log_std_caps); () none
    log_std_caps: tuple[float, ...] = ()
    # A Box head's distribution (ModelConfig.action_dist): gaussian (a3c2/net/gaussian_head.py) or
    # kumaraswamy (a3c2/net/kumaraswamy_head.py); not looked at where the actions are Discrete.
    action_dist: str = "gaussian"

    @property
    def kumaraswamy(self) -> bool:
        return self.continuous and self.action_dist == "kumaraswamy"

    @property
    def head_size(self) -> int:
        """The actor's outputs: num_actions, or a Kumaraswamy head's two concentrations per value."""
        return 2 * self.num_actions if self.kumaraswamy else self.num_actions


class GroupNets(nn.Module):
    """One parameter group's actor, critic and communication network (Table 1's sizes)."""

    def __init__(self, spec: GroupSpec, size_x: int, message: str = "tanh", actor_gru: bool = False,
                 with_critic: bool = True, rc_weights: str = "glorot", action_log_std: float = 0.0,
                 critic_memory: bool = False):
        super().__init__()
        self.spec = spec
        self.message = message
        self.actor_gru = actor_gru
        h1, h2, hc = 20 * size_x, 10 * size_x, 10 * size_x
        if actor_gru:
            self.actor_body = glorot_mlp([spec.obs_dim + spec.rc_dim, h1])
            self.actor_gru_cell = nn.GRUCell(h1, h2)
            self.actor_head = glorot_mlp([h2, spec.head_size])
        else:
            self.actor = glorot_mlp([spec.obs_dim + spec.rc_dim, h1, h2, spec.head_size])
        if spec.kumaraswamy:
            # Both concentrations start at 1.5 where the last layer's Glorot weights add nothing, near it
            # elsewhere: a broad distribution over the Box (kumaraswamy_head.START_RAW says why not 1).
            with torch.no_grad():
                (self.actor_head if actor_gru else self.actor)._linears[-1].bias.fill_(START_RAW)
        elif spec.continuous:
            # The head's outputs are the Gaussian's mean; its log standard deviation is one learned
            # value per action entry, not a function of the observation (as A3C's continuous runs and
            # PPO do): the entropy then has no sampled term and the exploration cannot collapse on a
            # single observation. Named "actor_..." so deploy keeps it with the actor. It is soft-capped
            # at half the Box's width (``log_std``); the raw start is the one whose capped value is
            # ``action_log_std``.
            caps = spec.log_std_caps or (math.inf,) * spec.num_actions
            self.register_buffer("log_std_cap", torch.tensor(caps, dtype=torch.float32), persistent=False)
            start = [uncapped_log_std(float(action_log_std), cap) for cap in caps]
            self.actor_log_std = nn.Parameter(torch.tensor(start, dtype=torch.float32))
        if rc_weights == "zero":
            first = (self.actor_body if actor_gru else self.actor)._linears[0]
            with torch.no_grad():
                first.weight[:, spec.obs_dim:] = 0.0
        # A deployed agent acts without its critic (a training device only): it is never built.
        # With ``critic_memory`` the critic's input ends with the GRU actor's state (ModelConfig).
        self.critic_memory = critic_memory and actor_gru
        critic_in = spec.critic_dim + (h2 if self.critic_memory else 0)
        self.critic = glorot_mlp([critic_in, h1, h2, 1]) if with_critic else None
        self.comm = glorot_mlp([spec.obs_dim, hc, spec.message_dim]) if spec.message_dim > 0 else None

    @property
    def gru_size(self) -> int:
        return self.actor_gru_cell.hidden_size if self.actor_gru else 0

    def messages(self, obs: torch.Tensor) -> torch.Tensor:
        """Outgoing messages [..., message_dim] for observations [..., obs_dim]."""
        raw = self.comm(obs)
        return binary_straight_through(raw) if self.message == "binary" else torch.tanh(raw)

    def logits(self, obs: torch.Tensor, rc: torch.Tensor, hidden: torch.Tensor | None = None):
        """The policy head's outputs, action logits, a Box action's mean or a Kumaraswamy head's raw
        concentrations (and the next GRU state when the actor has one)."""
        x = torch.cat([obs, rc], dim=-1) if rc.shape[-1] else obs
        if not self.actor_gru:
            return self.actor(x), None
        h = self._gru_step(self._gru_input_gates(x), hidden)
        return self.actor_head(h), h

    def _gru_input_gates(self, x: torch.Tensor) -> torch.Tensor:
        """The GRU's input projection W_i [r z n] of the body's output, [..., 3H]."""
        cell = self.actor_gru_cell
        return F.linear(torch.relu(self.actor_body(x)), cell.weight_ih, cell.bias_ih)

    def _gru_step(self, gates_in: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One step of nn.GRUCell from its input gates, written out: ``torch.gru_cell`` projects the
        input again at every step, and at a hidden size of 20 its separate kernels cost more than
        these few ops (r, z, n in the cell's weight order)."""
        cell, size = self.actor_gru_cell, self.gru_size
        in_rz, in_n = gates_in.split([2 * size, size], dim=-1)
        h_rz, h_n = F.linear(h, cell.weight_hh, cell.bias_hh).split([2 * size, size], dim=-1)
        r, z = torch.sigmoid(in_rz + h_rz).chunk(2, dim=-1)
        n = torch.tanh(in_n + r * h_n)
        return n + z * (h - n)

    def logits_sequence(self, obs: torch.Tensor, rc: torch.Tensor, hidden0: torch.Tensor,
                        keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A GRU actor's head outputs [T, ..., A] over a whole rollout, ``obs`` [T, ..., D] and ``rc``
        [T, ..., rc]: the state ``hidden0`` [..., H] enters step 0, and step t starts from the state
        times ``keep[t]`` [T, ...] (0 where an episode begins). The same numbers as T calls of
        ``logits``, but the body, the GRU's input projection and the head each run once over all T
        steps and only the recurrence loops. Also the states entering steps 0..T [T+1, ..., H] (the
        last one the state after step T-1, before any reset at T)."""
        x = torch.cat([obs, rc], dim=-1) if rc.shape[-1] else obs
        gates_in = self._gru_input_gates(x)
        h, entering, states = hidden0, [], []
        for t in range(x.shape[0]):
            h = h * keep[t].unsqueeze(-1)
            entering.append(h)
            h = self._gru_step(gates_in[t], h)
            states.append(h)
        return self.actor_head(torch.stack(states)), torch.stack([*entering, h])

    def log_std(self) -> torch.Tensor:
        """A Gaussian head's log standard deviations [num_actions], soft-capped (gaussian_head.py)."""
        return capped_log_std(self.actor_log_std, self.log_std_cap.to(self.actor_log_std.dtype))

    def value(self, critic_in: torch.Tensor, memory: torch.Tensor | None = None) -> torch.Tensor:
        """V [...] of ``critic_in`` [..., C], with the GRU state ``memory`` [..., H] where the critic
        reads it (``critic_memory``)."""
        if self.critic_memory:
            critic_in = torch.cat([critic_in, memory], dim=-1)
        return self.critic(critic_in).squeeze(-1)
