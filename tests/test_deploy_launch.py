"""`a3c2 deploy run`'s launcher hands each agent one file (the run's config and the deploy options)
instead of flags spelled again from them; `a3c2 deploy agent --config FILE` reads it, flags on top."""

from __future__ import annotations

import dataclasses

import pytest

from a3c2.cli.deploy import _agent_config, agent_command
from a3c2.cli.errors import UserError
from a3c2.config import DeployConfig, config_from_preset, deployment_from_file, deployment_json
from deploy.launch import Deployment, LaunchOptions
from tests.run_fixtures import untrained_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run directory holding freshly initialized parameters (no training needed here)."""
    cfg = config_from_preset("hidden-reward", {"model.comm_channels": 4}).check()
    out = tmp_path_factory.mktemp("launch") / "run"
    untrained_run(out, cfg)
    return out


def launched_config(run_dir):
    cfg = config_from_preset("hidden-reward", {"model.comm_channels": 4, "channel.p_loss": 1.0,
                                               "channel.rc_initial": -1.0}).check()
    return cfg, LaunchOptions(episodes=2, seed=3, msg_wait_s=0.005, settle_s=0.2)


def test_each_agent_gets_the_launchers_config_and_options_as_one_file(run_dir):
    cfg, options = launched_config(run_dir)
    deployment = Deployment(run_dir, cfg, options)
    try:
        command = deployment.agent_command("agent_1")
        assert command[command.index("--config") + 1] == str(deployment.agent_config)
        assert not {"--p-loss", "--msg-wait", "--seed", "--world-grace"} & set(command)  # nothing spelled again
        got_cfg, got_options = deployment_from_file(deployment.agent_config)
        assert got_cfg.to_dict() == cfg.to_dict()
        assert dataclasses.asdict(got_options) == dataclasses.asdict(options) and got_options.world_grace_s == 0
    finally:
        deployment.__exit__(None, None, None)
    assert not deployment.agent_config.parent.exists()  # the launcher's temp dir is gone


def test_agent_flags_go_on_top_of_the_file_in_the_flags_units(run_dir, tmp_path):
    cfg, options = launched_config(run_dir)
    path = tmp_path / "agents.json"
    path.write_text(deployment_json(cfg, options))
    params = agent_command.make_context("agent", ["--id", "agent_0", str(run_dir), "--config", str(path),
                                                  "--msg-wait", "50", "--p-loss", "0.5"]).params
    got_cfg, got = _agent_config(run_dir, path, params["p_loss"], params["noise"], params["p_jumble"], params)
    assert got.msg_wait_s == pytest.approx(0.05) and got.seed == 3 and got.world_grace_s == 0
    assert got_cfg.channel.p_loss == 0.5 and got_cfg.channel.rc_initial == -1.0
    by_hand, defaults = _agent_config(run_dir, None, None, None, None, {})
    assert by_hand.channel.p_loss == 0.0 and defaults == DeployConfig()


def test_a_bad_agent_file_is_a_user_error(run_dir, tmp_path):
    path = tmp_path / "agents.json"
    path.write_text('{"deploy": {"msg_wait": 5}}')
    with pytest.raises(UserError, match="not a deployed run's deploy table"):
        _agent_config(run_dir, path, None, None, None, {})


@pytest.mark.timeout(240)
def test_the_agents_run_with_the_file_and_its_channel(run_dir):
    """p_loss = 1 exists only in the launcher's config (the run's says 0): the receivers drop every message."""
    cfg, options = launched_config(run_dir)
    with Deployment(run_dir, cfg, options) as deployment:
        result = deployment.run()
        files = deployment.agent_config.parent
    assert not files.exists()
    assert result["episodes"] == 2 and sorted(result["nodes"]["reported"]) == [f"agent_{j}" for j in range(4)]
    c = result["channel"]
    assert c["messages_attempted"] > 0 and c["messages_lost_injected"] == c["messages_attempted"]
