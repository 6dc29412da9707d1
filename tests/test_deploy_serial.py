"""Distributed execution without processes: payload validation, what an agent loads, and serial
mode (every node in one process, same cores and payloads as the real nodes) against ``evaluate``.

A greedy team without injected faults is deterministic, and the world runs its episodes in one
environment copy the way ``evaluate`` runs copy 0, so the deployed episodes must be exactly
``evaluate``'s on one copy with the same seed: that checks topology, slots/aggregates, rc_initial
at episode starts, the GRU state and dynamic teams (traffic) in one comparison.
"""

import dataclasses
import math

import numpy as np
import pytest
import torch

from a3c2.algo.build_team import build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.config import config_from_preset
from a3c2.tools.evaluation import evaluate
from a3c2.wire.codec import WireError, encode_array, encode_message
from deploy.messages import (
    Action,
    Message,
    Observation,
    Report,
    decode_from_agent,
    decode_msg,
    decode_observation,
    encode_action,
    encode_msg,
    encode_observation,
    encode_report,
)
from deploy.policy import policy_from_params
from deploy.serial import run_serial
from deploy.team_layout import team_layout

RUN = "t"


def fresh_team(preset, **overrides):
    """A config and freshly initialized parameters: the policy is arbitrary but uses its messages."""
    cfg = config_from_preset(preset, overrides).check()
    team = build_team(cfg, EnvShape.probe(cfg), seed=1)
    return cfg, team


@pytest.fixture(scope="module")
def layout():
    return team_layout(config_from_preset("hidden-reward").check())


# --------------------------------------------------------------------------- payloads


def observation(layout, **kw):
    j = len(layout.agents)
    fields = dict(agent=1, episode=2, step=3, ended=False, obs=np.array([0, 1, 2], np.float32),
                  prev_senders=np.ones(j, bool), prev_hears=None, prev_acted=np.ones(j, bool), sent_ns=5)
    fields.update(kw)
    return Observation(**fields)


def test_payloads_round_trip(layout):
    o = decode_observation(encode_observation(RUN, layout, observation(layout)), RUN, layout, 1)
    assert (o.episode, o.step, o.prev_hears, o.obs.tolist()) == (2, 3, None, [0, 1, 2])
    hears = np.array([1, 0, 1, 0], np.uint8)
    assert decode_observation(encode_observation(RUN, layout, observation(layout, prev_hears=hears)),
                              RUN, layout, 1).prev_hears.tolist() == hears.tolist()
    roles = dataclasses.replace(layout, shape=dataclasses.replace(layout.shape, graph_roles=3))
    with_roles = np.array([3, 0, 1, 2], np.uint8)  # the sender's role for this receiver, 0: not heard
    assert decode_observation(encode_observation(RUN, roles, observation(roles, prev_hears=with_roles)),
                              RUN, roles, 1).prev_hears.tolist() == [3, 0, 1, 2]
    with pytest.raises(WireError, match="role"):  # hidden-reward names no roles: only 0 or 1
        decode_observation(encode_observation(RUN, layout, observation(layout, prev_hears=with_roles)), RUN, layout, 1)
    a = decode_from_agent(encode_action(RUN, layout, Action(2, 1, 4, 3, 9)), RUN, layout, 2)
    assert isinstance(a, Action) and (a.agent, a.episode, a.step, a.action) == (2, 1, 4, 3)
    m = decode_msg(encode_msg(RUN, layout, Message(0, 1, 4, np.arange(20, dtype=np.float32), 7)), RUN, layout, 0)
    assert m.content.tolist() == list(range(20)) and m.sent_ns == 7
    faults = {"p_loss": 0.5, "noise": 0.0, "p_jumble": 0.25}
    r = decode_from_agent(encode_report(RUN, layout, Report(3, {"sent": 4}, np.array([1.5], np.float32), faults)),
                          RUN, layout, 3)
    assert isinstance(r, Report) and r.counters == {"sent": 4} and r.latency_us.tolist() == [1.5]
    assert r.faults == faults


def msg_body(agent="agent_0", content=None, **kw):
    body = {"agent": agent, "episode": 0, "step": 1, "sent_ns": 0,
            "content": encode_array(np.zeros(20, np.float32) if content is None else content)}
    body.update(kw)
    return body


@pytest.mark.parametrize("payload", [
    np.random.default_rng(64).bytes(64),  # fixed bytes: pytest-xdist's processes must collect the same ids
    b"",
    encode_message("deploy_msg", RUN, msg_body(content=np.zeros(3, np.float32))),  # wrong shape
    encode_message("deploy_msg", RUN, msg_body(content=np.full(20, np.nan, np.float32))),
    encode_message("deploy_msg", RUN, msg_body(content=np.zeros(20, np.float64))),  # wrong dtype
    encode_message("deploy_msg", RUN, msg_body(agent="agent_1")),  # not the key's sender
    encode_message("deploy_msg", RUN, msg_body(agent="nobody")),
    encode_message("deploy_msg", RUN, msg_body(step=-1)),
    encode_message("deploy_msg", RUN, msg_body(step=True)),
    encode_message("deploy_msg", "other-run", msg_body()),
    encode_message("deploy_act", RUN, msg_body()),  # wrong kind
])
def test_malformed_messages_are_refused(layout, payload):
    with pytest.raises(WireError):
        decode_msg(payload, RUN, layout, 0)


