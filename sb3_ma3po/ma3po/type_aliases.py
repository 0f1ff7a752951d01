"""Minibatch samples of MA3PO's rollout buffer."""

from typing import NamedTuple

import torch as th

from sb3_ma3po.mappo.type_aliases import MAPPORolloutBufferSamples


class MA3PORolloutBufferSamples(NamedTuple):
    """MAPPO's fields (:class:`~sb3_ma3po.mappo.type_aliases.MAPPORolloutBufferSamples`, in its order) plus, per agent
    ``(B, n_agents)``, the proxy critics' ``proxy_advantages`` (what the actor is trained on), ``old_proxy_values`` and
    ``proxy_returns``."""

    observations: th.Tensor
    actions: th.Tensor
    old_log_prob: th.Tensor
    states: th.Tensor
    advantages: th.Tensor
    old_values: th.Tensor
    returns: th.Tensor
    proxy_advantages: th.Tensor
    old_proxy_values: th.Tensor
    proxy_returns: th.Tensor


# MAPPO's fields first, as they are (spelled out above so that type checkers see them)
assert MA3PORolloutBufferSamples._fields[: len(MAPPORolloutBufferSamples._fields)] == MAPPORolloutBufferSamples._fields
