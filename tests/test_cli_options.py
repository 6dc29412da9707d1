"""The flags come from the config tree (a3c2/config.py): a flag per field, its help the field's
docstring, its choices the field's Literal, and every flag name that scripts and docs use today
still parses to the same value."""

from __future__ import annotations

import dataclasses

import pytest
from click.testing import CliRunner

from a3c2.cli import main
from a3c2.cli.deploy import agent_command, run_command, world_command
from a3c2.cli.evaluate import evaluate_command
from a3c2.cli.options import apply_flags, config_from_options, flag_of
from a3c2.cli.server import server
from a3c2.cli.train import train
from a3c2.config import SECTIONS, Config, ConfigError, DeployConfig, choices, field_docs

SECTION_FIELDS = [(cls, f) for cls in SECTIONS.values() for f in dataclasses.fields(cls)]


def squeezed(text: str) -> str:
    # click wraps help lines at spaces and hyphens: compare without any whitespace.
    return "".join(text.split())


def help_of(*command) -> str:
    out = CliRunner().invoke(main, [*command, "--help"])
    assert out.exit_code == 0, out.output
    return squeezed(out.output)


def first_words(cls, name: str, n: int = 5) -> str:
    return squeezed(" ".join(field_docs(cls)[name].replace("``", "").split()[:n]))


@pytest.mark.parametrize("command", [("train",), ("server",)])
def test_every_field_is_a_flag_with_its_docstring_as_help(command):
    text = help_of(*command)
    for cls, f in SECTION_FIELDS:
        assert field_docs(cls).get(f.name), f"{cls.__name__}.{f.name} has no docstring"
        for spelling in flag_of(cls, f).split("/"):
            assert squeezed(spelling) in text, spelling
        assert first_words(cls, f.name) in text, f.name


@pytest.mark.parametrize("command, names", [
    (("deploy", "run"), ("episodes", "seed", "sample", "step_deadline_s", "miss_action", "msg_wait_s",
                         "start_timeout_s")),
    (("deploy", "world"), ("episodes", "seed", "step_deadline_s", "miss_action", "start_timeout_s", "settle_s")),
    (("deploy", "agent"), ("seed", "sample", "msg_wait_s", "start_timeout_s", "world_grace_s")),
])
def test_deploy_flags_come_from_deploy_config_with_their_defaults(command, names):
    text = help_of(*command)
    for name in names:
        f = DeployConfig.__dataclass_fields__[name]
        assert first_words(DeployConfig, name) in text and flag_of(DeployConfig, f).split("/")[0] in text
    assert squeezed("in milliseconds [default: 20]") in text or "msg_wait_s" not in names
    assert squeezed("[default: 600]") in text  # --start-timeout: one default for every command


def test_field_names_do_not_repeat_across_sections():
    """A flag, a preset key and ``api.make_config`` name a field by its name alone."""
    names = [f.name for _, f in SECTION_FIELDS]
    assert len(names) == len(set(names))


def parsed(args):
    ctx = train.make_context("train", [*args, "--out", "unused"])
    p = ctx.params
    return p, config_from_options(p["preset"], p["env_args"], p, p["env_name"], p["config_file"])


# Every flag spelled as before this list came from the dataclasses, and the fields that had none.
OLD_FLAGS = [
    (["--comm-channels", "7"], "model.comm_channels", 7), (["--size-x", "3"], "model.size_x", 3),
    (["--message", "binary"], "model.message", "binary"), (["--sharing", "agent"], "model.sharing", "agent"),
    (["--workers", "3"], "train.workers", 3), (["--envs-per-worker", "5"], "train.envs_per_worker", 5),
    (["--max-steps", "1000"], "train.max_steps", 1000), (["--max-time", "2.5"], "train.max_time", 2.5),
    (["--seed", "9"], "train.seed", 9), (["--lr", "0.5"], "train.lr", 0.5), (["--gamma", "0.5"], "train.gamma", 0.5),
    (["--t-max", "7"], "train.t_max", 7), (["--entropy-beta", "0.02"], "train.entropy_beta", 0.02),
    (["--max-grad-norm", "1.5"], "train.max_grad_norm", 1.5), (["--log-interval", "0.25"], "train.log_interval", 0.25),
    (["--checkpoint-interval", "3"], "train.checkpoint_interval", 3),
    (["--max-staleness", "4"], "train.max_staleness", 4), (["--topology", "unicast"], "channel.topology", "unicast"),
    (["--receive", "mean"], "channel.receive", "mean"), (["--p-loss", "0.25"], "channel.p_loss", 0.25),
    (["--noise", "0.5"], "channel.noise", 0.5), (["--noise-mode", "independent"], "channel.noise_mode", "independent"),
    (["--p-jumble", "0.5"], "channel.p_jumble", 0.5),
    (["--jumble-mode", "receiver"], "channel.jumble_mode", "receiver"),
    (["--per-receiver"], "channel.per_receiver", True), (["--one-message"], "channel.per_receiver", False),
    (["--centralized-critic"], "model.centralized_critic", True),
    (["--local-critic"], "model.centralized_critic", False),
    (["--actor-gru"], "model.actor_gru", True), (["--no-actor-gru"], "model.actor_gru", False),
    (["--overlap-push"], "train.overlap_push", True), (["--no-overlap-push"], "train.overlap_push", False),
    (["--value-coef", "0.25"], "train.value_coef", 0.25), (["--rc-initial", "-1"], "channel.rc_initial", -1.0),
    (["--jumble", "mean"], "channel.jumble", "mean"),
]


