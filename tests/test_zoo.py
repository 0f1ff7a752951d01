"""The rl_zoo3 launcher: train, enjoy (evaluate, record), YAML checks, every YAML entry, Optuna with a journal."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml
from rl_zoo3.utils import SimpleLinearSchedule

from sb3_ma3po import THESIS_ENV_IDS, MultiAgentVecEnv, find_ma_vec_env
from sb3_ma3po.common.monitor import MONITOR_FILE, read_monitor
from sb3_ma3po.zoo import ALGORITHMS, TeamExperimentManager, hyperparams_folder, register
from sb3_ma3po.zoo.__main__ import train, train_argv
from sb3_ma3po.zoo.enjoy import enjoy

SMALL = ["-params", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:2"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """One real ``python -m sb3_ma3po.zoo train`` run: 512 joint steps, checkpoints and evaluations every 256."""
    folder = tmp_path_factory.mktemp("zoo")
    command = [
        sys.executable, "-m", "sb3_ma3po.zoo", "train", "--algo", "ma3po", "--env", "PredatorPrey-3a",
        "-f", str(folder / "logs"), "-n", "512", "--eval-freq", "256", "--save-freq", "256",
        "--eval-episodes", "4", "--seed", "3", "--progress", *SMALL,
    ]  # fmt: skip
    result = subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Learning curve:" in result.stdout and "Tensorboard:" in result.stdout
    return folder / "logs"


def test_train_writes_model_monitor_curve_tensorboard_and_joint_step_checkpoints(trained):
    run = trained / "ma3po" / "PredatorPrey-3a_1"
    for name in ("PredatorPrey-3a.zip", "best_model.zip", "learning_curve.png", MONITOR_FILE, "evaluations.npz"):
        assert (run / name).is_file(), name
    assert sorted(p.name for p in run.glob("rl_model_*_steps.zip")) == ["rl_model_256_steps.zip", "rl_model_512_steps.zip"]
    np.testing.assert_array_equal(np.load(run / "evaluations.npz")["timesteps"], [256, 512])  # joint env steps
    episodes = read_monitor(str(run / MONITOR_FILE))
    assert len(episodes["r"]) == 512 // 25 and set(episodes["l"]) == {25.0}  # team episodes, once each
    assert any((trained / "tensorboard" / "PredatorPrey-3a").iterdir())
    with open(run / "PredatorPrey-3a" / "config.yml") as file:
        assert dict(yaml.load(file, Loader=yaml.UnsafeLoader))["intrinsic_coef"] == 0.01  # from zoo_hyperparams/ma3po.yml


def test_enjoy_evaluates_the_team_and_records_a_video(trained):
    result = enjoy(
        ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained), "--load-best", "--n-eval-episodes", "6"]
    )
    assert len(result["returns"]) == 6 and set(result["lengths"]) == {25}
    result = enjoy(
        ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained), "--load-checkpoint", "256",
         "--n-eval-episodes", "2", "--record", "--video-length", "30"]
    )  # fmt: skip
    assert result["video"].endswith(".mp4") and os.path.getsize(result["video"]) > 1000


def test_default_arguments():
    argv = train_argv([])
    assert argv[argv.index("--algo") + 1] == "ma3po" and argv[argv.index("--env") + 1] == "PredatorPrey-3a"
    assert argv[argv.index("-conf") + 1] == str(hyperparams_folder() / "ma3po.yml")
    assert argv[argv.index("-tb") + 1] == "logs/tensorboard"
    assert "-conf" not in train_argv(["--algo", "mappo", "-conf", "x.yml"])[4:]


def test_unknown_yaml_key_fails_clearly(tmp_path):
    conf = tmp_path / "bad.yml"
    conf.write_text("PredatorPrey-3a:\n  policy: MlpPolicy\n  n_timesteps: 100\n  learning_rte: 0.001\n")
    with pytest.raises(
        ValueError, match=r"bad\.yml, entry 'PredatorPrey-3a': unknown hyperparameter\(s\) \['learning_rte'\] for ma3po"
    ):
        train(["--algo", "ma3po", "--env", "PredatorPrey-3a", "-conf", str(conf), "-f", str(tmp_path / "logs")])


def test_unknown_env_id_fails_clearly(tmp_path):
    with pytest.raises(ValueError, match=r"Unknown env id 'Nope-v0'.*PredatorPrey-3a.*MaMuJoCo-<scenario>-<agent_conf>"):
        train(["--algo", "ma3po", "--env", "Nope-v0", "-f", str(tmp_path / "logs")])


def test_intrinsic_lr_schedule():
    hyperparams = TeamExperimentManager._preprocess_schedules({"intrinsic_lr": "lin_1e-3", "learning_rate": 3e-4})
    assert isinstance(hyperparams["intrinsic_lr"], SimpleLinearSchedule) and hyperparams["intrinsic_lr"](0.5) == 5e-4


def yaml_entries():
    for algo in ALGORITHMS:
        with open(hyperparams_folder() / f"{algo}.yml") as file:
            for env_id in yaml.safe_load(file):
                yield algo, env_id


def test_yamls_cover_the_thesis_envs():
    for algo in ALGORITHMS:
        with open(hyperparams_folder() / f"{algo}.yml") as file:
            assert set(yaml.safe_load(file)) == set(THESIS_ENV_IDS), algo


@pytest.mark.parametrize("algo, env_id", list(yaml_entries()))
def test_every_yaml_entry_instantiates_its_model(algo, env_id, tmp_path):
    register()
    args = argparse.Namespace(env_kwargs=None)
    manager = TeamExperimentManager(
        args, algo, env_id, str(tmp_path), n_eval_episodes=1, eval_freq=-1, config=str(hyperparams_folder() / f"{algo}.yml")
    )
    model, saved = manager.setup_experiment()
    assert isinstance(model, ALGORITHMS[algo]) and isinstance(find_ma_vec_env(model.env), MultiAgentVecEnv)
    assert find_ma_vec_env(model.env).n_envs == saved["n_envs"]
    assert manager.n_timesteps == saved["n_timesteps"]
    model.env.close()


def test_two_trial_optimization_with_a_journal_storage(tmp_path):
    storage = tmp_path / "study.log"
    train(
        ["--algo", "mappo", "--env", "PredatorPrey-3a", "-f", str(tmp_path / "logs"), "-n", "256", "--optimize",
         "--n-trials", "2", "--storage", str(storage), "--study-name", "test-study", "--eval-episodes", "2",
         "--n-startup-trials", "1", "--no-optim-plots", "--seed", "0", "-params", "n_envs:2"]
    )  # fmt: skip
    study = optuna.load_study(
        study_name="test-study",
        storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage))),
    )
    assert len(study.trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    assert all(t.params["batch_size_pow"] for t in study.trials)


@pytest.mark.parametrize("algo", ["maddpg", "facmaddpg", "covdn", "comix"])
def test_baselines_train_from_the_launcher(algo, tmp_path):
    logs = tmp_path / "logs"
    train(
        ["--algo", algo, "--env", "PredatorPrey-3a", "-f", str(logs), "-n", "300", "--eval-freq", "-1", "--seed", "0",
         "-params", "learning_starts:100", "batch_size:32", "buffer_size:1000", "train_freq:10"]
    )  # fmt: skip
    run = logs / algo / "PredatorPrey-3a_1"
    assert (run / "PredatorPrey-3a.zip").is_file() and len(read_monitor(str(run / MONITOR_FILE))["r"]) == 300 // 25
    result = enjoy(["--algo", algo, "--env", "PredatorPrey-3a", "-f", str(logs), "--n-eval-episodes", "2"])
    assert len(result["returns"]) == 2
