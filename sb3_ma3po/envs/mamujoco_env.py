"""Gymnasium-Robotics' MaMuJoCo env with the few things :mod:`sb3_ma3po` needs defined (imported lazily)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium_robotics.envs.multiagent_mujoco.mujoco_multi import MultiAgentMujocoEnv


class _RememberObservation(gymnasium.Wrapper):
    """Keeps the single-agent env's last observation, which is MaMuJoCo's global state."""

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        observation, info = self.env.reset(**kwargs)
        self.last_observation = observation
        return observation, info

    def step(self, action: np.ndarray) -> tuple:
        observation, *rest = self.env.step(action)
        self.last_observation = observation
        return (observation, *rest)


class MaMuJoCoEnv(MultiAgentMujocoEnv):
    """Gymnasium-Robotics' ``MultiAgentMujocoEnv``, same observations, rewards and dynamics, with:

    - ``render_mode`` and ``metadata["render_fps"]`` defined (the original has no ``render_mode``, which
      SuperSuit needs);
    - ``state()`` served from the observation the single-agent env already computed in ``step``/``reset``
      (the original computes it a second time);
    - the local→global action map by precomputed index arrays (the original loops over body parts in
      Python with a NaN check per part; the partition is checked once here instead).
    """

    def __init__(
        self, scenario: str, agent_conf: str | None, agent_obsk: int | None = 1, render_mode: str | None = None, **kwargs: Any
    ):
        super().__init__(scenario, agent_conf, agent_obsk=agent_obsk, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.single_agent_env.metadata.get("render_fps", 30)}
        self.single_agent_env = _RememberObservation(self.single_agent_env)
        self.single_agent_env.last_observation = self.single_agent_env.unwrapped._get_obs()
        self._n_global_actions = int(self.single_agent_env.action_space.shape[0])
        self._action_ids: list[np.ndarray] | None = None
        if self.agent_obsk is not None:
            self._action_ids = [
                np.array([node.act_ids for node in part], dtype=np.int64) for part in self.agent_action_partitions
            ]
            every_id = np.sort(np.concatenate(self._action_ids))
            if not np.array_equal(every_id, np.arange(self._n_global_actions)):
                raise ValueError(f"The {scenario} partition {agent_conf!r} does not assign every action exactly once.")

    def state(self) -> np.ndarray:
        return self.single_agent_env.last_observation

    def map_local_actions_to_global_action(self, actions: dict[str, np.ndarray]) -> np.ndarray:
        if self._action_ids is None:
            return super().map_local_actions_to_global_action(actions)
        global_action = np.empty(self._n_global_actions, dtype=np.float64)
        for agent, ids in zip(self.possible_agents, self._action_ids):
            global_action[ids] = actions[agent][: len(ids)]
        return global_action
