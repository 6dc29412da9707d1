"""A relay's bookkeeping, no networking: which of its workers' pushes it takes, the one push it
forwards for them, and each worker's answer read from the server's (docs/SCALING.md, "Relays").

A relay stands between the workers of one host and the parameter server. What it takes it checks
as the server would (numbering per sender, the version it was computed on, shapes, finite
values), so a bad push is refused at the edge, alone. What it forwards is the sum of the pushes
it took while its previous forward was under way: one query, one Adam step and one reply at the
server for all of them, the workers' senders and push ids carried along as ``members`` so the
server numbers each as if it had come directly. The sum is what ``--coalesce`` does at the server;
a relay does it where the workers are, so the server's cost per worker gradient falls with the
number of workers behind each relay.
"""

from __future__ import annotations

import secrets
from collections import Counter

from a3c2.algo.gradients import summed_gradients
from a3c2.wire.codec import WireError, check_tensors
from a3c2.wire.protocol.training import Refusal
from a3c2.wire.service import Arrays, GradientPush, Member, PushReply, Shapes, Snapshot
from parameter_server.core import check_groups_of_arrays


def shapes_of(params: Arrays) -> Shapes:
    """The shapes and dtypes of a snapshot's tensors: what every push must match."""
    return {g: {n: (tuple(a.shape), str(a.dtype)) for n, a in t.items()} for g, t in params.items()}


class RelayCore:
    def __init__(self, relay_id: str, config: dict, snapshot: Snapshot, max_staleness: int):
        self.relay_id, self.config, self.snapshot = relay_id, config, snapshot
        self.expected = shapes_of(snapshot.params)
        self.max_staleness = max_staleness
        self.incarnation = secrets.token_hex(8)  # a restarted relay numbers its forwards afresh
        self.push_id = 0
        self.last_push: dict[str, int] = {}
        self.refused: Counter[str] = Counter()
        self.forwards_applied = 0
        self.gradients_applied = 0

    def admit(self, push: GradientPush) -> WireError | None:
        """None if the push is taken (its number entered), else its refusal (counted)."""
        try:
            self._check(push)
        except WireError as error:
            self.refused[error.code] += 1
            return error
        self.last_push[push.sender] = push.push_id
        return None

    def _check(self, push: GradientPush) -> None:
        if push.members:
            raise WireError("malformed", "a relay takes workers' pushes, not another relay's")
        if push.push_id <= self.last_push.get(push.sender, 0):
            raise WireError("duplicate", f"push {push.push_id} of {push.sender} was already taken")
        version = self.snapshot.version
        if not 0 <= push.base_version <= version:
            raise WireError("bad_version", f"base version {push.base_version} is not one this relay handed out")
        if version - push.base_version > self.max_staleness:
            raise WireError("stale", f"computed on version {push.base_version}, {version - push.base_version} behind")
        check_groups_of_arrays(push.grads)
        check_tensors(push.grads, self.expected)

    def forward(self, pushes: list[GradientPush]) -> GradientPush:
        """The one push that carries ``pushes`` (taken, at least one) to the server."""
        self.push_id += 1
        members = tuple(Member(p.worker, p.incarnation, p.push_id, p.base_version) for p in pushes)
        return GradientPush(self.relay_id, self.incarnation, self.push_id, min(m.base_version for m in members),
                            summed_gradients([p.grads for p in pushes]), want_params=True, members=members)

    def answers(self, forwarded: GradientPush, pushes: list[GradientPush],
                reply: PushReply | Refusal) -> list[PushReply]:
        """Each worker's answer, in order, from the server's answer to ``forwarded``. Accepted: the
        server's new version, each push's own staleness (the version it was applied to minus its
        base) and, where asked, the new parameters. Refused: the server's code for every push."""
        if isinstance(reply, Refusal):
            return [PushReply(False, reply.version, error=reply.code, detail=reply.detail) for _ in pushes]
        if reply.snapshot is not None and reply.snapshot.version >= self.snapshot.version:
            self.snapshot = reply.snapshot
        self.forwards_applied += 1
        self.gradients_applied += len(pushes)
        applied_to = forwarded.base_version + reply.staleness  # the server's version before this step
        return [PushReply(True, reply.version, applied_to - p.base_version,
                          self.snapshot if p.want_params else None) for p in pushes]

    def follow(self, snapshot: Snapshot, restarted: bool = False) -> None:
        """Parameters fetched from the server: taken if newer, or whatever their version once the
        server refused a version as unknown (``restarted``: it resumed from an older checkpoint,
        and its versions went back)."""
        if restarted or snapshot.version >= self.snapshot.version:
            self.snapshot = snapshot
