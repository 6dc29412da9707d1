"""``a3c2 relay`` between workers and the server, as real processes on loopback: the workers
connect to the relay only, their pushes reach the server summed, the server counts them per
worker and per relay, a killed relay costs the run nothing (its workers ask the server itself
until it is back), hostile input to the relay's keys is refused there, and the run's stop ends
everyone."""

import re
import signal
import subprocess

import msgpack

from a3c2.wire import transport
from a3c2.wire.codec import header
from a3c2.wire.keys import RunKeys
from a3c2.wire.protocol.training import encode_push
from a3c2.wire.service import GradientPush, Member
from tests.cli_process import A3C2, START_TIMEOUT_S, wait_for
from tests.distributed_fixtures import Client, free_endpoint, unique_run, worker_updates

RUN_FOREVER = ["--max-steps", "1000000000"]
TIMEOUT_S = 120


def start_relay(processes, name, run, server, listen, relay_id="r1"):
    proc = processes.start(name, "relay", "--run", run, "--connect", server, "--listen", listen, "--id", relay_id)
    wait_for(lambda: "relaying run" in proc.stdout() or not proc.alive(), START_TIMEOUT_S, f"{name} to relay")
    assert proc.alive(), proc.stderr()
    return proc


def relay_status(status, relay="r1"):
    return (status or {}).get("relays", {}).get(relay, {"alive": False, "forwards_applied": 0, "pushes_applied": 0})


def test_workers_behind_a_relay_train_and_carry_on_when_it_is_killed(processes):
    run, server_end, relay_end = unique_run("relay"), free_endpoint(), free_endpoint()
    server = processes.server("server", run, server_end, *RUN_FOREVER)
    relay = start_relay(processes, "relay", run, server_end, relay_end)
    workers = [processes.worker(f"w{i}", run, relay_end, "--relay", "r1") for i in range(2)]
    client = Client(server_end, run)
    try:
        # The statistics travel apart from the pushes (a report every 0.1 s), so a status can count
        # five pushes of each worker before their first report: wait for both.
        through = wait_for(lambda: (s := client.status()) and all(worker_updates(s, f"w{i}") >= 5 for i in range(2))
                           and relay_status(s)["alive"] and s.get("env_steps", 0) > 0 and s, TIMEOUT_S,
                           "both workers to push and report through the relay")
        # Every gradient came through the relay (the workers were told of the server only through
        # it, and ask it first): the server counts each worker's pushes, and the relay's forwards and what they carried.
        r = relay_status(through)
        assert r["pushes_applied"] == through["updates_applied"] == sum(worker_updates(through, f"w{i}")
                                                                       for i in range(2))
        assert 1 <= r["forwards_applied"] <= r["pushes_applied"]
        assert through["workers_alive"] == 2  # the workers' liveliness crosses the relay
        assert through["env_steps"] > 0  # and their statistics (waited for above: a timeout there if they never come)
        shown = subprocess.run([*A3C2, "status", "--run", run, "--connect", server_end], capture_output=True,
                               text=True, timeout=60)
        assert shown.returncode == 0 and re.search(r"relays: r1 \(alive, \d+ forwards of \d+ pushes\)", shown.stdout)

        relay.signal(signal.SIGKILL)
        relay.wait(10)
        gone = wait_for(lambda: (s := client.status()) and not relay_status(s)["alive"] and s, 30, "the relay gone")
        # The workers go on meanwhile (Zenoh's gossip gave them the server's own endpoint, so they
        # ask it directly), and push through the relay again once it is back on its endpoint.
        again = start_relay(processes, "relay-again", run, server_end, relay_end)
        wait_for(lambda: (s := client.status()) and relay_status(s)["alive"] and all(
            worker_updates(s, f"w{i}") >= worker_updates(gone, f"w{i}") + 5 for i in range(2))
            and relay_status(s)["forwards_applied"] >= relay_status(gone)["forwards_applied"] + 5,
            TIMEOUT_S, "the workers to push through the restarted relay")
        assert all(w.alive() for w in workers)  # never restarted
        server.signal(signal.SIGTERM)
        assert server.wait(TIMEOUT_S) == 0
        assert again.wait(TIMEOUT_S) == 0 and all(w.wait(TIMEOUT_S) == 0 for w in workers)
    finally:
        client.close()
    assert "relay r1 joined" in server.stderr() and "relay r1 left" in server.stderr()
    assert "forwards of" in again.stdout()


