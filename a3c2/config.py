"""The one configuration tree of a run: checked once, saved as JSON with the run, sent to workers,
and the source of the command line's flags (docs/INTERNALS.md, "a3c2/config.py")."""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from envs.contract import agent_kind


class ConfigError(ValueError):
    """A configuration value a user set is invalid (shown as one line, exit code 2)."""


def flag(name: str | None, default, milliseconds: bool = False):
    """A field whose command-line flag is not ``--field-name`` (a boolean's ``--on/--off`` pair),
    or None for a field that is no flag; ``milliseconds``: the flag takes them, the field holds seconds."""
    return field(default=default, metadata={"flag": name, "milliseconds": milliseconds})


_NAME = re.compile(r"[A-Za-z0-9_-]+")


def team_table(specs) -> dict[str, list[str]]:
    """Teams as the config holds them, {name: [agent names]}, from ``--team`` values ("a,b" or
    "NAME=a,b") or lists of names. Unnamed, a team is its one agent's name, else its agents' shared
    kind (agent_0,agent_1 -> agent), else their names joined by "-" (in a name's characters)."""
    table: dict[str, list[str]] = {}
    for spec in specs:
        name, members = _team_spec(spec)
        if not members or not all(members):
            raise ConfigError(f"--team needs agent names separated by commas, got {spec!r}")
        if name is None:
            name = _team_name(members)
            name = name if name not in table else _joined(members)
        elif not _NAME.fullmatch(name):
            raise ConfigError(f"--team {spec!r}: a team's name takes letters, digits, '_' and '-'")
        if name in table:
            raise ConfigError(f"--team {spec!r}: there is already a team named {name!r}")
        table[name] = members
    return table


def checked_teams(teams) -> dict[str, list[str]]:
    """``teams`` as {name: [agent names]} (a list is read as ``team_table`` reads it), each agent in
    one team at most; which names the env has is checked where the env is built (a3c2/algo/credit_teams.py)."""
    if not isinstance(teams, dict):
        teams = team_table(teams)
    table = {}
    for name, members in teams.items():
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ConfigError(f"team name {name!r}: a team's name takes letters, digits, '_' and '-'")
        if isinstance(members, str) or not members or not all(isinstance(a, str) and a for a in members):
            raise ConfigError(f"team {name!r} must list agent names, got {members!r}")
        table[name] = list(members)
    named = [a for members in table.values() for a in members]
    if twice := sorted({a for a in named if named.count(a) > 1}):
        raise ConfigError(f"--team: {', '.join(twice)} in two teams; an agent is in one team at most")
    return table


def _team_spec(spec) -> tuple[str | None, list[str]]:
    if not isinstance(spec, str):
        return None, [str(a).strip() for a in spec]
    name, sep, rest = spec.partition("=")
    return (name.strip(), _names(rest)) if sep else (None, _names(spec))


def _names(text: str) -> list[str]:
    return [a.strip() for a in text.split(",")]


def _team_name(members: list[str]) -> str:
    kinds = {agent_kind(a) for a in members}
    if len(members) == 1:
        return _joined(members)
    return kinds.pop() if len(kinds) == 1 else _joined(members)


