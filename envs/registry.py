"""The one table of environments: name -> where its implementation lives and how to build it.

Every environment has a native backend, a ``BatchedCore`` (numpy vectorization, the default).
The four MPE ports also keep their reference, the adapter over mpe2 (``backend="mpe2"``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

NATIVE, MPE2 = "native", "mpe2"


class UnknownEnvError(ValueError):
    pass


@dataclass(frozen=True)
class EnvEntry:
    name: str
    description: str
    module: str
    core: str  # a BatchedCore class in ``module``: the native backend
    mpe2: str | None = None  # "module:Class" of a ParallelEnv over mpe2: backend "mpe2", the reference

    @property
    def backends(self) -> tuple[str, ...]:
        """The backends by name, the default first."""
        return (NATIVE, MPE2) if self.mpe2 else (NATIVE,)

    @property
    def summary(self) -> str:
        """One line for ``a3c2 envs``: what it is and which backend runs it."""
        if not self.mpe2:
            return f"{self.description} [backend: native]"
        return f"{self.description} [backend: native numpy port; backend='mpe2': the mpe2 adapter]"

    def backend(self, backend: str | None) -> str:
        """The backend to build: the default for None; ValueError (one line) for one it lacks."""
        if backend is None:
            return NATIVE
        if backend not in self.backends:
            raise ValueError(f"{self.name}: unknown backend {backend!r}; its backends are "
                             f"{', '.join(map(repr, self.backends))}")
        return backend

    def load(self, attr: str):
        return getattr(importlib.import_module(self.module), attr)

    def load_mpe2(self):
        module, attr = self.mpe2.split(":")
        return getattr(importlib.import_module(module), attr)


ENTRIES = {
    e.name: e
    for e in [
        EnvEntry("hidden-reward", "POC Hidden Reward: find and gather on a hidden cell", "envs.hidden_reward",
                 core="HiddenRewardCore"),
        EnvEntry("traffic", "POC Traffic Intersection: cars stop or go on a road grid", "envs.traffic",
                 core="TrafficCore"),
        EnvEntry("pursuit", "POC Pursuit: predators capture scripted prey", "envs.pursuit", core="PursuitCore"),
        EnvEntry("navigation", "POC Navigation: cover every beacon", "envs.navigation", core="NavigationCore"),
        EnvEntry("mpe-spread", "MPE Cooperative Navigation (simple_spread)", "envs.mpe_native_spread",
                 core="SpreadCore", mpe2="envs.mpe_spread:SpreadEnv"),
        EnvEntry("mpe-speaker-listener", "MPE Cooperative Communication (simple_speaker_listener)",
                 "envs.mpe_native_speaker_listener", core="SpeakerListenerCore",
                 mpe2="envs.mpe_speaker_listener:SpeakerListenerEnv"),
        EnvEntry("mpe-reference", "MPE Cooperative Reference (simple_reference)", "envs.mpe_native_reference",
                 core="ReferenceCore", mpe2="envs.mpe_reference:ReferenceEnv"),
        EnvEntry("mpe-tag", "MPE Tag: 3 predators against a fixed-policy prey (simple_tag)", "envs.mpe_native_tag",
                 core="TagCore", mpe2="envs.mpe_tag:TagEnv"),
        EnvEntry("mpe-tag-duel", "MPE Tag for self-play: the prey is a trained agent too (simple_tag)",
                 "envs.mpe_native_tag_duel", core="TagDuelCore"),
    ]
}


def entry(name: str) -> EnvEntry:
    try:
        return ENTRIES[name]
    except KeyError:
        raise UnknownEnvError(f"unknown environment {name!r}; known: {', '.join(ENTRIES)} "
                              "(or any PettingZoo ParallelEnv as 'package.module:factory')") from None
