"""The experiment runner's checkpoints: a kill at any point of a checkpoint leaves a run that resumes exactly, and
SIGTERM (what ``kill``, schedulers and container runtimes send) stops a grid with a checkpoint of every run."""

from __future__ import annotations

import copy
import csv
import itertools
import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ma3po.experiments import runner
from sb3_ma3po.mappo import MAPPO

ROOT = Path(__file__).resolve().parents[1]
# 2 copies x 50 steps = 100 joint steps per rollout; predator-prey episodes last 25 steps, so every checkpoint
# (at a rollout start) falls on an episode boundary and the episode rows of a finished run are known exactly.
OVERRIDES = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1, "normalize": True}
BUDGET, FREQ = 2000, 500


def rows(path: Path) -> list[dict]:
    with open(path) as file:
        return list(csv.DictReader(file))


def expected_episode_steps(budget: int) -> list[int]:
    """Every 25 steps of each copy (50 joint steps) both copies end an episode."""
    return [steps for steps in range(50, budget + 1, 50) for _ in range(2)]


class Killed(BaseException):
    """Stands for SIGKILL: nothing catches it, no handler runs."""


def arm(monkeypatch, point: str, at_checkpoint: int) -> None:
    """Make the ``at_checkpoint``-th checkpoint die at ``point``."""
    count = {"n": 0}
    real_save, real_stats_save, real_write_json = MAPPO.save, VecNormalize.save, runner._write_json

    def due() -> bool:
        return count["n"] == at_checkpoint

    def model_save(self, path, *args, **kwargs):
        count["n"] += 1
        if due() and point == "mid-model":
            real_save(self, path, *args, **kwargs)
            data = Path(path).read_bytes()
            Path(path).write_bytes(data[: len(data) // 2])  # what a kill in the middle of the write leaves
            raise Killed
        return real_save(self, path, *args, **kwargs)

    def stats_save(self, path):
        if due() and point == "before-stats":
            raise Killed
        real_stats_save(self, path)
        if due() and point == "mid-stats":
            data = Path(path).read_bytes()
            Path(path).write_bytes(data[: len(data) // 2])  # "pickle data was truncated"
            raise Killed

    def write_json(path, data):
        if due() and point == "before-commit" and Path(path).name == "checkpoint.json":
            raise Killed
        real_write_json(path, data)
        if due() and point == "after-commit" and Path(path).name == "checkpoint.json":
            raise Killed  # before the old checkpoint folder is removed

    monkeypatch.setattr(MAPPO, "save", model_save)
    monkeypatch.setattr(VecNormalize, "save", stats_save)
    monkeypatch.setattr(runner, "_write_json", write_json)


@pytest.mark.parametrize(
    "point, resumed_from",
    [("mid-model", FREQ), ("before-stats", FREQ), ("mid-stats", FREQ), ("before-commit", FREQ), ("after-commit", 2 * FREQ)],
)
def test_a_kill_at_any_point_of_a_checkpoint_resumes_exactly(point, resumed_from, tmp_path, monkeypatch):
    spec = runner.RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=BUDGET, checkpoint_freq=FREQ, overrides=OVERRIDES)
    folder = tmp_path / spec.name
    with monkeypatch.context() as patch:
        arm(patch, point, at_checkpoint=2)  # the checkpoint at 1000 joint steps
        with pytest.raises(Killed):
            runner.train_run(spec, str(tmp_path))
    assert not (folder / "done.json").exists()
    # What the resume must start from: the checkpoint checkpoint.json names (the policy and its optimizer, the
    # normalisation's statistics).
    files = folder / json.loads((folder / "checkpoint.json").read_text())["files"]
    expected = MAPPO.load(files / "checkpoint.zip", device="cpu")
    with open(files / "vecnormalize.pkl", "rb") as file:
        expected_rms = pickle.load(file).obs_rms
    started = {}

    def learn(self, *args, **kwargs):  # records the model the resumed run trains
        started["policy"] = {k: v.clone() for k, v in self.policy.state_dict().items()}
        started["optimizer"] = copy.deepcopy(self.policy.optimizer.state_dict())
        rms = self.get_vec_normalize_env().obs_rms
        started["obs_rms"] = (rms.mean.copy(), rms.count)
        return real_learn(self, *args, **kwargs)

    real_learn = MAPPO.learn
    monkeypatch.setattr(MAPPO, "learn", learn)
    outcome = runner.train_run(spec, str(tmp_path))
    assert outcome["status"] == "resumed" and outcome["resumed_from"] == resumed_from
    for key, value in expected.policy.state_dict().items():
        assert th.equal(started["policy"][key], value), key
    expected_state = expected.policy.optimizer.state_dict()["state"]
    assert expected_state and started["optimizer"]["state"].keys() == expected_state.keys()
    for index, state in expected_state.items():
        assert all(th.equal(started["optimizer"]["state"][index][k], v) for k, v in state.items())
    np.testing.assert_array_equal(started["obs_rms"][0], expected_rms.mean)
    assert started["obs_rms"][1] == expected_rms.count > resumed_from  # carried on, not started afresh
    done = json.loads((folder / "done.json").read_text())
    assert done["joint_steps"] == BUDGET and done["resumed_from"] == resumed_from
    episodes = rows(folder / "episodes.csv")
    assert [int(e["joint_steps"]) for e in episodes] == expected_episode_steps(BUDGET)  # none lost, none twice
    assert done["n_episodes"] == len(episodes) and {e["length"] for e in episodes} == {"25"}
    iterations = [int(r["joint_steps"]) for r in rows(folder / "iterations.csv")]
    assert iterations == sorted(set(iterations)) and iterations[-1] == BUDGET
    # One checkpoint left, the one checkpoint.json names, complete.
    state = json.loads((folder / "checkpoint.json").read_text())
    assert [p.name for p in folder.glob(f"{runner.CHECKPOINT_PREFIX}*")] == [state["files"]]
    assert state["joint_steps"] == BUDGET and not list(folder.glob(".*.tmp"))
    with open(folder / state["files"] / "vecnormalize.pkl", "rb") as file:
        stats = pickle.load(file)
    # the statistics count every observation row of the whole run (3 agents' rows per joint step, plus the 2 x 3
    # rows of each of the two resets, at the start and at the resume), not only the resumed part's
    assert isinstance(stats, VecNormalize) and stats.obs_rms.count == pytest.approx(3 * BUDGET + 2 * 6 + 1e-4)
    assert MAPPO.load(folder / state["files"] / "checkpoint.zip").num_timesteps == BUDGET


def test_resume_reads_a_run_of_the_previous_layout(tmp_path):
    """Runs checkpointed before the set was atomic kept checkpoint.zip / vecnormalize.pkl in the run folder."""
    spec = runner.RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=200, checkpoint_freq=FREQ, overrides=OVERRIDES)
    runner.train_run(spec, str(tmp_path))
    folder = tmp_path / spec.name
    state = json.loads((folder / "checkpoint.json").read_text())
    for name in ("checkpoint.zip", "vecnormalize.pkl"):
        os.replace(folder / state["files"] / name, folder / name)
    (folder / state["files"]).rmdir()
    del state["files"]
    (folder / "checkpoint.json").write_text(json.dumps(state))
    (folder / "done.json").unlink()
    spec.n_timesteps = 400
    assert runner.train_run(spec, str(tmp_path))["resumed_from"] == 200
    assert [int(e["joint_steps"]) for e in rows(folder / "episodes.csv")] == expected_episode_steps(400)
    assert not (folder / "checkpoint.zip").exists()  # superseded by the new layout


def test_keep_checkpoints_keeps_every_checkpoint_across_a_resume(tmp_path):
    """keep_checkpoints: every checkpoint stays under SB3's CheckpointCallback names (model and statistics), the
    later ones of a resumed run too; without it only the latest checkpoint folder is left."""
    spec = runner.RunSpec(
        "mappo", "PredatorPrey-3a", 0, n_timesteps=1000, checkpoint_freq=FREQ, keep_checkpoints=True, overrides=OVERRIDES
    )
    runner.train_run(spec, str(tmp_path))
    folder = tmp_path / spec.name
    (folder / "done.json").unlink()
    spec.n_timesteps = BUDGET
    assert runner.train_run(spec, str(tmp_path))["resumed_from"] == 1000
    kept = folder / runner.KEPT_CHECKPOINTS
    steps = [500, 1000, 1500, 2000]
    assert sorted(p.name for p in kept.iterdir()) == sorted(
        [f"rl_model_{n}_steps.zip" for n in steps] + [f"rl_model_vecnormalize_{n}_steps.pkl" for n in steps]
    )
    weights = []
    for n in steps:
        model = MAPPO.load(kept / f"rl_model_{n}_steps.zip", device="cpu")
        assert model.num_timesteps == n
        weights.append(th.cat([p.detach().flatten() for p in model.policy.parameters()]))
        with open(kept / f"rl_model_vecnormalize_{n}_steps.pkl", "rb") as file:
            assert pickle.load(file).obs_rms.count == pytest.approx(3 * n + 6 * (1 + (n > 1000)) + 1e-4)
    assert all(not th.equal(a, b) for a, b in itertools.pairwise(weights))  # each one the model of its own step
    state = json.loads((folder / "checkpoint.json").read_text())
    latest = folder / state["files"] / "checkpoint.zip"
    assert latest.read_bytes() == (kept / f"rl_model_{BUDGET}_steps.zip").read_bytes()
    assert [p.name for p in folder.glob(f"{runner.CHECKPOINT_PREFIX}*")] == [state["files"]]  # the run's own: one
    other = runner.RunSpec("mappo", "PredatorPrey-3a", 1, n_timesteps=1000, checkpoint_freq=FREQ, overrides=OVERRIDES)
    runner.train_run(other, str(tmp_path))
    assert not (tmp_path / other.name / runner.KEPT_CHECKPOINTS).exists()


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


def grid_command(results: Path, n_timesteps: int) -> list[str]:
    return [
        sys.executable, str(ROOT / "scripts" / "run_experiments.py"), "--algos", "mappo", "--envs", "PredatorPrey-3a",
        "--seeds", "0", "--n-timesteps", str(n_timesteps), "--checkpoint-freq", str(10**9), "--results", str(results),
        "--num-cpus", "1", "-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:1",
    ]  # fmt: skip


def signal_a_running_grid(tmp_path: Path, send: Any) -> tuple[Path, Path, int, str]:
    """Start a one-run grid (a budget it does not reach), wait for 20 episodes, call ``send(driver process)`` and wait
    for the driver to end: the results folder, the run folder, the driver's exit code and its output."""
    results = tmp_path / "results"
    folder = results / "mappo__PredatorPrey-3a__seed0"
    log = open(tmp_path / "driver.log", "w")  # noqa: SIM115
    process = subprocess.Popen(grid_command(results, 10**7), stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
    try:
        wait_for(lambda: (folder / "episodes.csv").is_file() and len(rows(folder / "episodes.csv")) >= 20, process,
                 "20 episodes in episodes.csv")  # fmt: skip
        send(process)
        returncode = process.wait(timeout=300)
    finally:
        if process.poll() is None:
            process.kill()
        log.close()
    return results, folder, returncode, (tmp_path / "driver.log").read_text()


def test_sigterm_stops_the_grid_with_a_checkpoint_that_resumes_exactly(tmp_path):
    results, folder, returncode, output = signal_a_running_grid(tmp_path, lambda driver: driver.send_signal(signal.SIGTERM))
    assert returncode == 128 + signal.SIGTERM, output[-3000:]
    assert not (folder / "done.json").exists()
    # The checkpoint freq is 10^9: this checkpoint is the one SIGTERM made, and it agrees with the CSV to the row.
    state = json.loads((folder / "checkpoint.json").read_text())
    before = rows(folder / "episodes.csv")
    assert state["joint_steps"] > 0 and state["n_episodes"] == len(before) >= 20, output[-3000:]
    assert int(before[-1]["joint_steps"]) <= state["joint_steps"]

    steps = state["joint_steps"]
    result = subprocess.run(grid_command(results, steps + 500), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    done = json.loads((folder / "done.json").read_text())
    assert done["resumed_from"] == steps and done["joint_steps"] == steps + 500
    after = rows(folder / "episodes.csv")
    assert after[: len(before)] == before
    # The resumed run starts new episodes: 250 steps of each of the 2 copies = 10 episodes each.
    assert len(after) == len(before) + 20 and all(int(e["joint_steps"]) > steps for e in after[len(before) :])


def test_sigterm_to_a_task_alone_is_an_interrupted_run_not_a_failure(tmp_path):
    """A scheduler that signals the task's process (not the driver's): the run checkpointed, but the driver printed
    "FAILED ... TaskCancelledError" and never said that a rerun resumes it."""

    def signal_the_task(driver: subprocess.Popen) -> None:
        # the driver's own task: a ray::train_run process among the driver's descendants (another grid's Ray workers
        # on the machine have the same name)
        table = subprocess.run(["ps", "-eo", "pid=,ppid=,args="], capture_output=True, text=True).stdout.splitlines()
        processes = [line.split(None, 2) for line in table if len(line.split(None, 2)) == 3]
        descendants, grew = {driver.pid}, True
        while grew:
            before = len(descendants)
            descendants |= {int(pid) for pid, ppid, _ in processes if int(ppid) in descendants}
            grew = len(descendants) > before
        workers = [int(pid) for pid, _, args in processes if int(pid) in descendants and "ray::train_run" in args]
        assert len(workers) == 1, workers
        os.kill(workers[0], signal.SIGTERM)

    _, folder, returncode, output = signal_a_running_grid(tmp_path, signal_the_task)
    assert returncode == 1 and "FAILED" not in output, output[-3000:]
    assert "mappo__PredatorPrey-3a__seed0: interrupted" in output and "rerun the same command to resume" in output
    state = json.loads((folder / "checkpoint.json").read_text())
    assert state["joint_steps"] > 0 and state["n_episodes"] == len(rows(folder / "episodes.csv")) >= 20


HOLD_LOCK = (
    "import sys, time\n"
    "from pathlib import Path\n"
    "from sb3_ma3po.experiments.runner import run_lock\n"
    "with run_lock(Path(sys.argv[1])):\n"
    "    print('held', flush=True)\n"
    "    time.sleep(float(sys.argv[2]))\n"
    "print('released', flush=True)\n"
)


def test_a_run_folder_is_trained_by_one_process_at_a_time(tmp_path):
    """A kill -9 of the runner left its Ray task training into the folder for seconds, beside a rerun's task: the
    second waits for the folder's lock, which the kernel releases however its holder ends (here, SIGKILL too)."""
    from sb3_ma3po.experiments.runner import run_lock

    def holder(seconds: float) -> subprocess.Popen:
        process = subprocess.Popen(
            [sys.executable, "-c", HOLD_LOCK, str(tmp_path), str(seconds)], stdout=subprocess.PIPE, text=True
        )
        assert process.stdout.readline().strip() == "held"
        return process

    first = holder(1.0)
    in_use = r"is in use by another process \(it holds \.run\.lock\) after waiting 0\.2 s"
    with pytest.raises(RuntimeError, match=in_use), run_lock(tmp_path, timeout=0.2):
        pass
    with run_lock(tmp_path, timeout=120):  # a hang guard: the holder lets go after 1 s
        assert first.stdout.readline().strip() == "released"  # it had to: this block runs only after
    first.wait(timeout=60)
    killed = holder(600.0)
    killed.kill()
    killed.wait(timeout=60)
    with run_lock(tmp_path, timeout=120):
        pass


def run_200_joint_steps(algo: str, overrides: dict, tmp_path: Path) -> tuple[runner.RunSpec, Path, Path]:
    """A 200-joint-step predator-prey run of ``algo``: it ends with the runner's joint-step counts (done.json, 8 team
    episode rows, a checkpoint at 200). Returns the spec, the run folder and the checkpoint's model zip."""
    spec = runner.RunSpec(algo, "PredatorPrey-3a", 0, n_timesteps=200, checkpoint_freq=100, overrides=overrides)
    runner.train_run(spec, str(tmp_path))
    folder = tmp_path / spec.name
    done = json.loads((folder / "done.json").read_text())
    assert done["joint_steps"] == 200 and done["n_episodes"] == 8
    assert [int(e["joint_steps"]) for e in rows(folder / "episodes.csv")] == expected_episode_steps(200)
    state = json.loads((folder / "checkpoint.json").read_text())
    assert state["joint_steps"] == 200
    return spec, folder, folder / state["files"] / "checkpoint.zip"


def test_ippo_runs_count_joint_steps_not_agent_rows(tmp_path):
    """SB3's PPO on the agents' rows counts n_agents rows per joint step; the runner's budget, episode rows and
    checkpoint count joint steps (3 predators: 600 rows are 200 joint steps, 8 team episodes of 25 steps)."""
    from stable_baselines3 import PPO

    _, _, checkpoint = run_200_joint_steps("ppo", {"n_envs": 2, "n_steps": 50, "batch_size": 150, "n_epochs": 1}, tmp_path)
    assert PPO.load(checkpoint).num_timesteps == 3 * 200


def test_off_policy_runs_count_joint_steps_checkpoint_and_resume(tmp_path):
    """The runner with an off-policy algorithm (MADDPG): a budget of joint steps (not agent rows), episode rows, a
    checkpoint at the budget, and a resume from it (the replay buffer is not checkpointed, so it refills)."""
    from sb3_ma3po import MADDPG

    overrides = {"n_envs": 2, "learning_starts": 50, "batch_size": 16, "buffer_size": 1000, "train_freq": 2}
    spec, folder, checkpoint = run_200_joint_steps("maddpg", overrides, tmp_path)
    assert MADDPG.load(checkpoint).num_timesteps == 200
    (folder / "done.json").unlink()
    spec.n_timesteps = 300
    assert runner.train_run(spec, str(tmp_path))["resumed_from"] == 200
    assert [int(e["joint_steps"]) for e in rows(folder / "episodes.csv")] == expected_episode_steps(300)
    state = json.loads((folder / "checkpoint.json").read_text())
    assert MADDPG.load(folder / state["files"] / "checkpoint.zip").num_timesteps == 300
    assert not list((folder / state["files"]).glob("*replay*"))


def test_a_longer_budget_retires_the_old_done_json_and_a_rerun_keeps_the_runs_budget(tmp_path, monkeypatch):
    """A finished run trained on to a longer budget and killed kept its old ``done.json``: the plots and comparisons
    took it as finished (with the old model's evaluation next to later returns). And a rerun without
    ``--n-timesteps`` trained an interrupted run to the YAML's 2M steps while ``--status`` said its own budget."""
    from sb3_ma3po.experiments.plots import load_results

    short = runner.RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=200, checkpoint_freq=100, overrides=OVERRIDES)
    runner.train_run(short, str(tmp_path))
    folder = tmp_path / short.name
    longer = runner.RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=500, checkpoint_freq=100, overrides=OVERRIDES)
    with monkeypatch.context() as patch:
        arm(patch, "before-commit", at_checkpoint=2)  # killed at its checkpoint at 400 joint steps
        with pytest.raises(Killed):
            runner.train_run(longer, str(tmp_path))
    assert not (folder / "done.json").exists() and json.loads((folder / "done_200.json").read_text())["joint_steps"] == 200
    assert not runner.is_finished(folder, longer) and runner.run_status(longer, str(tmp_path))["status"] == "in progress"
    ((run,),) = load_results(tmp_path).values()
    assert not run["done"] and run["budget"] == 500
    # a done.json of a smaller budget that an older runner left in place is not "finished" either
    (folder / "done.json").write_text((folder / "done_200.json").read_text())
    ((run,),) = load_results(tmp_path).values()
    assert not run["done"]
    (folder / "done.json").unlink()
    # rerun without a budget: the run's own 500, not the YAML's 2M
    outcome = runner.train_run(
        runner.RunSpec("mappo", "PredatorPrey-3a", 0, checkpoint_freq=100, overrides=OVERRIDES), str(tmp_path)
    )
    assert outcome["status"] == "resumed" and outcome["joint_steps"] == 500
    ((run,),) = load_results(tmp_path).values()
    assert run["done"]


def test_a_run_whose_yaml_changed_is_not_resumed_and_a_refused_override_leaves_no_config(tmp_path, monkeypatch):
    """An edited YAML between a kill and the resume half-applied (the model kept its gamma, the env was rebuilt with
    the new view_radius), and --status still called the run "in progress"; a -params value the constructor refuses
    left a config.json that refused the fix."""
    conf = tmp_path / "conf"
    conf.mkdir()
    yaml_text = (ROOT / "zoo_hyperparams" / "mappo.yml").read_text()
    (conf / "mappo.yml").write_text(yaml_text)
    spec = runner.RunSpec(
        "mappo", "PredatorPrey-3a", 0, n_timesteps=300, checkpoint_freq=100, overrides=OVERRIDES, conf=str(conf)
    )
    with monkeypatch.context() as patch:
        arm(patch, "before-commit", at_checkpoint=2)
        with pytest.raises(Killed):
            runner.train_run(spec, str(tmp_path / "results"))
    assert runner.run_status(spec, tmp_path / "results")["status"] == "in progress"
    (conf / "mappo.yml").write_text(yaml_text.replace("view_radius: 1.5", "view_radius: 0.5", 1))
    listed = sorted(p.name for p in (tmp_path / "results" / spec.name).iterdir())
    assert runner.run_status(spec, tmp_path / "results")["status"] == "YAML changed"  # --status says what a rerun does
    assert "1 runs: 1 YAML changed" in runner.status_table([spec], tmp_path / "results")
    assert sorted(p.name for p in (tmp_path / "results" / spec.name).iterdir()) == listed  # --status writes nothing
    with pytest.raises(runner.OtherRunError, match=r"other hyperparameters than its YAML entry gives now: env_kwargs: "):
        runner.train_run(spec, str(tmp_path / "results"))
    (conf / "mappo.yml").write_text(yaml_text)
    assert runner.run_status(spec, tmp_path / "results")["status"] == "in progress"
    assert runner.train_run(spec, str(tmp_path / "results"))["status"] == "resumed"

    bad = runner.RunSpec("mappo", "PredatorPrey-3a", 1, n_timesteps=100, overrides={**OVERRIDES, "gamma": 2})
    with pytest.raises(ValueError, match="gamma must be a finite number in"):
        runner.train_run(bad, str(tmp_path / "results"))
    assert not (tmp_path / "results" / bad.name / "config.json").exists()
    fixed = runner.RunSpec("mappo", "PredatorPrey-3a", 1, n_timesteps=100, overrides={**OVERRIDES, "gamma": 0.9})
    assert runner.train_run(fixed, str(tmp_path / "results"))["status"] == "trained"


def test_an_interrupt_during_a_rollout_writes_no_iteration_row_of_its_own(tmp_path, monkeypatch):
    """At an interrupt in mid-rollout the logger still holds the phase the last row logged: the row the interrupt
    wrote repeated it (the same approx_kl at two steps), and kl_spikes.py counted one phase twice."""
    spec = runner.RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=2000, checkpoint_freq=500, overrides=OVERRIDES)
    real_episodes = runner._Recorder.episodes

    def episodes(self, model, infos):
        real_episodes(self, model, infos)
        if self.joint_steps(model) == 1050:  # the row at 1000 was written when this rollout started
            raise KeyboardInterrupt

    monkeypatch.setattr(runner._Recorder, "episodes", episodes)
    with pytest.raises(KeyboardInterrupt):
        runner.train_run(spec, str(tmp_path))
    folder = tmp_path / spec.name
    logged = rows(folder / "iterations.csv")
    assert [int(row["joint_steps"]) for row in logged] == [1000]
    monkeypatch.setattr(runner._Recorder, "episodes", real_episodes)
    outcome = runner.train_run(spec, str(tmp_path))  # from the interrupt's checkpoint at 1050, whole rollouts
    assert outcome["status"] == "resumed" and outcome["resumed_from"] == 1050
    logged = rows(folder / "iterations.csv")
    kls = [row["approx_kl"] for row in logged]
    assert [int(row["joint_steps"]) for row in logged] == [1000, outcome["joint_steps"]] and len(set(kls)) == len(kls)
