"""A trained team acting in one PettingZoo environment, step by step: observations in, actions out,
the messages kept between steps (docs/INTERNALS.md, "a3c2/tools/live_policy.py")."""

from __future__ import annotations

import numpy as np
import torch

from a3c2.algo.acting import act_step
from a3c2.algo.channel import Channel
from a3c2.algo.channel_draws import draw, silent_draws
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.team_networks import Team
from a3c2.config import Config
from envs.hearing_graph import hears_array


class TeamPolicy:
    def __init__(self, cfg: Config, team: Team, shape: EnvShape, greedy: bool = True, seed: int = 0,
                 hearing: np.ndarray | None = None):
        self.cfg, self.team, self.greedy = cfg, team, greedy
        self.action_boxes = shape.action_boxes  # a continuous team's Box per agent (envs/box_actions.py)
        self.agents = list(shape.agent_names)
        self.obs_dims = shape.obs_dims
        self._index = {a: j for j, a in enumerate(self.agents)}
        self.cc = cfg.model.comm_channels
        self.channel = Channel(cfg.channel, len(self.agents), self.cc, shape.graph_roles)
        self.hearing = hearing  # [J, J] under --hear team (a3c2/algo/credit_teams.py), else None
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator().manual_seed(seed)
        self.reset()

    def reset(self) -> None:
        """A new episode: nothing was said before its first step."""
        j = len(self.agents)
        self._sent: torch.Tensor | None = None  # [1, J, message_dim] of the previous step
        self._alive = np.zeros((1, j), bool)
        self._hidden = torch.zeros(1, j, self.team.gru_size) if self.team.gru_size else None

    @torch.no_grad()
    def act(self, obs: dict, graph: dict | None = None) -> dict:
        """Actions {agent: int} for the agents in ``obs`` (the live ones); a continuous team's are
        float32 vectors {agent: array}, sampled from the Box head (the Gaussian's mean or the
        Kumaraswamy's median if greedy) and clipped or scaled into the agent's Box.

        ``graph``: where the environment restricts hearing (``--topology local``), its
        ``communication_graph()`` at this step (receiver -> the senders it hears), or its
        ``communication_roles()`` (receiver -> {sender: role}); None = everyone hears everyone.
        """
        j, d = len(self.agents), max(self.obs_dims)
        x = np.zeros((1, j, d), np.float32)
        alive = np.zeros((1, j), bool)
        for agent, value in obs.items():
            if agent not in self._index:
                raise ValueError(f"unknown agent {agent!r}; the team's agents are {self.agents}")
            k = self._index[agent]
            flat = np.asarray(value, np.float32).ravel()
            if flat.size != self.obs_dims[k]:
                raise ValueError(f"agent {agent!r}'s observation has {flat.size} values, the team was trained on "
                                 f"{self.obs_dims[k]}")
            x[0, k, : flat.size] = flat
            alive[0, k] = True
        if self._sent is None:
            draws = silent_draws(1, j)
        else:
            draws = draw(self.cfg.channel, self.rng, self.cc, self._graph(graph), self._alive, alive,
                         np.ones(1, bool), self.hearing)
        sent = self._sent if self._sent is not None else torch.zeros(1, j, self.team.message_dim)
        rc = self.channel.receive_draws(sent, draws)
        # The GRU carries over only for agents present at both steps (reset() clears the last one).
        acted = act_step(self.team, torch.from_numpy(x), rc, self._hidden, self._alive & alive, alive, self.gen,
                         self.greedy, self.action_boxes)
        self._sent, self._hidden, self._alive = acted.messages, acted.hidden, alive
        actions = acted.env_actions[0]
        if self.team.continuous:
            return {agent: actions[self._index[agent], : self.action_boxes[self._index[agent]].dim] for agent in obs}
        return {agent: int(actions[self._index[agent]]) for agent in obs}

    def _graph(self, graph: dict | None) -> np.ndarray | None:
        return None if graph is None else hears_array(graph, self._index)[None]
