"""Distributed execution between hosts (network namespaces, ``tests/netns_hosts.py``), by the
docs/DISTRIBUTED.md's recipe: ``a3c2 deploy world`` on one host, one ``a3c2 deploy agent`` per agent on others.

* A partition of one agent's host mid-run, shorter than Zenoh's lease (10 s) and longer than it:
  its actions are counted as missed, its messages as really lost at its teammate, the episodes go
  on, and it is counted back in once the link returns.
* A real lossy link: the agents' best-effort messages cross ``tests/udp_drop_relay.py`` (a UDP
  relay that drops each datagram with probability p) over a Zenoh ``udp/`` link, the rest of
  their session a TCP link beside it. The receivers' measured real loss is the relay's drop rate,
  the team's return under 30 % real loss is its return under 30 % injected loss, and nothing
  blocks or is left running.

The team is hidden-reward with two agents, trained here for 500k steps (~15 s on 2 cores). Its
messages matter only somewhat at that point next to the spread of returns (greedy ~13 with every
message, ~5 with none, std ~12), so the lossy-link test compares returns episode by episode (the
same seed gives the same episodes) and prints how far the no-loss and all-lost teams are on those
episodes, for scale.
"""

import json
import math
import signal
import time

import numpy as np
import pytest

from a3c2.config import channel_overrides
from a3c2.run.directory import load_run
from deploy.serial import run_serial
from tests.cli_process import START_TIMEOUT_S, Proc, wait_for
from tests.distributed_fixtures import unique_run
from tests.netns_deploy_watch import read as read_observations
from tests.netns_hosts import Host, Network

WORLD_PORT = 7448  # the docs' port; every host has its own
AGENTS = ("agent_0", "agent_1")
RUN_TIMEOUT_S = 120
UNTIL_STOPPED = 1_000_000  # episodes
CLEAN_EPISODES = 5
STEP_DEADLINE_S = 0.2  # the world's default --step-deadline: a missing action costs that much
LEASE_S = 10.0  # Zenoh's default link lease: a peer silent that long is dropped
BRIEF_CUT_S = 3.0  # well within the lease
LONG_CUT_S = 12.0  # past it
EXIT_TIMEOUT_S = 30


@pytest.fixture(scope="module")
def run_dir(trained_run):
    """Two agents that have learned to talk (tests/conftest.py: trained once, cached on disk)."""
    return trained_run("hidden-reward", {
        "env.kwargs": {"num_agents": 2}, "model.comm_channels": 8, "model.size_x": 2, "train.workers": 1,
        "train.envs_per_worker": 64, "train.lr": 2e-3, "train.max_steps": 500_000, "train.seed": 7,
        "train.log_interval": 5.0})


def start_world(network: Network, host: Host, run_dir, run: str, episodes: int, *flags: str) -> Proc:
    return network.start_a3c2(host, "world", "deploy", "world", str(run_dir), "--run", run, "--listen",
                              f"tcp/0.0.0.0:{WORLD_PORT}", "--episodes", str(episodes), "--json", *flags)


def start_agent(network: Network, host: Host, run_dir, run: str, agent: str, *flags: str) -> Proc:
    return network.start_a3c2(host, agent, "deploy", "agent", "--id", agent, str(run_dir), "--run", run, *flags)


class DeployWatch:
    """The world's observations as ``tests.netns_deploy_watch`` prints them."""

    def __init__(self, proc: Proc):
        self.proc = proc

    def observations(self) -> list[dict]:
        return read_observations(self.proc.stdout())

    def wait_for_episode(self, episode: int, timeout: float) -> None:
        wait_for(lambda: any(o["episode"] >= episode for o in self.observations()), timeout,
                 f"the world to reach episode {episode}")

    def episode_at(self, moment: float) -> int:
        """The world's episode at ``moment`` (the newest it had told anyone of)."""
        return max(o["episode"] for o in self.observations() if o["t"] <= moment)

    def first_in_time_action(self, agent: int, since: float) -> float | None:
        """When the world first said (after ``since``) that ``agent``'s action came in time."""
        return next((o["t"] for o in self.observations() if o["t"] > since and o["acted"][agent]), None)


def watch(network: Network, host: Host, run: str, endpoint: str) -> DeployWatch:
    proc = network.start_module(host, "deploy-watch", "tests.netns_deploy_watch", "--run", run, "--connect", endpoint)
    wait_for(lambda: '"watching"' in proc.stdout() or not proc.alive(), 60, "the watcher to subscribe")
    return DeployWatch(proc)


