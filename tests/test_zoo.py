"""The rl_zoo3 launcher: train, enjoy (evaluate, record), YAML checks, every YAML entry, Optuna with a journal."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
import torch as th
import yaml
from rl_zoo3.utils import SimpleLinearSchedule
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from sb3_ma3po import MA3PO, THESIS_ENV_IDS, MultiAgentVecEnv, evaluate_policy, find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.common.monitor import MONITOR_FILE, read_monitor
from sb3_ma3po.envs import registry
from sb3_ma3po.zoo import (
    ALGORITHMS,
    ZOO_KEYS,
    MultiAgentExperimentManager,
    ZooSetupError,
    accepted_arguments,
    hyperparams_folder,
    register,
)
from sb3_ma3po.zoo import enjoy as enjoy_module
from sb3_ma3po.zoo.__main__ import main, train, train_argv
from sb3_ma3po.zoo.enjoy import enjoy

# batch_size above one copy's rollout (as the shipped PredatorPrey-3a settings): enjoy's one copy must still load it
SMALL = ["-params", "n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:2"]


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
        saved = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
    with open(hyperparams_folder() / "ma3po.yml") as file:
        shipped = yaml.safe_load(file)["PredatorPrey-3a"]
    assert saved["learning_rate"] == shipped["learning_rate"] == 0.001  # from the YAML (the constructor's is 3e-4)
    assert saved["intrinsic_coef"] == shipped["intrinsic_coef"]


def test_rl_zoo3s_plot_script_reads_the_team_monitor(trained):
    """The README says rl_zoo3's plots read ``team.monitor.csv``: ``plot_train`` (its seaborn is in the zoo extra)."""
    command = [sys.executable, "-m", "rl_zoo3.plots.plot_train", "-a", "ma3po", "-e", "PredatorPrey-3a", "-f",
               str(trained), "-w", "4"]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr[-3000:]


def test_enjoy_evaluates_the_team_and_records_a_video(trained, monkeypatch):
    evaluated = []

    def spy(model, env, **kwargs):  # what enjoy evaluates
        evaluated.append((model, env))
        return evaluate_policy(model, env, **kwargs)

    monkeypatch.setattr(enjoy_module, "evaluate_policy", spy)
    result = enjoy(
        ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained), "--load-best", "--n-eval-episodes", "6"]
    )
    assert len(result["returns"]) == 6 and set(result["lengths"]) == {25}
    # the best model, on an env seeded with enjoy's default seed 0
    ((model, env),) = evaluated
    best = MA3PO.load(trained / "ma3po" / "PredatorPrey-3a_1" / "best_model.zip")
    assert isinstance(model, MA3PO) and model.policy.state_dict().keys() == best.policy.state_dict().keys()
    assert all(th.equal(value, best.policy.state_dict()[key]) for key, value in model.policy.state_dict().items())
    reference = make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0, view_radius=1.5)
    np.testing.assert_array_equal(env.reset(seed=0), reference.reset())
    result = enjoy(
        ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained), "--load-checkpoint", "256",
         "--n-eval-episodes", "2", "--record", "--video-length", "30"]
    )  # fmt: skip
    assert result["video"].endswith(".mp4") and os.path.getsize(result["video"]) > 1000
    # a checkpoint or run that is not there: the flag, and what the run folder has (not an rl_zoo3 traceback)
    common = ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained)]
    with pytest.raises(
        SystemExit, match=r"argument --load-checkpoint: no rl_model_1500_steps\.zip in .*; its checkpoints: 256, 512"
    ):
        enjoy([*common, "--load-checkpoint", "1500"])
    with pytest.raises(SystemExit, match=r"--exp-id 5: no run folder .*PredatorPrey-3a_5"):
        enjoy([*common, "--exp-id", "5"])
    # a run that failed after rl_zoo3 made its folder: the latest folder is empty; enjoy says so and which have models
    (trained / "ma3po" / "PredatorPrey-3a_2").mkdir()
    try:
        with pytest.raises(SystemExit, match=r"latest run folder .*PredatorPrey-3a_2 holds no model .*--exp-id: 1"):
            enjoy(common)
    finally:  # the fixture's folder is shared with other tests
        (trained / "ma3po" / "PredatorPrey-3a_2").rmdir()


