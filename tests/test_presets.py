"""Presets: the trainer's values, Table 1's values behind --paper, and `a3c2 presets`."""

from __future__ import annotations

import json

import pytest

from a3c2.config import config_from_preset, preset_names, preset_row
from tests.cli_process import run_a3c2

# Table 1 of the paper: (gamma, eta, N workers, CC, x) per preset.
TABLE1 = {
    "hidden-reward": (0.95, 1e-4, 3, 20, 2), "traffic": (0.1, 1e-4, 3, 1, 2),
    "pursuit": (0.95, 5e-5, 12, 10, 6), "navigation": (0.95, 1e-4, 3, 20, 4),
    "mpe-spread": (0.001, 1e-4, 3, 10, 8), "mpe-spread-local": (0.001, 1e-4, 3, 10, 8),  # spread's row again
    "mpe-speaker-listener": (0.001, 1e-4, 3, 10, 8),
    "mpe-reference": (0.001, 1e-4, 3, 10, 8), "mpe-tag": (0.95, 1e-4, 12, 10, 8),
    "mpe-tag-duel": (0.95, 1e-4, 12, 10, 8),  # Tag's row again: the self-play stage of its learned prey
}


def test_every_row_of_table1_is_a_preset():
    assert sorted(preset_names()) == sorted(TABLE1)


@pytest.mark.parametrize("name", sorted(TABLE1))
def test_paper_flag_runs_table1_as_the_paper_did(name):
    gamma, lr, workers, cc, x = TABLE1[name]
    cfg = config_from_preset(name, paper=True).check()
    assert (cfg.train.gamma, cfg.train.lr, cfg.train.workers) == (gamma, lr, workers)
    assert (cfg.model.comm_channels, cfg.model.size_x) == (cc, x)
    assert cfg.train.envs_per_worker == 1  # the paper's threads each ran one environment


@pytest.mark.parametrize("name", sorted(TABLE1))
def test_presets_keep_table1_architecture_and_fit_two_cores(name):
    _, _, _, cc, x = TABLE1[name]
    cfg = config_from_preset(name).check()
    assert (cfg.model.comm_channels, cfg.model.size_x) == (cc, x)
    assert cfg.train.workers <= 2 and cfg.train.lr in (1e-3, 2e-3, 4e-3)
    # Every value that departs from the paper is recorded beside it, and a measured result is there.
    row = preset_row(name)
    assert set(row["paper"]) <= {"gamma", "lr", "workers", "envs_per_worker", "t_max", "centralized_critic",
                                 "lr_schedule", "entropy_beta", "comm_lr_scale", "actor_gru", "entropy_target"}
    paper_cfg = config_from_preset(name, paper=True).check()
    assert not paper_cfg.model.centralized_critic and paper_cfg.train.t_max == 25
    assert not paper_cfg.model.actor_gru  # the paper's actor is feed-forward
    assert paper_cfg.train.lr_schedule == "constant" and paper_cfg.train.entropy_beta == 0.01
    assert paper_cfg.train.entropy_target == 0.0  # the paper's beta is fixed
    assert paper_cfg.train.comm_lr_scale == 1.0  # the paper's one learning rate for every network
    assert row["expected"] and "TBD" not in row["expected"]


def test_flags_still_override_the_paper_values():
    cfg = config_from_preset("hidden-reward", {"train.lr": 3e-4}, paper=True).check()
    assert cfg.train.lr == 3e-4 and cfg.train.workers == 3




def test_presets_command_lists_every_preset_with_its_budget_and_departures():
    out = run_a3c2("presets", "--json")
    assert out.returncode == 0, out.stderr
    rows = {r["preset"]: r for r in map(json.loads, out.stdout.splitlines())}
    assert sorted(rows) == sorted(TABLE1)
    hr = rows["hidden-reward"]
    assert hr["env"] == "hidden-reward" and hr["comm_channels"] == 20 and hr["max_steps"] > 0
    assert hr["differs_from_table1"]["lr"] == {"here": 4e-3, "paper": 1e-4}
    text = run_a3c2("presets")
    assert text.returncode == 0 and "lr 0.004 (paper 0.0001)" in text.stdout
    assert "expected:" in text.stdout and "pursuit {'num_agents': 3}" in text.stdout


def test_train_passes_paper_to_the_server(tmp_path):
    out = tmp_path / "run"
    proc = run_a3c2("train", "--preset", "hidden-reward", "--paper", "--max-steps", "200", "--workers", "1",
                    "--out", str(out), "--no-progress",
                    timeout=240)  # a server and a worker start: slow on a loaded machine
    assert proc.returncode == 0, proc.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["train"]["lr"] == 1e-4 and cfg["train"]["envs_per_worker"] == 1