def result_of(world: Proc, agents: list[Proc]) -> dict:
    """The world's --json line, once every node has exited 0."""
    assert world.wait(RUN_TIMEOUT_S) == 0, world.stderr()[-2000:]
    assert [a.wait(EXIT_TIMEOUT_S) for a in agents] == [0] * len(agents), [a.stderr()[-500:] for a in agents]
    return json.loads(world.stdout().strip().splitlines()[-1])


# --------------------------------------------------------------------------- partition


def deploy_with_a_cut(network: Network, run_dir, cut_s: float):
    """World on one host, agent_0 and agent_1 on two others; agent_1's cable is out for ``cut_s``
    from episode 2 on. Once agent_1 acts in time again and CLEAN_EPISODES more have begun, the
    world is stopped (SIGTERM: it ends after the step under way and prints what it finished).
    Returns the world's result, the watcher, and when the link went down and up and agent_1 was
    back."""
    world_host, *agent_hosts = network.add("world", "a0", "a1")
    run, endpoint = unique_run("netns-deploy-cut"), world_host.endpoint("tcp", WORLD_PORT)
    # Until stopped: with agent_1 gone the world steps with agent_0 alone, hundreds of steps a
    # second, so any fixed count could end before agent_1 is back.
    world = start_world(network, world_host, run_dir, run, UNTIL_STOPPED, "--start-timeout", str(START_TIMEOUT_S))
    agents = [start_agent(network, h, run_dir, run, a, "--connect", endpoint) for h, a in zip(agent_hosts, AGENTS)]
    watcher = watch(network, world_host, run, endpoint)
    watcher.wait_for_episode(2, START_TIMEOUT_S)
    down_at = time.monotonic()
    network.link_down(agent_hosts[1])
    wait_for(lambda: time.monotonic() >= down_at + cut_s, cut_s + 5, "the end of the cut", period=0.05)
    up_at = time.monotonic()
    network.link_up(agent_hosts[1])
    back_at = wait_for(lambda: still_running(agents[1]) and watcher.first_in_time_action(1, up_at), RUN_TIMEOUT_S,
                       "agent_1 to act in time again")
    back_in = watcher.episode_at(back_at)
    watcher.wait_for_episode(back_in + CLEAN_EPISODES + 1, RUN_TIMEOUT_S)
    world.signal(signal.SIGTERM)
    result = result_of(world, agents)
    return result, watcher, down_at, up_at, back_at


def still_running(proc: Proc) -> bool:
    assert proc.alive(), f"{proc.name} exited: {proc.stderr()[-500:]}"
    return True


def episodes_between(watcher: DeployWatch, start: float, end: float) -> set[int]:
    return {o["episode"] for o in watcher.observations() if start <= o["t"] <= end}


def report_cut(name: str, result: dict, down_at: float, up_at: float, back_at: float) -> None:
    a, c = result["actions"], result["channel"]
    print(f"\n{name}: link down {up_at - down_at:.1f} s; agent_1 acting in time again {back_at - up_at:.2f} s after "
          f"the link came back; {len(result['per_episode'])} episodes; missed {a['missed_deadline']} "
          f"({a['missed_by_agent']}), defaulted without a node "
          f"{a['defaulted_no_node']}, messages lost (real) {c['messages_lost_real']} of {c['messages_attempted']}; "
          f"nodes lost {result['nodes']['lost']}")


def assert_counted_back_in(result: dict, watcher: DeployWatch, back_at: float) -> None:
    """Every episode that began after agent_1 acted in time again had all its actions in time."""
    after = result["per_episode"][watcher.episode_at(back_at) + 1:]
    assert len(after) >= CLEAN_EPISODES and result["episodes"] == len(result["per_episode"])
    assert all(e["missed"] == 0 and e["defaulted"] == 0 for e in after), after
    assert sorted(result["nodes"]["reported"]) == list(AGENTS)  # both nodes lived to the end


@pytest.mark.timeout(150)
def test_an_agent_cut_off_briefly_misses_its_actions_and_is_counted_back_in(network, run_dir):
    """Shorter than Zenoh's lease: the sessions survive (TCP retransmits), nobody leaves."""
    result, watcher, down_at, up_at, back_at = deploy_with_a_cut(network, run_dir, BRIEF_CUT_S)
    report_cut("brief cut", result, down_at, up_at, back_at)
    a, c = result["actions"], result["channel"]
    cut_episodes = episodes_between(watcher, down_at, up_at)
    assert (a["missed_by_agent"]["agent_1"] >= BRIEF_CUT_S / STEP_DEADLINE_S - 1
            and a["missed_by_agent"].get("agent_0", 0) <= 2)
    assert sum(result["per_episode"][e]["missed"] for e in cut_episodes) > 0
    assert a["defaulted_no_node"] == 0 and result["nodes"]["lost"] == []
    assert c["messages_lost_real"] >= 0.5 * a["missed_deadline"]  # its teammate lost its messages meanwhile
    assert_counted_back_in(result, watcher, back_at)


