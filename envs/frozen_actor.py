"""A trained actor frozen into plain arrays, for an environment to drive one of its own agents
(mpe-tag's prey) with a policy that a3c2 learned: ``a3c2 freeze RUN --group G --out DIR``.

Its two files and how it acts: docs/ENVIRONMENTS.md, "The frozen actor's files".
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import safetensors.numpy

FORMAT = "a3c2-frozen-actor"
FORMAT_VERSION = 1
TENSOR_FILE = "actor.safetensors"
META_FILE = "actor.json"


class FrozenActorError(ValueError):
    """A frozen-actor directory that is missing, malformed or inconsistent."""


class FrozenActor:
    def __init__(self, path: str | Path):
        path = Path(path)
        meta = _read_meta(path)
        try:
            tensors = safetensors.numpy.load_file(str(path / TENSOR_FILE))
        except (OSError, ValueError) as e:  # safetensors raises its own errors as these
            raise FrozenActorError(f"{path / TENSOR_FILE}: {e}") from None
        self.path = path
        self.obs_dim, self.rc_dim = int(meta["obs_dim"]), int(meta["rc_dim"])
        self.rc_fill = float(meta["rc_fill"])
        self.layers = [(_tensor(tensors, f"{n}.weight"), _tensor(tensors, f"{n}.bias")) for n in meta["layers"]]
        _check_chain(self.layers, self.obs_dim + self.rc_dim, int(meta["num_actions"]))

    def batch(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions [B] int64 for observations [B, D >= obs_dim]."""
        obs = np.asarray(obs, np.float32)
        x = np.concatenate([obs[:, : self.obs_dim], np.full((obs.shape[0], self.rc_dim), self.rc_fill, np.float32)],
                           axis=1)
        *hidden, (w, b) = self.layers
        for wh, bh in hidden:
            x = np.maximum(x @ wh.T + bh, 0.0)
        return (x @ w.T + b).argmax(axis=1).astype(np.int64)

    def __call__(self, obs: np.ndarray) -> int:
        """The action for one observation (the mpe2 backend's call)."""
        return int(self.batch(np.asarray(obs)[None])[0])


def _read_meta(path: Path) -> dict:
    try:
        meta = json.loads((path / META_FILE).read_text())
    except OSError as e:
        raise FrozenActorError(f"{path} is not a frozen actor ({META_FILE}: {e.strerror})") from None
    except json.JSONDecodeError as e:
        raise FrozenActorError(f"{path / META_FILE} is not JSON: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise FrozenActorError(f"{path / META_FILE} is not a {FORMAT} version {FORMAT_VERSION}")
    missing = [k for k in ("layers", "obs_dim", "rc_dim", "rc_fill", "num_actions") if k not in meta]
    if missing:
        raise FrozenActorError(f"{path / META_FILE} lacks {', '.join(missing)}")
    return meta


def _tensor(tensors: dict, name: str) -> np.ndarray:
    if name not in tensors:
        raise FrozenActorError(f"frozen actor has no tensor {name!r}")
    a = tensors[name]
    if a.dtype != np.float32 or not np.isfinite(a).all():
        raise FrozenActorError(f"tensor {name!r} is not finite float32")
    return a


def _check_chain(layers: list, inputs: int, outputs: int) -> None:
    """Each layer takes what the previous one gives; the first the input, the last the actions."""
    width = inputs
    for w, b in layers:
        if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
            raise FrozenActorError(f"a layer of shape {w.shape} (bias {b.shape}) does not take {width} inputs")
        width = w.shape[0]
    if width != outputs:
        raise FrozenActorError(f"the actor gives {width} outputs, the agent has {outputs} actions")
