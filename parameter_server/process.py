"""The parameter server as a process: a Zenoh shell around ``ParameterServerCore``; its threads
and its stop are docs/PROTOCOL.md's "Behaviour"."""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import zenoh
from tqdm import tqdm

from a3c2.run.budget import STOPPED_BY_USER, limit_reached, step_cap
from a3c2.run.log import RunLog
from a3c2.wire.codec import WireError
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol import training as protocol
from a3c2.wire.protocol.control import encode_stop
from a3c2.wire.service import GradientPush
from parameter_server.checkpointing import write_checkpoint
from parameter_server.core import ParameterServerCore
from parameter_server.request_batches import RequestBatches

WATCH_PERIOD_S = 0.05
UPDATER_JOIN_TIMEOUT_S = 10.0  # the bound on draining the queue at shutdown
# After ctl/stop, how long the server waits for the workers' liveliness tokens to go.
LEAVE_GRACE_S = 3.0


class ParameterServerProcess:
    def __init__(self, core: ParameterServerCore, session: zenoh.Session, run: str, out: Path | None,
                 counters: dict | None = None, progress: bool = True):
        cfg = core.cfg
        counters = counters or {}
        self.core, self.session, self.keys, self.out = core, session, RunKeys(run), out
        self.log = RunLog(out, step_cap(cfg.train), cfg.to_dict(), progress,
                          **{name: int(counters.get(name, 0)) for name in ("env_steps", "agent_steps", "episodes")})
        core.follow_progress(self.log.env_steps)  # a resumed run's first pushes already get its lr
        self.requests: queue.Queue = queue.Queue()
        self.events: queue.Queue = queue.Queue()
        self.stop_requested = threading.Event()
        self.stop_reason = ""
        self.stopping = threading.Event()
        self.layouts = protocol.group_layouts(core.expected)
        self.limit_bytes = protocol.request_limit_bytes(core.expected)
        self.config_dict = cfg.to_dict()
        self.alive: frozenset[str] = frozenset()  # replaced whole, so the update thread reads it safely
        self.applied_by: Counter[str] = Counter()
        self.relays_alive: frozenset[str] = frozenset()
        self.relay_forwards: Counter[str] = Counter()  # relay id -> its pushes applied
        self.relay_gradients: Counter[str] = Counter()  # relay id -> its workers' pushes those carried
        self.stats_rejected: Counter[str] = Counter()
        self.started = time.monotonic()
        self._last_log = self.started
        self._last_ckpt_updates = core.updates_applied
        self._interval_base = core.counters()

    # --- lifecycle --------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """Safe from a signal handler: the main thread notices within WATCH_PERIOD_S."""
        if not self.stop_requested.is_set():
            self.stop_reason = reason
            self.stop_requested.set()

    def serve(self, ready=None) -> str:
        """Run until a limit or a stop request; returns the reason it stopped."""
        declared = self._declare()
        # A daemon, so that a reply stuck in Zenoh cannot keep the process alive; shutting down
        # joins it once the queue is drained (each answer takes about a millisecond).
        updater = threading.Thread(target=self._serve_requests, name="ps-update", daemon=True)
        updater.start()
        if ready is not None:
            ready()
        try:
            reason = self._watch()
        except KeyboardInterrupt:
            reason = STOPPED_BY_USER
        try:
            self._shut_down(reason)
        finally:
            self.requests.put(None)
            updater.join(timeout=UPDATER_JOIN_TIMEOUT_S)
            if updater.is_alive():
                self.say(f"the update thread did not finish within {UPDATER_JOIN_TIMEOUT_S:g} s; closing anyway")
            for entity in declared:
                entity.undeclare()
            self.log.close()
        return reason

    def _declare(self) -> list:
        k, s = self.keys, self.session
        return [
            s.declare_queryable(k.ps_update, lambda q: self.requests.put(("update", q))),
            s.declare_queryable(k.ps_params, lambda q: self.requests.put(("params", q))),
            s.declare_queryable(k.ps_status, lambda q: self.requests.put(("status", q))),
            s.declare_subscriber(k.stats_all, lambda sample: self.events.put(
                (self._on_stats, str(sample.key_expr), sample.payload.to_bytes()))),
            s.liveliness().declare_subscriber(k.alive_workers, lambda sample: self.events.put(
                (self._on_liveliness, sample.kind, str(sample.key_expr))), history=True),
            s.liveliness().declare_subscriber(k.alive_relays, lambda sample: self.events.put(
                (self._on_relay_liveliness, sample.kind, str(sample.key_expr))), history=True),
            s.liveliness().declare_token(k.alive_ps),
        ]

    def _watch(self) -> str:
        train = self.core.cfg.train
        while True:
            self._drain_events()
            if time.monotonic() - self._last_log >= train.log_interval:
                self._flush()
            if self.out is not None and (self.core.updates_applied - self._last_ckpt_updates
                                         >= train.checkpoint_interval):
                self._checkpoint()
            reason = self._limit_reached()
            if reason:
                return reason
            self.stop_requested.wait(WATCH_PERIOD_S)

    def _limit_reached(self) -> str:
        if self.stop_requested.is_set():
            return self.stop_reason
        return limit_reached(self.core.cfg.train, self.log.env_steps, time.monotonic() - self.started)

    def _shut_down(self, reason: str) -> None:
        self.stopping.set()
        self.say(f"stopping: {reason}; telling the workers")
        self.session.put(self.keys.ctl_stop, encode_stop(self.keys.run, reason))
        deadline = time.monotonic() + LEAVE_GRACE_S
        while self.alive and time.monotonic() < deadline:
            time.sleep(WATCH_PERIOD_S)
            self._drain_events()
        self._drain_events()
        self._flush()
        if self.out is not None:
            self._checkpoint()

    def say(self, text: str) -> None:
        tqdm.write(f"server {self.keys.run}: {text}", file=sys.stderr)

    # --- the update thread ------------------------------------------------------------------
    def _serve_requests(self) -> None:
        batches = RequestBatches(self.requests, self.core.cfg.train.coalesce)
        while (batch := batches.next()) is not None:
            kind, queries = batch
            answered: list[zenoh.Query] = []  # so that a bug answers only the queries still waiting
            with contextlib.ExitStack() as finals:  # each query's final reply goes out on exit
                for query in queries:
                    finals.enter_context(query)
                try:
                    self._answer(kind, queries, answered)
                except Exception as error:  # a bug must not stop the server: the caller gets a code
                    self.say(f"internal error answering {kind}: {type(error).__name__}: {error}")
                    for query in (q for q in queries if not any(q is a for a in answered)):
                        self.core.count_rejected("internal")
                        with contextlib.suppress(zenoh.ZError):  # already answered, or the caller is gone
                            query.reply_err(protocol.error_reply(self.keys.run, "internal", str(error),
                                                                 self.core.version))

    def _answer(self, kind: str, queries: list[zenoh.Query], answered: list[zenoh.Query]) -> None:
        if kind == "update":
            self._answer_updates(queries, answered)
            return
        (query,) = queries  # only updates come in batches
        if kind == "params":
            query.reply(self.keys.ps_params, protocol.params_reply(
                self.keys.run, self.core.snapshot(), self.config_dict, self.stopping.is_set()))
        else:
            query.reply(self.keys.ps_status, protocol.status_reply(self.keys.run, self.status()))

    def _answer_updates(self, queries: list[zenoh.Query], answered: list[zenoh.Query]) -> None:
        """Decode every push, apply those that decode as one batch (``ParameterServerCore.push_batch``),
        answer each (entered in ``answered``); a push that does not decode is refused alone, first."""
        run = self.keys.run

        def refuse(query: zenoh.Query, code: str, detail: str) -> None:
            query.reply_err(protocol.error_reply(run, code, detail, self.core.version))
            answered.append(query)

        taken: list[tuple[zenoh.Query, GradientPush]] = []
        for query in queries:
            data = query.payload.to_bytes() if query.payload is not None else b""
            try:
                taken.append((query, protocol.decode_push(data, run, self.limit_bytes, self.layouts)))
            except WireError as error:
                self.core.count_rejected(error.code)
                refuse(query, error.code, error.message)
        if self.stopping.is_set():
            for query, _ in taken:
                refuse(query, "stopping", "the run is over")
            return
        replies = self.core.push_batch([push for _, push in taken]) if taken else []
        for (query, push), reply in zip(taken, replies):
            if not reply.accepted:  # counted by the core
                refuse(query, reply.error, reply.detail)
                continue
            self._count_applied(push)
            query.reply(self.keys.ps_update, protocol.push_reply(run, reply))
            answered.append(query)

    def _count_applied(self, push: GradientPush) -> None:
        """Per worker, whatever the route; a relay's push also counts for the relay."""
        if push.members:
            self.relay_forwards[push.worker] += 1
            self.relay_gradients[push.worker] += len(push.members)
        for worker in [m.worker for m in push.members] or [push.worker]:
            self.applied_by[worker] += 1

    # --- events on the main thread ----------------------------------------------------------
    def _drain_events(self) -> None:
        while not self.events.empty():  # the main thread is the only reader
            handle, *args = self.events.get_nowait()
            handle(*args)

    def _on_stats(self, key: str, data: bytes) -> None:
        try:
            report = protocol.decode_stats(data, self.keys.run, self.keys.worker_of(key))
        except (WireError, ValueError) as error:
            self.stats_rejected[getattr(error, "code", "malformed")] += 1
            return
        self.log.add(report)
        self.core.follow_progress(self.log.env_steps)

    def _on_liveliness(self, kind: zenoh.SampleKind, key: str) -> None:
        with contextlib.suppress(ValueError):  # a key that names no worker
            self.alive = self._membership(self.alive, kind, self.keys.worker_of(key), "worker")

    def _on_relay_liveliness(self, kind: zenoh.SampleKind, key: str) -> None:
        with contextlib.suppress(ValueError):
            self.relays_alive = self._membership(self.relays_alive, kind, self.keys.relay_of(key), "relay")

    def _membership(self, members: frozenset[str], kind: zenoh.SampleKind, name: str, what: str) -> frozenset[str]:
        """``members`` after a liveliness change of ``name``, said once per join and per leave."""
        if kind == zenoh.SampleKind.PUT and name not in members:
            members = members | {name}
            self.say(f"{what} {name} joined ({len(members)} alive)")
        elif kind == zenoh.SampleKind.DELETE and name in members:
            members = members - {name}
            self.say(f"{what} {name} left ({len(members)} alive)")
        return members

    # --- metrics, status, checkpoints -------------------------------------------------------
    def _flush(self) -> None:
        now = time.monotonic()
        counters = self.core.counters()
        base, dt = self._interval_base, max(now - self._last_log, 1e-9)
        applied = counters["updates_applied"] - base["updates_applied"]
        self.log.flush({
            "version": counters["version"],
            "updates": counters["updates_applied"],
            "updates_per_s": applied / dt,
            "updates_rejected": sum(counters["updates_rejected"].values()),
            "staleness_mean": (counters["staleness_sum"] - base["staleness_sum"]) / applied if applied else 0.0,
            "staleness_max": counters["staleness_max"],
            "lr": counters["lr"],
            "workers_alive": len(self.alive),
        })
        self._interval_base, self._last_log = counters, now

    def _checkpoint(self) -> None:
        write_checkpoint(self.out, self.core, {**self.log.counters(), **self.core.bookkeeping()})
        self._last_ckpt_updates = self.core.updates_applied

    def _relay_status(self) -> dict:
        alive = self.relays_alive
        return {r: {"alive": r in alive, "forwards_applied": self.relay_forwards.get(r, 0),
                    "pushes_applied": self.relay_gradients.get(r, 0)}
                for r in sorted(alive | set(self.relay_forwards))}

    def status(self) -> dict:
        counters = self.core.counters()
        line = self.log.last_line
        alive = self.alive
        workers = {w: {"alive": w in alive, "updates_applied": self.applied_by.get(w, 0)}
                   for w in sorted(alive | set(self.applied_by))}
        return {
            "preset": self.core.cfg.preset,
            "env": self.core.cfg.env.name,
            "version": counters["version"],
            "updates_applied": counters["updates_applied"],
            "updates_rejected": counters["updates_rejected"],
            "stats_rejected": dict(self.stats_rejected),
            "staleness_mean": counters["staleness_mean"],
            "staleness_max": counters["staleness_max"],
            "workers_alive": len(alive),
            "workers": workers,
            "relays": self._relay_status(),
            "env_steps": self.log.env_steps,
            "agent_steps": self.log.agent_steps,
            "episodes": self.log.episodes,
            "max_steps": self.core.cfg.train.max_steps,
            **{name: protocol.finite_or_none(line.get(name, float("nan")))
               for name in ("return_mean", "env_steps_per_s", "updates_per_s")},
            "uptime_s": time.monotonic() - self.started,
            "stopping": self.stopping.is_set(),
        }
