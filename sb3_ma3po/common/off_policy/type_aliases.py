"""Minibatch samples of the off-policy replay buffer."""

from typing import NamedTuple

import torch as th


class MultiAgentReplayBufferSamples(NamedTuple):
    """``B`` joint transitions: per agent ``(B, n_agents, ...)``, per copy ``(B, ...)``."""

    observations: th.Tensor
    actions: th.Tensor  # scaled to [-1, 1]
    next_observations: th.Tensor
    states: th.Tensor
    next_states: th.Tensor
    rewards: th.Tensor  # team rewards
    dones: th.Tensor  # 1 where the episode terminated (not at time limits)
