"""The on-policy family learns MaMuJoCo with the zoo defaults: the experiment runner's own path (the YAML, the
VecNormalize of ``normalize: true``, the joint-step budget), 150k joint steps on Hopper 3x1, against the random
policy's team return. Slow: ~2-3 min per algorithm on an idle core."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_ma3po import make_ma_vec_env
from sb3_ma3po.common.evaluation import RandomMultiAgentPolicy, evaluate_policy
from sb3_ma3po.experiments.runner import RunSpec, train_run

ENV_ID = "MaMuJoCo-Hopper-3x1"
BUDGET = 150_000
# Measured with this setup (scripts/run_experiments.py, the zoo defaults, seeds 0, 1, 2): the mean team return of
# the last 100 training episodes at 150k joint steps; the test trains seed 0. The random policy's team return on
# Hopper 3x1 is 17.5, 19.1 and 18.6 (200 episodes each, evaluation seeds 1000-1002). The smallest gap to random
# is 289 (IPPO, seed 2: 308 against 19.1); the test asks for 150. Re-measured with Hopper's gamma 0.995 (from the
# 1M runs of docs/results/hopper-1m-gamma0.995, hopper-1m-ma3po-gamma0.995 and hopper-1m-ippo-gamma0.995; with
# 0.99 they were 764, 678, 450; 517, 564, 484; and 364, 348, 419).
MEASURED = {"mappo": (655, 797, 577), "ma3po": (543, 622, 629), "ppo": (370, 469, 308)}
MARGIN = 150.0


@pytest.mark.slow
@pytest.mark.timeout(2400)  # a hang guard: >10x the ~3 min a run takes on an idle core
@pytest.mark.parametrize("algo", list(MEASURED))
def test_learns_hopper_beyond_random(algo, tmp_path):
    done = train_run(RunSpec(algo, ENV_ID, seed=0, n_timesteps=BUDGET, eval_episodes=0), str(tmp_path))
    eval_env = make_ma_vec_env(ENV_ID, n_envs=5, seed=1000)
    random_returns, _ = evaluate_policy(
        RandomMultiAgentPolicy(eval_env.action_space, seed=0), eval_env, n_eval_episodes=200, return_episode_rewards=True
    )
    random = float(np.mean(random_returns))
    assert done["joint_steps"] >= BUDGET
    assert done["final_return_mean_100"] > random + MARGIN, (done["final_return_mean_100"], random)