def _joined(members: list[str]) -> str:
    return "-".join(re.sub(r"[^A-Za-z0-9_-]", "_", a) for a in members)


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
    message: Literal["tanh", "binary"] = "tanh"
    """message activation: tanh (continuous in [-1, 1]) or binary (sign, straight-through gradient)"""
    sharing: Literal["role", "agent"] = "role"
    """parameter groups: role (agents of one role share networks) or agent (one group per agent)"""
    centralized_critic: bool = flag("--centralized-critic/--local-critic", False)
    """train the critic on the global state V(state) instead of V(o) (beyond the paper)"""
    critic_hears: bool = flag("--critic-hears/--critic-deaf", False)
    """the critic also reads the messages the agent received, V(rc, o) (beyond the paper): what the
    agent knows, where V(o) cannot tell that a teammate found something. The messages enter as
    recorded, so the value loss does not train the senders; only the listeners' policy loss does"""
    actor_gru: bool = False
    """a GRU layer in the actor, carried across steps of an episode (beyond the paper)"""
    critic_memory: bool = flag("--critic-memory/--critic-no-memory", False)
    """with a GRU actor, the critic also reads the actor's GRU state entering the step, V(h_{t-1}, o)
    (beyond the paper): the value of a phase the observation cannot show (a teammate's find heard
    earlier). The state enters detached, so the value loss does not train the actor's memory. A
    feed-forward actor has no state, and the flag then changes nothing"""
    rc_weights: Literal["glorot", "zero"] = "glorot"
    """the actor's first-layer weights on the received messages: glorot (the paper's), or zero, so
    a team starts as its silent twin and heeds messages only as far as training finds them useful"""
    action_log_std: float = -0.5
    """Box (continuous) actions only: the initial log standard deviation of the Gaussian policy
    head, one learned value per action entry (-0.5: a standard deviation of 0.61)"""
    action_squash: Literal["clip", "sigmoid"] = "clip"
    """Box actions with the Gaussian head only: how a Gaussian sample u reaches the env: clipped
    into the Box (clip), or low + (high - low) * sigmoid(u) where both bounds are finite (sigmoid: no
    sample piles up on a bound); either way the loss takes u's log-probability, exact since the map
    has no parameter. The kumaraswamy head draws in [0, 1] and scales into the Box itself"""
    action_dist: Literal["auto", "gaussian", "kumaraswamy"] = "auto"
    """Box actions only: the policy head's distribution per action value: gaussian (a learned
    state-independent std, the sample clipped or squashed into the Box), kumaraswamy (a Beta-like
    distribution on [0, 1] with both concentrations functions of the observation, the sample x
    scaled to low + (high - low) * x; every bound must be finite), or auto: kumaraswamy for a group
    whose Box bounds are all finite (unless --action-squash sigmoid asks for the Gaussian), else
    gaussian. Why auto prefers it: on mpe spread with continuous actions the Gaussian ends with
    every agent at the landmarks' centroid, the Kumaraswamy head covers them (docs/RESULTS.md)"""


@dataclass
class ChannelConfig:
    topology: Literal["broadcast", "local", "unicast"] = "broadcast"
    """who hears whom: broadcast (all), local (the environment's graph), unicast (agent i -> i+1)"""
    hear: Literal["all", "team"] = "all"
    """on top of the topology: all (opponents may eavesdrop), or team (a receiver hears only its
    teammates: a private channel; see --team)"""
    per_receiver: bool = flag("--per-receiver/--one-message", False)
    """each sender emits a distinct message for every receiver (instead of one message to all)"""
    receive: Literal["slots", "roles", "sum", "mean"] = "slots"
    """receiver input: slots (one per possible sender), roles (one per neighbour role the
    environment's graph names, e.g. traffic's car before, car after and crossing car), sum or mean
    of what was received"""
    p_loss: float = 0.0
    """probability that a message is dropped (the receiver gets rc_initial)"""
    noise: float = 0.0
    """standard deviation of Gaussian noise added to delivered message content"""
    noise_mode: Literal["sender", "independent"] = "sender"
    """sender (the paper's): one N(0, sigma) draw per sender and step, added to all its channels
    and heard alike by every receiver; independent: a draw per receiver, sender and channel"""
    p_jumble: float = 0.0
    """probability that a delivered message is replaced by the sum of the receiver's messages
    (per slot or per receiver: ``jumble_mode``)"""
    jumble: Literal["sum", "mean"] = "sum"
    """what a jumbled slot gets: the sum or mean of the receiver's delivered messages"""
    jumble_mode: Literal["slot", "receiver"] = "slot"
    """slot (the paper's): a coin per delivered slot; receiver: one coin per receiver for all its slots"""
    rc_initial: float = 0.0
    """value of every entry of a message that was not received"""
    teams: dict[str, list[str]] = field(default_factory=dict, metadata={"flag": "--team", "repeat": team_table})
    """agents a,b form one team (repeatable; NAME=a,b names it): only a sender's teammates' losses
    train its communication network, although others may hear it (topology says who). An agent in
    no team is a team of its own. None given: the env's teams, else one team (an imported env: by
    agent-name prefix, adversary_0 | agent_0, agent_1)"""


