"""Rollouts in vectorized envs: auto-reset, episode boundaries and the one-step message overlap."""

import numpy as np
import torch

import envs
from a3c2.algo.build_team import build_channel, build_team
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.loss import a3c2_loss, advantages, policy_logits
from a3c2.algo.rollout import RolloutCollector
from a3c2.config import config_from_preset


def make_collector(b=4, greedy=False, model=None, **channel):
    cfg = config_from_preset("hidden-reward", {"model.comm_channels": 3, "model.size_x": 1, **(model or {})})
    for k, v in channel.items():
        setattr(cfg.channel, k, v)
    cfg.check()
    vec = envs.make_vec("hidden-reward", b, seed=5)
    shape = EnvShape.of(vec)
    team = build_team(cfg, shape, seed=0)
    return cfg, team, build_channel(cfg, shape), RolloutCollector(cfg, team, vec, seed=9, greedy=greedy)


def first_steps(ro):
    """[T, B] True where obs[t] is the first observation of a new episode (ended at t-1)."""
    ended_any = ro.ended.amax(-1) > 0
    first = torch.zeros_like(ended_any)
    first[1:] = ended_any[:-1]
    return first


def test_no_message_crosses_an_episode_boundary():
    cfg, team, channel, collector = make_collector()
    crossings = 0
    for _ in range(6):
        ro = collector.collect(25)
        first = first_steps(ro)
        assert ro.episodes, "hidden-reward episodes last at most 24 steps"
        crossings += int(first.sum())
        assert ro.delivered[first].abs().sum() == 0
        # The receivers' input at those steps is rc_initial (zeros) and no gradient reaches the
        # messages sent at the previous episode's last step.
        send = ro.send_obs.clone().requires_grad_(True)
        ro.send_obs = send
        sent = team.messages(send)
        rc = channel.receive(sent, ro.delivered, ro.noise, ro.jumbled)
        assert rc[first].abs().sum() == 0
        a3c2_loss(team, channel, ro, cfg.train).total.backward()
        assert send.grad[first].abs().sum() == 0
        assert send.grad[~first].abs().sum() > 0
    assert crossings > 0


def test_auto_reset_marks_every_agent_done_and_counts_episodes():
    _, _, _, collector = make_collector(b=3)
    ro = collector.collect(30)
    for ep in ro.episodes:
        assert 9 <= ep["length"] <= 24
    ended = ro.ended.numpy()
    assert ((ended.min(-1) == ended.max(-1))).all(), "hidden-reward ends for the whole team at once"
    assert int(ended[..., 0].sum()) == len(ro.episodes)


def test_one_step_overlap_carries_the_last_send_into_the_next_rollout():
    _, _, _, collector = make_collector(p_loss=0.3)
    first = collector.collect(10)
    second = collector.collect(10)
    torch.testing.assert_close(second.send_obs[0], first.obs[9])
    # The draw for the last send of the first rollout is replayed at step 0 of the second.
    assert second.delivered[0].sum() > 0 or first.ended[9].sum() > 0


def test_recomputed_policy_is_the_one_that_acted():
    _, team, channel, collector = make_collector(greedy=True)
    collector.collect(7)  # not the first rollout: step 0 receives real messages
    ro = collector.collect(7)
    with torch.no_grad():
        logits, _ = policy_logits(team, channel, ro)
    assert torch.equal(logits.argmax(-1), ro.actions)
    assert ro.delivered[0].sum() > 0


def test_a_critic_that_hears_reads_what_the_actor_received_then_the_observation():
    _, team, channel, collector = make_collector(model={"model.critic_hears": True})
    collector.collect(7)
    ro = collector.collect(7)
    rc_dim = team.specs[0].rc_dim
    assert rc_dim == 3 * 3 and team.specs[0].critic_dim == rc_dim + 3
    with torch.no_grad():
        rc = channel.receive(team.messages(ro.send_obs), ro.delivered, ro.noise, ro.jumbled, ro.roles)
    assert rc.abs().sum() > 0
    torch.testing.assert_close(ro.critic_in[:-1, ..., :rc_dim], rc, rtol=0, atol=1e-6)
    assert torch.equal(ro.critic_in[..., rc_dim:], ro.obs)


def test_the_value_loss_of_a_critic_that_hears_does_not_train_the_senders():
    cfg, team, _, collector = make_collector(model={"model.critic_hears": True})
    collector.collect(7)
    ro = collector.collect(7)
    value_loss = (advantages(ro, team.values(ro.critic_in), cfg.train).pow(2) * ro.alive).sum()
    nets = team.groups[team.specs[0].name]
    comm, critic = list(nets.comm.parameters()), list(nets.critic.parameters())
    grads = torch.autograd.grad(value_loss, comm + critic, allow_unused=True)
    assert all(g is None for g in grads[:len(comm)])  # the messages entered as recorded
    first_layer = grads[len(comm)]  # [h1, rc_dim + obs_dim]: the weights on the messages heard learn
    assert first_layer[:, : team.specs[0].rc_dim].abs().sum() > 0


def test_channel_loss_rate_is_what_was_asked():
    _, _, _, collector = make_collector(b=16, p_loss=0.25)
    attempted = lost = 0
    for _ in range(5):
        ro = collector.collect(25)
        attempted += ro.messages_attempted
        lost += ro.messages_lost
    assert abs(lost / attempted - 0.25) < 0.02


def test_traffic_messages_are_routed_by_the_receiving_steps_graph_and_roles():
    cfg = config_from_preset("traffic", {"model.size_x": 1}).check()
    vec = envs.make_vec("traffic", 3, seed=2)
    shape = EnvShape.of(vec)
    collector = RolloutCollector(cfg, build_team(cfg, shape, seed=0), vec, seed=1)
    graphs, step = [], vec.step

    def recording_step(actions):
        out = step(actions)
        graphs.append((out.graph.copy(), out.done.copy()))
        return out

    vec.step = recording_step
    ro = collector.collect(40)
    for t in range(39):
        graph, done = graphs[t]  # the graph of obs[t + 1], where the messages sent at t arrive
        senders, receivers = ro.alive[t].numpy() > 0, ro.alive[t + 1].numpy() > 0
        expected = (graph != 0) & senders[:, None, :] & receivers[:, :, None] & ~done[:, None, None]
        np.testing.assert_array_equal(ro.delivered[t + 1].numpy() > 0, expected)
        np.testing.assert_array_equal(ro.roles[t + 1].numpy(), np.where(expected, graph, 0))
    assert ro.roles.max() == 3 and ro.delivered.sum() > 0
