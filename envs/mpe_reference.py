"""MPE Cooperative Reference (mpe2 ``simple_reference_v3``): two agents, each knowing the other's goal.

Each agent must reach its own goal landmark (one of 3), which only the other agent sees (as a
colour). With the built-in channel silenced (default), goals travel only through A3C2's learned
communication.

| agents | ``agent_0``, ``agent_1`` (role ``agent``) |
| actions | default: Discrete(5), mpe2's 0 no-op, 1 -x, 2 +x, 3 -y, 4 +y (mpe2's actions 0..4,
  whose word is say_0). ``builtin_comm=True``: Discrete(50), mpe2's move + 5 * say with
  move = a % 5 and say = a // 5 in 0..9 |
| observation | own velocity (2), each landmark relative to self (6), the colour of the OTHER
  agent's goal landmark (3) = 11. Dropped by default: the last 10 entries, the other agent's
  word (one-hot); ``builtin_comm=True`` keeps them (21) |
| reward | mpe2's: (1 - local_ratio) * global + local_ratio * local, where an agent's local term
  is -(the OTHER agent's distance to the goal this agent sees: it is rewarded for guiding the
  other) and global = mean of the local terms = -(mean distance of the agents to their goals);
  differs per agent unless local_ratio == 0 (then ``shared_reward``) |
| end | truncated after ``max_cycles`` steps (25) |
| metrics | ``final_dist_agent_0``, ``final_dist_agent_1``: each agent's distance to its own goal
  landmark after the last step; ``final_dist``: their mean |
"""

from __future__ import annotations

# The scenario's own module: its path has no version suffix, which mpe2 bumps (v3 -> v4 in 1.2.0).
from mpe2.simple_reference.simple_reference import raw_env as mpe2_raw_env

from envs.mpe_adapter import MPEAdapter, distance

MOVES = 5  # mpe2: move = action % 5, say = action // 5


class ReferenceEnv(MPEAdapter):
    def __init__(self, local_ratio: float = 0.5, max_cycles: int = 25, continuous_actions: bool = False,
                 builtin_comm: bool = False, **scenario_kwargs):
        if continuous_actions:
            raise ValueError("mpe-reference: only discrete actions are supported (continuous_actions=False)")
        raw = mpe2_raw_env(local_ratio=local_ratio, max_cycles=max_cycles,
                                          continuous_actions=False, **scenario_kwargs)
        # Each agent hears the one other agent: dim_c trailing entries.
        comm = {a: raw.world.dim_c for a in raw.possible_agents}
        super().__init__(raw, name="mpe-reference", roles=("agent", "agent"), shared_reward=local_ratio == 0,
                         builtin_comm=builtin_comm, comm_entries=comm,
                         silent_actions={a: MOVES for a in raw.possible_agents})

    def goal_of(self, agent):
        """The landmark ``agent`` must reach: the ``goal_b`` of the other agent (mpe2's pairing)."""
        return next(o.goal_b for o in self.world.agents if o.goal_a is agent)

    def episode_metrics(self) -> dict:
        dists = {a.name: distance(a, self.goal_of(a)) for a in self.world.agents}
        metrics = {f"final_dist_{name}": d for name, d in dists.items()}
        metrics["final_dist"] = sum(dists.values()) / len(dists)
        return metrics