def test_enjoy_stochastic_and_exp_id(trained, monkeypatch, capsys):
    """``--stochastic`` samples actions in both evaluation modes (episodes and ``-n`` steps); ``--exp-id N`` loads run
    ``N``, ``0`` (the default) the latest run with a model."""
    import shutil

    modes = []

    def spy_episodes(model, env, **kwargs):
        modes.append(("episodes", kwargs["deterministic"]))
        return evaluate_policy(model, env, **kwargs)

    def spy_steps(model, env, n_timesteps, deterministic):
        modes.append(("steps", deterministic))
        return run_steps(model, env, n_timesteps, deterministic)

    run_steps = enjoy_module.run_steps
    monkeypatch.setattr(enjoy_module, "evaluate_policy", spy_episodes)
    monkeypatch.setattr(enjoy_module, "run_steps", spy_steps)
    common = ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained)]
    for flags in ([], ["--stochastic"], ["-n", "50"], ["-n", "50", "--stochastic"], ["--deterministic"]):
        enjoy([*common, "--n-eval-episodes", "1", *flags] if "-n" not in flags else [*common, *flags])
    assert modes == [("episodes", True), ("episodes", False), ("steps", True), ("steps", False), ("episodes", True)]
    # stochastic evaluations are seeded by --seed: the same seed gives the same returns
    first = enjoy([*common, "--stochastic", "--n-eval-episodes", "3", "--seed", "4"])["returns"]
    assert enjoy([*common, "--stochastic", "--n-eval-episodes", "3", "--seed", "4"])["returns"] == first

    algo_folder = trained / "ma3po"
    shutil.copytree(algo_folder / "PredatorPrey-3a_1", algo_folder / "PredatorPrey-3a_2")
    try:
        capsys.readouterr()
        enjoy([*common, "--n-eval-episodes", "1"])
        assert f"Loading {algo_folder / 'PredatorPrey-3a_2' / 'PredatorPrey-3a.zip'}" in capsys.readouterr().out
        enjoy([*common, "--n-eval-episodes", "1", "--exp-id", "1"])
        assert f"Loading {algo_folder / 'PredatorPrey-3a_1' / 'PredatorPrey-3a.zip'}" in capsys.readouterr().out
    finally:  # the fixture's folder is shared with other tests
        shutil.rmtree(algo_folder / "PredatorPrey-3a_2")


def test_default_arguments():
    argv = train_argv([])
    assert argv[argv.index("--algo") + 1] == "ma3po" and argv[argv.index("--env") + 1] == "PredatorPrey-3a"
    assert argv[argv.index("-conf") + 1] == str(hyperparams_folder() / "ma3po.yml")
    assert argv[argv.index("-tb") + 1] == "logs/tensorboard"
    assert argv[argv.index("--num-threads") + 1] == "1"  # small networks: one torch thread per run on the CPU
    assert train_argv(["--num-threads", "2"]).count("--num-threads") == 1
    assert "--num-threads" not in train_argv(["--device", "cuda"])
    assert "-conf" not in train_argv(["--algo", "mappo", "-conf", "x.yml"])[4:]


def test_flags_are_read_as_rl_zoo3_reads_them(tmp_path):
    """The launcher read flags by exact name and took the first: `--alg mappo` trained MA3PO, `--conf my.yml` was
    replaced by the shipped YAML, `-n0`, `--n-timestep 0` and `-n 512 -n 0` trained the YAML's 2M steps, and
    `--env A --env B` checked A and trained B. Now they are parsed by rl_zoo3's own parser: abbreviations, glued
    values, the last of a repeated flag."""
    argv = train_argv(["--alg", "mappo"])
    assert "--algo" not in argv and argv[argv.index("-conf") + 1] == str(hyperparams_folder() / "mappo.yml")
    assert "-conf" not in train_argv(["--algo", "mappo", "--conf", "my.yml"])  # --conf is --conf-file
    # a folder, as run_experiments.py --conf takes: its <algo>.yml
    argv = train_argv(["-conf", str(hyperparams_folder() / "thesis"), "--algo", "mappo"])
    assert argv[len(argv) - argv[::-1].index("-conf")] == str(hyperparams_folder() / "thesis" / "mappo.yml")
    with pytest.raises(SystemExit, match=r"argument -conf/--conf-file: the folder .* has no mappo\.yml"):
        train_argv(["-conf", str(tmp_path), "--algo", "mappo"])
    logs = tmp_path / "logs"
    for budget in (["-n0"], ["--n-timestep", "0"], ["-n", "512", "-n", "0"], ["--n-timesteps=-3"]):
        with pytest.raises(SystemExit, match=r"argument -n/--n-timesteps: must be >= 1 .*got -?\d"):
            train(["--algo", "mappo", "-f", str(logs), *budget])
    with pytest.raises(SystemExit, match=r"argument --env: Unknown env id 'Nope-v0'.*--gym-packages MODULE"):
        train(["--algo", "mappo", "--env", "PredatorPrey-3a", "--env", "Nope-v0", "-f", str(logs)])
    with pytest.raises(SystemExit) as refused:  # what rl_zoo3 would refuse: argparse's exit, before any folder
        train_argv(["--algo", "mappo", "--no-such-flag"])
    assert refused.value.code == 2
    assert not logs.exists()


