"""benchmarks/continuous_spread.py's record: what the docs render the continuous-action table from."""

from __future__ import annotations

import json

import continuous_spread

from a3c2.tools.results import runs_table


def fake_run(tmp_path, head, seed, min_dist, seconds):
    run = continuous_spread.run_dir(tmp_path, head, seed)
    run.mkdir(parents=True)
    (run / "metrics.jsonl").write_text(json.dumps({"time": seconds / 2}) + "\n" + json.dumps({"time": seconds}) + "\n")
    (run / "eval.json").write_text(json.dumps({"return_mean": -50.0 - seed, "env/min_dist_sum": min_dist,
                                               "env/final_min_dist_sum": min_dist / 4, "env/occupied_final": 2.5,
                                               "env/assignment_optimal": 0.6, "env/collisions": 0.8}))


def test_finished_runs_are_reused_and_recorded_with_their_training_clock(tmp_path):
    fake_run(tmp_path, "kumaraswamy", 1, 0.64, 1000.0)
    fake_run(tmp_path, "kumaraswamy", 2, 0.62, 1200.0)
    assert continuous_spread.main(["--heads", "kumaraswamy", "--seeds", "1", "2", "--machine", "epyc-2c",
                                   "--no-random", "--out", str(tmp_path)]) == 0  # nothing trained: both runs are there
    rec = json.loads((tmp_path / "continuous-spread.json").read_text())
    group = rec["groups"]["kumaraswamy"]
    assert group["machine"] == "epyc-2c" and group["episodes"] == 500
    assert "--action-dist kumaraswamy" in group["command"]
    assert [(r["seed"], r["return"], r["env/min_dist_sum"], r["wall_s"]) for r in group["runs"]] == \
        [(1, -51.0, 0.64, 1000.0), (2, -52.0, 0.62, 1200.0)]
    table = runs_table(rec, {"machines": {"machines": [{"id": "epyc-2c"}]}})
    assert "| kumaraswamy head | 1 | -51.00 | 0.640 | 0.160 |" in table
    assert "**0.630 ± 0.014**" in table  # the mean ± std over the two seeds, by hand: (0.64 + 0.62) / 2


def test_the_random_policy_row_is_uniform_draws_in_the_box():
    rand = continuous_spread.random_policy(episodes=8)
    assert rand["episodes"] == 8 and 1.5 < rand["env/min_dist_sum"] < 2.6  # the bounds record's random: 2.1
    rec = continuous_spread.record({}, 8, "epyc-2c", rand)
    assert rec["groups"]["random"]["runs"] == [{"return": rand["return_mean"], **{
        k: rand[k] for k in ("env/min_dist_sum", "env/final_min_dist_sum", "env/occupied_final",
                             "env/assignment_optimal", "env/collisions")}}]
