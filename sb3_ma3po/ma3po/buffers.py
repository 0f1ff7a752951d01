"""MA3PO's rollout buffer: MAPPO's, plus the proxy critics' values, the intrinsic rewards and the proxy GAE."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th

from sb3_ma3po.ma3po.type_aliases import MA3PORolloutBufferSamples
from sb3_ma3po.mappo.buffers import MAPPORolloutBuffer, generalized_advantages


class MA3PORolloutBuffer(MAPPORolloutBuffer):
    """:class:`~sb3_ma3po.mappo.buffers.MAPPORolloutBuffer` plus, per agent ``(T, n_envs, n_agents)``, the proxy
    critics' values, the intrinsic rewards ``r_in`` and a second advantage estimate:

    - proxy GAE per agent from ``V^proxy(z)`` on ``r + λ·r_in`` (eq. 3.2 of the thesis;
      :meth:`compute_proxy_returns_and_advantage`, once ``r_in`` is known at the start of ``train()``),
      bootstrapped at time limits from ``V^proxy`` of each agent's terminal observation.

    :param args: MAPPO's buffer arguments (``buffer_size``, the spaces, ``device``, ``gae_lambda`` and ``gamma``
        of both estimates, ``n_envs`` copies, ``n_agents``, ``state_dim``)
    :param intrinsic_coef: λ of eq. 3.2, weight of the intrinsic reward in the proxy reward
    :param kwargs: the same, by name
    """

    samples_class: ClassVar[type] = MA3PORolloutBufferSamples

    def __init__(self, *args: Any, intrinsic_coef: float = 0.0, **kwargs: Any):
        self.intrinsic_coef = intrinsic_coef
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        super().reset()
        per_agent = (self.buffer_size, self.n_envs, self.n_agents)
        self.proxy_values = np.zeros(per_agent, dtype=np.float32)
        self.proxy_bootstrap = np.zeros(per_agent, dtype=np.float32)  # γ V^proxy(terminal obs) at truncations
        self.intrinsic_rewards = np.zeros(per_agent, dtype=np.float32)
        self.proxy_advantages = np.zeros(per_agent, dtype=np.float32)
        self.proxy_returns = np.zeros(per_agent, dtype=np.float32)
        self.last_proxy_values = np.zeros((self.n_envs, self.n_agents), dtype=np.float32)

    def add(  # type: ignore[override]
        self,
        *args: np.ndarray | th.Tensor,
        proxy_value: th.Tensor,
        proxy_bootstrap: np.ndarray,
        **kwargs: np.ndarray | th.Tensor,
    ) -> None:
        """MAPPO's :meth:`~sb3_ma3po.mappo.buffers.MAPPORolloutBuffer.add`, plus

        :param proxy_value: ``(n_envs, n_agents)`` proxy values of the observations
        :param proxy_bootstrap: ``(n_envs, n_agents)`` ``γ V^proxy(terminal obs)`` at time limits, else 0
        """
        self.proxy_values[self.pos] = proxy_value.cpu().numpy()
        self.proxy_bootstrap[self.pos] = proxy_bootstrap
        super().add(*args, **kwargs)  # type: ignore[arg-type]

    def compute_returns_and_advantage(self, last_values: dict[str, th.Tensor], dones: np.ndarray) -> None:  # type: ignore[override]
        """MAPPO's GAE; keeps the proxy values after the last step (``"proxy_value"``) for the proxy GAE."""
        self.last_proxy_values = last_values["proxy_value"].cpu().numpy().astype(np.float32)
        super().compute_returns_and_advantage(last_values, dones)

    def compute_proxy_returns_and_advantage(self, intrinsic_rewards: np.ndarray) -> None:
        """Proxy GAE per agent on ``r^proxy = r + λ·r_in`` (eq. 3.2) from the proxy critics.

        :param intrinsic_rewards: ``(buffer_size, n_envs, n_agents)`` ``r_in = η(z, u)`` of the stored samples
        """
        self.intrinsic_rewards = intrinsic_rewards.astype(np.float32)
        proxy_rewards = self.rewards[..., None] + self.intrinsic_coef * self.intrinsic_rewards + self.proxy_bootstrap
        self.proxy_advantages = generalized_advantages(
            proxy_rewards,
            self.proxy_values,
            self.next_non_terminal(),
            self.last_proxy_values,
            self.gamma,
            self.gae_lambda,
        )
        self.proxy_returns = self.proxy_advantages + self.proxy_values
        self._flat = None

    def _flat_arrays(self) -> dict[str, np.ndarray]:
        return {
            **super()._flat_arrays(),
            "proxy_advantages": self.proxy_advantages,
            "old_proxy_values": self.proxy_values,
            "proxy_returns": self.proxy_returns,
        }
