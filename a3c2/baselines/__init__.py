"""BenchMARL baselines (QMIX, VDN, MAPPO, IPPO, MADDPG, IDDPG) on our environments, side by side
with A3C2 (the paper's Fig. 12). No algorithm is written here: BenchMARL (on TorchRL) runs them.

Install (a venv of its own; the "baselines" extra and constraints-baselines.txt):

    python3 -m venv .venv-baselines
    .venv-baselines/bin/pip install -c constraints.txt torch==2.13.0
    .venv-baselines/bin/pip install -c constraints.txt -c constraints-baselines.txt -e '.[baselines]'

Run: ``python benchmarks/baselines.py mappo --env hidden-reward --max-steps 200000 --seed 1
--out runs/mappo-hr-1`` (``--model gru`` for a recurrent layer, ``--max-time S`` to stop early),
then ``a3c2 plot runs/hidden-reward runs/mappo-hr-1 --out fig.png``.

How each env meets BenchMARL: a BenchMARL ``TaskClass`` (task.py) whose env is, by default, one
batched TorchRL env over the native core (batched_env.py: ``batch_size=[B]``, one numpy step for
all B copies, with the conventions of team_arrays.py), or, for envs without a native core (the
mpe2 backend, ``package.module:factory`` envs) and as the reference the batched env is tested
against, TorchRL's ``PettingZooWrapper`` around our ParallelEnv (``envs.make(name, **kwargs)``),
one copy per env. Both routes show an env the same way:

- Fixed team (fixed_team.py). BenchMARL stacks a group's agents into one tensor, and TorchRL's
  wrapper resets a parallel env as soon as any agent is done. Every env is therefore shown as a
  team of all its possible agents that ends together. Traffic's cars join and leave: a car not
  on the map has a zero observation, reward 0, an "absent" flag (a fifth observation entry, 1.0)
  and an action mask that allows only action 0 (stop), which the env ignores for absent cars;
  the other eight envs keep one team for the whole episode and are passed through unpadded.
- Discrete actions: every env's actions are Discrete. MAPPO, IPPO, QMIX and VDN use them as
  they are (``prefer_continuous_actions=False``). BenchMARL's MADDPG and IDDPG act only in
  boxes: they get Box(-1, 1, (n,)) per agent and the env takes its argmax.
- Global state: the env's ``state()`` (envs/contract.py) is the wrapper's "state", read by
  QMIX's mixer and by MAPPO's and MADDPG's centralized critics.
- Groups: agents are grouped by role (``envs.contract.roles``, as a3c2 shares networks), and
  BenchMARL shares parameters within a group: speaker-listener has two groups, and
  mpe-tag-duel's prey is a group "prey" of its own with its own (adversarial) reward. Our
  speaker-listener speaker has a single action (it talks only through A3C2's channel), so
  without a channel these baselines cannot tell the listener its goal: that is the point of
  the comparison, not a bug.
- Metrics: finished episodes are counted as a3c2 counts them (a team reward once, per-agent
  rewards summed) with the env's episode metrics, and written to metrics.jsonl in a3c2's form
  (metrics.py), so ``a3c2 plot`` overlays them on A3C2's curves.
- Evaluation: ``--eval-episodes N`` plays the trained policy without exploration on fresh copies
  after training, counted as ``a3c2 eval`` counts (final_eval.py), into eval.json.
"""
