"""Teams of several parameter groups: routing, padded action sets and finite gradients."""

import numpy as np
import torch

import envs
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.gradients import rollout_gradients
from a3c2.algo.rollout import RolloutCollector
from a3c2.config import config_from_preset


def test_speaker_listener_groups_get_finite_gradients_and_the_speaker_never_moves():
    cfg = config_from_preset("mpe-speaker-listener", {"model.size_x": 1}).check()
    vec = envs.make_vec("mpe-speaker-listener", 4, seed=0)
    shape = EnvShape.of(vec)
    team = build_team(cfg, shape, seed=0)
    assert set(team.groups) == {"speaker", "listener"}
    collector = RolloutCollector(cfg, team, vec, seed=0)
    collector.collect(5)
    ro = collector.collect(5)
    assert (ro.actions[..., 0] == 0).all()  # the speaker's only action
    grads, stats = rollout_gradients(team, build_channel(cfg, shape), ro, cfg.train)
    assert np.isfinite(stats["loss/grad_norm"])
    for group in ("speaker", "listener"):
        assert all(np.isfinite(g).all() for g in grads[group].values())
    # The speaker acts only through its messages: its communication network gets gradient from
    # the listener's policy loss.
    assert np.abs(grads["speaker"]["comm.0.weight"]).sum() > 0


def test_grouped_routing_matches_each_group_alone():
    cfg = config_from_preset("hidden-reward", {"model.size_x": 1, "model.sharing": "agent"}).check()
    shape = EnvShape.probe(cfg)
    team = build_team(cfg, shape, seed=0)
    obs = torch.randn(6, 4, 3)
    rc = torch.randn(6, 4, team.specs[0].rc_dim)
    hidden = torch.randn(6, 4, team.gru_size)  # the preset's actor has a GRU
    logits, h_next = team.logits(obs, rc, hidden)
    for j in range(4):
        alone, h_alone = team.groups[f"agent{j}"].logits(obs[:, j], rc[:, j], hidden[:, j])
        torch.testing.assert_close(logits[:, j], alone)
        torch.testing.assert_close(h_next[:, j], h_alone)
        torch.testing.assert_close(team.messages(obs)[:, j], team.groups[f"agent{j}"].messages(obs[:, j]))
