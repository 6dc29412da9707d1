"""Teams: credit through the channel stops at a team's edge, hearing does not; where teams come
from; the return per team and per group."""

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import envs
from a3c2.algo.build_team import build_channel
from a3c2.algo.channel import Channel
from a3c2.algo.credit_teams import FLAG, ONE_TEAM, Teams, resolve_teams, return_parts, reward_warnings
from a3c2.algo.env_shape import EnvShape
from a3c2.algo.episode_stats import EpisodeStats, summary, with_part_returns
from a3c2.algo.loss import a3c2_loss, policy_logits
from a3c2.cli import main
from a3c2.config import Config, ConfigError, EnvConfig, check_types, team_table
from a3c2.tools.evaluation import result_lines
from a3c2.tools.policy_bounds import measure
from a3c2.wire.protocol.training import decode_stats, encode_stats
from a3c2.wire.service import WorkerReport
from envs.vector import EpisodeBook
from tests.algo_fixtures import tiny_config, tiny_rollout, tiny_team
from tests.test_comm_gradient import comm_params, finite_difference_check

TEAMS = (0, 0, 1)  # agents 0 and 1 are a team, agent 2 its opponent

ROLES = np.array([[0, 1, 2], [2, 0, 1], [1, 2, 0]], np.int8)  # receiver r: sender s's role (0: none)
CHANNELS = {
    "slots": ({}, {}),
    "sum": ({"receive": "sum"}, {}),
    "mean": ({"receive": "mean"}, {}),
    "per-receiver": ({"per_receiver": True}, {}),
    "noise": ({"noise": 0.3}, {"noise": True}),
    "jumble-sum": ({"p_jumble": 0.5}, {"jumbled": np.random.default_rng(5).random((4, 2, 3, 3)) < 0.5}),
    "jumble-mean": ({"p_jumble": 0.5, "jumble": "mean"}, {"jumbled": np.ones((4, 2, 3, 3), bool)}),
    "roles": ({"topology": "local", "receive": "roles", "p_jumble": 0.3},
              {"roles": np.broadcast_to(ROLES, (4, 2, 3, 3)).copy(),
               "delivered": np.broadcast_to(ROLES > 0, (4, 2, 3, 3)).astype(np.float64),
               "jumbled": np.random.default_rng(6).random((4, 2, 3, 3)) < 0.3}),
}


def setting(name, teams=TEAMS):
    channel, draws = CHANNELS[name]
    cfg = tiny_config(**channel)
    graph_roles = 2 if name == "roles" else 0
    team, _ = tiny_team(cfg, graph_roles=graph_roles)
    ch = Channel(cfg.channel, 3, cfg.model.comm_channels, graph_roles, teams)
    return cfg, team, ch, tiny_rollout(cfg, **draws)


def only(ro, agents):
    """The rollout whose loss is these agents' alone (the others' steps masked out)."""
    alive = torch.zeros_like(ro.alive)
    alive[..., list(agents)] = 1.0
    ro.alive = alive
    return ro


def comm_grads(team, ch, ro, cfg, group):
    team.zero_grad()
    a3c2_loss(team, ch, ro, cfg.train).total.backward()
    return [p.grad if p.grad is not None else torch.zeros_like(p) for p in comm_params(team, group)]


@pytest.mark.parametrize("name", list(CHANNELS))
def test_one_teams_loss_gives_the_other_teams_comm_network_exactly_zero(name):
    cfg, team, ch, ro = setting(name)
    ro = only(ro, [2])  # the opponent's loss: it hears agents 0 and 1, so without teams it trains them
    for group in ("agent0", "agent1"):
        assert all(torch.equal(g, torch.zeros_like(g)) for g in comm_grads(team, ch, ro, cfg, group)), group
    _, _, leaky, _ = setting(name, teams=None)
    assert any(g.abs().sum() > 0 for g in comm_grads(team, leaky, ro, cfg, "agent0")), "the leak the teams close"
    ro_good = only(setting(name)[3], [0, 1])
    assert all(torch.equal(g, torch.zeros_like(g)) for g in comm_grads(team, ch, ro_good, cfg, "agent2"))


