"""Results as data: every number the docs render from docs/results/*.json matches its record.

The README's presets table, the blocks between ``<!-- results:NAME -->`` markers in README.md and
docs/*.md, and ``expected`` of a3c2/presets.toml are rendered by ``a3c2/tools/results.py``; after
changing a record, ``python -m a3c2.tools.results`` rewrites them. A number edited by hand in the
docs, or a record changed without rendering, fails here.
"""

import json
import shutil
from pathlib import Path

from a3c2.tools import results

ROOT = Path(__file__).resolve().parent.parent


def test_every_rendered_part_matches_its_record():
    assert results.problems(ROOT) == []


def test_every_measurement_names_command_commit_date_and_a_known_machine():
    records = results.load_records(ROOT)
    machines = {m["id"] for m in records["machines"]["machines"]}
    for name, rec in records.items():
        groups = rec.get("groups", {}).values() if "groups" in rec else ([rec] if "command" in rec else [])
        for group in groups:
            assert all(group.get(k) for k in results.REQUIRED), (name, group.get("label"))
            assert group["machine"] in machines, (name, group["machine"])


def test_the_presets_table_and_presets_toml_are_rendered(tmp_path):
    text = (ROOT / "README.md").read_text()
    assert "<!-- results:presets -->" in text
    expected = results.expected_texts(results.load_records(ROOT))
    assert {"hidden-reward", "navigation", "traffic", "pursuit", "mpe-spread"} <= set(expected)


def _copy(tmp_path: Path) -> Path:
    for part in ("README.md", "docs", "a3c2/presets.toml"):
        src, dst = ROOT / part, tmp_path / part
        dst.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if src.is_dir() else shutil.copy)(src, dst)
    return tmp_path


def test_a_number_changed_in_a_record_or_in_the_docs_is_caught(tmp_path):
    root = _copy(tmp_path)
    record = root / "docs/results/preset-navigation.json"
    rec = json.loads(record.read_text())
    rec["groups"]["channel"]["runs"][0]["return"] += 0.5
    record.write_text(json.dumps(rec))
    assert any("README.md" in p for p in results.problems(root))
    assert any("presets.toml" in p for p in results.problems(root))
    shutil.copy(ROOT / "docs/results/preset-navigation.json", record)
    readme = root / "README.md"
    readme.write_text(readme.read_text().replace("90.7 ± 2.7 over seeds 1-5", "90.8 ± 2.7 over seeds 1-5"))
    assert any("README.md" in p for p in results.problems(root))


def test_cite_formats():
    rec = {"groups": {"g": {"runs": [{"x": 1.0}, {"x": 2.0}, {"x": 3.0}],
                            "recorded": {"y": {"mean": 0.5, "std": 0.1, "note": "n"}}}}, "n": 4.0}
    assert results.cite("{g.x}", rec, {}) == "2.00 ± 1.00"
    text = results.cite("{g.x:range1} {g.x:n} {g.x:values0} {g.y:mean3} {n:mean0}", rec, {})
    assert text == "1.0 to 3.0 3 1 / 2 / 3 0.500 4"
    assert results.cite("{g.x:pct0}", {"groups": {"g": {"runs": [{"x": 0.5}]}}}, {}) == "50 %"


def test_cite_se_median_and_differences():
    rec = {"groups": {"a": {"runs": [{"x": 1.0}, {"x": 2.0}, {"x": 6.0}]}, "b": {"runs": [{"x": 0.0}, {"x": 0.0}]}}}
    assert results.cite("{a.x:se} {a.x:median1}", rec, {}) == "1.53 2.0"
    assert results.cite("{a.x~a.x:diff}", {"groups": {"a": {"runs": [{"x": 1.0}, {"x": 3.0}]}}}, {}) == "+0.00 (0.0 se)"
    two = {"groups": {"a": rec["groups"]["a"], "b": {"runs": [{"x": 0.0}, {"x": 1.0}]}}}
    assert results.cite("{a.x~b.x:diff1}", two, {}) == "+2.5 (1.6 se)"


def test_a_group_takes_the_runs_it_includes_and_a_text_may_be_lines(tmp_path):
    root = _copy(tmp_path)
    records = results.load_records(root)
    silent = records["preset-hidden-reward"]["groups"]["feed_forward_silent"]
    home = records["fig10-hidden-reward"]["groups"]["cc0"]
    assert silent["runs"][:len(home["runs"])] == home["runs"] and len(silent["runs"]) == len(home["runs"]) + 1
    made = results.blocks(records)
    assert made["fig10-hidden-reward-table"].count("\n") >= 7


def _good(env: str, evaluation: dict) -> float:
    groups = {"adversary": ("agent",), "crypto": ("alice", "bob")}[env]
    return sum(evaluation[f"return/group/{g}_mean"] for g in groups)


def test_the_mixed_motive_record_is_its_run_files():
    rows = [json.loads(line) for line in (ROOT / "docs/runs/mixed-motive/results.jsonl").read_text().splitlines()
            if line.strip()]
    groups = results.load_records(ROOT)["mixed-motive"]["groups"]
    assert sum(len(g["runs"]) for g in groups.values()) == len(rows)
    for row in rows:
        runs = groups[f"{row['env']}-{row['kind']}"]["runs"]
        run = next(r for r in runs if r.get("seed") == row.get("seed"))
        assert run["return"] == row["eval"]["return_mean"]
        assert abs(run["good"] - _good(row["env"], row["eval"])) < 1e-12
        assert run.get("env_steps") == row.get("env_steps") and run.get("wall_s") == row.get("wall_s")