@pytest.mark.timeout(180)
def test_an_agent_cut_off_past_the_lease_is_lost_then_counted_back_in(network, run_dir):
    """Longer than Zenoh's lease: the world gives agent_1 up (its token goes), plays its default
    action meanwhile, and counts it in again when it reconnects; the agent waits for the world
    (``--world-grace``) instead of leaving when the world's token goes on its side.

    Measured, not fixed (Zenoh 1.10.2): when agent_0's own session to agent_1 expires, agent_0
    often stops receiving the world's observations (the world sends them on time: the watcher
    on the world's host gets every one) until the link returns or for up to ~9 s, then gets them
    in one burst; its actions miss the deadline meanwhile. Bounded here by one lease of steps."""
    result, watcher, down_at, up_at, back_at = deploy_with_a_cut(network, run_dir, LONG_CUT_S)
    report_cut("cut past the lease", result, down_at, up_at, back_at)
    a, c = result["actions"], result["channel"]
    lost, joined = result["nodes"]["lost"], result["nodes"]["joined"]
    assert [x["agent"] for x in lost] == ["agent_1"]
    assert [x["agent"] for x in joined].count("agent_1") == 2 and joined[-1]["agent"] == "agent_1"
    assert a["missed_by_agent"]["agent_1"] > 0 and a["defaulted_no_node"] > 0
    assert a["missed_by_agent"].get("agent_0", 0) <= LEASE_S / STEP_DEADLINE_S
    assert c["messages_lost_real"] > 0
    assert back_at - up_at < 30
    assert_counted_back_in(result, watcher, back_at)


# --------------------------------------------------------------------------- a lossy link

P_DROP = 0.3
LOSSY_EPISODES = 120
WORLD_SEED = 12345  # the world's and serial mode's: episode i starts the same in both
RELAY_PORT, AGENT1_TCP, AGENT1_UDP = 7451, 7449, 7450
SIGMAS = 3.5
TIMING_LOSS = 0.01  # what the receivers lose without any drop (late under load), as on loopback


def agent_configs(tmp_path) -> tuple[str, str]:
    """Zenoh files for the two agents. Both allow two links per session (TCP for reliable
    traffic, UDP for best effort); gossip is off so that the only link between them is the pair
    agent_0 opens, its UDP one through the relay."""
    common = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
              "transport": {"unicast": {"max_links": 2}}}
    files = []
    for name, extra in (("agent0.json5", {"listen": {"endpoints": []}}),
                        ("agent1.json5", {"listen": {"endpoints": [f"tcp/0.0.0.0:{AGENT1_TCP}?rel=1",
                                                                   f"udp/0.0.0.0:{AGENT1_UDP}?rel=0"]}})):
        (tmp_path / name).write_text(json.dumps({**common, **extra}))
        files.append(str(tmp_path / name))
    return tuple(files)


def binomial_tolerance(p: float, n: int) -> float:
    """SIGMAS standard deviations of the fraction of n messages lost when each is dropped with p."""
    return SIGMAS * math.sqrt(p * (1 - p) / n)


