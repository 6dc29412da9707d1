"""The worker loop: act in B environments with local copies, compute gradients, push, repeat.

It talks to the parameter server only through ``a3c2.service.ParameterService``, so the same
loop runs on a thread beside the server core or in its own process over Zenoh.
"""

from __future__ import annotations

import threading

import torch

import envs
from a3c2.config import Config
from a3c2.gradients import rollout_gradients
from a3c2.rollout import RolloutCollector
from a3c2.service import GradientPush, ParameterService, WorkerReport
from a3c2.team_builder import EnvShape, build_channel, build_team


class WorkerLoop:
    def __init__(self, cfg: Config, service: ParameterService, worker_id: str, seed: int,
                 num_envs: int | None = None):
        self.cfg, self.service, self.worker_id = cfg, service, worker_id
        b = num_envs or cfg.train.envs_per_worker
        self.vec = envs.make_vec(cfg.env.name, b, seed=seed, **cfg.env.kwargs)
        shape = EnvShape.of(self.vec)
        self.team = build_team(cfg, shape, seed)
        self.channel = build_channel(cfg, shape)
        snap = service.fetch()
        self.team.load_param_arrays(snap.params)
        self.version = snap.version
        self.collector = RolloutCollector(cfg, self.team, self.vec, seed)
        self.push_id = 0
        self.stop_event = threading.Event()

    def run_once(self) -> bool:
        """One rollout, one push; False once the server says the run is over."""
        ro = self.collector.collect(self.cfg.train.t_max)
        grads, losses = rollout_gradients(self.team, self.channel, ro, self.cfg.train)
        self.push_id += 1
        reply = self.service.push(GradientPush(self.worker_id, self.push_id, self.version, grads))
        if reply.params is not None:
            self.team.load_param_arrays(reply.params)
            self.version = reply.version
        self.service.report(WorkerReport(
            self.worker_id, ro.env_steps, ro.agent_steps, ro.episodes, losses,
            ro.messages_attempted, ro.messages_lost))
        return not reply.stop

    def run(self) -> None:
        torch.set_num_threads(1)
        while not self.stop_event.is_set() and self.run_once():
            pass

    def close(self) -> None:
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