@pytest.mark.parametrize("name", ["slots", "sum", "jumble-sum", "roles"])
def test_teammates_credit_each_other_exactly(name):
    cfg, team, ch, ro = setting(name)
    ro = only(ro, [0, 1])
    assert any(g.abs().sum() > 0 for g in comm_grads(team, ch, ro, cfg, "agent0"))
    assert finite_difference_check(team, ch, ro, cfg, "agent0") > 0  # and it is the true gradient


@pytest.mark.parametrize("name", list(CHANNELS))
def test_an_eavesdropper_hears_the_same_numbers_with_or_without_teams(name):
    cfg, team, ch, ro = setting(name)
    _, _, plain, _ = setting(name, teams=None)
    torch.testing.assert_close(policy_logits(team, ch, ro)[0], policy_logits(team, plain, ro)[0], rtol=0, atol=0)
    sent = team.messages(ro.send_obs)
    heard = ch.receive(sent, ro.delivered, ro.noise, ro.jumbled, ro.roles)
    assert torch.equal(heard, plain.receive(sent, ro.delivered, ro.noise, ro.jumbled, ro.roles))


def test_the_eavesdroppers_slot_holds_the_senders_message():
    cfg = tiny_config()
    ch = Channel(cfg.channel, 3, 2, teams=TEAMS)
    sent = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    delivered = torch.ones(3, 3, dtype=torch.float64) - torch.eye(3, dtype=torch.float64)
    rc = ch.receive(sent, delivered)  # receiver 2's slots: senders 0, 1
    assert torch.equal(rc[2, :2], sent[0]) and torch.equal(rc[2, 2:], sent[1])
    rc[2].sum().backward()
    assert torch.equal(sent.grad, torch.zeros_like(sent))
    rc = ch.receive(sent, delivered)
    rc[1, :2].sum().backward()  # receiver 1's slot of its teammate 0
    assert sent.grad[0].abs().sum() > 0


# --- where teams come from -----------------------------------------------------------------------

def test_team_flags_parse_to_named_teams():
    assert team_table(["alice_0,bob_0"]) == {"alice_0-bob_0": ["alice_0", "bob_0"]}
    assert team_table(["agent_0, agent_1", "adversary_0"]) == {"agent": ["agent_0", "agent_1"],
                                                               "adversary_0": ["adversary_0"]}
    assert team_table(["good=alice_0,bob_0"]) == {"good": ["alice_0", "bob_0"]}
    assert team_table([["a_1", "a_2"], ["a_3", "a_4"]]) == {"a": ["a_1", "a_2"], "a_3-a_4": ["a_3", "a_4"]}
    for bad, needle in [("", "agent names"), ("a,,b", "agent names"), ("bad name=a", "letters")]:
        with pytest.raises(ConfigError, match=needle):
            team_table([bad])
    cfg = Config()
    cfg.channel.teams = {"x": ["a", "b"], "y": ["b"]}
    with pytest.raises(ConfigError, match="b in two teams"):
        cfg.check()
    cfg.channel.teams = [["a", "b"]]  # as the Python API may give them
    assert cfg.check().channel.teams == {"a-b": ["a", "b"]}


def test_teams_resolve_from_the_flag_else_the_env_else_one():
    names = ["eve_0", "alice_0", "bob_0"]
    given = resolve_teams({"good": ["alice_0", "bob_0"]}, names, {"x": ["eve_0"]})
    assert given == Teams(("good", "eve_0"), ((1, 2), (0,)), FLAG)  # eve, named by none: a team alone
    assert given.index == (1, 0, 0) and given.same_team()[1, 2] and not given.same_team()[0, 1]
    assert resolve_teams({}, names, {"e": ["eve_0"], "g": ["alice_0", "bob_0"]}, "by the env").members == ((0,), (1, 2))
    assert resolve_teams({}, names, None) == Teams(("all",), ((0, 1, 2),), ONE_TEAM)
    with pytest.raises(ConfigError, match="no agent 'carol_0' here; the agents are eve_0, alice_0, bob_0"):
        resolve_teams({"good": ["alice_0", "carol_0"]}, names, None)
    with pytest.raises(ConfigError, match="named twice"):
        resolve_teams({"good": ["alice_0", "alice_0"]}, names, None)


