"""A lossy UDP link for tests: ``python -m tests.udp_drop_relay --listen HOST:PORT --target
HOST:PORT --p-drop P [--delay-ms D] [--seed S] [--pass-first N]``.

It forwards UDP datagrams between whoever sends to ``--listen`` and ``--target`` (one upstream
socket per sender, so replies find their way back), in both directions, and drops each datagram
with probability P drawn from a seeded ``random.Random`` (one draw per datagram, in arrival
order), after holding it ``--delay-ms``. It prints one JSON line ``{"link_up": "HOST:PORT"}`` when a
flow has carried a datagram past its handshake in each direction: the Zenoh link over it is open
and in use, so a test can hold its traffic back until then. A test fixture, not a product feature: ``tc netem``
would do this in the kernel, and is not installed here. On SIGTERM or SIGINT it prints one JSON
line of counts per direction (received, dropped, forwarded) and exits 0.

What it drops, and why only that. Zenoh opens a link with a handshake carried on the link
itself (InitSyn, InitAck, OpenSyn, OpenAck: two datagrams each way over UDP). A dropped
handshake datagram makes the whole open fail and be retried seconds later, so a lossy link
would measure Zenoh's connect retry, not message loss. The relay therefore passes the first
``--pass-first`` datagrams of each direction of each flow (default 2, the handshake) and drops
from then on. After that the link carries best-effort data and its keep-alives only: the
deployment opens a second, TCP, link between the same two nodes (``transport/unicast/max_links``
2, ``?rel=1`` / ``?rel=0`` on the endpoints) and Zenoh sends reliable traffic (declarations,
liveliness, session control) on the reliable link and best-effort publications (``deploy/msg``)
on the best-effort one. So the drops hit exactly the message data path, as a real lossy radio
link carrying only best-effort traffic would, while the session itself stays up.
"""

from __future__ import annotations

import argparse
import heapq
import json
import random
import selectors
import signal
import socket
import time
from dataclasses import dataclass, field

MAX_DATAGRAM = 65535


@dataclass
class Direction:
    received: int = 0
    dropped: int = 0
    forwarded: int = 0


@dataclass
class Flow:
    """One sender on the listening side, and the socket that speaks for it to the target."""

    client: tuple[str, int]
    upstream: socket.socket
    passed: dict = field(default_factory=lambda: {"out": 0, "back": 0})
    past_handshake: dict = field(default_factory=lambda: {"out": 0, "back": 0})
    announced: bool = False


class Relay:
    def __init__(self, listen: tuple[str, int], target: tuple[str, int], p_drop: float, delay_s: float,
                 seed: int, pass_first: int):
        if not 0.0 <= p_drop <= 1.0 or delay_s < 0 or pass_first < 0:
            raise ValueError("need 0 <= p_drop <= 1, delay >= 0, pass_first >= 0")
        self.target, self.p_drop, self.delay_s, self.pass_first = target, p_drop, delay_s, pass_first
        self.rng = random.Random(seed)
        self.counts = {"out": Direction(), "back": Direction()}  # out: listen side -> target
        self.selector = selectors.DefaultSelector()
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(listen)
        self.front.setblocking(False)
        self.selector.register(self.front, selectors.EVENT_READ, None)
        self.flows: dict[tuple[str, int], Flow] = {}
        self.due: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []  # held datagrams
        self._order = 0
        self.stopping = False

    def serve(self) -> None:
        while not self.stopping:
            timeout = max(self.due[0][0] - time.monotonic(), 0.0) if self.due else 0.2
            for key, _ in self.selector.select(timeout):
                self._read(key)
            self._send_due()

    def _read(self, key) -> None:
        sock, flow = key.fileobj, key.data
        try:
            data, sender = sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, ConnectionRefusedError):  # the target's ICMP for an earlier datagram
            return
        if flow is None:  # from a client, to the target
            flow = self.flows.get(sender) or self._new_flow(sender)
            self._relay("out", flow, flow.upstream, data, self.target)
        else:  # from the target, back to its client
            self._relay("back", flow, self.front, data, flow.client)

    def _new_flow(self, client: tuple[str, int]) -> Flow:
        upstream = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        upstream.bind((self.front.getsockname()[0], 0))
        upstream.setblocking(False)
        flow = self.flows[client] = Flow(client, upstream)
        self.selector.register(upstream, selectors.EVENT_READ, flow)
        return flow

    def _relay(self, direction: str, flow: Flow, sock: socket.socket, data: bytes, to: tuple[str, int]) -> None:
        counts = self.counts[direction]
        counts.received += 1
        if flow.passed[direction] < self.pass_first:
            flow.passed[direction] += 1
        else:
            self._note_link_use(flow, direction)
            if self.rng.random() < self.p_drop:
                counts.dropped += 1
                return
        self._order += 1
        heapq.heappush(self.due, (time.monotonic() + self.delay_s, self._order, sock, data, to))

    def _note_link_use(self, flow: Flow, direction: str) -> None:
        """Announce a flow once it carries more than its handshake both ways (dropped or not)."""
        flow.past_handshake[direction] += 1
        if not flow.announced and min(flow.past_handshake.values()) > 0:
            flow.announced = True
            print(json.dumps({"link_up": f"{flow.client[0]}:{flow.client[1]}"}), flush=True)

    def _send_due(self) -> None:
        now = time.monotonic()
        while self.due and self.due[0][0] <= now:
            _, _, sock, data, to = heapq.heappop(self.due)
            try:
                sock.sendto(data, to)
            except OSError:
                continue  # a full buffer or an unreachable peer is one more lost datagram, as on a link
            self.counts["back" if sock is self.front else "out"].forwarded += 1

    def summary(self) -> dict:
        return {"p_drop": self.p_drop, "delay_s": self.delay_s, "pass_first": self.pass_first, "flows": len(self.flows),
                **{d: vars(c) for d, c in self.counts.items()}}


def address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--listen", type=address, required=True, metavar="HOST:PORT")
    parser.add_argument("--target", type=address, required=True, metavar="HOST:PORT")
    parser.add_argument("--p-drop", type=float, required=True)
    parser.add_argument("--delay-ms", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pass-first", type=int, default=2, help="datagrams passed per flow and direction first")
    args = parser.parse_args()
    relay = Relay(args.listen, args.target, args.p_drop, args.delay_ms / 1000, args.seed, args.pass_first)

    def stop(*_):
        relay.stopping = True

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, stop)
    print(json.dumps({"relaying": f"{args.listen[0]}:{args.listen[1]} -> {args.target[0]}:{args.target[1]}"}),
          flush=True)
    relay.serve()
    print(json.dumps(relay.summary()), flush=True)


if __name__ == "__main__":
    main()
