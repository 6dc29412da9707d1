"""The trained baseline's policy without its exploration, measured as ``a3c2 eval`` measures an
A3C2 checkpoint greedily: a fresh set of env copies with a seed of their own, as many episodes
from each copy, the same return, length and env metrics (eval.json of the run).

Without exploration means TorchRL's ``ExplorationType.DETERMINISTIC``, the mode BenchMARL's own
evaluation uses: the most likely action of MAPPO's and IPPO's categorical policies, the argmax of
QMIX's and VDN's Q-values without epsilon, MADDPG's and IDDPG's actions without their Gaussian
noise. The env is built as BenchMARL builds its test env (``Experiment._setup_task``): the
task's transforms, the recurrent model's hidden-state transforms, the algorithm's wrapper.
BenchMARL's own evaluation loop is not used: it is off in our runs (``CPU_EXPERIMENT``), its env
closes with the experiment, and it counts neither a3c2's episode records nor equal shares.
"""

from __future__ import annotations

import torch
from benchmarl.utils import _add_rnn_transforms
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from a3c2.algo.episode_stats import equal_share, summary

from .fixed_team import EpisodeSink

EVAL_SEED = 12345  # a3c2 eval's default seed: copies the training never reset to
EVAL_COPIES = 16  # a3c2 eval's number of env copies
MAX_STEPS_PER_EPISODE = 100_000  # a policy that never ends an episode is an error, not a hang


def evaluate_policy(experiment, episodes: int, seed: int = EVAL_SEED, copies: int = EVAL_COPIES) -> dict:
    """``a3c2 eval``'s summary of ``episodes`` episodes of ``experiment.policy`` without exploration."""
    copies = min(copies, episodes)
    sink = EpisodeSink()
    env = _eval_env(experiment, copies, seed, sink)
    per_copy = -(-episodes // copies)

    def finished_batches():
        td = env.reset()
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            for _ in range(per_copy * MAX_STEPS_PER_EPISODE):
                _, td = env.step_and_maybe_reset(experiment.policy(td))
                yield sink.drain()
        raise RuntimeError(f"final evaluation: fewer than {per_copy} episodes a copy after "
                           f"{per_copy * MAX_STEPS_PER_EPISODE} steps")

    try:
        finished = equal_share(finished_batches(), copies, episodes)
    finally:
        env.close()
    return summary(experiment.task.name, "deterministic", finished, seed=seed)


def _eval_env(experiment, copies: int, seed: int, sink: EpisodeSink):
    base = experiment.task.separate_env(copies, experiment.continuous_actions, seed,
                                        experiment.config.sampling_device, sink)
    env = TransformedEnv(base, Compose(*experiment.task.get_env_transforms(base)))
    if experiment.model_config.is_rnn:
        env = _add_rnn_transforms(lambda: env, experiment.group_map, experiment.model_config)()
    return experiment.algorithm.process_env_fun(lambda: env)()
