"""Minibatch samples of MA3PO's rollout buffer."""

from typing import NamedTuple

import torch as th

from sb3_ma3po.mappo.type_aliases import MAPPORolloutBufferSamples

# MAPPO's fields plus, per agent ``(B, n_agents)``, the proxy critics' ``proxy_advantages`` (what the actor is
# trained on), ``old_proxy_values`` and ``proxy_returns``.
MA3PORolloutBufferSamples = NamedTuple(  # type: ignore[misc]
    "MA3PORolloutBufferSamples",
    [
        *MAPPORolloutBufferSamples.__annotations__.items(),
        ("proxy_advantages", th.Tensor),
        ("old_proxy_values", th.Tensor),
        ("proxy_returns", th.Tensor),
    ],
)
