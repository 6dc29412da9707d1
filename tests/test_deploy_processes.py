"""Distributed execution with real processes on loopback: the world node in the test process (or
in ``a3c2 deploy``), one process per agent; every test is time-bounded and kills only its own PIDs.

The checkpoint is trained once for the module (the hidden-reward preset's learning rate and
rollout, CC = 20, 400k steps, ~20 s in-process): at that point communication clearly matters
(greedy return ~44 with every message, ~15 with none), which the loss test needs.
"""

import json
import math
import os
import signal

import numpy as np
import pytest
import torch

from a3c2.config import channel_overrides
from a3c2.run.directory import load_run
from a3c2.run.trained_team import team_from_run
from a3c2.tools.evaluation import evaluate
from a3c2.wire.codec import encode_array, encode_message
from deploy.launch import Deployment, LaunchOptions
from tests.cli_process import run_a3c2

EVAL_EPISODES = 1000
pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def run_dir(trained_hidden_reward):
    return trained_hidden_reward  # tests/conftest.py: trained once, cached on disk


def evaluated(run_dir, p_loss, greedy):
    cfg, params, meta = load_run(run_dir)
    cfg = channel_overrides(cfg, p_loss, None, None)
    team, _ = team_from_run(cfg, params, meta)
    torch.set_num_threads(1)
    return evaluate(cfg, team, EVAL_EPISODES, seed=11, greedy=greedy)


def deployed(run_dir, on_step=None, p_loss=None, **options):
    cfg, _, _ = load_run(run_dir)
    cfg = channel_overrides(cfg, p_loss, None, None)
    with Deployment(run_dir, cfg, LaunchOptions(**options)) as deployment:
        result = deployment.run(on_step=lambda world, ep, t: on_step(deployment, world, ep, t) if on_step else None)
        procs = deployment.procs
    return result, {name: p.returncode for name, p in procs.items()}


def within_error(a: dict, b: dict, sigmas: float = 3.0) -> bool:
    se = math.sqrt(a["return_std"] ** 2 / a["episodes"] + b["return_std"] ** 2 / b["episodes"])
    return abs(a["return_mean"] - b["return_mean"]) <= sigmas * se


def test_deployed_team_matches_evaluate(run_dir):
    """``a3c2 deploy`` (world + 4 agent processes, sampled actions) against ``evaluate``."""
    out = run_a3c2("deploy", run_dir, "--episodes", "50", "--sample", "--json", timeout=180)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    reference = evaluated(run_dir, 0.0, greedy=False)
    assert result["episodes"] == 50 and sorted(result["nodes"]["reported"]) == [f"agent_{j}" for j in range(4)]
    assert within_error(result, reference), (result["return_mean"], reference["return_mean"])
    c = result["channel"]
    assert c["messages_lost_injected"] == 0 and c["messages_lost_real"] <= 0.01 * c["messages_attempted"]
    assert result["actions"]["missed_deadline"] <= 0.01 * result["actions"]["received"]
    assert c["latency_samples"] > 0 and 0 < c["latency_ms_median"] <= c["latency_ms_p99"]


def test_half_the_messages_lost_is_between_all_and_none(run_dir):
    no_loss, no_comm = evaluated(run_dir, 0.0, greedy=True), evaluated(run_dir, 1.0, greedy=True)
    assert no_loss["return_mean"] > no_comm["return_mean"] + 15, "the checkpoint must depend on its messages"
    result, _ = deployed(run_dir, p_loss=0.5, episodes=120)
    c = result["channel"]
    assert c["messages_lost_injected"] / c["messages_attempted"] == pytest.approx(0.5, abs=0.02)
    assert c["delivered_fraction"] == pytest.approx(0.5, abs=0.03)
    assert no_comm["return_mean"] < result["return_mean"] < no_loss["return_mean"], (
        no_comm["return_mean"], result["return_mean"], no_loss["return_mean"])


def test_sigkilled_agent_node_is_reported_and_the_team_carries_on(run_dir):
    """agent_2's node is SIGKILLed in episode 0; episode 1 runs without it; a new node for it
    joins during episode 2 and acts from the next step on."""
    killed = []

    def kill_then_restart(deployment, world, episode, step):
        if (episode, step) == (0, 4):
            killed.append(deployment.agent_pids["agent_2"])
            os.kill(killed[0], signal.SIGKILL)
        if (episode, step) == (2, 3):
            deployment.start_agent("agent_2")
            world.wait_for_agents({2}, timeout_s=60)

    result, codes = deployed(run_dir, kill_then_restart, episodes=4, settle_s=0.2)
    assert result["episodes"] == 4 and killed and codes["agent_2"] == 0
    assert [(x["agent"], x["episode"]) for x in result["nodes"]["lost"]] == [("agent_2", 0)]
    assert [(x["agent"], x["episode"]) for x in result["nodes"]["joined"][4:]] == [("agent_2", 2)]
    killed_in, without, rejoined, full = result["per_episode"]
    assert killed_in["missed"] <= 1 and killed_in["missed"] + killed_in["defaulted"] == killed_in["length"] - 4
    assert without["defaulted"] == without["length"] and without["missed"] == 0
    assert rejoined["defaulted"] == 3 and full["defaulted"] == 0 and full["missed"] == 0
    assert result["channel"]["messages_lost_real"] > 0  # its teammates lost its messages
    assert sorted(result["nodes"]["reported"]) == [f"agent_{j}" for j in range(4)]  # the new agent_2 too
    assert all(code == 0 for code in codes.values())


def test_malformed_payloads_are_counted_and_ignored(run_dir):
    def inject(deployment, world, episode, step):
        if (episode, step) != (0, 3):
            return
        keys, run, put = world.keys, world.opts.run, world.session.put

        def msg(agent, content):
            return encode_message("deploy_msg", run, {"agent": agent, "episode": 0, "step": 2, "sent_ns": 0,
                                                      "content": encode_array(content)})
        put(keys.deploy_msg("agent_0"), os.urandom(40))
        put(keys.deploy_msg("agent_1"), msg("agent_1", np.full(20, np.nan, np.float32)))
        put(keys.deploy_msg("agent_3"), msg("agent_3", np.zeros(7, np.float32)))
        put(keys.deploy_obs("agent_2"), os.urandom(40))
        put(keys.deploy_act("agent_0"), os.urandom(40))
        put(keys.deploy_act("agent_1"), encode_message("deploy_act", run, {
            "agent": "agent_1", "episode": 0, "step": 3, "action": 99, "sent_ns": 0}))
        put(keys.deploy_act("nobody"), b"\x00")

    result, codes = deployed(run_dir, inject, episodes=3)
    assert result["episodes"] == 3 and all(code == 0 for code in codes.values())
    assert sorted(result["nodes"]["reported"]) == [f"agent_{j}" for j in range(4)] and not result["nodes"]["lost"]
    c = result["channel"]
    assert c["observations_malformed"] >= 1
    assert c["messages_malformed"] >= 3  # each of the three, by at least one receiver
    assert result["actions"]["malformed"] == 3