def test_a_killed_relay_sends_its_workers_to_the_server_when_they_reach_it(processes):
    """A worker connected to both (told --relay) asks the server itself while the relay is away,
    and the relay again once it is back."""
    run, server_end, relay_end = unique_run("relay-fo"), free_endpoint(), free_endpoint()
    server = processes.server("server", run, server_end, *RUN_FOREVER)
    relay = start_relay(processes, "relay", run, server_end, relay_end)
    w0 = processes.worker("w0", run, server_end, "--connect", relay_end, "--relay", "r1")
    client = Client(server_end, run)
    try:
        wait_for(lambda: relay_status(s := client.status())["forwards_applied"] >= 3 and worker_updates(s, "w0") >= 3,
                 TIMEOUT_S, "w0 to push through the relay")
        relay.signal(signal.SIGKILL)
        relay.wait(10)
        cut = wait_for(lambda: (s := client.status()) and not relay_status(s)["alive"] and s, 30, "the relay gone")
        direct = wait_for(lambda: (s := client.status()) and worker_updates(s, "w0") >= worker_updates(cut, "w0") + 5
                          and s, TIMEOUT_S, "w0 to push to the server itself")
        # Those pushes came directly: the relay's count stands still while w0's goes on.
        assert relay_status(direct)["forwards_applied"] == relay_status(cut)["forwards_applied"]
        start_relay(processes, "relay-again", run, server_end, relay_end)
        wait_for(lambda: relay_status(client.status())["forwards_applied"] > relay_status(direct)["forwards_applied"],
                 TIMEOUT_S, "w0 to use the restarted relay")
    finally:
        client.close()
    server.signal(signal.SIGTERM)
    assert server.wait(TIMEOUT_S) == 0 and w0.wait(TIMEOUT_S) == 0


def test_hostile_input_to_a_relay_is_refused_there_and_it_goes_on(processes):
    run, server_end, relay_end = unique_run("relay-hostile"), free_endpoint(), free_endpoint()
    processes.server("server", run, server_end, *RUN_FOREVER)
    relay = start_relay(processes, "relay", run, server_end, relay_end)
    keys, client = RunKeys(run), Client(server_end, run)
    session = transport.open_session([relay_end], connect_timeout_s=10)
    try:
        version, params = client.params()
        grads = {g: {n: a * 0 for n, a in t.items()} for g, t in params.items()}

        def ask(payload):
            result = transport.query(session, keys.relay_update("r1"), payload, 10.0)
            assert not result.timed_out, "the relay did not answer"
            return result.ok, msgpack.unpackb(result.payload, raw=False)

        assert ask(b"\x00not msgpack")[1]["code"] == "malformed"
        assert ask(msgpack.packb({"schema": 1, "kind": "push", "run": run}))[1]["code"] == "malformed"
        nested = GradientPush("x", "inc", 1, version, grads, True, (Member("y", "inc", 1, version),))
        refused, reply = ask(encode_push(run, nested))  # a relay takes no other relay's push
        assert not refused and reply["code"] == "malformed"
        fine = GradientPush("x", "inc", 1, version, grads, False)
        assert ask(encode_push(run, fine)) == (True, {**header("push_reply", run), "accepted": True,
                                                       "version": version + 1, "staleness": 0, "stop": False})
        assert ask(encode_push(run, fine))[1]["code"] == "duplicate"
        assert client.status()["updates_applied"] == 1 and relay.alive()
    finally:
        session.close()
        client.close()
