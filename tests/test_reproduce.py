"""benchmarks/reproduce.py on a tiny budget, and the Traffic message probe of Fig. 11."""

from __future__ import annotations

import json

import pytest
import reproduce  # benchmarks/ (pyproject: pytest pythonpath)
from click.testing import CliRunner

from a3c2.cli.commands import main
from a3c2.config import config_from_preset
from a3c2.run.directory import prepare_run_dir
from a3c2.runners.local_training import run_in_process
from a3c2.tools.message_probe import GROUPS, probe_run


@pytest.fixture
def commands_in_this_process(monkeypatch):
    """reproduce's ``a3c2 ...`` commands through CliRunner in this process: the same commands and
    output as ``run_command``'s subprocesses, without importing torch again for each (about 2 s
    of CPU apiece, eight times). ``run_command`` itself is plain ``subprocess.run``."""
    def run(cmd: list[str], log) -> str:
        assert cmd[:3] == reproduce.A3C2, cmd
        res = CliRunner().invoke(main, cmd[3:])
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "a") as out:
            out.write(f"$ {' '.join(cmd)}\n{res.stderr}{res.stdout}")
        if res.exit_code != 0:
            raise reproduce.RunFailed(f"{' '.join(cmd[3:5])}... exited with {res.exit_code}: {res.output[-2000:]}")
        return res.stdout

    monkeypatch.setattr(reproduce, "run_command", run)


def test_fig10_table_holds_the_measured_numbers(tmp_path, commands_in_this_process):
    rc = reproduce.main(["fig10", "--env", "hidden-reward", "--seeds", "1", "--max-steps", "5000", "--cc", "0", "2",
                         "--episodes", "8", "--out", str(tmp_path), "--in-process"])
    assert rc == 0
    stem = tmp_path / "fig10-hidden-reward"
    for suffix in (".png", ".md", ".json"):
        assert stem.with_suffix(suffix).stat().st_size > 0
    table = json.loads(stem.with_suffix(".json").read_text())
    md = stem.with_suffix(".md").read_text()
    assert table["metric"] == "env/found"
    assert [row["variant"] for row in table["rows"]] == ["cc0", "cc2"]
    for row, cc in zip(table["rows"], (0, 2)):
        run = tmp_path / f"hidden-reward-cc{cc}-s1"
        measured = json.loads((run / "eval.json").read_text())
        trained = json.loads((run / "train.json").read_text())
        assert json.loads((run / "config.json").read_text())["model"]["comm_channels"] == cc
        assert measured["episodes"] == 8 and measured["policy"] == "greedy"
        assert row["return"]["values"] == [measured["return_mean"]]
        assert row["return"]["mean"] == measured["return_mean"] and row["return"]["std"] is None
        assert row["metric"]["mean"] == measured["env/found"]
        assert row["env_steps"]["mean"] == trained["env_steps"] >= 5000
        assert row["wall_s"]["mean"] == trained["wall_s"] > 0
        sampled = json.loads((run / "eval-sample.json").read_text())
        assert sampled["episodes"] == 8 and sampled["policy"] == "sampled"
        assert row["sampled_return"]["mean"] == sampled["return_mean"]
        assert row["sampled_metric"]["mean"] == sampled["env/found"]
        assert (f"| CC={cc} | 1 | {measured['return_mean']:.2f} | {measured['env/found']:.2f} "
                f"| {sampled['return_mean']:.2f} | {sampled['env/found']:.2f} |") in md
    # `a3c2 bounds`: every policy, in the table and the figure
    assert set(table["bounds"]) == {"random", "scripted", "oracle"}
    assert table["plot_lines"] == {name: b["return_mean"] for name, b in table["bounds"].items()}
    assert f"| random policy | – | {table['bounds']['random']['return_mean']:.2f} |" in md
    # Resumable: a run whose directory holds its eval json is not trained again.
    spec = reproduce.run_specs(reproduce.parse_args(
        ["fig10", "--seeds", "1", "--max-steps", "5000", "--out", str(tmp_path), "--in-process"]),
        reproduce.fig10_variants([2]))[0]
    again = reproduce.train_and_eval(spec, 8, tmp_path / "logs")
    assert again["reused"] and again["eval"] == json.loads((spec.run_dir / "eval.json").read_text())
    # A run from before the sampled eval existed gets only that eval, not a new training.
    (spec.run_dir / "eval-sample.json").unlink()
    trained_at = (spec.run_dir / "train.json").stat().st_mtime_ns
    later = reproduce.train_and_eval(spec, 8, tmp_path / "logs")
    assert later["eval_sample"]["policy"] == "sampled" and later["eval"] == again["eval"]
    assert (spec.run_dir / "train.json").stat().st_mtime_ns == trained_at