@pytest.mark.parametrize("args, dotted, value", OLD_FLAGS, ids=[a[0] for a, _, _ in OLD_FLAGS])
def test_each_flag_parses_to_its_config_field(args, dotted, value):
    params, cfg = parsed(["--preset", "hidden-reward", *args])
    section, name = dotted.split(".")
    assert params[name] == value  # given (not None), even where it equals the default
    assert getattr(getattr(cfg, section), name) == value
    untouched, _ = parsed(["--preset", "hidden-reward"])
    assert untouched[name] is None  # not given: the preset's value stays


def test_the_server_parses_the_same_flags():
    ctx = server.make_context("server", ["--preset", "hidden-reward", "--lr", "0.5", "--one-message", "--t-max", "3"])
    assert (ctx.params["lr"], ctx.params["per_receiver"], ctx.params["t_max"]) == (0.5, False, 3)


@pytest.mark.parametrize("command, args, expected", [
    (evaluate_command, ["run", "--p-loss", "0.5", "--noise", "0.1", "--p-jumble", "0.2"],
     {"p_loss": 0.5, "noise": 0.1, "p_jumble": 0.2}),
    (run_command, ["run", "--p-loss", "0.5", "--msg-wait", "5", "--step-deadline", "100", "--start-timeout", "30",
                   "--sample", "--miss-action", "2", "--episodes", "3", "--seed", "4"],
     {"p_loss": 0.5, "msg_wait_s": 0.005, "step_deadline_s": 0.1, "start_timeout_s": 30.0, "sample": True,
      "miss_action": "2", "episodes": 3, "seed": 4}),
    (world_command, ["run", "--settle", "2"], {"settle_s": 2.0}),
    (agent_command, ["--id", "agent_0", "run", "--world-grace", "0", "--noise", "0.3"],
     {"world_grace_s": 0.0, "noise": 0.3}),
])
def test_fault_and_deploy_flags_keep_their_names_and_units(command, args, expected):
    params = command.make_context(command.name, args).params
    deployed = apply_flags(DeployConfig(), params)  # the flags' milliseconds are seconds inside
    for name, value in expected.items():
        got = getattr(deployed, name) if name in DeployConfig.__dataclass_fields__ else params[name]
        assert got == (pytest.approx(value) if isinstance(value, float) else value), name


def test_choices_are_declared_once_and_used_by_click_and_check():
    declared = {name: allowed for cls in SECTIONS.values() for name, allowed in choices(cls).items()}
    assert set(declared) == {"message", "sharing", "topology", "hear", "receive", "noise_mode", "jumble", "jumble_mode",
                            "lr_schedule", "rc_weights", "comm_gradient", "action_squash", "action_dist"}
    params = {p.name: p for p in train.params}
    for section, cls in SECTIONS.items():
        for name, allowed in choices(cls).items():
            assert tuple(params[name].type.choices) == allowed
            cfg = Config()
            setattr(getattr(cfg, section), name, "nope")
            with pytest.raises(ConfigError, match=f"{name} must be one of {', '.join(allowed)}; got 'nope'"):
                cfg.check()
            for value in allowed:
                setattr(getattr(cfg, section), name, value)
                if name != "receive":  # receive=roles needs topology=local (checked apart)
                    cfg.check()


def test_a_choice_outside_the_declaration_is_refused_on_the_command_line():
    out = CliRunner().invoke(main, ["train", "--preset", "hidden-reward", "--topology", "star", "--out", "x"])
    assert out.exit_code == 2 and "broadcast" in out.output and "star" in out.output


@pytest.mark.parametrize("command", [("bounds",), ("rollout",), ("check-env",)])
def test_commands_that_take_an_env_say_import_paths_work(command):
    assert squeezed("package.module:factory") in help_of(*command)


def test_rollout_runs_an_env_named_by_import_path():
    res = CliRunner().invoke(main, ["rollout", "--env", "tests.own_env_fixture:make", "--episodes", "2",
                                    "--envs-per-worker", "2"])
    assert res.exit_code == 0, res.output
    assert res.output.startswith("tests.own_env_fixture:make: 2 random-policy episodes")
