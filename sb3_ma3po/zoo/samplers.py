"""Optuna samplers for ``--optimize``: MAPPO / MA3PO (a team-PPO space, plus the intrinsic part) and the off-policy
baselines."""

from __future__ import annotations

from typing import Any

import optuna
from torch import nn


def _fit_batch_size(params: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """MA3PO's ``batch_size`` counts joint transitions and must fit in ``n_steps * n_envs``."""
    params["batch_size"] = min(params["batch_size"], params["n_steps"] * n_envs)
    return params


NET_ARCHS = {"64": [64], "64x64": [64, 64], "128x128": [128, 128], "256x256": [256, 256]}
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


def sample_mappo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """The team-PPO search space of MAPPO (and MA3PO): rl_zoo3's PPO space, narrowed to what MaMuJoCo-scale
    rollouts use (``n_steps`` 256-1024 per copy, ``batch_size`` 128-1024 joint transitions, capped at the rollout),
    plus the MAPPO implementation details (``docs/algorithm.md``, §MAPPO and IPPO): the critic's input, state and
    value normalisation, input LayerNorm, and the initial action noise."""
    sampled = {
        "batch_size_pow": trial.suggest_int("batch_size_pow", 7, 10),
        "n_steps_pow": trial.suggest_int("n_steps_pow", 8, 10),
        "learning_rate": trial.suggest_float("learning_rate", 5e-5, 2e-3, log=True),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 15]),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.001, 0.02, log=True),
        "one_minus_gae_lambda": trial.suggest_float("one_minus_gae_lambda", 0.01, 0.1, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "max_grad_norm": trial.suggest_categorical("max_grad_norm", [0.5, 1.0, 10.0]),
        "vf_coef": trial.suggest_categorical("vf_coef", [0.5, 1.0]),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(ACTIVATIONS)),
        "log_std_init": trial.suggest_categorical("log_std_init", [-1.0, -0.5, 0.0]),
        "critic_input": trial.suggest_categorical("critic_input", ["state", "agent_specific"]),
        "normalize_state": trial.suggest_categorical("normalize_state", [True, False]),
        "normalize_value": trial.suggest_categorical("normalize_value", [True, False]),
        "layer_norm": trial.suggest_categorical("layer_norm", [True, False]),
    }
    return _fit_batch_size(convert_mappo_params(sampled), n_envs)


def convert_mappo_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters of :func:`sample_mappo_params` → hyperparameters (also for ``--trial-id``)."""
    params = dict(sampled_params)
    policy_kwargs = {
        "net_arch": NET_ARCHS[params.pop("net_arch")],
        "activation_fn": ACTIVATIONS[params.pop("activation_fn")],
        **{
            key: params.pop(key)
            for key in ("log_std_init", "critic_input", "normalize_state", "normalize_value", "layer_norm")
        },
    }
    hyperparams = {
        "batch_size": 2 ** params.pop("batch_size_pow"),
        "n_steps": 2 ** params.pop("n_steps_pow"),
        "gamma": 1 - params.pop("one_minus_gamma"),
        "gae_lambda": 1 - params.pop("one_minus_gae_lambda"),
        **params,
    }
    return {**hyperparams, "policy_kwargs": policy_kwargs}


def sample_ma3po_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """The MAPPO space plus λ (``intrinsic_coef``) and β (``intrinsic_lr``) around the thesis' 1e-2 / 1e-3."""
    params = sample_mappo_params(trial, n_actions, n_envs, additional_args)
    params["intrinsic_coef"] = trial.suggest_float("intrinsic_coef", 1e-3, 1e-1, log=True)
    params["intrinsic_lr"] = trial.suggest_float("intrinsic_lr", 1e-4, 1e-2, log=True)
    return params


def convert_ma3po_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters → hyperparameters (``--trial-id`` loading)."""
    params = dict(sampled_params)
    intrinsic: dict[str, Any] = {key: params.pop(key) for key in ("intrinsic_coef", "intrinsic_lr") if key in params}
    return {**convert_mappo_params(params), **intrinsic}


def sample_off_policy_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """MADDPG / FacMADDPG / COVDN / COMIX: around FACMAC's settings (lr, gamma, tau, noise, batch, width)."""
    params = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-2, log=True),
        "gamma": 1 - trial.suggest_float("one_minus_gamma", 0.005, 0.2, log=True),
        "tau": trial.suggest_float("tau", 1e-4, 1e-2, log=True),
        "exploration_noise": trial.suggest_float("exploration_noise", 0.05, 0.5),
        "batch_size": 2 ** trial.suggest_int("batch_size_pow", 5, 10),
        "gradient_steps": trial.suggest_categorical("gradient_steps", [1, 2, 4]),
    }
    width = trial.suggest_categorical("net_width", [64, 256, 400])
    params["policy_kwargs"] = {"net_arch": [width, width]}
    return params


def convert_off_policy_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters → hyperparameters (``--trial-id`` loading)."""
    params = dict(sampled_params)
    params["gamma"] = 1 - params.pop("one_minus_gamma")
    params["batch_size"] = 2 ** params.pop("batch_size_pow")
    width = params.pop("net_width")
    return {**params, "policy_kwargs": {"net_arch": [width, width]}}
