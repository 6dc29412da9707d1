"""The training conversation: every message of workers, the parameter server and ``a3c2 status``,
both sides of each (the fields: docs/PROTOCOL.md; the design: docs/INTERNALS.md)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from a3c2.algo.episode_stats import EpisodeStats
from a3c2.wire import codec as wire
from a3c2.wire.codec import GroupLayout, WireError
from a3c2.wire.keys import validate_name
from a3c2.wire.service import Arrays, GradientPush, Member, PushReply, Shapes, Snapshot, WorkerReport

PUSH, PUSH_REPLY, PARAMS, STATUS, STATS, ERROR = "push", "push_reply", "params", "status", "stats", "error"

MAX_INCARNATION_CHARS = 64
MAX_MEMBERS = 4096  # worker pushes one relay push may carry
MAX_STATS_BYTES = 1 << 20
MAX_REPLY_BYTES = 1 << 30
MAX_STATUS_BYTES = 1 << 24


# --- push: worker -> server, the payload of a query on ps/update ---------------------------------


def request_limit_bytes(expected: Shapes) -> int:
    """The size limit of a push: twice its float32 tensors, plus room for the header and names."""
    floats = sum(math.prod(shape) for tensors in expected.values() for shape, _ in tensors.values())
    return 2 * 4 * floats + (64 << 10)


def group_layouts(expected: Shapes) -> dict[str, GroupLayout]:
    """How each group's tensors sit in the one float32 buffer a worker pushes for it."""
    return {g: GroupLayout.from_shapes({n: shape for n, (shape, _) in t.items()}) for g, t in expected.items()}


def encode_push(run: str, push: GradientPush) -> bytes:
    flats, _ = wire.flatten_groups(push.grads)
    members = {"members": [[m.worker, m.incarnation, m.push_id, m.base_version] for m in push.members]}
    return wire.encode_message(PUSH, run, {
        "worker": push.worker,
        "incarnation": push.incarnation,
        "push_id": push.push_id,
        "base_version": push.base_version,
        "want_params": push.want_params,
        "flat_grads": {group: wire.encode_array(flat) for group, flat in flats.items()},
        **(members if push.members else {}),  # a worker's push is byte for byte what it was before relays
    })


def decode_push(data: bytes, run: str, max_bytes: int, layouts: dict[str, GroupLayout]) -> GradientPush:
    """The push of a ps/update payload, exactly as the worker made it."""
    message = wire.decode_message(data, PUSH, run, max_bytes)
    worker = _name(message, "worker")
    incarnation = _incarnation(wire.typed(message, "incarnation", str))
    push_id = wire.count(message, "push_id", minimum=1)
    base_version = wire.typed(message, "base_version", int)
    want_params = wire.typed(message, "want_params", bool)
    flats = wire.typed(message, "flat_grads", dict)
    members = _members(message, base_version) if "members" in message else ()
    # Decoded arrays are read-only views of the payload; torch wants gradients it may write, so
    # each buffer is copied once here (the in-process path hands the core fresh arrays too).
    grads = wire.unflatten_groups({g: wire.decode_array(a).copy() for g, a in flats.items()}, layouts)
    return GradientPush(worker, incarnation, push_id, base_version, grads, want_params, members)


def _incarnation(text: str) -> str:
    if not 0 < len(text) <= MAX_INCARNATION_CHARS:
        raise WireError("malformed", f"incarnation must be 1 to {MAX_INCARNATION_CHARS} characters")
    return text


def _members(message: dict, base_version: int) -> tuple[Member, ...]:
    """A relay push's members: 1 to MAX_MEMBERS distinct senders, each [worker, incarnation,
    push_id, base_version]; the push's own base version is the oldest of theirs."""
    entries = wire.typed(message, "members", list)
    if not 0 < len(entries) <= MAX_MEMBERS:
        raise WireError("malformed", f"members must hold 1 to {MAX_MEMBERS} pushes")
    members = tuple(_member(entry) for entry in entries)
    if len({m.sender for m in members}) != len(members):
        raise WireError("malformed", "a relay push holds at most one push per sender")
    if min(m.base_version for m in members) != base_version:
        raise WireError("malformed", "a relay push's base_version must be the oldest of its members'")
    return members


