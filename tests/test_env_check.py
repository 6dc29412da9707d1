"""`a3c2 check-env ENV` as a user runs it, and the refusal of observations too large to flatten.

The env is ``tests/own_env_fixture.py`` (scouts and a runner with different spaces); the CLI runs
in-process (``CliRunner``): a process start costs seconds of imports, and the path is the same.
"""

from __future__ import annotations

import dataclasses
import json
import time

import pytest
from click.testing import CliRunner

from a3c2.algo.build_team import build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.cli import main
from a3c2.cli.options import config_from_options
from envs import imported

ENV = "tests.own_env_fixture:make"
IMAGE = "tests.own_env_fixture:make_image_obs"


def check_env(*args):
    return CliRunner().invoke(main, ["check-env", *args])


def report_of(*args) -> dict:
    res = check_env(*args, "--json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_check_env_describes_spaces_groups_teams_hearing_state_and_speed():
    start = time.monotonic()
    res = check_env(ENV, "--envs-per-worker", "8")
    assert res.exit_code == 0, res.output
    assert time.monotonic() - start < 20  # a bounded random run, not a training
    out = res.stdout
    assert "scout_0  observes Box(0.0, 1.0, (2, 3), float32) -> 6 values; acts in Discrete(3)" in out
    assert "runner   observes Box(0.0, 1.0, (4,), float32) -> 4 values; acts in Discrete(5)" in out
    assert ("parameter groups (by agent-name prefix, split where spaces differ): "
            "scout (scout_0, scout_1) | runner") in out
    assert "teams (by agent-name prefix): scout (scout_0, scout_1) | runner (runner)" in out
    assert "everyone hears everyone" in out and "state size: 2" in out
    assert "training memory at B=8 (an estimate)" in out and "counted as:" in out
    assert "env steps/s" in out and "warning: teams scout, runner get the same rewards" in out


def test_the_parameter_count_is_the_team_builders_at_the_runs_config():
    report = report_of(ENV, "--size-x", "2", "--comm-channels", "3", "--sharing", "agent")
    cfg = config_from_options(None, (), {"size_x": 2, "comm_channels": 3, "sharing": "agent"}, ENV)
    team = build_team(cfg, EnvShape.probe(cfg), seed=0)
    assert report["parameters"]["total"] == sum(p.numel() for p in team.parameters())
    assert set(report["parameters"]["groups"]) == {"agent0", "agent1", "agent2"}
    assert report["groups_source"].startswith("--sharing agent")
    memory = report["memory"]
    assert memory["estimate"] is True and memory["processes_bytes"] > memory["in_process_bytes"] > 0
    assert report["speed"]["env_steps"] > 0 and report["speed"]["copies"] == 32  # the generic preset's B


def test_who_hears_whom_is_the_envs_graph_under_local_topology_and_teams_are_set_by_flag():
    report = report_of("tests.own_env_fixture:make_heard", "--topology", "local", "--team", "scout_0,runner",
                       "--envs-per-worker", "2")
    assert report["hearing"]["hears"] == {"scout_0": ["scout_1"], "scout_1": ["scout_0"], "runner": ["scout_0"]}
    assert not report["hearing"]["everyone"] and "graph" in report["hearing"]["rule"]
    assert report["teams"][0] == {"name": "scout_0-runner", "agents": ["scout_0", "runner"]}
    assert report["teams_source"] == "set by --team"
    private = report_of("tests.own_env_fixture:make_heard", "--topology", "local", "--team", "scout_0,runner",
                        "--hear", "team", "--envs-per-worker", "2")
    assert private["hearing"]["hears"] == {"scout_0": [], "scout_1": [], "runner": ["scout_0"]}


def test_an_image_observation_is_described_then_refused_in_one_line():
    res = check_env(IMAGE)
    assert res.exit_code == 2
    assert "observes Box(0, 255, (280, 480, 3), uint8) -> 403,200 values" in res.stdout
    assert len(res.stderr.strip().splitlines()) == 1
    assert "(280, 480, 3)" in res.stderr and "80,640,000 weights" in res.stderr and "resize" in res.stderr
    refused = json.loads(check_env(IMAGE, "--json").stdout)
    assert "(280, 480, 3)" in refused["refused"] and refused["agents"][0]["observation_values"] == 403_200


def test_train_refuses_an_image_observation_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["train", "--env", IMAGE, "--in-process", "--max-steps", "10", "--out", str(out)])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "(280, 480, 3)" in res.stderr and "no convolutional encoder" in res.stderr
    assert not out.exists()


def test_the_refusals_weight_count_is_the_networks_first_layers():
    # One more observation value costs a group FIRST_LAYER_UNITS weights at the generic size_x 4.
    cfg = config_from_options(None, (), {"sharing": "agent"}, ENV)
    shape = EnvShape.probe(cfg)
    assert cfg.model.size_x == 4

    def runner_params(obs_values: int) -> int:
        grown = dataclasses.replace(shape, obs_dims=(*shape.obs_dims[:2], obs_values))
        return sum(p.numel() for p in build_team(cfg, grown, seed=0).groups["agent2"].parameters())

    assert runner_params(5) - runner_params(4) == imported.FIRST_LAYER_UNITS


def test_an_observation_at_the_limit_is_taken():
    from gymnasium import spaces

    assert imported.large_observation("e", "a", spaces.Box(0, 1, (imported.MAX_OBS_VALUES,))) is None
    assert imported.large_observation("e", "a", spaces.Box(0, 1, (7, 7, 3))) is None  # SISL pursuit's view
    assert "(101, 100)" in imported.large_observation("e", "a", spaces.Box(0, 1, (101, 100)))


@pytest.mark.parametrize("args,needle", [
    (["tests.no_such_module:make"], "cannot import"),
    (["nosuch"], "unknown environment"),
    ([ENV, "--env-arg", "bogus=1"], "bogus"),
    (["hidden-reward", "--env-arg", "bogus=1"], "bogus"),
    ([ENV, "--team", "nobody"], "no agent 'nobody'"),
    (["tests.own_env_fixture:make_turn_based"], "turn-based"),
])
def test_bad_envs_and_args_are_one_line_exit_2(args, needle):
    res = check_env(*args)
    assert res.exit_code == 2, res.output
    assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr


@pytest.mark.parametrize("args,head", [
    ((), "kumaraswamy (--action-dist auto: every bound is finite)"),
    (("--action-dist", "gaussian"), "gaussian"),
    (("--env-arg", "unbounded=true"), "gaussian (--action-dist auto: a bound is infinite, or --action-squash)"),
])
def test_a_box_env_is_told_which_policy_head_it_gets(args, head):
    res = check_env("tests.box_env_fixture:make", *args)
    assert res.exit_code == 0, res.output
    assert f"Box policy head: {head}" in res.stdout
    assert "Box policy head" not in check_env(ENV).stdout  # Discrete actions: no such line
