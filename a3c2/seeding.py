"""The seeds of a run's random streams, all derived from its one base seed (``train.seed``).

Stream k (k = 0, 1, ...) starts from ``base + 1000 * (k + 1)``: worker k of ``a3c2 train`` and
of the in-process trainer, agent k of ``a3c2 deploy``. A worker started by hand (``a3c2
worker``) is named by an id, not a number; its k is crc32(id) mod 100,000, so one id always
gets the same stream and two ids rarely share one. Within a stream, env copy b is seeded with
the stream's seed + b (``envs.make_vec``), so streams 1000 apart never overlap below 1000
copies per worker; the stream's own generators (actions, channel draws) start from its seed.
"""

from __future__ import annotations

import zlib

STREAM_STRIDE = 1000
ID_STREAMS = 100_000


def stream_seed(base: int, k: int) -> int:
    return base + STREAM_STRIDE * (k + 1)


def id_stream(worker_id: str) -> int:
    """The stream number of a worker known only by its id."""
    return zlib.crc32(worker_id.encode()) % ID_STREAMS
