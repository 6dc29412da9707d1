"""The server core offered to worker threads in the same process (the in-process trainer)."""

from __future__ import annotations

import threading

from a3c2.service import GradientPush, PushReply, Snapshot, WorkerReport
from parameter_server.core import ParameterServerCore


class InProcessService:
    def __init__(self, core: ParameterServerCore, on_report):
        self.core = core
        self.on_report = on_report
        self.stopping = threading.Event()

    def config(self) -> dict:
        return self.core.cfg.to_dict()

    def fetch(self) -> Snapshot:
        return self.core.snapshot()

    def push(self, push: GradientPush) -> PushReply:
        reply = self.core.push(push)
        reply.stop = self.stopping.is_set()
        return reply

    def report(self, report: WorkerReport) -> None:
        self.on_report(report)
