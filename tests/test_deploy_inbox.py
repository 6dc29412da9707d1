"""The agent node's inbox: what its Zenoh callbacks keep for the main loop."""

from types import SimpleNamespace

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
