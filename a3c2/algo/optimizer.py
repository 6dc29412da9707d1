"""The optimizer of a team's global networks: Adam, the communication networks at their own rate,
and the learning-rate schedule. The parameter server and the serial trainer both use it, so they
apply the same update to the same gradient.

Adam is torch's fused CPU kernel (``torch._fused_adam_``) called directly, not through
``torch.optim``: building or stepping any ``torch.optim`` optimizer imports ``torch._dynamo`` first
(1.6 s of CPU on a 2-core machine, as much again as importing torch), which every server process
paid before it could apply its first push. The kernel is the one ``torch.optim.Adam(fused=True)``
calls, with the same state, so the steps are bit for bit the same (tests/test_optimizer.py)."""

from __future__ import annotations

import torch

from a3c2.algo.team_networks import Team
from a3c2.config import TrainConfig


class FusedAdam:
    """Adam (betas 0.9/0.999, eps 1e-8, no weight decay) over parameter groups, each at its own
    ``lr``. ``param_groups`` and ``state`` (per parameter: ``step``, ``exp_avg``, ``exp_avg_sq``)
    are laid out as in ``torch.optim.Adam``, so the checkpoint and the lr schedule read them alike."""

    betas = (0.9, 0.999)
    eps = 1e-8

    def __init__(self, groups: list[dict], lr: float):
        self.param_groups = [{"lr": lr, **group} for group in groups]
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}

    @torch.no_grad()
    def step(self) -> None:
        """One step of every parameter that has a gradient (one fused kernel per group)."""
        for group in self.param_groups:
            params = [p for p in group["params"] if p.grad is not None]
            if not params:
                continue
            states = [self._state_of(p) for p in params]
            steps = [s["step"] for s in states]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, [p.grad for p in params], [s["exp_avg"] for s in states],
                               [s["exp_avg_sq"] for s in states], [], steps, amsgrad=False, lr=group["lr"],
                               beta1=self.betas[0], beta2=self.betas[1], weight_decay=0.0, eps=self.eps,
                               maximize=False, grad_scale=None, found_inf=None)

    def _state_of(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        if p not in self.state:
            self.state[p] = {"step": torch.zeros((), dtype=torch.float32), "exp_avg": torch.zeros_like(p),
                             "exp_avg_sq": torch.zeros_like(p)}
        return self.state[p]


def team_optimizer(team: Team, train: TrainConfig) -> FusedAdam:
    # fused: one kernel for the whole step, 90 us against 376 us for the CPU default's loop
    # over tensors (hidden-reward preset); with small rollouts Adam is much of a server's work.
    return FusedAdam(param_groups(team, train), lr=train.lr)


def param_groups(team: Team, train: TrainConfig) -> list[dict]:
    """Adam's groups: actors and critics at lr, then the communication networks at lr x comm_lr_scale.
    Each group keeps its factor so the lr schedule scales both alike. At a scale of 1 there is
    one group: a second one at the same rate would cost the fused step a quarter more per push."""
    scale = train.comm_lr_scale
    comm = [p for nets in team.groups.values() if nets.comm is not None for p in nets.comm.parameters()]
    if scale == 1.0 or not comm:
        return [{"params": list(team.parameters()), "lr_scale": 1.0}]
    in_comm = {id(p) for p in comm}
    rest = [p for p in team.parameters() if id(p) not in in_comm]
    return [{"params": rest, "lr_scale": 1.0}, {"params": comm, "lr": train.lr * scale, "lr_scale": scale}]


def update_learning_rate(optimizer: FusedAdam, train: TrainConfig, env_steps: int) -> None:
    """Adam's learning rate for a run that has taken ``env_steps`` (``lr_schedule``)."""
    if train.lr_schedule == "constant":
        return
    lr = train.lr * max(0.0, 1.0 - env_steps / train.max_steps)
    for group in optimizer.param_groups:
        group["lr"] = lr * group["lr_scale"]
