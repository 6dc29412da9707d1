"""``ParameterService`` over Zenoh: ``connect`` and ``push`` as queries on ``ps/params`` and
``ps/update``, ``report`` as a publication on ``stats/<id>``; waiting, retries and refusals are
docs/PROTOCOL.md's "Behaviour"."""

from __future__ import annotations

import threading
from collections import Counter
from typing import Callable

import zenoh

from a3c2.wire.asking import ServerWait, ask
from a3c2.wire.codec import check_tensors
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol import training as protocol
from a3c2.wire.service import Connection, GradientPush, PushReply, Shapes, WorkerReport

PUSH_TIMEOUT_S = 30.0  # generous: on 2 busy cores a reply can wait behind other workers' pushes
FETCH_TIMEOUT_S = 30.0


class StopRequested(Exception):
    """The run is over (ctl/stop, or the server said so): the worker exits 0."""


class ZenohParameterService:
    """With ``relay`` the worker pushes to and fetches from that relay (``a3c2 relay``), and asks
    the server itself whenever nobody answers there: a killed relay costs its workers the pushes
    it held, not the run (the server's numbering refuses any of them it already applied)."""

    def __init__(self, session: zenoh.Session, run: str, worker_id: str, stop: threading.Event,
                 say: Callable[[str], None], quiet_until: float = 0.0, relay: str | None = None):
        self.session, self.keys, self.worker_id, self.stop = session, RunKeys(run), worker_id, stop
        via = [] if relay is None else [(self.keys.relay_update(relay), self.keys.relay_params(relay))]
        self.update_keys = [key for key, _ in via] + [self.keys.ps_update]
        self.params_keys = [key for _, key in via] + [self.keys.ps_params]
        self.version = 0
        self.refused: Counter[str] = Counter()
        self.say = say
        self.server = ServerWait(say, stop, quiet_until)
        self._shapes: Shapes | None = None  # the team's, from connect on: every reply's parameters must match
        self._stats = session.declare_publisher(self.keys.stats(worker_id),
                                                congestion_control=zenoh.CongestionControl.DROP)

    # --- ParameterService --------------------------------------------------------------------
    def connect(self, team_shapes: Callable[[dict], Shapes]) -> Connection:
        """One ps/params answer gives the config and the parameters. The team is built for the
        first reply that decodes (``team_shapes``, once); a reply whose parameters do not fit that
        team is unreadable like any other, and the worker waits for one that does."""
        self._shapes = None

        def decode(data: bytes) -> protocol.ParamsReply:
            reply = protocol.decode_params_reply(data, self.keys.run)
            if reply.stop:  # the run is over: _fetch stops the worker, nothing is to be built
                return reply
            if self._shapes is None:
                self._shapes = team_shapes(reply.config)
            check_tensors(reply.snapshot.params, self._shapes)
            return reply

        reply = self._fetch(decode)
        return Connection(reply.config, reply.snapshot)

    def push(self, push: GradientPush) -> PushReply:
        if self._shapes is None:  # a reply's parameters could not be checked against the team
            raise RuntimeError("push before connect")
        payload = protocol.encode_push(self.keys.run, push)  # the same bytes on every retry
        reply = self._ask(self.update_keys, payload, PUSH_TIMEOUT_S, "ps/update",
                          lambda data: protocol.decode_push_reply(data, self.keys.run, self._shapes))
        if reply is None:
            return PushReply(False, self.version, stop=True)
        self.server.answered()
        if isinstance(reply, protocol.Refusal):
            return self._refused(reply)
        self.version = reply.version
        return reply

    def report(self, report: WorkerReport) -> None:
        self._stats.put(protocol.encode_stats(self.keys.run, report))

    def _fetch(self, decode: Callable[[bytes], protocol.ParamsReply]) -> protocol.ParamsReply:
        while True:
            reply = self._ask(self.params_keys, None, FETCH_TIMEOUT_S, "ps/params", decode)
            if isinstance(reply, protocol.Refusal):
                self.server.wait(f"ps/params refused: {reply.code}: {reply.detail}")
                continue
            if reply is None:
                raise StopRequested("the run is over")
            self.server.answered()
            if reply.stop:
                self.stop.set()
                raise StopRequested("the run is over")
            self.version = reply.snapshot.version
            return reply

    # --- waiting and refusals ----------------------------------------------------------------
    def _ask(self, keys: list[str], payload: bytes | None, timeout: float, name: str,
             decode_reply: Callable[[bytes], object]):
        return ask(self.session, self.keys.run, keys, payload, timeout, name, decode_reply, self.stop, self.server)

    def _refused(self, refusal: protocol.Refusal) -> PushReply:
        code, detail = refusal.code, refusal.detail
        if code == "stopping":
            self.stop.set()
            return PushReply(False, self.version, stop=True)
        self.refused[code] += 1
        if self.refused[code] == 1:  # once per code: a restarted server refuses many in a row
            self.say(f"push refused ({code}: {detail}); fetching the current parameters")
        snapshot = self._fetch(self._team_params).snapshot
        return PushReply(False, snapshot.version, snapshot=snapshot, error=code, detail=detail)

    def _team_params(self, data: bytes) -> protocol.ParamsReply:
        """A ps/params reply once connected: its parameters must fit the team."""
        return protocol.decode_params_reply(data, self.keys.run, self._shapes)

    def close(self) -> None:
        self._stats.undeclare()
