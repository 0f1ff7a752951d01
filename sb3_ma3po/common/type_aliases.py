"""Minibatch samples of the multi-agent buffers."""

from typing import NamedTuple

import torch as th


class MultiAgentRolloutBufferSamples(NamedTuple):
    """A minibatch of ``B`` joint transitions (one env copy at one step, every agent).

    Per agent, ``(B, n_agents, ...)``: ``observations``, ``actions``, ``old_log_prob``, ``advantages`` (what
    the actor is trained on: the proxy advantage for MA3PO, the extrinsic one for MAPPO),
    ``old_proxy_values`` and ``proxy_returns`` (empty when there is no proxy critic).
    Per copy, ``(B, ...)``: ``states``, ``old_values`` and ``returns`` of the centralised critic.
    """

    observations: th.Tensor
    actions: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    states: th.Tensor
    old_values: th.Tensor
    returns: th.Tensor
    old_proxy_values: th.Tensor
    proxy_returns: th.Tensor
