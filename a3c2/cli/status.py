"""``a3c2 status``: ask a run's parameter server how it is doing (``ps/status``)."""

from __future__ import annotations

import json

import click

from a3c2.cli.errors import UserError, user_errors
from a3c2.cli.options import checked_run_name, zenoh_options
from a3c2.wire.codec import WireError
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol.training import decode_status
from a3c2.wire.transport import TransportError, open_session, query

CONNECT_TIMEOUT_S = 3.0


@click.command("status")
@zenoh_options(listen=False)
@click.option("--timeout", default=5.0, show_default=True, type=click.FloatRange(min=0.1), help="seconds to wait")
@click.option("--json", "as_json", is_flag=True, help="print the status as one JSON object")
def status(run, connect, zenoh_config, timeout, as_json):
    """Print the version, updates, refusals, workers and rates of a run's server."""
    run = checked_run_name(run)
    with user_errors(TransportError), open_session(
            connect, (), zenoh_config,
            connect_timeout_s=CONNECT_TIMEOUT_S if connect or zenoh_config else None) as session:
        result = query(session, RunKeys(run).ps_status, None, timeout)
    if not result.ok:
        raise UserError(f"no parameter server of run {run!r} answered on a3c2/{run}/ps/status within {timeout:g} s")
    try:
        report = decode_status(result.payload, run)
    except WireError as e:
        raise UserError(f"the status reply is unreadable: {e}") from None
    click.echo(json.dumps({"run": run, **report}, sort_keys=True) if as_json else describe(run, report))


def describe(run: str, s: dict) -> str:
    rejected = s.get("updates_rejected") or {}
    refusals = ", ".join(f"{code} {n}" for code, n in sorted(rejected.items()))
    workers = ", ".join(f"{w} ({'alive' if info['alive'] else 'gone'}, {info['updates_applied']} updates)"
                        for w, info in sorted(s.get("workers", {}).items()))
    relays = ", ".join(f"{r} ({'alive' if info['alive'] else 'gone'}, {info['forwards_applied']} forwards of "
                       f"{info['pushes_applied']} pushes)" for r, info in sorted((s.get("relays") or {}).items()))
    ret = s.get("return_mean")
    cap = f"of {s['max_steps']:,}" if s["max_steps"] else "(no step cap)"
    lines = [
        f"run {run}: preset {s['preset']}, env {s['env']}" + (" (stopping)" if s.get("stopping") else ""),
        f"version {s['version']}: {s['updates_applied']} updates applied, {sum(rejected.values())} refused"
        + (f" ({refusals})" if refusals else ""),
        f"env steps {s['env_steps']:,} {cap}, {s['episodes']:,} episodes"
        + (f", return {ret:.3f}" if ret is not None else ""),
        f"workers alive {s['workers_alive']}" + (f": {workers}" if workers else ""),
        *([f"relays: {relays}"] if relays else []),
        f"rates: {_rate(s.get('env_steps_per_s'))} env steps/s, {_rate(s.get('updates_per_s'))} updates/s; "
        f"staleness mean {s['staleness_mean']:.2f}, max {s['staleness_max']}",
    ]
    return "\n".join(lines)


def _rate(value) -> str:
    return "-" if value is None else f"{value:,.1f}"