def test_the_env_declared_teams_are_picked_up():
    vec = envs.make_vec("mpe-tag-duel", 1, seed=0)
    assert vec.teams == {"adversary": ["adversary_0", "adversary_1", "adversary_2"], "prey": ["agent_0"]}
    assert envs.make("mpe-tag-duel").teams() == vec.teams  # the PettingZoo view says the same
    cfg = Config(env=EnvConfig(name="mpe-tag-duel")).check()
    shape = EnvShape.of(vec)
    assert shape.teams(cfg).index == (0, 0, 0, 1)
    assert build_channel(cfg, shape)._credited is not None  # the channel the loss differentiates through
    one = envs.make_vec("mpe-spread", 1, seed=0)
    assert one.teams is None and build_channel(cfg, EnvShape.of(one))._credited is None


def test_imported_envs_are_teams_by_agent_name_prefix_unless_they_declare_theirs():
    vec = envs.make_vec("tests.own_env_fixture:make", 1, seed=0)
    assert vec.teams == {"scout": ["scout_0", "scout_1"], "runner": ["runner"]}
    assert vec.teams_source == "by agent-name prefix"
    vec = envs.make_vec("tests.own_env_fixture:make_one_team", 1, seed=0)
    assert vec.teams == {"relay": ["scout_0", "scout_1", "runner"]} and vec.teams_source == "declared by the env"


def test_a_bad_team_is_one_line_and_exit_2(tmp_path):
    for team, needle in [("scout_1,nobody", "no agent 'nobody'"), ("scout_0", "scout_0 in two teams")]:
        args = ["train", "--env", "tests.own_env_fixture:make", "--team", team, "--team", "scout_0,runner",
                "--in-process", "--max-steps", "10", "--out", str(tmp_path / "never")]
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, res.output
        assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr
        assert not (tmp_path / "never").exists()


def test_teams_are_saved_with_the_run_and_read_back():
    cfg = Config(env=EnvConfig(name="mpe-tag-duel"))
    cfg.channel.teams = {"hunters": ["adversary_0", "adversary_1"]}
    again = Config.from_dict(json.loads(cfg.check().to_json()))
    assert again.channel.teams == {"hunters": ["adversary_0", "adversary_1"]}
    check_types(again.channel)  # what a --config file's values must pass


def test_reward_warnings_name_opposed_teammates_same_reward_teams_and_opponents_that_hear():
    rng = np.random.default_rng(0)
    x = rng.normal(size=100)
    rewards = np.stack([x, x, -x, x], axis=1)  # 0, 1 and 3 paid alike, 2 the opposite
    acted = np.ones((100, 4), bool)
    names = ["a_0", "a_1", "b_0", "c_0"]
    hears = np.ones((4, 4), bool)
    teams = resolve_teams({"a": ["a_0", "a_1", "b_0"]}, names, None)  # an opponent in the team
    lines = reward_warnings(teams, names, rewards, acted, hears)
    assert "team a holds agents with opposed rewards" in lines[0] and "a_0 and b_0 (-1.00)" in lines[0]
    teams = resolve_teams({}, names, {"a": ["a_0", "a_1"], "b": ["b_0"], "c": ["c_0"]}, "by agent-name prefix")
    lines = reward_warnings(teams, names, rewards, acted, hears)
    assert lines[0].endswith("--team a_0,a_1,c_0") and "teams a, c get the same rewards" in lines[0]
    assert "share a channel" in lines[1] and "a and b (-1.00)" in lines[1]
    assert reward_warnings(teams, names, rewards, acted, np.eye(4, dtype=bool))[1:] == []  # no one hears b