def test_a_run_refused_at_setup_is_one_line_from_the_command_line(tmp_path, capsys):
    """A constructor refusal from -params, an unknown env argument or --trial-id came out of the launcher as a
    traceback; ``train()`` (the API) still raises the error itself."""
    logs = tmp_path / "logs"
    common = ["--algo", "mappo", "--env", "PredatorPrey-3a", "-f", str(logs), "-n", "64", "--eval-freq", "-1"]
    with pytest.raises(SystemExit, match=r"^python -m sb3_ma3po\.zoo train: error: .*unexpected keyword argument 'nope'"):
        main(["train", *common, "--env-kwargs", "nope:1"])
    with pytest.raises(SystemExit, match=r"^python -m sb3_ma3po\.zoo train: error: .*batch_size"):
        main(["train", *common, "-params", "n_envs:1", "n_steps:8", "batch_size:64"])
    with pytest.raises(ZooSetupError, match="batch_size"):
        train([*common, "-params", "n_envs:1", "n_steps:8", "batch_size:64"])


def test_unknown_yaml_key_fails_clearly(tmp_path):
    conf = tmp_path / "bad.yml"
    conf.write_text("PredatorPrey-3a:\n  policy: MlpPolicy\n  n_timesteps: 100\n  learning_rte: 0.001\n")
    with pytest.raises(
        ValueError, match=r"bad\.yml, entry 'PredatorPrey-3a': unknown hyperparameter\(s\) \['learning_rte'\] for ma3po"
    ):
        train(["--algo", "ma3po", "--env", "PredatorPrey-3a", "-conf", str(conf), "-f", str(tmp_path / "logs")])


def test_unknown_env_id_fails_clearly(tmp_path):
    logs = tmp_path / "logs"
    with pytest.raises(
        SystemExit, match=r"argument --env: Unknown env id 'Nope-v0'.*PredatorPrey-3a.*MaMuJoCo-<scenario>-<agent_conf>"
    ):
        train(["--algo", "ma3po", "--env", "Nope-v0", "-f", str(logs)])
    # a MaMuJoCo partition that does not exist: Gymnasium-Robotics' partitions (rl_zoo3: 'Hyperparameters not found')
    with pytest.raises(SystemExit, match=r"argument --env: .*no partition '2x1' of Hopper\. Known partitions: .*Hopper: 3x1"):
        train(["--algo", "ma3po", "--env", "MaMuJoCo-Hopper-2x1", "-f", str(logs)])
    # one that exists, without an entry in the YAML: the file and its entries
    with pytest.raises(
        SystemExit, match=r"argument --env: .*mappo\.yml has no entry 'MaMuJoCo-Swimmer-2x1'; its entries: PredatorPrey-3a, "
    ):
        train(["--algo", "mappo", "--env", "MaMuJoCo-Swimmer-2x1", "-f", str(logs)])
    for flag in ("--n-eval-envs", "--eval-episodes"):  # was 'n_envs must be a positive integer', from the eval env
        with pytest.raises(SystemExit, match=f"argument {flag}: must be an integer >= 1, got 0"):
            train(["--algo", "mappo", flag, "0", "-f", str(logs)])
    assert not logs.exists()  # refused before rl_zoo3 made a run folder


