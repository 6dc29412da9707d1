"""Coalescing: pushes queued together are one Adam step on the sum of their gradients, each push
still checked, numbered, counted and answered on its own; and the update thread's batches."""

import queue

import numpy as np
import pytest

from a3c2.algo.env_shape import EnvShape
from a3c2.config import ConfigError, config_from_preset
from a3c2.wire.service import GradientPush
from parameter_server.core import ParameterServerCore
from parameter_server.request_batches import RequestBatches

LR = 1e-3


@pytest.fixture
def core():
    cfg = config_from_preset("hidden-reward", {"model.size_x": 1, "model.comm_channels": 2, "train.lr": LR,
                                               "train.max_staleness": 3, "train.coalesce": 8}).check()
    return ParameterServerCore(cfg, EnvShape.probe(cfg))


def filled(core, value):
    return {g: {n: np.full(shape, value, np.float32) for n, (shape, _) in t.items()} for g, t in core.expected.items()}


def with_nan(core):
    grads = filled(core, 1.0)
    g, n = next((g, n) for g, t in grads.items() for n in t)
    grads[g][n].flat[0] = np.nan
    return grads


def push(worker, push_id, base_version, grads, incarnation="inc"):
    return GradientPush(worker, incarnation, push_id, base_version, grads, want_params=True)


def adam_state(core, key):
    return [core.optimizer.state[p][key] for named in core._params.values() for p in named.values()]


def test_queued_pushes_are_one_adam_step_on_their_summed_gradient(core):
    before = core.snapshot().params
    replies = core.push_batch([push("a", 1, 0, filled(core, 0.5)), push("b", 1, 0, with_nan(core)),
                               push("c", 1, 0, filled(core, -2.0))])
    assert [r.accepted for r in replies] == [True, False, True]
    assert replies[1].error == "not_finite"  # refused alone: the other two still apply
    assert [r.version for r in replies] == [1, 1, 1] and core.version == 1  # one step, one version
    assert core.updates_applied == 2 and [r.staleness for r in replies if r.accepted] == [0, 0]
    # By hand, for the gradient 0.5 + (-2.0) = -1.5 (the refused push adds nothing), Adam's first
    # step: exp_avg = (1 - 0.9) * -1.5, exp_avg_sq = (1 - 0.999) * 1.5^2, and the bias-corrected
    # step lr * m / (sqrt(v) + eps) = lr * -1.5 / 1.5: every parameter rises by lr. A mean of the
    # two would have made exp_avg -0.075.
    for m in adam_state(core, "exp_avg"):
        np.testing.assert_allclose(m.numpy(), -0.15, rtol=1e-6)
    for v in adam_state(core, "exp_avg_sq"):
        np.testing.assert_allclose(v.numpy(), 0.00225, rtol=1e-5)
    assert [float(s) for s in adam_state(core, "step")] == [1.0] * len(adam_state(core, "step"))
    after = replies[2].snapshot.params
    for g, t in before.items():
        for n, a in t.items():
            np.testing.assert_allclose(after[g][n], a + LR, rtol=0, atol=1e-7)
    assert core.bookkeeping()["last_push"] == {"a/inc": 1, "c/inc": 1}
    assert core.counters()["updates_rejected"] == {"not_finite": 1}


def test_a_coalesced_step_is_the_step_of_one_push_of_the_sum_bit_for_bit(core):
    twin = ParameterServerCore(core.cfg, core.shape)
    g1, g2 = filled(core, 0.25), filled(core, -0.75)
    for a in (a for t in g1.values() for a in t.values()):  # not uniform: the sum is not just a sign
        a.flat[:] = np.linspace(-1, 1, a.size, dtype=np.float32)
    core.push_batch([push("a", 1, 0, g1), push("b", 1, 0, g2)])
    summed = {g: {n: a + g2[g][n] for n, a in t.items()} for g, t in g1.items()}
    twin.push(push("a", 1, 0, summed))
    assert core.version == twin.version == 1
    got, want = core.snapshot().params, twin.snapshot().params
    assert all(got[g][n].tobytes() == want[g][n].tobytes() for g, t in want.items() for n in t)


