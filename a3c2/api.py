"""A3C2 from Python: configure, train, evaluate and act on any PettingZoo ParallelEnv (docs/OWN_ENV.md:
an example that runs as written, and how ``env`` is recorded)."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import envs
from a3c2.algo.credit_teams import hearing_mask, warn_about_teams
from a3c2.algo.env_shape import EnvShape
from a3c2.config import Config, ConfigError, channel_overrides, config_from_preset, section_of, set_field
from a3c2.run.directory import load_run, prepare_run_dir, require_new
from a3c2.run.trained_team import team_from_run
from a3c2.runners.local_training import run_in_process
from a3c2.tools.evaluation import evaluate as _evaluate
from a3c2.tools.live_policy import TeamPolicy
from envs import imported

__all__ = ["make_config", "train", "evaluate", "load_policy", "env_path", "TeamPolicy"]

def env_path(env) -> str:
    """The name a run records ``env`` by: a path as given; a callable by its import path where it
    has one (``importable_path``), else by a name for this process only
    (``envs.imported.in_process_name``: a lambda or a ``functools.partial`` trains in threads and
    evaluates here, but worker processes and a later ``a3c2 eval`` cannot build it)."""
    if isinstance(env, str):
        return env
    if not callable(env):
        raise ConfigError(f"env must be 'package.module:factory' or a callable that returns a PettingZoo "
                          f"ParallelEnv, got {type(env).__name__} {env!r:.40}")
    return importable_path(env) or imported.in_process_name(env)


def importable_path(factory) -> str | None:
    """``"module:name"`` that imports as ``factory`` itself, or None. Its own module and name first;
    else a loaded module that binds it, because PettingZoo's ``parallel_env`` is a closure made in
    pettingzoo.utils.conversions that only the env's module (mpe2.simple_crypto_v3) names. Of
    several such modules the shortest name wins, one the running script (__main__) binds last."""
    module, qualname = getattr(factory, "__module__", None), getattr(factory, "__qualname__", None)
    if module and qualname and "<" not in qualname and _imports_as(f"{module}{imported.SEPARATOR}{qualname}", factory):
        return f"{module}{imported.SEPARATOR}{qualname}"
    found = [(name == "__main__", name.count("."), name, attr)
             for name, mod in list(sys.modules.items()) if isinstance(mod, types.ModuleType)
             for attr, value in list(getattr(mod, "__dict__", {}).items()) if value is factory]
    return f"{min(found)[2]}{imported.SEPARATOR}{min(found)[3]}" if found else None


def _imports_as(path: str, factory) -> bool:
    try:
        return imported.load_factory(path) is factory
    except envs.EnvSpecError:
        return False


def make_config(env=None, preset: str | None = None, env_kwargs: dict | None = None, paper: bool = False,
                **fields) -> Config:
    """The checked config of a run: the preset's values (``a3c2 presets``), or the generic row of
    presets.toml for ``env`` without a preset, on ``env`` where given (``"package.module:factory"``
    or a callable that returns a ParallelEnv: ``env_path`` says how it is recorded), with ``env_kwargs`` for its
    factory and any config field by name on top (``comm_channels=0``, ``max_steps=...``,
    ``lr=...``, ``p_loss=...``, ``teams={"good": ["alice_0", "bob_0"]}``: the fields of
    ``a3c2.config``). The environment is built and checked once; a bad one is an
    ``envs.EnvSpecError``, a bad value a ``ConfigError``; what to know about its teams is printed
    on stderr (``a3c2.algo.credit_teams.warn_about_teams``)."""
    cfg = config_from_preset(preset, paper=paper, env=None if env is None else env_path(env))
    cfg.env.kwargs.update(env_kwargs or {})
    for name, value in fields.items():  # every config field by its own name: comm_channels, lr, ...
        set_field(cfg, f"{section_of(name)}.{name}", value)
    cfg.check()
    EnvShape.probe(cfg)
    warn_about_teams(cfg)
    return cfg


def train(cfg: Config, out=None, processes: bool = False, progress: bool = False) -> dict:
    """Train to the config's step or time limit; returns the last metrics line, with
    ``stop_reason`` (why it stopped: ``a3c2/run/budget.py``). ``out`` (a new or
    empty directory) receives what ``a3c2 train`` writes: config.json, metrics, checkpoint.

    ``processes=False``: the server core and ``cfg.train.workers`` worker loops as threads of this
    process (``a3c2 train --in-process``; ``out`` may be None: nothing is kept). ``True``: one
    ``a3c2 server`` and the workers as processes on loopback, as ``a3c2 train`` runs them."""
    out = None if out is None else Path(out)
    if not processes:
        if out is not None:
            prepare_run_dir(out, cfg)
        return run_in_process(cfg, out, progress)
    from a3c2.runners.process_training import run_processes

    if out is None:
        raise ConfigError("training with processes needs an out directory (the server's)")
    if cfg.env.name.startswith(f"__main__{imported.SEPARATOR}"):
        raise ConfigError(f"{cfg.env.name}: worker processes cannot import a factory of the running script "
                          "(__main__); put it in a module and give 'package.module:factory'")
    if imported.is_in_process(cfg.env.name):
        raise ConfigError(f"{cfg.env.name}: worker processes cannot build a callable that has no import path "
                          "(a lambda, a partial, a closure); give make_config 'package.module:factory', a "
                          "module-level function or class, with env_kwargs for its arguments")
    require_new(out, "choose a new out directory")
    return run_processes(cfg, out, progress)


def evaluate(run_dir, episodes: int = 100, seed: int = 12345, greedy: bool = True, p_loss: float | None = None,
             noise: float | None = None, p_jumble: float | None = None) -> dict:
    """``a3c2 eval RUN_DIR --json``: mean/std return, length and env metrics over ``episodes``
    (every env copy contributing equally), with the run's channel settings unless overridden."""
    cfg, team, meta = _load(run_dir, p_loss, noise, p_jumble)
    return {**_evaluate(cfg, team, episodes, seed, greedy), "checkpoint_version": meta.get("version")}


def load_policy(run_dir, greedy: bool = True, seed: int = 0, p_loss: float | None = None,
                noise: float | None = None, p_jumble: float | None = None) -> TeamPolicy:
    """The trained team of ``run_dir`` acting in one environment: ``policy.act(obs) -> actions``,
    ``policy.reset()`` at each episode start (see ``a3c2.tools.live_policy``)."""
    cfg, team, _ = _load(run_dir, p_loss, noise, p_jumble)
    shape = EnvShape.probe(cfg)
    return TeamPolicy(cfg, team, shape, greedy=greedy, seed=seed, hearing=hearing_mask(cfg, shape.teams(cfg)))


def _load(run_dir, p_loss, noise, p_jumble):
    cfg, params, meta = load_run(Path(run_dir))
    cfg = channel_overrides(cfg, p_loss, noise, p_jumble)
    team, _ = team_from_run(cfg, params, meta)
    return cfg, team, meta
