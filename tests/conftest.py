"""What the whole suite shares: its three tiers and the fixtures that start processes.

Tiers, chosen with ``-m`` (README, "Test"):
- ``unit``: in-process and quick: numbers against hand-computed values, gradients against finite
  differences, codecs, configs. ``pytest -m unit`` is the fast loop.
- ``integration``: in-process but several parts at once: the CLI through CliRunner, training
  threads, Zenoh sessions of this process, short runs.
- ``system``: what a user sees: real ``a3c2`` processes on loopback, network namespaces, learning.
Every test file is in ``TIERS``; a new one must be added there (collection fails until it is).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.cli_process import Processes
from tests.netns_hosts import NamespaceError, Network, why_unavailable

TIERS = {
    "unit": """
        test_baselines_team_arrays test_benchmarks_import test_channel test_checkpoint
        test_comm_gradient test_continuous_spread test_dependencies test_deploy_agent_node
        test_deploy_inbox test_doc_links test_entropy_weight test_env_contract test_env_mpe test_env_traffic
        test_fast_paths test_hidden_reward_gathering test_optimizer
        test_fig12 test_kumaraswamy_head test_layering test_lint test_mpe2_contract
        test_own_env_pettingzoo test_reference_anchor test_relay_core test_results_figures test_results_records
        test_returns test_rollout
        test_run_dir test_sample_efficiency test_seeding test_server_coalesce test_server_core test_team
        test_wire""",
    "integration": """
        test_acting test_baselines_batched_env test_baselines_final_eval test_baselines_smoke test_bounds
        test_cli_options
        test_continuous_actions test_deploy_serial test_env_check test_env_grid test_mpe_native
        test_reproduce test_scripted_teams test_serial_trainer test_server_config test_teams test_transport
        test_worker_accumulate test_worker_connect test_worker_reports test_worker_threads""",
    "system": """
        test_cli_config_file test_cli_train test_deploy_cli test_deploy_launch test_deploy_processes
        test_distributed_checkpoint test_distributed_coalesce test_distributed_faults test_distributed_network
        test_distributed_relay test_distributed_requests test_distributed_train test_env_pursuit
        test_hostile_server test_learning test_lr_schedule test_mpe_tag_duel test_netns_deploy test_netns_relay
        test_netns_training test_own_env test_plot test_presets test_readme test_render
        test_spread_collisions_by_step""",
}
# One thread for torch and BLAS in every test process, set before any of them imports torch or
# numpy (the xdist workers inherit it, and so do the processes tests start): three workers already
# fill two cores, so their own threads only spin against each other. A finite-difference test
# took 10.3 s of CPU with the default threads and 4.1 s with one, and ran in half the wall time.
for _threads in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")
TIER_OF = {name: tier for tier, names in TIERS.items() for name in names.split()}
TIER_RANK = {"system": 0, "integration": 1, "unit": 2}
# The files that take longest (over 30 s alone on 2 cores, a profile of 2026-12-24), started first
# so that the processes end together rather than one waiting on a long file collected last.
LONGEST_FIRST = ("test_netns_deploy", "test_netns_training", "test_netns_relay", "test_deploy_processes",
                 "test_mpe_native", "test_distributed_network")


def pytest_configure(config):
    for tier in TIERS:
        config.addinivalue_line("markers", f"{tier}: the {tier} tier (tests/conftest.py)")


def pytest_collection_modifyitems(config, items):
    unplaced = sorted({Path(item.fspath).stem for item in items} - set(TIER_OF))
    if unplaced:
        raise pytest.UsageError(f"test files without a tier (add them to TIERS in tests/conftest.py): {unplaced}")
    for item in items:
        stem = Path(item.fspath).stem
        item.add_marker(TIER_OF[stem])
        # pytest-xdist's work units (--dist loadgroup): each file is one, so its module fixtures
        # are built once and its tests run in order. Two system files may run side by side; the
        # netns lossy-link test, which failed beside another test while its UDP link came up
        # late, now starts its world only once the relay has seen that link carry traffic.
        item.add_marker(pytest.mark.xdist_group(stem))
    # The longest files, then the system tier, then the rest (a stable sort keeps each file's order).
    items.sort(key=start_order)


def start_order(item) -> tuple[int, int]:
    stem = Path(item.fspath).stem
    longest = LONGEST_FIRST.index(stem) if stem in LONGEST_FIRST else len(LONGEST_FIRST)
    return longest, TIER_RANK[TIER_OF[stem]]


@pytest.fixture
def processes(tmp_path):
    """The processes one test starts; killed (exactly those) and their output shown at its end."""
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.kill_all()
        procs.show_logs()


@pytest.fixture
def network(tmp_path):
    """Hosts in network namespaces joined by a bridge (tests/netns_hosts.py); skipped, with the
    reason, where namespaces cannot be made (no root, no ``ip``)."""
    reason = why_unavailable()
    if reason:
        pytest.skip(reason)
    net = Network(tmp_path)
    try:
        net.open()
    except (NamespaceError, OSError, subprocess.TimeoutExpired) as error:
        net.close()
        pytest.skip(f"cannot make network namespaces here: {error}")
    try:
        yield net
    finally:
        net.close()


ROOT = Path(__file__).resolve().parent.parent
TRAINED_CACHE = ROOT / ".test-cache"  # kept between sessions; .gitignore'd
SOURCE_PACKAGES = ("a3c2", "envs", "parameter_server", "worker")
TRAINED_OVERRIDES = {"train.workers": 1, "train.envs_per_worker": 64, "train.max_steps": 400_000, "train.seed": 7,
                     "train.log_interval": 5.0}


def source_digest(cfg_json: str) -> str:
    """A key of the config and of every source file that training runs, so the cached checkpoint
    is trained again whenever either changes."""
    digest = hashlib.sha256(cfg_json.encode())
    for package in SOURCE_PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@pytest.fixture(scope="session")
def trained_run():
    """``trained_run(preset, overrides)``: the run directory of that config trained to its
    ``train.max_steps`` (in-process), trained once and cached on disk under .test-cache/, keyed on
    the config and the code: the first session after a change pays for it, the next reuse it."""
    from a3c2.config import config_from_preset
    from a3c2.run.directory import prepare_run_dir
    from a3c2.runners.local_training import run_in_process

    def trained(preset: str, overrides: dict) -> Path:
        cfg = config_from_preset(preset, overrides).check()
        run_dir = TRAINED_CACHE / f"{preset}-{source_digest(cfg.to_json())}"
        TRAINED_CACHE.mkdir(exist_ok=True)
        # pytest-xdist's workers each hold this session fixture: one trains, the others wait for it
        with open(run_dir.with_name(run_dir.name + ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not (run_dir / "checkpoint" / "meta.json").is_file():
                building = run_dir.with_name(run_dir.name + ".part")  # a killed session leaves no half a cache
                shutil.rmtree(building, ignore_errors=True)
                prepare_run_dir(building, cfg)
                run_in_process(cfg, building, progress=False)
                shutil.rmtree(run_dir, ignore_errors=True)
                building.rename(run_dir)
        return run_dir

    return trained


@pytest.fixture(scope="session")
def trained_hidden_reward(trained_run):
    """A hidden-reward team that has learned to talk (400k env steps, seed 7): the deployment
    tests compare it deployed against evaluated, which needs a policy worth more than a random one."""
    return trained_run("hidden-reward", TRAINED_OVERRIDES)
