"""Any PettingZoo ParallelEnv, named by its import path ``"package.module:factory"``.

``factory(**kwargs)`` is any importable callable (a function, a class, PettingZoo's
``parallel_env``) that returns a ``pettingzoo.ParallelEnv``. ``make`` builds one and checks it once
(``check``: the subset of ``pettingzoo.test.parallel_api_test`` that training relies on, which is
fast on big environments); ``make_vec`` builds B copies in ``envs.vector.ParallelVecEnv``, the
generic vectorized form (it steps the copies one by one in Python).

What A3C2 takes: ``Box`` observations of any shape up to ``MAX_OBS_VALUES`` values (flattened to
one vector per agent; larger ones, images, are refused: ``large_observation``) and ``Discrete``
or ``Box`` actions; agents may join and leave during an episode (PettingZoo's ``agents``);
an optional ``communication_graph()`` (receiver -> the senders it hears) restricts hearing under
``--topology local``; an optional ``state()`` serves ``--centralized-critic``; an optional
``teams()`` ({name: [agent names]}) says who shares credit through the channel, else the teams are
the agents' names without their index (``ImportedParallelEnv.teams``). Agents whose spaces differ
get their own parameter groups (``ImportedParallelEnv.roles``). ``Box`` actions (continuous) train
through a Gaussian or a Kumaraswamy policy head (``a3c2/net/gaussian_head.py``, ``kumaraswamy_head.py``)
where every agent acts in a Box; a team that mixes Box and Discrete agents is refused (``mixed_actions``).

A name that cannot be imported, is not callable, does not return a ParallelEnv or returns one
with spaces A3C2 cannot train on is an ``EnvSpecError`` with a one-line message.

A factory that has no import path (a lambda, a ``functools.partial``, a closure) can be named for
this process only: ``in_process_name(factory)`` gives it a name under ``IN_PROCESS`` that
``load_factory`` finds here and nowhere else (worker processes, a later ``a3c2 eval``).
"""

from __future__ import annotations

import importlib
import os
import re
import sys

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from envs import contract
from envs.registry import UnknownEnvError
from envs.vector import ParallelVecEnv

SEPARATOR = ":"
# The module part of the names ``in_process_name`` gives: no module is called that, so such a name
# never imports by accident in a process that did not register it.
IN_PROCESS = "<in-process>"
_in_process: dict[str, object] = {}

# a3c2 has no convolutional encoder: a flattened observation feeds every first-layer unit of an
# agent's actor (20 x size_x units), critic (20 x) and communication network (10 x). Above this
# many values (an 84 x 84 grey frame has 7,056; a 280 x 480 RGB frame 403,200) the first layers
# alone cost millions of weights per group and the run is memory- and time-bound, not learning.
MAX_OBS_VALUES = 10_000
# First-layer units per observation value at the generic preset's size_x = 4 (50 x size_x), the
# count the refusal quotes (tests/test_env_check.py keeps it equal to a3c2's networks).
FIRST_LAYER_UNITS = 200


class EnvSpecError(UnknownEnvError):
    """An environment named by import path cannot be built, or is not one A3C2 can train on."""


def is_import_path(name: str) -> bool:
    return SEPARATOR in name


def in_process_name(factory) -> str:
    """A name for ``factory`` that ``load_factory`` resolves in this process only (the same name
    for the same object, so configs built twice from one factory agree)."""
    for name, known in _in_process.items():
        if known is factory:
            return name
    label = re.sub(r"[^A-Za-z0-9_.<>-]", "_", getattr(factory, "__qualname__", None) or type(factory).__name__)
    name = f"{IN_PROCESS}{SEPARATOR}{label}#{len(_in_process) + 1}"
    _in_process[name] = factory
    return name


def is_in_process(path: str) -> bool:
    return path.startswith(f"{IN_PROCESS}{SEPARATOR}")


