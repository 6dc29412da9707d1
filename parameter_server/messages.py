"""The server's side of the wire: requests it reads and replies it writes (docs/PROTOCOL.md).

Every payload is an ``a3c2.wire`` message (msgpack map with ``schema``, ``kind`` and ``run``).
A request that does not decode, or decodes to something the server cannot use, raises
``WireError`` with a stable code; the caller counts it and answers with ``error_reply``.

Parameter replies are the largest payloads and every push makes a new version, so the
parameters of a version are packed once (``ParamBytes``) and spliced as raw msgpack into each
reply of that version (``pack_with_blobs``) instead of being packed again per reply.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np

from a3c2 import wire
from a3c2.keys import validate_name
from a3c2.service import GradientPush, WorkerReport
from a3c2.wire import GroupLayout, WireError

PUSH = "push"
PUSH_REPLY = "push_reply"
PARAMS = "params"
STATUS = "status"
STATS = "stats"
STOP = "stop"
ERROR = "error"

MAX_INCARNATION_CHARS = 64
MAX_STATS_BYTES = 1 << 20
MAX_EPISODES_PER_REPORT = 100_000


# ---------------------------------------------------------------------------------------------
# ps/update requests


def request_limit_bytes(expected: dict) -> int:
    """The size limit of a push: twice its float32 tensors, plus room for the header and names."""
    floats = sum(math.prod(shape) for tensors in expected.values() for shape, _ in tensors.values())
    return 2 * 4 * floats + (64 << 10)


def group_layouts(expected: dict) -> dict[str, GroupLayout]:
    """How each group's tensors sit in the one float32 buffer a worker pushes for it."""
    return {g: GroupLayout.from_shapes({n: shape for n, (shape, _) in t.items()}) for g, t in expected.items()}


def decode_push(data: bytes, run: str, max_bytes: int, layouts: dict[str, GroupLayout]) -> tuple[str, GradientPush, bool]:
    """(worker id, push, whether the reply should carry the parameters) of a ps/update payload.
    The push's ``worker`` is the dedup key ``<id>/<incarnation>``: push ids restart at 1 when a
    worker process restarts, and must not be taken for retries of the old process's pushes."""
    message = wire.decode_message(data, PUSH, run, max_bytes)
    worker = _name(message, "worker")
    incarnation = _typed(message, "incarnation", str)
    if not 0 < len(incarnation) <= MAX_INCARNATION_CHARS:
        raise WireError("malformed", f"incarnation must be 1 to {MAX_INCARNATION_CHARS} characters")
    push_id = _int(message, "push_id", minimum=1)
    base_version = _int(message, "base_version")
    want_params = _typed(message, "want_params", bool)
    grads = _gradients(message, layouts)
    # The core's reply carries no parameters: ParamBytes packs them once per version.
    return worker, GradientPush(f"{worker}/{incarnation}", push_id, base_version, grads, want_params=False), want_params


def _gradients(message: dict, layouts: dict[str, GroupLayout]) -> dict:
    if ("flat_grads" in message) == ("grads" in message):
        raise WireError("malformed", "a push carries exactly one of flat_grads and grads")
    # Decoded arrays are read-only views of the payload; torch wants gradients it may write, so
    # each buffer is copied once here (the in-process path hands the core fresh arrays too).
    if "grads" in message:
        groups = wire.decode_tensor_groups(message["grads"])
        return {g: {n: a.copy() for n, a in t.items()} for g, t in groups.items()}
    flats = message["flat_grads"]
    if not isinstance(flats, dict):
        raise WireError("malformed", "flat_grads must be a map of group -> array")
    return wire.unflatten_groups({g: wire.decode_array(a).copy() for g, a in flats.items()}, layouts)


def _typed(message: dict, field: str, kind: type) -> Any:
    value = message.get(field)
    # bool is an int subclass: a push_id of True is malformed, not 1.
    if value is None or type(value) is not kind:
        raise WireError("malformed", f"field {field!r} must be a {kind.__name__}")
    return value


