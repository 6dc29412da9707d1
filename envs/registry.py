"""The one table of environments: name -> where its implementation lives and how to build it."""

from __future__ import annotations

import importlib
from dataclasses import dataclass


class UnknownEnvError(ValueError):
    pass


@dataclass(frozen=True)
class EnvEntry:
    name: str
    summary: str
    module: str
    core: str | None = None  # a BatchedCore class: native numpy vectorization
    parallel: str | None = None  # a ParallelEnv class: vectorized by the generic wrapper

    def load(self, attr: str):
        return getattr(importlib.import_module(self.module), attr)


ENTRIES = {
    e.name: e
    for e in [
        EnvEntry("hidden-reward", "POC Hidden Reward: find and gather on a hidden cell", "envs.hidden_reward",
                 core="HiddenRewardCore"),
        EnvEntry("traffic", "POC Traffic Intersection: cars stop or go on a road grid", "envs.traffic",
                 core="TrafficCore"),
        EnvEntry("pursuit", "POC Pursuit: predators capture scripted prey", "envs.pursuit", core="PursuitCore"),
        EnvEntry("navigation", "POC Navigation: cover every beacon", "envs.navigation", core="NavigationCore"),
        EnvEntry("mpe-spread", "MPE Cooperative Navigation (simple_spread)", "envs.mpe_spread",
                 parallel="SpreadEnv"),
        EnvEntry("mpe-speaker-listener", "MPE Cooperative Communication (simple_speaker_listener)",
                 "envs.mpe_speaker_listener", parallel="SpeakerListenerEnv"),
        EnvEntry("mpe-reference", "MPE Cooperative Reference (simple_reference)", "envs.mpe_reference",
                 parallel="ReferenceEnv"),
        EnvEntry("mpe-tag", "MPE Tag: 3 predators against a fixed-policy prey (simple_tag)", "envs.mpe_tag",
                 parallel="TagEnv"),
    ]
}


def entry(name: str) -> EnvEntry:
    try:
        return ENTRIES[name]
    except KeyError:
        raise UnknownEnvError(f"unknown environment {name!r}; known: {', '.join(ENTRIES)}") from None
