"""The import rules of ../shared/DESIGN.md, read from the source: who may import whom."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROJECT = ("a3c2", "envs", "parameter_server", "worker", "deploy")


def imported_packages(path: Path) -> set[str]:
    """Top-level project packages a module imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(PROJECT)


def modules(package: str, skip: str | None = None) -> list[Path]:
    return [p for p in sorted((ROOT / package).rglob("*.py")) if skip is None or skip not in p.parts]


@pytest.mark.parametrize("package, allowed, skip", [
    ("envs", {"envs"}, None),
    ("a3c2", {"a3c2", "envs"}, "cli"),  # only the CLI wires in the process packages
    ("parameter_server", {"parameter_server", "a3c2", "envs"}, None),
    ("worker", {"worker", "a3c2", "envs"}, None),
    ("deploy", {"deploy", "a3c2", "envs"}, None),
])
def test_each_part_imports_only_what_the_design_allows(package, allowed, skip):
    offenders = {str(p.relative_to(ROOT)): sorted(imported_packages(p) - allowed) for p in modules(package, skip)}
    assert {k: v for k, v in offenders.items() if v} == {}