@pytest.mark.parametrize(
    "source", [{"hyperparams": {"env_kwargs": {"agent_obsk": 0}}}, {"env_kwargs": {"agent_obsk": 0}}, {"yaml": True}]
)
def test_the_eval_env_gets_the_training_envs_kwargs(source, tmp_path):
    """env_kwargs from ``-params``, ``--env-kwargs`` or a YAML (``-conf``) reach the eval env too: rl_zoo3 left
    the eval env at the env's defaults unless ``--env-kwargs`` was passed, so the first evaluation of a run with
    ``agent_obsk: 0`` from its YAML died on the observation shape (and ``max_cycles`` differed silently)."""
    register()
    config = hyperparams_folder() / "mappo.yml"
    if source.get("yaml"):
        config = tmp_path / "own.yml"
        config.write_text("MaMuJoCo-Hopper-3x1:\n  policy: MlpPolicy\n  n_timesteps: 100\n  env_kwargs:\n    agent_obsk: 0\n")
    manager = MultiAgentExperimentManager(
        argparse.Namespace(env_kwargs=None), "mappo", "MaMuJoCo-Hopper-3x1", str(tmp_path), eval_freq=-1,
        config=str(config), hyperparams=source.get("hyperparams"), env_kwargs=source.get("env_kwargs"),
    )  # fmt: skip
    hyperparams, _ = manager.read_hyperparameters()
    manager._preprocess_hyperparams(hyperparams)
    train_env, eval_env = manager.create_envs(1), manager.create_envs(1, eval_env=True)
    assert train_env.observation_space.shape == eval_env.observation_space.shape == (7,)  # agent_obsk 1: (9,)
    train_env.close()
    eval_env.close()


def test_env_kwargs_update_the_yamls_key_by_key(tmp_path):
    """rl_zoo3 replaced the YAML's env_kwargs with --env-kwargs as a whole: `-conf harl/... --env-kwargs
    reward_delay:20` trained without observe_state (and enjoy, which merges, then built another env). The eval env
    gets the merged ones with --eval-env-kwargs on top."""
    register()
    config = tmp_path / "own.yml"
    config.write_text("MaMuJoCo-Hopper-3x1:\n  policy: MlpPolicy\n  n_timesteps: 100\n  env_kwargs:\n    agent_obsk: 0\n")
    manager = MultiAgentExperimentManager(
        argparse.Namespace(env_kwargs=None), "mappo", "MaMuJoCo-Hopper-3x1", str(tmp_path), eval_freq=-1,
        config=str(config), env_kwargs={"reward_delay": 5}, eval_env_kwargs={"reward_delay": 1},
    )  # fmt: skip
    hyperparams, saved = manager.read_hyperparameters()
    assert saved["env_kwargs"] == {"agent_obsk": 0, "reward_delay": 5}  # what config.yml records
    manager._preprocess_hyperparams(hyperparams)
    assert manager.env_kwargs == {"agent_obsk": 0, "reward_delay": 5}
    assert manager.eval_env_kwargs == {"agent_obsk": 0, "reward_delay": 1}
    train_env, eval_env = manager.create_envs(1), manager.create_envs(1, eval_env=True)
    assert train_env.observation_space.shape == eval_env.observation_space.shape == (7,)  # agent_obsk 1: (9,)
    train_env.close()
    eval_env.close()


