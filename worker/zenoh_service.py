"""``ParameterService`` over Zenoh: the worker loop's calls as queries and publications.

* ``fetch``  -> query ``ps/params``: the version, the parameters and the run's config.
* ``push``   -> query ``ps/update`` with the gradients (one float32 buffer per group) and
  ``want_params``, so one round trip is push + sync. Pushes are numbered per worker process
  (with a random incarnation, so a restarted worker's push 1 is not a retry of the old one's).
* ``report`` -> publication on ``stats/<id>`` with ``CongestionControl.DROP``: statistics
  may be lost under congestion, gradients never are.

A server that does not answer (absent, restarting, killed) is waited for with backoff; the
worker says so once on stderr and once when it is back. A push is retried with the same bytes
(same push id), so the server's dedup makes a retry safe. A refused push (``stale``,
``bad_version`` after a server restarted from an older checkpoint, ``duplicate`` when a retry
had been applied, anything else) re-fetches the parameters and the loop carries on.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import Counter
from typing import Callable

import numpy as np
import zenoh

from a3c2 import wire
from a3c2.keys import RunKeys
from a3c2.service import GradientPush, PushReply, Snapshot, WorkerReport
from a3c2.transport import TransportError, query
from a3c2.wire import WireError

PUSH_TIMEOUT_S = 30.0  # generous: on 2 busy cores a reply can wait behind other workers' pushes
FETCH_TIMEOUT_S = 30.0
BACKOFF_FIRST_S = 0.1
BACKOFF_MAX_S = 2.0
MAX_REPLY_BYTES = 1 << 30


class StopRequested(Exception):
    """The run is over (ctl/stop, or the server said so): the worker exits 0."""


class ServerWait:
    """Backoff while the server does not answer; one line on stderr per outage, one when back."""

    def __init__(self, say: Callable[[str], None], stop: threading.Event):
        self.say, self.stop = say, stop
        self.since: float | None = None
        self.delay = BACKOFF_FIRST_S

    def wait(self, why: str) -> None:
        if self.since is None:
            self.since = time.monotonic()
            self.say(f"waiting for the parameter server ({why}); retrying")
        self.stop.wait(self.delay)
        self.delay = min(self.delay * 2, BACKOFF_MAX_S)

    def answered(self) -> None:
        if self.since is not None:
            self.say(f"reached the parameter server after {time.monotonic() - self.since:.1f} s of waiting")
        self.since, self.delay = None, BACKOFF_FIRST_S


class ZenohParameterService:
    def __init__(self, session: zenoh.Session, run: str, worker_id: str, stop: threading.Event,
                 say: Callable[[str], None]):
        self.session, self.keys, self.worker_id, self.stop = session, RunKeys(run), worker_id, stop
        self.incarnation = secrets.token_hex(8)
        self.version = 0
        self.refused: Counter[str] = Counter()
        self.say = say
        self.server = ServerWait(say, stop)
        self._config: dict | None = None
        self._stats = session.declare_publisher(self.keys.stats(worker_id), congestion_control=zenoh.CongestionControl.DROP)

    # --- ParameterService --------------------------------------------------------------------
    def config(self) -> dict:
        if self._config is None:
            self.fetch()
        return self._config

    def fetch(self) -> Snapshot:
        while True:
            self._raise_if_stopped()
            result = self._query(self.keys.ps_params, None, FETCH_TIMEOUT_S)
            if result is None:
                continue
            ok, payload = result
            try:
                message = decode_reply(payload, "params" if ok else "error", self.keys.run)
            except WireError as error:
                self.server.wait(f"unreadable reply on ps/params: {error}")
                continue
            if not ok:
                self.server.wait(f"ps/params refused: {message.get('code')}: {message.get('detail')}")
                continue
            if message.get("stop"):
                self.stop.set()
                raise StopRequested("the run is over")
            self._config = message["config"]
            self.version = message["version"]
            return Snapshot(self.version, writable_params(message["params"]))

    def push(self, push: GradientPush) -> PushReply:
        payload = encode_push(self.keys.run, self.incarnation, push)  # the same bytes on every retry
        while True:
            if self.stop.is_set():
                return PushReply(False, self.version, stop=True)
            result = self._query(self.keys.ps_update, payload, PUSH_TIMEOUT_S)
            if result is None:
                continue
            ok, data = result
            try:
                message = decode_reply(data, "push_reply" if ok else "error", self.keys.run)
            except WireError as error:
                self.server.wait(f"unreadable reply on ps/update: {error}")
                continue
            if ok:
                self.version = message["version"]
                params = writable_params(message["params"]) if "params" in message else None
                return PushReply(True, self.version, params, stop=bool(message.get("stop")))
            return self._refused(str(message.get("code")), str(message.get("detail")))

    def report(self, report: WorkerReport) -> None:
        self._stats.put(encode_stats(self.keys.run, report))

    # --- waiting and refusals ----------------------------------------------------------------
    def _query(self, key: str, payload: bytes | None, timeout: float) -> tuple[bool, bytes] | None:
        """The first reply, or None after waiting a backoff step because nobody answered."""
        try:
            result = query(self.session, key, payload, timeout)
        except TransportError as error:
            self.server.wait(str(error))
            return None
        if result.timed_out:
            self.server.wait(f"no answer on {key}")
            return None
        self.server.answered()
        return result.ok, result.payload

    def _refused(self, code: str, detail: str) -> PushReply:
        if code == "stopping":
            self.stop.set()
            return PushReply(False, self.version, stop=True)
        self.refused[code] += 1
        if self.refused[code] == 1:  # once per code: a restarted server refuses many in a row
            self.say(f"push refused ({code}: {detail}); fetching the current parameters")
        snapshot = self.fetch()
        return PushReply(False, snapshot.version, snapshot.params, code, detail)

    def _raise_if_stopped(self) -> None:
        if self.stop.is_set():
            raise StopRequested("the run is over")

    def close(self) -> None:
        self._stats.undeclare()


# ---------------------------------------------------------------------------------------------
# The worker's side of the wire (docs/PROTOCOL.md)


def encode_push(run: str, incarnation: str, push: GradientPush) -> bytes:
    flats, _ = wire.flatten_groups(push.grads)
    return wire.encode_message("push", run, {
        "worker": push.worker,
        "incarnation": incarnation,
        "push_id": push.push_id,
        "base_version": push.base_version,
        "want_params": push.want_params,
        "flat_grads": {group: wire.encode_array(flat) for group, flat in flats.items()},
    })


def decode_reply(payload: bytes, kind: str, run: str) -> dict:
    message = wire.decode_message(payload, kind, run, MAX_REPLY_BYTES)
    if kind != "error" and type(message.get("version")) is not int:
        raise WireError("malformed", "a reply lacks its int version")
    return message


def writable_params(obj) -> dict[str, dict[str, np.ndarray]]:
    # Decoded arrays are read-only views of the payload; torch warns on those, so copy them.
    return {g: {n: np.array(a) for n, a in t.items()} for g, t in wire.decode_tensor_groups(obj).items()}


def encode_stats(run: str, report: WorkerReport) -> bytes:
    return wire.encode_message("stats", run, {
        "worker": report.worker,
        "env_steps": int(report.env_steps),
        "agent_steps": int(report.agent_steps),
        "episodes": [plain_numbers(e) for e in report.episodes],
        "losses": plain_numbers(report.losses),
        "messages_attempted": int(report.messages_attempted),
        "messages_lost": int(report.messages_lost),
    })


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
