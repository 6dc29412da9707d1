"""The communication gradient: exact against finite differences, and where it must be zero."""

import numpy as np
import pytest
import torch

from a3c2.algo.loss import a3c2_loss
from tests.algo_fixtures import sized_shape, tiny_config, tiny_rollout, tiny_team


def comm_params(team, group):
    return list(team.groups[group].comm.parameters())


def loss_value(team, channel, ro, cfg):
    return float(a3c2_loss(team, channel, ro, cfg.train).total.detach())


def finite_difference_check(team, channel, ro, cfg, group, n_entries=12, eps=1e-6):
    team.zero_grad()
    a3c2_loss(team, channel, ro, cfg.train).total.backward()
    rng = np.random.default_rng(1)
    checked = 0
    for p in comm_params(team, group):
        flat = p.data.view(-1)
        for i in rng.choice(flat.numel(), size=min(n_entries, flat.numel()), replace=False):
            old = flat[i].item()
            flat[i] = old + eps
            up = loss_value(team, channel, ro, cfg)
            flat[i] = old - eps
            down = loss_value(team, channel, ro, cfg)
            flat[i] = old
            numeric = (up - down) / (2 * eps)
            assert p.grad.view(-1)[i].item() == pytest.approx(numeric, rel=1e-4, abs=1e-8)
            checked += 1
    return checked


@pytest.mark.parametrize("channel", [
    {}, {"receive": "sum"}, {"receive": "mean"}, {"per_receiver": True}, {"noise": 0.3},
])
def test_comm_gradient_matches_finite_differences(channel):
    cfg = tiny_config(**channel)
    team, ch = tiny_team(cfg)
    ro = tiny_rollout(cfg, noise=cfg.channel.noise > 0)
    for group in team.groups:
        assert finite_difference_check(team, ch, ro, cfg, group) > 0
    grads = [p.grad.abs().sum().item() for p in comm_params(team, "agent0")]
    assert sum(grads) > 0, "the actor loss must reach the sender's communication network"


def test_comm_gradient_exact_with_jumble():
    cfg = tiny_config(p_jumble=0.5)
    team, ch = tiny_team(cfg)
    jumbled = np.zeros((4, 2, 3, 3), bool)
    jumbled[1:, :, 1, 0] = True  # receiver 1's slot of sender 0 holds the jumbled sum
    ro = tiny_rollout(cfg, jumbled=jumbled)
    assert finite_difference_check(team, ch, ro, cfg, "agent2") > 0


def test_comm_gradient_exact_with_role_slots():
    cfg = tiny_config(topology="local", receive="roles", p_jumble=0.3)
    team, ch = tiny_team(cfg, graph_roles=2)
    rng = np.random.default_rng(3)
    roles = rng.integers(0, 3, (4, 2, 3, 3)).astype(np.int8)  # 0: not a neighbour, 1 or 2: its role
    roles[:, :, np.arange(3), np.arange(3)] = 0
    delivered = (roles > 0).astype(np.float64)
    jumbled = rng.random((4, 2, 3, 3)) < 0.3
    ro = tiny_rollout(cfg, delivered=delivered, roles=roles, jumbled=jumbled)
    assert team.groups["agent0"].actor[0].in_features == 2 + 2 * 2  # obs + one slot per role
    for group in team.groups:
        assert finite_difference_check(team, ch, ro, cfg, group) > 0


def test_lost_messages_carry_no_gradient():
    cfg = tiny_config()
    team, ch = tiny_team(cfg)
    delivered = np.ones((4, 2, 3, 3))
    delivered[:, :, np.arange(3), np.arange(3)] = 0
    delivered[:, :, :, 1] = 0.0  # every message of agent 1 is lost
    ro = tiny_rollout(cfg, delivered=delivered)
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    assert all(p.grad.abs().max().item() == 0.0 for p in comm_params(team, "agent1"))
    assert any(p.grad.abs().max().item() > 0.0 for p in comm_params(team, "agent0"))


