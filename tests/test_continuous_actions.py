"""Box (continuous) actions: the Gaussian head's numbers, the exact communication gradient through
it, the env side (validation, clipping, random policy), and a Box team of either head (Gaussian or
Kumaraswamy: tests/test_kumaraswamy_head.py has the latter's numbers) that trains, evaluates from its
checkpoint (the Python API and ``a3c2 eval``), acts from the Python API and deploys (serial) with
float actions."""

import json
import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from gymnasium import spaces

import envs
from a3c2 import api
from a3c2.algo.acting import act_step
from a3c2.algo.build_team import build_team
from a3c2.algo.channel import Channel
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.loss import a3c2_loss
from a3c2.algo.team_networks import Team, group_specs
from a3c2.cli import main
from a3c2.net.gaussian_head import (
    capped_log_std,
    gaussian_entropy,
    gaussian_log_prob,
    log_std_caps,
    sample_gaussian,
)
from a3c2.run.directory import load_run
from a3c2.tools.evaluation import evaluate
from a3c2.wire.codec import WireError
from deploy.messages import Action, decode_from_agent, encode_action
from deploy.serial import run_serial
from deploy.team_layout import team_layout
from envs.box_actions import BoxActions, check_box_actions, clip_team_actions, squash_team_actions, to_env_actions
from envs.random_policy import random_policy
from tests.algo_fixtures import assert_loss_gradient_matches_central_differences, sized_shape, tiny_config, tiny_rollout
from tests.test_comm_gradient import finite_difference_check


def gaussian_config(**channel):
    """tiny_config with the Gaussian head asked for by name: its Boxes are bounded, where auto
    picks the Kumaraswamy head (tests/test_kumaraswamy_head.py has that head's own cases)."""
    cfg = tiny_config(**channel)
    cfg.model.action_dist = "gaussian"
    return cfg

ECHO = "tests.box_env_fixture:make"


# --------------------------------------------------------------------------- the head's numbers


def test_log_prob_and_entropy_are_the_gaussians_by_hand():
    mean = torch.tensor([[0.5, -1.0, 9.0]], dtype=torch.float64)
    log_std = torch.tensor([0.0, math.log(2.0), 3.0], dtype=torch.float64)
    action = torch.tensor([[1.5, 0.0, -7.0]], dtype=torch.float64)
    mask = torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64)  # the last entry is padding
    # N(1.5 | 0.5, 1): -0.5 - log sqrt(2 pi); N(0 | -1, 2^2): -0.5 * 0.25 - log 2 - log sqrt(2 pi)
    by_hand = (-0.5 - 0.5 * math.log(2 * math.pi)) + (-0.125 - math.log(2.0) - 0.5 * math.log(2 * math.pi))
    assert gaussian_log_prob(mean, log_std, action, mask).item() == pytest.approx(by_hand, rel=1e-12)
    # Entropy of N(., s^2): 0.5 * log(2 pi e s^2), summed over the two real entries.
    entropy = 0.5 * math.log(2 * math.pi * math.e) + 0.5 * math.log(2 * math.pi * math.e * 4.0)
    assert gaussian_entropy(log_std, mask).item() == pytest.approx(entropy, rel=1e-12)
    reference = torch.distributions.Normal(mean[0, :2], log_std[:2].exp())
    assert gaussian_log_prob(mean, log_std, action, mask).item() == pytest.approx(
        reference.log_prob(action[0, :2]).sum().item(), rel=1e-12)


def test_sampling_draws_mean_plus_std_noise_and_greedy_is_the_mean():
    mean, log_std = torch.full((20000, 2), 0.3), torch.tensor([math.log(0.5), math.log(2.0)])
    draws = sample_gaussian(mean, log_std, torch.Generator().manual_seed(0))
    assert draws.mean(0).tolist() == pytest.approx([0.3, 0.3], abs=0.05)
    assert draws.std(0).tolist() == pytest.approx([0.5, 2.0], rel=0.03)
    torch.testing.assert_close(sample_gaussian(mean, log_std, torch.Generator(), greedy=True), mean)


# --------------------------------------------------------------------------- the exact gradient


