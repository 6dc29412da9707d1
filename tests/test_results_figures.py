"""Figures drawn from the records alone (a3c2/tools/results_figures.py): each declared figure
draws from the committed records, sits where the docs show it, and reads the values it names."""

import copy
import math
import re
from pathlib import Path

import pytest

from a3c2.tools import results, results_figures

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def records():
    return results.load_records(ROOT)


def test_every_declared_figure_draws_and_is_shown_in_the_docs(records, tmp_path):
    figures = results_figures.declared_figures(records)
    assert {"fig10-hidden-reward", "fig14-traffic", "table2-spread-local"} <= set(figures)
    docs = "".join(p.read_text() for p in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
    for name, spec in figures.items():
        results_figures.draw(spec, records, tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000, name
        assert (ROOT / results_figures.FIGURES / f"{name}.png").is_file(), name
        assert f"figures/{name}.png" in docs, f"{name} is drawn but no doc shows it"


def test_a_column_reads_each_runs_value_or_the_recorded_mean(records):
    per_run = results_figures.column({"group": "fig10-hidden-reward.cc0"}, "return", records)
    assert per_run["values"] == [r["return"] for r in records["fig10-hidden-reward"]["groups"]["cc0"]["runs"]]
    mean, se, kept = results_figures.mean_and_bar({"values": [1.0, 2.0, 3.0]})
    assert (mean, kept) == (2.0, True) and se == pytest.approx(1 / math.sqrt(3))
    recorded = results_figures.column({"group": "preset-traffic.channel"}, "env/crashes_sampled", records)
    assert results_figures.mean_and_bar(recorded) == (0.55, 0.3, False)


def test_bounds_come_from_the_bounds_record_or_a_published_value(records):
    label, value = results_figures.bound({"preset": "hidden-reward", "policy": "scripted"}, "return_mean", records)
    assert (label, value) == ("scripted", records["bounds"]["presets"]["hidden-reward"]["scripted"]["return_mean"])
    published = {"label": "paper", "value": 0.219, "source": "Table 2"}
    assert results_figures.bound(published, "x", records) == ("paper", 0.219)


def test_a_figure_naming_a_missing_quantity_or_group_fails_to_draw(records, tmp_path):
    spec = copy.deepcopy(results_figures.declared_figures(records)["fig14-navigation"])
    spec["panels"][0]["quantity"] = "env/no_such_metric"
    with pytest.raises(KeyError, match="no_such_metric"):
        results_figures.draw(spec, records, tmp_path / "x.png")
    spec = copy.deepcopy(results_figures.declared_figures(records)["fig14-navigation"])
    spec["entries"][0]["group"] = "fig14-navigation.gone"
    with pytest.raises(KeyError):
        results_figures.draw(spec, records, tmp_path / "y.png")


def test_an_unknown_figure_name_is_one_line_and_exit_2(capsys):
    assert results_figures.main(["--only", "no-such-figure", "--out-dir", "/nonexistent"]) == 2
    assert re.fullmatch(r"error: no record declares the figure\(s\) no-such-figure\n", capsys.readouterr().err)
