"""Training flags shared by ``a3c2 train`` and ``a3c2 server``: each one overrides a preset value."""

from __future__ import annotations

import json

import click

from a3c2.config import Config, ConfigError, config_from_preset, set_field

# flag -> (config field, click type, help)
TRAINING_FLAGS = [
    ("--comm-channels", "model.comm_channels", int, "CC, message length (0: independent A3C)"),
    ("--size-x", "model.size_x", int, "layer-size modifier x of Table 1"),
    ("--message", "model.message", click.Choice(["tanh", "binary"]), "message activation"),
    ("--sharing", "model.sharing", click.Choice(["role", "agent"]), "networks shared per role or per agent"),
    ("--workers", "train.workers", int, "worker loops"),
    ("--envs-per-worker", "train.envs_per_worker", int, "B, vectorized env copies per worker"),
    ("--max-steps", "train.max_steps", int, "stop after this many env steps"),
    ("--max-time", "train.max_time", float, "stop after this many seconds"),
    ("--seed", "train.seed", int, "base seed"),
    ("--lr", "train.lr", float, "Adam learning rate eta"),
    ("--gamma", "train.gamma", float, "discount factor"),
    ("--t-max", "train.t_max", int, "steps per update"),
    ("--entropy-beta", "train.entropy_beta", float, "entropy weight beta"),
    ("--max-grad-norm", "train.max_grad_norm", float, "gradient-norm clip"),
    ("--log-interval", "train.log_interval", float, "seconds between metrics lines"),
    ("--checkpoint-interval", "train.checkpoint_interval", int, "updates between checkpoints"),
    ("--max-staleness", "train.max_staleness", int, "refuse gradients this many versions old"),
    ("--topology", "channel.topology", click.Choice(["broadcast", "local", "unicast"]), "who hears whom"),
    ("--receive", "channel.receive", click.Choice(["slots", "roles", "sum", "mean"]),
     "receiver input: a slot per sender, a slot per neighbour role (traffic), or the sum/mean"),
    ("--p-loss", "channel.p_loss", float, "message loss probability"),
    ("--noise", "channel.noise", float, "Gaussian noise sigma on messages"),
    ("--noise-mode", "channel.noise_mode", click.Choice(["sender", "independent"]),
     "sender (the paper's): one offset per sender on all its channels; independent: per receiver and channel"),
    ("--p-jumble", "channel.p_jumble", float, "probability a delivered message is replaced by the sum of all received"),
    ("--jumble-mode", "channel.jumble_mode", click.Choice(["slot", "receiver"]),
     "slot (the paper's): a coin per delivered message; receiver: one coin for all of a receiver's slots"),
]
BOOLEAN_FLAGS = [
    ("--per-receiver/--one-message", "channel.per_receiver", "a distinct message per receiver"),
    ("--centralized-critic/--local-critic", "model.centralized_critic", "critic on the global state"),
    ("--actor-gru/--no-actor-gru", "model.actor_gru", "a GRU layer in the actor"),
    ("--overlap-push/--no-overlap-push", "train.overlap_push", "push while the next rollout runs"),
]


def _param_name(flag: str) -> str:
    return flag.split("/")[0].lstrip("-").replace("-", "_")


def training_options(fn):
    """Decorate a click command with --preset, --env-arg and every training flag."""
    for flag, _, typ, help_ in reversed(TRAINING_FLAGS):
        fn = click.option(flag, type=typ, default=None, help=help_)(fn)
    for flag, _, help_ in reversed(BOOLEAN_FLAGS):
        fn = click.option(flag, default=None, help=help_)(fn)
    fn = click.option("--env-arg", "env_args", multiple=True, metavar="KEY=VALUE",
                      help="environment constructor argument (JSON value), repeatable")(fn)
    fn = click.option("--paper", is_flag=True, default=False,
                      help="Table 1's values as the paper ran them (its lr, gamma and N workers of one env each)")(fn)
    fn = click.option("--env", "env_name", default=None, metavar="PACKAGE.MODULE:FACTORY",
                      help="train on any PettingZoo ParallelEnv that this importable callable returns "
                           "(with --preset: that preset's values; without: the generic row of presets.toml)")(fn)
    fn = click.option("--preset", default=None,
                      help="a row of the paper's Table 1 (`a3c2 presets`); optional with --env")(fn)
    return fn


def config_from_options(preset: str | None, env_args, options: dict, env: str | None = None) -> Config:
    """The checked config: preset (Table 1's values with --paper) or the generic row for --env,
    on --env's environment where given, then every flag that was given."""
    return apply_options(config_from_preset(preset, paper=bool(options.get("paper")), env=env), env_args, options)


def apply_options(cfg: Config, env_args, options: dict) -> Config:
    """``cfg`` with every flag that was given (and each --env-arg) on top, checked."""
    for flag, field, *_ in TRAINING_FLAGS + BOOLEAN_FLAGS:
        value = options.get(_param_name(flag))
        if value is not None:
            set_field(cfg, field, value)
    for item in env_args:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--env-arg needs KEY=VALUE, got {item!r}")
        try:
            cfg.env.kwargs[key] = json.loads(raw)
        except json.JSONDecodeError:
            cfg.env.kwargs[key] = raw
    return cfg.check()