def test_cc_zero_is_independent_a3c():
    cfg = tiny_config(cc=0)
    team, ch = tiny_team(cfg)
    assert all(nets.comm is None for nets in team.groups.values())
    ro = tiny_rollout(cfg)
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    first_layer = team.groups["agent0"].actor[0]
    assert first_layer.in_features == 2  # observation only, no message input
    assert first_layer.weight.grad.abs().sum() > 0


def test_jumble_sum_gives_every_sender_the_gradient():
    cfg = tiny_config(p_jumble=1.0)
    _, ch = tiny_team(cfg)
    sent = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)  # [Js, CC]
    delivered = torch.ones(3, 3, dtype=torch.float64) - torch.eye(3, dtype=torch.float64)
    jumbled = torch.tensor([[True, True, True], [False] * 3, [False] * 3])
    rc = ch.receive(sent, delivered, None, jumbled)  # [Jr, 2 slots * CC]
    # Receiver 0 was jumbled: both of its slots hold the sum of senders 1 and 2.
    torch.testing.assert_close(rc[0, :2], sent[1] + sent[2])
    torch.testing.assert_close(rc[0, 2:], sent[1] + sent[2])
    rc[0, :2].sum().backward()  # a loss on receiver 0's first slot only
    assert sent.grad[1].abs().sum() > 0 and sent.grad[2].abs().sum() > 0
    assert sent.grad[0].abs().sum() == 0


def test_per_receiver_slot_gradient_reaches_only_its_sender():
    cfg = tiny_config(per_receiver=True)
    _, ch = tiny_team(cfg)
    j, cc = 3, 2
    sent = torch.randn(j, (j - 1) * cc, dtype=torch.float64, requires_grad=True)
    delivered = torch.ones(j, j, dtype=torch.float64) - torch.eye(j, dtype=torch.float64)
    rc = ch.receive(sent, delivered)  # [Jr, (J-1) * CC]
    # Receiver 2's first slot is sender 0; sender 0's message for receiver 2 is its part k=1.
    torch.testing.assert_close(rc[2, :cc], sent[0, cc:2 * cc])
    rc[2, :cc].sum().backward()
    grad = sent.grad.view(j, j - 1, cc)
    assert grad[0, 1].abs().sum() > 0
    mask = torch.ones_like(grad, dtype=torch.bool)
    mask[0, 1] = False
    assert grad[mask].abs().sum() == 0


def test_gradient_through_the_actor_gru_matches_finite_differences():
    cfg = tiny_config()
    cfg.model.actor_gru = True
    team, ch = tiny_team(cfg)
    ro = tiny_rollout(cfg)
    ro.hidden0 = torch.randn(2, 3, team.gru_size, dtype=torch.float64)
    keep = torch.ones(4, 2, 3, dtype=torch.float64)
    keep[2, 0] = 0.0  # copy 0 starts a new episode at step 2: its GRU state is reset
    ro.keep_hidden = keep
    assert finite_difference_check(team, ch, ro, cfg, "agent1") > 0


