"""Scripted teams that know only what a learned team knows: the fair reference for communication.

Each agent sees its own observation at t and its teammates' at t - 1, as a perfect channel
would carry them, and keeps no memory; a team is ``team(core) -> actions [B, J] int64``, called
before every step. What each one does and scores: docs/ENVIRONMENTS.md, "Scripted teams".
"""

from __future__ import annotations

import numpy as np

from envs.mpe.oracles import moves_to_actions, spread_goals, steer
from envs.poc.grid_moves import MOVES
from envs.poc.oracles import RIGHT, STAY, UP, step_toward, torus_offset


class HiddenRewardSearchTeam:
    """A compact formation sweeps the torus behind agent 0; whoever stands on the cell stays
    there and is heard one step later by the others, who walk to it the short way round.

    Agent 0 leads along one Hamiltonian cycle: in row y it moves right until x = size - 1 - y
    (mod size), then up into row y + 1, which it enters one column left of where row y ended, so
    the rows make one loop of size^2 cells. The move depends on the position alone, so the
    others can predict the leader from its position heard at t - 1. Agent j's slot is
    (j + 1) // 2 rows above the leader (for four agents: the leader alone on its row, two
    agents stacked on the next, one on the row after), and it intercepts it: of the leader's coming
    positions it heads, x first, for the first slot it can reach by the time the leader gets
    there. Once there it moves with the leader.

    The find pays from its first step on for a fixed number of steps, and the others hear of it
    one step late, so what counts is how close they are when it happens: a three-row formation
    with a stacked pair keeps everyone within two cells of the finder and still sweeps three rows
    at once. Agent indices break the symmetry, as per-agent networks (``--sharing agent``) could;
    at an episode's first step nobody has been heard yet and everyone follows the cycle.
    """

    def __init__(self, core, rows=None):
        """``rows[j]``: how many rows above the leader agent j's slot is (the formation)."""
        self.size = core.size
        self.heard = np.zeros((core.num_envs, core.num_agents, 3), np.float32)  # teammates' obs at t - 1
        rows = (np.arange(core.num_agents) + 1) // 2 if rows is None else np.asarray(rows, np.int64)
        self.offsets = np.stack([np.zeros(core.num_agents, np.int64), rows], axis=1)
        # Any slot is reachable within the torus's diameter, and the leader's slots repeat after
        # one loop, so this many of its coming positions always hold one to intercept.
        self.horizon = core.size * core.size + 2 * (core.size // 2)

    def __call__(self, core) -> np.ndarray:
        obs = core.cell_observation()  # (on the cell, x, y) in either of the env's position encodings
        self.heard[core.t == 0] = 0.0  # a new episode: nothing was sent to it
        actions = self._act(obs, self.heard)
        self.heard = obs
        return actions

    def sweep_move(self, pos: np.ndarray) -> np.ndarray:
        """The leader's move [...] from positions [..., 2]: right, or up at the row's turn cell."""
        return np.where(pos[..., 0] == (self.size - 1 - pos[..., 1]) % self.size, UP, RIGHT)

    def _swept(self, pos: np.ndarray) -> np.ndarray:
        return (pos + MOVES[self.sweep_move(pos)]) % self.size

    def intercept_slots(self, pos: np.ndarray, leader_heard: np.ndarray) -> np.ndarray:
        """[B, J, 2]: for each agent at pos [B, J, 2], the first of its slots beside the leader's
        coming positions (k = 1, 2, ... moves after this step's) it can reach in k moves."""
        leader = self._swept(leader_heard)  # where it stands now: it moved at t - 1
        target = np.zeros_like(pos)
        pending = np.ones(pos.shape[:2], bool)
        for k in range(1, self.horizon + 1):
            leader = self._swept(leader)
            slot = (leader[:, None, :] + self.offsets[None]) % self.size
            reach = pending & (np.abs(torus_offset(pos, slot, self.size)).sum(-1) <= k)
            target[reach] = slot[reach]
            pending &= ~reach
            if not pending.any():
                break
        return target

    def _act(self, obs: np.ndarray, heard: np.ndarray) -> np.ndarray:
        pos = obs[..., 1:].astype(np.int64)  # [B, J, 2]
        b = np.arange(len(obs))
        told = heard[..., 0] > 0  # [B, J]: who said "I am on the cell" at t - 1
        goal = heard[b, told.argmax(axis=1), 1:].astype(np.int64)  # [B, 2]
        walk = step_toward(torus_offset(pos, goal[:, None, :], self.size))
        slot = self.intercept_slots(pos, heard[:, 0, 1:].astype(np.int64))
        follow = step_toward(torus_offset(pos, slot, self.size))
        heard_anything = heard.any(axis=(1, 2))[:, None]
        search = np.where((np.arange(obs.shape[1]) == 0)[None] | ~heard_anything, self.sweep_move(pos), follow)
        actions = np.where(obs[..., 0] > 0, STAY, np.where(told.any(axis=1)[:, None], walk, search))
        return np.where(self.size == 1, STAY, actions).astype(np.int64)


class SpreadFixedPairingTeam:
    """Agent i always takes landmark i, whatever the layout, and steers there as the oracle does.

    This is the policy a team of per-agent networks (``--sharing agent``) settles on when it
    breaks its symmetry without learning to assign the landmarks by the layout, steered well.
    Each agent reads only its own observation (its position and velocity, every landmark); the
    steering is the oracle's plan on mpe2's integration (``envs.mpe.oracles.steer``),
    and two landmarks closer than two agents are covered from a little off, as by the oracle.
    Unlike the oracle, an agent does not re-plan around the others' paths: it cannot see their
    velocities.
    """

    def __init__(self, core):
        self.pairing = np.broadcast_to(np.arange(core.N), (core.num_envs, core.N))

    def __call__(self, core) -> np.ndarray:
        return moves_to_actions(core, steer(core, np.arange(core.N), spread_goals(core, self.pairing)))


SCRIPTED_TEAMS = {"hidden-reward": HiddenRewardSearchTeam, "mpe-spread": SpreadFixedPairingTeam}
