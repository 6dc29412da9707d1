"""A worker's statistics: rollouts merged into one report, and sent at most every REPORT_PERIOD_S."""

from __future__ import annotations

from a3c2.config import config_from_preset
from a3c2.service import WorkerReport
from a3c2.team_builder import EnvShape
from parameter_server.core import ParameterServerCore
from parameter_server.local_service import InProcessService
from worker import loop as worker_loop


def test_merged_report_sums_counts_keeps_episodes_and_averages_losses():
    a = WorkerReport("w", 100, 400, [{"return": 1.0}], {"loss/value": 2.0, "loss/policy": 1.0}, 30, 3)
    b = WorkerReport("w", 50, 200, [{"return": 2.0}, {"return": 3.0}], {"loss/value": 4.0}, 10, 1)
    m = WorkerReport.merged([a, b])
    assert (m.worker, m.env_steps, m.agent_steps, m.messages_attempted, m.messages_lost) == ("w", 150, 600, 40, 4)
    assert [e["return"] for e in m.episodes] == [1.0, 2.0, 3.0]
    assert m.losses == {"loss/value": 3.0, "loss/policy": 1.0}  # each loss over the rollouts that have it


def test_worker_reports_every_rollout_once_batched_and_flushes_at_the_end(monkeypatch):
    cfg = config_from_preset("hidden-reward", {"train.envs_per_worker": 4, "train.t_max": 5}).check()
    reports: list[WorkerReport] = []
    service = InProcessService(ParameterServerCore(cfg, EnvShape.probe(cfg)), reports.append)
    monkeypatch.setattr(worker_loop, "REPORT_PERIOD_S", 3600.0)  # nothing goes out on its own
    loop = worker_loop.WorkerLoop(cfg, service, "w0", seed=1, overlap_push=False)
    for _ in range(7):
        loop.run_once()
    assert reports == []
    loop.flush_report()
    assert len(reports) == 1 and reports[0].env_steps == 7 * 4 * 5
    monkeypatch.setattr(worker_loop, "REPORT_PERIOD_S", 0.0)  # every rollout goes out at once
    loop.run_once()
    assert len(reports) == 2 and reports[1].env_steps == 4 * 5
    loop.close()