def load_factory(path: str):
    """The callable that ``"package.module:factory"`` names (``factory`` may be dotted)."""
    if is_in_process(path):
        if path not in _in_process:
            raise EnvSpecError(f"environment {path!r} was a Python callable given to a3c2.api in another process "
                               "and lives only there; to use the run here, give make_config an import path "
                               "'package.module:factory' (a module-level function or class)")
        return _in_process[path]
    module_name, _, attr = path.partition(SEPARATOR)
    if not module_name or not attr or SEPARATOR in attr:
        raise EnvSpecError(f"environment {path!r}: expected 'package.module:factory'")
    # As `python -m` does, so `a3c2 train --env my_env:make` finds my_env.py in the current directory.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    try:
        target = importlib.import_module(module_name)
    except Exception as e:  # an ImportError, or whatever the module raises while it loads
        raise EnvSpecError(f"environment {path!r}: cannot import {module_name!r}: {type(e).__name__}: {e}") from None
    for part in attr.split("."):
        try:
            target = getattr(target, part)
        except AttributeError:
            raise EnvSpecError(f"environment {path!r}: {module_name!r} has no attribute {attr!r}") from None
    if not callable(target):
        raise EnvSpecError(f"environment {path!r}: {attr!r} is a {type(target).__name__}, not a callable "
                           "that returns a PettingZoo ParallelEnv")
    return target


def build(path: str, kwargs: dict) -> "ImportedParallelEnv":
    """One environment from its factory (unchecked: ``check`` it once)."""
    factory = load_factory(path)
    try:
        env = factory(**kwargs)
    except Exception as e:  # bad arguments (TypeError) or anything the user's constructor raises
        raise EnvSpecError(f"environment {path!r} failed with arguments {kwargs}: {type(e).__name__}: {e}") from None
    if isinstance(env, AECEnv):
        raise EnvSpecError(aec_advice(path, env))
    if not isinstance(env, ParallelEnv):
        raise EnvSpecError(f"environment {path!r} returned {type(env).__name__} {env!r:.40}, "
                           "not a PettingZoo ParallelEnv")
    return ImportedParallelEnv(env, path)


def aec_advice(path: str, env: AECEnv) -> str:
    """Why an AECEnv is refused and what to do, by whether its agents can act at once: PettingZoo's
    ``aec_to_parallel`` asserts ``metadata["is_parallelizable"]`` and fails on turn-based games."""
    if (getattr(env, "metadata", None) or {}).get("is_parallelizable", False):
        return (f"environment {path!r} returned an AECEnv; give its parallel_env (PettingZoo's module-level "
                "parallel_env), or wrap it: pettingzoo.utils.conversions.aec_to_parallel(env)")
    return (f"environment {path!r} returned an AECEnv that is not parallelizable (a turn-based game: its "
            "metadata says is_parallelizable False, and aec_to_parallel refuses it); A3C2 steps every live agent "
            "at once, so it needs a ParallelEnv whose agents all act each step (turn-based games are not supported)")


def agent_spaces(path: str, **kwargs) -> dict:
    """{agent: (observation space, action space)} as the factory's env declares them, read before
    ``check`` (so that an env ``check`` refuses can still be described)."""
    env = build(path, kwargs)
    try:
        return {a: (env.observation_space(a), env.action_space(a)) for a in env.possible_agents}
    finally:
        env.close()


def large_observation(name: str, agent: str, space: spaces.Box) -> str | None:
    """The one line that refuses an observation too large to flatten into an MLP's input, or None."""
    values = int(np.prod(space.shape))
    if values <= MAX_OBS_VALUES:
        return None
    kind = "an image" if len(space.shape) == 3 else "a large array"
    return (f"environment {name!r}: agent {agent!r} observes {kind}, a Box of shape {tuple(space.shape)} "
            f"({values:,} values, over a3c2's limit of {MAX_OBS_VALUES:,}); a3c2 has no convolutional encoder, "
            f"and flattened, the networks' first layers would need {values * FIRST_LAYER_UNITS:,} weights per "
            f"parameter group (at size_x 4, the generic preset: {FIRST_LAYER_UNITS} units per value); wrap the "
            "env to give a feature vector, or downsample it (e.g. supersuit.resize_v1 and "
            "supersuit.color_reduction_v0, which wrap a ParallelEnv)")