def test_gym_packages_may_register_the_trained_env_id(tmp_path, monkeypatch):
    """``--gym-packages`` are imported before the env id is checked, so a module that calls ``register_env`` can
    supply the id trained on (as ``enjoy`` does); ``-n`` below 1 fails naming the flag (-1: the YAML's)."""
    (tmp_path / "my_team_envs.py").write_text(
        "from sb3_ma3po import register_env\n"
        "from sb3_ma3po.envs.predator_prey import PredatorPreyEnv\n"
        "register_env('MyPredatorPrey-v0', lambda **kwargs: PredatorPreyEnv(max_cycles=10, **kwargs), overwrite=True)\n"
    )
    conf = tmp_path / "my.yml"
    conf.write_text(
        "MyPredatorPrey-v0:\n  policy: MlpPolicy\n  n_timesteps: 40\n  n_envs: 2\n  n_steps: 10\n  batch_size: 20\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    logs = tmp_path / "logs"
    common = ["--algo", "mappo", "--env", "MyPredatorPrey-v0", "-conf", str(conf), "-f", str(logs), "--eval-freq", "-1"]
    with pytest.raises(SystemExit, match="argument --env: Unknown env id 'MyPredatorPrey-v0'"):
        train(common)  # without the module, the id is unknown
    train([*common, "--gym-packages", "my_team_envs"])
    assert (logs / "mappo" / "MyPredatorPrey-v0_1" / "MyPredatorPrey-v0.zip").is_file()
    for bad in ("0", "-5"):
        with pytest.raises(SystemExit, match=f"argument -n/--n-timesteps: must be >= 1 .*got {bad}"):
            train([*common, "-n", bad])
    # enjoy: no evaluation ran (--eval-freq -1), so --load-best says why; the id needs the module again
    trained_on = ["--algo", "mappo", "--env", "MyPredatorPrey-v0", "-f", str(logs), "--n-eval-episodes", "1"]
    with pytest.raises(SystemExit, match=r"argument --load-best: no best_model\.zip in .*this run had none: .*--eval-freq"):
        enjoy([*trained_on, "--load-best"])
    monkeypatch.delitem(registry._REGISTRY, "MyPredatorPrey-v0")  # a fresh process, without the module
    with pytest.raises(
        SystemExit, match=r"argument --env: Unknown env id 'MyPredatorPrey-v0'.*trained with --gym-packages my_team_envs\."
    ):
        enjoy(trained_on)


def test_an_algorithm_without_a_yaml_fails_naming_the_flag():
    with pytest.raises(SystemExit, match=r"argument --algo: 'sac' has no zoo_hyperparams/sac\.yml; .*ma3po, mappo, ppo"):
        train_argv(["--algo", "sac"])


def test_intrinsic_lr_schedule():
    hyperparams = MultiAgentExperimentManager._preprocess_schedules({"intrinsic_lr": "lin_1e-3", "learning_rate": 3e-4})
    assert isinstance(hyperparams["intrinsic_lr"], SimpleLinearSchedule) and hyperparams["intrinsic_lr"](0.5) == 5e-4


def yaml_entries():
    """Every entry of the tuned YAMLs, of the thesis' (``-conf zoo_hyperparams/thesis/<algo>.yml``) and of HARL's
    setting's (``zoo_hyperparams/harl/``)."""
    for folder in (hyperparams_folder(), hyperparams_folder() / "thesis", hyperparams_folder() / "harl"):
        for algo in ALGORITHMS:
            config = folder / f"{algo}.yml"
            if config.exists():
                with open(config) as file:
                    for env_id in yaml.safe_load(file):
                        yield pytest.param(algo, env_id, config, id=f"{config.relative_to(hyperparams_folder())}-{env_id}")


def test_yamls_cover_the_thesis_envs_and_halfcheetah():
    for algo in ALGORITHMS:
        with open(hyperparams_folder() / f"{algo}.yml") as file:
            assert set(yaml.safe_load(file)) == {*THESIS_ENV_IDS, "MaMuJoCo-HalfCheetah-6x1"}, algo


def read_yaml(path):
    with open(path) as file:
        return yaml.safe_load(file)


@pytest.mark.parametrize("folder", ["", "thesis", "harl"])
def test_mappo_and_ma3po_yamls_differ_only_by_the_intrinsic_part(folder):
    """MAPPO is MA3PO without the intrinsic part (ablation 5.1.2): its YAML holds MA3PO's values but those of
    MA3PO's own arguments (the intrinsic reward's), entry by entry, in each folder."""
    mappo, ma3po = (read_yaml(hyperparams_folder() / folder / f"{algo}.yml") for algo in ("mappo", "ma3po"))
    own = accepted_arguments("ma3po") - accepted_arguments("mappo")
    assert {"intrinsic_coef", "intrinsic_lr", "proxy_critic", "meta_gradient"} <= own
    assert set(mappo) == set(ma3po)
    for env_id, entry in ma3po.items():
        assert {"intrinsic_coef", "intrinsic_lr"} <= set(entry), env_id
        assert {k: v for k, v in entry.items() if k not in own} == mappo[env_id], env_id


@pytest.mark.parametrize("algo", ["mappo", "ma3po", "ppo"])
def test_the_harl_yamls_are_the_tuned_entries_in_harls_setting(algo):
    """``zoo_hyperparams/harl/``: the tuned entry with HARL's observations (``observe_state``) and the 2M budget
    (and SB3's gradient clipping of 0.5, written out); the rest must not drift from ``<algo>.yml``."""
    tuned, harl = read_yaml(hyperparams_folder() / f"{algo}.yml"), read_yaml(hyperparams_folder() / "harl" / f"{algo}.yml")
    assert set(harl) == {"MaMuJoCo-Hopper-3x1"}
    for env_id, entry in harl.items():
        assert entry["env_kwargs"] == {**tuned[env_id].get("env_kwargs", {}), "observe_state": True}
        assert entry["n_timesteps"] == 2e6 and entry.get("max_grad_norm", 0.5) == 0.5
        rest = {key: value for key, value in entry.items() if key not in ("env_kwargs", "n_timesteps", "max_grad_norm")}
        assert rest == {k: v for k, v in tuned[env_id].items() if k not in ("env_kwargs", "n_timesteps", "max_grad_norm")}


def model_value(model, key: str):
    """The value the model uses for the hyperparameter ``key`` (schedules at the start of training)."""
    value = getattr(model, key)
    if key == "train_freq":  # SB3 keeps a TrainFreq(frequency, unit)
        return value.frequency
    return value(1.0) if callable(value) else value


def test_the_thesis_yamls_cover_the_thesis_envs():
    for algo in ("ma3po", "mappo", "ppo"):
        with open(hyperparams_folder() / "thesis" / f"{algo}.yml") as file:
            assert set(yaml.safe_load(file)) == set(THESIS_ENV_IDS), algo


@pytest.mark.parametrize("algo, env_id, config", list(yaml_entries()))
def test_every_yaml_entry_instantiates_its_model(algo, env_id, config, tmp_path):
    register()
    args = argparse.Namespace(env_kwargs=None)
    manager = MultiAgentExperimentManager(
        args, algo, env_id, str(tmp_path), n_eval_episodes=1, eval_freq=-1, config=str(config)
    )
    model, _ = manager.setup_experiment()
    assert isinstance(model, ALGORITHMS[algo]) and isinstance(find_ma_vec_env(model.env), MultiAgentVecEnv)
    # The YAML entry, read here on its own (anchors and merge keys resolved by PyYAML), against what the model uses.
    with open(config) as file:
        entry = yaml.safe_load(file)[env_id]
    assert find_ma_vec_env(model.env).n_envs == entry.get("n_envs", 1)
    assert manager.n_timesteps == int(entry["n_timesteps"])
    assert isinstance(model.env, VecNormalize) == bool(entry.get("normalize", False))
    scalars = {k: v for k, v in entry.items() if isinstance(v, (int, float)) and k not in ZOO_KEYS}
    assert len(scalars) >= 4, entry
    for key, value in scalars.items():
        assert model_value(model, key) == pytest.approx(value), key
    for key in ("intrinsic_scale", "proxy_critic", "meta_gradient"):  # the thesis' reading of MA3PO
        if key in entry:
            assert getattr(model, key) == entry[key], key
    if "policy_kwargs" in entry:  # the networks: every key of the YAML's dict reaches the policy's arguments
        expected = eval(entry["policy_kwargs"], {"nn": nn, "th": th, "np": np})
        assert {key: model.policy_kwargs[key] for key in expected} == expected
    assert {key: manager.env_kwargs[key] for key in entry.get("env_kwargs", {})} == entry.get("env_kwargs", {})
    model.env.close()


def test_two_trial_optimization_with_a_journal_storage_and_training_with_a_trial(tmp_path):
    storage = tmp_path / "study.log"
    # --sampler random --seed 11: two trials of the team-PPO space (n_steps 256-1024 per copy: seconds on predator-prey)
    train(
        ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(tmp_path / "logs"), "-n", "256", "--optimize",
         "--n-trials", "2", "--storage", str(storage), "--study-name", "test-study", "--eval-episodes", "2",
         "--sampler", "random", "--no-optim-plots", "--seed", "11", "-params", "n_envs:2"]
    )  # fmt: skip
    study = optuna.load_study(
        study_name="test-study",
        storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage))),
    )
    assert len(study.trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    ppo_space = {"n_steps_pow", "batch_size_pow", "one_minus_gamma", "one_minus_gae_lambda", "learning_rate", "ent_coef",
                 "clip_range", "n_epochs", "max_grad_norm", "vf_coef", "net_arch", "activation_fn", "log_std_init",
                 "critic_input", "normalize_state", "normalize_value", "layer_norm"}  # fmt: skip
    for trial in study.trials:  # the team-PPO space plus MA3PO's own two, in their ranges
        assert set(trial.params) == ppo_space | {"intrinsic_coef", "intrinsic_lr"}
        assert 1e-3 <= trial.params["intrinsic_coef"] <= 1e-1 and 1e-4 <= trial.params["intrinsic_lr"] <= 1e-2
    assert study.trials[0].params != study.trials[1].params

    # --trial-id N: train with the parameters of Optuna's trial number N (rl_zoo3 skipped N = 0; here it loads)
    def train_trial(number: str, study_name: str = "test-study", params: tuple[str, ...] = ()) -> Any:
        train(
            ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(tmp_path / f"trial{number}"), "-n", "256",
             "--storage", str(storage), "--study-name", study_name, "--trial-id", number, "--eval-freq", "-1",
             "-params", "n_envs:2", *params]
        )  # fmt: skip
        return ALGORITHMS["ma3po"].load(tmp_path / f"trial{number}" / "ma3po" / "PredatorPrey-3a_1" / "PredatorPrey-3a.zip")

    first = train_trial("0", params=("n_epochs:3",))
    assert first.n_steps == 2 ** study.trials[0].params["n_steps_pow"]
    assert first.gamma == pytest.approx(1 - study.trials[0].params["one_minus_gamma"])
    assert first.n_epochs == 3 != study.trials[0].params["n_epochs"]  # -params on top of the trial, as rl_zoo3 orders them
    with pytest.raises(ValueError, match="--trial-id 2: study 'test-study' has 2 trials, numbered 0 to 1"):
        train_trial("2")
    with pytest.raises(ValueError, match="--study-name 'no-such-study': no such study in"):
        train_trial("3", study_name="no-such-study")
    trial = study.trials[1].params
    model = train_trial("1")
    assert model.n_steps == 2 ** trial["n_steps_pow"] and model.batch_size == 2 ** trial["batch_size_pow"]
    assert model.gamma == pytest.approx(1 - trial["one_minus_gamma"]) and model.n_epochs == trial["n_epochs"]
    assert model_value(model, "learning_rate") == pytest.approx(trial["learning_rate"])
    assert model.clip_range(1.0) == trial["clip_range"]
    assert model.intrinsic_coef == pytest.approx(trial["intrinsic_coef"])
    assert model.policy.critic_input == trial["critic_input"] and model.policy.log_std_init == trial["log_std_init"]
    assert model.policy.normalize_value == trial["normalize_value"] and model.policy.layer_norm == trial["layer_norm"]
    assert model_value(model, "intrinsic_lr") == pytest.approx(trial["intrinsic_lr"])


