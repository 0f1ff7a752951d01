"""MAPPO's implementation details one at a time: each variant trains MAPPO on one env with one seed and prints
the mean team return of the last 100 training episodes (one JSON line per variant).

    python scripts/mappo_details.py                                   # every variant, Hopper 3x1, 300k, seed 0
    python scripts/mappo_details.py --variants zoo agent-specific --steps 300000 --seed 1

The base is the zoo's MaMuJoCo setting before the learning-quality issue (VecNormalize, one hidden layer of 64
ReLU units, lr 1e-3, n_steps 512, batch 256 joint transitions, 10 epochs, the critic on the global state); each
variant changes what its name says. One seed per variant: a screen, not a result; what it suggests is then
confirmed over seeds with ``scripts/run_experiments.py`` (docs/results/README.md).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from sb3_ma3po import MAPPO, make_ma_vec_env

BASE = dict(learning_rate=1e-3, n_steps=512, batch_size=256, n_epochs=10, gamma=0.99, gae_lambda=0.95)
NORMALIZE = dict(normalize_state=True, normalize_value=True)
TWO_TANH = dict(net_arch=[64, 64], activation_fn=nn.Tanh)
# name: (hyperparameters on top of BASE, policy_kwargs)
VARIANTS: dict[str, tuple[dict, dict]] = {
    "zoo": ({}, {}),
    "agent-specific": ({}, dict(critic_input="agent_specific")),
    "normalize-state-value": ({}, NORMALIZE),
    "normalize+agent-specific": ({}, dict(**NORMALIZE, critic_input="agent_specific")),
    "normalize+agent-specific+lr3e-4": (dict(learning_rate=3e-4), dict(**NORMALIZE, critic_input="agent_specific")),
    "normalize+agent-specific+64x64tanh+lr3e-4": (
        dict(learning_rate=3e-4),
        dict(**NORMALIZE, critic_input="agent_specific", **TWO_TANH),
    ),
    "normalize+agent-specific+64x64tanh+lr3e-4+5epochs": (
        dict(learning_rate=3e-4, n_epochs=5),
        dict(**NORMALIZE, critic_input="agent_specific", **TWO_TANH),
    ),
    "normalize+agent-specific+log_std-1": ({}, dict(**NORMALIZE, critic_input="agent_specific", log_std_init=-1.0)),
    "normalize+agent-specific+64x64tanh+lr3e-4+log_std-1": (
        dict(learning_rate=3e-4),
        dict(**NORMALIZE, critic_input="agent_specific", **TWO_TANH, log_std_init=-1.0),
    ),
    "rl-zoo-ppo-like": (
        dict(learning_rate=1e-4, gamma=0.999, gae_lambda=0.99, n_epochs=5, ent_coef=0.0023, vf_coef=0.835, max_grad_norm=0.7),
        dict(**NORMALIZE, critic_input="agent_specific", net_arch=[256, 256], log_std_init=-2.0, ortho_init=False),
    ),
    "layer-norm": ({}, dict(layer_norm=True)),
    "no-ortho-init": ({}, dict(ortho_init=False)),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--env", default="MaMuJoCo-Hopper-3x1")
    parser.add_argument("--steps", type=int, default=300_000, help="joint env steps per variant")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    for name in args.variants:
        extra, policy_kwargs = VARIANTS[name]
        env = VecNormalize(make_ma_vec_env(args.env, n_envs=8, seed=args.seed))
        model = MAPPO("MlpPolicy", env, seed=args.seed, device="cpu", policy_kwargs=policy_kwargs, **{**BASE, **extra})
        start = time.perf_counter()
        model.learn(args.steps)
        assert model.ep_info_buffer is not None  # set up by learn
        returns = [info["r"] for info in model.ep_info_buffer]
        wall = time.perf_counter() - start
        record = {"variant": name, "env": args.env, "seed": args.seed, "steps": args.steps, "wall_s": wall}
        print(json.dumps({**record, "return_last100": float(np.mean(returns))}), flush=True)
        env.close()


if __name__ == "__main__":
    main()
