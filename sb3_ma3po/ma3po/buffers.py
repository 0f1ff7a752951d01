"""MA3PO's rollout buffer: MAPPO's, plus the proxy critics' values, the intrinsic rewards and the proxy GAE."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
import torch as th

from sb3_ma3po.ma3po.type_aliases import MA3PORolloutBufferSamples
from sb3_ma3po.mappo.buffers import MAPPORolloutBuffer, generalized_advantages


class MA3PORolloutBuffer(MAPPORolloutBuffer):
    """:class:`~sb3_ma3po.mappo.buffers.MAPPORolloutBuffer` plus, per agent ``(T, n_envs, n_agents)``, the proxy
    critic's values, the intrinsic rewards ``r_in`` and the proxy advantage the actors follow
    (:meth:`compute_proxy_returns_and_advantage`, once ``r_in`` is known at the start of ``train()``), with the
    proxy reward ``r + w·r_in`` (eq. 3.2; ``w`` is ``λ``, times the team reward's scale if ``λ`` is relative):

    - ``"centralized"`` proxy critic: ``Â^proxy = Â^ex + w · GAE(r_in; U)``, exactly GAE of the proxy reward with
      ``V^proxy = V + w·U``; ``U`` regresses onto the intrinsic returns;
    - ``"local"``: ``Â^proxy = GAE(r + w·r_in; V^proxy(z))``; ``V^proxy`` regresses onto the proxy returns.

    Both bootstrap time limits from the proxy critic's value of the terminal data. Both are linear in ``r_in``:
    the parts without it are kept (``proxy_base_*``) for the meta-gradient's replay of the phase.

    :param args: MAPPO's buffer arguments (``buffer_size``, the spaces, ``device``, ``gae_lambda`` and ``gamma``
        of both estimates, ``n_envs`` copies, ``n_agents``, ``state_dim``)
    :param proxy_critic: ``"centralized"`` or ``"local"`` (see above)
    :param kwargs: the same, by name
    """

    samples_class: ClassVar[Any] = MA3PORolloutBufferSamples

    def __init__(self, *args: Any, proxy_critic: str = "centralized", **kwargs: Any):
        self.proxy_critic = proxy_critic
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        super().reset()
        per_agent = (self.buffer_size, self.n_envs, self.n_agents)
        self.proxy_values: np.ndarray = np.zeros(per_agent, dtype=np.float32)
        self.proxy_bootstrap: np.ndarray = np.zeros(per_agent, dtype=np.float32)  # γ V^proxy(terminal obs) at truncations
        self.intrinsic_rewards: np.ndarray = np.zeros(per_agent, dtype=np.float32)
        self.proxy_advantages: np.ndarray = np.zeros(per_agent, dtype=np.float32)
        self.proxy_returns: np.ndarray = np.zeros(per_agent, dtype=np.float32)
        self.last_proxy_values: np.ndarray = np.zeros((self.n_envs, self.n_agents), dtype=np.float32)
        self.proxy_base_advantages: np.ndarray = np.zeros(per_agent, dtype=np.float32)  # Â^proxy without w·r_in's share
        self.proxy_base_returns: np.ndarray = np.zeros(per_agent, dtype=np.float32)  # the proxy critic's targets without it
        self.intrinsic_weight = 0.0

    def add(  # type: ignore[override]
        self,
        *args: np.ndarray | th.Tensor,
        proxy_bootstrap: np.ndarray,
        **kwargs: np.ndarray | th.Tensor,
    ) -> None:
        """MAPPO's :meth:`~sb3_ma3po.mappo.buffers.MAPPORolloutBuffer.add`, plus

        :param proxy_bootstrap: ``(n_envs, n_agents)`` ``γ V^proxy(terminal obs)`` at time limits, else 0

        The proxy values of the steps are not added step by step: MA3PO writes :attr:`proxy_values` after the
        rollout, for all its steps at once (``MA3PO._after_rollout``).
        """
        self.proxy_bootstrap[self.pos] = proxy_bootstrap
        super().add(*args, **kwargs)  # type: ignore[arg-type]

    def compute_returns_and_advantage(self, last_values: dict[str, th.Tensor], dones: np.ndarray) -> None:  # type: ignore[override]
        """MAPPO's GAE; keeps the proxy values after the last step (``"proxy_value"``) for the proxy GAE."""
        self.last_proxy_values = last_values["proxy_value"].cpu().numpy().astype(np.float32)
        super().compute_returns_and_advantage(last_values, dones)

    def compute_proxy_returns_and_advantage(
        self, intrinsic_rewards: np.ndarray, intrinsic_weight: float | Callable[[np.ndarray], float]
    ) -> None:
        """The proxy advantage (eq. 3.2-4.3) and the proxy critic's regression targets.

        :param intrinsic_rewards: ``(buffer_size, n_envs, n_agents)`` ``r_in = η(z, u)`` of the stored samples
        :param intrinsic_weight: ``w``, the intrinsic reward's weight in the proxy reward, or (the centralised proxy
            critic) a function of the intrinsic advantage ``Â^in`` that gives it; ``w`` is kept as
            :attr:`intrinsic_weight`
        """
        self.intrinsic_rewards = intrinsic_rewards.astype(np.float32)
        if callable(intrinsic_weight) and self.proxy_critic != "centralized":
            raise ValueError("A weight that depends on the intrinsic advantage needs the centralised proxy critic.")
        nnt, zeros, last_zeros = (
            self.next_non_terminal(),
            np.zeros_like(self.proxy_values),
            np.zeros_like(self.last_proxy_values),
        )
        intrinsic = generalized_advantages(
            self.intrinsic_rewards, zeros, nnt, last_zeros, self.gamma, self.gae_lambda
        )  # L(r_in)
        if self.proxy_critic == "centralized":
            # Â^in = GAE(r_in; U) = GAE(0; U) + L(r_in); U regresses onto Â^in + U; Â^proxy = Â^ex + w Â^in
            base = generalized_advantages(
                self.proxy_bootstrap, self.proxy_values, nnt, self.last_proxy_values, self.gamma, self.gae_lambda
            )
            w = float(intrinsic_weight(base + intrinsic) if callable(intrinsic_weight) else intrinsic_weight)
            self.proxy_base_advantages = self.advantages + w * base
            self.proxy_base_returns = base + self.proxy_values
            self.proxy_returns = self.proxy_base_returns + intrinsic
        else:
            # Â^proxy = GAE(r + w r_in; V^proxy) = GAE(r; V^proxy) + w L(r_in); V^proxy regresses onto Â^proxy + V^proxy
            w = float(intrinsic_weight)  # type: ignore[arg-type]  # a float: checked above
            rewards = self.rewards[..., None] + self.proxy_bootstrap
            base = generalized_advantages(rewards, self.proxy_values, nnt, self.last_proxy_values, self.gamma, self.gae_lambda)
            self.proxy_base_advantages = base
            self.proxy_base_returns = base + self.proxy_values
            self.proxy_returns = self.proxy_base_returns + w * intrinsic
        self.proxy_advantages = self.proxy_base_advantages + w * intrinsic
        self.intrinsic_weight = w
        self._fields_changed()

    @property
    def proxy_returns_weight(self) -> float:
        """How much of ``L(r_in)`` the proxy critic's targets hold: 1 (``U``, in intrinsic units) or ``w``."""
        return 1.0 if self.proxy_critic == "centralized" else self.intrinsic_weight

    def _flat_arrays(self) -> dict[str, np.ndarray]:
        return {
            **super()._flat_arrays(),
            "proxy_advantages": self.proxy_advantages,
            "old_proxy_values": self.proxy_values,
            "proxy_returns": self.proxy_returns,
        }

    def replay_arrays(self) -> dict[str, np.ndarray]:
        """What a replay of the policy phase needs besides the samples: the ``r_in``-free parts of the proxy
        advantage and targets, and the intrinsic rewards, ``(N, n_agents)`` each."""
        n = self.buffer_size * self.n_envs
        return {
            name: array.reshape(n, self.n_agents)
            for name, array in (
                ("proxy_base_advantages", self.proxy_base_advantages),
                ("proxy_base_returns", self.proxy_base_returns),
                ("intrinsic_rewards", self.intrinsic_rewards),
            )
        }
