"""Small hand-built teams and rollouts for the algorithm tests (float64 for finite differences)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from a3c2.algo.channel import Channel
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.rollout import Rollout
from a3c2.algo.team_networks import Team, group_specs
from a3c2.config import Config
from envs.box_actions import BoxActions


def sized_shape(num_agents: int, obs_dims, num_actions, roles=None, state_dim: int = 0, graph_roles: int = 0,
                continuous: bool = False) -> EnvShape:
    """An env's shape from its sizes alone (continuous: every agent acts in a Box [-1, 1]^num_actions[j])."""
    roles = tuple(roles or ("agent",) * num_agents)
    boxes = tuple(BoxActions((-1.0,) * a, (1.0,) * a, (a,)) for a in num_actions) if continuous else ()
    return EnvShape("test", num_agents, tuple(obs_dims), tuple(num_actions), roles, state_dim, graph_roles,
                    action_boxes=boxes)


def tiny_config(cc=2, sharing="agent", **channel) -> Config:
    cfg = Config()
    cfg.model.comm_channels = cc
    cfg.model.size_x = 1
    cfg.model.sharing = sharing
    for key, value in channel.items():
        setattr(cfg.channel, key, value)
    cfg.train.gamma = 0.9
    return cfg.check()


def tiny_team(cfg: Config, num_agents=3, obs_dim=2, num_actions=3, seed=0, graph_roles=0) -> tuple[Team, Channel]:
    torch.manual_seed(seed)
    specs = group_specs(cfg, sized_shape(num_agents, (obs_dim,) * num_agents, (num_actions,) * num_agents,
                                         graph_roles=graph_roles))
    team = Team(cfg, specs, num_agents).double()
    return team, Channel(cfg.channel, num_agents, cfg.model.comm_channels, graph_roles)


def tiny_rollout(cfg: Config, t=4, b=2, j=3, d=2, a=3, seed=0, delivered=None, jumbled=None, noise=False,
                 roles=None) -> Rollout:
    rng = np.random.default_rng(seed)
    cc = cfg.model.comm_channels
    obs = torch.from_numpy(rng.normal(size=(t + 1, b, j, d)))
    if delivered is None:
        delivered = (rng.random((t, b, j, j)) < 0.7).astype(np.float64)
        delivered[:, :, np.arange(j), np.arange(j)] = 0.0
    ended = np.zeros((t, b, j))
    ended[1, 0, :] = 1.0  # copy 0's episode ends after step 1
    return Rollout(
        obs=obs, critic_in=obs, send_obs=torch.from_numpy(rng.normal(size=(t, b, j, d))),
        delivered=torch.as_tensor(delivered, dtype=torch.float64),
        noise=torch.from_numpy(rng.normal(size=(t, b, j, j, cc)) * 0.1) if noise else None,
        jumbled=None if jumbled is None else torch.as_tensor(jumbled),
        actions=torch.from_numpy(rng.integers(0, a, (t, b, j))),
        rewards=torch.from_numpy(rng.normal(size=(t, b, j))),
        ended=torch.from_numpy(ended), alive=torch.ones(t, b, j, dtype=torch.float64),
        keep_hidden=None, hidden0=None, roles=None if roles is None else torch.as_tensor(roles),
    )


def assert_loss_gradient_matches_central_differences(param: torch.Tensor, loss_of, name: str = "") -> None:
    """Each entry of ``param.grad`` (already backpropagated) against the central difference of
    ``loss_of()`` at +-1e-6 in that entry alone (float64 networks)."""
    for i in range(param.numel()):
        old = param.data.view(-1)[i].item()
        losses = []
        for step in (1e-6, -1e-6):
            param.data.view(-1)[i] = old + step
            losses.append(float(loss_of()))
        param.data.view(-1)[i] = old
        assert param.grad.view(-1)[i].item() == pytest.approx((losses[0] - losses[1]) / 2e-6, rel=1e-4, abs=1e-8), name
