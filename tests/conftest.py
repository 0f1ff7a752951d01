"""Shared fixtures: the small envs most tests train or step on (fresh for every test)."""

from __future__ import annotations

import pytest

from sb3_ma3po import MultiAgentVecEnv, make_ma_vec_env


@pytest.fixture
def predator_prey() -> MultiAgentVecEnv:
    """Two seeded copies of ``PredatorPrey-3a`` (3 predators, 16-d observations, 2-d actions)."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    yield env
    env.close()


@pytest.fixture
def hopper() -> MultiAgentVecEnv:
    """Two seeded copies of ``MaMuJoCo-Hopper-3x1`` (3 agents of unequal sizes, padded)."""
    env = make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0)
    yield env
    env.close()
