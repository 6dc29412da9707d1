"""The A3C2 loss of one rollout, with the communication path made exact (docs/METHOD.md:
the exact communication gradient, the loss)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from a3c2.algo.channel import Channel
from a3c2.algo.returns import gae_advantages, nstep_returns
from a3c2.algo.rollout import Rollout
from a3c2.algo.team_networks import Team
from a3c2.config import TrainConfig
from a3c2.net.gaussian_head import gaussian_entropy, gaussian_log_prob
from a3c2.net.kumaraswamy_head import concentrations, kumaraswamy_entropy, kumaraswamy_log_prob


@dataclass
class LossParts:
    total: torch.Tensor
    policy: torch.Tensor
    value: torch.Tensor
    entropy: torch.Tensor

    def stats(self) -> dict[str, float]:
        return {"loss/policy": float(self.policy), "loss/value": float(self.value), "loss/entropy": float(self.entropy)}


def policy_logits(team: Team, channel: Channel, ro: Rollout,
                  comm_gradient: str = "through") -> tuple[torch.Tensor, torch.Tensor | None]:
    """Logits [T, B, J, A] of every step, recomputed through the channel from stored draws, and a
    GRU actor's states entering steps 0..T [T+1, B, J, H] (None for a feed-forward actor)."""
    sent = team.messages(ro.send_obs)
    if comm_gradient == "stop":
        sent = sent.detach()
    rc = channel.receive(sent, ro.delivered, ro.noise, ro.jumbled, ro.roles)
    obs = ro.obs[:-1]
    if ro.hidden0 is None:
        return team.logits(obs, rc)[0], None
    return team.logits_sequence(obs, rc, ro.hidden0, ro.keep_hidden)


def log_softmax(logits: torch.Tensor) -> torch.Tensor:
    """``torch.log_softmax`` over the last dim, written out: over a handful of actions the
    library kernel is slower than these three elementwise passes (forward and backward)."""
    z = logits - logits.detach().amax(-1, keepdim=True)
    return z - z.exp().sum(-1, keepdim=True).log()


def gaussian_terms(team: Team, means: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A continuous team's log-probability of the sampled actions and entropy, each [T, B, J]."""
    log_std, mask = team.action_log_std(), team.action_mask()
    entropy = gaussian_entropy(log_std, mask).expand(means.shape[:-1])
    return gaussian_log_prob(means, log_std, actions.to(means.dtype), mask), entropy


def kumaraswamy_terms(team: Team, raw: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A Kumaraswamy team's log-probability of its stored draws in (0, 1) and entropy, each [T, B, J]
    (both concentrations are the actor's, so the entropy is per step, not one per group)."""
    a, b = concentrations(raw)
    mask = team.action_mask()
    return kumaraswamy_log_prob(a, b, actions.to(a.dtype), mask), kumaraswamy_entropy(a, b, mask)


def advantages(ro: Rollout, values: torch.Tensor, cfg: TrainConfig) -> torch.Tensor:
    """R - V [T, B, J], with the gradient of V in it (so its square is the value loss): R the
    n-step return, or with ``gae_lambda`` < 1 the GAE(lambda) advantage plus V detached."""
    if cfg.gae_lambda == 1.0:
        return nstep_returns(ro.rewards, ro.ended, values[-1].detach(), cfg.gamma) - values[:-1]
    detached = values.detach()
    target = gae_advantages(ro.rewards, ro.ended, detached, cfg.gamma, cfg.gae_lambda) + detached[:-1]
    return target - values[:-1]


def a3c2_loss(team: Team, channel: Channel, ro: Rollout, cfg: TrainConfig,
              entropy_beta: float | None = None) -> LossParts:
    """The loss of one rollout; ``entropy_beta`` (an adapted beta, a3c2/algo/entropy_weight.py)
    in place of ``cfg.entropy_beta`` where given."""
    beta = cfg.entropy_beta if entropy_beta is None else entropy_beta
    logits, memory = policy_logits(team, channel, ro, cfg.comm_gradient)
    # A critic with the actor's memory reads it detached: the value loss leaves the GRU to the policy.
    values = team.values(ro.critic_in, memory.detach() if memory is not None else None)  # [T+1, B, J]
    # An agent absent at T (a car not yet entered) has no meaningful V(o_T): its value is unused,
    # since its part has ended or it has no step in this rollout.
    advantage = advantages(ro, values, cfg)
    if team.continuous and team.action_dist == "kumaraswamy":
        taken, entropy = kumaraswamy_terms(team, logits, ro.actions)
    elif team.continuous:
        taken, entropy = gaussian_terms(team, logits, ro.actions)
    else:
        log_probs = log_softmax(logits)
        taken = log_probs.gather(-1, ro.actions.unsqueeze(-1)).squeeze(-1)
        probs = log_probs.exp()
        entropy = -torch.where(probs > 0, probs * log_probs, torch.zeros_like(probs)).sum(-1)
    mask = ro.alive
    n = mask.sum().clamp(min=1.0)
    policy = -(taken * advantage.detach() * mask).sum() / n
    value = (advantage.pow(2) * mask).sum() / n
    mean_entropy = (entropy * mask).sum() / n
    total = policy + cfg.value_coef * value - beta * mean_entropy
    return LossParts(total, policy.detach(), value.detach(), mean_entropy.detach())
