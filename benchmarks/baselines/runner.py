"""One BenchMARL run on one of our environments: its configuration, config.json, the Experiment.

BenchMARL's defaults (benchmarl/conf/experiment/base_experiment.yaml) are sized for a GPU and
3M-frame runs: 6000 frames per batch over 10 envs, 45 minibatch passes of 400 (on-policy) or
1000 optimizer steps per batch (off-policy), 256x256 MLPs, lr 5e-5, evaluation and wandb/csv
loggers. ``CPU_EXPERIMENT`` and ``CPU_MODEL`` replace them for a 2-core machine and budgets of
10^5 to 10^6 env steps; ``--set section.field=VALUE`` (section experiment, algorithm or model)
changes any field on top, and config.json records the values the run used.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import torch
from benchmarl.algorithms import (IddpgConfig, IppoConfig, MaddpgConfig, MappoConfig, QmixConfig,
                                  VdnConfig)
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

import envs

from .metrics import MetricsWriter
from .task import VARYING_TEAMS, A3C2EnvTask

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "qmix": QmixConfig, "vdn": VdnConfig,
              "maddpg": MaddpgConfig, "iddpg": IddpgConfig}

CPU_EXPERIMENT = {
    "sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu",
    "parallel_collection": False,  # the env copies step in this process (they report episodes to the sink)
    "prefer_continuous_actions": False,  # our actions are discrete; only MADDPG/IDDPG take the argmax relaxation
    "lr": 5e-4,  # BenchMARL's 5e-5 is tuned for 3M-frame runs
    # on-policy (MAPPO, IPPO): 1000 frames per batch from 4 env copies, 12 minibatches of 250 (each
    # frame used 3 times, as in BenchMARL's 45 x 400 of 6000)
    "on_policy_collected_frames_per_batch": 1000,
    "on_policy_n_envs_per_worker": 4,
    "on_policy_n_minibatch_iters": 12,
    "on_policy_minibatch_size": 250,
    # off-policy (QMIX, VDN, MADDPG, IDDPG): 600 frames per batch from 4 copies, 100 optimizer steps of
    # 128 (one step per 6 frames, as in BenchMARL's 1000 per 6000)
    "off_policy_collected_frames_per_batch": 600,
    "off_policy_n_envs_per_worker": 4,
    "off_policy_n_optimizer_steps": 100,
    "off_policy_train_batch_size": 128,
    "off_policy_memory_size": 100_000,
    # no evaluation rollouts, no loggers, no checkpoints: metrics.jsonl is written by MetricsWriter
    "evaluation": False,
    "render": False,
    "loggers": [],
    "create_json": False,
    "checkpoint_interval": 0,
    "checkpoint_at_end": False,
}
CPU_MODEL = {"num_cells": [64, 64]}
# Collection (TorchRL's wrapper, about 3 ms a step) dominates and the networks are small: one thread.
TORCH_THREADS = 1
VERSIONS = ("benchmarl", "torchrl", "tensordict", "torch", "torchvision", "pettingzoo", "numpy")


class BaselineError(ValueError):
    """A user error in the run's arguments (one line, exit code 2)."""


@dataclass
class BaselineRun:
    algorithm: str
    """One of ALGORITHMS."""
    env: str
    """An ``envs`` name (``a3c2 envs``)."""
    max_steps: int
    """Env-step budget (BenchMARL's max_n_frames; the last batch may go past it)."""
    seed: int
    out: Path
    env_kwargs: dict = field(default_factory=dict)
    """The environment's constructor arguments (--env-arg)."""
    log_interval: float = 5.0
    """Seconds between metrics lines."""
    overrides: dict = field(default_factory=dict)
    """{"experiment.lr": 1e-3, "algorithm.entropy_coef": 0.01, "model.num_cells": [128, 128], ...}"""


