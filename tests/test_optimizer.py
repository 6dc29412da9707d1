"""The team's Adam: torch's fused kernel called directly, step for step the same as torch.optim's,
without importing torch._dynamo."""

import subprocess
import sys

import pytest
import torch

from a3c2.algo.build_team import build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.optimizer import FusedAdam, param_groups, team_optimizer, update_learning_rate
from a3c2.config import config_from_preset


def two_teams(comm_lr_scale: float):
    cfg = config_from_preset("hidden-reward", {"model.size_x": 1, "model.comm_channels": 2, "train.lr": 3e-3,
                                               "train.max_steps": 1000, "train.lr_schedule": "linear",
                                               "train.comm_lr_scale": comm_lr_scale}).check()
    shape = EnvShape.probe(cfg)
    return cfg, build_team(cfg, shape, 5), build_team(cfg, shape, 5)


def give_gradients(team, step: int, skip_first: bool) -> None:
    gen = torch.Generator().manual_seed(step)
    for i, p in enumerate(team.param_list()):
        p.grad = None if skip_first and i == 0 else torch.randn(p.shape, generator=gen)


@pytest.mark.parametrize("comm_lr_scale", [1.0, 0.1])
def test_steps_are_bit_for_bit_those_of_torch_optims_fused_adam(comm_lr_scale):
    cfg, ours_team, torch_team = two_teams(comm_lr_scale)
    ours = team_optimizer(ours_team, cfg.train)
    reference = torch.optim.Adam(param_groups(torch_team, cfg.train), lr=cfg.train.lr, fused=True)
    assert len(ours.param_groups) == (1 if comm_lr_scale == 1.0 else 2)
    for step in range(6):
        # a parameter without a gradient (in the first steps) is left alone, as torch.optim does
        for team in (ours_team, torch_team):
            give_gradients(team, step, skip_first=step < 2)
        ours.step()
        reference.step()
        update_learning_rate(ours, cfg.train, 150 * (step + 1))
        update_learning_rate(reference, cfg.train, 150 * (step + 1))
    for p, q in zip(ours_team.param_list(), torch_team.param_list(), strict=True):
        assert torch.equal(p, q)
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(ours.state[p][key], reference.state[q][key]), key
            assert ours.state[p][key].dtype == reference.state[q][key].dtype
    assert [g["lr"] for g in ours.param_groups] == [g["lr"] for g in reference.param_groups]


def test_a_restored_state_carries_on_as_torch_optim_does():
    """The checkpoint restores step, exp_avg and exp_avg_sq as plain tensors: the next step matches."""
    cfg, ours_team, torch_team = two_teams(1.0)
    ours = team_optimizer(ours_team, cfg.train)
    reference = torch.optim.Adam(torch_team.param_list(), lr=cfg.train.lr, fused=True)
    for p, q in zip(ours_team.param_list(), torch_team.param_list(), strict=True):
        moments = {"exp_avg": torch.full_like(p, 0.02), "exp_avg_sq": torch.full_like(p, 4e-4)}
        ours.state[p] = {"step": torch.tensor(7.0), **{k: v.clone() for k, v in moments.items()}}
        reference.state[q] = {"step": torch.tensor(7.0), **{k: v.clone() for k, v in moments.items()}}
    give_gradients(ours_team, 0, skip_first=False)
    give_gradients(torch_team, 0, skip_first=False)
    ours.step()
    reference.step()
    for p, q in zip(ours_team.param_list(), torch_team.param_list(), strict=True):
        assert torch.equal(p, q) and float(ours.state[p]["step"]) == 8.0


def test_first_step_moves_each_parameter_by_lr_against_the_gradients_sign():
    # Adam's first bias-corrected step is lr * m / sqrt(v) = lr * sign(g), whatever |g|.
    p = torch.nn.Parameter(torch.tensor([1.0, -2.0, 0.5]))
    opt = FusedAdam([{"params": [p], "lr_scale": 1.0}], lr=0.01)
    p.grad = torch.tensor([3.0, -0.001, 40.0])
    opt.step()
    assert torch.allclose(p.detach(), torch.tensor([0.99, -1.99, 0.49]), atol=1e-6)


def test_building_and_stepping_it_never_imports_torch_dynamo():
    code = ("import sys, torch\n"
            "from a3c2.algo.optimizer import FusedAdam\n"
            "p = torch.nn.Parameter(torch.ones(3))\n"
            "opt = FusedAdam([{'params': [p], 'lr_scale': 1.0}], lr=0.1)\n"
            "p.grad = torch.ones(3)\n"
            "opt.step()\n"
            "print('torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