def test_samplers_cap_the_batch_at_the_rollout():
    """MA3PO's batch_size counts joint transitions and must fit in n_steps * n_envs; the converters invert the samplers."""
    from sb3_ma3po.zoo.samplers import convert_ma3po_params, sample_ma3po_params

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    capped = 0
    for _ in range(40):
        trial = study.ask()
        params = sample_ma3po_params(trial, 2, 1, {})  # one env copy: rollouts of 256-1024, batches up to 1024
        study.tell(trial, 0.0)
        assert params["batch_size"] == min(2 ** trial.params["batch_size_pow"], params["n_steps"])
        capped += params["batch_size"] < 2 ** trial.params["batch_size_pow"]
        converted = convert_ma3po_params(trial.params)
        assert {k: v for k, v in converted.items() if k != "batch_size"} == {
            k: v for k, v in params.items() if k != "batch_size"
        }
    assert capped > 0  # the cap was exercised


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


def rl_zoo3_enjoy_parser() -> argparse.ArgumentParser:
    """rl_zoo3's own ``enjoy`` parser, caught when ``rl_zoo3.enjoy.enjoy()`` parses its arguments."""
    import rl_zoo3.enjoy

    class Caught(Exception):
        pass

    def catch(self, *args, **kwargs):
        raise Caught(self)

    original = argparse.ArgumentParser.parse_args
    argparse.ArgumentParser.parse_args = catch
    try:
        rl_zoo3.enjoy.enjoy()
    except Caught as caught:
        return caught.args[0]
    finally:
        argparse.ArgumentParser.parse_args = original
    raise AssertionError("rl_zoo3.enjoy.enjoy() parsed no arguments")


