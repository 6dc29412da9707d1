"""`a3c2 plot`: seeds of one setting aggregate to mean +- std, settings get their own curve."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from a3c2.cli import main
from a3c2.config import config_from_preset
from a3c2.tools.learning_curves import CurveError, draw_groups, group_runs, load_run
from tests.cli_process import run_a3c2


def make_run(root, name, cc, seed, points):
    """A run directory with the config of hidden-reward at CC=cc, seed, and (env_steps, return) lines."""
    run = root / name
    run.mkdir()
    cfg = config_from_preset("hidden-reward", {"model.comm_channels": cc, "train.seed": seed})
    (run / "config.json").write_text(cfg.to_json())
    lines = [{"time": i * 5.0, "env_steps": x, "episodes": 10 * x, "return_mean": y, "env/found": y / 100}
             for i, (x, y) in enumerate(points)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return run


@pytest.fixture
def runs(tmp_path):
    return [make_run(tmp_path, "a", 20, 1, [(0, 0.0), (10, 10.0)]),
            make_run(tmp_path, "b", 20, 2, [(0, 2.0), (10, 12.0), (20, 30.0)]),
            make_run(tmp_path, "c", 0, 1, [(0, 1.0), (4, 3.0)])]


def test_seeds_are_one_curve_with_mean_and_std_on_their_common_range(runs):
    groups = group_runs([load_run(r) for r in runs])
    assert [g.label for g in groups] == ["hidden-reward CC=20 (2 seeds)", "hidden-reward CC=0"]
    grid, mean, std = groups[0].curve("env_steps", "return_mean", points=11)
    # Common range 0..10; at x=5 the runs read 5 and 7: mean 6, population std 1.
    assert grid[0] == 0 and grid[-1] == 10
    assert mean[5] == pytest.approx(6.0) and std[5] == pytest.approx(1.0)
    grid, mean, std = groups[1].curve("env_steps", "return_mean")
    assert list(grid) == [0, 4] and list(mean) == [1.0, 3.0] and not std.any()


def test_a_run_from_before_a_box_only_field_is_one_curve_with_todays_on_a_discrete_env(runs, tmp_path):
    old = json.loads((runs[1] / "config.json").read_text())
    del old["model"]["action_dist"]  # written before the field: read back as the Gaussian head
    (runs[1] / "config.json").write_text(json.dumps(old))
    assert [g.label for g in group_runs([load_run(r) for r in runs[:2]])] == ["hidden-reward (2 seeds)"]
    box = []
    for name, head in (("k", "kumaraswamy"), ("g", "gaussian")):
        run = make_run(tmp_path, name, 4, 1, [(0, 0.0), (10, 1.0)])
        cfg = config_from_preset("mpe-spread", {"env.kwargs": {"continuous_actions": True}, "model.action_dist": head})
        (run / "config.json").write_text(cfg.to_json())
        box.append(load_run(run))
    assert len(group_runs(box)) == 2  # where the env has a Box action the head is part of the setting


def test_other_axes_and_metrics(runs):
    group = group_runs([load_run(r) for r in runs[:2]])[0]
    grid, mean, _ = group.curve("episodes", "env/found", points=3)
    assert list(grid) == [0, 50, 100] and np.allclose(mean, [0.01, 0.06, 0.11])
    with pytest.raises(CurveError, match="no metrics line reports 'env/nothing'"):
        group.curve("time", "env/nothing")


def run_plot(*args):
    """``a3c2 plot`` as a user runs it: its own process."""
    return run_a3c2("plot", *args)


def plot_here(*args):
    """``a3c2 plot`` through the CLI's entry group, in this process (a process start costs
    seconds, mostly imports): exit code and the text a user would see, stdout and stderr."""
    return CliRunner().invoke(main, ["plot", *map(str, args)])


def test_plot_writes_png_svg_and_pdf(runs, tmp_path):
    labels = ("--bound", "random=2.5", "--label", "CC=20", "--label", "CC=0")
    proc = run_plot(*runs, "--out", tmp_path / "figs" / "fig.png", *labels)
    assert proc.returncode == 0, proc.stderr
    assert "2 curve(s) of return_mean against env_steps" in proc.stdout
    for name in ("fig.svg", "fig.pdf"):
        result = plot_here(*runs, "--out", tmp_path / "figs" / name, *labels)
        assert result.exit_code == 0, result.output
    for name, magic in [("fig.png", b"\x89PNG"), ("fig.svg", b"<?xml"), ("fig.pdf", b"%PDF")]:
        out = tmp_path / "figs" / name
        assert out.read_bytes().startswith(magic) and out.stat().st_size > 1000


def test_ylim_fixes_the_y_range_and_drops_the_bounds_outside_it(runs):
    groups = group_runs([load_run(r) for r in runs])
    fig = draw_groups(groups, "env_steps", "return_mean", bounds={"random": 2.5, "oracle": 144.0}, ylim=(0.0, 5.0))
    ax = fig.axes[0]
    assert ax.get_ylim() == (0.0, 5.0)
    assert [t.get_text() for t in ax.texts] == ["random"]  # the oracle's line lies above the range
    fig = draw_groups(groups, "env_steps", "return_mean", bounds={"oracle": 144.0})
    assert ax.get_ylim() != fig.axes[0].get_ylim() and fig.axes[0].get_ylim()[1] >= 144.0
    import matplotlib.pyplot as plt  # draw_groups has chosen the headless backend

    plt.close("all")
    out = runs[0].parent / "zoom.png"
    result = plot_here(*runs, "--out", out, "--ylim", "0", "5")
    assert result.exit_code == 0, result.output
    assert out.read_bytes().startswith(b"\x89PNG")


@pytest.mark.parametrize("extra,needle", [
    (["--metric", "env/nothing"], "no metrics line reports 'env/nothing'"),
    (["--label", "only-one"], "1 --label for 2 curves"),
    (["--bound", "random"], "--bound needs NAME=NUMBER"),
    (["--ylim", "3", "0"], "--ylim needs LOW < HIGH, got 3 0"),
])
def test_bad_input_is_one_line_and_exit_2(runs, tmp_path, extra, needle):
    result = plot_here(*runs, "--out", tmp_path / "f.png", *extra)
    assert result.exit_code == 2 and needle in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "f.png").exists()


def test_a_directory_that_is_not_a_run_and_a_bad_suffix_are_refused(tmp_path, runs):
    proc = run_plot(tmp_path, "--out", tmp_path / "f.png")  # the user's path: a process, stderr, exit 2
    assert proc.returncode == 2 and "is not a run directory" in proc.stderr and len(proc.stderr.splitlines()) == 1
    result = plot_here(*runs, "--out", tmp_path / "f.jpg")
    assert result.exit_code == 2 and "--out must end in .png, .svg, .pdf" in result.output


def test_runs_that_repeat_a_seed_are_counted_as_runs_and_seeds(tmp_path):
    # The quick start run again (seed 0 each time) and seeds 1-2: one curve of four runs, three seeds.
    runs = [make_run(tmp_path, f"r{i}", 20, seed, [(0, 0.0), (10, 1.0)]) for i, seed in enumerate((0, 0, 1, 2))]
    assert [g.label for g in group_runs([load_run(r) for r in runs])] == ["hidden-reward (4 runs, 3 seeds)"]


def test_many_curves_put_the_legend_beside_the_axes_not_over_them(tmp_path):
    def legend_right_of_axes(n):
        runs = [make_run(tmp_path, f"n{n}-cc{cc}", cc, 1, [(0, 0.0), (10, float(cc))]) for cc in range(n)]
        fig = draw_groups(group_runs([load_run(r) for r in runs]), "env_steps", "return_mean")
        fig.canvas.draw()
        ax = fig.axes[0]
        legend, box = ax.get_legend().get_window_extent(), ax.get_window_extent()
        import matplotlib.pyplot as plt  # draw_groups has chosen the headless backend

        plt.close(fig)
        return len(ax.get_legend().get_texts()), legend.x0 >= box.x1

    assert legend_right_of_axes(3) == (3, False)
    assert legend_right_of_axes(7) == (7, True)