def test_training_warns_once_per_thing_about_an_envs_teams(capsys):
    from a3c2.algo.credit_teams import warn_about_teams

    lines = warn_about_teams(Config(env=EnvConfig(name="mpe-tag-duel")).check())
    assert lines[0].startswith("mpe-tag-duel: 2 teams declared by the env: adversary (adversary_0, ")
    assert all(f"warning: {line}" in capsys.readouterr().err for line in lines[:1])
    assert warn_about_teams(Config(env=EnvConfig(name="mpe-spread")).check()) == []


# --- the return per team and per group -------------------------------------------------------------

def test_the_episode_book_keeps_each_agents_own_return():
    book = EpisodeBook(2)
    book.add(np.array([[1.0, 2.0, -3.0], [0.5, 0.0, 0.0]]))
    book.add(np.array([[1.0, 0.0, -1.0], [0.5, 1.0, 0.0]]))
    first, second = book.close_many(np.array([0, 1]), [{}, {}])
    assert first["agent_returns"] == [2.0, 2.0, -4.0] and first["return"] == 0.0
    assert second["agent_returns"] == [1.0, 1.0, 0.0]
    assert book.close(0, {})["agent_returns"] == [0.0, 0.0, 0.0]  # it starts again


def test_returns_split_by_team_and_group_by_hand():
    teams = resolve_teams({}, ["adv_0", "adv_1", "prey_0"], {"adv": ["adv_0", "adv_1"], "prey": ["prey_0"]})
    parts = return_parts(teams, ("hunter", "chaser", "prey"))
    assert parts == {"team/adv": (0, 1), "team/prey": (2,), "group/hunter": (0,), "group/chaser": (1,),
                     "group/prey": (2,)}
    records = [{"env": 0, "return": 1.0, "length": 3, "agent_returns": [2.0, 3.0, -4.0]},
               {"env": 1, "return": 3.0, "length": 5, "agent_returns": [1.0, 1.0, 1.0]}]
    split = with_part_returns(records, parts, shared_reward=False)
    assert split[0]["return/team/adv"] == 5.0 and split[0]["return/team/prey"] == -4.0
    assert split[1]["return/team/adv"] == 2.0 and split[1]["return/group/chaser"] == 1.0
    assert [r["return"] for r in split] == [1.0, 3.0]  # return_mean counts as before: every agent's sum
    result = summary("duel", "random", split)
    assert result["return_mean"] == 2.0
    assert result["return/team/adv_mean"] == 3.5 and result["return/team/adv_std"] == 1.5
    assert result["return/team/prey_mean"] == -1.5 and result["return/team/prey_std"] == 2.5
    assert "  team adv return: 3.500 +- 1.500" in result_lines(result)
    assert not any(k.startswith("env/") for k in result)  # the parts are not env metrics
    line = EpisodeStats.of(split).line()
    assert line["return/team/adv_mean"] == 3.5 and line["return/group/hunter_mean"] == 1.5
    assert "env/return/team/adv" not in line


def test_a_shared_reward_is_every_parts_return():
    parts = return_parts(resolve_teams({}, ["speaker_0", "listener_0"], None), ("speaker", "listener"))
    assert parts == {"group/speaker": (0,), "group/listener": (1,)}  # one team: no team split
    records = [{"env": 0, "return": -7.0, "length": 25, "agent_returns": [-7.0, -7.0]}]
    split = with_part_returns(records, parts, shared_reward=True)
    assert split[0]["return/group/speaker"] == split[0]["return/group/listener"] == -7.0
    assert with_part_returns(records, {}, False) is records  # one team, one group: nothing to add


def test_part_returns_cross_the_wire_with_a_workers_report():
    split = with_part_returns([{"env": 0, "return": 1.0, "length": 3, "agent_returns": [2.0, -1.0]}],
                              {"team/a": (0,), "team/b": (1,)}, False)
    report = WorkerReport("w0", 3, 6, EpisodeStats.of(split), {}, 0, 0)
    back = decode_stats(encode_stats("run", report), "run", "w0")
    assert back.episodes.line()["return/team/b_mean"] == -1.0


