"""``a3c2 presets``: every preset with its environment, team, channel, budget and expected result."""

from __future__ import annotations

import json

import click

from a3c2.config import config_from_preset, preset_names, preset_row


def describe(name: str) -> dict:
    """One preset as the user meets it: what it trains, for how long, and how it departs from Table 1."""
    row = preset_row(name)
    cfg = config_from_preset(name)
    paper = row.get("paper", {})
    return {
        "preset": name, "env": cfg.env.name, "env_kwargs": cfg.env.kwargs, "agents": row.get("agents"),
        "comm_channels": cfg.model.comm_channels, "size_x": cfg.model.size_x,
        "topology": cfg.channel.topology, "receive": cfg.channel.receive,
        "max_steps": cfg.train.max_steps, "workers": cfg.train.workers, "envs_per_worker": cfg.train.envs_per_worker,
        "differs_from_table1": {key: {"here": row[key], "paper": value} for key, value in paper.items()},
        "expected": row.get("expected", ""),
    }


def _shown(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def _text(d: dict) -> str:
    differs = ", ".join(f"{k} {_shown(v['here'])} (paper {_shown(v['paper'])})"
                        for k, v in d["differs_from_table1"].items())
    env = d["env"] + (f" {d['env_kwargs']}" if d["env_kwargs"] else "")
    channel = f"CC={d['comm_channels']}" + (f", {d['topology']} topology, {d['receive']} of received"
                                            if d["topology"] != "broadcast" else "")
    return (f"{d['preset']}\n  env {env}, {d['agents']} agents, {channel}, x={d['size_x']}\n"
            f"  budget {d['max_steps']:,} env steps, {d['workers']} workers x {d['envs_per_worker']} envs\n"
            f"  not as in Table 1: {differs or 'nothing'} (--paper runs Table 1's values)\n"
            f"  expected: {d['expected']}")


@click.command("presets")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object per preset")
def presets_command(as_json):
    """List every preset: environment, agents, CC, budget, departures from Table 1, expected result."""
    rows = [describe(name) for name in preset_names()]
    click.echo("\n".join(json.dumps(r) if as_json else _text(r) for r in rows))
