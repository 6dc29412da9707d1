"""One acting step for all who act (a3c2/algo/acting.py): training's rollout, the Python API's
TeamPolicy and a deployed agent's core give the same actions and messages on the same inputs,
greedy and sampled, with and without the GRU, for Discrete and Box actions (both Box heads)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import envs
from a3c2 import api
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.credit_teams import hearing_mask
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.loss import policy_logits
from a3c2.algo.rollout import RolloutCollector
from a3c2.algo.seeding import stream_seed
from a3c2.net.kumaraswamy_head import concentrations, kumaraswamy_median, kumaraswamy_quantile
from a3c2.tools.live_policy import TeamPolicy
from deploy.agent_core import AgentCore
from deploy.messages import (
    Action,
    Message,
    decode_from_agent,
    decode_msg,
    decode_observation,
    encode_action,
    encode_msg,
    encode_observation,
)
from deploy.policy import policy_from_params
from deploy.team_layout import layout_of
from deploy.world_core import WorldCore
from envs import contract
from envs.hearing_graph import heard_roles, heard_senders, hears_array

ECHO = "tests.box_env_fixture:make"
SEED = 5
RUN = "acting-test"

# (config, steps): every run below stays inside the first episode, where the three agree step for step.
CASES = {
    "discrete": (dict(preset="hidden-reward", actor_gru=False), 8),
    "discrete-gru": (dict(preset="hidden-reward"), 8),  # the preset's actor has a GRU
    "traffic-gru": (dict(preset="traffic", actor_gru=True), 8),  # local topology, roles, cars entering
    "box": (dict(env=ECHO, env_kwargs={"length": 12}, comm_channels=4, action_dist="gaussian"), 10),
    "box-gru": (dict(env=ECHO, env_kwargs={"length": 12}, comm_channels=4, action_dist="gaussian", actor_gru=True), 10),
    "box-kumaraswamy": (dict(env=ECHO, env_kwargs={"length": 12}, comm_channels=4, action_dist="kumaraswamy"), 10),
    "box-kumaraswamy-gru": (dict(env=ECHO, env_kwargs={"length": 12}, comm_channels=4, action_dist="kumaraswamy",
                                 actor_gru=True), 10),
}


def setup(case: str, **channel):
    fields, steps = CASES[case]
    cfg = api.make_config(**fields, **channel)
    shape = EnvShape.probe(cfg)
    team = build_team(cfg, shape, seed=1)
    # Away from the initial weights, so greedy actions differ between agents and steps, the
    # messages matter to them and the GRU state does (less for Box means, which would saturate).
    torch.manual_seed(2)
    with torch.no_grad():
        for p in team.param_list():
            p.add_((0.05 if team.continuous else 0.3) * torch.randn_like(p))
    return cfg, shape, team, steps


def rollout_steps(cfg, team, steps: int, greedy: bool):
    """Each step's {agent: (action as the env gets it, message)} of training's collector, one env copy."""
    vec = envs.make_vec(cfg.env.name, 1, seed=SEED, **cfg.env.kwargs)
    seen = []

    def record(view):
        seen.append({int(j): (np.array(view.actions[0, j]), view.messages[0, j].copy())
                     for j in np.flatnonzero(view.alive[0])})

    ro = RolloutCollector(cfg, team, vec, SEED, greedy=greedy).collect(steps, on_step=record)
    vec.close()
    assert ro.episodes == []  # still the first episode
    return seen, ro


def policy_steps(cfg, shape, team, steps: int, greedy: bool):
    """The same for the Python API's TeamPolicy, fed by one ParallelEnv as a user feeds it."""
    env = envs.make(cfg.env.name, **cfg.env.kwargs)
    agents = list(env.possible_agents)
    index = {a: j for j, a in enumerate(agents)}
    roles = contract.graph_roles(env)
    policy = TeamPolicy(cfg, team, shape, greedy=greedy, seed=SEED, hearing=hearing_mask(cfg, shape.teams(cfg)))
    obs, _ = env.reset(seed=SEED)
    seen = []
    for _ in range(steps):
        graph = None
        if contract.restricts_hearing(env):
            graph = env.communication_roles() if roles else env.communication_graph()
        actions = policy.act(obs, graph)
        sent = policy._sent[0].numpy()  # what the team said at this step (it reaches them at the next)
        seen.append({index[a]: (np.array(actions[a]), sent[index[a]].copy()) for a in obs})
        obs, *_ = env.step(actions)
        obs = {a: obs[a] for a in env.agents}  # a car that left has a last observation, and no more steps
    env.close()
    return seen