def test_numbering_and_versions_are_checked_per_push_within_a_batch(core):
    assert core.push_batch([push("a", 1, 0, filled(core, 0.1))])[0].accepted
    replies = core.push_batch([
        push("a", 1, 0, filled(core, 0.1)),  # applied in the previous step: a retry
        push("b", 1, 0, filled(core, 0.1)),  # one version behind: staleness 1
        push("b", 1, 0, filled(core, 0.1)),  # the same push twice in one batch: applied once
        push("b", 2, 1, filled(core, 0.1)),  # its next push, on the current version
        push("c", 1, 2, filled(core, 0.1)),  # a version this server never issued
        push("a", 1, 0, filled(core, 0.1), incarnation="new"),  # a restarted worker numbers from 1
    ])
    assert [r.error for r in replies] == ["duplicate", "", "duplicate", "", "bad_version", ""]
    assert [r.staleness for r in replies if r.accepted] == [1, 0, 1]
    assert core.version == 2 and core.updates_applied == 4
    assert {r.version for r in replies} == {2}
    counters = core.counters()
    assert counters["staleness_sum"] == 2 and counters["staleness_max"] == 1
    assert counters["updates_rejected"] == {"duplicate": 2, "bad_version": 1}
    assert core.bookkeeping()["last_push"] == {"a/inc": 1, "b/inc": 2, "a/new": 1}


def test_stale_pushes_are_refused_and_a_batch_of_refusals_makes_no_step(core):
    for i in range(4):
        assert core.push(push("a", i + 1, i, filled(core, 0.1))).accepted
    before = {(g, n): a.tobytes() for g, t in core.snapshot().params.items() for n, a in t.items()}
    steps = [float(s) for s in adam_state(core, "step")]
    replies = core.push_batch([push("b", 1, 0, filled(core, 0.1)), push("c", 1, 1, with_nan(core))])
    assert [r.error for r in replies] == ["stale", "not_finite"]  # 4 behind, over max_staleness 3
    assert core.version == 4 and core.updates_applied == 4
    assert [float(s) for s in adam_state(core, "step")] == steps
    assert {(g, n): a.tobytes() for g, t in core.snapshot().params.items() for n, a in t.items()} == before
    assert "b/inc" not in core.bookkeeping()["last_push"]


def test_coalesce_and_accumulate_must_be_at_least_one():
    for field in ("train.coalesce", "train.accumulate"):
        with pytest.raises(ConfigError, match=field.split(".")[1]):
            config_from_preset("hidden-reward", {field: 0}).check()


def queued(*items):
    requests = queue.Queue()
    for item in items:
        requests.put(item)
    return requests


def test_update_batches_take_only_consecutive_queued_updates_up_to_the_cap():
    requests = queued(("update", 1), ("update", 2), ("update", 3), ("params", 4), ("update", 5), ("status", 6),
                      ("update", 7), None)
    batches = RequestBatches(requests, coalesce=2)
    taken = [batches.next() for _ in range(6)]
    assert taken == [("update", [1, 2]), ("update", [3]), ("params", [4]), ("update", [5]), ("status", [6]),
                     ("update", [7])]
    assert batches.next() is None


def test_without_coalescing_every_request_is_taken_alone():
    batches = RequestBatches(queued(("update", 1), ("update", 2), None), coalesce=1)
    assert [batches.next(), batches.next(), batches.next()] == [("update", [1]), ("update", [2]), None]


def test_a_batch_is_what_had_queued_and_never_waits_to_fill():
    requests = queued(("update", 1))
    batches = RequestBatches(requests, coalesce=8)
    assert batches.next() == ("update", [1])
    requests.put(("update", 2))
    requests.put(None)  # shutdown ends a batch and comes next
    assert batches.next() == ("update", [2])
    assert batches.next() is None
