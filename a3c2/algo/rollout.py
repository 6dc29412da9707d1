"""Acting in B vectorized environments with a team's local networks, and the record it leaves for
the loss (docs/INTERNALS.md, "a3c2/algo/rollout.py").

The record holds what the loss needs to recompute every message and policy with autograd:
observations, actions, rewards, who was present, and the channel's draws (deliveries, noise,
jumble), so the loss replays exactly the channel the team acted through. A message sent at the
last step of a rollout is heard at the first step of the next; the collector carries that send
(its observation and draws) over, so the next rollout recomputes it with the parameters it acts
with, and every message gets its gradient once (the one-step overlap).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from a3c2.algo.acting import act_step
from a3c2.algo.channel import Channel
from a3c2.algo.channel_draws import ChannelDraws, draw, silent_draws
from a3c2.algo.credit_teams import hearing_mask, return_parts, teams_of
from a3c2.algo.episode_stats import with_part_returns
from a3c2.algo.team_networks import Team
from a3c2.config import Config


@dataclass
class Rollout:
    obs: torch.Tensor  # [T+1, B, J, D]: acted on at 0..T-1; obs[T] bootstraps
    critic_in: torch.Tensor  # [T+1, B, J, C]: obs or the global state, after the messages heard (--critic-hears)
    send_obs: torch.Tensor  # [T, B, J, D]: observations whose messages arrive at steps 0..T-1
    delivered: torch.Tensor  # [T, B, Jr, Js]: delivery of the messages arriving at step t
    noise: torch.Tensor | None  # [T, B, Jr, Js, CC]
    jumbled: torch.Tensor | None  # [T, B, Jr, Js]
    actions: torch.Tensor  # [T, B, J] int64; a continuous team's [T, B, J, A] float32, as sampled (unclipped)
    rewards: torch.Tensor  # [T, B, J]
    ended: torch.Tensor  # [T, B, J] 1.0 where the agent's part ended at that step
    alive: torch.Tensor  # [T, B, J] 1.0 where the agent acted
    keep_hidden: torch.Tensor | None  # [T, B, J] 1.0 where the GRU state carries over into step t
    hidden0: torch.Tensor | None  # [B, J, H] GRU state entering step 0 (before keep_hidden[0])
    episodes: list[dict] = field(default_factory=list)  # episodes that finished in this rollout
    messages_attempted: int = 0
    messages_lost: int = 0
    roles: torch.Tensor | None = None  # [T, B, Jr, Js] int8 sender roles (receive=roles)

    @property
    def env_steps(self) -> int:
        return self.actions.shape[0] * self.actions.shape[1]

    @property
    def agent_steps(self) -> int:
        return int(self.alive.sum().item())


@dataclass
class StepView:
    """What the team does at one step, shown to an observer (``collect(on_step=...)``) just before
    the environment steps; the environment's own state at this step is still in the VecEnv."""

    t: int  # step index within the rollout
    obs: np.ndarray  # [B, J, D]
    alive: np.ndarray  # [B, J]
    messages: np.ndarray  # [B, J, M]: what each agent sends at this step
    actions: np.ndarray  # [B, J]; a continuous team's [B, J, A], as the env gets them (clipped)


