"""metrics.jsonl for a BenchMARL run, in the form a3c2's RunLog writes (what ``a3c2 plot`` reads).

``MetricsWriter`` is a BenchMARL ``Callback``. After every collected batch it takes the episodes
that the training envs finished (``A3C2EnvTask.sink``) into the current window and, once
``log_interval`` seconds have passed, writes one line: ``time`` (seconds since ``start``),
``env_steps`` (BenchMARL's collected frames: one per step of one env copy, as a3c2 counts),
``agent_steps``, ``episodes``, their rates, then a3c2's own ``EpisodeStats.line()`` of the
window (``return_mean``, ``return_std``, ``length_mean``, ``episodes_in_interval``,
``env/<metric>``) and the mean of each BenchMARL training loss as ``benchmarl/<group>/<key>``.
``finish`` writes the last line.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from benchmarl.experiment.callback import Callback

from a3c2.episode_stats import EpisodeStats


class MetricsWriter(Callback):
    def __init__(self, out_dir: Path, log_interval: float):
        super().__init__()
        self.path = Path(out_dir) / "metrics.jsonl"
        self.log_interval = log_interval
        self._file = None
        self.lines_written = 0
        self.last_line: dict = {}

    def __getstate__(self):
        # BenchMARL pickles its callbacks with the experiment's config: leave out the live parts.
        return {"path": self.path, "log_interval": self.log_interval, "lines_written": self.lines_written}

    def start(self) -> None:
        """Open the file and start the clock (right before ``Experiment.run``)."""
        self._file = open(self.path, "a", buffering=1)
        self._t0 = self._last_t = time.monotonic()
        self._last_steps = self._last_agent_steps = 0
        self._episodes = 0
        self._window = EpisodeStats()
        self._losses: dict[str, list[float]] = {}

    def on_batch_collected(self, batch) -> None:
        self._window = self._window.merge(EpisodeStats.of(self.experiment.task.sink.drain()))
        if time.monotonic() - self._last_t >= self.log_interval:
            self._write()

    def on_train_end(self, training_td, group: str) -> None:
        for key, value in training_td.items():
            if isinstance(key, str) and (key.startswith("loss") or key == "grad_norm"):
                self._losses.setdefault(f"benchmarl/{group}/{key}", []).append(float(value.float().mean()))

    def finish(self) -> dict:
        """Write the last line (unless nothing happened since the previous one), close the file and
        return the last line written."""
        self._window = self._window.merge(EpisodeStats.of(self.experiment.task.sink.drain()))
        if self._window.count or self.experiment.total_frames > self._last_steps or not self.lines_written:
            self.last_line = self._write()
        self._file.close()
        return self.last_line

    def _write(self) -> dict:
        now = time.monotonic()
        dt = max(now - self._last_t, 1e-9)
        env_steps = int(self.experiment.total_frames)
        agent_steps = int(self.experiment.task.sink.agent_steps)
        self._episodes += self._window.count
        line = {
            "time": round(now - self._t0, 3),
            "env_steps": env_steps,
            "agent_steps": agent_steps,
            "episodes": self._episodes,
            "env_steps_per_s": (env_steps - self._last_steps) / dt,
            "agent_steps_per_s": (agent_steps - self._last_agent_steps) / dt,
        }
        line.update(self._window.line())
        for key, values in self._losses.items():
            finite = [v for v in values if math.isfinite(v)]
            if finite:
                line[key] = sum(finite) / len(finite)
        self._window, self._losses = EpisodeStats(), {}
        self._last_t, self._last_steps, self._last_agent_steps = now, env_steps, agent_steps
        self._file.write(json.dumps(line) + "\n")
        self.lines_written += 1
        self.last_line = line
        return line
