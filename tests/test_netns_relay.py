"""Relays between hosts (network namespaces, ``tests/netns_hosts.py``), by docs/DISTRIBUTED.md's
recipe: the server on one host, and on each worker host one ``a3c2 relay`` with its workers
connected to it only.

One run goes through a partition of a worker host (longer than Zenoh's lease) and then a killed
relay: the other host trains on throughout, the cut host's relay and workers come back by
themselves, its workers ask the server itself while their relay is dead, and nothing is applied
twice: what the server refuses is at most the pushes in flight at each fault.
"""

import signal
import time

import pytest

from tests.cli_process import START_TIMEOUT_S, Proc, wait_for
from tests.distributed_fixtures import unique_run, worker_updates
from tests.netns_hosts import Host, Network
from tests.test_netns_training import PARTITION_S, PORT, TIMEOUT_S, serve, status_at, stop_run, watch

RELAY_PORT = 7450
WORKERS = {"a": ["a0", "a1"], "b": ["b0"]}  # two workers behind one relay, one behind the other


def start_relay(network: Network, host: Host, run: str, server: str, name: str = "relay") -> Proc:
    proc = network.start_a3c2(host, f"{name}-{host.name}", "relay", "--run", run, "--connect", server,
                              "--listen", f"tcp/0.0.0.0:{RELAY_PORT}", "--id", host.name)
    wait_for(lambda: "relaying run" in proc.stdout() or not proc.alive(), START_TIMEOUT_S, f"relay {host.name}")
    assert proc.alive(), proc.stderr()
    return proc


def start_workers(network: Network, host: Host, run: str) -> list[Proc]:
    return [network.start_a3c2(host, w, "worker", "--run", run, "--id", w, "--relay", host.name,
                               "--connect", host.endpoint("tcp", RELAY_PORT)) for w in WORKERS[host.name]]


def relay(status: dict, name: str) -> dict:
    return status.get("relays", {}).get(name, {"alive": False, "forwards_applied": 0, "pushes_applied": 0})


def updates_of(status: dict, host: str) -> int:
    return sum(worker_updates(status, w) for w in WORKERS[host])


@pytest.mark.timeout(300)
def test_relays_on_two_hosts_through_a_partition_and_a_kill_apply_nothing_twice(network):
    server_host, a, b = network.add("server", "a", "b")
    run, endpoint = unique_run("netns-relay"), server_host.endpoint("tcp", PORT)
    server = serve(network, server_host, run, "--listen", f"tcp/0.0.0.0:{PORT}")
    relays = {h.name: start_relay(network, h, run, endpoint) for h in (a, b)}
    workers = [*start_workers(network, a, run), *start_workers(network, b, run)]
    watcher = watch(network, server_host, run, "--connect", endpoint)
    every = [w for names in WORKERS.values() for w in names]
    trained = watcher.wait(lambda s: all(worker_updates(s, w) >= 5 for w in every)
                           and all(relay(s, h)["alive"] for h in WORKERS), TIMEOUT_S, "every worker to push")
    # Every gradient came through a relay, counted per worker and per relay.
    assert trained["updates_applied"] == sum(relay(trained, h)["pushes_applied"] for h in WORKERS)
    assert all(relay(trained, h)["pushes_applied"] == updates_of(trained, h) for h in WORKERS)
    assert trained["workers_alive"] == 3 and trained["updates_rejected"] == {}

    # A partition of host a, past the lease: b trains on, a's relay waits and comes back by itself.
    down_at = time.monotonic()
    network.link_down(a)
    wait_for(lambda: "waiting for the parameter server" in relays["a"].stderr()
             and time.monotonic() >= down_at + PARTITION_S, 60, "relay a to say it waits")
    at_up = watcher.latest()
    network.link_up(a)
    back = watcher.wait(lambda s: updates_of(s, "a") >= updates_of(at_up, "a") + 10
                        and relay(s, "a")["forwards_applied"] > relay(at_up, "a")["forwards_applied"],
                        TIMEOUT_S, "host a to push through its relay again")
    series = watcher.series()
    cut_off = status_at(series, down_at + 1.0)
    assert updates_of(at_up, "a") == updates_of(cut_off, "a")  # nothing of a's arrived while cut off
    assert updates_of(at_up, "b") > updates_of(status_at(series, down_at), "b")  # b trained on
    # At most the one forward in flight at the cut is refused (a duplicate: it had been applied
    # before its reply was lost), and what it carried is stale only if b moved far meanwhile.
    refused = back["updates_rejected"]
    assert set(refused) <= {"duplicate", "stale"} and refused.get("duplicate", 0) <= 1, refused
    assert back["updates_applied"] == sum(worker_updates(back, w) for w in every)

    # Relay a killed: its workers ask the server itself (Zenoh's gossip gave them its address),
    # then use the relay again once it is back.
    relays["a"].signal(signal.SIGKILL)
    relays["a"].wait(10)
    gone = watcher.wait(lambda s: not relay(s, "a")["alive"], 60, "the server to see relay a go")
    direct = watcher.wait(lambda s: updates_of(s, "a") >= updates_of(gone, "a") + 10, TIMEOUT_S,
                          "a's workers to push to the server itself")
    assert relay(direct, "a")["forwards_applied"] == relay(gone, "a")["forwards_applied"]
    relays["a"] = start_relay(network, a, run, endpoint, name="relay-again")
    again = watcher.wait(lambda s: relay(s, "a")["alive"]
                         and relay(s, "a")["forwards_applied"] >= relay(direct, "a")["forwards_applied"] + 5,
                         TIMEOUT_S, "a's workers to push through the restarted relay")
    # The pushes the killed relay held are its workers' to lose: at most one each is refused as a
    # duplicate (forwarded before the kill, sent again to the server), on top of the partition's.
    extra = sum(again["updates_rejected"].values()) - sum(refused.values())
    assert set(again["updates_rejected"]) <= {"duplicate", "stale"} and extra <= len(WORKERS["a"]), again
    assert again["updates_applied"] == sum(worker_updates(again, w) for w in every)
    stop_run(server, workers)
    assert all(r.wait(60) == 0 for r in relays.values())
