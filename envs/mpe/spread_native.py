"""mpe-spread on the native backend: mpe2's ``simple_spread`` for B copies in numpy.

Spaces, rewards, metrics and arguments are the mpe2 adapter's (envs/mpe/spread_mpe2.py); the draws and the
physics are mpe2's, operation for operation (docs/ENVIRONMENTS.md, "The native port").
"""

from __future__ import annotations

import numpy as np

from envs.box_actions import BoxActions
from envs.core import StepResult
from envs.mpe.native_world import NUM_MOVES, Body, MPECore, refuse_unported
from envs.poc.oracles import best_assignment

# reward="mpe2": mpe2's local_ratio mix; "team_sum": the original MPE's (the paper's) team reward.
REWARDS = ("mpe2", "team_sum")
AGENT_SIZE = 0.15
CAPTURE_RADIUS = 0.1  # mpe2's Scenario.CAPTURE_RADIUS
DIM_C = 2
# continuous_actions=True: mpe2's Box(0, 1, (5,)) of a silent mover, one weight per move (no-op,
# -x, +x, -y, +y); the action force is (a[2] - a[1], a[4] - a[3]) times the sensitivity.
MOVE_WEIGHTS = BoxActions((0.0,) * NUM_MOVES, (1.0,) * NUM_MOVES, (NUM_MOVES,))
# Beyond this many agents the least-travel pairing (over N! pairings) is not computed, and the
# assignment metric is left out.
ASSIGNMENT_MAX_N = 6


def check_reward(reward: str) -> None:
    if reward not in REWARDS:
        raise ValueError(f"mpe-spread: reward must be one of {', '.join(REWARDS)}, got {reward!r}")


def check_collision_penalty(collision_penalty, reward: str) -> float:
    """``collision_penalty``: what each touching pair costs the team reward per step, in units of
    the original MPE's (-1 to each of the two agents, 1.0). Only team_sum takes another value:
    mpe2's own reward computes its collisions inside mpe2."""
    if isinstance(collision_penalty, bool) or not isinstance(collision_penalty, (int, float)) or collision_penalty < 0:
        raise ValueError(f"mpe-spread: collision_penalty is a number >= 0, got {collision_penalty!r}")
    if collision_penalty != 1.0 and reward != "team_sum":
        raise ValueError(f"mpe-spread: collision_penalty applies to reward='team_sum', not {reward!r}")
    return float(collision_penalty)


def check_observe_agents(observe_agents) -> bool:
    """``observe_agents=False`` is the paper's Cooperative Navigation (its Fig. 9d: the agents
    "know the beacons' coordinates, but not each others' positions"): each observation drops the
    other agents' relative positions, which mpe2's partial observability cannot (it needs at
    least one neighbour). Then only messages tell an agent where its teammates are."""
    if not isinstance(observe_agents, bool):
        raise ValueError(f"mpe-spread: observe_agents is true or false, got {observe_agents!r}")
    return observe_agents


def check_agent_radius(agent_radius, observe_agents: bool) -> float | None:
    """``agent_radius=r``: local sensing. An agent sees a teammate's relative position only while
    the teammate is closer than r; the slot reads (0, 0) otherwise and the slots keep the world
    order (mpe2's ``knn_mode="masked"``). mpe2's own ``radius`` hides far landmarks as well, which
    would change the task; this hides teammates only, so the messages carry where the far ones are."""
    if agent_radius is None:
        return None
    if isinstance(agent_radius, bool) or not isinstance(agent_radius, (int, float)) or not agent_radius > 0:
        raise ValueError(f"mpe-spread: agent_radius is a distance > 0, got {agent_radius!r}")
    if not observe_agents:
        raise ValueError("mpe-spread: agent_radius needs observe_agents=true: without it no teammate is seen")
    return float(agent_radius)


def seen_within(offsets: np.ndarray, radius: float | None, axis: int) -> np.ndarray:
    """``offsets`` (relative positions, x and y along ``axis``) with every one at a distance of
    ``radius`` or more set to 0; all of them when ``radius`` is None."""
    if radius is None:
        return offsets
    near = np.sqrt(np.sum(np.square(offsets), axis=axis, keepdims=True)) < radius
    return np.where(near, offsets, 0.0)