@dataclass
class TrainConfig:
    gamma: float = 0.95
    """discount factor"""
    gae_lambda: float = 1.0
    """advantages by GAE(lambda) over the rollout: 1 (the paper's) is the n-step advantage R - V;
    below 1 (MAPPO's 0.95) weighs the critic's later estimates in, less variance for some bias.
    The value target is then the advantage plus V"""
    lr: float = 1e-4
    """Adam learning rate eta (default betas)"""
    lr_schedule: Literal["constant", "linear"] = "constant"
    """constant; or linear: the learning rate falls with the run's env steps, to 0 at max_steps,
    so the last updates settle the policy instead of moving it as much as the first"""
    entropy_beta: float = 0.01
    """entropy weight beta (with entropy_target > 0, its starting value and floor)"""
    entropy_target: float = 0.0
    """0: beta stays entropy_beta. Above 0, nats per agent step: each worker adapts beta after
    every rollout so that the policy's mean entropy holds at or above this level (beta grows while
    the entropy is below it and shrinks back to entropy_beta while above), as SAC tunes its
    temperature; a policy then cannot turn deterministic early and stop exploring
    (a3c2/algo/entropy_weight.py)"""
    entropy_beta_rate: float = 0.05
    """with entropy_target: the step of ln(beta) per rollout per nat of entropy off the target"""
    comm_gradient: Literal["through", "stop"] = "through"
    """through (the paper's): the receivers' policy loss trains the sender's communication network
    through the message; stop: messages are heard but detached, so the communication network keeps
    its initial weights (a diagnostic: what hearing costs without learning what to say). No scale
    in between: Adam normalises it away, leaving only the network's share of the gradient clip"""
    comm_lr_scale: float = 1.0
    """the communication networks' Adam learning rate as a multiple of lr (1: the paper's one
    rate; 0 freezes them, as comm_gradient stop does); below 1 the senders' codes drift slower
    than the actors that read them learn. Unlike a gradient scale, Adam does not undo this"""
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
    """stop after this many env steps (all workers together); 0: no step cap, the run stops at
    max_time (which it then needs)"""
    max_time: float = 0.0
    """stop after this many seconds (0: no limit); beside max_steps (a preset has one), the first
    limit reached stops the run"""
    seed: int = 0
    """base seed of every random stream (a3c2/algo/seeding.py: worker k uses seed + 1000 (k + 1))"""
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
    accumulate: int = 1
    """rollouts a worker runs on the same parameters before it pushes once, the sum of their
    gradients (each clipped as its own push would be); 1: a push per rollout. Fewer requests for
    the server, a K-times larger batch per update (docs/SCALING.md, "Fewer requests")"""
    coalesce: int = 1
    """the server's update thread applies up to this many pushes that are already queued as one
    Adam step on the sum of their gradients, one reply each (docs/SCALING.md, "Fewer requests");
    1: one step per push. The in-process trainer has no queue and takes no notice"""


def check_budget(t: TrainConfig) -> None:
    """A run needs a limit: a step budget, a time budget or both (``a3c2/run/budget.py``)."""
    if t.max_steps < 0:
        raise ConfigError(f"--max-steps must be >= 0 (0: no step cap, with --max-time), got {t.max_steps}")
    if t.max_steps == 0 and not t.max_time:
        raise ConfigError("--max-steps 0 (no step cap) needs --max-time SECONDS: give the run a step or a time budget")
    if t.max_steps == 0 and t.lr_schedule == "linear":
        raise ConfigError("--lr-schedule linear falls to 0 at --max-steps: give a step budget (--max-steps N) "
                          "or --lr-schedule constant")


