"""Our environments as a BenchMARL task (a ``TaskClass``), by one of two routes:

- ``"batched"`` (the default for every env with a native core: the four POC envs and the native
  MPE ports): ``BatchedCoreEnv`` (batched_env.py), a TorchRL env with ``batch_size=[num_envs]``,
  so BenchMARL's ``n_envs_per_worker`` copies cost one numpy step, as it runs VMAS;
- ``"pettingzoo"``: TorchRL's PettingZoo wrapper around ``FixedTeamEnv(envs.make(name, **kwargs))``,
  one copy per env, which BenchMARL runs ``n_envs_per_worker`` of in a ``SerialEnv``. Any env
  takes it (the mpe2 backend, ``package.module:factory`` envs); it is what the batched route is
  tested against, step for step.

BenchMARL's documented route for a new environment is a ``TaskClass`` subclass handed to
``Experiment`` (built with its config, so no YAML file is needed). Both routes run the copies in
this process, which lets them report finished episodes to ``sink`` directly. The k-th copy of a
run with seed s is reset first with seed s + k and then continues its own generator, as copy k
of a3c2's vectorized env does. Agents are grouped by their role (``envs.contract.roles``), as
a3c2 shares networks: hidden-reward has one group "agent", speaker-listener "speaker" and
"listener", mpe-tag-duel "adversary" and "prey".
"""

from __future__ import annotations

import itertools
from typing import Callable

from benchmarl.environments.common import TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper, SerialEnv

import envs
from envs import contract

from .batched_env import BatchedCoreEnv
from .fixed_team import EpisodeSink, FixedTeamEnv

ROUTES = ("batched", "pettingzoo")

# Environments whose team changes during an episode: padded to the full team (fixed_team.py).
VARYING_TEAMS = {"traffic"}
# The longest evaluation rollout BenchMARL may ask for (evaluation is off in our configuration).
MAX_EVAL_STEPS = 10_000


class A3C2EnvTask(TaskClass):
    """``name``: an ``envs`` name; ``config``: {"kwargs": its constructor arguments, "route":
    "batched" (default where the env has a native core) or "pettingzoo"}."""

    def __init__(self, name: str, config: dict):
        super().__init__(name, config)
        self.sink = EpisodeSink()
        self.route = config.get("route") or default_route(name, config.get("kwargs", {}))
        if self.route not in ROUTES:
            raise ValueError(f"unknown route {self.route!r}; known: {', '.join(ROUTES)}")

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device) -> Callable[[], EnvBase]:
        kwargs = dict(self.config.get("kwargs", {}))
        if self.route == "batched":
            return lambda: self._batched(num_envs, continuous_actions, seed, device, self.sink)
        copies = itertools.count()

        def make() -> EnvBase:
            k = next(copies)
            return wrapped_copy(self.name, kwargs, None if seed is None else seed + k, continuous_actions,
                                self.sink, device, copy=k)

        return make

    def separate_env(self, num_envs: int, continuous_actions: bool, seed: int, device, sink: EpisodeSink) -> EnvBase:
        """``num_envs`` copies that report to ``sink``, not to the training's (the final evaluation's),
        copy k reset first with seed + k: one batched env, or a SerialEnv of wrapped copies."""
        if self.route == "batched":
            return self._batched(num_envs, continuous_actions, seed, device, sink)
        kwargs = dict(self.config.get("kwargs", {}))
        return SerialEnv(num_envs, [lambda k=k: wrapped_copy(self.name, kwargs, seed + k, continuous_actions, sink,
                                                             device, copy=k) for k in range(num_envs)])

    def _batched(self, num_envs: int, continuous_actions: bool, seed: int | None, device,
                 sink: EpisodeSink) -> BatchedCoreEnv:
        core = envs.native_core(self.name, num_envs, **self.config.get("kwargs", {}))
        return BatchedCoreEnv(core, pad_team=self.name in VARYING_TEAMS, continuous_actions=continuous_actions,
                              seed=seed, sink=sink, device=device)

    def supports_continuous_actions(self) -> bool:
        return True  # through FixedTeamEnv's argmax relaxation, for MADDPG and IDDPG

    def supports_discrete_actions(self) -> bool:
        return True

    def max_steps(self, env: EnvBase) -> int:
        return MAX_EVAL_STEPS

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    # BenchMARL reads the specs of one copy: the batched env's without its batch dimension.
    def observation_spec(self, env: EnvBase) -> Composite:
        return _group_entries(env, "observation")

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        spec = _group_entries(env, "action_mask")
        return None if spec.is_empty() else spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None  # episode metrics reach the metrics line through ``sink``, not infos

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "a3c2"


def _role_groups(env) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for agent, role in zip(env.possible_agents, contract.roles(env.env, len(env.possible_agents))):
        groups.setdefault(role, []).append(agent)
    return groups


def wrapped_copy(name: str, kwargs: dict, seed: int | None, continuous_actions: bool = False,
                 sink: EpisodeSink | None = None, device="cpu", copy: int | None = None) -> PettingZooWrapper:
    """Copy ``copy`` of the "pettingzoo" route: TorchRL's wrapper around ``FixedTeamEnv(envs.make(...))``,
    agents grouped by role, reset once with ``seed`` when built."""
    env = FixedTeamEnv(envs.make(name, **kwargs), pad_team=name in VARYING_TEAMS,
                       continuous_actions=continuous_actions, sink=sink, copy=copy)
    return PettingZooWrapper(env, return_state=True, categorical_actions=True, group_map=_role_groups(env),
                             seed=seed, device=device)


def default_route(name: str, kwargs: dict) -> str:
    """"batched" where ``name`` builds a native core with these arguments, else "pettingzoo"."""
    return "batched" if envs.has_native_core(name, kwargs) else "pettingzoo"


def _group_entries(env: EnvBase, key: str) -> Composite:
    """``key`` of every group that has it, each under its group, as one copy's spec holds it."""
    spec = Composite()
    for group in env.group_map:
        group_spec = env.full_observation_spec_unbatched[group]
        if key in group_spec.keys():
            spec[group] = Composite({key: group_spec[key].clone()}, shape=group_spec.shape)
    return spec
