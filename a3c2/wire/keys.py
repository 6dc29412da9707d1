"""Every Zenoh key expression of a run, built in one place (DESIGN.md, "Processes and the wire";
the whole table and the naming rules: docs/INTERNALS.md, "a3c2/wire/keys.py")."""

from __future__ import annotations

ROOT = "a3c2"
_FORBIDDEN = set("/*$#?")


def validate_name(value: str | int, what: str = "name") -> str:
    """``value`` as a key chunk, or a ValueError saying which character is not allowed."""
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ValueError(f"{what} must be a string or an int, got {type(value).__name__}")
    text = str(value)
    if not text:
        raise ValueError(f"{what} may not be empty")
    bad = sorted({c for c in text if c in _FORBIDDEN or c.isspace() or not c.isprintable()})
    if bad:
        raise ValueError(f"{what} {text!r} may not contain {' '.join(repr(c) for c in bad)}")
    if text.startswith("@"):
        raise ValueError(f"{what} {text!r} may not begin with '@' (reserved by Zenoh)")
    return text


class RunKeys:
    """The key expressions of one run: ``RunKeys("exp1").ps_update == "a3c2/exp1/ps/update"``."""

    def __init__(self, run: str):
        self.run = validate_name(run, "run name")
        self.prefix = f"{ROOT}/{self.run}"
        # Parameter server queryables
        self.ps_update = self._key("ps", "update")
        self.ps_params = self._key("ps", "params")
        self.ps_status = self._key("ps", "status")
        # Statistics, membership (liveliness tokens), distributed execution, control: the keys
        # that hold a name are the methods below; these are their wildcards and the fixed ones.
        self.stats_all = self._key("stats", "**")
        self.alive_ps = self._key("alive", "ps")
        self.alive_workers = self._key("alive", "worker", "*")
        self.alive_relays = self._key("alive", "relay", "*")
        self.alive_world = self._key("alive", "world")
        self.alive_agents = self._key("alive", "agent", "*")
        self.deploy_act_all = self._key("deploy", "act", "*")
        self.deploy_msg_all = self._key("deploy", "msg", "*")
        self.ctl_stop = self._key("ctl", "stop")

    def _key(self, *chunks: str) -> str:
        return "/".join((self.prefix, *chunks))

    def stats(self, worker: str | int) -> str:
        return self._key("stats", validate_name(worker, "worker id"))

    def alive_worker(self, worker: str | int) -> str:
        return self._key("alive", "worker", validate_name(worker, "worker id"))

    def relay_update(self, relay: str) -> str:
        """A relay's ``ps/update``: the workers behind it push there (``a3c2 worker --relay``)."""
        return self._key("relay", validate_name(relay, "relay id"), "update")

    def relay_params(self, relay: str) -> str:
        return self._key("relay", validate_name(relay, "relay id"), "params")

    def alive_relay(self, relay: str) -> str:
        return self._key("alive", "relay", validate_name(relay, "relay id"))

    def relay_of(self, key: str) -> str:
        """The relay id in an ``alive/relay/<id>`` key."""
        return self._last_chunk(str(key), ("alive", "relay"))

    def alive_agent(self, agent: str) -> str:
        return self._key("alive", "agent", validate_name(agent, "agent name"))

    def deploy_obs(self, agent: str) -> str:
        return self._key("deploy", "obs", validate_name(agent, "agent name"))

    def deploy_act(self, agent: str) -> str:
        return self._key("deploy", "act", validate_name(agent, "agent name"))

    def deploy_msg(self, agent: str) -> str:
        return self._key("deploy", "msg", validate_name(agent, "agent name"))

    # Reading names back out of keys seen in samples and liveliness events
    def worker_of(self, key: str) -> str:
        """The worker id in a ``stats/<worker>`` or ``alive/worker/<id>`` key."""
        return self._last_chunk(str(key), ("stats",), ("alive", "worker"))

    def agent_of(self, key: str) -> str:
        """The agent name in a ``deploy/obs|act|msg/<agent>`` or ``alive/agent/<agent>`` key."""
        return self._last_chunk(str(key), ("deploy", "obs"), ("deploy", "act"), ("deploy", "msg"), ("alive", "agent"))

    def _last_chunk(self, key: str, *parents: tuple[str, ...]) -> str:
        for parent in parents:
            head = self._key(*parent) + "/"
            if key.startswith(head) and "/" not in key[len(head) :]:
                return validate_name(key[len(head) :], "name in key")
        raise ValueError(f"key {key!r} is not under {[self._key(*p) for p in parents]}")