def least_travel(distances: np.ndarray) -> np.ndarray | None:
    """[B, N]: each agent's landmark in the pairing with the least summed distance, from
    distances [B, agents, landmarks]; None above ASSIGNMENT_MAX_N agents."""
    return best_assignment(distances) if distances.shape[1] <= ASSIGNMENT_MAX_N else None


def spread_metrics(n: int, mean: float, final: float, collisions: int, steps: int, occupied: int,
                   assignment_optimal: bool | None = None) -> dict:
    """Every reading of Table 2's Cooperative Navigation numbers, from one episode's counts (both
    backends build their record here, so they agree by construction).

    ``assignment_optimal``: whether every agent ends nearest to its landmark of the least-travel
    pairing from the episode's start. A team that learned a fixed pairing (agent i always takes
    the same landmark, whatever the layout) scores about 1/N! on it, one that assigns the
    landmarks by the layout close to 1.
    """
    record = {"min_dist_sum": mean, "final_min_dist_sum": final,
              "min_dist_per_landmark": mean / n, "final_min_dist_per_landmark": final / n,
              "collisions": collisions, "collisions_benchmark": steps * n + 2 * collisions,
              "occupied_final": occupied}
    if assignment_optimal is not None:
        record["assignment_optimal"] = float(assignment_optimal)
    return record