def configs(run: BaselineRun):
    """(experiment, algorithm, model) configurations of the run: BenchMARL's, CPU-sized, overridden."""
    if run.algorithm not in ALGORITHMS:
        raise BaselineError(f"unknown algorithm {run.algorithm!r}; known: {', '.join(ALGORITHMS)}")
    if run.max_steps < 1:
        raise BaselineError(f"--max-steps must be >= 1, got {run.max_steps}")
    experiment = ExperimentConfig.get_from_yaml()
    algorithm = ALGORITHMS[run.algorithm].get_from_yaml()
    model = MlpConfig.get_from_yaml()
    sections = {"experiment": experiment, "algorithm": algorithm, "model": model}
    _assign(experiment, CPU_EXPERIMENT, "experiment")
    _assign(model, CPU_MODEL, "model")
    for key, value in run.overrides.items():
        section, _, name = key.partition(".")
        if section not in sections or not name:
            raise BaselineError(f"--set {key}: name a field as experiment.X, algorithm.X or model.X")
        _assign(sections[section], {name: value}, section)
    experiment.max_n_frames, experiment.max_n_iters = run.max_steps, None
    experiment.save_folder = str(run.out / "benchmarl")
    _fit_batches(experiment, run.max_steps)
    return experiment, algorithm, model


def _assign(config, values: dict, section: str) -> None:
    for name, value in values.items():
        if not hasattr(config, name):
            raise BaselineError(f"--set {section}.{name}: {type(config).__name__} has no field {name!r}")
        setattr(config, name, value)


def _fit_batches(experiment: ExperimentConfig, max_steps: int) -> None:
    """A budget smaller than a batch gets one batch of the budget (a multiple of the env copies)."""
    for kind in ("on_policy", "off_policy"):
        n_envs = getattr(experiment, f"{kind}_n_envs_per_worker")
        frames = getattr(experiment, f"{kind}_collected_frames_per_batch")
        if frames > max_steps:
            setattr(experiment, f"{kind}_collected_frames_per_batch", max(n_envs, max_steps // n_envs * n_envs))
    if experiment.on_policy_minibatch_size > experiment.on_policy_collected_frames_per_batch:
        experiment.on_policy_minibatch_size = experiment.on_policy_collected_frames_per_batch


def config_json(run: BaselineRun, experiment, algorithm, model, continuous_actions: bool) -> dict:
    """config.json: the env as a3c2 records it, the seed under train, and nothing else that differs
    between two seeds of one configuration (``a3c2 plot`` draws those as one curve)."""
    experiment_config = _plain(experiment)
    experiment_config["save_folder"] = "OUT/benchmarl"  # BenchMARL's config.pkl; the path is the run's own
    return {
        "preset": f"benchmarl-{run.algorithm}",
        "env": {"name": run.env, "kwargs": run.env_kwargs},
        "train": {"seed": run.seed, "max_steps": run.max_steps, "log_interval": run.log_interval},
        "benchmarl": {
            "algorithm": run.algorithm,
            "algorithm_config": _plain(algorithm),
            "experiment_config": experiment_config,
            "model": type(model).__name__,
            "model_config": _plain(model),
            "continuous_actions": continuous_actions,
            "pad_team": run.env in VARYING_TEAMS,
            "overrides": run.overrides,
            "torch_threads": TORCH_THREADS,
        },
        "versions": {name: metadata.version(name) for name in VERSIONS},
    }


def _plain(config) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def run_baseline(run: BaselineRun) -> dict:
    """Train, writing OUT/config.json and OUT/metrics.jsonl; returns the last metrics line."""
    experiment_cfg, algorithm_cfg, model_cfg = configs(run)
    torch.set_num_threads(TORCH_THREADS)
    if run.env not in envs.names():
        raise BaselineError(f"unknown environment {run.env!r}; known: {', '.join(envs.names())}")
    (run.out / "benchmarl").mkdir(parents=True, exist_ok=True)
    task = A3C2EnvTask(run.env, {"kwargs": dict(run.env_kwargs)})
    writer = MetricsWriter(run.out, run.log_interval)
    experiment = Experiment(task=task, algorithm_config=algorithm_cfg, model_config=model_cfg,
                            seed=run.seed, config=experiment_cfg, callbacks=[writer])
    config = config_json(run, experiment_cfg, algorithm_cfg, model_cfg, experiment.continuous_actions)
    (run.out / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True))
    task.sink.drain()  # nothing from building the envs counts
    task.sink.agent_steps = 0
    writer.start()
    experiment.run()
    return writer.finish()
