"""The wire schema: array round trips, every refusal code, flat group buffers, the push and its
replies, and speed."""

import math
import time

import msgpack
import numpy as np
import pytest

from a3c2.wire import codec as wire
from a3c2.wire.codec import WireError
from a3c2.wire.protocol import training
from a3c2.wire.service import GradientPush, Member, PushReply, Snapshot

RUN = "run1"
SHAPES = [(), (0,), (3,), (2, 0, 4), (2, 3), (1, 2, 3, 4)]


def sample(dtype, shape, seed=0):
    rng = np.random.default_rng(seed)
    if np.dtype(dtype) == np.bool_:
        return rng.random(shape) < 0.5
    return (rng.standard_normal(shape) * 100).astype(dtype)


def through_message(body):
    return wire.decode_message(wire.encode_message("k", RUN, body), "k", RUN, 1 << 20)


def raises_code(code, fn, *args):
    with pytest.raises(WireError) as info:
        fn(*args)
    assert info.value.code == code, info.value
    return info.value


# --------------------------------------------------------------------------- arrays


@pytest.mark.parametrize("dtype", sorted(wire.ALLOWED_DTYPES))
@pytest.mark.parametrize("shape", SHAPES)
def test_array_round_trip_is_bit_exact(dtype, shape):
    original = sample(dtype, shape)
    message = through_message({"a": wire.encode_array(original)})
    back = wire.decode_array(message["a"])
    assert back.dtype == np.dtype(dtype) and back.shape == shape
    assert back.tobytes() == original.tobytes()


def test_decoded_array_is_read_only_view_of_payload():
    back = wire.decode_array(through_message({"a": wire.encode_array(np.arange(4.0))})["a"])
    assert not back.flags.writeable
    with pytest.raises(ValueError):
        back[0] = 1.0
    assert np.array(back).flags.writeable  # a copy is the documented way to write


def test_non_contiguous_and_big_endian_arrays_travel_as_little_endian_c_order():
    strided = np.arange(12, dtype=np.float32).reshape(3, 4)[:, ::2]
    big = np.arange(5, dtype=">i4")
    for original in (strided, big):
        back = wire.decode_array(through_message({"a": wire.encode_array(original)})["a"])
        np.testing.assert_array_equal(back, original)
        assert back.dtype.byteorder in ("<", "=", "|")


def test_unsupported_dtype_is_refused_on_encode():
    with pytest.raises(ValueError, match="float16"):
        wire.encode_array(np.zeros(2, np.float16))


def test_tensor_groups_round_trip():
    groups = {"actor": {"w": sample("float32", (3, 2)), "b": sample("float32", (2,))}, "comm": {"steps": np.int64(7)}}
    back = wire.decode_tensor_groups(through_message({"g": wire.encode_tensor_groups(groups)})["g"])
    assert back.keys() == groups.keys() and back["actor"].keys() == groups["actor"].keys()
    np.testing.assert_array_equal(back["actor"]["w"], groups["actor"]["w"])
    assert back["comm"]["steps"].shape == () and back["comm"]["steps"] == 7


# --------------------------------------------------------------------------- bad arrays


def good_array_map():
    return {"dtype": "float32", "shape": [2, 3], "data": bytes(24)}


@pytest.mark.parametrize(
    "change",
    [
        {"dtype": "float16"},
        {"dtype": "object"},
        {"dtype": 5},
        {"shape": [2, -3]},
        {"shape": [2.0, 3]},
        {"shape": [True, 3]},
        {"shape": "2,3"},
        {"data": bytes(23)},  # truncated
        {"data": bytes(25)},
        {"data": "not bytes"},
        {"extra": 1},
    ],
)
def test_bad_array_maps_are_refused(change):
    crafted = {**good_array_map(), **change}
    raw = msgpack.packb({"schema": wire.SCHEMA_VERSION, "kind": "k", "run": RUN, "a": crafted})
    message = wire.decode_message(raw, "k", RUN, 1 << 20)
    raises_code("bad_array", wire.decode_array, message["a"])


def test_bool_array_with_bytes_other_than_0_or_1_is_refused():
    raises_code("bad_array", wire.decode_array, {"dtype": "bool", "shape": [2], "data": b"\x01\x02"})


def test_array_that_is_not_a_map_is_refused():
    raises_code("bad_array", wire.decode_array, [1, 2, 3])