def _member(entry) -> Member:
    if not isinstance(entry, list) or len(entry) != 4:
        raise WireError("malformed", "a member must be [worker, incarnation, push_id, base_version]")
    fields = dict(zip(("worker", "incarnation", "push_id", "base_version"), entry))
    return Member(_name(fields, "worker"), _incarnation(wire.typed(fields, "incarnation", str)),
                  wire.count(fields, "push_id", minimum=1), wire.typed(fields, "base_version", int))


def _name(message: dict, field: str) -> str:
    try:
        return validate_name(wire.typed(message, field, str), field)
    except ValueError as error:
        raise WireError("malformed", str(error)) from None


# --- Replies: server -> worker -------------------------------------------------------------------


# A push_reply reads back into the service's PushReply; these two are the wire's own messages:
# ``params`` carries what no push answer has (the config, the stop), and ``error`` answers both
# ps/params and ps/update.


@dataclass(frozen=True)
class ParamsReply:
    """A ``params`` reply on ps/params: the run's config and the parameters of one version."""

    config: dict
    stop: bool
    snapshot: Snapshot


@dataclass(frozen=True)
class Refusal:
    """An ``error`` reply: the request was not applied, for the stable reason ``code``."""

    code: str
    detail: str
    version: int


def pack_with_blobs(fields: dict[str, Any], blobs: dict[str, bytes]) -> bytes:
    """One msgpack map of ``fields`` plus entries whose values are already-packed msgpack."""
    packer = msgpack.Packer(use_bin_type=True)
    parts = [packer.pack_map_header(len(fields) + len(blobs))]
    for key, value in fields.items():
        parts += [packer.pack(key), packer.pack(value)]
    for key, blob in blobs.items():
        parts += [packer.pack(key), blob]
    return b"".join(parts)


def push_reply(run: str, reply: PushReply) -> bytes:
    """An applied push's reply; the parameters are the snapshot's bytes, packed once per version.
    ``stop`` is false: a push that arrives after the stop gets the ``stopping`` error instead."""
    fields = {**wire.header(PUSH_REPLY, run), "accepted": True, "version": reply.version,
              "staleness": reply.staleness, "stop": False}
    return pack_with_blobs(fields, {"params": reply.snapshot.packed()} if reply.snapshot is not None else {})


def params_reply(run: str, snapshot: Snapshot, config: dict, stop: bool) -> bytes:
    fields = {**wire.header(PARAMS, run), "version": snapshot.version, "config": config, "stop": stop}
    return pack_with_blobs(fields, {"params": snapshot.packed()})


def error_reply(run: str, code: str, detail: str, version: int) -> bytes:
    return wire.encode_message(ERROR, run, {"code": code, "detail": detail, "version": version})


def decode_params_reply(data: bytes, run: str, expected: Shapes | None = None) -> ParamsReply:
    """A ps/params reply; its parameters must match ``expected`` where given (always finite float32)."""
    m = wire.decode_message(data, PARAMS, run, MAX_REPLY_BYTES)
    version, config, stop = wire.count(m, "version"), wire.typed(m, "config", dict), wire.typed(m, "stop", bool)
    return ParamsReply(config, stop, Snapshot(version, _params(m, expected)))


def decode_push_reply(data: bytes, run: str, expected: Shapes | None = None) -> PushReply:
    """An applied push's reply (a refusal is an ``error``: ``decode_refusal``)."""
    m = wire.decode_message(data, PUSH_REPLY, run, MAX_REPLY_BYTES)
    if wire.typed(m, "accepted", bool) is not True:
        raise WireError("malformed", "a push_reply must say accepted: true (a refusal is an error reply)")
    params = _params(m, expected) if "params" in m else None
    version, staleness = wire.count(m, "version", minimum=1), wire.count(m, "staleness")
    snapshot = Snapshot(version, params) if params is not None else None
    return PushReply(True, version, staleness, snapshot, stop=wire.typed(m, "stop", bool))