def box_team(cfg, num_agents=3, obs_dim=2, dims=(2, 2, 2), roles=None, seed=0):
    torch.manual_seed(seed)
    roles = roles or tuple(f"agent{j}" for j in range(num_agents))
    specs = group_specs(cfg, sized_shape(num_agents, (obs_dim,) * num_agents, dims, roles, continuous=True))
    team = Team(cfg, specs, num_agents).double()
    with torch.no_grad():  # log-stds away from their shared start, so each agent's own one is checked
        for k, nets in enumerate(team.groups.values()):
            nets.actor_log_std.add_(0.1 * (k + 1))
    return team, Channel(cfg.channel, num_agents, cfg.model.comm_channels)


def box_rollout(cfg, width=2, **kw):
    ro = tiny_rollout(cfg, **kw)
    t, b, j = ro.rewards.shape
    ro.actions = torch.from_numpy(np.random.default_rng(5).normal(size=(t, b, j, width)))
    return ro


@pytest.mark.parametrize("channel", [{}, {"receive": "mean"}, {"noise": 0.3}, {"p_jumble": 0.5}])
def test_comm_gradient_of_a_box_team_matches_finite_differences(channel):
    cfg = gaussian_config(**channel)
    team, ch = box_team(cfg)
    jumbled = None
    if cfg.channel.p_jumble:
        jumbled = np.zeros((4, 2, 3, 3), bool)
        jumbled[1:, :, 1, 0] = True
    ro = box_rollout(cfg, noise=cfg.channel.noise > 0, jumbled=jumbled)
    assert team.continuous
    for group in team.groups:
        assert finite_difference_check(team, ch, ro, cfg, group) > 0
    assert sum(p.grad.abs().sum().item() for p in team.groups["agent0"].comm.parameters()) > 0, \
        "the receivers' Gaussian policy loss must reach the sender's communication network"


def test_log_std_gradient_matches_finite_differences_with_padded_actions():
    # Agents with Box actions of 1, 2 and 3 values: the padding entries must count nothing.
    cfg = gaussian_config()
    team, ch = box_team(cfg, dims=(1, 2, 3))
    ro = box_rollout(cfg, width=3)
    team.zero_grad()
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    for name, nets in team.groups.items():
        assert_loss_gradient_matches_central_differences(
            nets.actor_log_std, lambda: a3c2_loss(team, ch, ro, cfg.train).total.detach(), name)
    padded = ro.actions.clone()
    padded[..., 0, 1:] = 99.0  # agent 0 has one action value: the others are padding
    ro_padded = box_rollout(cfg, width=3)
    ro_padded.actions = padded
    same = a3c2_loss(team, ch, ro, cfg.train).total.item()
    assert a3c2_loss(team, ch, ro_padded, cfg.train).total.item() == pytest.approx(same, rel=1e-12)


def test_log_std_is_soft_capped_at_half_the_box_width():
    # Box [0, 1] (cap log 0.5), [-2, 2] (cap log 2) and unbounded (no cap), by hand.
    caps = log_std_caps((0.0, -2.0, -math.inf), (1.0, 2.0, math.inf))
    assert caps == (math.log(0.5), math.log(2.0), math.inf)
    cap = torch.tensor(caps, dtype=torch.float64)
    raw = torch.tensor([math.log(0.5), -3.0, 5.0], dtype=torch.float64, requires_grad=True)
    out = capped_log_std(raw, cap)
    expected = [math.log(0.5) - math.log(2.0), math.log(2.0) - math.log1p(math.exp(math.log(2.0) + 3.0)), 5.0]
    assert out.tolist() == pytest.approx(expected, rel=1e-12)
    out.sum().backward()  # d/draw = sigmoid(cap - raw): 1/2 at the cap, 1 where uncapped; no NaN
    assert raw.grad.tolist() == pytest.approx([0.5, 1 / (1 + math.exp(-(math.log(2.0) + 3.0))), 1.0], rel=1e-12)
    # However far the raw value is pushed (an entropy bonus alone would), the std stays in the Box.
    assert capped_log_std(torch.tensor([50.0, 50.0, 50.0], dtype=torch.float64), cap)[:2].tolist() == \
        pytest.approx([math.log(0.5), math.log(2.0)], abs=1e-12)


