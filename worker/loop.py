"""The worker loop: act in B environments with local copies, compute gradients, push, repeat.

It talks to the parameter server only through ``a3c2.wire.service.ParameterService``, so the same
loop runs on a thread beside the server core or in its own process over Zenoh.
"""

from __future__ import annotations

import secrets
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable

import torch

import envs
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.entropy_weight import EntropyWeight
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.episode_stats import EpisodeStats
from a3c2.algo.gradients import rollout_gradients, summed_gradients
from a3c2.algo.rollout import RolloutCollector
from a3c2.config import Config
from a3c2.wire.service import GradientPush, ParameterService, PushReply, Shapes, WorkerReport

# Statistics go out at most this often: a small rollout takes a few milliseconds, and a message
# per rollout would make the server decode hundreds of reports a second per worker.
REPORT_PERIOD_S = 0.1


class WorkerLoop:
    """One worker: B environments and local networks; collect a rollout, push its gradient, sync."""

    def __init__(self, service: ParameterService, worker_id: str, configure: Callable[[dict], tuple[Config, int]],
                 overlap_push: bool | None = None):
        """``configure`` turns the run's config, as the server gives it, into this worker's
        config and seed; the loop is built for them while it connects, so the parameters are
        fetched once and checked against the team they are loaded into."""
        self.service, self.worker_id = service, worker_id
        # A new numbering of pushes: the server must not take this loop's push 1 for a retry
        # of an earlier process's push 1 under the same id.
        self.incarnation = secrets.token_hex(8)
        start = service.connect(lambda config: self._build(*configure(config)))
        self.team.load_param_arrays(start.snapshot.params)
        self.version = start.snapshot.version
        self.push_id = 0
        self.stop_event = threading.Event()
        overlap = self.cfg.train.overlap_push if overlap_push is None else overlap_push
        self._pusher = ThreadPoolExecutor(1, thread_name_prefix=f"push-{worker_id}") if overlap else None
        self._pending: Future | None = None
        self._unreported: list[WorkerReport] = []
        self._reported_at = time.monotonic()

    def _build(self, cfg: Config, seed: int) -> Shapes:
        """The envs, networks and collector for the run's config; the team's parameter shapes."""
        self.cfg = cfg
        self.vec = envs.make_vec(cfg.env.name, cfg.train.envs_per_worker, seed=seed, **cfg.env.kwargs)
        shape = EnvShape.of(self.vec)
        self.team = build_team(cfg, shape, seed)
        self.channel = build_channel(cfg, shape)
        self.collector = RolloutCollector(cfg, self.team, self.vec, seed)
        self.entropy_weight = EntropyWeight(cfg.train)
        return self.team.shapes()

    def run_once(self) -> bool:
        """``accumulate`` rollouts on the current parameters, one push of their summed gradients
        (one rollout, its gradient as it is, by default); False once the server says the run is over."""
        grads = summed_gradients([self._rollout_gradients() for _ in range(self.cfg.train.accumulate)])
        self.push_id += 1
        push = GradientPush(self.worker_id, self.incarnation, self.push_id, self.version, grads)
        if self._pusher is None:
            stop = self._take(self.service.push(push))
        else:
            # The previous push's reply has long arrived (a rollout takes far longer than a round
            # trip); this push travels while the next rollout runs, with the parameters of that
            # reply: one version more staleness, no waiting on the network.
            stop = self._take(self._pending.result()) if self._pending is not None else False
            self._pending = self._pusher.submit(self.service.push, push)
        if stop or time.monotonic() - self._reported_at >= REPORT_PERIOD_S:
            self.flush_report()
        return not stop

    def _rollout_gradients(self):
        """One rollout's clipped gradient; its statistics wait for the next report."""
        ro = self.collector.collect(self.cfg.train.t_max)
        grads, losses = rollout_gradients(self.team, self.channel, ro, self.cfg.train, self.entropy_weight.beta)
        losses = self.entropy_weight.after_rollout(losses)
        self._unreported.append(WorkerReport(
            self.worker_id, ro.env_steps, ro.agent_steps, EpisodeStats.of(ro.episodes), losses,
            ro.messages_attempted, ro.messages_lost))
        return grads

    def flush_report(self) -> None:
        """Send the statistics of the rollouts not reported yet, as one report."""
        if self._unreported:
            self.service.report(WorkerReport.merged(self._unreported))
            self._unreported = []
        self._reported_at = time.monotonic()

    def _take(self, reply: PushReply) -> bool:
        if reply.snapshot is not None:
            self.team.load_param_arrays(reply.snapshot.params)
            self.version = reply.snapshot.version
        return reply.stop

    def run(self) -> None:
        torch.set_num_threads(1)
        while not self.stop_event.is_set() and self.run_once():
            pass
        if self._pending is not None:  # wait for it, so the last gradient is applied or refused
            self._take(self._pending.result())
            self._pending = None
        self.flush_report()

    def close(self) -> None:
        if self._pusher is not None:
            self._pusher.shutdown(wait=True)
        self.vec.close()


def run_worker_thread(loop: WorkerLoop, errors: list) -> threading.Thread:
    def target():
        try:
            loop.run()
        except Exception as e:  # surfaced by the trainer, which stops the others
            errors.append(e)

    th = threading.Thread(target=target, name=f"worker-{loop.worker_id}", daemon=True)
    th.start()
    return th
