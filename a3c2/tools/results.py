"""Results as data: the records under docs/results/ and the text rendered from them.

A record is one JSON file under ``docs/results/``. A measurement in it (a *group*: a preset with
its channel, its silent twin, ...) holds the command that produced it, the commit, the date, the
machine id (``machines.json``) and its raw values, one dict per run (``runs``); a value kept
only as a mean (± std) or a range, where the per-run values were never written down, sits under
``recorded`` with a note saying so.

The docs never hold a number of their own where a record has it: every block between
``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in README.md and docs/*.md, and every
``expected`` of a3c2/presets.toml, is rendered here, and ``tests/test_results_records.py`` fails
when one differs from its record. After changing a record (or after a benchmark wrote one):

    python -m a3c2.tools.results            # rewrite the blocks and presets.toml's expected
    python -m a3c2.tools.results --check    # list what differs, exit 1 if anything does

Text in a record may cite values with ``{REF}`` or ``{REF:FMT}``. REF is a dotted path into the
record (or, when its first part names another record, into that one) ending at a quantity: a
group's ``runs`` give mean ± std over runs (ddof = 1), a number gives itself. FMT is one of
``ms`` (mean ± std, the default), ``mean``, ``std``, ``se`` (std / sqrt(n)), ``median``, ``range``,
``min``, ``max``, ``values`` (each run's value, " / " between), ``pcts`` (the same as percents),
``n`` (the number of runs), ``pct`` (a fraction as percent)
or ``text`` (a string field as is), followed by the digits (``ms3``; 2 unless said).
``{A~B:diff}`` cites a difference of two quantities, A's mean less B's, with how many standard
errors of the difference it is (``+3.28 (6.5 se)``; both need per-run values).

A record's ``texts`` (a string, or a list of lines joined by newlines) render as the blocks
``NAME-KEY``: a table written as text with its numbers cited. A group may take its first runs
from another record's group (``"include": "RECORD.GROUP"``), so that runs two tables share have
one home.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORDS = Path("docs/results")
DOCS = ("README.md", "docs")
PRESETS_TOML = Path("a3c2/presets.toml")
REQUIRED = ("command", "commit", "date", "machine")
BLOCK = re.compile(r"(<!-- results:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results:(?P=name) -->)", re.S)
REF = re.compile(r"\{(?P<ref>[\w./~-]+?)(?::(?P<fmt>[a-z]+)(?P<digits>\d*))?\}")


def provenance(machine: str, root: Path = ROOT) -> dict:
    """The commit (with ``-dirty`` when tracked files have changes), today's date (UTC), the machine id."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True).stdout.strip()
    commit = git("rev-parse", "HEAD") or "unknown"
    if git("status", "--porcelain", "--untracked-files=no"):
        commit += "-dirty"
    return {"commit": commit, "date": datetime.datetime.now(datetime.timezone.utc).date().isoformat(),
            "machine": machine}


def load_records(root: Path = ROOT) -> dict[str, dict]:
    records = {p.stem: json.loads(p.read_text()) for p in sorted((root / RECORDS).glob("*.json"))}
    for rec in records.values():
        for group in rec.get("groups", {}).values():
            if "include" in group:
                name, _, gname = group["include"].partition(".")
                group["runs"] = [dict(run) for run in records[name]["groups"][gname]["runs"]] + group.get("runs", [])
    return records


# ---- values -----------------------------------------------------------------------------------

def _is_group(node) -> bool:
    return isinstance(node, dict) and ("runs" in node or "recorded" in node)


def quantity(group: dict, key: str) -> dict:
    """One quantity of a group: its per-run values where every run has it, else what was recorded."""
    runs = group.get("runs", [])
    values = [run[key] for run in runs if key in run]
    if values and len(values) == len(runs):
        return {"values": values}
    if key in group.get("recorded", {}):
        return dict(group["recorded"][key])
    if values:
        return {"values": values}
    raise KeyError(f"no {key!r} in the group ({group.get('what', '?')})")


def _mean(values):
    return sum(values) / len(values)


def _std(values):
    m = _mean(values)
    return math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else float("nan")


def _num(x: float, digits: int) -> str:
    return f"{x:,.{digits}f}" if abs(x) >= 10_000 else f"{x:.{digits}f}"


