"""Load a trained team (config + parameters) from a run directory, checking it fits the env."""

from __future__ import annotations

import json
from pathlib import Path

from a3c2.checkpoint import CheckpointError, load_checkpoint
from a3c2.config import Config, ConfigError
from a3c2.team import Team
from a3c2.team_builder import EnvShape, build_team

CHECKPOINT_DIR = "checkpoint"
CONFIG_FILE = "config.json"


def params_from_tensors(tensors: dict) -> dict[str, dict]:
    """{"params/<group>/<name>": array} -> {group: {name: array}}."""
    out: dict[str, dict] = {}
    for key, value in tensors.items():
        kind, _, rest = key.partition("/")
        if kind == "params":
            group, _, name = rest.partition("/")
            out.setdefault(group, {})[name] = value
    return out


def load_run(run_dir: Path) -> tuple[Config, dict, dict]:
    """(config, parameter arrays by group, checkpoint meta) of a run directory."""
    run_dir = Path(run_dir)
    if not (run_dir / CONFIG_FILE).is_file():
        raise ConfigError(f"{run_dir} is not a run directory (no {CONFIG_FILE})")
    cfg = Config.from_dict(json.loads((run_dir / CONFIG_FILE).read_text()))
    try:
        tensors, meta = load_checkpoint(run_dir / CHECKPOINT_DIR)
    except CheckpointError as e:
        raise ConfigError(str(e)) from None
    return cfg, params_from_tensors(tensors), meta


def team_from_run(cfg: Config, params: dict, meta: dict) -> tuple[Team, EnvShape]:
    """Build the team for ``cfg`` and load ``params``; a checkpoint of another env/shape is an error."""
    shape = EnvShape.probe(cfg)
    if meta.get("env") not in (None, cfg.env.name):
        raise ConfigError(f"checkpoint was trained on {meta.get('env')!r}, config says {cfg.env.name!r}")
    team = build_team(cfg, shape, seed=0)
    expected = team.shapes()
    if set(params) != set(expected):
        raise ConfigError(f"checkpoint groups {sorted(params)} do not match the team's {sorted(expected)}")
    for g, tensors in expected.items():
        for n, (shp, _) in tensors.items():
            got = params[g].get(n)
            if got is None or tuple(got.shape) != tuple(shp):
                have = None if got is None else tuple(got.shape)
                raise ConfigError(f"checkpoint tensor {g}/{n} has shape {have}, the network needs {tuple(shp)}")
    team.load_param_arrays(params)
    return team, shape
