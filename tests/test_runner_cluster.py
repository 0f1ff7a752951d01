"""The runner's ``--address`` path on a real two-node Ray cluster (both nodes on this machine, 127.0.0.1 only).

Slow (45 s): ``python -m pytest -m slow tests/test_runner_cluster.py``. The cluster is stopped at teardown by
ending the processes this test started (found by their temp dirs and GCS port, and their children) rather than
``ray stop --force``, which would also end any other Ray instance on the machine.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RAY = str(Path(sys.executable).parent / "ray")
ENV = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def node_ports() -> list[str]:
    """Every port a node opens, fixed to free ones (two nodes on one machine must not share the defaults)."""
    ports = []
    for flag in ("--node-manager-port", "--object-manager-port", "--dashboard-agent-listen-port",
                 "--dashboard-agent-grpc-port", "--runtime-env-agent-port", "--metrics-export-port"):  # fmt: skip
        ports += [flag, str(free_port())]
    return ports


def processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line) of every live (not zombie) process."""
    found = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{name}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state, parent = Path(f"/proc/{name}/stat").read_text().rsplit(")", 1)[1].split()[:2]
        except (OSError, ValueError):
            continue
        if state != "Z":
            found[int(name)] = (int(parent), cmdline)
    return found


def cluster_processes(marks: list[str]) -> set[int]:
    """The processes whose command line holds one of ``marks``, and their descendants."""
    table = processes()
    ours = {pid for pid, (_, cmdline) in table.items() if any(mark in cmdline for mark in marks)}
    grown = True
    while grown:
        children = {pid for pid, (parent, _) in table.items() if parent in ours} - ours
        ours |= children
        grown = bool(children)
    return ours - {os.getpid()}


def stop(marks: list[str]) -> None:
    for signum in (signal.SIGTERM, signal.SIGKILL):
        for pid in cluster_processes(marks):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signum)
        for _ in range(25):  # up to 5 s for them to exit (gcs_server may not, then SIGKILL)
            if not cluster_processes(marks):
                return
            time.sleep(0.2)


@pytest.fixture
def ray_cluster():
    """A head and a worker node, 1 CPU each, separate temp dirs; yields (address, the two node ids)."""
    root = Path(tempfile.mkdtemp(prefix="sb3-ma3po-ray-"))
    port = free_port()
    address = f"127.0.0.1:{port}"
    marks = [str(root), f":{port} "]  # the temp dirs, or the GCS address (Ray's client server names only that)
    try:
        subprocess.run(
            [RAY, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", "1",
             "--temp-dir", str(root / "head"), "--include-dashboard", "false", "--dashboard-port", str(free_port()),
             "--ray-client-server-port", str(free_port()), "--disable-usage-stats", *node_ports()],
            check=True, capture_output=True, env=ENV, timeout=300,
        )  # fmt: skip
        subprocess.run(
            [RAY, "start", "--address", address, "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
             "--temp-dir", str(root / "worker"), "--disable-usage-stats", *node_ports()],
            check=True, capture_output=True, env=ENV, timeout=300,
        )  # fmt: skip
        listing = subprocess.run(
            [sys.executable, "-c",
             f"import ray; ray.init(address={address!r}, log_to_driver=False); "
             "print(' '.join(n['NodeID'] for n in ray.nodes() if n['Alive']))"],
            check=True, capture_output=True, text=True, env=ENV, timeout=300,
        )  # fmt: skip
        node_ids = set(listing.stdout.split())
        assert len(node_ids) == 2, listing.stdout + listing.stderr
        yield address, node_ids
    finally:
        stop(marks)
        assert not cluster_processes(marks)
        subprocess.run(["rm", "-rf", str(root)], check=False)


@pytest.mark.slow
@pytest.mark.timeout(900)  # a hang guard: 45 s on 2 cores
def test_a_grid_runs_on_both_nodes_of_a_ray_cluster_and_a_rerun_skips_it(ray_cluster, tmp_path):
    address, node_ids = ray_cluster
    results = tmp_path / "results"
    command = [
        sys.executable, str(ROOT / "scripts" / "run_experiments.py"), "--algos", "mappo", "ppo", "--envs",
        "PredatorPrey-3a", "--seeds", "0", "1", "--n-timesteps", "300", "--checkpoint-freq", "100", "--results",
        str(results), "--address", address, "-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:1",
    ]  # fmt: skip
    first = subprocess.run(command, capture_output=True, text=True, env=ENV, timeout=900)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    runs = sorted(results.iterdir())
    assert len(runs) == 4
    hosts = []
    for run in runs:
        done = json.loads((run / "done.json").read_text())
        assert done["joint_steps"] == 300 and done["n_episodes"] == 300 // 25
        hosts.append(done["host"])
    assert {host["ray_node_id"] for host in hosts} == node_ids  # both nodes trained runs
    assert len({host["pid"] for host in hosts}) >= 2

    stamps = {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}
    second = subprocess.run(command, capture_output=True, text=True, env=ENV, timeout=900)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert "4 runs: 4 already finished, 0 to run" in second.stdout
    assert stamps == {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}
