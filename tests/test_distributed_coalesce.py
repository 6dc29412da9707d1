"""A real ``a3c2 server --coalesce 8`` with a real ``a3c2 worker --accumulate 2`` and pushers of
this test's own that keep its queue full: pushes are applied in fewer Adam steps than pushes, bad
ones among them are refused alone, the worker trains on, and the checkpoint numbers every push
the server applied."""

import threading

import numpy as np

from a3c2.run import directory as run_dir
from a3c2.wire.protocol.training import encode_push
from a3c2.wire.service import GradientPush
from tests.cli_process import wait_for
from tests.distributed_fixtures import Client, free_endpoint, status_of, unique_run, worker_updates

PUSHERS = 6
BAD = 5
DEADLINE_S = 90.0


def keep_pushing(client: Client, worker: str, stop: threading.Event, last: dict) -> None:
    """Closed loop, one push in flight, each on the version the previous reply made."""
    version, params = client.params()
    grads = {g: {n: np.full(a.shape, 1e-4, np.float32) for n, a in t.items()} for g, t in params.items()}
    push_id = 0
    while not stop.is_set():
        push_id += 1
        ok, reply = client.update(encode_push(client.run, GradientPush(worker, "inc", push_id, version, grads, False)))
        assert ok, reply
        version, last[worker] = reply["version"], push_id


def test_a_coalescing_server_applies_every_push_in_fewer_steps(processes, tmp_path):
    run, endpoint, out = unique_run("coalesce"), free_endpoint(), tmp_path / "run"
    server = processes.server("server", run, endpoint, "--coalesce", "8", "--max-steps", "1000000000",
                              "--out", str(out))
    worker = processes.worker("w0", run, endpoint, "--accumulate", "2")
    client = Client(endpoint, run)
    stop, last = threading.Event(), {}
    pushers = [threading.Thread(target=keep_pushing, args=(client, f"p{i}", stop, last), daemon=True)
               for i in range(PUSHERS)]
    try:
        for thread in pushers:
            thread.start()

        def coalesced_and_worker_trains():
            assert server.alive() and worker.alive(), server.stderr()[-2000:] + worker.stderr()[-2000:]
            s = status_of(client)
            return s["updates_applied"] > s["version"] + 50 and worker_updates(s, "w0") >= 5 and s["env_steps"] > 0

        wait_for(coalesced_and_worker_trains, DEADLINE_S, "coalesced steps and the worker's pushes applied")
        for i in range(BAD):  # amid the others' pushes, so some land in their batches: refused alone
            ok, reply = client.push("bad", i + 1, client.params()[0], value=float("nan"))
            assert not ok and reply["code"] == "not_finite", reply
            ok, reply = client.update(b"not msgpack")
            assert not ok and reply["code"] == "malformed", reply
    finally:
        stop.set()
        for thread in pushers:
            thread.join(timeout=30)
    status = status_of(client)
    client.close()
    assert status["updates_rejected"] == {"not_finite": BAD, "malformed": BAD}
    assert sum(w["updates_applied"] for w in status["workers"].values()) == status["updates_applied"]
    server.signal(15)
    assert server.wait(60) == 0, server.stderr()[-3000:]
    assert worker.wait(30) == 0, worker.stderr()[-3000:]
    meta = run_dir.read_checkpoint(out)[1]
    assert meta["version"] < meta["updates_applied"]
    numbered = meta["counters"]["last_push"]
    assert {k: v for k, v in numbered.items() if k.startswith("p")} == {f"p{i}/inc": last[f"p{i}"] for i in
                                                                         range(PUSHERS)}
    assert any(k.startswith("w0/") for k in numbered)
