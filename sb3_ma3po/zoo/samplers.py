"""Optuna samplers for ``--optimize`` with MA3PO and MAPPO (rl_zoo3's PPO sampler plus the intrinsic part)."""

from __future__ import annotations

from typing import Any

import optuna
from rl_zoo3.hyperparams_opt import convert_onpolicy_params, sample_ppo_params


def _fit_batch_size(params: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """MA3PO's ``batch_size`` counts joint transitions and must fit in ``n_steps * n_envs``."""
    params["batch_size"] = min(params["batch_size"], params["n_steps"] * n_envs)
    return params


def sample_mappo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """rl_zoo3's PPO search space (``batch_size`` in joint transitions, capped at the rollout size)."""
    return _fit_batch_size(sample_ppo_params(trial, n_actions, n_envs, additional_args), n_envs)


def sample_ma3po_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """The MAPPO space plus λ (``intrinsic_coef``) and β (``intrinsic_lr``) around the thesis' 1e-2 / 1e-3."""
    params = sample_mappo_params(trial, n_actions, n_envs, additional_args)
    params["intrinsic_coef"] = trial.suggest_float("intrinsic_coef", 1e-3, 1e-1, log=True)
    params["intrinsic_lr"] = trial.suggest_float("intrinsic_lr", 1e-4, 1e-2, log=True)
    return params


def convert_ma3po_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters → hyperparameters (``--trial-id`` loading)."""
    params = dict(sampled_params)
    intrinsic = {key: params.pop(key) for key in ("intrinsic_coef", "intrinsic_lr") if key in params}
    return {**convert_onpolicy_params(params), **intrinsic}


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