# The sections whose fields are the training flags and the keys of a preset row. No field name
# repeats across them, so a field's name alone says where it goes.
SECTIONS = {"model": ModelConfig, "channel": ChannelConfig, "train": TrainConfig}


@dataclass
class Config:
    preset: str = "hidden-reward"
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def check(self) -> "Config":
        m, c, t = self.model, self.channel, self.train
        for section, cls in SECTIONS.items():
            for name, allowed in choices(cls).items():
                value = getattr(getattr(self, section), name)
                if value not in allowed:
                    raise ConfigError(f"{name} must be one of {', '.join(allowed)}; got {value!r}")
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
        if m.action_dist == "kumaraswamy" and m.action_squash != "clip":
            raise ConfigError(f"--action-squash {m.action_squash} maps a Gaussian sample into the Box; "
                              "--action-dist kumaraswamy draws in [0, 1] and scales itself: give one of them")
        if c.per_receiver and c.receive != "slots":
            raise ConfigError("per-receiver messages need receive=slots")
        if c.receive == "roles" and c.topology != "local":
            raise ConfigError("receive=roles needs topology=local: the roles come from the environment's graph")
        c.teams = checked_teams(c.teams)
        if not 0.0 <= t.gamma <= 1.0:
            raise ConfigError(f"gamma must be in [0, 1], got {t.gamma}")
        if not 0.0 <= t.gae_lambda <= 1.0:
            raise ConfigError(f"gae_lambda must be in [0, 1], got {t.gae_lambda}")
        for name in ("lr", "t_max", "workers", "envs_per_worker", "accumulate", "coalesce"):
            if getattr(t, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(t, name)}")
        check_budget(t)
        if t.comm_lr_scale < 0:
            raise ConfigError(f"--comm-lr-scale must be >= 0, got {t.comm_lr_scale}")
        if t.max_time < 0 or t.max_grad_norm <= 0 or t.entropy_beta < 0:
            raise ConfigError("max_time and entropy_beta must be >= 0, max_grad_norm > 0")
        if t.entropy_target < 0 or t.entropy_beta_rate < 0:
            raise ConfigError("--entropy-target and --entropy-beta-rate must be >= 0")
        if t.entropy_target > 0 and t.entropy_beta <= 0:
            raise ConfigError("--entropy-target adapts beta by factors: give it a starting --entropy-beta > 0")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> "Config":
        try:
            sections = {"env": EnvConfig, **SECTIONS}
            # A run saved before action_dist existed had the Gaussian head, whatever auto picks now.
            data = {**data, "model": {"action_dist": "gaussian", **data["model"]}}
            return cls(preset=data["preset"], **{name: section(**data[name]) for name, section in sections.items()})
        except (KeyError, TypeError) as e:
            raise ConfigError(f"not a valid a3c2 config: {e}") from None


@dataclass
class DeployConfig:
    """A trained team run as Zenoh nodes, one per agent (``a3c2 deploy``). Times are in seconds;
    the flags of the two per-step waits take milliseconds."""

    episodes: int = 100
    """episodes to run"""
    seed: int = 12345
    """environment seed; agent j uses seed + 1000 (j + 1)"""
    sample: bool = flag("--sample/--greedy", False)
    """sample actions instead of taking the most likely"""
    step_deadline_s: float = flag("--step-deadline", 0.2, milliseconds=True)
    """how long the world waits for the actions of a step"""
    miss_action: str = "last"
    """action for an agent whose action is missing: 'last' (its last one this episode, else 0) or an
    action index"""
    msg_wait_s: float = flag("--msg-wait", 0.02, milliseconds=True)
    """how long an agent waits for a teammate's late message"""
    start_timeout_s: float = flag("--start-timeout", 600.0)
    """seconds to wait for the other nodes: the world for its agents (then it starts with those that
    came), an agent for the world"""
    world_grace_s: float = flag("--world-grace", 60.0)
    """seconds an agent waits for a world node that went away to come back before leaving (a network
    partition longer than Zenoh's 10 s lease looks the same as a world that ended)"""
    settle_s: float = flag("--settle", 1.0)
    """seconds between the last node coming up and the first step (links between agents)"""

    def check(self) -> "DeployConfig":
        if self.episodes < 1:
            raise ConfigError("--episodes must be >= 1")
        if not self.step_deadline_s > 0:
            raise ConfigError("--step-deadline must be > 0 milliseconds")
        if self.miss_action != "last" and not str(self.miss_action).isdigit():
            raise ConfigError(f"--miss-action must be 'last' or an action index, got {self.miss_action!r}")
        if self.world_grace_s < 0:
            raise ConfigError(f"--world-grace must be >= 0 seconds, got {self.world_grace_s:g}")
        return self

    @property
    def miss(self) -> str | int:
        """The miss action as the world core takes it: "last" or an action index."""
        return "last" if self.miss_action == "last" else int(self.miss_action)


