"""The interface between a worker loop and the parameter server, whatever carries it.

In-process the worker calls the server core directly; over Zenoh the same calls become a query
on ``ps/update`` / ``ps/params``. Both sides see only these plain records (numpy arrays); what
each means: docs/INTERNALS.md, "a3c2/wire/service.py".
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from a3c2.algo.episode_stats import EpisodeStats
from a3c2.wire.codec import pack_tensor_groups

Arrays = dict[str, dict[str, np.ndarray]]  # {group: {tensor name: array}}
# {group: {tensor name: (shape, dtype)}}: what a team's parameters (and so its gradients) are.
Shapes = dict[str, dict[str, tuple[tuple[int, ...], str]]]


@dataclass(eq=False)
class Snapshot:
    """The parameters of one version. The server keeps one per version and hands that same
    object to every reader of the version, in process and over Zenoh alike."""

    version: int
    params: Arrays
    _packed: bytes | None = field(default=None, init=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    def packed(self) -> bytes:
        """The parameters as packed msgpack, made on the first call and the same bytes object
        after: the Zenoh server splices them into every reply of this version instead of
        packing per reply, and the in-process path, which never asks, never pays for it."""
        with self._lock:
            if self._packed is None:
                self._packed = pack_tensor_groups(self.params)
            return self._packed


@dataclass(frozen=True)
class Member:
    """One worker push inside a relay's forwarded push: who made it and on which version, so the
    server numbers it as if it had come directly (a push is never applied twice, whatever the route)."""

    worker: str
    incarnation: str
    push_id: int
    base_version: int

    @property
    def sender(self) -> str:
        return f"{self.worker}/{self.incarnation}"


@dataclass(frozen=True)
class GradientPush:
    """One worker's gradients. ``worker`` is the worker's id (a key chunk, what ``status``
    counts updates by), ``incarnation`` the process of it that pushed: push ids restart at 1
    when a worker restarts, so they are numbered per ``sender``, never per id alone."""

    worker: str
    incarnation: str  # random per worker process (or per worker thread in process)
    push_id: int  # numbered per incarnation from 1, so a retried push is never applied twice
    base_version: int  # the parameter version the gradients were computed on
    grads: Arrays
    want_params: bool = True  # the reply should carry the new parameters (push + sync in one)
    # A relay's push (``a3c2 relay``): ``grads`` is the sum of these workers' pushes, ``worker`` the
    # relay's id and ``base_version`` the oldest of theirs. Empty for a worker's own push.
    members: tuple[Member, ...] = ()

    @property
    def sender(self) -> str:
        """What pushes are numbered by: ``<worker>/<incarnation>`` (the checkpoint's ``last_push`` keys)."""
        return f"{self.worker}/{self.incarnation}"

    @property
    def gradients(self) -> int:
        """How many workers' gradients this push carries (what ``updates_applied`` counts)."""
        return len(self.members) or 1


@dataclass(frozen=True)
class PushReply:
    """The answer to one push, one record all the way: the core makes it, the in-process service
    hands it on, the Zenoh server writes it as a ``push_reply`` (or an ``error``) and the Zenoh
    worker reads it back into this."""

    accepted: bool
    version: int  # the server's version after this push (accepted: the one it made)
    staleness: int = 0  # accepted: the server's version minus base_version when it was applied
    snapshot: Snapshot | None = None  # the newest parameters, when the push asked for them
    error: str = ""  # a stable code when refused: stale, duplicate, bad_shape, not_finite, ...
    detail: str = ""
    stop: bool = False  # the run is over: the worker should exit


@dataclass(frozen=True)
class Connection:
    """What a worker starts from: the run's config and the parameters of one version."""

    config: dict
    snapshot: Snapshot


@dataclass
class WorkerReport:
    """What a worker publishes of its rollouts (merged, at most every 0.1 s): throughput, the
    finished episodes' stats and losses."""

    worker: str
    env_steps: int
    agent_steps: int
    episodes: EpisodeStats = field(default_factory=EpisodeStats)
    losses: dict[str, float] = field(default_factory=dict)
    messages_attempted: int = 0
    messages_lost: int = 0

    @classmethod
    def merged(cls, reports: list["WorkerReport"]) -> "WorkerReport":
        """One report for several rollouts of one worker: counts summed, episodes merged, losses averaged."""
        keys = dict.fromkeys(k for r in reports for k in r.losses)
        losses = {k: sum(r.losses[k] for r in reports if k in r.losses) / sum(k in r.losses for r in reports)
                  for k in keys}
        return cls(reports[0].worker, sum(r.env_steps for r in reports), sum(r.agent_steps for r in reports),
                   functools.reduce(EpisodeStats.merge, (r.episodes for r in reports), EpisodeStats()), losses,
                   sum(r.messages_attempted for r in reports), sum(r.messages_lost for r in reports))


class ParameterService(Protocol):
    def connect(self, team_shapes: Callable[[dict], Shapes]) -> Connection:
        """Join the run: its config and parameters, fetched once. ``team_shapes(config)`` builds
        the worker for that config and returns its team's shapes; it is called once, and the
        parameters returned, and those of every later reply, have exactly those shapes."""

    def push(self, push: GradientPush) -> PushReply: ...

    def report(self, report: WorkerReport) -> None: ...