@pytest.mark.parametrize("sharing", ["agent", "role"])
def test_the_gru_over_a_rollout_gives_the_step_by_step_cells_numbers_and_gradients(sharing):
    """The loss runs the actor's GRU over all T steps at once (body, input gates and head batched),
    acting a step at a time, both with the cell's gates written out: each must be nn.GRUCell's
    function of the parameters, values and gradients."""
    cfg = tiny_config(sharing=sharing)
    cfg.model.actor_gru = True
    team, _ = tiny_team(cfg)
    gen = torch.Generator().manual_seed(3)
    t, b, j = 5, 2, 3
    obs = torch.randn(t, b, j, 2, generator=gen, dtype=torch.float64)
    rc = torch.randn(t, b, j, 2 * 2, generator=gen, dtype=torch.float64)
    hidden0 = torch.randn(b, j, team.gru_size, generator=gen, dtype=torch.float64)
    keep = torch.ones(t, b, j, dtype=torch.float64)
    keep[2, 0] = 0.0  # copy 0's agents start an episode at step 2
    keep[3, 1, 1] = 0.0

    def stepwise():  # nn.GRUCell itself, one step at a time, for each agent's group
        h, out = hidden0, []
        entered.clear()
        for step in range(t):
            h = h * keep[step].unsqueeze(-1)
            entered.append(h)
            logits, states = [], []
            for agent in range(j):
                nets = next(team.groups[s.name] for s in team.specs if agent in s.agents)
                x = torch.cat([obs[step, :, agent], rc[step, :, agent]], dim=-1)
                states.append(nets.actor_gru_cell(torch.relu(nets.actor_body(x)), h[:, agent]))
                logits.append(nets.actor_head(states[-1]))
            h = torch.stack(states, dim=1)
            out.append(torch.stack(logits, dim=1))
        entered.append(h)
        return torch.stack(out)

    def acting():  # the acting path: Team.logits a step at a time
        h, out = hidden0, []
        for step in range(t):
            logits, h = team.logits(obs[step], rc[step], h * keep[step].unsqueeze(-1))
            out.append(logits)
        return torch.stack(out)

    def sequence():  # the loss's path; its states entering each step (what --critic-memory reads) too
        logits, entering = team.logits_sequence(obs, rc, hidden0, keep)
        torch.testing.assert_close(entering.detach(), torch.stack(entered).detach(), rtol=1e-12, atol=1e-12)
        return logits

    entered = []
    weights = torch.randn(t, b, j, 3, generator=gen, dtype=torch.float64)
    grads = []
    for run in (stepwise, acting, sequence):
        team.zero_grad()
        out = run()
        (out * weights).sum().backward()
        grads.append((out.detach(), {n: p.grad.clone() for n, p in team.named_parameters() if p.grad is not None}))
    (ref, ref_grads), *others = grads
    assert any("gru" in n for n in ref_grads)
    for out, out_grads in others:
        torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)
        assert out_grads.keys() == ref_grads.keys()
        for name, grad in ref_grads.items():
            torch.testing.assert_close(out_grads[name], grad, rtol=1e-10, atol=1e-12, msg=name)


@pytest.mark.parametrize("sharing", ["agent", "role"])
def test_a_critic_with_memory_reads_the_gru_state_entering_each_step(sharing):
    """--critic-memory: V(h_{t-1}, o_t), where h_{t-1} is the state the actor's GRU enters step t
    with (zero after a reset), and the state after step T-1 for the bootstrap value at T."""
    cfg = tiny_config(sharing=sharing)
    cfg.model.actor_gru = cfg.model.critic_memory = True
    team, ch = tiny_team(cfg)
    ro = tiny_rollout(cfg)  # T = 4, B = 2, J = 3
    hidden0 = torch.randn(2, 3, team.gru_size, dtype=torch.float64, requires_grad=True)
    keep = torch.ones(4, 2, 3, dtype=torch.float64)
    keep[2, 0] = 0.0  # copy 0 starts a new episode at step 2
    rc = ch.receive(team.messages(ro.send_obs), ro.delivered, ro.noise, ro.jumbled, ro.roles)
    _, entering = team.logits_sequence(ro.obs[:-1], rc, hidden0, keep)
    assert entering.shape == (5, 2, 3, team.gru_size)
    torch.testing.assert_close(entering[0], hidden0, rtol=0, atol=0)
    assert torch.all(entering[2, 0] == 0.0)
    values = team.values(ro.critic_in, entering)
    reach = [torch.autograd.grad(values[t, copy].sum(), hidden0, retain_graph=True)[0][copy].abs().sum().item()
             for t in range(5) for copy in (0, 1)]
    # copy 0 forgets hidden0 at the reset before step 2; copy 1 carries it to the bootstrap at T = 4
    assert [r > 0 for r in reach] == [True, True, True, True, False, True, False, True, False, True]
    # the same observation with another state is another value: the critic reads the memory
    assert not torch.allclose(values[1], team.values(ro.critic_in, torch.zeros_like(entering))[1])


