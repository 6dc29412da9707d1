"""The adaptive entropy weight (--entropy-target): the controller's numbers by hand, and the loss
taking the weight it is given."""

import math

import pytest

from a3c2.algo.entropy_weight import BETA_MAX, EntropyWeight
from a3c2.algo.loss import a3c2_loss
from a3c2.config import ConfigError, TrainConfig
from tests.algo_fixtures import tiny_config, tiny_rollout, tiny_team


def weight(beta=0.01, target=0.1, rate=0.05) -> EntropyWeight:
    return EntropyWeight(TrainConfig(entropy_beta=beta, entropy_target=target, entropy_beta_rate=rate))


def test_beta_grows_by_the_entropy_deficit_each_rollout():
    w = weight()
    assert w.observe(0.02) == pytest.approx(0.01 * math.exp(0.05 * 0.08))
    assert w.observe(0.0) == pytest.approx(0.01 * math.exp(0.05 * 0.08) * math.exp(0.05 * 0.1))
    assert w.stats() == {"loss/entropy_beta": w.beta}


def test_beta_shrinks_back_above_the_target_but_never_below_the_configured_beta():
    w = weight()
    for _ in range(100):
        w.observe(0.0)
    high = w.beta
    assert high == pytest.approx(0.01 * math.exp(0.05 * 0.1 * 100))
    assert w.observe(0.3) == pytest.approx(high * math.exp(-0.05 * 0.2))
    for _ in range(1000):
        w.observe(1.5)  # a policy far more random than the target
    assert w.beta == 0.01


def test_beta_is_capped():
    w = weight(rate=10.0)
    for _ in range(20):
        w.observe(0.0)
    assert w.beta == BETA_MAX


def test_without_a_target_beta_stays_fixed_and_is_not_logged():
    w = weight(target=0.0)
    assert [w.observe(h) for h in (0.0, 0.5, 2.0)] == [0.01, 0.01, 0.01]
    assert w.stats() == {}


def test_the_loss_uses_the_weight_it_is_given():
    cfg = tiny_config()
    team, channel = tiny_team(cfg)
    ro = tiny_rollout(cfg)
    fixed = a3c2_loss(team, channel, ro, cfg.train)
    given = a3c2_loss(team, channel, ro, cfg.train, entropy_beta=0.3)
    assert float(given.entropy) == pytest.approx(float(fixed.entropy)) and float(fixed.entropy) > 0
    # total = policy + c * value - beta * entropy: only the last term moves
    moved = float((fixed.total - given.total).detach())
    assert moved == pytest.approx((0.3 - cfg.train.entropy_beta) * float(fixed.entropy))


@pytest.mark.parametrize("fields, message", [
    ({"entropy_target": -0.1}, "--entropy-target"),
    ({"entropy_beta_rate": -1.0}, "--entropy-beta-rate"),
    ({"entropy_target": 0.1, "entropy_beta": 0.0}, "starting --entropy-beta"),
])
def test_bad_entropy_targets_are_refused(fields, message):
    cfg = tiny_config()
    for name, value in fields.items():
        setattr(cfg.train, name, value)
    with pytest.raises(ConfigError, match=message):
        cfg.check()
