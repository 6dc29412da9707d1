"""The policy head of Box (continuous) actions: a diagonal Gaussian N(mean, exp(log_std)^2), its
sampling, log-probability and entropy (docs/OWN_ENV.md, "Continuous actions").

Why a plain Gaussian and not a tanh-squashed one: its entropy is closed-form, so the loss's entropy
bonus is exact (a squashed Gaussian's has no closed form and would be a sampled estimate, noise in
the very gradient whose exactness the communication tests check), and its log-probability needs no
change-of-variables term that blows up at the bounds. The sample is kept unclipped in the rollout,
so the log-probability is of what the policy drew; the env gets it clipped into the Box
(``envs.box_actions``), which makes the clipping part of the env's dynamics and leaves the policy
gradient unbiased. The greedy action is the mean, clipped.
"""

from __future__ import annotations

import math

import torch

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def log_std_caps(low, high, squash: str = "clip") -> tuple[float, ...]:
    """Each action value's largest log standard deviation (inf where the Box is unbounded).

    Clipped samples: log of half the Box's width. A wider Gaussian puts its mass at the clipped
    bounds, where the reward no longer depends on the width, so an entropy bonus alone would widen
    it without end (mpe-spread with an entropy weight of 0.1 reached a standard deviation of e^7
    on a [0, 1] Box). Sigmoid-squashed samples: log 2, a sigmoid's input beyond which the samples
    pile up near the two bounds."""
    half = math.log(2.0) if squash == "sigmoid" else None
    return tuple((half if half is not None else math.log((h - lo) / 2)) if math.isfinite(h - lo) else math.inf
                 for lo, h in zip(low, high))


def capped_log_std(raw: torch.Tensor, cap: torch.Tensor) -> torch.Tensor:
    """cap - softplus(cap - raw): about ``raw`` well below the cap, never above it, smooth (so the
    exact gradient stays exact); ``raw`` itself where the cap is inf."""
    finite = torch.isfinite(cap)
    safe = torch.where(finite, cap, torch.zeros_like(cap))  # no inf - inf in the branch not taken
    return torch.where(finite, safe - torch.nn.functional.softplus(safe - raw), raw)


def uncapped_log_std(target: float, cap: float) -> float:
    """The raw value whose capped log std is ``target`` (a target at or above the cap: just under it)."""
    if not math.isfinite(cap):
        return target
    gap = max(cap - target, 0.01)
    return cap - math.log(math.expm1(gap))


def sample_gaussian(mean: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator,
                    greedy: bool = False) -> torch.Tensor:
    """One float action per row of means [..., A] (log_std broadcasts against it); greedy: the mean."""
    if greedy:
        return mean.clone()
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
    return mean + log_std.exp() * eps


def gaussian_log_prob(mean: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor,
                      mask: torch.Tensor) -> torch.Tensor:
    """log N(actions | mean, exp(log_std)^2) summed over the action entries that ``mask`` keeps
    (an agent's padding entries count nothing): [..., A] -> [...]."""
    z = (actions - mean) * torch.exp(-log_std)
    return ((-0.5 * z.pow(2) - log_std - LOG_SQRT_2PI) * mask).sum(-1)


def gaussian_entropy(log_std: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The Gaussian's entropy, 0.5 log(2 pi e) + log_std per kept entry, summed: [..., A] -> [...]."""
    return ((0.5 + LOG_SQRT_2PI + log_std) * mask).sum(-1)
