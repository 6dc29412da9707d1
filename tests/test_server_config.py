"""`a3c2 server --config FILE`: a run is handed to its server as its config, never as flags spelled
again from it (issue: a renamed flag, or a field no flag carries, changed the run silently)."""

from __future__ import annotations

import json

import pytest

from a3c2 import api
from a3c2.cli.errors import UserError
from a3c2.cli.server import build_core
from a3c2.config import config_from_preset

# Fields that no training flag carries: before, a run needing one could not use processes.
UNFLAGGED = {"channel.rc_initial": -1.0, "channel.jumble": "mean", "train.value_coef": 0.25}


def unflagged_config(**extra):
    return config_from_preset("hidden-reward", {**UNFLAGGED, "model.size_x": 1, "model.comm_channels": 2,
                                                "train.envs_per_worker": 4, **extra}).check()


def test_the_server_builds_exactly_the_config_it_is_given_and_flags_go_on_top(tmp_path):
    cfg = unflagged_config()
    path = tmp_path / "config.json"
    path.write_text(cfg.to_json())
    core, counters = build_core(None, [], {}, None, False, None, path)
    assert core.cfg.to_dict() == cfg.to_dict() and counters == {}
    core, _ = build_core(None, ["size=6"], {"lr": 0.01}, None, False, None, path)
    assert core.cfg.train.lr == 0.01 and core.cfg.env.kwargs == {"size": 6}
    assert core.cfg.channel.rc_initial == -1.0 and core.cfg.train.value_coef == 0.25


@pytest.mark.parametrize("setup, needle", [
    (lambda p: p.write_text("{not json"), "is not a run's config.json"),
    (lambda p: None, "No such file"),
])
def test_a_bad_config_file_is_one_user_error(tmp_path, setup, needle):
    path = tmp_path / "config.json"
    setup(path)
    with pytest.raises(UserError, match=needle):
        build_core(None, [], {}, None, False, None, path)


def test_config_with_a_preset_beside_it_is_refused(tmp_path):
    path = tmp_path / "config.json"
    path.write_text(unflagged_config().to_json())
    with pytest.raises(UserError, match="without --preset or --env"):
        build_core("hidden-reward", [], {}, None, False, None, path)


@pytest.mark.timeout(240)
def test_training_with_processes_keeps_fields_that_no_flag_carries(tmp_path):
    cfg = unflagged_config(**{"train.max_steps": 3000, "train.workers": 1, "train.t_max": 5,
                              "train.log_interval": 0.5})
    line = api.train(cfg, tmp_path / "run", processes=True)
    assert line["env_steps"] >= 3000
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["channel"]["rc_initial"] == -1.0 and saved["channel"]["jumble"] == "mean"
    assert saved["train"]["value_coef"] == 0.25
