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
