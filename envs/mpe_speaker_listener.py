"""MPE Cooperative Communication (mpe2 ``simple_speaker_listener_v4``).

A speaker that sees which of 3 landmarks is the goal but cannot move, and a listener that moves
but does not know the goal. With the built-in channel silenced (default) the only way the goal
can reach the listener is A3C2's learned communication.

| agents | ``speaker_0`` (role ``speaker``), ``listener_0`` (role ``listener``) |
| actions | speaker: Discrete(1), a no-op (mpe2's action 0, "say word 0", which nobody observes);
  listener: Discrete(5), mpe2's 0 no-op, 1 -x, 2 +x, 3 -y, 4 +y. ``builtin_comm=True``:
  speaker Discrete(3), mpe2's say_0..say_2 |
| observation | speaker: the goal landmark's colour (3). Listener: own velocity (2), each of the
  3 landmarks relative to self (6) = 8 (no own position, as in mpe2). Dropped by default: the
  listener's last 3 entries, the speaker's word (one-hot); ``builtin_comm=True`` keeps them (11) |
| reward | mpe2's: -(squared distance listener to goal landmark), the same for both
  (``shared_reward``) |
| end | truncated after ``max_cycles`` steps (25) |
| metrics | Table 2's readings (``listener_metrics``): ``final_dist``: listener's distance to the
  goal landmark after the last step; ``final_sq_dist``: its square (the scale of MPE's reward);
  ``reached``: 1.0 if ``final_dist`` < listener size + landmark size (0.075 + 0.04 = 0.115),
  else 0.0; ``reached_any``: 1.0 if that held after any step of the episode |
"""

from __future__ import annotations

# The scenario's own module: its path has no version suffix, which mpe2 bumps (v3 -> v4 in 1.2.0).
from mpe2.simple_speaker_listener.simple_speaker_listener import raw_env as mpe2_raw_env

from envs.mpe_adapter import MPEAdapter, distance
from envs.mpe_native_speaker_listener import listener_metrics


class SpeakerListenerEnv(MPEAdapter):
    def __init__(self, max_cycles: int = 25, continuous_actions: bool = False, builtin_comm: bool = False,
                 **scenario_kwargs):
        if continuous_actions:
            raise ValueError("mpe-speaker-listener: only discrete actions are supported (continuous_actions=False)")
        raw = mpe2_raw_env(max_cycles=max_cycles, continuous_actions=False,
                                                 **scenario_kwargs)
        super().__init__(raw, name="mpe-speaker-listener", roles=("speaker", "listener"), shared_reward=True,
                         builtin_comm=builtin_comm, comm_entries={"listener_0": raw.world.dim_c},
                         silent_actions={"speaker_0": 1})

    def _reach(self) -> tuple[float, float]:
        """(the listener's distance to the goal landmark now, the distance that counts as reached)."""
        speaker, listener = self.world.agents
        return distance(listener, speaker.goal_b), listener.size + speaker.goal_b.size

    def _start_episode(self) -> None:
        self._reached_any = False

    def _after_step(self) -> None:
        d, reach = self._reach()
        self._reached_any |= d < reach

    def episode_metrics(self) -> dict:
        d, reach = self._reach()
        return listener_metrics(d, reach, self._reached_any)
