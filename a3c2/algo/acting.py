"""One acting step of a team, the same for training's rollout, the Python API's step-by-step policy
and a deployed agent (docs/INTERNALS.md, "a3c2/algo/acting.py"): observations, the received input
and the GRU state in; messages, actions and the next GRU state out.

``nets`` is a ``Team`` (every agent, ``[..., J, ...]``) or a deployed agent's policy (its own
group's networks, ``[1, ...]``): anything with ``messages(obs)``, ``logits(obs, rc, hidden)``,
``continuous``, ``action_dist``, ``action_squash`` and ``action_log_std()``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from a3c2.net.gaussian_head import sample_gaussian
from a3c2.net.kumaraswamy_head import concentrations, sample_kumaraswamy
from envs.box_actions import scale_unit_actions, to_env_actions


@dataclass
class Acted:
    actions: np.ndarray  # [..., J] int64, or a Box team's [..., J, A] float32 as drawn (unclipped); 0 where absent
    env_actions: np.ndarray  # what the env gets: ``actions``, a Box team's clipped, squashed or scaled into its Box
    messages: torch.Tensor  # [..., J, message_dim]: what each agent sends at this step
    hidden: torch.Tensor | None  # [..., J, H]: the GRU state after this step; None without a GRU


def sample_actions(logits: torch.Tensor, generator: torch.Generator, greedy: bool = False) -> torch.Tensor:
    """One action per row of logits [..., A] (padded actions are never picked), Gumbel-max."""
    if greedy:
        return logits.argmax(-1)
    u = torch.rand(logits.shape, generator=generator).clamp_(min=1e-20)
    return (logits - torch.log(-torch.log(u))).argmax(-1)


def team_actions(nets, head: torch.Tensor, generator: torch.Generator, greedy: bool = False) -> torch.Tensor:
    """Actions from the policy head's outputs [..., J, A]: one integer per agent [..., J], or a
    continuous team's float vectors [..., J, A] (a3c2/net/gaussian_head.py, greedy: the mean; or from
    outputs [..., J, 2A], a3c2/net/kumaraswamy_head.py, values in (0, 1), greedy: the median)."""
    if not nets.continuous:
        return sample_actions(head, generator, greedy)
    if nets.action_dist == "kumaraswamy":
        return sample_kumaraswamy(*concentrations(head), generator, greedy)
    return sample_gaussian(head, nets.action_log_std(), generator, greedy)


def env_actions_of(nets, actions: np.ndarray, boxes) -> np.ndarray:
    """What the env gets of the drawn ``actions``: a Discrete team's as they are, a Gaussian team's
    clipped (or squashed) into each Box, a Kumaraswamy team's x in (0, 1) as low + (high - low) * x.
    The record keeps the draw itself: its log-probability is the policy's, and the map, which has no
    parameter, is the env's side."""
    if not nets.continuous:
        return actions
    if nets.action_dist == "kumaraswamy":
        return scale_unit_actions(actions, boxes)
    return to_env_actions(actions, boxes, nets.action_squash)


def carried(hidden: torch.Tensor | None, keep: np.ndarray) -> torch.Tensor | None:
    """The GRU state entering a step: an agent's state of the step before where ``keep`` [..., J] is
    set, zeros elsewhere. Training's rule, which the loss replays from the rollout's record: a state
    carries over only for an agent that acted at the previous step of this episode and acts now."""
    if hidden is None:
        return None
    return hidden * torch.from_numpy(np.asarray(keep, np.float32)).unsqueeze(-1)


# Acting never needs a graph: the loss recomputes every message and policy with autograd from the
# rollout's record (a3c2/algo/loss.py), so nothing here is kept for a backward pass.
@torch.no_grad()
def act_step(nets, obs: torch.Tensor, rc: torch.Tensor, hidden: torch.Tensor | None, keep: np.ndarray,
             alive: np.ndarray, generator: torch.Generator, greedy: bool, boxes=()) -> Acted:
    """One step of the agents in ``obs`` [..., J, D] hearing ``rc`` [..., J, rc_dim]: ``hidden`` is
    the GRU state after their previous step and ``keep`` [..., J] who carries it (``carried``);
    ``alive`` [..., J] who acts (the others' actions are 0); ``boxes`` each agent's Box
    (``envs.box_actions``) where the team is continuous. Sampled with ``generator`` (one draw a
    step), or greedy: the most likely action, a Box team's mean clipped (or squashed) into its Box,
    or its Kumaraswamy median scaled into it."""
    messages = nets.messages(obs)
    head, hidden = nets.logits(obs, rc, carried(hidden, keep))
    actions = team_actions(nets, head, generator, greedy).numpy()
    actions = np.where(alive[..., None] if nets.continuous else alive, actions, 0)
    return Acted(actions, env_actions_of(nets, actions, boxes), messages, hidden)
