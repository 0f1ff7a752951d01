"""The zoo launcher on MaMuJoCo with ``normalize: true``: evaluation during training for every algorithm, and
checkpoints that carry their ``VecNormalize`` statistics (``enjoy --load-checkpoint`` uses them)."""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

from sb3_ma3po.common.monitor import MONITOR_FILE, read_monitor
from sb3_ma3po.zoo import ALGORITHMS, OFF_POLICY, MultiAgentExperimentManager, hyperparams_folder, register
from sb3_ma3po.zoo.__main__ import train
from sb3_ma3po.zoo.enjoy import enjoy

ENV = "MaMuJoCo-Hopper-3x1"  # the smallest MaMuJoCo team (3 agents, 1 joint each)
# Episodes of at most 100 steps: an untrained greedy team can stand for the full 1000 in every evaluation.
SHORT = ["--env-kwargs", "agent_obsk:1", "max_episode_steps:100"]
ON_POLICY_SMALL = ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"]  # 128 joint steps per rollout
OFF_POLICY_SMALL = ["learning_starts:64", "batch_size:16", "buffer_size:1000", "train_freq:16", "normalize:True",
                    "policy_kwargs:dict(net_arch=[64, 64])"]  # fmt: skip


def chain(env) -> list[type]:
    """The wrapper types from the outside in, down to the MultiAgentVecEnv."""
    types = []
    while isinstance(env, VecEnvWrapper):
        types.append(type(env))
        env = env.venv
    return [*types, type(env)]


def test_eval_env_is_wrapped_like_the_training_env(tmp_path):
    """SB3's sync_envs_normalization walks both chains in step: they must have the same layers."""
    register()
    manager = MultiAgentExperimentManager(
        argparse.Namespace(env_kwargs=None), "mappo", ENV, str(tmp_path), eval_freq=-1,
        config=str(hyperparams_folder() / "mappo.yml"),
    )  # fmt: skip
    manager.setup_experiment()
    training, evaluation, optuna_env = (
        manager.create_envs(2),
        manager.create_envs(1, eval_env=True),
        manager.create_envs(2, no_log=True),
    )
    assert chain(training)[0] is VecNormalize and len(chain(training)) == 3  # VecNormalize(MultiAgentMonitor(env))
    assert [len(chain(e)) for e in (evaluation, optuna_env)] == [3, 3]
    assert all(isinstance(e, VecNormalize) for e in (evaluation, optuna_env))
    assert not evaluation.training and not evaluation.norm_reward
    for env in (training, evaluation, optuna_env):
        env.close()


def test_the_mamujoco_yamls_normalize():
    """What the test below relies on: the shipped on-policy YAMLs normalise on MaMuJoCo (off-policy ones do not)."""
    for algo in ALGORITHMS:
        with open(hyperparams_folder() / f"{algo}.yml") as file:
            entry = yaml.safe_load(file)[ENV]
        assert bool(entry.get("normalize")) == (algo not in OFF_POLICY), algo


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_every_algorithm_trains_with_evaluation_and_normalize_on_mamujoco(algo, tmp_path):
    """rl_zoo3's default --eval-freq with normalize: true used to die at the first evaluation (no model, no stats)."""
    logs = tmp_path / "logs"
    small = OFF_POLICY_SMALL if algo in OFF_POLICY else ON_POLICY_SMALL
    train(
        ["--algo", algo, "--env", ENV, "-f", str(logs), "-n", "256", "--eval-freq", "128", "--eval-episodes", "2",
         "--seed", "0", *SHORT, "-params", *small]
    )  # fmt: skip
    run = logs / algo / f"{ENV}_1"
    evaluations = np.load(run / "evaluations.npz")
    expected = [128, 256]
    if algo == "ppo":  # IPPO's SB3 counter counts agent rows (3 per joint step)
        expected = [3 * s for s in expected]
    np.testing.assert_array_equal(evaluations["timesteps"], expected)
    assert evaluations["results"].shape == (2, 2) and np.isfinite(evaluations["results"]).all()
    for name in (f"{ENV}.zip", "best_model.zip", "best_model_vecnormalize.pkl", f"{ENV}/vecnormalize.pkl", MONITOR_FILE):
        assert (run / name).is_file(), name
    with open(run / ENV / "vecnormalize.pkl", "rb") as file:
        stats = pickle.load(file)
    assert isinstance(stats, VecNormalize) and stats.obs_rms.count > 256  # rows seen by the training env
    assert len(read_monitor(str(run / MONITOR_FILE))["r"]) > 0
    result = enjoy(["--algo", algo, "--env", ENV, "-f", str(logs), "--n-eval-episodes", "1", "--verbose", "0"])
    np.testing.assert_array_equal(result["obs_rms"].mean, stats.obs_rms.mean)  # evaluated with the run's statistics


@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory) -> Path:
    """MAPPO on Hopper, normalize: true, checkpoints at 256, 512 and 768 joint steps, evaluations every 256."""
    logs = tmp_path_factory.mktemp("zoo_checkpoints") / "logs"
    train(
        ["--algo", "mappo", "--env", ENV, "-f", str(logs), "-n", "768", "--save-freq", "256", "--eval-freq", "256",
         "--eval-episodes", "1", "--seed", "1", *SHORT, "-params", *ON_POLICY_SMALL]
    )  # fmt: skip
    return logs