def deployed_steps(cfg, shape, team, steps: int, greedy: bool):
    """The same for deployed agents: each agent's core (deploy/agent_core.py) with its own networks,
    over the real payloads, in lockstep with the world's core, as ``deploy.serial`` runs them."""
    env = envs.make(cfg.env.name, **cfg.env.kwargs)
    layout = layout_of(env, cfg)
    world = WorldCore(env, layout, SEED)
    hearing = hearing_mask(cfg, shape.teams(cfg))
    params = team.param_arrays()
    cores = {j: AgentCore(cfg, layout, j, policy_from_params(cfg, shape, j, params), stream_seed(SEED, j), greedy,
                          hearing) for j in range(len(layout.agents))}
    world.begin_episode()
    newest: dict[int, Message] = {}
    seen = []
    for _ in range(steps):
        actions, sent, step = {}, {}, {}
        for j in world.live():
            o = decode_observation(encode_observation(RUN, layout, world.observation(j)), RUN, layout, j)
            action, content = cores[j].decide(o, newest)
            sent[j] = decode_msg(encode_msg(RUN, layout, Message(j, o.episode, o.step, content, 0)), RUN, layout, j)
            actions[j] = decode_from_agent(encode_action(RUN, layout, Action(j, o.episode, o.step, action, 0)),
                                           RUN, layout, j).action
            step[j] = (np.array(actions[j]), np.array(content))
        newest.update(sent)
        outcome = world.step(actions, set(cores))
        for j in outcome.ended:
            cores[j].end_part()
        assert outcome.episode_end is None
        seen.append(step)
    env.close()
    return seen


def assert_same_steps(a, b, exact: bool = True):
    assert len(a) == len(b)
    for t, (x, y) in enumerate(zip(a, b)):
        assert sorted(x) == sorted(y), t
        for j in x:
            for u, v in zip(x[j], y[j]):
                if exact:
                    np.testing.assert_array_equal(u, v, err_msg=f"step {t}, agent {j}")
                else:  # a lone agent's row through the networks may round a last bit apart from the team's
                    np.testing.assert_allclose(u, v, rtol=1e-5, atol=1e-6, err_msg=f"step {t}, agent {j}")


def assert_says_something(seen, continuous: bool):
    """The numbers compared are not trivial: actions differ between steps or agents, messages vary."""
    actions = np.concatenate([np.ravel(a) for step in seen for a, _ in step.values()])
    messages = np.concatenate([m for step in seen for _, m in step.values()])
    assert len(np.unique(actions)) > (3 if continuous else 1)
    assert np.abs(messages).max() > 0.05 and messages.std() > 0.01


@pytest.mark.parametrize("case", list(CASES))
def test_greedy_training_python_api_and_a_deployed_agent_act_alike(case):
    """A perfect channel (no draws: each deployed agent's own generators never enter), greedy."""
    cfg, shape, team, steps = setup(case)
    trained, ro = rollout_steps(cfg, team, steps, greedy=True)
    assert_says_something(trained, team.continuous)
    assert_same_steps(trained, policy_steps(cfg, shape, team, steps, greedy=True))
    deployed = deployed_steps(cfg, shape, team, steps, greedy=True)
    assert_same_steps(trained, deployed, exact=False)
    if not team.continuous:
        # Discrete actions are integers: the argmax is the same exactly, not nearly.
        assert [{j: int(a) for j, (a, _) in s.items()} for s in trained] == \
               [{j: int(a) for j, (a, _) in s.items()} for s in deployed]
    if cfg.model.actor_gru:
        assert ro.hidden0 is not None and float(ro.keep_hidden[1:].sum()) > 0  # the carry was used


@pytest.mark.parametrize("case", ["discrete", "discrete-gru", "traffic-gru", "box-gru", "box-kumaraswamy",
                                  "box-kumaraswamy-gru"])
def test_sampled_training_and_the_python_api_draw_alike_through_a_lossy_channel(case):
    """Same seed, same draws: the collector and TeamPolicy take the torch generator's samples and the
    channel's loss, noise and jumble draws in one order."""
    cfg, shape, team, steps = setup(case, p_loss=0.3, noise=0.2, p_jumble=0.2)
    trained, ro = rollout_steps(cfg, team, steps, greedy=False)
    greedy, _ = rollout_steps(cfg, team, steps, greedy=True)
    assert ro.messages_lost > 0
    assert_says_something(trained, team.continuous)
    assert_same_steps(trained, policy_steps(cfg, shape, team, steps, greedy=False))
    differ = [not np.array_equal(trained[t][j][0], greedy[t][j][0]) for t in range(steps)
              for j in trained[t] if j in greedy[t]]
    assert any(differ)  # sampled, not greedy


