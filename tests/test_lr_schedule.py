"""--lr-schedule linear, seen as a user sees it: the lr in metrics.jsonl falls with the env steps."""

import json

import pytest

from tests.cli_process import run_a3c2


@pytest.mark.parametrize("mode", [["--in-process"], []], ids=["in-process", "server-and-worker-processes"])
def test_linear_schedule_lowers_the_logged_lr_with_the_env_steps(tmp_path, mode):
    out = tmp_path / "run"
    args = ["train", "--preset", "hidden-reward", "--size-x", "1",
            "--comm-channels", "2", "--envs-per-worker", "8", "--workers", "1", "--max-steps", "10000",
            "--lr", "1e-3", "--lr-schedule", "linear", "--log-interval", "0.2", "--no-progress",
            "--out", str(out), *mode]
    proc = run_a3c2(*args)
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    lines = [x for x in lines if "lr" in x and x["env_steps"] > 0]
    assert len(lines) >= 3
    for line in lines:
        # The server sets the lr from the reports it has folded, so it trails the logged steps a little.
        assert line["lr"] == pytest.approx(1e-3 * max(0.0, 1 - line["env_steps"] / 10000), abs=1.5e-4)
    assert lines[-1]["lr"] < 0.3e-3 < 0.7e-3 < lines[0]["lr"]