@pytest.mark.parametrize("body", [
    {"agent": "agent_0", "episode": 0, "step": 0, "action": 5, "sent_ns": 0},  # out of range
    {"agent": "agent_0", "episode": 0, "step": 0, "action": 1.0, "sent_ns": 0},
    {"agent": "agent_0", "episode": 0, "step": 0, "sent_ns": 0},
    {"agent": "agent_2", "episode": 0, "step": 0, "action": 1, "sent_ns": 0},
])
def test_malformed_actions_are_refused(layout, body):
    with pytest.raises(WireError):
        decode_from_agent(encode_message("deploy_act", RUN, body), RUN, layout, 0)


def test_malformed_observations_are_refused(layout):
    good = encode_observation(RUN, layout, observation(layout))
    assert decode_observation(good, RUN, layout, 1).agent == 1
    for bad in (observation(layout, obs=np.array([0, np.inf, 0], np.float32)),
                observation(layout, obs=np.zeros(4, np.float32)),
                observation(layout, prev_senders=np.ones(3, bool))):
        with pytest.raises(WireError):
            decode_observation(encode_observation(RUN, layout, bad), RUN, layout, 1)
    with pytest.raises(WireError):
        decode_observation(good, RUN, layout, 2)  # agent_1's observation on agent_2's key


# --------------------------------------------------------------------------- what an agent loads


def test_agent_loads_only_its_groups_actor_and_communication():
    cfg, team = fresh_team("hidden-reward", **{"model.sharing": "agent"})
    shape = EnvShape.probe(cfg)
    params = team.param_arrays()
    only_mine = {"agent2": {n: a for n, a in params["agent2"].items() if not n.startswith("critic.")}}
    policy = policy_from_params(cfg, shape, 2, only_mine)  # nothing else is needed
    names = [n for n, _ in policy.nets.named_parameters()]
    # the actor's parameters: actor.* (feed-forward) or actor_body, actor_gru_cell, actor_head (GRU)
    assert names and all(n.startswith(("actor.", "actor_", "comm.")) for n in names)
    obs = torch.tensor([[1.0, 2.0, 3.0]])
    rc = torch.rand(1, policy.spec.rc_dim)
    hidden = torch.randn(1, team.gru_size)  # the preset's actor has a GRU
    expected = team.groups["agent2"].logits(obs, rc, hidden)[0]
    assert torch.allclose(policy.logits(obs, rc, hidden)[0], expected)
    assert torch.allclose(policy.messages(obs), team.groups["agent2"].messages(obs))
    with pytest.raises(Exception, match="comm.0.weight"):
        policy_from_params(cfg, shape, 2, {"agent2": {n: a for n, a in only_mine["agent2"].items()
                                                      if not n.startswith("comm.0.weight")}})


# --------------------------------------------------------------------------- serial mode vs evaluate


@pytest.mark.parametrize("preset, overrides, episodes", [
    ("hidden-reward", {}, 40),
    ("hidden-reward", {"model.actor_gru": False, "channel.receive": "mean"}, 30),  # the feed-forward actor
    ("hidden-reward", {"channel.per_receiver": True, "model.sharing": "agent"}, 20),
    ("traffic", {}, 2),  # 40 cars joining and leaving, local topology, a slot per neighbour role
    ("traffic", {"channel.receive": "mean"}, 2),  # ... or the mean of what is heard
])
def test_serial_greedy_replays_evaluate_exactly(preset, overrides, episodes):
    cfg, team = fresh_team(preset, **overrides)
    if preset == "traffic":
        with torch.no_grad():  # lean toward "go", so that cars also leave the map (they mostly stop)
            team.groups["car"].actor[4].bias[1] += 0.3
    torch.set_num_threads(1)
    deployed = run_serial(cfg, team.param_arrays(), episodes, seed=3)
    expected = evaluate(cfg, team, episodes, seed=3, greedy=True, num_envs=1)
    assert deployed["episodes"] == episodes
    assert deployed["return_mean"] == pytest.approx(expected["return_mean"], rel=1e-6, abs=1e-6)
    assert deployed["length_mean"] == expected["length_mean"]
    c = deployed["channel"]
    assert c["messages_attempted"] > 0 and c["messages_delivered"] == c["messages_attempted"]
    assert c["messages_lost_real"] == 0 and deployed["actions"]["missed_deadline"] == 0
    if preset == "traffic":
        assert deployed["env/cars_exited"] == 40 and deployed["env/stops"] > 0


def test_serial_injected_faults_have_their_training_meaning():
    cfg, team = fresh_team("hidden-reward", **{"channel.p_loss": 0.5, "channel.noise": 0.3, "channel.p_jumble": 0.5})
    result = run_serial(cfg, team.param_arrays(), 60, seed=4)
    c = result["channel"]
    assert c["messages_lost_real"] == 0
    assert c["messages_lost_injected"] + c["messages_delivered"] == c["messages_attempted"]
    assert c["delivered_fraction"] == pytest.approx(0.5, abs=0.03)
    # The paper's jumble flips a coin per delivered message: about half of them are jumbled.
    assert c["messages_jumbled"] == pytest.approx(0.5 * c["messages_delivered"], rel=0.1)
    silent = run_serial(config_from_preset("hidden-reward", {"channel.p_loss": 1.0}).check(), team.param_arrays(), 5, 4)
    assert silent["channel"]["messages_delivered"] == 0 and not math.isnan(silent["return_mean"])
