"""Asking the parameter server (or a relay in front of it) until it answers: the backoff, the one
line per outage, and the query loop that the worker and the relay share (docs/PROTOCOL.md,
"Retries and dedup")."""

from __future__ import annotations

import threading
import time
from typing import Callable

from a3c2.wire.codec import WireError
from a3c2.wire.protocol import training as protocol
from a3c2.wire.transport import TransportError, query

BACKOFF_FIRST_S = 0.1
BACKOFF_MAX_S = 2.0


class ServerWait:
    """Backoff while the server does not answer; one line on stderr per outage, one when back.
    Before ``quiet_until`` (a time.monotonic() value) an outage is not announced: ``a3c2 train``
    starts its workers beside its server, which takes a few seconds to serve."""

    def __init__(self, say: Callable[[str], None], stop: threading.Event, quiet_until: float = 0.0):
        self.say, self.stop, self.quiet_until = say, stop, quiet_until
        self.since: float | None = None
        self.announced = False
        self.delay = BACKOFF_FIRST_S

    def wait(self, why: str) -> None:
        now = time.monotonic()
        if self.since is None:
            self.since = now
        if not self.announced and now >= self.quiet_until:
            self.announced = True
            self.say(f"waiting for the parameter server ({why}); retrying")
        self.stop.wait(self.delay)
        self.delay = min(self.delay * 2, BACKOFF_MAX_S)

    def answered(self) -> None:
        if self.announced:
            self.say(f"reached the parameter server after {time.monotonic() - self.since:.1f} s of waiting")
        self.since, self.announced, self.delay = None, False, BACKOFF_FIRST_S


def ask(session, run: str, keys: list[str], payload: bytes | None, timeout: float, name: str,
        decode_reply: Callable[[bytes], object], stop: threading.Event, server: ServerWait):
    """The first reply that decodes (``decode_reply``'s, or a ``Refusal``); None once ``stop`` is set.
    Each round asks ``keys`` in order (a relay's, then the server's) until one answers; while
    none does, or no reply decodes, it waits a backoff step and sends the same bytes again (for
    a push the server's dedup makes that safe). A reply counts as the server's answer
    (``ServerWait.answered``) only once it has decoded: the caller says so."""
    while not stop.is_set():
        why = ""
        for key in keys:
            try:
                result = query(session, key, payload, timeout)
            except TransportError as error:
                why = str(error)
                continue
            if result.timed_out:
                why = f"no answer on {key}"
                continue
            try:
                if not result.ok:
                    return protocol.decode_refusal(result.payload, run)
                return decode_reply(result.payload)
            except WireError as error:
                why = f"unreadable reply on {name}: {error}"
        server.wait(why)
    return None
