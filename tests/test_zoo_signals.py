"""SIGTERM is handled like Ctrl-C: by the launcher (model, statistics, learning curve, checkpoint), by a runner task,
and not in the middle of a save (``sb3_ma3po.zoo.interrupts``)."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sb3_ma3po.common.monitor import MONITOR_FILE, read_monitor
from sb3_ma3po.mappo import MAPPO
from sb3_ma3po.zoo import interrupts
from sb3_ma3po.zoo.interrupts import Interrupted

ENV = "MaMuJoCo-Hopper-3x1"
SMALL = ["-params", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"]


def test_sigterm_raises_a_keyboard_interrupt_and_the_previous_handler_comes_back():
    before = signal.getsignal(signal.SIGTERM)
    with interrupts.handle_termination(), pytest.raises(KeyboardInterrupt) as caught:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # interrupted by the signal
    assert isinstance(caught.value, Interrupted) and caught.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_signal_inside_a_protected_block_waits_for_its_end():
    done = []
    with interrupts.handle_termination(), pytest.raises(Interrupted) as caught:
        with interrupts.protected():
            os.kill(os.getpid(), signal.SIGINT)
            for i in range(3):
                time.sleep(0.01)
                done.append(i)
        done.append("after")  # not reached: the signal is raised as the block ends
    assert done == [0, 1, 2] and caught.value.signum == signal.SIGINT
    assert interrupts.holds() == 0


def test_a_protected_block_left_by_an_error_drops_the_hold():
    with interrupts.handle_termination():
        with pytest.raises(ValueError), interrupts.protected():
            raise ValueError("boom")
        assert interrupts.holds() == 0
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)


def test_once_only_the_first_signal_interrupts():
    """Under ``once``, signals after the first are recorded and raise nothing, inside or outside protected blocks;
    without it a second signal interrupts again (the runner's wait for its tasks relies on that)."""
    with interrupts.handle_termination(once=True):
        before = len(interrupts.received())
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)
        os.kill(os.getpid(), signal.SIGINT)  # after the first: ignored
        with interrupts.protected():
            os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert interrupts.received()[before:] == [signal.SIGTERM, signal.SIGINT, signal.SIGTERM]
    with interrupts.handle_termination():  # a new block: the default again, every signal interrupts
        for signum in (signal.SIGTERM, signal.SIGINT):
            with pytest.raises(Interrupted):
                os.kill(os.getpid(), signum)
                time.sleep(30)


def test_once_a_signal_deferred_by_a_protected_block_is_the_first():
    with interrupts.handle_termination(once=True):
        with pytest.raises(Interrupted) as caught, interrupts.protected():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        assert caught.value.signum == signal.SIGINT
        os.kill(os.getpid(), signal.SIGTERM)  # the second: ignored
        time.sleep(0.05)
    assert interrupts.holds() == 0


def wait_for(condition, process: subprocess.Popen, what: str, guard: float = 300.0) -> None:
    """Poll ``condition`` while ``process`` runs (``guard`` seconds at most: a hang guard, not a timing check)."""
    deadline = time.monotonic() + guard
    while not condition():
        if process.poll() is not None:
            raise AssertionError(f"the process ended (rc {process.returncode}) before {what}")
        if time.monotonic() > deadline:
            process.kill()
            raise AssertionError(f"no {what} after {guard} s")
        time.sleep(0.2)


def episodes_in(path: Path) -> int:
    return len(read_monitor(str(path))["r"]) if path.is_file() else 0