def test_a_box_group_starts_at_the_configured_log_std_and_caps_it_by_its_agents_bounds():
    cfg = gaussian_config()
    cfg.model.action_log_std = -0.5
    team = build_team(cfg, sized_shape(2, (2, 2), (3, 3), roles=("a", "a"), continuous=True))
    # sized_shape's Boxes are [-1, 1]: the cap is log 1 = 0, and the start -0.5 is below it
    assert team.action_log_std().flatten().tolist() == pytest.approx([-0.5] * 6, abs=1e-6)
    cfg.model.action_log_std = 1.0  # above the cap: the start is just under it
    high = build_team(cfg, sized_shape(1, (2,), (2,), continuous=True)).action_log_std()
    assert ((high < 0) & (high > -0.02)).all()


def test_sigmoid_squash_maps_samples_into_bounded_boxes_and_clips_elsewhere():
    boxes = [BoxActions((0.0, -2.0, -math.inf), (1.0, 2.0, math.inf), (3,))]
    u = np.array([[[0.0, math.log(3.0), 7.5]], [[-800.0, 800.0, -7.5]]], np.float32)  # [B=2, J=1, A=3]
    # low + (high - low) * sigmoid(u): sigmoid(log 3) = 3/4; the unbounded entry is left as it is
    assert squash_team_actions(u, boxes).ravel().tolist() == pytest.approx([0.5, 1.0, 7.5, 0.0, 2.0, -7.5], abs=1e-6)
    assert to_env_actions(u, boxes, "clip").ravel().tolist() == pytest.approx([0.0, 1.0986, 7.5, 0.0, 2.0, -7.5],
                                                                              abs=1e-4)
    assert log_std_caps((0.0, -2.0), (1.0, 2.0), "sigmoid") == (math.log(2.0), math.log(2.0))


def test_a_sigmoid_team_acts_in_its_box_and_its_greedy_action_is_the_squashed_mean():
    cfg = gaussian_config()
    cfg.model.action_squash = "sigmoid"
    shape = sized_shape(1, (2,), (2,), continuous=True)  # a Box [-1, 1]^2
    team = build_team(cfg, shape, seed=3)
    obs = torch.randn(4, 1, 2) * 10
    rc = torch.zeros(4, 1, team.specs[0].rc_dim)
    means, _ = team.logits(obs, rc)
    alive = np.ones((4, 1), bool)
    greedy = act_step(team, obs, rc, None, alive, alive, torch.Generator(), True, shape.action_boxes)
    np.testing.assert_allclose(greedy.env_actions, (2 * torch.sigmoid(means) - 1).detach().numpy(), atol=1e-6)
    sampled = act_step(team, obs, rc, None, alive, alive, torch.Generator().manual_seed(0), False, shape.action_boxes)
    assert (np.abs(sampled.env_actions) <= 1).all() and not np.allclose(sampled.actions, sampled.env_actions)


# --------------------------------------------------------------------------- the env side


def test_box_actions_are_checked_not_clipped_by_the_env_and_clipped_by_the_policy():
    vec = envs.make_vec(ECHO, 2, seed=0)
    assert vec.continuous and vec.num_actions == (2, 2) and vec.action_boxes[0].low == (-1.0, -1.0)
    vec.reset()
    with pytest.raises(ValueError, match="echo_1.*outside its Box"):
        vec.step(np.array([[[0, 0], [0, 1.5]], [[0, 0], [0, 0]]], np.float32))
    with pytest.raises(ValueError, match="must be floats"):
        vec.step(np.zeros((2, 2, 2), np.int64))
    clipped = clip_team_actions(np.array([[[3.0, -3.0], [0.5, 0.0]]]), vec.action_boxes)
    assert clipped.tolist() == [[[1.0, -1.0], [0.5, 0.0]]]
    act = random_policy(vec, 0)
    for _ in range(10):
        actions = act(vec)
        assert actions.shape == (2, 2, 2) and np.abs(actions).max() <= 1.0
        vec.step(actions)
    vec.close()


