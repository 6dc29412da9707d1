"""The agent node's inbox: what its Zenoh callbacks keep for the main loop."""

import time
from types import SimpleNamespace

import zenoh

from deploy.inbox import Inbox


def sample(payload: bytes, key: str = "a3c2/r/deploy/obs/agent_0"):
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: payload), key_expr=key)


def reading_inbox():
    malformed = []

    def read(payload: bytes):
        if payload.startswith(b"obs"):
            return payload.decode()
        malformed.append(payload)
        return None

    return Inbox("agent_0", "r", read), malformed


def test_the_newest_valid_observation_wins():
    inbox, _ = reading_inbox()
    inbox.on_observation(sample(b"obs 1"))
    inbox.on_observation(sample(b"obs 2"))
    observation, _ = inbox.next_observation(0.1)
    assert observation == "obs 2"
    assert inbox.next_observation(0.05) is None  # taken once


def test_a_malformed_observation_is_counted_and_never_displaces_an_unread_valid_one():
    inbox, malformed = reading_inbox()
    inbox.on_observation(sample(b"obs 3"))
    inbox.on_observation(sample(b"\x93garbage"))
    assert malformed == [b"\x93garbage"]
    observation, _ = inbox.next_observation(0.1)
    assert observation == "obs 3"


def test_an_observation_freezes_the_message_slots_of_its_arrival():
    inbox, _ = reading_inbox()
    inbox.on_message(sample(b"m1", "a3c2/r/deploy/msg/agent_1"))
    inbox.on_observation(sample(b"obs 4"))
    inbox.on_message(sample(b"m2", "a3c2/r/deploy/msg/agent_1"))
    _, frozen = inbox.next_observation(0.1)
    assert [a.payload for a in frozen["agent_1"]] == [b"m1"]
    assert [a.payload for a in inbox.messages("agent_1")] == [b"m2", b"m1"]  # two slots, newest first


def world_token(kind):
    return SimpleNamespace(kind=kind)


def test_a_world_whose_token_goes_ends_the_node_at_once_without_a_grace():
    inbox, _ = reading_inbox()
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.PUT))
    assert not inbox.done
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.DELETE))
    assert inbox.world_lost and inbox.done and inbox.next_observation(0.01) is None


def test_a_world_back_within_the_grace_is_carried_on_with_and_one_gone_longer_ends_the_node():
    """A partition longer than Zenoh's lease takes the world's token away until the session is
    rebuilt: within ``world_grace_s`` that is not the end of the run."""
    inbox = Inbox("agent_0", "r", lambda payload: payload.decode(), world_grace_s=0.2)
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.PUT))
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.DELETE))
    assert not inbox.done and inbox.next_observation(0.05) is None  # still waiting for it
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.PUT))
    inbox.on_observation(sample(b"obs after the partition"))
    assert inbox.next_observation(0.25) == ("obs after the partition", {}) and not inbox.done
    inbox.on_world_liveliness(world_token(zenoh.SampleKind.DELETE))
    gone_at = time.monotonic()
    while not inbox.done and time.monotonic() < gone_at + 5:  # the main loop's bounded waits
        assert inbox.next_observation(0.05) is None
    assert inbox.done and time.monotonic() - gone_at >= 0.2
