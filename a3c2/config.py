"""The one configuration tree of a run: checked once, saved as JSON with the run, sent to workers.

Presets (``presets.toml``, one per row of the paper's Table 1) fill it; any flag overrides a
preset value. ``Config.check()`` is the single place where a bad value becomes a ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path


class ConfigError(ValueError):
    """A configuration value a user set is invalid (shown as one line, exit code 2)."""


@dataclass
class EnvConfig:
    name: str = "hidden-reward"
    """environment name from the registry (``a3c2 envs``), or ``"package.module:factory"``: any
    importable callable returning a PettingZoo ParallelEnv (``envs.imported``)"""
    kwargs: dict = field(default_factory=dict)
    """constructor arguments of the environment (sizes, limits)"""


@dataclass
class ModelConfig:
    size_x: int = 2
    """layer-size modifier x: actor/critic hidden 20x and 10x units, communication hidden 10x"""
    comm_channels: int = 20
    """CC, the length of a message; 0 is independent A3C (no communication)"""
    message: str = "tanh"
    """message activation: tanh (continuous in [-1, 1]) or binary (sign, straight-through gradient)"""
    sharing: str = "role"
    """parameter groups: role (agents of one role share networks) or agent (one group per agent)"""
    centralized_critic: bool = False
    """train the critic on the global state V(state) instead of V(o) (beyond the paper)"""
    actor_gru: bool = False
    """a GRU layer in the actor, carried across steps of an episode (beyond the paper)"""


@dataclass
class ChannelConfig:
    topology: str = "broadcast"
    """who hears whom: broadcast (all), local (the environment's graph), unicast (agent i -> i+1)"""
    per_receiver: bool = False
    """each sender emits a distinct message for every receiver (instead of one message to all)"""
    receive: str = "slots"
    """receiver input: slots (one per possible sender), roles (one per neighbour role the
    environment's graph names, e.g. traffic's car before, car after and crossing car), sum or mean
    of what was received"""
    p_loss: float = 0.0
    """probability that a message is dropped (the receiver gets rc_initial)"""
    noise: float = 0.0
    """standard deviation of Gaussian noise added to delivered message content"""
    noise_mode: str = "sender"
    """sender (the paper's): one N(0, sigma) draw per sender and step, added to all its channels
    and heard alike by every receiver; independent: a draw per receiver, sender and channel"""
    p_jumble: float = 0.0
    """probability that a delivered message is replaced by the sum of the receiver's messages
    (per slot or per receiver: ``jumble_mode``)"""
    jumble: str = "sum"
    """what a jumbled slot gets: the sum or mean of the receiver's delivered messages"""
    jumble_mode: str = "slot"
    """slot (the paper's): a coin per delivered slot; receiver: one coin per receiver for all its slots"""
    rc_initial: float = 0.0
    """value of every entry of a message that was not received"""


@dataclass
class TrainConfig:
    gamma: float = 0.95
    """discount factor"""
    lr: float = 1e-4
    """Adam learning rate eta (default betas)"""
    entropy_beta: float = 0.01
    """entropy weight beta"""
    value_coef: float = 0.5
    """weight of the value loss"""
    max_grad_norm: float = 5.0
    """global gradient-norm clip of one push"""
    t_max: int = 25
    """steps per update"""
    workers: int = 1
    """worker loops (threads in-process, processes in distributed training)"""
    envs_per_worker: int = 64
    """B, vectorized environment copies per worker"""
    max_steps: int = 2_000_000
    """stop after this many env steps (all workers together)"""
    max_time: float = 0.0
    """stop after this many seconds (0: no limit)"""
    seed: int = 0
    """base seed of every random stream (a3c2/seeding.py: worker k uses seed + 1000 (k + 1))"""
    log_interval: float = 5.0
    """seconds between metrics lines"""
    checkpoint_interval: int = 500
    """updates between checkpoints"""
    max_staleness: int = 1000
    """pushes computed on parameters older than this many versions are refused"""
    overlap_push: bool = True
    """worker processes send each push while the next rollout runs (hides the round trip, one
    more version of staleness); the in-process trainer never does: there the server core would
    compete with the rollout for the interpreter lock"""


@dataclass
class Config:
    preset: str = "hidden-reward"
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def check(self) -> "Config":
        m, c, t = self.model, self.channel, self.train
        _one_of("message", m.message, ("tanh", "binary"))
        _one_of("sharing", m.sharing, ("role", "agent"))
        _one_of("topology", c.topology, ("broadcast", "local", "unicast"))
        _one_of("receive", c.receive, ("slots", "roles", "sum", "mean"))
        _one_of("jumble", c.jumble, ("sum", "mean"))
        _one_of("noise_mode", c.noise_mode, ("sender", "independent"))
        _one_of("jumble_mode", c.jumble_mode, ("slot", "receiver"))
        if m.comm_channels < 0:
            raise ConfigError(f"--comm-channels must be >= 0, got {m.comm_channels}")
        if m.size_x < 1:
            raise ConfigError(f"size_x must be >= 1, got {m.size_x}")
        for name in ("p_loss", "p_jumble"):
            p = getattr(c, name)
            if not 0.0 <= p <= 1.0:
                raise ConfigError(f"--{name.replace('_', '-')} must be a probability in [0, 1], got {p}")
        if c.noise < 0:
            raise ConfigError(f"--noise must be >= 0, got {c.noise}")
        if c.per_receiver and c.receive != "slots":
            raise ConfigError("per-receiver messages need receive=slots")
        if c.receive == "roles" and c.topology != "local":
            raise ConfigError("receive=roles needs topology=local: the roles come from the environment's graph")
        if not 0.0 <= t.gamma <= 1.0:
            raise ConfigError(f"gamma must be in [0, 1], got {t.gamma}")
        for name in ("lr", "t_max", "workers", "envs_per_worker", "max_steps"):
            if getattr(t, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(t, name)}")
        if t.max_time < 0 or t.max_grad_norm <= 0 or t.entropy_beta < 0:
            raise ConfigError("max_time and entropy_beta must be >= 0, max_grad_norm > 0")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> "Config":
        try:
            return cls(
                preset=data["preset"],
                env=EnvConfig(**data["env"]),
                model=ModelConfig(**data["model"]),
                channel=ChannelConfig(**data["channel"]),
                train=TrainConfig(**data["train"]),
            )
        except (KeyError, TypeError) as e:
            raise ConfigError(f"not a valid a3c2 config: {e}") from None


def _one_of(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ConfigError(f"{name} must be one of {', '.join(allowed)}; got {value!r}")


def load_presets() -> dict[str, dict]:
    text = (Path(__file__).parent / "presets.toml").read_text()
    return tomllib.loads(text)


# The row that configures an environment given by --env without a preset: values that learn
# across the POC suite. It names no environment of its own, so it is not one of preset_names().
GENERIC_PRESET = "generic"


def preset_names() -> list[str]:
    """The presets that name their environment (Table 1's rows); not the generic row."""
    return [name for name, row in load_presets().items() if "env" in row]


# Keys of a preset row and where they go in the tree.
_PRESET_FIELDS = {
    "gamma": ("train", "gamma"), "lr": ("train", "lr"), "workers": ("train", "workers"),
    "comm_channels": ("model", "comm_channels"), "size_x": ("model", "size_x"),
    "topology": ("channel", "topology"), "receive": ("channel", "receive"),
    "t_max": ("train", "t_max"), "envs_per_worker": ("train", "envs_per_worker"),
    "max_steps": ("train", "max_steps"), "max_time": ("train", "max_time"),
    "entropy_beta": ("train", "entropy_beta"),
}
# Keys that describe a preset and configure nothing: Table 1's team size (the environment's own
# size decides), the paper's values (applied only with ``paper=True``) and the measured result.
_PRESET_NOTES = ("agents", "paper", "expected")


def preset_row(name: str) -> dict:
    """The preset's row as written in presets.toml (notes included)."""
    presets = load_presets()
    if name not in presets:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(presets)}")
    return dict(presets[name])


def config_from_preset(name: str | None, overrides: dict | None = None, paper: bool = False,
                       env: str | None = None) -> Config:
    """The preset's config with ``overrides`` ({"train.lr": 1e-3, ...}) applied; not yet checked.

    ``paper=True`` replaces the trainer's values by Table 1's (the row's ``paper`` table).
    ``env`` (a registry name or ``"package.module:factory"``) trains the preset's values on that
    environment instead of the preset's own (whose ``env_kwargs`` are then dropped: they are that
    environment's); ``name=None`` with an ``env`` is the generic row.
    """
    if name is None and env is None:
        raise ConfigError("give --preset NAME (`a3c2 presets`) or --env package.module:factory (or both)")
    name = GENERIC_PRESET if name is None else name
    row = preset_row(name)
    own_env, own_kwargs = row.pop("env", None), dict(row.pop("env_kwargs", {}))
    if env is None and own_env is None:
        raise ConfigError(f"preset {name!r} names no environment; give --env package.module:factory")
    cfg = Config(preset=name, env=EnvConfig(name=own_env, kwargs=own_kwargs) if env is None else EnvConfig(name=env))
    if paper:
        row.update(row.get("paper", {}))
    for key, value in row.items():
        if key in _PRESET_NOTES:
            continue
        section, attr = _PRESET_FIELDS[key]
        setattr(getattr(cfg, section), attr, value)
    for dotted, value in (overrides or {}).items():
        set_field(cfg, dotted, value)
    return cfg


def set_field(cfg: Config, dotted: str, value) -> None:
    section, attr = dotted.split(".")
    target = getattr(cfg, section)
    if not hasattr(target, attr):
        raise ConfigError(f"unknown config field {dotted}")
    setattr(target, attr, value)


def channel_overrides(cfg: Config, p_loss, noise, p_jumble) -> Config:
    """Apply evaluation-time channel overrides to a loaded config."""
    if p_loss is not None:
        cfg.channel.p_loss = p_loss
    if noise is not None:
        cfg.channel.noise = noise
    if p_jumble is not None:
        cfg.channel.p_jumble = p_jumble
    return cfg.check()