def injected(run_dir, p_loss: float) -> np.ndarray:
    """The returns of the same episodes with ``p_loss`` injected and no network (serial mode: the
    nodes' cores and payloads in one process, what ``a3c2 deploy --serial --p-loss`` runs)."""
    cfg, params, _ = load_run(run_dir)
    result = run_serial(channel_overrides(cfg, p_loss, None, None), params, LOSSY_EPISODES, seed=WORLD_SEED)
    return np.array(result["returns"])


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the per-episode differences a - b."""
    d = a - b
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(len(d)))


@pytest.mark.timeout(180)
def test_a_real_lossy_link_loses_what_the_relay_drops_and_matches_injected_loss(network, run_dir, tmp_path):
    world_host, host0, host1, relay_host = network.add("world", "a0", "a1", "relay")
    run, endpoint = unique_run("netns-lossy"), world_host.endpoint("tcp", WORLD_PORT)
    relay = network.start_module(relay_host, "relay", "tests.udp_drop_relay", "--listen", f"0.0.0.0:{RELAY_PORT}",
                                 "--target", f"{host1.ip}:{AGENT1_UDP}", "--p-drop", str(P_DROP), "--seed", "13")
    wait_for(lambda: "relaying" in relay.stdout() or not relay.alive(), 60, "the relay to listen")
    config0, config1 = agent_configs(tmp_path)
    agent1 = start_agent(network, host1, run_dir, run, "agent_1", "--connect", endpoint, "--zenoh-config", config1)
    # agent_0 opens both links to agent_1, so agent_1 must listen first: a UDP open that meets
    # nobody just waits (the relay, not agent_0, gets the port-unreachable), and in a 15 s run
    # the link never came up; everything then went over TCP and nothing was lost.
    wait_for(lambda: still_running(agent1) and host1.listening("udp", AGENT1_UDP)
             and host1.listening("tcp", AGENT1_TCP),
             START_TIMEOUT_S, "agent_1 to listen")
    agent0 = start_agent(network, host0, run_dir, run, "agent_0", "--connect", endpoint, "--zenoh-config", config0,
                         "--connect", host1.endpoint("tcp", AGENT1_TCP) + "?rel=1",
                         "--connect", relay_host.endpoint("udp", RELAY_PORT) + "?rel=0")
    # The world starts last, once the UDP link carries traffic both ways: the agents wait for it
    # (--start-timeout), and the first episodes' messages no longer go over TCP while the UDP
    # open is still under way, which beside another test's load it was (2 failures in 3 runs).
    wait_for(lambda: "link_up" in relay.stdout() or not relay.alive(), START_TIMEOUT_S, "the UDP link to come up")
    world = start_world(network, world_host, run_dir, run, LOSSY_EPISODES, "--start-timeout", str(START_TIMEOUT_S),
                        "--seed", str(WORLD_SEED))
    result = result_of(world, [agent0, agent1])
    relay.signal(signal.SIGTERM)
    assert relay.wait(EXIT_TIMEOUT_S) == 0
    relayed = json.loads(relay.stdout().strip().splitlines()[-1])

    c, a = result["channel"], result["actions"]
    n, lost = c["messages_attempted"], c["messages_lost_real"]
    tolerance = binomial_tolerance(P_DROP, n)
    datagrams = relayed["out"]["received"] + relayed["back"]["received"]
    relay_rate = (relayed["out"]["dropped"] + relayed["back"]["dropped"]) / datagrams
    real = np.array(result["returns"])
    gap, se = paired(real, injected(run_dir, P_DROP))
    vs_none, _ = paired(real, injected(run_dir, 0.0))
    vs_all, _ = paired(real, injected(run_dir, 1.0))
    print(f"\nlossy link: the relay dropped {relay_rate:.3f} of {datagrams} datagrams (p = {P_DROP}); the receivers "
          f"lost {lost} of {n} messages = {lost / n:.3f} (binomial tolerance {tolerance:.3f}, +{TIMING_LOSS} timing); "
          f"return with real loss {real.mean():.2f} +- {real.std():.2f} over {len(real)} episodes, minus injected loss "
          f"on the same episodes {gap:+.2f} (tolerance {SIGMAS * se:.2f}); minus no loss {vs_none:+.2f}, minus all "
          f"lost {vs_all:+.2f}; actions missed {a['missed_deadline']} of {a['received'] + a['missed_deadline']}")

    # The messages went through the relay (both ways), and the receivers lost what it dropped. A UDP
    # link that Zenoh opens again (its lease can lapse on a starved machine) is one more flow through
    # the same relay, counted in the same totals: with two flows, 0.300 dropped and 0.299 lost.
    assert relayed["flows"] >= 1 and min(relayed["out"]["forwarded"], relayed["back"]["forwarded"]) > 0.25 * n
    assert c["messages_lost_injected"] == 0
    assert P_DROP - tolerance <= lost / n <= P_DROP + tolerance + TIMING_LOSS
    # The team plays as it does with the same loss injected: lost on the wire means what it means
    # in training. Paired by episode (the initial states cancel), the tolerance is SIGMAS standard
    # errors of the per-episode differences: a false alarm about once in 2000 runs.
    assert abs(gap) <= SIGMAS * se
    # Nothing blocked: every node exited 0 (result_of), both reported, the world rarely waited in vain.
    assert result["episodes"] == LOSSY_EPISODES and sorted(result["nodes"]["reported"]) == list(AGENTS)
    assert result["nodes"]["lost"] == [] and a["missed_deadline"] <= 0.01 * a["received"]
