"""``a3c2 relay`` as a process: a Zenoh shell around ``RelayCore`` (docs/SCALING.md, "Relays").

Its workers push to ``relay/<id>/update`` and fetch from ``relay/<id>/params``; it answers the
fetches from the newest parameters it has, and forwards what it took as one push on the server's
``ps/update``, one forward at a time: the pushes that arrive while a forward is under way are the
next one. Like the server it does no work in a Zenoh callback: callbacks enqueue, one thread
answers. It stops on the run's ``ctl/stop`` (or a ``stopping`` refusal), or on SIGTERM / SIGINT.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from typing import Callable

import zenoh

from a3c2.wire.asking import ServerWait, ask
from a3c2.wire.codec import WireError
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol import training as protocol
from a3c2.wire.protocol.control import is_stop
from a3c2.wire.service import GradientPush, PushReply
from parameter_server.relay_core import RelayCore
from parameter_server.request_batches import RequestBatches

UPSTREAM_TIMEOUT_S = 30.0  # as a worker's push: the server may be busy with other relays
STOPPED_ANSWER_S = 3.0  # after the stop, how long the relay still tells its workers so


class RelayProcess:
    def __init__(self, session: zenoh.Session, run: str, relay_id: str, max_batch: int,
                 say: Callable[[str], None] | None = None):
        self.session, self.keys, self.relay_id, self.max_batch = session, RunKeys(run), relay_id, max_batch
        self.say = say or (lambda text: print(f"relay {relay_id}: {text}", file=sys.stderr, flush=True))
        self.requests: queue.Queue = queue.Queue()
        self.stop = threading.Event()  # told to stop: the run is over, or a signal
        self.server = ServerWait(self.say, self.stop)  # backoff and one line per outage, as a worker's
        self.stopping = False  # the server said the run is over: every push is answered so
        self.core: RelayCore | None = None
        self.layouts, self.limit_bytes = {}, 0  # the team's, once the server has answered

    # --- lifecycle --------------------------------------------------------------------------
    def serve(self, ready: Callable[[], None] | None = None) -> str:
        """Fetch the run's parameters, then relay until stopped; returns why it stopped."""
        stop_sub = self.session.declare_subscriber(self.keys.ctl_stop, self._on_stop)
        try:
            reply = self._fetch()
            if reply is None:
                return "stopped before the server answered"
            self.core = RelayCore(self.relay_id, reply.config, reply.snapshot,
                                  int(reply.config["train"]["max_staleness"]))
            self.layouts = protocol.group_layouts(self.core.expected)
            self.limit_bytes = protocol.request_limit_bytes(self.core.expected)
            self.stopping = reply.stop
            return self._relay(ready)
        finally:
            stop_sub.undeclare()

    def _relay(self, ready) -> str:
        k, s = self.keys, self.session
        declared = [
            s.declare_queryable(k.relay_update(self.relay_id), lambda q: self.requests.put(("update", q))),
            s.declare_queryable(k.relay_params(self.relay_id), lambda q: self.requests.put(("params", q))),
            s.liveliness().declare_token(k.alive_relay(self.relay_id)),
        ]
        answering = threading.Thread(target=self._answer_requests, name="relay-answer", daemon=True)
        answering.start()
        if ready is not None:
            ready()
        try:
            while not self.stop.wait(0.1):
                pass
            # A stopped run's workers still ask for a moment; they get "stopping", then silence.
            self.stopping = True
            time.sleep(STOPPED_ANSWER_S)
        except KeyboardInterrupt:
            pass
        finally:
            self.requests.put(None)
            answering.join(timeout=UPSTREAM_TIMEOUT_S)
            for entity in declared:
                entity.undeclare()
        return "the run is over" if self.stopping else "told to stop"

    def _on_stop(self, sample: zenoh.Sample) -> None:
        if is_stop(sample.payload.to_bytes(), self.keys.run):
            self.stop.set()

    # --- the answering thread ---------------------------------------------------------------
    def _answer_requests(self) -> None:
        batches = RequestBatches(self.requests, self.max_batch)
        while (batch := batches.next()) is not None:
            kind, queries = batch
            with contextlib.ExitStack() as finals:
                for q in queries:
                    finals.enter_context(q)
                try:
                    self._answer_pushes(queries) if kind == "update" else self._answer_params(queries[0])
                except Exception as error:  # a bug must not stop the relay: its workers get a code
                    self.say(f"internal error answering {kind}: {type(error).__name__}: {error}")
                    for q in queries:
                        with contextlib.suppress(zenoh.ZError):
                            q.reply_err(protocol.error_reply(self.keys.run, "internal", str(error),
                                                             self.core.snapshot.version))

    def _answer_params(self, q: zenoh.Query) -> None:
        core = self.core
        q.reply(q.key_expr, protocol.params_reply(self.keys.run, core.snapshot, core.config, self.stopping))

    def _answer_pushes(self, queries: list[zenoh.Query]) -> None:
        """Take what decodes and passes the checks, forward it as one push, answer each query."""
        taken: list[tuple[zenoh.Query, GradientPush]] = []
        for q in queries:
            data = q.payload.to_bytes() if q.payload is not None else b""
            try:
                push = protocol.decode_push(data, self.keys.run, self.limit_bytes, self.layouts)
            except WireError as error:
                self._refuse(q, error.code, error.message)
                continue
            if self.stopping:
                self._refuse(q, "stopping", "the run is over")
                continue
            if push.base_version > self.core.snapshot.version:
                self._catch_up()  # the worker has newer parameters, from the server itself
            refusal = self.core.admit(push)
            if refusal is not None:
                self._refuse(q, refusal.code, refusal.message)
                continue
            taken.append((q, push))
        if not taken:
            return
        pushes = [push for _, push in taken]
        forwarded = self.core.forward(pushes)
        answer = self._send(forwarded)
        if answer is None:  # stopped while the server was away: the workers will retry elsewhere
            for q, _ in taken:
                self._refuse(q, "stopping", "the relay stopped before the server answered")
            return
        for (q, _), reply in zip(taken, self.core.answers(forwarded, pushes, answer)):
            if reply.accepted:
                q.reply(q.key_expr, protocol.push_reply(self.keys.run, reply))
            else:
                self._refuse(q, reply.error, reply.detail)
        self._after_refusal(answer)

    def _refuse(self, q: zenoh.Query, code: str, detail: str) -> None:
        q.reply_err(protocol.error_reply(self.keys.run, code, detail, self.core.snapshot.version))

    def _after_refusal(self, answer) -> None:
        """A stale or unknown version means the relay's parameters are behind: fetch the newest."""
        if not isinstance(answer, protocol.Refusal):
            return
        if answer.code == "stopping":
            self.stopping = True
            self.stop.set()
        elif answer.code in ("stale", "bad_version"):
            self._catch_up(restarted=answer.code == "bad_version")

    def _catch_up(self, restarted: bool = False) -> None:
        """The server's newest parameters: this relay's are behind (its workers asked the server
        itself while it was away, or its forward was stale), or ahead of a server that resumed
        from an older checkpoint (``restarted``)."""
        fetched = self._fetch()
        if fetched is not None:
            self.core.follow(fetched.snapshot, restarted)

    # --- the server, upstream ---------------------------------------------------------------
    def _send(self, forwarded: GradientPush) -> PushReply | protocol.Refusal | None:
        """The server's answer to ``forwarded``, sending the same bytes again while it does not
        answer (its numbering makes a repeat safe); None once stopped."""
        payload = protocol.encode_push(self.keys.run, forwarded)
        return self._ask(self.keys.ps_update, payload,
                         lambda data: protocol.decode_push_reply(data, self.keys.run, self.core.expected))

    def _fetch(self) -> protocol.ParamsReply | None:
        expected = self.core.expected if self.core is not None else None
        while True:
            reply = self._ask(self.keys.ps_params, None,
                              lambda data: protocol.decode_params_reply(data, self.keys.run, expected))
            if not isinstance(reply, protocol.Refusal):
                return reply
            self.server.wait(f"ps/params refused: {reply.code}: {reply.detail}")

    def _ask(self, key: str, payload: bytes | None, decode):
        """The worker's loop (``a3c2.wire.asking.ask``) on the server's one key; None once stopped."""
        answer = ask(self.session, self.keys.run, [key], payload, UPSTREAM_TIMEOUT_S, key, decode, self.stop,
                     self.server)
        if answer is not None:
            self.server.answered()
        return answer
