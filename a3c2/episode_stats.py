"""What a worker reports of the episodes it finished: mergeable sums instead of every record.

At small rollouts a team finishes thousands of episodes a second; a report of 0.1 s then held
600 records (28 KB) that the server decoded, checked and folded one by one (1.2 ms of CPU per
report; 0.016 ms as sums, 289 B). ``EpisodeStats`` keeps what the metrics line needs,
exactly: the count, the return's mean and sum of squared deviations (merged as Chan et al.'s
pairwise update, so a window's standard deviation is that of all its episodes), the length sum,
and each environment metric's sum and count (a metric may be absent or NaN in an episode: left
out of its mean, as before).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

# Fields of an episode record that are not environment metrics.
_NOT_METRICS = {"env", "return", "length"}


@dataclass
class EpisodeStats:
    count: int = 0
    return_mean: float = 0.0
    return_m2: float = 0.0  # sum of squared deviations from the mean
    length_sum: float = 0.0
    metric_sums: dict[str, float] = field(default_factory=dict)
    metric_counts: dict[str, int] = field(default_factory=dict)

    @classmethod
    def of(cls, episodes: list[dict]) -> "EpisodeStats":
        """The stats of episode records ({"return", "length", metric: number, ...})."""
        stats = cls()
        if not episodes:
            return stats
        returns = [float(e["return"]) for e in episodes]
        stats.count = len(returns)
        stats.return_mean = math.fsum(returns) / stats.count
        stats.return_m2 = math.fsum((r - stats.return_mean) ** 2 for r in returns)
        stats.length_sum = float(sum(e["length"] for e in episodes))
        for e in episodes:
            for key, value in e.items():
                if key not in _NOT_METRICS and isinstance(value, (numbers.Real, np.bool_)) and math.isfinite(value):
                    stats.metric_sums[key] = stats.metric_sums.get(key, 0.0) + float(value)
                    stats.metric_counts[key] = stats.metric_counts.get(key, 0) + 1
        return stats

    def merge(self, other: "EpisodeStats") -> "EpisodeStats":
        """These episodes and ``other``'s together (a new object)."""
        n = self.count + other.count
        if n == 0:
            return EpisodeStats()
        delta = other.return_mean - self.return_mean
        merged = EpisodeStats(
            n, self.return_mean + delta * other.count / n,
            self.return_m2 + other.return_m2 + delta * delta * self.count * other.count / n,
            self.length_sum + other.length_sum, dict(self.metric_sums), dict(self.metric_counts))
        for key, value in other.metric_sums.items():
            merged.metric_sums[key] = merged.metric_sums.get(key, 0.0) + value
            merged.metric_counts[key] = merged.metric_counts.get(key, 0) + other.metric_counts[key]
        return merged

    def line(self) -> dict:
        """The metrics-line fields of these episodes (none without episodes)."""
        if self.count == 0:
            return {}
        out = {"episodes_in_interval": self.count, "return_mean": self.return_mean,
               "return_std": math.sqrt(max(self.return_m2, 0.0) / self.count), "length_mean": self.length_sum / self.count}
        for key in self.metric_sums:
            out[f"env/{key}"] = self.metric_sums[key] / self.metric_counts[key]
        return out


def mean_metrics(records: list[dict]) -> dict:
    """Mean of every numeric environment metric over episode records, as env/<name>."""
    return {k: v for k, v in EpisodeStats.of(records).line().items() if k.startswith("env/")}
