"""What the off-policy baselines share: the algorithm base, the joint-transition replay buffer, the policy base,
the value mixers and the cross-entropy method."""

from sb3_ma3po.common.off_policy.base import MultiAgentOffPolicyAlgorithm
from sb3_ma3po.common.off_policy.buffers import MultiAgentReplayBuffer

__all__ = ["MultiAgentOffPolicyAlgorithm", "MultiAgentReplayBuffer"]
