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
from benchmarl.algorithms import IddpgConfig, IppoConfig, MaddpgConfig, MappoConfig, QmixConfig, VdnConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.gru import GruConfig
from benchmarl.models.mlp import MlpConfig

import envs

from .final_eval import evaluate_policy
from .metrics import MetricsWriter, TimeBudgetSpent
from .task import ROUTES, VARYING_TEAMS, A3C2EnvTask, default_route

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "qmix": QmixConfig, "vdn": VdnConfig,
              "maddpg": MaddpgConfig, "iddpg": IddpgConfig}

CPU_EXPERIMENT = {
    "sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu",
    "parallel_collection": False,  # the env copies step in this process (they report episodes to the sink)
    "prefer_continuous_actions": False,  # our actions are discrete; only MADDPG/IDDPG take the argmax relaxation
    "lr": 5e-4,  # BenchMARL's 5e-5 is tuned for 3M-frame runs
    "off_policy_memory_size": 100_000,
    # no evaluation rollouts, no loggers, no checkpoints: metrics.jsonl is written by MetricsWriter
    "evaluation": False,
    "render": False,
    "loggers": [],
    "create_json": False,
    "checkpoint_interval": 0,
    "checkpoint_at_end": False,
}
# How a batch is collected and learned from, per route. BenchMARL's n_minibatch_iters is a number
# of epochs: each frame of a batch is used that many times (its default: 45 epochs of 15
# minibatches of 400 over 6000 frames). An off-policy step samples train_batch_size frames.
LAYOUTS = {
    # One copy per env in a SerialEnv (0.3 to 1 ms of TorchRL per copy and step): small batches.
    "pettingzoo": {
        # on-policy (MAPPO, IPPO): 1000 frames from 4 copies, 12 epochs of 4 minibatches of 250
        "on_policy_collected_frames_per_batch": 1000, "on_policy_n_envs_per_worker": 4,
        "on_policy_n_minibatch_iters": 12, "on_policy_minibatch_size": 250,
        # off-policy (QMIX, VDN, MADDPG, IDDPG): 600 frames from 4 copies, 100 steps of 128 (each
        # frame sampled about 21 times)
        "off_policy_collected_frames_per_batch": 600, "off_policy_n_envs_per_worker": 4,
        "off_policy_n_optimizer_steps": 100, "off_policy_train_batch_size": 128,
    },
    # B copies in one numpy step: collection costs little, and a learner step costs about the same
    # at 3200 frames as at 250 on a CPU, so the same uses of each frame come in fewer, larger steps.
    "batched": {
        # on-policy: 6400 frames from 64 copies, 12 epochs of 2 minibatches of 3200 (each frame used
        # 12 times, as in the serial layout)
        "on_policy_collected_frames_per_batch": 6400, "on_policy_n_envs_per_worker": 64,
        "on_policy_n_minibatch_iters": 12, "on_policy_minibatch_size": 3200,
        # off-policy: 6400 frames from 64 copies, 133 steps of 1024 (each frame sampled about 21
        # times, as in the serial layout)
        "off_policy_collected_frames_per_batch": 6400, "off_policy_n_envs_per_worker": 64,
        "off_policy_n_optimizer_steps": 133, "off_policy_train_batch_size": 1024,
    },
}
CPU_MODEL = {"num_cells": [64, 64]}
# The recurrent model (the paper's baselines had a recurrent layer): a GRU of 64, then an MLP of 64.
CPU_GRU = {"hidden_size": 64, "n_layers": 1, "mlp_num_cells": [64]}
MODELS = {"mlp": (MlpConfig, CPU_MODEL), "gru": (GruConfig, CPU_GRU)}
# Collection is numpy (batched) or TorchRL's wrapper (serial) and the networks are small: one thread.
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
    max_time: float = 0.0
    """Seconds of training after which the run stops at the end of a batch (0: none); timing.json
    then says ``"cut": true``."""
    model: str = "mlp"
    """One of MODELS: "mlp", or "gru" (a recurrent layer before the MLP)."""
    route: str | None = None
    """How BenchMARL steps the env (task.py): "batched" (default where the env has a native core)
    or "pettingzoo"."""
    eval_episodes: int = 0
    """Episodes of the trained policy without exploration after training (final_eval.py), written
    to OUT/eval.json (0: none)."""

    @property
    def chosen_route(self) -> str:
        return self.route or default_route(self.env, self.env_kwargs)


