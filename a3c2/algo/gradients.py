"""One rollout in, one clipped gradient per parameter out (the worker's learning step)."""

from __future__ import annotations

import numpy as np
import torch

from a3c2.algo.channel import Channel
from a3c2.algo.loss import a3c2_loss
from a3c2.algo.rollout import Rollout
from a3c2.algo.team_networks import Team
from a3c2.config import TrainConfig


def clip_grad_norm(grads: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale ``grads`` in place to a global L2 norm of at most ``max_norm``; returns the norm before.
    ``torch.nn.utils.clip_grad_norm_`` does the same, but first sorts the tensors by device and
    dtype, which costs more than the arithmetic on a small team's few CPU tensors."""
    norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
    torch._foreach_mul_(grads, (max_norm / (norm + 1e-6)).clamp(max=1.0))
    return norm


def backward_clipped(team: Team, channel: Channel, ro: Rollout, cfg: TrainConfig,
                     entropy_beta: float | None = None) -> dict[str, float]:
    """The A3C2 loss of one rollout, its gradient in each parameter's ``.grad`` (fresh, then clipped
    to ``cfg.max_grad_norm``), and its statistics. A parameter the loss never reaches keeps None.
    ``entropy_beta``: an adapted entropy weight in place of the config's."""
    params = team.param_list()
    for p in params:
        p.grad = None
    parts = a3c2_loss(team, channel, ro, cfg, entropy_beta)
    parts.total.backward()
    norm = clip_grad_norm([p.grad for p in params if p.grad is not None], cfg.max_grad_norm)
    return {**parts.stats(), "loss/grad_norm": float(norm)}


def rollout_gradients(team: Team, channel: Channel, ro: Rollout, cfg: TrainConfig,
                      entropy_beta: float | None = None):
    """Gradients of the A3C2 loss as numpy arrays {group: {name: array}} (zeros where the loss never
    reaches a parameter), and statistics."""
    stats = backward_clipped(team, channel, ro, cfg, entropy_beta)
    return team.grad_arrays(), stats


def summed_gradients(pushes: list[dict]) -> dict:
    """The sum of several gradients {group: {name: array}} of one team, added in list order in
    float32. One gradient is returned as it is (no copy, no arithmetic), so a sum of one is that
    gradient bit for bit. A worker's accumulated push and a server's coalesced step both add here,
    so k rollouts summed by a worker and k pushes summed by a server add the same way."""
    first, *rest = pushes
    if not rest:
        return first
    total = {g: {n: np.array(a, np.float32) for n, a in t.items()} for g, t in first.items()}
    for grads in rest:
        for g, t in total.items():
            for n, a in t.items():
                a += grads[g][n]
    return total