def mixed_actions(name: str, action_spaces: dict) -> str | None:
    """The one line that refuses a team of Discrete and Box agents, or None. One team acts with one
    policy head kind: its rollouts hold either integer or float actions, and its loss one kind of
    log-probability (a mixed team would need both in every buffer and loss; not built)."""
    boxes = [a for a, space in action_spaces.items() if isinstance(space, spaces.Box)]
    discrete = [a for a in action_spaces if a not in boxes]
    if not boxes or not discrete:
        return None
    return (f"environment {name!r} mixes Box (continuous) actions ({', '.join(boxes)}) and Discrete actions "
            f"({', '.join(discrete)}); A3C2 trains a team whose agents all act in Box spaces or all in Discrete "
            "ones (wrap the env so that every agent has the same kind of action space)")


def make(path: str, **kwargs) -> "ImportedParallelEnv":
    env = build(path, kwargs)
    check(env)
    return env


def make_vec(path: str, num_envs: int, seed: int | None = None, **kwargs):
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    copies = [make(path, **kwargs)] + [build(path, kwargs) for _ in range(num_envs - 1)]
    return ParallelVecEnv(iter(copies).__next__, num_envs, seed=seed, name=path)


def check(env: "ImportedParallelEnv") -> None:
    """What training relies on: fixed agents, Box observations (of at most MAX_OBS_VALUES values)
    and Discrete or Box actions per agent (one kind for the whole team), the same spaces after reset, and reset
    returning an observation of the right size for every live agent. Resets ``env`` once."""
    name = env.path
    agents = list(env.possible_agents)
    if not agents:
        raise EnvSpecError(f"environment {name!r}: possible_agents is empty")
    if len(set(agents)) != len(agents) or not all(isinstance(a, str) and a for a in agents):
        raise EnvSpecError(f"environment {name!r}: possible_agents must be distinct non-empty strings, "
                           f"got {agents!r}")
    before = {a: (env.observation_space(a), env.action_space(a)) for a in agents}
    for a, (obs_space, act_space) in before.items():
        if not isinstance(obs_space, spaces.Box):
            raise EnvSpecError(f"environment {name!r}: agent {a!r} observes a {type(obs_space).__name__} space; "
                               "A3C2 takes Box observations of any shape (flatten Dict/Tuple spaces in the env, "
                               "e.g. with gymnasium.spaces.flatten)")
        too_large = large_observation(name, a, obs_space)
        if too_large:
            raise EnvSpecError(too_large)
        if not isinstance(act_space, (spaces.Discrete, spaces.Box)):
            raise EnvSpecError(f"environment {name!r}: agent {a!r} acts in a {type(act_space).__name__} space; "
                               "A3C2 takes Discrete actions or Box (continuous) actions")
    mixed = mixed_actions(name, {a: act for a, (_, act) in before.items()})
    if mixed:
        raise EnvSpecError(mixed)
    try:
        result = env.reset(seed=0)
    except Exception as e:
        raise EnvSpecError(f"environment {name!r}: reset(seed=0) failed: {type(e).__name__}: {e}") from None
    if not (isinstance(result, tuple) and len(result) == 2 and isinstance(result[0], dict)):
        raise EnvSpecError(f"environment {name!r}: reset() must return (observations, infos), two dicts keyed by agent")
    for a in agents:
        if (env.observation_space(a), env.action_space(a)) != before[a]:
            raise EnvSpecError(f"environment {name!r}: agent {a!r}'s spaces changed on reset; A3C2 needs them fixed")
    obs, live = result[0], list(env.agents)
    if not live or set(live) - set(agents):
        raise EnvSpecError(f"environment {name!r}: after reset, agents must be a non-empty subset of "
                           f"possible_agents, got {live!r}")
    for a in live:
        if a not in obs:
            raise EnvSpecError(f"environment {name!r}: reset() returned no observation for live agent {a!r}")
        want = int(np.prod(before[a][0].shape))
        got = np.asarray(obs[a]).size
        if got != want:
            raise EnvSpecError(f"environment {name!r}: agent {a!r}'s observation has {got} values, its space "
                               f"{before[a][0].shape} has {want}")


def action_size(space) -> int:
    """A Discrete space's count, a Box's number of values: what sizes an agent's policy head."""
    return int(np.prod(space.shape)) if isinstance(space, spaces.Box) else int(space.n)