def test_sigterm_during_zoo_training_saves_the_run_and_it_continues(tmp_path):
    """Two SIGTERMs 5 ms apart (before the fix the second one cut the final saves short, in 4 of 4 tries)."""
    run = tmp_path / "logs" / "mappo" / f"{ENV}_1"
    command = [
        sys.executable, "-m", "sb3_ma3po.zoo", "train", "--algo", "mappo", "--env", ENV, "-f", "logs", "-n", "1000000",
        "--save-freq", "100000", "--eval-freq", "-1", "--seed", "0", *SMALL,
    ]  # fmt: skip
    with open(tmp_path / "train.log", "w") as log:
        process = subprocess.Popen(command, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: episodes_in(run / MONITOR_FILE) >= 5, process, "5 team episodes")
            process.send_signal(signal.SIGTERM)
            time.sleep(0.005)
            process.send_signal(signal.SIGTERM)  # a scheduler's second SIGTERM, during the saves: they still finish
            returncode = process.wait(timeout=300)
        finally:
            if process.poll() is None:
                process.kill()
    output = (tmp_path / "train.log").read_text()
    assert returncode == 143, output[-3000:]  # saved, and says it did not finish
    model = MAPPO.load(run / f"{ENV}.zip")
    steps = model.num_timesteps
    assert 0 < steps < 1_000_000
    with open(run / ENV / "vecnormalize.pkl", "rb") as file:
        stats = pickle.load(file)
    assert stats.obs_rms.count >= 3 * steps  # 3 agent rows per joint step (and the first reset's)
    assert (run / "learning_curve.png").stat().st_size > 1000
    monitor = read_monitor(str(run / MONITOR_FILE))
    assert len(monitor["r"]) >= 5 and monitor["l"].sum() <= steps
    # The checkpoint of the step it stopped at (--save-freq 100000 was never reached), with its statistics.
    assert MAPPO.load(run / f"rl_model_{steps}_steps.zip").num_timesteps == steps
    with open(run / f"rl_model_vecnormalize_{steps}_steps.pkl", "rb") as file:
        assert pickle.load(file).obs_rms.count == pytest.approx(stats.obs_rms.count)

    # The saved run continues (rl_zoo3's -i) from its weights and statistics.
    result = subprocess.run(
        [sys.executable, "-m", "sb3_ma3po.zoo", "train", "--algo", "mappo", "--env", ENV, "-f", "logs2", "-i",
         str(run / f"{ENV}.zip"), "-n", "128", "--eval-freq", "-1", *SMALL],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    with open(tmp_path / "logs2" / "mappo" / f"{ENV}_1" / ENV / "vecnormalize.pkl", "rb") as file:
        continued = pickle.load(file)
    assert continued.obs_rms.count == pytest.approx(stats.obs_rms.count + 128 * 3 + 6)  # 64 steps x 6 rows + reset


def test_sigterm_to_a_runner_task_checkpoints_it(tmp_path):
    """What a scheduler or ``ray stop`` does to a Ray worker: SIGTERM to the process that runs ``train_run``."""
    code = (
        "import sys; from sb3_ma3po.experiments.runner import RunSpec, train_run; "
        "train_run(RunSpec('ppo', 'PredatorPrey-3a', 0, n_timesteps=10**7, checkpoint_freq=10**9, "
        "overrides={'n_envs': 2, 'n_steps': 50, 'batch_size': 150, 'n_epochs': 1}), sys.argv[1])"
    )
    folder = tmp_path / "ppo__PredatorPrey-3a__seed0"
    with open(tmp_path / "task.log", "w") as log:
        process = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=log, stderr=subprocess.STDOUT)
        try:
            csv = folder / "episodes.csv"
            wait_for(lambda: csv.is_file() and len(csv.read_text().splitlines()) > 10, process, "10 episodes")
            process.send_signal(signal.SIGTERM)
            process.wait(timeout=300)
        finally:
            if process.poll() is None:
                process.kill()
    output = (tmp_path / "task.log").read_text()
    assert process.returncode != 0 and "interrupted by SIGTERM" in output, output[-3000:]  # it stopped on SIGTERM
    state = json.loads((folder / "checkpoint.json").read_text())
    rows = (folder / "episodes.csv").read_text().splitlines()[1:]
    assert state["n_episodes"] == len(rows) >= 10 and state["joint_steps"] >= int(rows[-1].split(",")[0])
    assert not (folder / "done.json").exists()