class RolloutCollector:
    """Steps a VecEnv with a team and records rollouts of t_max steps."""

    def __init__(self, cfg: Config, team: Team, vec, seed: int, greedy: bool = False):
        self.cfg, self.team, self.vec, self.greedy = cfg, team, vec, greedy
        self.cc = cfg.model.comm_channels
        teams = teams_of(cfg, vec)
        self.channel = Channel(cfg.channel, vec.num_agents, self.cc, vec.graph_roles, teams.index)
        self.hearing = hearing_mask(cfg, teams)
        self.return_parts = return_parts(teams, vec.roles)
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator().manual_seed(seed)
        self.centralized, self.hears = cfg.model.centralized_critic, cfg.model.critic_hears
        first = vec.reset(seed)
        b, j = vec.num_envs, vec.num_agents
        self.obs, self.alive = first.obs, first.alive
        self.prev_send_obs = np.zeros_like(first.obs)
        self.prev_draws = silent_draws(b, j)
        self.hidden = torch.zeros(b, j, team.gru_size) if team.gru_size else None
        self.keep = np.zeros((b, j), np.float32)

    def _critic_input(self, obs: np.ndarray, rc: torch.Tensor) -> np.ndarray:
        seen = obs
        if self.centralized:
            state = self.vec.state()
            seen = np.broadcast_to(state[:, None, :], (*obs.shape[:2], state.shape[-1]))
        return np.concatenate([rc.numpy(), seen], axis=-1) if self.hears else seen

    @torch.no_grad()
    def collect(self, t_max: int, on_step=None) -> Rollout:
        vec, team = self.vec, self.team
        b, j, d = self.obs.shape
        obs_buf = np.zeros((t_max + 1, b, j, d), np.float32)
        send_buf = np.zeros((t_max, b, j, d), np.float32)
        deliv_buf = np.zeros((t_max, b, j, j), np.float32)
        noise_buf = np.zeros((t_max, b, j, j, self.cc), np.float32) if self.cfg.channel.noise > 0 and self.cc else None
        jumble_buf = np.zeros((t_max, b, j, j), bool) if self.cfg.channel.p_jumble > 0 else None
        roles_buf = np.zeros((t_max, b, j, j), np.int8) if self.cfg.channel.receive == "roles" else None
        act_buf = (np.zeros((t_max, b, j, team.max_actions), np.float32) if team.continuous
                   else np.zeros((t_max, b, j), np.int64))
        rew_buf = np.zeros((t_max, b, j), np.float32)
        end_buf = np.zeros((t_max, b, j), np.float32)
        alive_buf = np.zeros((t_max, b, j), np.float32)
        keep_buf = np.zeros((t_max, b, j), np.float32) if self.hidden is not None else None
        hidden0 = self.hidden.clone() if self.hidden is not None else None
        episodes, attempted, lost = [], 0, 0

        bufs = (deliv_buf, noise_buf, jumble_buf, roles_buf)
        # The message arriving at step 0 is recomputed with the parameters this rollout acts with.
        rc = self.channel.receive_draws(team.messages(torch.from_numpy(self.prev_send_obs)), self.prev_draws)
        critic_buf = np.zeros((t_max + 1, b, j, self._critic_input(self.obs, rc).shape[-1]), np.float32)
        for t in range(t_max):
            obs_buf[t] = self.obs
            send_buf[t] = self.prev_send_obs  # whose messages arrive at this step, and how
            self._store_draws(t, self.prev_draws, *bufs)
            critic_buf[t] = self._critic_input(self.obs, rc)
            alive_buf[t] = self.alive
            if self.hidden is not None:
                keep_buf[t] = self.keep
            acted = act_step(team, torch.from_numpy(self.obs), rc, self.hidden, self.keep, self.alive, self.gen,
                             self.greedy, vec.action_boxes)
            if on_step is not None:
                on_step(StepView(t, self.obs, self.alive, acted.messages.numpy(), acted.env_actions))
            step = vec.step(acted.env_actions)
            act_buf[t], rew_buf[t], end_buf[t] = acted.actions, step.rewards, step.agent_done
            # Routed by the graph of the receiving step, as the paper's reference does: a car that
            # has just reached an approach hears the crossing car it must now negotiate with.
            draws = draw(self.cfg.channel, self.rng, self.cc, step.graph, self.alive, step.alive, ~step.done,
                             self.hearing)
            attempted += draws.attempted
            lost += draws.lost
            self.prev_send_obs, self.prev_draws = self.obs, draws
            rc = self.channel.receive_draws(acted.messages, draws)
            if self.hidden is not None:
                self.hidden = acted.hidden
                self.keep = (self.alive & step.alive & ~step.done[:, None]).astype(np.float32)
            self.obs, self.alive = step.obs, step.alive
            episodes += with_part_returns(step.episodes, self.return_parts, vec.shared_reward)
        obs_buf[t_max] = self.obs
        critic_buf[t_max] = self._critic_input(self.obs, rc)

        def as_t(array: np.ndarray | None) -> torch.Tensor | None:
            return None if array is None else torch.from_numpy(array)
        return Rollout(
            obs=as_t(obs_buf), critic_in=as_t(critic_buf), send_obs=as_t(send_buf),
            delivered=as_t(deliv_buf), noise=as_t(noise_buf), jumbled=as_t(jumble_buf),
            actions=as_t(act_buf), rewards=as_t(rew_buf), ended=as_t(end_buf), alive=as_t(alive_buf),
            keep_hidden=as_t(keep_buf), hidden0=hidden0, roles=as_t(roles_buf),
            episodes=episodes, messages_attempted=attempted, messages_lost=lost,
        )

    @staticmethod
    def _store_draws(t, draws: ChannelDraws, deliv_buf, noise_buf, jumble_buf, roles_buf) -> None:
        drawn = (draws.delivered, draws.noise, draws.jumbled, draws.roles)
        for buf, value in zip((deliv_buf, noise_buf, jumble_buf, roles_buf), drawn):
            if buf is not None and value is not None:
                buf[t] = value
