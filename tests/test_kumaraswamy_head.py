"""The Kumaraswamy head of Box actions (a3c2/net/kumaraswamy_head.py): its numbers against torch's
distribution, Monte Carlo and the analytic CDF; its draws from the given generator only; the exact
communication gradient through it; the team's padding of its outputs; and the refusals of what it
cannot take (an infinite bound, the Gaussian's sigmoid squash)."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from a3c2 import api
from a3c2.algo.channel import Channel
from a3c2.algo.env_shape import EnvShape, check_bounded_for_kumaraswamy
from a3c2.algo.loss import a3c2_loss
from a3c2.algo.team_networks import Team, group_specs
from a3c2.cli import main
from a3c2.config import Config, ConfigError
from a3c2.net.kumaraswamy_head import (
    EPS,
    START_RAW,
    concentrations,
    kumaraswamy_entropy,
    kumaraswamy_log_prob,
    kumaraswamy_median,
    kumaraswamy_quantile,
    sample_kumaraswamy,
)
from envs.box_actions import BoxActions, scale_unit_actions
from tests.algo_fixtures import assert_loss_gradient_matches_central_differences, sized_shape, tiny_config, tiny_rollout
from tests.test_comm_gradient import finite_difference_check

A = torch.tensor([1.0 + 1e-9, 1.2, 3.0, 1.5, 9.0, 1.05], dtype=torch.float64)
B = torch.tensor([1.0 + 1e-9, 2.0, 1.1, 7.0, 4.0, 30.0], dtype=torch.float64)


def cdf(a, b, x):
    return 1 - (1 - x ** a) ** b


# --------------------------------------------------------------------------- the numbers


def test_log_prob_is_torchs_kumaraswamy_and_padding_counts_nothing():
    x = torch.tensor([0.5, 0.3, 0.9, 0.05, 0.999, 1e-4], dtype=torch.float64)
    reference = torch.distributions.Kumaraswamy(A, B).log_prob(x)
    ones = torch.ones_like(A)
    assert kumaraswamy_log_prob(A, B, x, ones).item() == pytest.approx(reference.sum().item(), rel=1e-12)
    mask = torch.tensor([1.0, 1.0, 0.0, 1.0, 0.0, 0.0], dtype=torch.float64)
    assert kumaraswamy_log_prob(A, B, x, mask).item() == pytest.approx((reference * mask).sum().item(), rel=1e-12)
    # An absent agent's stored 0, and a value at 1: finite (clamped as sampling clamps), so a zero weight drops them.
    edges = kumaraswamy_log_prob(A[:2], B[:2], torch.tensor([0.0, 1.0], dtype=torch.float64), ones[:2])
    assert math.isfinite(edges.item())


def test_entropy_is_torchs_and_the_monte_carlo_estimate():
    ones = torch.ones_like(A)
    reference = torch.distributions.Kumaraswamy(A, B).entropy()
    assert kumaraswamy_entropy(A, B, ones).item() == pytest.approx(reference.sum().item(), rel=1e-10)
    # -E[log p(x)] over 200000 draws of each entry, one at a time (mask one entry in).
    n = 200_000
    draws = sample_kumaraswamy(A.expand(n, -1), B.expand(n, -1), torch.Generator().manual_seed(0))
    for i in range(len(A)):
        mask = torch.zeros_like(A)
        mask[i] = 1.0
        log_p = kumaraswamy_log_prob(A, B, draws, mask)
        se = log_p.std().item() / math.sqrt(n)
        assert -log_p.mean().item() == pytest.approx(kumaraswamy_entropy(A, B, mask).item(), abs=5 * se + 1e-9), i
    # The uniform's is 0, and every other one is below it.
    assert kumaraswamy_entropy(A[:1], B[:1], ones[:1]).item() == pytest.approx(0.0, abs=1e-8)
    assert (torch.distributions.Kumaraswamy(A[1:], B[1:]).entropy() < 0).all()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_inverse_cdf_samples_follow_the_analytic_cdf(dtype):
    n = 20_000
    for a, b in zip(A.tolist(), B.tolist()):
        ta, tb = torch.full((n,), a, dtype=dtype), torch.full((n,), b, dtype=dtype)
        x = np.sort(sample_kumaraswamy(ta, tb, torch.Generator().manual_seed(3)).double().numpy())
        assert x.min() >= EPS * (1 - 1e-6) and x.max() <= 1 - EPS * (1 - 1e-6)  # strictly inside (0, 1)
        analytic = cdf(a, b, x)
        ks = max(np.max(np.arange(1, n + 1) / n - analytic), np.max(analytic - np.arange(n) / n))
        assert ks < 0.015, (a, b, ks)  # the 0.1% critical value at n = 20000 is 0.0138


def test_the_median_is_the_median():
    median = kumaraswamy_median(A, B)
    assert cdf(A, B, median).tolist() == pytest.approx([0.5] * len(A), abs=1e-12)
    assert median.tolist() == pytest.approx(((1 - 2 ** (-1 / B)) ** (1 / A)).tolist(), rel=1e-12)
    draws = sample_kumaraswamy(A.expand(40_000, -1), B.expand(40_000, -1), torch.Generator().manual_seed(1))
    assert (draws < median).double().mean(0).tolist() == pytest.approx([0.5] * len(A), abs=0.01)
    g = torch.Generator().manual_seed(1)
    before = g.get_state()
    assert torch.equal(sample_kumaraswamy(A, B, g, greedy=True), median)
    assert torch.equal(g.get_state(), before)  # greedy draws nothing


def test_samples_come_from_the_given_generator_alone():
    torch.manual_seed(0)
    global_state = torch.get_rng_state()
    one = sample_kumaraswamy(A, B, torch.Generator().manual_seed(7))
    two = sample_kumaraswamy(A, B, torch.Generator().manual_seed(7))
    assert torch.equal(one, two) and torch.equal(torch.get_rng_state(), global_state)
    # One uniform per entry, through the inverse CDF.
    u = torch.rand(A.shape, generator=torch.Generator().manual_seed(7), dtype=A.dtype)
    assert torch.equal(one, kumaraswamy_quantile(A, B, u))
    # A uniform of exactly 0 or near 1 lands just inside the bounds.
    ends = kumaraswamy_quantile(A[:2], B[:2], torch.tensor([0.0, 1 - 1e-16], dtype=torch.float64))
    assert ends.tolist() == pytest.approx([EPS, 1 - EPS], abs=1e-12)


def test_concentrations_split_the_outputs_and_exceed_one():
    raw = torch.tensor([[-50.0, 0.0, START_RAW, 3.0, 50.0, -1.0]])
    a, b = concentrations(raw)
    assert a.tolist()[0] == pytest.approx([1.0, 1 + math.log(2), 1.5], rel=1e-6)
    assert b.tolist()[0] == pytest.approx([1 + math.log1p(math.e ** 3), 51.0, 1 + math.log1p(math.e ** -1)], rel=1e-6)


# --------------------------------------------------------------------------- a team with this head


def kumaraswamy_config(**channel):
    cfg = tiny_config(**channel)
    cfg.model.action_dist = "kumaraswamy"
    return cfg.check()


def kumaraswamy_team(cfg, dims=(2, 2, 2), seed=0):
    torch.manual_seed(seed)
    specs = group_specs(cfg, sized_shape(3, (2,) * 3, dims, tuple(f"agent{j}" for j in range(3)), continuous=True))
    team = Team(cfg, specs, 3).double()
    with torch.no_grad():  # the last biases away from their shared start, so each agent's own one is checked
        for k, nets in enumerate(team.groups.values()):
            nets.actor._linears[-1].bias.add_(torch.linspace(-0.5, 0.5, 2 * nets.spec.num_actions) * (k + 1))
    return team, Channel(cfg.channel, 3, cfg.model.comm_channels)


def unit_rollout(cfg, width=2, **kw):
    ro = tiny_rollout(cfg, **kw)
    t, b, j = ro.rewards.shape
    ro.actions = torch.from_numpy(np.random.default_rng(5).uniform(0.01, 0.99, size=(t, b, j, width)))
    return ro


def test_the_actor_outputs_two_concentrations_per_value_starting_near_one_and_a_half():
    cfg = kumaraswamy_config()
    team, _ = kumaraswamy_team(cfg, dims=(1, 2, 3), seed=0)
    assert [nets.actor._linears[-1].out_features for nets in team.groups.values()] == [2, 4, 6]
    assert not any("log_std" in name for name, _ in team.groups["agent0"].named_parameters())
    fresh = Team(cfg, team.specs, 3)
    a, b = concentrations(fresh.logits(torch.zeros(1, 3, 2), torch.zeros(1, 3, team.specs[0].rc_dim))[0])
    kept = fresh.action_mask().bool()
    assert a[0][kept].tolist() == pytest.approx([1.5] * 6, rel=1e-6)  # zero input: the bias alone
    assert b[0][kept].tolist() == pytest.approx([1.5] * 6, rel=1e-6)


def test_the_team_pads_each_concentration_apart():
    # Agents with 1, 2 and 3 action values: the team's head is [raw a (3), raw b (3)] per agent.
    cfg = kumaraswamy_config()
    team, _ = kumaraswamy_team(cfg, dims=(1, 2, 3))
    obs, rc = torch.randn(4, 3, 2, dtype=torch.float64), torch.randn(4, 3, team.specs[0].rc_dim, dtype=torch.float64)
    head, _ = team.logits(obs, rc)
    assert head.shape == (4, 3, 6)
    for j, nets in enumerate(team.groups.values()):
        own_a, own_b = concentrations(nets.logits(obs[:, j], rc[:, j])[0])
        a, b = concentrations(head[:, j])
        torch.testing.assert_close(a[:, : j + 1], own_a)
        torch.testing.assert_close(b[:, : j + 1], own_b)


@pytest.mark.parametrize("channel", [{}, {"receive": "mean"}, {"noise": 0.3}])
def test_comm_gradient_through_the_kumaraswamy_head_matches_finite_differences(channel):
    cfg = kumaraswamy_config(**channel)
    team, ch = kumaraswamy_team(cfg)
    ro = unit_rollout(cfg, noise=cfg.channel.noise > 0)
    for group in team.groups:
        assert finite_difference_check(team, ch, ro, cfg, group) > 0
    assert sum(p.grad.abs().sum().item() for p in team.groups["agent0"].comm.parameters()) > 0, \
        "the receivers' Kumaraswamy policy loss must reach the sender's communication network"


def test_the_concentrations_gradient_matches_finite_differences_and_padding_counts_nothing():
    # The last bias moves a and b directly: its gradient carries the log-probability's and the entropy's.
    cfg = kumaraswamy_config()
    cfg.train.entropy_beta = 0.5  # a weight the entropy's digamma term shows at
    team, ch = kumaraswamy_team(cfg, dims=(1, 2, 3))
    ro = unit_rollout(cfg, width=3)
    team.zero_grad()
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    for name, nets in team.groups.items():
        assert_loss_gradient_matches_central_differences(
            nets.actor._linears[-1].bias, lambda: a3c2_loss(team, ch, ro, cfg.train).total.detach(), name)
    padded = unit_rollout(cfg, width=3)
    padded.actions[..., 0, 1:] = 0.0  # agent 0 has one action value: the others are padding
    same = a3c2_loss(team, ch, ro, cfg.train).total.item()
    assert a3c2_loss(team, ch, padded, cfg.train).total.item() == pytest.approx(same, rel=1e-12)


# --------------------------------------------------------------------------- the env side and refusals


def test_draws_are_scaled_into_the_box():
    boxes = [BoxActions((0.0, -2.0), (1.0, 2.0), (2,)), BoxActions((-1.0,), (3.0,), (1,))]
    x = np.array([[[0.25, 0.75], [0.5, 0.9]]], np.float32)  # [B=1, J=2, A=2]; agent 1's second value is padding
    assert scale_unit_actions(x, boxes)[0, 0].tolist() == pytest.approx([0.25, 1.0])
    assert scale_unit_actions(x, boxes)[0, 1, 0] == pytest.approx(1.0)
    ends = scale_unit_actions(np.array([[[EPS, 1 - EPS]]], np.float32), boxes[:1])
    assert 0.0 <= ends[0, 0, 0] < 1e-5 and 2.0 - 1e-5 < ends[0, 0, 1] <= 2.0


def test_a_box_with_an_infinite_bound_is_refused_in_one_line(tmp_path):
    cfg = kumaraswamy_config()
    shape = sized_shape(1, (2,), (2,), continuous=True)
    check_bounded_for_kumaraswamy(cfg, shape)  # [-1, 1]^2: bounded
    unbounded = dataclasses.replace(shape, action_boxes=(BoxActions((-1.0, 0.0), (1.0, math.inf), (2,)),))
    with pytest.raises(ConfigError, match=r"finite bounds; agent 0's action value 1 is in \[0.0, inf\]"):
        check_bounded_for_kumaraswamy(cfg, unbounded)
    cfg.model.action_dist = "gaussian"
    check_bounded_for_kumaraswamy(cfg, unbounded)  # the Gaussian takes it
    out = CliRunner().invoke(main, ["train", "--env", "tests.box_env_fixture:make", "--env-arg", "unbounded=true",
                                    "--action-dist", "kumaraswamy", "--out", str(tmp_path / "run")])
    assert out.exit_code == 2, out.output
    assert "echo_0's action value 0 is in [-inf, inf]" in out.output and len(out.output.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_the_gaussians_sigmoid_squash_is_refused_beside_it():
    cfg = kumaraswamy_config()
    cfg.model.action_squash = "sigmoid"
    with pytest.raises(ConfigError, match="--action-squash sigmoid maps a Gaussian sample"):
        cfg.check()


def test_auto_gives_the_kumaraswamy_head_to_bounded_boxes_only():
    cfg = tiny_config()
    assert cfg.model.action_dist == "auto"
    bounded = sized_shape(2, (2, 2), (3, 3), roles=("a", "a"), continuous=True)  # Boxes [-1, 1]
    assert {s.action_dist for s in group_specs(cfg, bounded)} == {"kumaraswamy"}
    cfg.model.action_squash = "sigmoid"  # a squash of Gaussian samples: the Gaussian
    assert {s.action_dist for s in group_specs(cfg, bounded)} == {"gaussian"}
    unbounded = api.make_config(env="tests.box_env_fixture:make", env_kwargs={"unbounded": True})
    assert {s.action_dist for s in group_specs(unbounded, EnvShape.probe(unbounded))} == {"gaussian"}
    discrete = sized_shape(2, (2, 2), (3, 3), roles=("a", "a"))
    assert {s.action_dist for s in group_specs(tiny_config(), discrete)} == {"gaussian"}  # unused there


def test_a_run_saved_before_the_field_existed_keeps_its_gaussian_head():
    saved = json.loads(Config().to_json())
    del saved["model"]["action_dist"]
    assert Config.from_dict(saved).model.action_dist == "gaussian"
    assert Config.from_dict(json.loads(Config().to_json())).model.action_dist == "auto"