class SpreadCore(MPECore):
    name = "mpe-spread"

    def __init__(self, num_envs: int = 1, N: int = 3, local_ratio: float = 0.5, max_cycles: int = 25,
                 continuous_actions: bool = False, builtin_comm: bool = False, render_mode=None,
                 dynamic_rescaling: bool = True, benchmark_data: bool = False, curriculum: bool = False,
                 terminate_on_success: bool = False, num_agent_neighbors=None, num_landmark_neighbors=None,
                 radius=None, knn_mode: str = "compact", reward: str = "mpe2", observe_agents: bool = True,
                 collision_penalty: float = 1.0, agent_radius: float | None = None):
        check_reward(reward)
        self.reward = reward
        self.collision_penalty = check_collision_penalty(collision_penalty, reward)
        refuse_unported(self.name, False, render_mode, curriculum, num_agent_neighbors,
                        num_landmark_neighbors, radius, knn_mode)
        if not 0.0 <= local_ratio <= 1.0:
            raise ValueError(f"{self.name}: local_ratio is a proportion in [0, 1], got {local_ratio}")
        if N < 1:
            raise ValueError(f"{self.name}: N must be >= 1, got {N}")
        super().__init__(num_envs)
        self.N = N
        self.local_ratio = local_ratio
        self.builtin_comm = bool(builtin_comm)
        self.observe_agents = check_observe_agents(observe_agents)
        self.agent_radius = check_agent_radius(agent_radius, self.observe_agents)
        self.num_agents = N
        seen = 2 * (N - 1) if self.observe_agents else 0
        obs_dim = 4 + 2 * N + seen + (DIM_C * (N - 1) if self.builtin_comm else 0)
        self.obs_dims = (obs_dim,) * N
        self.world_obs_dims = self.obs_dims
        self.num_actions = (NUM_MOVES,) * N  # the Discrete moves, or continuous_actions' 5 values
        self.continuous_actions = bool(continuous_actions)
        self.action_boxes = (MOVE_WEIGHTS,) * N if self.continuous_actions else ()
        self.roles = ("agent",) * N
        self.state_dim = N * obs_dim
        self.shared_reward = local_ratio == 0 or reward == "team_sum"
        self._build_world([Body(size=AGENT_SIZE, movable=True, collide=True)] * N,
                          [Body(collide=False)] * N, max_cycles, terminate_on_success)
        self._others = np.array([[o for o in range(N) if o != i] for i in range(N)], np.int64).reshape(N, N - 1)
        self._contact = AGENT_SIZE + AGENT_SIZE
        self._not_self = ~np.eye(N, dtype=bool)[:, :, None]
        self._min_dist_total = np.zeros(num_envs)
        self._min_dist_final = np.zeros(num_envs)
        self._collisions = np.zeros(num_envs, np.int64)
        # Each agent's landmark in the least-travel pairing (None: too many agents to pair).
        self._pairing = np.zeros((num_envs, N), np.int64) if N <= ASSIGNMENT_MAX_N else None
        self.reset_copies(np.arange(num_envs))

    def _draw(self, idx, rngs):
        # uniform(-1, +1, 2) for each agent, then for each landmark
        self._place(idx, slice(None), [rng.random((2 * self.N, 2)) for rng in rngs], low=-1.0)

    def _start_episodes(self, idx):
        self._min_dist_total[idx] = 0.0
        self._min_dist_final[idx] = 0.0
        self._collisions[idx] = 0
        if self._pairing is not None:
            self._pairing[idx] = least_travel(self._agent_landmark()[:, :, idx].transpose(2, 0, 1))

    def _agent_landmark(self) -> np.ndarray:
        """[agents, landmarks, B]: every agent's distance to every landmark, now."""
        return self.distance(self.pos[: self.N][:, None], self.pos[self.N:][None, :])

    def _closest(self) -> np.ndarray:
        """[landmarks, B]: the closest agent's distance to each landmark (mpe2's min(dists))."""
        return self._agent_landmark().min(axis=0)

    def step(self, actions):
        actions = np.asarray(actions)
        self._move(actions[:, :, :NUM_MOVES].transpose(1, 0, 2) if self.continuous_actions else actions.T % NUM_MOVES)
        closest = self._closest()
        team = 0.0 - closest[0]  # global_reward: rew = 0; rew -= min(dists), landmark by landmark
        for lm in range(1, self.N):
            team = team - closest[lm]
        agents = self.pos[: self.N]
        touching = (self.distance(agents[:, None], agents[None, :]) < self._contact) & self._not_self
        local = 0.0 - touching.sum(axis=1)  # reward: -1.0 per other agent in contact
        if self.reward == "team_sum":  # the original MPE's, as envs/mpe/spread_mpe2.py computes it
            pairs = touching.sum(axis=(0, 1)) // 2
            rewards = np.broadcast_to(self.N * team - 2.0 * self.collision_penalty * pairs, local.shape).copy()
        else:
            rewards = team * (1 - self.local_ratio) + local * self.local_ratio
        # The adapter's metric sums each copy's row (numpy's pairwise sum from 8 landmarks on).
        self._min_dist_final = np.ascontiguousarray(closest.T).sum(axis=1)
        self._min_dist_total += self._min_dist_final
        self._collisions += touching.sum(axis=(0, 1)) // 2
        done, truncated = self._end((closest < CAPTURE_RADIUS).all(axis=0))
        return StepResult(self._per_copy(rewards), self._agent_done(done), done, truncated)

    def _world_obs_t(self):
        n, b = self.N, self.num_envs
        agents, landmarks = self.pos[:n], self.pos[n:]
        obs = np.zeros((n, self.obs_dims[0], b))
        obs[:, 0:2] = self.vel[:n]
        obs[:, 2:4] = agents
        obs[:, 4: 4 + 2 * n] = (landmarks[None, :] - agents[:, None]).reshape(n, 2 * n, b)
        if self.observe_agents:
            others = agents[self._others] - agents[:, None]  # [N, N-1, 2, B], world order
            others = seen_within(others, self.agent_radius, axis=2)
            obs[:, 4 + 2 * n: 4 + 2 * n + 2 * (n - 1)] = others.reshape(n, 2 * (n - 1), b)
        # builtin_comm: the other agents' comm states, always 0 (spread's agents are silent)
        return obs

    def episodes_metrics(self, idx):
        steps = self.t[idx]
        closest = self._closest()[:, idx]
        final = self._min_dist_final[idx].copy()
        if not steps.all():  # no step yet: the initial state's value (as the adapter)
            final[steps == 0] = np.ascontiguousarray(closest[:, steps == 0].T).sum(axis=1)
        mean = np.where(steps > 0, self._min_dist_total[idx] / np.maximum(steps, 1), final)
        occupied = (closest < CAPTURE_RADIUS).sum(axis=0)
        optimal = [None] * len(idx)
        if self._pairing is not None:
            nearest = self._agent_landmark()[:, :, idx].argmin(axis=1).T  # [copies, agents]
            optimal = (nearest == self._pairing[idx]).all(axis=1).tolist()
        return [spread_metrics(self.N, m, f, c, n, o, a) for m, f, c, n, o, a in zip(
            mean.tolist(), final.tolist(), self._collisions[idx].tolist(), steps.tolist(), occupied.tolist(),
            optimal)]