def configs(run: BaselineRun):
    """(experiment, algorithm, model) configurations of the run: BenchMARL's, CPU-sized, overridden."""
    if run.algorithm not in ALGORITHMS:
        raise BaselineError(f"unknown algorithm {run.algorithm!r}; known: {', '.join(ALGORITHMS)}")
    if run.max_steps < 1:
        raise BaselineError(f"--max-steps must be >= 1, got {run.max_steps}")
    if run.eval_episodes < 0:
        raise BaselineError(f"--eval-episodes must be >= 0, got {run.eval_episodes}")
    if run.max_time < 0:
        raise BaselineError(f"--max-time must be >= 0, got {run.max_time}")
    if run.model not in MODELS:
        raise BaselineError(f"unknown model {run.model!r}; known: {', '.join(MODELS)}")
    if run.route is not None and run.route not in ROUTES:
        raise BaselineError(f"unknown route {run.route!r}; known: {', '.join(ROUTES)}")
    experiment = ExperimentConfig.get_from_yaml()
    algorithm = ALGORITHMS[run.algorithm].get_from_yaml()
    model_class, model_values = MODELS[run.model]
    model = model_class.get_from_yaml()
    sections = {"experiment": experiment, "algorithm": algorithm, "model": model}
    _assign(experiment, CPU_EXPERIMENT | LAYOUTS[run.chosen_route], "experiment")
    _assign(model, model_values, "model")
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
        "preset": f"benchmarl-{run.algorithm}" + ("" if run.model == "mlp" else f"-{run.model}"),
        "env": {"name": run.env, "kwargs": run.env_kwargs},
        "train": {"seed": run.seed, "max_steps": run.max_steps, "max_time": run.max_time,
                  "log_interval": run.log_interval},
        "benchmarl": {
            "algorithm": run.algorithm,
            "algorithm_config": _plain(algorithm),
            "experiment_config": experiment_config,
            "model": type(model).__name__,
            "model_config": _plain(model),
            "continuous_actions": continuous_actions,
            "pad_team": run.env in VARYING_TEAMS,
            "route": run.chosen_route,
            "overrides": run.overrides,
            "torch_threads": TORCH_THREADS,
        },
        "versions": {name: metadata.version(name) for name in VERSIONS},
    }


def _plain(config) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def build_experiment(run: BaselineRun, callbacks=()) -> Experiment:
    """The run's BenchMARL Experiment on its A3C2EnvTask, not yet run."""
    experiment_cfg, algorithm_cfg, model_cfg = configs(run)
    torch.set_num_threads(TORCH_THREADS)
    if run.env not in envs.names():
        raise BaselineError(f"unknown environment {run.env!r}; known: {', '.join(envs.names())}")
    (run.out / "benchmarl").mkdir(parents=True, exist_ok=True)
    task = A3C2EnvTask(run.env, {"kwargs": dict(run.env_kwargs), "route": run.chosen_route})
    return Experiment(task=task, algorithm_config=algorithm_cfg, model_config=model_cfg,
                      seed=run.seed, config=experiment_cfg, callbacks=list(callbacks))


def run_baseline(run: BaselineRun) -> dict:
    """Train, writing OUT/config.json and OUT/metrics.jsonl (and OUT/eval.json with
    ``eval_episodes``); returns the last metrics line."""
    writer = MetricsWriter(run.out, run.log_interval, run.max_time)
    experiment = build_experiment(run, [writer])
    task = experiment.task
    config = config_json(run, experiment.config, experiment.algorithm_config, experiment.model_config,
                         experiment.continuous_actions)
    (run.out / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True))
    task.sink.drain()  # nothing from building the envs counts
    task.sink.agent_steps = 0
    writer.start()
    try:
        experiment.run()
        cut = False
    except TimeBudgetSpent:
        print(f"stopped after --max-time {run.max_time:g} s, short of --max-steps {run.max_steps}", flush=True)
        cut = True
    last = writer.finish(cut=cut)  # timing.json: the training alone
    if run.eval_episodes:
        result = evaluate_policy(experiment, run.eval_episodes)
        (run.out / "eval.json").write_text(json.dumps(result, indent=2))
        print(f"final evaluation without exploration: return {result['return_mean']:.3f} over "
              f"{result['episodes']} episodes", flush=True)
    return last