def test_tensor_groups_that_are_not_nested_maps_are_malformed():
    raises_code("malformed", wire.decode_tensor_groups, {"actor": [1, 2]})
    raises_code("malformed", wire.decode_tensor_groups, [1])


# --------------------------------------------------------------------------- messages


def test_message_round_trip_keeps_header_and_body():
    message = wire.decode_message(wire.encode_message("update", RUN, {"version": 3, "push": 9}), "update", RUN, 1000)
    assert message == {"schema": wire.SCHEMA_VERSION, "kind": "update", "run": RUN, "version": 3, "push": 9}


def test_any_kind_is_accepted_when_none_is_expected():
    assert wire.decode_message(wire.encode_message("x", RUN, {}), None, RUN, 1000)["kind"] == "x"


def test_body_may_not_override_header_fields():
    with pytest.raises(ValueError, match="schema"):
        wire.encode_message("k", RUN, {"schema": 99})


@pytest.mark.parametrize(
    "raw",
    [
        bytes(np.random.default_rng(1).integers(0, 256, 64, dtype=np.uint8)),
        b"",
        b"\xc1",  # a byte msgpack never uses
        msgpack.packb([1, 2, 3]),
        msgpack.packb({"kind": "k", "run": RUN}),  # no schema
        msgpack.packb({"schema": "1", "kind": "k", "run": RUN}),
        msgpack.packb({"schema": 1, "kind": 3, "run": RUN}),
        msgpack.packb({"schema": 1, "kind": "k", "run": RUN}) + b"\x00",  # trailing bytes
        msgpack.packb({"schema": 1, "kind": "k", "run": RUN})[:-2],  # truncated
        msgpack.packb({1: 2}),
    ],
)
def test_malformed_payloads_are_refused(raw):
    raises_code("malformed", wire.decode_message, raw, "k", RUN, 1 << 20)


def test_each_header_check_has_its_code():
    def crafted(**fields):
        return msgpack.packb({"schema": wire.SCHEMA_VERSION, "kind": "k", "run": RUN, **fields})

    raises_code("schema", wire.decode_message, crafted(schema=wire.SCHEMA_VERSION + 1), "k", RUN, 1000)
    raises_code("wrong_run", wire.decode_message, crafted(run="other"), "k", RUN, 1000)
    raises_code("wrong_kind", wire.decode_message, crafted(kind="params"), "k", RUN, 1000)
    error = raises_code("too_large", wire.decode_message, crafted(pad=bytes(2000)), "k", RUN, 1000)
    assert "1000" in str(error)


# --------------------------------------------------------------------------- check_tensors

EXPECTED = {"actor": {"w": ((2, 3), np.float32), "b": ((3,), np.float32)}, "comm": {"w": ((4,), "float32")}}


def valid_tensors():
    return {
        "actor": {"w": np.ones((2, 3), np.float32), "b": np.zeros(3, np.float32)},
        "comm": {"w": np.ones(4, np.float32)},
    }


def test_valid_tensors_pass():
    wire.check_tensors(valid_tensors(), EXPECTED)


@pytest.mark.parametrize(
    "code, change",
    [
        ("unknown_group", lambda t: t.update(critic={"w": np.ones(1, np.float32)})),
        ("unknown_tensor", lambda t: t["actor"].update(extra=np.ones(1, np.float32))),
        ("missing_tensor", lambda t: t["actor"].pop("b")),
        ("missing_tensor", lambda t: t.pop("comm")),
        ("bad_shape", lambda t: t["actor"].update(w=np.ones((3, 2), np.float32))),
        ("bad_shape", lambda t: t["comm"].update(w=np.ones((4, 1), np.float32))),
        ("bad_dtype", lambda t: t["actor"].update(b=np.zeros(3, np.float64))),
        ("not_finite", lambda t: t["actor"]["w"].__setitem__((1, 2), np.nan)),
        ("not_finite", lambda t: t["comm"]["w"].__setitem__(0, -np.inf)),
    ],
)
def test_check_tensors_refusals(code, change):
    tensors = valid_tensors()
    change(tensors)
    raises_code(code, wire.check_tensors, tensors, EXPECTED)


def test_nan_survives_the_wire_and_is_caught_after_decoding():
    tensors = valid_tensors()
    tensors["actor"]["b"][1] = np.inf
    message = through_message({"g": wire.encode_tensor_groups(tensors)})
    raises_code("not_finite", wire.check_tensors, wire.decode_tensor_groups(message["g"]), EXPECTED)