def test_stats_and_bounds_formats():
    s = reproduce.stats([1.0, 3.0])
    assert s["mean"] == 2.0 and s["std"] == pytest.approx(2 ** 0.5) and s["se"] == pytest.approx(1.0)
    assert reproduce.stats([5.0])["std"] is None and reproduce.stats([])["mean"] is None
    by_name = {"random": {"return_mean": 2.4}, "oracle": {"return_mean": 80.0}}
    assert reproduce._policies(by_name) == by_name
    assert reproduce._policies({"policies": by_name}) == by_name
    assert reproduce._policies([{"policy": "random", "return_mean": 2.4}]) == {"random": {"policy": "random",
                                                                                         "return_mean": 2.4}}


def test_fig11_stages_split_the_budget():
    args = reproduce.parse_args(["fig11", "--max-steps", "1000", "--max-time", "60", "--stages", "4"])
    assert args.env == "traffic" and args.seeds == 2
    assert reproduce.stage_limits(args, 4) == ([250, 500, 750, 1000], 15.0)


def test_fig14_uses_the_papers_noise_values():
    variants = {v.key: v.flags for v in reproduce.fig14_variants("navigation")}
    assert variants["none"] == ()
    assert variants["loss"] == ("--p-loss", "0.5") and variants["noise"] == ("--noise", "0.5")
    assert variants["jumble"] == ("--p-jumble", "0.5")
    assert set(variants["all"]) == {"--p-loss", "--noise", "--p-jumble", "0.5"}
    assert variants["cc0"] == ("--comm-channels", "0")
    assert tuple(variants) == reproduce.FIG14_KEYS


def test_fig14_runs_only_the_variants_asked_for(capsys):
    args = reproduce.parse_args(["fig14", "--env", "pursuit", "--variants", "cc0", "loss"])
    assert [v.key for v in reproduce.chosen_variants(args)] == ["loss", "cc0"]  # the paper's order
    assert len(reproduce.chosen_variants(reproduce.parse_args(["fig14", "--env", "pursuit"]))) == 6
    for bad in (["fig14", "--variants", "drop"], ["fig10", "--variants", "loss"]):
        with pytest.raises(SystemExit) as exit_info:
            reproduce.parse_args(bad)
        assert exit_info.value.code == 2
    assert "--variants is for fig14" in capsys.readouterr().err


def test_probe_on_an_untrained_traffic_run(tmp_path):
    cfg = config_from_preset("traffic", {"train.max_steps": 1, "train.workers": 1, "train.envs_per_worker": 2}).check()
    prepare_run_dir(tmp_path, cfg)
    run_in_process(cfg, tmp_path, progress=False)
    result = probe_run(tmp_path, episodes=2)
    assert result["episodes"] >= 2 and result["env_steps"] > 0
    assert set(GROUPS) <= set(result)
    for intent in ("turn", "straight"):
        group = result[intent]
        assert group["count"] > 0
        assert -1.0 <= group["min"] <= group["mean"] <= group["max"] <= 1.0
        assert 0.0 <= group["std"] <= 1.0
