"""MAPPO: MA3PO with the intrinsic part switched off (the same code path, not a copy)."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_ma3po.common.policies import MA3POPolicy
from sb3_ma3po.ma3po.ma3po import MA3PO

SelfMAPPO = TypeVar("SelfMAPPO", bound="MAPPO")


class MAPPO(MA3PO):
    """Multi-Agent PPO (Yu et al. 2021, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games").

    :class:`~sb3_ma3po.MA3PO` with ``use_intrinsic=False``: decentralised actors trained with PPO on the
    advantage of a centralised critic ``V(s)``; no intrinsic reward ``η``, no proxy critics, no meta step.
    Every argument is MA3PO's (the intrinsic ones do not exist here); timesteps count joint env steps.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: a :class:`~sb3_ma3po.MultiAgentVecEnv` or a registered env id
    :param kwargs: MA3PO's / PPO's arguments (``learning_rate``, ``n_steps``, ``batch_size``, ...,
        ``share_parameters``)
    """

    # MA3PO's arguments that MAPPO does not have
    intrinsic_arguments: ClassVar[tuple[str, ...]] = ("use_intrinsic", "intrinsic_coef", "intrinsic_lr", "meta_samples")

    def __init__(self, policy: str | type[MA3POPolicy], env: GymEnv | str, **kwargs: Any):
        for name in self.intrinsic_arguments:
            if name in kwargs:
                raise TypeError(f"MAPPO has no {name!r}: it is MA3PO without the intrinsic part (use MA3PO for that).")
        super().__init__(policy, env, use_intrinsic=False, **kwargs)

    def learn(
        self: SelfMAPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MAPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAPPO:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