def test_a_deployed_box_agent_samples_the_teams_gaussian_with_its_own_generator():
    """Echo's observations do not depend on the actions, so a sampled episode sees the greedy one's
    inputs: each deployed agent's action is the team's mean plus exp(log_std) times the next normal
    draws of the agent's own generator (stream_seed(seed, j)), clipped into its Box."""
    cfg, shape, team, steps = setup("box-gru")
    _, ro = rollout_steps(cfg, team, steps, greedy=True)
    means = ro.actions[:, 0]  # [T, J, A], unclipped
    std = team.action_log_std().detach().exp()
    gens = [torch.Generator().manual_seed(stream_seed(SEED, j)) for j in range(2)]
    expected = [{j: np.clip((means[t, j] + std[j] * torch.randn((1, 2), generator=gens[j])[0]).numpy(), -1, 1)
                 for j in range(2)} for t in range(steps)]
    deployed = deployed_steps(cfg, shape, team, steps, greedy=False)
    for t in range(steps):
        for j in range(2):
            np.testing.assert_allclose(deployed[t][j][0], expected[t][j], rtol=1e-5, atol=1e-6)
    assert np.abs(np.stack([deployed[t][j][0] - means[t, j].numpy() for t in range(steps)
                            for j in range(2)])).max() > 0.1


@pytest.mark.parametrize("case", ["box-kumaraswamy", "box-kumaraswamy-gru"])
def test_a_deployed_kumaraswamy_agent_draws_the_teams_quantile_with_its_own_generator(case):
    """As above for the Kumaraswamy head: each deployed agent's action is low + (high - low) times
    the inverse CDF, at the team's concentrations, of the next uniform draws of the agent's own
    generator. The concentrations are the loss's, recomputed from the greedy rollout's record, whose
    actions are their medians."""
    cfg, shape, team, steps = setup(case)
    _, ro = rollout_steps(cfg, team, steps, greedy=True)
    with torch.no_grad():
        a, b = concentrations(policy_logits(team, build_channel(cfg, shape), ro)[0][:, 0])  # [T, J, A]
    np.testing.assert_allclose(ro.actions[:, 0].numpy(), kumaraswamy_median(a, b).numpy(), rtol=1e-5, atol=1e-6)
    gens = [torch.Generator().manual_seed(stream_seed(SEED, j)) for j in range(2)]
    expected = [{j: (2 * kumaraswamy_quantile(a[t, j], b[t, j], torch.rand((1, 2), generator=gens[j])[0]) - 1).numpy()
                 for j in range(2)} for t in range(steps)]
    deployed = deployed_steps(cfg, shape, team, steps, greedy=False)
    for t in range(steps):
        for j in range(2):
            np.testing.assert_allclose(deployed[t][j][0], expected[t][j], rtol=1e-5, atol=1e-5)
            assert (np.abs(deployed[t][j][0]) < 1).all()
    medians = 2 * kumaraswamy_median(a, b).numpy() - 1
    assert np.abs(np.stack([deployed[t][j][0] - medians[t, j] for t in range(steps) for j in range(2)])).max() > 0.1


def test_the_graph_helper_turns_both_dict_forms_into_the_array_and_back():
    index = {"a": 0, "b": 1, "c": 2}
    heard = hears_array({"a": ["b", "c"], "b": [], "c": ["a"]}, index)
    assert heard.dtype == np.uint8 and heard.tolist() == [[0, 1, 1], [0, 0, 0], [1, 0, 0]]
    roles = hears_array({"a": {"b": 2}, "c": {"a": 0, "b": 1}}, index)
    assert roles.tolist() == [[0, 3, 0], [0, 0, 0], [1, 2, 0]]
    assert heard_roles(roles, index, ["a", "b", "c"]) == {"a": {"b": 2}, "b": {}, "c": {"a": 0, "b": 1}}
    assert heard_senders(heard, index, ["a", "c"]) == {"a": ["c"], "c": ["a"]}  # b is not live
    assert heard_senders(None, index, ["a", "b"]) == {"a": ["b"], "b": ["a"]}
