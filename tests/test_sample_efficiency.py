"""benchmarks/sample_efficiency.py: what it reads off metrics lines, against hand-made ones."""

from __future__ import annotations

import json

import pytest
import sample_efficiency as se  # benchmarks/ (pyproject: pytest pythonpath)


def lines(*rows):
    """Metrics lines from (time, env_steps, return or None, env-steps/s)."""
    return [{"time": t, "env_steps": n, "env_steps_per_s": r, **({"return_mean": g} if g is not None else {})}
            for t, n, g, r in rows]


RUN = lines((1.0, 0, None, 0.0), (2.0, 40_000, 4.0, 40_000.0), (3.0, 80_000, 15.0, 40_000.0),
            (4.0, 130_000, 22.0, 50_000.0), (5.0, 180_000, 19.0, 50_000.0), (61.0, 3_000_000, 60.0, 60_000.0))


def test_first_reach_is_the_first_window_at_or_above_the_target():
    assert se.first_reach(RUN, 20.0) == {"env_steps": 130_000, "seconds": 4.0}
    assert se.first_reach(RUN, 15.0) == {"env_steps": 80_000, "seconds": 3.0}
    assert se.first_reach(RUN, 100.0) is None


def test_return_at_is_the_last_window_by_then_and_none_past_the_run():
    assert se.return_at(RUN, 30) == 19.0
    assert se.return_at(RUN, 60) == 19.0  # the 61 s window ended after 60 s
    assert se.return_at(RUN, 120) is None


def test_summary_is_the_median_over_seeds_and_counts_who_reached():
    other = lines((1.0, 0, None, 0.0), (2.0, 50_000, 25.0, 30_000.0), (3.0, 90_000, 26.0, 30_000.0))
    never = lines((1.0, 0, None, 0.0), (2.0, 50_000, 5.0, 20_000.0), (3.0, 90_000, 6.0, 20_000.0))
    runs = [se.measure(r, [20.0]) for r in (RUN, other, never)]
    row = se.summarize(runs, [20.0])
    assert row["reached_20"] == "2/3" and row["steps_to_20"] is None  # a median needs every seed
    row = se.summarize(runs[:2], [20.0])
    assert row["steps_to_20"] == 90_000 and row["seconds_to_20"] == 3.0
    assert row["env_steps_per_s"] == pytest.approx((50_000.0 + 30_000.0) / 2)


def test_reference_row_reads_the_side_by_side_anchor(tmp_path):
    anchor = {"peer": {
        "a": {"env_steps_per_s_aggregate": 900.0, "env_steps_to_first_reach_return": {"20": 80_000},
              "return_at_wall_s": {"60": {"mean": 3.0}, "180": {"mean": 26.0}}},
        "b": {"env_steps_per_s_aggregate": 800.0, "env_steps_to_first_reach_return": {"20": 90_000},
              "return_at_wall_s": {"60": {"mean": 5.0}, "180": {"mean": 24.0}}}}}
    path = tmp_path / "anchor.json"
    path.write_text(json.dumps(anchor))
    row = se.reference_row(path, [20.0])
    assert row["env_steps_per_s"] == 850.0 and row["steps_to_20"] == 85_000
    assert row["return_at_60"] == 4.0 and row["return_at_180"] == 25.0 and row["return_at_30"] is None


def test_configs_parse_and_a_bad_one_says_the_form():
    assert se.RolloutConfig.parse("32x5@3e-3") == se.RolloutConfig(32, 5, 3e-3)
    four = se.RolloutConfig.parse("64x6@4e-3+a4+c8")
    assert four == se.RolloutConfig(64, 6, 4e-3, accumulate=4, coalesce=8) and four.key == "64x6@0.004+a4+c8"
    assert four.flags()[-6:] == ["--accumulate", "4", "--coalesce", "8", "--workers", "2"]
    many = se.RolloutConfig.parse("16x6@4e-3+w8+c8")
    assert (many.workers, many.coalesce, many.key) == (8, 8, "16x6@0.004+c8+w8")
    assert se.RolloutConfig.parse("64x6@4e-3").key == "64x6@0.004"
    with pytest.raises(Exception, match="BxT@LR"):
        se.RolloutConfig.parse("32-5")


def test_curves_are_drawn_beside_the_references(tmp_path):
    anchor = tmp_path / "anchor.json"
    anchor.write_text(json.dumps({"peer": {"a": {"return_curve_5k_env_step_windows": [[25_000, 2.9], [100_000, 20.8]],
                                                 "return_20s_bins": [2.6, 2.8, 12.9]}}}))
    assert se.reference_curves(anchor) == {"env_steps": [(25_000.0, 2.9), (100_000.0, 20.8)],
                                           "time": [(10.0, 2.6), (30.0, 2.8), (50.0, 12.9)]}
    dirs = []
    for seed in (1, 2):
        run = tmp_path / f"32x5@0.003-s{seed}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"preset": "hidden-reward", "train": {"seed": seed}}))
        (run / "metrics.jsonl").write_text("\n".join(json.dumps(line) for line in RUN))
        dirs.append(run)
    out = tmp_path / "curves.png"
    se.plot_curves(out, {"32x5@0.003": dirs}, anchor)
    assert out.stat().st_size > 10_000
