"""The bounded policy head of Box actions (``--action-dist kumaraswamy``): per action value a
Kumaraswamy(a, b) distribution on [0, 1], its sampling, median, log-probability and entropy
(docs/OWN_ENV.md, "Continuous actions"). The env gets ``low + (high - low) * x``
(``envs.box_actions.scale_unit_actions``); the rollout keeps x, whose log-probability the loss takes.

Why not the Gaussian: on a bounded Box a Gaussian puts mass outside it, which clipping piles onto the
bounds, and its entropy grows without end as it widens (hence its soft cap, ``gaussian_head``); on
mpe spread every Gaussian variant ended with all agents heading for the landmarks' centroid
(docs/RESULTS.md). A distribution on [0, 1] has no mass outside the Box and an entropy bounded above
(0, the uniform's), so an entropy bonus cannot widen it past the uniform and needs no cap.

Why not the Beta, the usual bounded choice: acting must draw from the torch.Generator it is given
(training, the Python API and a deployed agent act alike on the same inputs: tests/test_acting.py),
and torch's Beta samples through Gamma draws of the global RNG, with no generator argument and a
rejection loop whose number of draws varies. Kumaraswamy's CDF 1 - (1 - x^a)^b inverts in closed
form, so one uniform draw of the generator per value is a sample; and its entropy is closed-form,
so the loss's entropy bonus is exact (as the Gaussian's), like its log-probability, which keeps the
exact communication gradient exact (tests/test_kumaraswamy_head.py checks it by finite differences).

Both concentrations are functions of the observation: the actor outputs 2 values per action value,
the raw a's then the raw b's, and a = 1 + softplus(raw_a), b = 1 + softplus(raw_b). Above 1 the
density is unimodal (or uniform) and finite everywhere, so no sample near a bound gets an infinite
log-probability; at 1 and 1 it is the uniform.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

EULER_GAMMA = 0.5772156649015329
# Samples are kept in [EPS, 1 - EPS]: float32 rounds an inverse-CDF draw to exactly 0 or 1 now and
# then, where the log-probability is infinite (log x, or log(1 - x^a)). 1e-6 is far above float32's
# spacing just below 1 (6e-8), so 1 - EPS is a float32 number distinct from 1.
EPS = 1e-6
# The actor's last bias starts here, a = b = 1 + softplus(START_RAW) = 1.5: a broad hump over the
# whole Box (median 0.52), not the uniform a = b = 1 itself, which softplus reaches only at
# raw -> -inf, where its slope (a sigmoid) vanishes and the policy could not sharpen.
START_RAW = math.log(math.expm1(0.5))


def concentrations(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's outputs [..., 2A] (the A raw a's, then the A raw b's) as a, b [..., A], each > 1."""
    raw_a, raw_b = raw.unflatten(-1, (2, raw.shape[-1] // 2)).unbind(-2)
    return 1.0 + F.softplus(raw_a), 1.0 + F.softplus(raw_b)


def inside_unit(x: torch.Tensor) -> torch.Tensor:
    return x.clamp(EPS, 1.0 - EPS)


def kumaraswamy_quantile(a: torch.Tensor, b: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The inverse CDF, (1 - (1 - u)^(1/b))^(1/a), written with log1p and expm1 so that a u near 0
    or 1 keeps its digits; kept inside (0, 1)."""
    return inside_unit(torch.exp(torch.log(-torch.expm1(torch.log1p(-u) / b)) / a))


def sample_kumaraswamy(a: torch.Tensor, b: torch.Tensor, generator: torch.Generator,
                       greedy: bool = False) -> torch.Tensor:
    """One value in (0, 1) per entry of a, b [..., A]: the inverse CDF of one uniform draw of
    ``generator`` per entry; greedy: the median."""
    if greedy:
        return kumaraswamy_median(a, b)
    u = torch.rand(a.shape, generator=generator, dtype=a.dtype)
    return kumaraswamy_quantile(a, b, u)


def kumaraswamy_median(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(1 - 2^(-1/b))^(1/a), the inverse CDF at 1/2. The median and not the mode: it exists for every
    a, b (the mode is at a bound where a or b is 1) and moves smoothly with them."""
    return kumaraswamy_quantile(a, b, torch.full_like(a, 0.5))


def kumaraswamy_log_prob(a: torch.Tensor, b: torch.Tensor, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """log a + log b + (a - 1) log x + (b - 1) log(1 - x^a), summed over the action entries that
    ``mask`` keeps: [..., A] -> [...]. x is clamped into (0, 1) as sampling keeps it, so an absent
    agent's stored 0 gives a finite number (which its zero weight in the loss then drops)."""
    log_x = torch.log(inside_unit(x))
    log_1m_xa = torch.log(-torch.expm1(a * log_x))  # log(1 - x^a), exact where x^a is near 1
    return ((torch.log(a) + torch.log(b) + (a - 1) * log_x + (b - 1) * log_1m_xa) * mask).sum(-1)


def kumaraswamy_entropy(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(1 - 1/b) + (1 - 1/a) H_b - log(a b), H_b = digamma(b + 1) + Euler's gamma (the b-th harmonic
    number), per kept entry, summed: [..., A] -> [...]. At most 0, the uniform's."""
    harmonic_b = torch.digamma(b + 1) + EULER_GAMMA
    return (((1 - 1 / b) + (1 - 1 / a) * harmonic_b - torch.log(a) - torch.log(b)) * mask).sum(-1)
