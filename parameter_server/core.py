"""The parameter server's core: global networks, Adam, validation and versioning. No networking.

A push is applied once or refused with a code, never partly: it is validated in full (names,
shapes, dtypes, finite values, staleness, numbering) before anything touches the parameters.
The tensor checks are ``a3c2.wire.codec.check_tensors``, the same ones every payload from the network
goes through, so each refusal code means one thing wherever it is raised.
"""

from __future__ import annotations

import threading
from collections import Counter

import numpy as np
import torch

from a3c2.algo.build_team import build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.gradients import summed_gradients
from a3c2.algo.optimizer import team_optimizer, update_learning_rate
from a3c2.config import Config
from a3c2.run import directory as run_dir
from a3c2.wire.codec import WireError, check_tensors
from a3c2.wire.service import Arrays, GradientPush, PushReply, Snapshot


class ParameterServerCore:
    """The global networks and Adam: validates each pushed gradient, applies it, hands out versions."""

    def __init__(self, cfg: Config, shape: EnvShape, seed: int | None = None):
        self.cfg, self.shape = cfg, shape
        self.team = build_team(cfg, shape, cfg.train.seed if seed is None else seed)
        self.optimizer = team_optimizer(self.team, cfg.train)
        self._params = {g: dict(nets.named_parameters()) for g, nets in self.team.groups.items()}
        self.expected = self.team.shapes()
        self.version = 0
        self.updates_applied = 0
        self.rejected: Counter[str] = Counter()
        self.staleness_sum = 0
        self.staleness_max = 0
        self.last_push: dict[str, int] = {}
        self._lock = threading.Lock()
        self._snapshot: Snapshot | None = None

    def snapshot(self) -> Snapshot:
        """The current parameters: the one cache of a version (a copy, and its packed bytes once
        asked for), the same object for every reader until the next update replaces it."""
        with self._lock:
            return self._snapshot_locked()

    def _snapshot_locked(self) -> Snapshot:
        if self._snapshot is None or self._snapshot.version != self.version:
            self._snapshot = Snapshot(self.version, self.team.param_arrays())
        return self._snapshot

    def push(self, push: GradientPush) -> PushReply:
        """Apply ``push`` or refuse it whole; the reply says how stale it was when applied."""
        return self.push_batch([push])[0]

    def push_batch(self, pushes: list[GradientPush]) -> list[PushReply]:
        """One reply per push, in order. Each push is checked on its own, as ``push`` checks it
        (an earlier push of the batch counts for the numbering); those that pass are applied as
        one Adam step on the sum of their gradients, making one new version. A batch of one is
        exactly ``push``: its gradient goes to Adam as it came (docs/SCALING.md, "Fewer requests")."""
        with self._lock:
            numbered = dict(self.last_push)
            verdicts = [self._admit(push, numbered) for push in pushes]
            taken = [(push, v) for push, v in zip(pushes, verdicts) if not isinstance(v, WireError)]
            if taken:
                self.staleness_sum += sum(self._gradient_staleness(push) for push, _ in taken)
                self._apply(summed_gradients([push.grads for push, _ in taken]),
                            sum(push.gradients for push, _ in taken))
                self.last_push = numbered
                self.staleness_max = max(self.staleness_max, *(staleness for _, staleness in taken))
            return [self._reply(push, verdict) for push, verdict in zip(pushes, verdicts)]

    def _admit(self, push: GradientPush, numbered: dict[str, int]) -> int | WireError:
        """The push's staleness, its number entered in ``numbered``; or its refusal, counted."""
        try:
            staleness = self._validate(push, numbered)
        except WireError as error:
            self.rejected[error.code] += 1
            return error
        numbered[push.sender] = push.push_id
        for member in push.members:
            numbered[member.sender] = member.push_id
        return staleness

    def _gradient_staleness(self, push: GradientPush) -> int:
        """The staleness summed over the gradients a push carries (a relay's: one per member), so
        ``staleness_mean`` is per worker gradient whatever the route."""
        bases = [m.base_version for m in push.members] or [push.base_version]
        return sum(self.version - base for base in bases)

    def _reply(self, push: GradientPush, verdict: int | WireError) -> PushReply:
        if isinstance(verdict, WireError):
            return PushReply(False, self.version, snapshot=self._wanted_snapshot(push),
                             error=verdict.code, detail=verdict.message)
        return PushReply(True, self.version, verdict, self._wanted_snapshot(push))

    def _wanted_snapshot(self, push: GradientPush) -> Snapshot | None:
        return self._snapshot_locked() if push.want_params else None

    def follow_progress(self, env_steps: int) -> None:
        """Set Adam's learning rate for a run that has taken ``env_steps`` (``lr_schedule``)."""
        with self._lock:
            update_learning_rate(self.optimizer, self.cfg.train, env_steps)

    def _validate(self, push: GradientPush, numbered: dict[str, int]) -> int:
        """The push's staleness (this version minus its base version), or a WireError; ``numbered``
        is the last push id applied per sender, this batch's earlier pushes included."""
        if push.push_id <= numbered.get(push.sender, 0):
            raise WireError("duplicate", f"push {push.push_id} of {push.sender} was already applied")
        # A relay's push is whole or nothing: one member applied before (by another route) refuses
        # it all, so that no worker's gradient is applied twice (docs/SCALING.md, "Relays").
        for member in push.members:
            if member.push_id <= numbered.get(member.sender, 0):
                raise WireError("duplicate", f"member push {member.push_id} of {member.sender} was already applied")
            if member.base_version > self.version:
                raise WireError("bad_version", f"member base version {member.base_version} is not one issued here")
        if push.base_version > self.version or push.base_version < 0:
            raise WireError("bad_version", f"base version {push.base_version} is not one this server issued")
        staleness = self.version - push.base_version
        if staleness > self.cfg.train.max_staleness:
            raise WireError("stale", f"computed on version {push.base_version}, {staleness} behind")
        check_groups_of_arrays(push.grads)
        check_tensors(push.grads, self.expected)
        return staleness

    def _apply(self, grads: Arrays, pushes: int) -> None:
        """One Adam step on ``grads`` (the sum of ``pushes`` pushes): one version more, every push counted."""
        for g, named in self._params.items():
            for n, p in named.items():
                p.grad = torch.from_numpy(np.ascontiguousarray(grads[g][n], dtype=np.float32))
        self.optimizer.step()
        self.version += 1
        self.updates_applied += pushes

    def count_rejected(self, code: str) -> None:
        """Count a request refused before it became a push (a payload that did not decode)."""
        with self._lock:
            self.rejected[code] += 1

    def counters(self) -> dict:
        with self._lock:
            applied = max(self.updates_applied, 1)
            return {
                "version": self.version,
                "updates_applied": self.updates_applied,
                "updates_rejected": dict(self.rejected),
                "staleness_sum": self.staleness_sum,
                "staleness_mean": self.staleness_sum / applied,
                "staleness_max": self.staleness_max,
                "lr": self.optimizer.param_groups[0]["lr"],
            }

    def bookkeeping(self) -> dict:
        """What a checkpoint keeps besides tensors so a restart refuses what it refused before."""
        with self._lock:
            return {"last_push": dict(self.last_push), "updates_rejected": dict(self.rejected)}

    def restore_bookkeeping(self, saved: dict) -> None:
        with self._lock:
            self.last_push = {str(k): int(v) for k, v in saved.get("last_push", {}).items()}
            self.rejected = Counter({str(k): int(v) for k, v in saved.get("updates_rejected", {}).items()})

    # --- checkpoint state ---------------------------------------------------------------
    def state_tensors(self) -> dict[str, np.ndarray]:
        """Parameters and Adam moments as flat named arrays (for safetensors)."""
        with self._lock:
            out = {}
            for g, named in self._params.items():
                for n, p in named.items():
                    out[f"params/{g}/{n}"] = p.detach().numpy().copy()
                    st = self.optimizer.state.get(p)
                    if st:
                        out[f"adam/{g}/{n}/exp_avg"] = st["exp_avg"].numpy().copy()
                        out[f"adam/{g}/{n}/exp_avg_sq"] = st["exp_avg_sq"].numpy().copy()
                        out[f"adam/{g}/{n}/step"] = np.asarray(float(st["step"]), np.float64)
            return out

    def load_state_tensors(self, tensors: dict[str, np.ndarray], version: int, updates: int) -> None:
        run_dir.check_params(run_dir.params_from_tensors(tensors), self.expected)
        with self._lock:
            with torch.no_grad():
                for g, named in self._params.items():
                    for n, p in named.items():
                        key = f"params/{g}/{n}"
                        p.copy_(torch.from_numpy(np.array(tensors[key], np.float32)))
                        if f"adam/{g}/{n}/exp_avg" in tensors:
                            self.optimizer.state[p] = {
                                "step": torch.tensor(float(tensors[f"adam/{g}/{n}/step"])),
                                "exp_avg": torch.from_numpy(np.array(tensors[f"adam/{g}/{n}/exp_avg"], np.float32)),
                                "exp_avg_sq": torch.from_numpy(np.array(tensors[f"adam/{g}/{n}/exp_avg_sq"],
                                                                        np.float32)),
                            }
            self.version, self.updates_applied = version, updates
            self._snapshot = None


def check_groups_of_arrays(grads) -> None:
    """``check_tensors`` takes maps of arrays; anything else is malformed, not a crash."""
    if not isinstance(grads, dict) or not all(isinstance(t, dict) for t in grads.values()):
        raise WireError("malformed", "gradients must be a map of groups of named arrays")
    for g, tensors in grads.items():
        for n, arr in tensors.items():
            if not isinstance(arr, np.ndarray):
                raise WireError("malformed", f"{g}/{n} is a {type(arr).__name__}, not an array")
