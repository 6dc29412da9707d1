"""A relay's forward: the sum of its workers' pushes, applied by the server as those pushes would
be (one Adam step, each counted and numbered), never twice whatever the route; and what the relay
refuses at the edge and answers each worker."""

import numpy as np
import pytest

from a3c2.algo.env_shape import EnvShape
from a3c2.config import config_from_preset
from a3c2.wire.protocol.training import Refusal
from a3c2.wire.service import GradientPush
from parameter_server.core import ParameterServerCore
from parameter_server.relay_core import RelayCore

MAX_STALENESS = 3


@pytest.fixture
def cfg():
    return config_from_preset("hidden-reward", {"model.size_x": 1, "model.comm_channels": 2, "train.lr": 1e-3,
                                                "train.max_staleness": MAX_STALENESS, "train.coalesce": 8}).check()


@pytest.fixture
def server(cfg):
    return ParameterServerCore(cfg, EnvShape.probe(cfg))


def relay_of(server, relay_id="r1"):
    return RelayCore(relay_id, server.cfg.to_dict(), server.snapshot(), MAX_STALENESS)


def ramp(server, scale):
    """Gradients that differ per element, so a sum is not just a sign."""
    return {g: {n: scale * np.linspace(-1, 1, int(np.prod(shape)), dtype=np.float32).reshape(shape)
                for n, (shape, _) in t.items()} for g, t in server.expected.items()}


def push(worker, push_id, base, grads, want_params=True):
    return GradientPush(worker, "inc", push_id, base, grads, want_params)


def same_params(a, b):
    return all(a[g][n].tobytes() == b[g][n].tobytes() for g, t in b.items() for n in t)


def test_a_forward_is_applied_as_the_server_would_apply_its_pushes_coalesced_bit_for_bit(cfg, server):
    twin = ParameterServerCore(cfg, server.shape)
    pushes = [push("a", 1, 0, ramp(server, 0.5)), push("b", 1, 0, ramp(server, -2.0)), push("c", 1, 0, ramp(server, 1))]
    twin.push_batch(pushes)
    relay = relay_of(server)
    assert [relay.admit(p) for p in pushes] == [None] * 3
    forwarded = relay.forward(pushes)
    assert (forwarded.worker, forwarded.push_id, forwarded.base_version, forwarded.gradients) == ("r1", 1, 0, 3)
    reply = server.push(forwarded)
    assert reply.accepted and server.version == twin.version == 1
    assert same_params(server.snapshot().params, twin.snapshot().params)
    # Counted per worker gradient, numbered per worker as if each had come directly.
    assert server.updates_applied == twin.updates_applied == 3
    assert server.counters()["staleness_sum"] == twin.counters()["staleness_sum"] == 0
    assert server.bookkeeping()["last_push"] == {"r1/" + relay.incarnation: 1, "a/inc": 1, "b/inc": 1, "c/inc": 1}


def test_each_worker_hears_its_own_staleness_and_the_new_parameters_where_it_asked(server):
    for i in range(2):  # the server at version 2
        server.push(push("other", i + 1, server.version, ramp(server, 0.1)))
    relay = relay_of(server)
    pushes = [push("a", 1, 2, ramp(server, 1.0)), push("b", 1, 1, ramp(server, 1.0), want_params=False)]
    assert [relay.admit(p) for p in pushes] == [None, None]
    forwarded = relay.forward(pushes)
    assert forwarded.base_version == 1  # the oldest member's
    reply = server.push(forwarded)
    assert (reply.version, reply.staleness) == (3, 1)
    answers = relay.answers(forwarded, pushes, reply)
    # Applied on version 2: a (computed on 2) is 0 behind, b (on 1) is 1 behind.
    assert [(a.accepted, a.version, a.staleness) for a in answers] == [(True, 3, 0), (True, 3, 1)]
    assert answers[0].snapshot.version == 3 and answers[1].snapshot is None
    assert relay.snapshot.version == 3  # the relay hands out what the server sent it
    assert (relay.forwards_applied, relay.gradients_applied) == (1, 2)
    assert server.counters()["staleness_sum"] == 1  # per gradient: 0 + 1