# --------------------------------------------------------------------------- flat group buffers


def test_flatten_and_unflatten_round_trip_through_the_wire():
    groups = {g: {name: sample("float32", shape, seed=i)
                  for i, (name, shape) in enumerate(specs.items())} for g, specs in {
        "actor": {"w": (4, 3), "b": (3,), "s": ()},
        "comm": {"w": (2, 2), "empty": (0, 5)},
    }.items()}
    flats, layouts = wire.flatten_groups(groups)
    assert all(f.dtype == np.float32 and f.ndim == 1 and f.flags.c_contiguous for f in flats.values())
    assert flats["actor"].size == 12 + 3 + 1
    message = through_message({"g": {g: wire.encode_array(f) for g, f in flats.items()}})
    received = {g: wire.decode_array(a) for g, a in message["g"].items()}
    back = wire.unflatten_groups(received, layouts)
    for g in groups:
        assert back[g].keys() == groups[g].keys()
        for name in groups[g]:
            assert back[g][name].shape == groups[g][name].shape
            assert back[g][name].tobytes() == groups[g][name].tobytes()


def test_layout_depends_only_on_shapes_not_on_dict_order():
    a = wire.GroupLayout.from_shapes({"w": (2, 3), "b": (3,)})
    b = wire.GroupLayout.from_shapes({"b": (3,), "w": (2, 3)})
    assert a == b and [s.name for s in a.slots] == ["b", "w"] and a.size == 9


def test_unflatten_refuses_wrong_size_dtype_and_groups():
    layout = wire.GroupLayout.from_shapes({"w": (2, 3)})
    raises_code("bad_shape", wire.unflatten_group, np.zeros(5, np.float32), layout)
    raises_code("bad_dtype", wire.unflatten_group, np.zeros(6, np.float64), layout)
    raises_code("unknown_group", wire.unflatten_groups, {"x": np.zeros(6, np.float32)}, {"g": layout})
    raises_code("missing_tensor", wire.unflatten_groups, {}, {"g": layout})


def test_flatten_refuses_tensors_that_do_not_match_the_layout():
    layout = wire.GroupLayout.from_shapes({"w": (2,)})
    with pytest.raises(ValueError):
        wire.flatten_group({"v": np.zeros(2, np.float32)}, layout)


# --------------------------------------------------------------------------- the push and its replies

TEAM = {"g": {"w": ((2, 3), "float32"), "b": ((3,), "float32")}, "h": {"v": ((4,), "float32")}}


def team_arrays(seed=0):
    return {g: {n: sample("float32", shape, seed=seed + i) for i, (n, (shape, _)) in enumerate(t.items())}
            for g, t in TEAM.items()}


def as_bytes(groups):
    return {(g, n): a.tobytes() for g, t in groups.items() for n, a in t.items()}


@pytest.mark.parametrize("want_params", [True, False])
def test_a_push_reads_back_as_the_worker_made_it(want_params):
    grads = team_arrays()
    sent = GradientPush("w7", "0123abcd", 5, 2, grads, want_params)
    payload = training.encode_push(RUN, sent)
    # On the wire the id and the incarnation stay two fields (docs/PROTOCOL.md, "push").
    fields = msgpack.unpackb(payload, raw=False)
    assert (fields["worker"], fields["incarnation"], fields["want_params"]) == ("w7", "0123abcd", want_params)
    got = training.decode_push(payload, RUN, 1 << 20, training.group_layouts(TEAM))
    assert (got.worker, got.incarnation, got.push_id, got.base_version, got.want_params) == (
        "w7", "0123abcd", 5, 2, want_params)
    assert got.sender == "w7/0123abcd"
    assert as_bytes(got.grads) == as_bytes(grads)


MEMBERS = (Member("w1", "aa", 3, 4), Member("w2", "bb", 9, 2))


def test_a_relay_push_reads_back_with_its_members_and_a_workers_push_has_none():
    relayed = GradientPush("relay-a", "cafe", 1, 2, team_arrays(), True, MEMBERS)
    got = training.decode_push(training.encode_push(RUN, relayed), RUN, 1 << 20, training.group_layouts(TEAM))
    assert got.members == MEMBERS and got.gradients == 2
    assert [m.sender for m in got.members] == ["w1/aa", "w2/bb"]
    plain = training.encode_push(RUN, GradientPush("w7", "0123abcd", 5, 2, team_arrays()))
    assert "members" not in msgpack.unpackb(plain, raw=False)  # a worker's bytes are what they were
    assert training.decode_push(plain, RUN, 1 << 20, training.group_layouts(TEAM)).gradients == 1