@functools.cache
def choices(cls) -> dict[str, tuple]:
    """The fields of the dataclass ``cls`` typed ``Literal[...]``, each with the values it allows."""
    hints = typing.get_type_hints(cls)
    return {name: typing.get_args(h) for name, h in hints.items() if typing.get_origin(h) is Literal}


@functools.cache
def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of the dataclass ``cls``, on one line (the help of its flag).
    Without the source (an install that ships only bytecode) the flags simply have no help."""
    try:
        body = ast.parse(inspect.getsource(cls)).body[0].body
    except (OSError, TypeError):
        return {}
    return {node.target.id: " ".join(doc.value.value.split()) for node, doc in zip(body, body[1:])
            if isinstance(node, ast.AnnAssign) and isinstance(doc, ast.Expr)
            and isinstance(doc.value, ast.Constant) and isinstance(doc.value.value, str)}


def check_types(obj, where: str = "") -> None:
    """Each field of the dataclass ``obj`` holds its declared type (a Literal's value is a str, whose
    choices ``check()`` names). For the values of a file, which no flag's type has parsed."""
    for name, hint in typing.get_type_hints(type(obj)).items():
        want, value = str if typing.get_origin(hint) is Literal else hint, getattr(obj, name)
        if not _of_type(value, want):
            raise ConfigError(f"{where}{name} must be {want.__name__}, got {value!r}")


def _of_type(value, want: type) -> bool:
    """An int passes for a float, and a whole float for an int (2e6, as code or TOML may write it);
    a generic (``dict[str, list[str]]``) is checked for its container, ``check()`` does the rest."""
    want = typing.get_origin(want) or want
    if isinstance(value, bool) or want is bool:
        return isinstance(value, bool) and want is bool
    if want in (int, float) and isinstance(value, (int, float)):
        return want is float or float(value).is_integer()
    return isinstance(value, want)


def deployment_json(cfg: Config, deploy: DeployConfig) -> str:
    """A deployed run as one file: the run's config with its deploy options as the ``deploy`` table."""
    return json.dumps({**cfg.to_dict(), "deploy": dataclasses.asdict(deploy)}, indent=2, sort_keys=True)


def deployment_from_file(path: Path) -> tuple[Config, DeployConfig]:
    """The config in ``path``, not yet checked, and its deploy options: a run's config.json
    (``Config.to_json``, or ``deployment_json`` with its ``deploy`` table; none: the defaults), or a
    TOML file holding one table in the form of a presets.toml row (bare keys: the table named after
    the file). JSON is told by the suffix or the first character (no TOML document starts with "{").
    Its values are of the declared types; an error names the file."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"--config {path}: {getattr(e, 'strerror', None) or e}") from None
    is_json = path.suffix == ".json" or text.lstrip().startswith("{")
    try:
        data = json.loads(text) if is_json else tomllib.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"--config {path} is not a run's config.json: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"--config {path} is neither a run's config.json nor a TOML preset row: {e}") from None
    data = data if isinstance(data, dict) else {}
    try:
        try:
            deploy = DeployConfig(**data.pop("deploy", {}))
        except TypeError as e:
            raise ConfigError(f"not a deployed run's deploy table: {e}") from None
        check_types(deploy, "deploy.")
        cfg = Config.from_dict(data) if is_json else config_from_row(*_named_row(path, data))
        for section in SECTIONS:
            check_types(getattr(cfg, section), f"{section}.")
        return cfg, deploy
    except ConfigError as e:
        raise ConfigError(f"--config {path}: {e}") from None


def _named_row(path: Path, data: dict) -> tuple[str, dict]:
    """A TOML file's one table ``[name]``, or its bare keys as the table named after the file."""
    only = next(iter(data.values())) if len(data) == 1 else None
    name, row = next(iter(data.items())) if isinstance(only, dict) else (path.stem, data)
    if "env" not in row:
        raise ConfigError(f"table {name!r} names no env (a registry name or package.module:factory)")
    return name, row