def test_the_value_loss_does_not_train_the_actors_memory():
    """The critic reads the GRU states detached: the value loss's weight moves the critic's
    gradients and not one of the actor's."""
    cfg = tiny_config()
    cfg.model.actor_gru = cfg.model.critic_memory = True
    team, ch = tiny_team(cfg)
    ro = tiny_rollout(cfg)
    ro.hidden0 = torch.randn(2, 3, team.gru_size, dtype=torch.float64)
    ro.keep_hidden = torch.ones(4, 2, 3, dtype=torch.float64)
    grads = []
    for value_coef in (0.5, 2.0):
        cfg.train.value_coef = value_coef
        team.zero_grad()
        a3c2_loss(team, ch, ro, cfg.train).total.backward()
        grads.append({n: p.grad.clone() for n, p in team.named_parameters() if p.grad is not None})
    actor = [n for n in grads[0] if ".actor" in n]
    critic = [n for n in grads[0] if ".critic" in n]
    assert any("gru" in n for n in actor) and critic
    for n in actor:
        torch.testing.assert_close(grads[0][n], grads[1][n], rtol=0, atol=0, msg=n)
    for n in critic:
        torch.testing.assert_close(grads[1][n], 4.0 * grads[0][n], rtol=1e-12, atol=1e-15, msg=n)


def test_critic_memory_leaves_a_feed_forward_critic_as_it_is():
    """A feed-forward actor has no state to read: the critic keeps V(o), the same numbers."""
    plain = tiny_config()
    flagged = tiny_config()
    flagged.model.critic_memory = True
    (team, _), (same, _) = tiny_team(plain), tiny_team(flagged)
    ro = tiny_rollout(plain)
    assert [p.shape for p in team.parameters()] == [p.shape for p in same.parameters()]
    torch.testing.assert_close(team.values(ro.critic_in), same.values(ro.critic_in), rtol=0, atol=0)


def test_centralized_critic_reads_the_state():
    from a3c2.algo.team_networks import Team, group_specs

    cfg = tiny_config()
    cfg.model.centralized_critic = True
    specs = group_specs(cfg, sized_shape(3, (2,) * 3, (3,) * 3, state_dim=7))
    team = Team(cfg, specs, 3).double()
    assert team.groups["agent0"].critic[0].in_features == 7
    ro = tiny_rollout(cfg)
    ro.critic_in = torch.randn(5, 2, 3, 7, dtype=torch.float64)
    from a3c2.algo.channel import Channel

    a3c2_loss(team, Channel(cfg.channel, 3, 2), ro, cfg.train).total.backward()
    assert team.groups["agent0"].critic[0].weight.grad.abs().sum() > 0


def grads_of(team, cfg, ch, ro):
    team.zero_grad()
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    return {name: (p.grad.clone() if p.grad is not None else torch.zeros_like(p))
            for name, p in team.named_parameters()}


def test_stopped_comm_gradient_leaves_the_comm_network_untrained_and_the_rest_as_it_was():
    cfg = tiny_config()
    team, ch = tiny_team(cfg)
    ro = tiny_rollout(cfg)
    through = grads_of(team, cfg, ch, ro)
    cfg.train.comm_gradient = "stop"
    stopped = grads_of(team, cfg, ch, ro)
    for name, grad in stopped.items():
        if ".comm." in name:
            assert grad.abs().max().item() == 0.0, name
            assert through[name].abs().max().item() > 0.0, name  # the paper's form does train it
        else:  # the forward is the same, so the actor's and critic's gradients are too
            torch.testing.assert_close(grad, through[name])


def test_zero_rc_weights_start_as_the_silent_team_and_still_learns_to_listen():
    cfg = tiny_config()
    cfg.model.rc_weights = "zero"
    team, ch = tiny_team(cfg)
    nets = team.groups["agent0"]
    obs = torch.randn(5, 2, dtype=torch.float64)
    heard, silent = torch.randn(5, 4, dtype=torch.float64), torch.zeros(5, 4, dtype=torch.float64)
    torch.testing.assert_close(nets.logits(obs, heard)[0], nets.logits(obs, silent)[0])
    ro = tiny_rollout(cfg)
    grads = grads_of(team, cfg, ch, ro)
    first = grads["groups.agent0.actor.0.weight"]
    assert first[:, 2:].abs().sum() > 0, "the zeroed message weights get a gradient"
    assert all(grads[f"groups.agent{k}.comm.0.weight"].abs().max() == 0 for k in range(3)), \
        "no message is heeded yet, so no gradient reaches a sender"
