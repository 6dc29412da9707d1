"""What the server's update thread takes from its request queue next: one request, or up to
``coalesce`` updates that are already waiting there, so several pushes become one Adam step
(docs/SCALING.md, "Fewer requests").

Arrival order is kept: a batch holds only updates that arrived one after another, and the first
request of another kind ends it and is the next thing taken. So a ``ps/params`` or ``ps/status``
answer never sees a push that arrived after it, as with one request at a time. Nothing waits for a
batch to fill: a batch is what had queued while the previous one was answered.
"""

from __future__ import annotations

import queue

_NOTHING = object()  # no request held back (None is the shutdown sentinel, which can be held)


class RequestBatches:
    def __init__(self, requests: queue.Queue, coalesce: int):
        self.requests, self.coalesce = requests, coalesce
        self._held = _NOTHING

    def next(self) -> tuple[str, list] | None:
        """(kind, [query, ...]) in arrival order; several queries only for ``update``, at most
        ``coalesce``; None at shutdown (the queue's None), after every request before it."""
        item = self._take()
        if item is None:
            return None
        kind, query = item
        batch = [query]
        while kind == "update" and len(batch) < self.coalesce:
            try:
                following = self.requests.get_nowait()
            except queue.Empty:
                break
            if following is None or following[0] != "update":
                self._held = following
                break
            batch.append(following[1])
        return kind, batch

    def _take(self):
        item, self._held = self._held, _NOTHING
        return self.requests.get() if item is _NOTHING else item
