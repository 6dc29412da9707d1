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

import zenoh

from a3c2.keys import RunKeys
from a3c2.protocol import training as protocol
from a3c2.protocol.training import Shapes
from a3c2.service import GradientPush, PushReply, Snapshot, WorkerReport
from a3c2.transport import TransportError, query
from a3c2.wire import WireError

PUSH_TIMEOUT_S = 30.0  # generous: on 2 busy cores a reply can wait behind other workers' pushes
FETCH_TIMEOUT_S = 30.0
BACKOFF_FIRST_S = 0.1
BACKOFF_MAX_S = 2.0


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
        self._shapes: Shapes | None = None
        self._stats = session.declare_publisher(self.keys.stats(worker_id), congestion_control=zenoh.CongestionControl.DROP)

    # --- ParameterService --------------------------------------------------------------------
    def config(self) -> dict:
        if self._config is None:
            self.fetch()
        return self._config

    def expect(self, shapes: Shapes) -> None:
        """From now on, parameters in a reply must have exactly the team's shapes."""
        self._shapes = shapes

    def fetch(self) -> Snapshot:
        while True:
            self._raise_if_stopped()
            result = self._query(self.keys.ps_params, None, FETCH_TIMEOUT_S)
            if result is None:
                continue
            ok, payload = result
            try:
                if not ok:
                    refusal = protocol.decode_refusal(payload, self.keys.run)
                    self.server.wait(f"ps/params refused: {refusal.code}: {refusal.detail}")
                    continue
                reply = protocol.decode_params_reply(payload, self.keys.run, self._shapes)
            except WireError as error:
                self.server.wait(f"unreadable reply on ps/params: {error}")
                continue
            self.server.answered()
            if reply.stop:
                self.stop.set()
                raise StopRequested("the run is over")
            self._config, self.version = reply.config, reply.version
            return Snapshot(reply.version, reply.params)

    def push(self, push: GradientPush) -> PushReply:
        payload = protocol.encode_push(self.keys.run, self.incarnation, push)  # the same bytes on every retry
        while True:
            if self.stop.is_set():
                return PushReply(False, self.version, stop=True)
            result = self._query(self.keys.ps_update, payload, PUSH_TIMEOUT_S)
            if result is None:
                continue
            ok, data = result
            try:
                refusal = None if ok else protocol.decode_refusal(data, self.keys.run)
                reply = protocol.decode_push_reply(data, self.keys.run, self._shapes) if ok else None
            except WireError as error:
                # Retried with the same push id: the server's dedup makes that safe.
                self.server.wait(f"unreadable reply on ps/update: {error}")
                continue
            self.server.answered()
            if refusal is not None:
                return self._refused(refusal)
            self.version = reply.version
            return PushReply(True, reply.version, reply.params, stop=reply.stop)

    def report(self, report: WorkerReport) -> None:
        self._stats.put(protocol.encode_stats(self.keys.run, report))

    # --- waiting and refusals ----------------------------------------------------------------
    def _query(self, key: str, payload: bytes | None, timeout: float) -> tuple[bool, bytes] | None:
        """The first reply, or None after waiting a backoff step because nobody answered. A reply
        counts as the server's answer (``ServerWait.answered``) only once it has decoded."""
        try:
            result = query(self.session, key, payload, timeout)
        except TransportError as error:
            self.server.wait(str(error))
            return None
        if result.timed_out:
            self.server.wait(f"no answer on {key}")
            return None
        return result.ok, result.payload

    def _refused(self, refusal: protocol.Refusal) -> PushReply:
        code, detail = refusal.code, refusal.detail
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