def test_enjoy_accepts_every_flag_of_rl_zoo3s_enjoy():
    from sb3_ma3po.zoo.enjoy import parse_args

    values = {"--env": ["PredatorPrey-3a"], "--algo": ["ppo"], "--env-kwargs": ["view_radius:1.5"], "--gym-packages": ["json"]}
    flags = [a for a in rl_zoo3_enjoy_parser()._actions if a.option_strings and "-h" not in a.option_strings]
    assert len(flags) >= 20  # rl_zoo3 2.9's enjoy has 23
    for action in flags:
        for option in action.option_strings:  # the short and the long form
            if action.nargs == 0:
                argv = [option]
            else:
                argv = [option, *values.get(action.option_strings[-1], ["1"])]
            parse_args(argv)  # argparse exits (SystemExit) on a flag it does not know


def test_enjoy_runs_n_joint_steps_writes_the_reward_log_and_sets_threads(trained, tmp_path, capsys):
    import torch as th

    threads = th.get_num_threads()
    try:
        result = enjoy(
            ["--algo", "ma3po", "--env", "PredatorPrey-3a", "-f", str(trained), "-n", "100", "--n-envs", "2",
             "--no-render", "--num-threads", "1", "--reward-log", str(tmp_path / "rewards"), "--verbose", "0", "-P"]
        )  # fmt: skip
        assert th.get_num_threads() == 1
    finally:
        th.set_num_threads(threads)
    assert capsys.readouterr().out == ""  # --verbose 0
    # 100 joint steps = 50 steps of each of the 2 copies = 2 episodes of 25 steps each.
    assert len(result["returns"]) == 4 and result["lengths"] == [25] * 4
    logged = read_monitor(str(tmp_path / "rewards" / MONITOR_FILE))
    np.testing.assert_allclose(logged["r"], result["returns"])
    np.testing.assert_array_equal(logged["l"], [25] * 4)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["-n", "100", "--n-eval-episodes", "3"], r"-n/--n-timesteps: not allowed with --n-eval-episodes"),
        (["-n", "0"], r"argument -n/--n-timesteps: must be >= 1, got 0"),
        (["--n-envs", "0"], r"argument --n-envs: must be >= 1, got 0"),
        (["--no-such-flag"], r"unrecognized arguments: --no-such-flag"),
    ],
)
def test_enjoy_bad_flags_fail_naming_the_flag(argv, message, capsys):
    from sb3_ma3po.zoo.enjoy import parse_args

    with pytest.raises(SystemExit):
        parse_args(argv)
    assert re.search(message, capsys.readouterr().err)