# What the warnings say of teams found by ``ImportedParallelEnv.teams`` rather than declared.
BY_PREFIX = "by agent-name prefix"
# And what `a3c2 check-env` says of roles found by ``ImportedParallelEnv.roles``.
BY_KIND = "by agent-name prefix, split where spaces differ"


class ImportedParallelEnv(ParallelEnv):
    """A user's ParallelEnv as the rest of A3C2 sees one: its agents, spaces and dynamics unchanged,
    plus ``roles`` (agents of one role share networks), ``has_graph`` and a ``state()`` that says
    NotImplementedError where the env has none. The user's env itself is ``.env``."""

    def __init__(self, env: ParallelEnv, path: str):
        self.env, self.path = env, path
        self.metadata = dict(getattr(env, "metadata", None) or {}, name=path)
        self.possible_agents = list(env.possible_agents)

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @property
    def unwrapped(self):
        return self.env.unwrapped

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def reset(self, seed=None, options=None):
        return self.env.reset(seed=seed, options=options)

    def step(self, actions):
        return self.env.step({a: self._env_action(a, act) for a, act in actions.items()})

    def _env_action(self, agent, action):
        """A Discrete action offset by the space's start; a Box action as the float vector it is."""
        space = self.env.action_space(agent)
        if isinstance(space, spaces.Box):
            return np.asarray(action, space.dtype).reshape(space.shape)
        return int(action) + int(space.start)

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()

    @property
    def roles(self) -> tuple[str, ...]:
        """The env's own ``roles`` if it names them, else each agent's kind: its name without the
        index (PettingZoo's "archer_0" -> "archer"), split further by observation shape and action
        count where agents of one kind differ, so agents whose spaces differ never share networks."""
        own = getattr(self.env, "roles", None)
        if own is not None:
            return tuple(own)
        kinds = [(contract.agent_kind(a), tuple(self.env.observation_space(a).shape),
                  action_size(self.env.action_space(a)))
                 for a in self.possible_agents]
        spaces_of: dict[str, set] = {}
        for kind, shape, n in kinds:
            spaces_of.setdefault(kind, set()).add((shape, n))
        return tuple(kind if len(spaces_of[kind]) == 1 else f"{kind}_obs{'x'.join(map(str, shape)) or '1'}_act{n}"
                     for kind, shape, n in kinds)

    @property
    def roles_source(self) -> str:
        return contract.DECLARED if getattr(self.env, "roles", None) is not None else BY_KIND

    def teams(self) -> dict[str, list[str]]:
        """The env's own ``teams()`` if it has one, else one team per agent kind (its name without
        the index: mpe2 simple_adversary's adversary_0 | agent_0, agent_1). An unknown env may be
        mixed-motive, and a team that spans opponents trains each side's messages on the other's
        loss; a split team only stops teammates of different kinds from crediting each other."""
        own = getattr(self.env, "teams", None)
        if callable(own):
            return own()
        teams: dict[str, list[str]] = {}
        for agent in self.possible_agents:
            teams.setdefault(contract.agent_kind(agent), []).append(agent)
        return teams

    @property
    def teams_source(self) -> str:
        return contract.DECLARED if callable(getattr(self.env, "teams", None)) else BY_PREFIX

    @property
    def has_graph(self) -> bool:
        return callable(getattr(self.env, "communication_graph", None)) and bool(getattr(self.env, "has_graph", True))

    @property
    def graph_roles(self) -> int:
        return int(getattr(self.env, "graph_roles", 0)) if self.has_graph else 0

    @property
    def shared_reward(self) -> bool:
        return getattr(self.env, "shared_reward", False) is True

    def communication_graph(self) -> dict:
        return self.env.communication_graph()

    def communication_roles(self) -> dict:
        return self.env.communication_roles()

    def episode_metrics(self) -> dict:
        own = getattr(self.env, "episode_metrics", None)
        return dict(own()) if callable(own) else {}

    def state(self) -> np.ndarray:
        own = getattr(self.env, "state", None)
        if not callable(own):
            raise NotImplementedError(f"{self.path} has no state()")
        try:
            return np.asarray(own(), np.float32).ravel()
        except NotImplementedError:
            raise
        except Exception as e:  # PettingZoo envs without a state raise anything from AttributeError on
            raise NotImplementedError(f"{self.path}: state() failed: {type(e).__name__}: {e}") from e
