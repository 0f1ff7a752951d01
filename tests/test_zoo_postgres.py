"""The README's PostgreSQL tuning path against a real server: two launchers add trials to one study at once.

The fixture runs Debian's PostgreSQL (``apt-get install postgresql``; ``.ci/run`` installs it) from a temp dir:
``initdb`` as the ``postgres`` user, a server on 127.0.0.1 only, on a free port, with a password (the README's
``postgresql://user:password@host/db`` form), stopped at teardown whatever the test did.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import optuna
import pytest

from sb3_ma3po.zoo.samplers import sample_mappo_params

PASSWORD = "zoo-test-password"


def postgres_bin() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def postgres_url():
    bin_dir = postgres_bin()
    if bin_dir is None:
        message = "PostgreSQL is not installed (apt-get install -y postgresql; .ci/run does it)"
        if os.environ.get("SB3_MA3PO_REQUIRE_POSTGRESQL"):
            pytest.fail(message)
        pytest.skip(message)
    as_postgres = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []  # initdb refuses to run as root
    root = Path(tempfile.mkdtemp(prefix="sb3-ma3po-pg-"))  # not pytest's tmp_path: the postgres user must reach it
    data, password_file = root / "data", root / "password"
    password_file.write_text(PASSWORD)
    if as_postgres:
        shutil.chown(root, "postgres")
        shutil.chown(password_file, "postgres")
    started = False
    try:
        subprocess.run(
            [*as_postgres, str(bin_dir / "initdb"), "-D", str(data), "-U", "postgres", "--auth=scram-sha-256",
             f"--pwfile={password_file}", "-E", "UTF8"],
            check=True, capture_output=True, timeout=300,
        )  # fmt: skip
        for _ in range(5):  # another process may take the free port before the server binds it
            port = free_port()
            options = f"-c listen_addresses=127.0.0.1 -p {port} -k {root}"  # no shared /var/run socket either
            start = subprocess.run(
                [*as_postgres, str(bin_dir / "pg_ctl"), "-D", str(data), "-o", options, "-l", str(root / "server.log"),
                 "-w", "-t", "120", "start"],
                capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            if start.returncode == 0:
                started = True
                break
        assert started, (root / "server.log").read_text()[-3000:]
        subprocess.run(
            [*as_postgres, str(bin_dir / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "optuna"],
            check=True, capture_output=True, timeout=300, env={**os.environ, "PGPASSWORD": PASSWORD},
        )  # fmt: skip
        yield f"postgresql://postgres:{PASSWORD}@127.0.0.1:{port}/optuna"
    finally:
        if started:
            subprocess.run(
                [*as_postgres, str(bin_dir / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop"],
                capture_output=True, timeout=300,
            )  # fmt: skip
        shutil.rmtree(root, ignore_errors=True)


def first_trial_params(seed: int) -> dict:
    """What ``--sampler random --seed <seed>`` samples first for MAPPO (the sampler depends on nothing else)."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    trial = study.ask()
    sample_mappo_params(trial, 1, 2, {})
    return trial.params


def test_two_launchers_add_trials_to_one_postgresql_study_at_once(postgres_url, tmp_path):
    seeds = (10, 11)  # their first trials have n_steps 32 (short) and differ
    processes = []
    for seed in seeds:
        folder = tmp_path / f"launcher{seed}"
        folder.mkdir()
        command = [
            sys.executable, "-m", "sb3_ma3po.zoo", "train", "--algo", "mappo", "--env", "PredatorPrey-3a", "-n", "256",
            "--optimize", "--n-trials", "1", "--storage", postgres_url, "--study-name", "mappo-pp", "--sampler",
            "random", "--seed", str(seed), "--eval-episodes", "2", "--no-optim-plots", "-params", "n_envs:2",
        ]  # fmt: skip
        log = open(folder / "out.log", "w")  # noqa: SIM115
        processes.append((subprocess.Popen(command, cwd=folder, stdout=log, stderr=subprocess.STDOUT), log, folder))
    for process, log, folder in processes:
        try:
            returncode = process.wait(timeout=600)
        finally:
            if process.poll() is None:
                process.kill()
            log.close()
        assert returncode == 0, (folder / "out.log").read_text()[-3000:]

    study = optuna.load_study(study_name="mappo-pp", storage=postgres_url)
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.COMPLETE] * 2
    # One trial from each launcher: each sampled its seed's first parameters.
    expected = [first_trial_params(seed) for seed in seeds]
    assert expected[0] != expected[1]
    trials = [t.params for t in study.trials]
    assert all(trial in expected for trial in trials) and trials[0] != trials[1]