def _stats(path: Path) -> VecNormalize:
    with open(path, "rb") as file:
        return pickle.load(file)


def test_checkpoints_carry_their_vecnormalize_statistics(checkpointed):
    run = checkpointed / "mappo" / f"{ENV}_1"
    assert sorted(p.name for p in run.glob("rl_model_*")) == [f"rl_model_{n}_steps.zip" for n in (256, 512, 768)] + [
        f"rl_model_vecnormalize_{n}_steps.pkl" for n in (256, 512, 768)
    ]
    counts = [_stats(run / f"rl_model_vecnormalize_{n}_steps.pkl").obs_rms.count for n in (256, 512, 768)]
    # Each joint step updates the statistics with the 3 agents' rows: the stats are those of their step.
    np.testing.assert_allclose(np.diff(counts), [256 * 3, 256 * 3])
    assert _stats(run / ENV / "vecnormalize.pkl").obs_rms.count == pytest.approx(counts[-1])


def test_enjoy_a_checkpoint_uses_its_own_statistics_not_the_final_ones(checkpointed):
    run = checkpointed / "mappo" / f"{ENV}_1"
    own = _stats(run / "rl_model_vecnormalize_256_steps.pkl").obs_rms
    final = _stats(run / ENV / "vecnormalize.pkl").obs_rms
    assert not np.allclose(own.mean, final.mean)
    result = enjoy(["--algo", "mappo", "--env", ENV, "-f", str(checkpointed), "--load-checkpoint", "256", "-n", "50"])
    assert result["vecnormalize"] == str(run / "rl_model_vecnormalize_256_steps.pkl")
    np.testing.assert_array_equal(result["obs_rms"].mean, own.mean)
    np.testing.assert_array_equal(result["obs_rms"].var, own.var)
    result = enjoy(["--algo", "mappo", "--env", ENV, "-f", str(checkpointed), "--load-last-checkpoint", "-n", "50"])
    np.testing.assert_array_equal(result["obs_rms"].mean, _stats(run / "rl_model_vecnormalize_768_steps.pkl").obs_rms.mean)
    result = enjoy(["--algo", "mappo", "--env", ENV, "-f", str(checkpointed), "--load-best", "-n", "50"])
    np.testing.assert_array_equal(result["obs_rms"].mean, _stats(run / "best_model_vecnormalize.pkl").obs_rms.mean)


def test_enjoy_norm_reward_normalises_the_envs_rewards_not_the_reported_returns(checkpointed, monkeypatch):
    """``--norm-reward`` (rl_zoo3's): the evaluation env scales its rewards with the saved statistics, in test mode
    (they do not update); the team returns reported are the raw ones either way."""
    import sb3_ma3po.zoo.enjoy as enjoy_module

    real = enjoy_module.evaluate_policy
    seen = []

    def spy(model, env, **kwargs):  # the env's rewards on its first step, then the real evaluation
        rewards = env.step(model.predict(env.reset(), deterministic=True)[0])[1].copy()
        seen.append((env.norm_reward, env.training, rewards))
        return real(model, env, **kwargs)

    monkeypatch.setattr(enjoy_module, "evaluate_policy", spy)
    common = ["--algo", "mappo", "--env", ENV, "-f", str(checkpointed), "--n-eval-episodes", "2", "--verbose", "0"]
    raw = enjoy(common)
    normalised = enjoy([*common, "--norm-reward"])
    (off, training_off, reward_off), (on, training_on, reward_on) = seen
    assert (off, on) == (False, True) and not training_off and not training_on
    stats = _stats(checkpointed / "mappo" / f"{ENV}_1" / ENV / "vecnormalize.pkl")
    expected = np.clip(reward_off / np.sqrt(stats.ret_rms.var + stats.epsilon), -stats.clip_reward, stats.clip_reward)
    np.testing.assert_allclose(reward_on, expected, rtol=1e-5)
    assert not np.allclose(reward_on, reward_off)
    assert raw["returns"] == normalised["returns"]


def test_continuing_from_a_checkpoint_starts_from_its_statistics(checkpointed, tmp_path):
    run = checkpointed / "mappo" / f"{ENV}_1"
    logs = tmp_path / "logs"
    train(
        ["--algo", "mappo", "--env", ENV, "-f", str(logs), "-i", str(run / "rl_model_256_steps.zip"), "-n", "128",
         "--eval-freq", "-1", "--seed", "2", *SHORT, "-params", *ON_POLICY_SMALL]
    )  # fmt: skip
    resumed = _stats(logs / "mappo" / f"{ENV}_1" / ENV / "vecnormalize.pkl").obs_rms
    start = _stats(run / "rl_model_vecnormalize_256_steps.pkl").obs_rms
    # 64 steps of 2 copies x 3 agents, and the 6 rows of the first reset; rl_zoo3 alone would start from the final stats.
    assert resumed.count == pytest.approx(start.count + 128 * 3 + 6)