def shown(q: dict, fmt: str = "ms", digits: int = 2) -> str:
    """A quantity as text in the named format."""
    vals = q.get("values")
    if fmt == "n":
        return str(len(vals)) if vals is not None else str(q["n"])
    if fmt == "values":
        return " / ".join(_num(v, digits) for v in vals)
    if fmt == "pcts":
        return " / ".join(_num(100 * v, digits) + " %" for v in vals)
    if fmt == "pct":
        return _num(100 * (_mean(vals) if vals else q["mean"]), digits) + " %"
    if fmt in ("range", "min", "max"):
        lo, hi = (min(vals), max(vals)) if vals else (q["min"], q["max"])
        return {"min": _num(lo, digits), "max": _num(hi, digits)}.get(fmt, f"{_num(lo, digits)} to {_num(hi, digits)}")
    if not vals and "mean" not in q:
        return shown(q, "range", digits)
    if fmt == "median":
        ordered = sorted(vals)
        mid = len(ordered) // 2
        return _num(ordered[mid] if len(ordered) % 2 else (ordered[mid - 1] + ordered[mid]) / 2, digits)
    mean = _mean(vals) if vals else q["mean"]
    std = _std(vals) if vals else q.get("std", float("nan"))
    if fmt == "se":
        return _num(std / math.sqrt(len(vals) if vals else q["n"]), digits)
    if fmt == "mean":
        return _num(mean, digits)
    if fmt == "std":
        return _num(std, digits)
    if fmt == "ms":
        return _num(mean, digits) + ("" if math.isnan(std) else f" ± {_num(std, digits)}")
    raise ValueError(f"unknown format {fmt!r}")


def resolve(ref: str, record: dict, records: dict[str, dict]):
    parts = ref.split(".")
    node = records[parts[0]] if parts[0] in records and parts[0] not in record else record
    if node is not record:
        parts = parts[1:]
    for i, part in enumerate(parts):
        if _is_group(node) and part not in node:
            return quantity(node, ".".join(parts[i:]))
        node = node["groups"][part] if part not in node and part in node.get("groups", {}) else node[part]
    return node


