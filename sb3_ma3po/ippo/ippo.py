"""IPPO: SB3's PPO on a multi-agent VecEnv (parameter-shared independent PPO), with budgets in joint steps."""

from __future__ import annotations

from typing import TypeVar

from stable_baselines3 import PPO
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_ma3po.common.save_util import SaveLoadMixin
from sb3_ma3po.common.utils import check_learn_arguments
from sb3_ma3po.common.vec_env import find_ma_vec_env

SelfIPPO = TypeVar("SelfIPPO", bound="IPPO")


class IPPO(SaveLoadMixin, PPO):
    """SB3's ``PPO`` unchanged, trained on a :class:`~sb3_ma3po.MultiAgentVecEnv`: every agent row is an
    independent learner sharing one policy and one (decentralised) critic — the IPPO baseline.

    The differences: ``learn(total_timesteps)`` counts **joint** env steps, like MA3PO and MAPPO (PPO itself
    counts agent rows, ``n_agents`` times more, and ``num_timesteps`` keeps PPO's count), and ``save`` is atomic.
    ``batch_size`` keeps PPO's meaning (agent rows).
    """

    def learn(
        self: SelfIPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "IPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfIPPO:
        """Train for ``total_timesteps`` joint env steps (``total_timesteps * n_agents`` PPO timesteps)."""
        total_timesteps = check_learn_arguments(self.env, total_timesteps, log_interval)
        n_agents = find_ma_vec_env(self.env).n_agents  # type: ignore[arg-type]
        return super().learn(
            total_timesteps * n_agents, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
        )
