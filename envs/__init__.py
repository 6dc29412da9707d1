"""Multi-agent environments for A3C2 (numpy only; no torch, no zenoh).

``make(name, **kw)`` returns a PettingZoo ParallelEnv; ``make_vec(name, num_envs, seed, **kw)``
returns the vectorized form (``envs.vector.VecEnv``) that training uses.
"""

from __future__ import annotations

from envs.core import CoreParallelEnv
from envs.registry import ENTRIES, UnknownEnvError, entry
from envs.vector import NativeVecEnv, ParallelVecEnv, VecEnv, VecStep

__all__ = ["make", "make_vec", "names", "UnknownEnvError", "VecEnv", "VecStep"]


def names() -> list[str]:
    return list(ENTRIES)


def make(name: str, **kwargs):
    e = entry(name)
    if e.core:
        return CoreParallelEnv(e.load(e.core)(num_envs=1, **kwargs))
    return e.load(e.parallel)(**kwargs)


def make_vec(name: str, num_envs: int, seed: int | None = None, **kwargs) -> VecEnv:
    e = entry(name)
    if e.core:
        return NativeVecEnv(e.load(e.core)(num_envs=num_envs, **kwargs), seed=seed)
    cls = e.load(e.parallel)
    return ParallelVecEnv(lambda: cls(**kwargs), num_envs, seed=seed, name=name)