@pytest.mark.parametrize("members", [
    "w1",  # not a list
    [],  # a relay push carries at least one
    [["w1", "aa", 3]],  # three fields of four
    [["w/1", "aa", 3, 2]],  # a worker id that is no key chunk
    [["w1", "", 3, 2]],  # an empty incarnation
    [["w1", "aa", 0, 2]],  # push ids start at 1
    [["w1", "aa", 3, "2"]],  # a base version that is no int
    [["w1", "aa", 3, 2], ["w1", "aa", 4, 2]],  # one sender twice
    [["w1", "aa", 3, 3]],  # the push's base version (2) is not the oldest member's
    [[f"w{i}", "aa", 1, 2] for i in range(training.MAX_MEMBERS + 1)],  # too many
], ids=["not-a-list", "empty", "three-fields", "bad-worker", "no-incarnation", "push-id-0", "string-version",
        "sender-twice", "base-not-oldest", "too-many"])
def test_hostile_members_are_malformed(members):
    body = msgpack.unpackb(training.encode_push(RUN, GradientPush("r", "cafe", 1, 2, team_arrays(), True, MEMBERS)),
                           raw=False)
    body["members"] = members
    payload = msgpack.packb(body, use_bin_type=True)
    with pytest.raises(WireError) as raised:
        training.decode_push(payload, RUN, 1 << 24, training.group_layouts(TEAM))
    assert raised.value.code == "malformed"


def test_a_push_reply_reads_back_with_its_staleness_and_parameters():
    params = team_arrays(seed=3)
    data = training.push_reply(RUN, PushReply(True, 7, staleness=3, snapshot=Snapshot(7, params)))
    back = training.decode_push_reply(data, RUN, TEAM)
    assert (back.accepted, back.version, back.staleness, back.stop, back.error) == (True, 7, 3, False, "")
    assert back.snapshot.version == 7 and as_bytes(back.snapshot.params) == as_bytes(params)
    bare = training.decode_push_reply(training.push_reply(RUN, PushReply(True, 8, staleness=0)), RUN, TEAM)
    assert (bare.version, bare.staleness, bare.snapshot) == (8, 0, None)


def test_a_params_reply_reads_back_with_its_config_and_snapshot():
    snapshot = Snapshot(4, team_arrays(seed=5))
    back = training.decode_params_reply(training.params_reply(RUN, snapshot, {"preset": "x"}, False), RUN, TEAM)
    assert (back.config, back.stop, back.snapshot.version) == ({"preset": "x"}, False, 4)
    assert as_bytes(back.snapshot.params) == as_bytes(snapshot.params)


# --------------------------------------------------------------------------- speed


def test_100k_parameters_encode_and_decode_fast():
    # A generous bound: on a shared 2-core box this takes ~0.1-0.3 ms; per-element Python
    # would take tens of milliseconds.
    shapes = {"w1": (128, 128), "b1": (128,), "w2": (128, 128), "b2": (128,), "w3": (128, 16), "b3": (16,)}
    rng = np.random.default_rng(0)
    groups = {g: {n: rng.standard_normal(s).astype(np.float32) for n, s in shapes.items()}
              for g in ("actor", "critic", "comm")}
    layouts = {g: wire.GroupLayout.from_shapes(shapes) for g in groups}
    expected = {g: {n: (s, np.float32) for n, s in shapes.items()} for g in groups}
    assert sum(math.prod(s) for s in shapes.values()) * 3 > 100_000

    def round_trip():
        flats = {g: wire.flatten_group(t, layouts[g])[0] for g, t in groups.items()}
        data = wire.encode_message("update", RUN, {"grads": {g: wire.encode_array(f) for g, f in flats.items()}})
        message = wire.decode_message(data, "update", RUN, 1 << 24)
        received = wire.unflatten_groups({g: wire.decode_array(a) for g, a in message["grads"].items()}, layouts)
        wire.check_tensors(received, expected)

    round_trip()
    started = time.perf_counter()
    for _ in range(20):
        round_trip()
    assert (time.perf_counter() - started) / 20 < 0.01