def dotted_fields(tree: dict, whole: tuple[str, ...] = (), prefix: str = "") -> dict:
    """A config tree as {"section.field": value}; a dict under a key in ``whole`` as JSON text."""
    flat = {}
    for key, value in tree.items():
        if not isinstance(value, dict):
            flat[f"{prefix}{key}"] = value
        elif key in whole:
            flat[f"{prefix}{key}"] = json.dumps(value, sort_keys=True)
        else:
            flat.update(dotted_fields(value, whole, f"{prefix}{key}."))
    return flat


def load_presets() -> dict[str, dict]:
    return tomllib.loads((Path(__file__).parent / "presets.toml").read_text())


# The row that configures an environment given by --env without a preset: values that learn
# across the POC suite. It names no environment of its own, so it is not one of preset_names().
GENERIC_PRESET = "generic"


def preset_names() -> list[str]:
    """The presets that name their environment (Table 1's rows); not the generic row."""
    return [name for name, row in load_presets().items() if "env" in row]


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
    cfg = config_from_row(name, preset_row(name), paper, env)
    for dotted, value in (overrides or {}).items():
        set_field(cfg, dotted, value)
    return cfg


def config_from_row(name: str, row: dict, paper: bool = False, env: str | None = None) -> Config:
    """The config of a row in presets.toml's form (``config_from_preset`` has the arguments)."""
    row = dict(row)
    own_env, own_kwargs = row.pop("env", None), dict(row.pop("env_kwargs", {}))
    if env is None and own_env is None:
        raise ConfigError(f"preset {name!r} names no environment; give --env package.module:factory")
    cfg = Config(preset=name, env=EnvConfig(name=own_env, kwargs=own_kwargs) if env is None else EnvConfig(name=env))
    if paper:
        row.update(row.get("paper", {}))
    for key, value in row.items():
        if key not in _PRESET_NOTES:
            set_field(cfg, f"{section_of(key)}.{key}", value)
    return cfg


def section_of(name: str) -> str:
    """The section of ``SECTIONS`` that holds the field ``name``."""
    for section, cls in SECTIONS.items():
        if name in cls.__dataclass_fields__:
            return section
    names = sorted(f for cls in SECTIONS.values() for f in cls.__dataclass_fields__)
    raise ConfigError(f"unknown config field {name!r}; fields are {', '.join(names)}")


def set_field(cfg: Config, dotted: str, value) -> None:
    section, attr = dotted.split(".")
    target = getattr(cfg, section)
    if not hasattr(target, attr):
        raise ConfigError(f"unknown config field {dotted}")
    setattr(target, attr, value)


# What `a3c2 eval` and `a3c2 deploy` may change in a trained run's channel: its faults.
FAULTS = ("p_loss", "noise", "p_jumble")


def channel_overrides(cfg: Config, p_loss, noise, p_jumble) -> Config:
    """Apply evaluation-time channel overrides (None: keep the run's) to a loaded config."""
    for name, value in zip(FAULTS, (p_loss, noise, p_jumble)):
        if value is not None:
            setattr(cfg.channel, name, value)
    return cfg.check()