def _int(message: dict, field: str, minimum: int | None = None) -> int:
    value = _typed(message, field, int)
    if minimum is not None and value < minimum:
        raise WireError("malformed", f"field {field!r} must be >= {minimum}, got {value}")
    return value


def _name(message: dict, field: str) -> str:
    try:
        return validate_name(_typed(message, field, str), field)
    except ValueError as error:
        raise WireError("malformed", str(error)) from None


# ---------------------------------------------------------------------------------------------
# Replies


def pack_with_blobs(fields: dict[str, Any], blobs: dict[str, bytes]) -> bytes:
    """One msgpack map of ``fields`` plus entries whose values are already-packed msgpack."""
    packer = msgpack.Packer(use_bin_type=True)
    parts = [packer.pack_map_header(len(fields) + len(blobs))]
    for key, value in fields.items():
        parts += [packer.pack(key), packer.pack(value)]
    for key, blob in blobs.items():
        parts += [packer.pack(key), blob]
    return b"".join(parts)


def header(kind: str, run: str) -> dict[str, Any]:
    return {"schema": wire.SCHEMA_VERSION, "kind": kind, "run": run}


class ParamBytes:
    """The newest parameters as packed msgpack, made once per version and shared by every reply."""

    def __init__(self, core):
        self.core = core
        self.version = -1
        self.blob = b""

    def current(self) -> tuple[int, bytes]:
        snapshot = self.core.snapshot()
        if snapshot.version != self.version:
            self.blob = msgpack.packb(wire.encode_tensor_groups(snapshot.params), use_bin_type=True)
            self.version = snapshot.version
        return self.version, self.blob


def push_reply(run: str, version: int, staleness: int, params: bytes | None) -> bytes:
    fields = {**header(PUSH_REPLY, run), "accepted": True, "version": version, "staleness": staleness, "stop": False}
    return pack_with_blobs(fields, {"params": params} if params is not None else {})


def params_reply(run: str, version: int, params: bytes, config: dict, stop: bool) -> bytes:
    fields = {**header(PARAMS, run), "version": version, "config": config, "stop": stop}
    return pack_with_blobs(fields, {"params": params})


def error_reply(run: str, code: str, detail: str, version: int) -> bytes:
    return wire.encode_message(ERROR, run, {"code": code, "detail": detail, "version": version})


def status_reply(run: str, status: dict) -> bytes:
    return wire.encode_message(STATUS, run, status)


def stop_message(run: str, reason: str) -> bytes:
    return wire.encode_message(STOP, run, {"reason": reason})


# ---------------------------------------------------------------------------------------------
# stats/<worker>


def decode_stats(data: bytes, run: str, key_worker: str) -> WorkerReport:
    """A worker's report; its ``worker`` field must be the id in the key it was published on."""
    message = wire.decode_message(data, STATS, run, MAX_STATS_BYTES)
    worker = _name(message, "worker")
    if worker != key_worker:
        raise WireError("malformed", f"stats of {worker!r} published under stats/{key_worker}")
    episodes = message.get("episodes")
    if not isinstance(episodes, list) or len(episodes) > MAX_EPISODES_PER_REPORT:
        raise WireError("malformed", "episodes must be a list of maps")
    return WorkerReport(
        worker,
        _int(message, "env_steps", minimum=0),
        _int(message, "agent_steps", minimum=0),
        [_numbers(e, "episode") for e in episodes],
        _numbers(message.get("losses"), "losses"),
        _int(message, "messages_attempted", minimum=0),
        _int(message, "messages_lost", minimum=0),
    )


def _numbers(value: Any, what: str) -> dict[str, float | int | bool]:
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, (int, float, bool)) for k, v in value.items()
    ):
        raise WireError("malformed", f"{what} must be a map of name -> number")
    return value


def finite_or_none(value: float) -> float | None:
    """Status numbers travel as msgpack floats; NaN before the first episode becomes nil."""
    return value if isinstance(value, (int, float)) and np.isfinite(value) else None
