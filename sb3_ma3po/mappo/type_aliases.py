"""Minibatch samples of MAPPO's rollout buffer."""

from typing import NamedTuple

import torch as th


class MAPPORolloutBufferSamples(NamedTuple):
    """A minibatch of ``B`` joint transitions (one env copy at one step, every agent).

    Per agent, ``(B, n_agents, ...)``: ``observations``, ``actions``, ``old_log_prob``, and the centralised
    critic's ``advantages``, ``old_values`` and ``returns`` (the same for every agent of a copy when the
    critic sees the plain global state). Per copy, ``(B, state_dim)``: ``states``.
    """

    observations: th.Tensor
    actions: th.Tensor
    old_log_prob: th.Tensor
    states: th.Tensor
    advantages: th.Tensor
    old_values: th.Tensor
    returns: th.Tensor
