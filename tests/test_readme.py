"""The README's commands and code, as a newcomer copies them."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def block_after(heading: str, language: str) -> str:
    section = README[README.index(f"## {heading}\n"):]
    return re.search(rf"```{language}\n(.*?)```", section, re.S).group(1)


def test_the_python_example_runs_as_written(tmp_path):
    code = block_after("From Python", "python")
    budget, episodes = "max_steps=200_000", "episodes=100"
    assert budget in code and episodes in code
    (tmp_path / "example.py").write_text(code.replace(budget, "max_steps=2_000").replace(episodes, "episodes=10"))
    res = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr
    assert float(res.stdout.strip().splitlines()[-1]) < 0  # spread's return: minus the distances
    assert (tmp_path / "runs" / "spread" / "checkpoint" / "meta.json").is_file()


def test_the_install_is_one_command_per_line_and_the_test_command_is_cis():
    install = block_after("Install", "bash").strip().splitlines()
    assert len(install) == 3 and not any("&&" in line for line in install)
    test = block_after("Test", "bash").strip()
    assert test in (ROOT / ".ci" / "run").read_text()


def test_the_readme_is_a_map():
    assert len(README.splitlines()) <= 250
    for page in re.findall(r"\]\((docs/[A-Z_]+\.md)", README):
        assert (ROOT / page).is_file(), page
