"""The entropy weight beta, held fixed or adapted so that the policy's entropy holds at a target.

A fixed beta lets a policy turn deterministic once its advantages outweigh the bonus: on hidden
reward the runs whose mean entropy fell to about 0.01 nats by 6M env steps stopped improving
there, while those that kept 0.04 to 0.08 went on climbing (docs/RESULTS.md, "Hidden reward").
With a target, beta is the multiplier of the constraint "entropy >= target", moved by dual
ascent in log space after each rollout, as SAC tunes its temperature: it grows while the policy
is more certain than the target allows and shrinks back while it is less, never below the
configured beta, so a run behaves as with the fixed weight until its entropy falls to the target.
"""

from __future__ import annotations

import math

from a3c2.config import TrainConfig

# Above this the entropy term would swamp the policy loss, whose scale is the advantages'.
BETA_MAX = 1.0


class EntropyWeight:
    """beta for the next rollout's loss; ``observe`` the entropy measured in the last one."""

    def __init__(self, cfg: TrainConfig):
        self.beta = self.floor = cfg.entropy_beta
        self.target = cfg.entropy_target
        self.rate = cfg.entropy_beta_rate

    @property
    def adaptive(self) -> bool:
        return self.target > 0

    def stats(self) -> dict[str, float]:
        """The beta in use, for the metrics, when it adapts."""
        return {"loss/entropy_beta": self.beta} if self.adaptive else {}

    def after_rollout(self, losses: dict[str, float]) -> dict[str, float]:
        """A rollout's loss statistics with the beta its loss used, then beta moved by its entropy."""
        logged = {**losses, **self.stats()}
        self.observe(losses["loss/entropy"])
        return logged

    def observe(self, entropy: float) -> float:
        """Move beta by exp(rate * (target - entropy)), within [the configured beta, BETA_MAX]; the
        new beta."""
        if self.adaptive:
            step = math.exp(self.rate * (self.target - entropy))
            self.beta = min(BETA_MAX, max(self.floor, self.beta * step))
        return self.beta
