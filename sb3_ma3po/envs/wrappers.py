"""PettingZoo ``ParallelEnv`` wrappers behind :func:`~sb3_ma3po.make_ma_vec_env`'s ``observe_state`` and
``reward_delay`` options (they work on any cooperative parallel env, in process and in subprocesses)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from sb3_ma3po.common.utils import check_positive_integer


class StateObservation(BaseParallelWrapper):
    """Every agent observes the global state and its one-hot id, ``s ⊕ onehot(a)``: HARL's setting on MaMuJoCo
    (Zhong et al. 2024), in which its published MAPPO / HAPPO curves were made — full observability instead of
    each agent's local view. ``state()`` is unchanged.

    :param env: a parallel env with ``state()``
    """

    def __init__(self, env: ParallelEnv):
        super().__init__(env)
        self._index = {agent: k for k, agent in enumerate(env.possible_agents)}
        self._eye = np.eye(len(env.possible_agents), dtype=np.float32)
        try:
            env.reset(seed=0)
            state_dim = int(np.asarray(env.state()).size)
        except (NotImplementedError, AttributeError) as error:
            raise ValueError(
                f"observe_state=True needs an env with state(); {type(env).__name__} has none ({error})."
            ) from None
        self._space = spaces.Box(-np.inf, np.inf, shape=(state_dim + len(env.possible_agents),), dtype=np.float32)

    def observation_space(self, agent: Any) -> spaces.Box:
        return self._space

    def _observe(self, agents: Any) -> dict[Any, np.ndarray]:
        state = np.asarray(self.env.state(), dtype=np.float32).ravel()
        return {agent: np.concatenate([state, self._eye[self._index[agent]]]) for agent in agents}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._observe(observations), infos

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return self._observe(observations), rewards, terminations, truncations, infos


class DelayedReward(BaseParallelWrapper):
    """Rewards are paid in lumps: each agent's rewards add up and are paid every ``delay`` steps and when its
    episode ends, so every episode's sum is unchanged (the delayed-reward protocol of LIRPG, Zheng et al. 2018,
    "On Learning Intrinsic Rewards for Policy Gradient Methods", with ``delay`` 20 there).

    :param env: a parallel env
    :param delay: steps between two payments (``1``: every step, the env's own rewards)
    """

    def __init__(self, env: ParallelEnv, delay: int):
        delay = check_positive_integer("reward_delay", delay, "steps between payments")
        super().__init__(env)
        self.delay = delay
        self._owed: dict[Any, float] = {}
        self._steps = 0

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self._owed = {}
        self._steps = 0
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        self._steps += 1
        pay_day = self._steps % self.delay == 0
        paid = {}
        for agent, reward in rewards.items():
            owed = self._owed.get(agent, 0.0) + float(reward)
            if pay_day or terminations.get(agent, False) or truncations.get(agent, False):
                paid[agent], self._owed[agent] = owed, 0.0
            else:
                paid[agent], self._owed[agent] = 0.0, owed
        return observations, paid, terminations, truncations, infos