def decode_refusal(data: bytes, run: str) -> Refusal:
    m = wire.decode_message(data, ERROR, run, MAX_REPLY_BYTES)
    return Refusal(wire.typed(m, "code", str), wire.typed(m, "detail", str), wire.count(m, "version"))


def _params(message: dict, expected: Shapes | None) -> Arrays:
    groups = wire.decode_tensor_groups(message.get("params"))
    wire.check_tensors(groups, expected)
    # Decoded arrays are read-only views of the payload; the team copies into its own tensors,
    # and torch warns on read-only arrays, so the caller gets writable copies.
    return {g: {n: np.array(a) for n, a in t.items()} for g, t in groups.items()}


# --- status: server -> anyone, the reply on ps/status --------------------------------------------


def status_reply(run: str, status: dict) -> bytes:
    return wire.encode_message(STATUS, run, status)


def decode_status(data: bytes, run: str) -> dict:
    """The status fields (header removed)."""
    m = wire.decode_message(data, STATUS, run, MAX_STATUS_BYTES)
    return {k: v for k, v in m.items() if k not in wire.HEADER_FIELDS}


def finite_or_none(value: float) -> float | None:
    """Status numbers travel as msgpack floats; NaN before the first episode becomes nil."""
    return value if isinstance(value, (int, float)) and np.isfinite(value) else None


# --- stats: worker -> server, the publication on stats/<worker> ----------------------------------


def encode_stats(run: str, report: WorkerReport) -> bytes:
    return wire.encode_message(STATS, run, {
        "worker": report.worker,
        "env_steps": int(report.env_steps),
        "agent_steps": int(report.agent_steps),
        "episodes": dataclasses.asdict(report.episodes),
        "losses": plain_numbers(report.losses),
        "messages_attempted": int(report.messages_attempted),
        "messages_lost": int(report.messages_lost),
    })


def decode_stats(data: bytes, run: str, key_worker: str) -> WorkerReport:
    """A worker's report; its ``worker`` field must be the id in the key it was published on."""
    m = wire.decode_message(data, STATS, run, MAX_STATS_BYTES)
    worker = _name(m, "worker")
    if worker != key_worker:
        raise WireError("malformed", f"stats of {worker!r} published under stats/{key_worker}")
    return WorkerReport(
        worker, wire.count(m, "env_steps"), wire.count(m, "agent_steps"),
        decode_episode_stats(wire.typed(m, "episodes", dict)), wire.numbers(m.get("losses"), "losses"),
        wire.count(m, "messages_attempted"), wire.count(m, "messages_lost"),
    )


def decode_episode_stats(m: dict) -> EpisodeStats:
    """Finished episodes' stats: a count, finite sums, and a count of at most that per metric."""
    count = wire.count(m, "count")
    floats = [_finite(m, name) for name in ("return_mean", "return_m2", "length_sum")]
    sums, counts = wire.numbers(m.get("metric_sums"), "metric_sums"), m.get("metric_counts")
    if not isinstance(counts, dict) or set(counts) != set(sums) or not all(
            type(n) is int and 0 < n <= count for n in counts.values()):
        raise WireError("malformed", "metric_counts must give each metric of metric_sums a count of 1 to count")
    if not all(math.isfinite(v) for v in sums.values()):
        raise WireError("malformed", "metric_sums must be finite")
    return EpisodeStats(count, *floats, {k: float(v) for k, v in sums.items()}, dict(counts))


def _finite(m: dict, field: str) -> float:
    value = m.get(field)
    if type(value) not in (int, float) or not math.isfinite(value):
        raise WireError("malformed", f"field {field!r} must be a finite number, got {value!r}")
    return float(value)


def plain_numbers(values: dict) -> dict[str, float | int | bool]:
    """Python numbers for msgpack (environments report numpy scalars); anything else is left out."""
    out = {}
    for key, value in values.items():
        if isinstance(value, (bool, np.bool_)):
            out[str(key)] = bool(value)
        elif isinstance(value, (int, np.integer)):
            out[str(key)] = int(value)
        elif isinstance(value, (float, np.floating)):
            out[str(key)] = float(value)
    return out