def _se_count(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 9.95 else f"{x:.1f}"


def difference(a: dict, b: dict, digits: int = 2) -> str:
    """A's mean less B's, and that in standard errors of the difference: ``+3.28 (6.5 se)``."""
    va, vb = a["values"], b["values"]
    d = _mean(va) - _mean(vb)
    se = math.sqrt(_std(va) ** 2 / len(va) + _std(vb) ** 2 / len(vb))
    return f"{d:+.{digits}f} ({_se_count(abs(d) / se)} se)"


def cite(text: str, record: dict, records: dict[str, dict]) -> str:
    """Text with every ``{REF:FMT}`` replaced by the value it names."""
    def one(m: re.Match) -> str:
        fmt, digits = m["fmt"] or "ms", int(m["digits"]) if m["digits"] else 2
        if "~" in m["ref"]:
            a, b = (resolve(r, record, records) for r in m["ref"].split("~"))
            return difference(a, b, digits)
        node = resolve(m["ref"], record, records)
        if fmt == "text" or isinstance(node, str):
            return str(node)
        if isinstance(node, (int, float)):
            node = {"values": [node]}
        return shown(node, fmt, digits)
    return REF.sub(one, text)


# ---- tables -----------------------------------------------------------------------------------

def _steps(n: int) -> str:
    return f"{n / 1e6:g}M"


def presets_table(records: dict[str, dict]) -> str:
    """The presets at a glance (README, "Presets"; RESULTS, "Summary"), one row per preset record."""
    lines = ["| preset | env steps | return, channel | return, CC=0 | random | key metric: channel / CC=0 / random |",
             "|---|---|---|---|---|---|"]
    for rec in _presets(records):
        row = rec["table"]
        cells = [rec["preset"], _steps(rec["env_steps"]), *(cite(row[k], rec, records)
                                                            for k in ("channel", "silent", "random", "metric"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# The presets table's order: the paper's POC suite, then MPE.
ORDER = ("hidden-reward", "navigation", "traffic", "pursuit", "mpe-speaker-listener", "mpe-spread", "mpe-spread-local",
         "mpe-reference", "mpe-tag", "mpe-tag-duel")


def _presets(records):
    found = [r for name, r in records.items() if name.startswith("preset-") and "table" in r]
    return sorted(found, key=lambda r: ORDER.index(r["preset"]) if r["preset"] in ORDER else len(ORDER))


def _machine(records, mid: str) -> str:
    return mid if mid in {m["id"] for m in records["machines"]["machines"]} else f"{mid} (unknown id)"


def runs_table(rec: dict, records: dict[str, dict]) -> str:
    """Every run of a record, one row each, with where and how it was measured."""
    cols = rec["columns"]
    lines = ["| run | seed | " + " | ".join(c["label"] for c in cols) + " |", "|---|---|" + "---|" * len(cols)]
    notes = []
    for gname, group in rec["groups"].items():
        label = group.get("label", gname)
        for run in group.get("runs", []):
            cells = []
            for c in cols:
                v = run.get(c["key"])
                cells.append("–" if v is None else (_num(100 * v, c.get("digits", 1)) + " %" if c.get("pct")
                                                    else _num(v, c.get("digits", 2))))
            mark = ""
            if run.get("note"):
                notes.append(run["note"])
                mark = f" [{len(notes)}]"
            lines.append(f"| {label}{mark} | {run.get('seed', '–')} | " + " | ".join(cells) + " |")
        summary = []
        for c in cols:
            try:
                q = quantity(group, c["key"])
            except KeyError:
                summary.append("")
                continue
            if q.get("values") is not None and len(q["values"]) < 2:
                summary.append("")
                continue
            text = shown(q, "pct" if c.get("pct") else "ms", c.get("digits", 2))
            if "values" not in q:
                notes.append(q.get("note", "per-run values not recorded"))
                text += f" [{len(notes)}]"
            summary.append(f"**{text}**")
        if any(summary):
            lines.append(f"| {label}, mean ± std | | " + " | ".join(summary) + " |")
    out = ["\n".join(lines), ""]
    for gname, group in rec["groups"].items():
        where = "; ".join(f"{k} {_machine(records, group[k]) if k == 'machine' else group[k]}" for k in
                          ("commit", "date", "machine") if k in group)
        out.append(f"- {group.get('label', gname)}: `{group['command']}`"
                   + (f", {group['episodes']} episodes" if "episodes" in group else "") + f" ({where})."
                   + (f" {group['where']}" if group.get("where") else ""))
    out += [f"- [{i}] {n}" for i, n in enumerate(notes, 1)]
    return "\n".join(out)


# The metrics the bounds table shows beside the return: (label, key, digits).
BOUNDS_SHOWN = {
    "hidden-reward": [("found", "env/found", 2), ("found at", "env/found_at", 1)],
    "navigation": [("covered", "env/covered", 3)],
    "traffic": [("crashes", "env/crashes", 1), ("stops", "env/stops", 1)],
    "pursuit": [("prey caught", "env/prey_captured", 2)],
    "mpe-spread": [("min_dist_sum", "env/min_dist_sum", 3), ("final", "env/final_min_dist_sum", 3),
                   ("collisions", "env/collisions", 2)],
    "mpe-spread-local": [("min_dist_sum", "env/min_dist_sum", 3), ("final", "env/final_min_dist_sum", 3),
                         ("collisions", "env/collisions", 2)],
    "mpe-speaker-listener": [("final_dist", "env/final_dist", 3), ("final_sq_dist", "env/final_sq_dist", 4),
                             ("reached", "env/reached", 3)],
    "mpe-reference": [("final_dist", "env/final_dist", 3)],
    "mpe-tag": [("touches", "env/touches", 2)],
    "mpe-tag-duel": [("touches", "env/touches", 2)],
}


def _bound_return(by: dict, policy: str) -> str:
    return "–" if policy not in by else f"{by[policy]['return_mean']:.2f} ± {by[policy]['return_std']:.2f}"


def _bound_metric(by: dict, policy: str, spec: list) -> str:
    return ", ".join(f"{label} {_num(by[policy][key], d)}" for label, key, d in spec if key in by.get(policy, {}))


def bounds_table(records: dict[str, dict]) -> str:
    rec = records["bounds"]
    lines = ["| preset | random return | random metric | scripted team | oracle return | oracle metric |",
             "|---|---|---|---|---|---|"]
    for preset, spec in BOUNDS_SHOWN.items():
        if preset not in rec["presets"]:
            continue
        by = rec["presets"][preset]
        lines.append(f"| {preset} | {_bound_return(by, 'random')} | {_bound_metric(by, 'random', spec)} "
                     f"| {_bound_return(by, 'scripted')} | {_bound_return(by, 'oracle')} "
                     f"| {_bound_metric(by, 'oracle', spec)} |")
    lines += ["", f"`{rec['command']}` ({rec['episodes']} episodes; commit {rec['commit'][:7]}, {rec['date']}, "
              f"machine {rec['machine']}; every number in `docs/results/bounds.json`)."]
    return "\n".join(lines)


def machines_table(records: dict[str, dict]) -> str:
    lines = ["| machine id | CPU | cores | reference throughput | where the docs met it |", "|---|---|---|---|---|"]
    for m in records["machines"]["machines"]:
        lines.append(f"| `{m['id']}` | {m['cpu']} | {m['cores']} | {m.get('throughput', '–')} | {m['seen']} |")
    return "\n".join(lines)


def summary_table(records: dict[str, dict]) -> str:
    rec = records["summary"]
    lines = ["| paper | what | the paper | here | command | section |", "|---|---|---|---|---|---|"]
    for row in rec["rows"]:
        lines.append("| " + " | ".join(cite(row[k], row, records) if k == "ours" else row[k]
                                        for k in ("figure", "what", "paper", "ours", "command", "section")) + " |")
    return "\n".join(lines)


def blocks(records: dict[str, dict]) -> dict[str, str]:
    """Every block the docs may hold, by name."""
    out = {"presets": presets_table(records), "bounds": bounds_table(records),
           "machines": machines_table(records), "summary": summary_table(records)}
    for name, rec in records.items():
        if "columns" in rec:
            out[f"runs-{name}"] = runs_table(rec, records)
        for key, text in rec.get("texts", {}).items():
            out[f"{name}-{key}"] = cite(text if isinstance(text, str) else "\n".join(text), rec, records)
    return out


def expected_texts(records: dict[str, dict]) -> dict[str, str]:
    """presets.toml's ``expected`` of each preset with a record (ASCII: ``+-`` for ``±``)."""
    return {rec["preset"]: cite(rec["expected"], rec, records).replace("±", "+-")
            for rec in records.values() if "expected" in rec and "preset" in rec}


# ---- writing and checking ----------------------------------------------------------------------

def _docs(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def rendered(root: Path = ROOT, records: dict | None = None) -> dict[Path, str]:
    """Each file that holds a rendered part, as it should read."""
    records = records or load_records(root)
    made, out = blocks(records), {}
    def fill(m: re.Match) -> str:
        if m["name"] not in made:
            raise KeyError(f"no record renders the block {m['name']!r}")
        return m.group(1) + made[m["name"]] + "\n" + m.group(4)

    for path in _docs(root):
        text = path.read_text()
        new = BLOCK.sub(fill, text)
        if BLOCK.search(text):
            out[path] = new
    toml = root / PRESETS_TOML
    text, expected = toml.read_text(), expected_texts(records)
    section = None
    lines = []
    for line in text.splitlines(keepends=True):
        if m := re.match(r"\[([\w-]+)\]", line):
            section = m[1]
        if line.startswith("expected = ") and section in expected:
            line = "expected = " + json.dumps(expected[section], ensure_ascii=False) + "\n"
        lines.append(line)
    out[toml] = "".join(lines)
    return out


def problems(root: Path = ROOT) -> list[str]:
    """What is wrong: a record without its provenance, a rendered part that differs from its record."""
    records = load_records(root)
    found = []
    machines = {m["id"] for m in records["machines"]["machines"]}
    for name, rec in records.items():
        groups = list(rec.get("groups", {}).items()) or ([(name, rec)] if "command" in rec else [])
        for gname, group in groups:
            missing = [k for k in REQUIRED if not group.get(k)]
            if missing:
                found.append(f"{name}/{gname}: no {', '.join(missing)}")
            elif group["machine"] not in machines:
                found.append(f"{name}/{gname}: machine {group['machine']!r} is not in machines.json")
    for path, text in rendered(root, records).items():
        if path.read_text() != text:
            old, new = path.read_text().splitlines(), text.splitlines()
            diff = [f"  - {a}\n  + {b}" for a, b in zip(old, new) if a != b][:3]
            found.append(f"{path.relative_to(root)} differs from its records:\n" + "\n".join(diff))
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="render the docs' result tables from docs/results/*.json")
    ap.add_argument("--check", action="store_true", help="write nothing; list what differs, exit 1 if anything")
    args = ap.parse_args(argv)
    if args.check:
        found = problems()
        print("\n".join(found) or "every rendered part matches its record")
        return 1 if found else 0
    for path, text in rendered().items():
        if path.read_text() != text:
            path.write_text(text)
            print(f"rendered {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