def test_bounds_report_the_return_per_team_and_per_group():
    result = measure("mpe-tag-duel", "random", 8, seed=1)
    teams = result["return/team/adversary_mean"], result["return/team/prey_mean"]
    assert result["return_mean"] == pytest.approx(sum(teams))  # not shared: every agent's reward summed
    res = CliRunner().invoke(main, ["bounds", "--env", "mpe-speaker-listener", "--episodes", "4", "--policy",
                                    "random", "--json"])
    assert res.exit_code == 0, res.output
    random = json.loads(res.output)["random"]
    assert random["return/group/speaker_mean"] == random["return/group/listener_mean"] == random["return_mean"]
    res = CliRunner().invoke(main, ["bounds", "--env", "mpe-tag-duel", "--episodes", "4", "--policy", "random",
                                    "--team", "adversary_0,agent_0"])
    assert res.exit_code == 0, res.output
    assert "team adversary_0-agent_0 return:" in res.output and "team adversary_1 return:" in res.output


def test_training_logs_and_eval_prints_the_return_per_team(tmp_path):
    from a3c2 import api

    cfg = api.make_config(env="mpe-tag-duel", preset=None, max_steps=1500, envs_per_worker=4, workers=1, t_max=5,
                          log_interval=0.2, comm_channels=2, size_x=1)
    api.train(cfg, tmp_path / "duel")
    lines = [json.loads(x) for x in (tmp_path / "duel" / "metrics.jsonl").read_text().splitlines()]
    logged = [x for x in lines if "return_mean" in x]
    assert logged and all("return/team/adversary_mean" in x and "return/team/prey_mean" in x for x in logged)
    assert logged[-1]["return_mean"] == pytest.approx(logged[-1]["return/team/adversary_mean"]
                                                     + logged[-1]["return/team/prey_mean"])
    res = CliRunner().invoke(main, ["eval", str(tmp_path / "duel"), "--episodes", "4"])
    assert res.exit_code == 0, res.output
    assert "  team adversary return: " in res.output and "  team prey return: " in res.output


# --- a private channel: --hear team -------------------------------------------------------------

def test_hear_team_keeps_every_message_inside_its_team():
    from a3c2.algo.channel_draws import draw, topology_mask
    from a3c2.algo.credit_teams import hearing_mask

    cfg = tiny_config(hear="team")
    teams = Teams(("good", "eve"), ((0, 1), (2,)), FLAG)
    hearing = hearing_mask(cfg, teams)
    assert hearing.tolist() == [[True, True, False], [True, True, False], [False, False, True]]
    mask = topology_mask(cfg.channel, 3, None, 2, hearing)
    assert mask[0].tolist() == [[False, True, False], [True, False, False], [False, False, False]]
    alive = np.ones((2, 3), bool)
    drawn = draw(cfg.channel, np.random.default_rng(0), 2, None, alive, alive, np.ones(2, bool), hearing)
    assert drawn.delivered[:, 2].sum() == 0 and drawn.delivered[:, :2, 2].sum() == 0  # eve hears nothing, says nothing
    assert drawn.attempted == 4  # 0 -> 1 and 1 -> 0 in each of the two copies
    assert hearing_mask(tiny_config(), teams) is None  # --hear all: the topology alone


def test_a_private_channel_trains_and_eval_and_deploy_keep_it(tmp_path):
    from a3c2 import api
    from a3c2.run.directory import load_run
    from deploy.serial import run_serial

    cfg = api.make_config(env="mpe-tag-duel", preset=None, max_steps=1500, envs_per_worker=4, workers=1, t_max=5,
                          log_interval=0.2, comm_channels=2, hear="team")
    api.train(cfg, tmp_path / "duel")
    saved, params, _ = load_run(tmp_path / "duel")
    assert saved.channel.hear == "team"
    res = CliRunner().invoke(main, ["eval", str(tmp_path / "duel"), "--episodes", "4", "--json"])
    assert res.exit_code == 0, res.output
    # deployed, the prey neither hears the predators nor is heard: each step after an episode's
    # first, 3 predators hear 2 others each (and not 4 agents 3 others, as --hear all would)
    deployed = run_serial(saved, params, episodes=2, seed=1)
    assert deployed["channel"]["messages_attempted"] == (deployed["steps"] - 2) * 3 * 2 > 0