def test_no_worker_gradient_is_applied_twice_whatever_the_route(server):
    relay = relay_of(server)
    a1 = push("a", 1, 0, ramp(server, 1.0))
    relay.admit(a1)
    forwarded = relay.forward([a1])
    assert server.push(forwarded).accepted
    # The relay's forward sent again (its reply was lost): refused, nothing applied.
    assert server.push(forwarded).error == "duplicate"
    # The worker's own retry, straight to the server once its relay stopped answering: refused.
    before = server.snapshot().params
    assert server.push(a1).error == "duplicate"
    # A second relay carrying that push and a fresh one: refused whole, so the fresh one is lost
    # with it (a push in flight) rather than the old one applied twice.
    other = relay_of(server, "r2")
    b1 = push("b", 1, 1, ramp(server, 1.0))
    assert other.admit(a1) is None and other.admit(b1) is None
    both = other.forward([a1, b1])
    reply = server.push(both)
    assert (reply.accepted, reply.error) == (False, "duplicate")
    assert server.version == 1 and server.updates_applied == 1 and same_params(server.snapshot().params, before)
    answers = other.answers(both, [a1, b1], Refusal(reply.error, reply.detail, reply.version))
    assert [(a.accepted, a.error) for a in answers] == [(False, "duplicate"), (False, "duplicate")]


def test_a_restarted_server_still_knows_the_workers_a_relay_pushed_for(cfg, server):
    relay = relay_of(server)
    a1 = push("a", 1, 0, ramp(server, 1.0))
    relay.admit(a1)
    server.push(relay.forward([a1]))
    restarted = ParameterServerCore(cfg, server.shape)
    restarted.load_state_tensors(server.state_tensors(), server.version, server.updates_applied)
    restarted.restore_bookkeeping(server.bookkeeping())
    assert restarted.push(a1).error == "duplicate"


def test_the_relay_refuses_at_the_edge_what_the_server_would_and_takes_the_rest(server):
    relay = relay_of(server)
    nan = ramp(server, 1.0)
    next(iter(next(iter(nan.values())).values())).flat[0] = np.nan
    wrong = ramp(server, 1.0)
    g, n = next((g, n) for g, t in wrong.items() for n in t)
    wrong[g][n] = np.zeros(3, np.float32)
    verdicts = [relay.admit(p) for p in (
        push("a", 1, 0, ramp(server, 1.0)),
        push("a", 1, 0, ramp(server, 1.0)),  # the same push again
        push("b", 1, 5, ramp(server, 1.0)),  # a version the relay never handed out
        push("c", 1, 0, nan),
        push("d", 1, 0, wrong),
        push("e", 1, 0, ramp(server, 1.0)),
    )]
    assert [v and v.code for v in verdicts] == [None, "duplicate", "bad_version", "not_finite", "bad_shape", None]
    assert relay.refused == {"duplicate": 1, "bad_version": 1, "not_finite": 1, "bad_shape": 1}
    # A push computed too long ago is stale at the relay as at the server.
    for i in range(MAX_STALENESS + 1):
        server.push(push("other", i + 1, server.version, ramp(server, 0.1)))
    relay.follow(server.snapshot())
    assert relay.admit(push("f", 1, 0, ramp(server, 1.0))).code == "stale"
    assert relay.admit(push("f", 2, server.version - MAX_STALENESS, ramp(server, 1.0))) is None


def test_a_refused_forward_is_refused_for_every_worker_with_the_servers_code(server):
    relay = relay_of(server)
    pushes = [push("a", 1, 0, ramp(server, 1.0)), push("b", 1, 0, ramp(server, 1.0))]
    for p in pushes:
        relay.admit(p)
    forwarded = relay.forward(pushes)
    answers = relay.answers(forwarded, pushes, Refusal("stale", "too old", 9))
    assert [(a.accepted, a.error, a.version) for a in answers] == [(False, "stale", 9)] * 2
    assert relay.forwards_applied == 0 and relay.snapshot.version == 0


def test_a_relay_follows_a_server_that_resumed_from_an_older_checkpoint(cfg, server):
    relay = relay_of(server)
    for i in range(3):
        server.push(push("other", i + 1, server.version, ramp(server, 0.1)))
    relay.follow(server.snapshot())
    assert relay.snapshot.version == 3
    older = ParameterServerCore(cfg, server.shape)  # a server back at version 0
    relay.follow(older.snapshot())
    assert relay.snapshot.version == 3  # an older version is no news by itself
    pushes = [push("a", 1, 3, ramp(server, 1.0))]
    relay.admit(pushes[0])
    reply = older.push(relay.forward(pushes))
    assert reply.error == "bad_version"  # the relay's version is one this server never issued
    relay.follow(older.snapshot(), restarted=True)
    assert relay.snapshot.version == 0
    fresh = push("a", 2, 0, ramp(server, 1.0))
    assert relay.admit(fresh) is None and older.push(relay.forward([fresh])).accepted