def test_unbounded_box_entries_are_checked_for_finiteness_only():
    box = BoxActions.of(spaces.Box(np.array([-np.inf, 0.0], np.float32), np.array([np.inf, 1.0], np.float32)))
    check_box_actions("e", np.array([[[1e6, 0.5]]], np.float32), [box], np.ones((1, 1), bool), ["a"])
    with pytest.raises(ValueError, match="not finite"):
        check_box_actions("e", np.array([[[np.nan, 0.5]]], np.float32), [box], np.ones((1, 1), bool), ["a"])
    assert box.centre().tolist() == [0.0, 0.0]


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module", params=["gaussian", "kumaraswamy"])
def trained(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("box") / "echo"
    cfg = api.make_config(env=ECHO, max_steps=8000, envs_per_worker=16, workers=1, comm_channels=4,
                          t_max=5, lr=3e-3, gamma=0.9, lr_schedule="constant", action_dist=request.param)
    line = api.train(cfg, out)
    return cfg, out, line


def test_a_box_team_trains_evaluates_and_acts_in_bounds(trained):
    cfg, out, line = trained
    assert line["env_steps"] > 0 and math.isfinite(line["loss/entropy"])
    result = api.evaluate(out, episodes=50)
    assert math.isfinite(result["return_mean"]) and math.isfinite(result["return_std"])
    # Echo's silent team does at best -1/3 a step, 5 steps an episode: 8000 steps have taught both heads to talk
    # (seed 0: Gaussian -0.91, Kumaraswamy -0.47 over 200 episodes).
    assert result["return_mean"] > -5 / 3
    policy = api.load_policy(out, greedy=False, seed=1)
    env = envs.make(ECHO)
    obs, _ = env.reset(seed=2)
    while env.agents:
        actions = policy.act(obs)
        assert set(actions) == set(obs)
        for a in actions.values():
            assert a.dtype == np.float32 and a.shape == (2,) and np.abs(a).max() <= 1.0
        obs, *_ = env.step(actions)


def test_a3c2_eval_reads_the_checkpoint_back_with_its_head(trained):
    cfg, out, _ = trained
    saved, params, _ = load_run(out)
    assert saved.model.action_dist == cfg.model.action_dist
    outputs = 2 * 2 if cfg.model.action_dist == "kumaraswamy" else 2  # two concentrations per value, or a mean
    (group,) = params.values()  # echo's two agents share one role
    assert np.shape(group["actor.4.bias"]) == (outputs,)  # the actor's last layer
    printed = CliRunner().invoke(main, ["eval", str(out), "--episodes", "20", "--seed", "4", "--json"])
    assert printed.exit_code == 0, printed.output
    result = json.loads(printed.output)
    assert result["return_mean"] == pytest.approx(api.evaluate(out, episodes=20, seed=4)["return_mean"], rel=1e-9)
    assert result["return_mean"] > -5 / 3


def test_greedy_python_api_replays_evaluate(trained):
    _, out, _ = trained
    expected = api.evaluate(out, episodes=1, seed=7)["return_mean"]
    policy = api.load_policy(out)
    env = envs.make(ECHO)
    obs, _ = env.reset(seed=7)
    total = 0.0
    while env.agents:
        obs, rewards, *_ = env.step(policy.act(obs))
        total += max(rewards.values())  # a shared team reward, counted once
    assert total == pytest.approx(expected, rel=1e-5, abs=1e-6)


def test_serial_deploy_of_a_box_team_replays_evaluate(trained):
    cfg, _, _ = trained
    team = build_team(cfg, EnvShape.probe(cfg), seed=1)
    deployed = run_serial(cfg, team.param_arrays(), 6, seed=3)
    expected = evaluate(cfg, team, 6, seed=3, greedy=True, num_envs=1)
    assert deployed["episodes"] == 6
    assert deployed["return_mean"] == pytest.approx(expected["return_mean"], rel=1e-5, abs=1e-6)
    assert deployed["channel"]["messages_delivered"] > 0


def test_box_actions_travel_as_float_vectors_and_bad_ones_are_refused(trained):
    cfg, _, _ = trained
    layout = team_layout(cfg)
    good = decode_from_agent(encode_action("t", layout, Action(1, 0, 2, np.array([0.25, -1.0], np.float32), 9)),
                             "t", layout, 1)
    assert good.action.dtype == np.float32 and good.action.tolist() == [0.25, -1.0]
    for bad in (np.array([0.0, 1.5], np.float32), np.array([0.0], np.float32), np.array([np.nan, 0.0], np.float32)):
        with pytest.raises(WireError):
            decode_from_agent(encode_action("t", layout, Action(1, 0, 2, bad, 9)), "t", layout, 1)