def test_rl_zoos_action_noise_keys_are_exploration_noise_for_the_off_policy_algorithms(tmp_path):
    """rl-zoo's ``noise_type: normal`` / ``noise_std`` (TD3's and DDPG's files) were listed as valid keys, then
    failed in the constructor on an ``action_noise`` the user never wrote. They are the off-policy algorithms'
    ``exploration_noise`` (Gaussian on the scaled actions, as SB3's NormalActionNoise is to TD3); what has no
    equivalent is refused naming the key."""
    register()

    def read(algo, yaml="", **hyperparams):
        config = hyperparams_folder() / f"{algo}.yml"  # the shipped files set exploration_noise
        if yaml:
            config = tmp_path / "own.yml"
            config.write_text(f"PredatorPrey-3a:\n  policy: MlpPolicy\n  n_timesteps: 100\n{yaml}")
        manager = MultiAgentExperimentManager(
            argparse.Namespace(env_kwargs=None), algo, "PredatorPrey-3a", str(tmp_path), eval_freq=-1,
            hyperparams=hyperparams, n_timesteps=100, config=str(config),
        )  # fmt: skip
        hyperparams, _ = manager.read_hyperparameters()
        return manager, hyperparams

    manager, hyperparams = read("maddpg", noise_type="normal", noise_std=0.2)  # -params over the YAML's 0.1
    assert hyperparams["exploration_noise"] == 0.2 and "noise_type" not in hyperparams and "noise_std" not in hyperparams
    processed, *_ = manager._preprocess_hyperparams(hyperparams)
    assert "action_noise" not in processed  # rl_zoo3 made one from the noise keys
    assert read("covdn", yaml="  noise_type: normal\n  noise_std: 0.3\n")[1]["exploration_noise"] == 0.3
    noise_yaml = "  noise_type: normal\n  noise_std: 0.3\n"
    assert read("covdn", yaml=noise_yaml, exploration_noise=0.05)[1]["exploration_noise"] == 0.05  # -params' wins
    with pytest.raises(ValueError, match="not both"):
        read("covdn", yaml=noise_yaml + "  exploration_noise: 0.1\n")
    for algo, kwargs, message in (
        ("covdn", {"noise_type": "ornstein-uhlenbeck", "noise_std": 0.2}, "noise_type must be 'normal'"),
        ("comix", {"noise_std": 0.2}, "noise_type must be 'normal'"),
        ("facmaddpg", {"noise_type": "normal"}, "noise_std must be a number >= 0"),
        ("facmaddpg", {"noise_type": "normal", "noise_std": -0.1}, "noise_std must be a number >= 0"),
        ("maddpg", {"noise_type": "normal", "noise_std": 0.1, "exploration_noise": 0.1}, "not both"),
        ("mappo", {"noise_type": "normal", "noise_std": 0.1}, "mappo has none"),
    ):
        with pytest.raises(ValueError, match=message):
            read(algo, **kwargs)
