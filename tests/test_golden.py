"""Golden parameters: a short seeded ``learn`` of every algorithm gives the parameters recorded in
``tests/data/golden_parameters.npz``.

Refactorings must keep them (they change no behaviour); a change that alters behaviour on purpose
regenerates the file in the same commit and says why:

    SB3_MA3PO_WRITE_GOLDEN=1 python -m pytest tests/test_golden.py

The comparison allows float rounding only: every parameter tensor within 1e-5 of its golden value in relative
(Frobenius) norm. Measured: another machine's rounding (an AMD EPYC against the one that wrote the file) moved
them by at most 7e-7, while a learning rate 0.1% higher moves them by 1.2e-3 (MA3PO, Humanoid 9|8, unshared).
An element-wise rtol of 1e-5 failed on that machine: an element near 0 differed by 2e-5 of itself (4e-7) after
amplification through training, a tensor-wise bound does not care which element the rounding lands on.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from sb3_ma3po import COMIX, COVDN, IPPO, MA3PO, MADDPG, MAPPO, FacMADDPG, make_ma_vec_env

GOLDEN = Path(__file__).parent / "data" / "golden_parameters.npz"
WRITE = os.environ.get("SB3_MA3PO_WRITE_GOLDEN") == "1"

ON_POLICY = dict(n_steps=16, batch_size=16, n_epochs=2, policy_kwargs=dict(net_arch=[16]))
OFF_POLICY = dict(learning_starts=32, batch_size=16, buffer_size=1000, train_freq=2, policy_kwargs=dict(net_arch=[16, 16]))
THESIS = dict(proxy_critic="local", intrinsic_scale="none", meta_gradient="linear", intrinsic_coef=1e-2)
SMALL_MIXER = dict(mixer_kwargs=dict(embed_dim=8, hypernet_embed=8))
CASES = {
    "ma3po-predator-prey": (MA3PO, "PredatorPrey-3a", ON_POLICY),
    "ma3po-fresh-hopper": (MA3PO, "MaMuJoCo-Hopper-3x1", {**ON_POLICY, "meta_samples": "fresh"}),
    "ma3po-unrolled-hopper": (
        MA3PO,
        "MaMuJoCo-Hopper-3x1",
        {**ON_POLICY, "meta_gradient": "unrolled", "meta_unroll_steps": 3},
    ),
    "ma3po-thesis-predator-prey": (MA3PO, "PredatorPrey-3a", {**ON_POLICY, **THESIS}),
    "ma3po-unshared-humanoid": (MA3PO, "MaMuJoCo-Humanoid-9_8", {**ON_POLICY, "share_parameters": False}),
    "mappo-hopper": (MAPPO, "MaMuJoCo-Hopper-3x1", ON_POLICY),
    "mappo-predator-prey": (MAPPO, "PredatorPrey-3a", ON_POLICY),
    "ippo-hopper": (
        IPPO,
        "MaMuJoCo-Hopper-3x1",
        {"n_steps": 16, "batch_size": 48, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}},
    ),
    "maddpg-predator-prey": (MADDPG, "PredatorPrey-3a", OFF_POLICY),
    "facmaddpg-hopper": (
        FacMADDPG,
        "MaMuJoCo-Hopper-3x1",
        {**OFF_POLICY, "policy_kwargs": {"net_arch": [16, 16], **SMALL_MIXER}},
    ),
    "covdn-predator-prey": (COVDN, "PredatorPrey-3a", OFF_POLICY),
    "comix-hopper": (COMIX, "MaMuJoCo-Hopper-3x1", {**OFF_POLICY, "policy_kwargs": {"net_arch": [16, 16], **SMALL_MIXER}}),
}
JOINT_STEPS = 96  # 3 rollouts of 16 steps of 2 copies; the off-policy ones train from step 32 on


def learned_parameters(name: str) -> dict[str, np.ndarray]:
    cls, env_id, kwargs = CASES[name]
    model = cls("MlpPolicy", make_ma_vec_env(env_id, n_envs=2, seed=1), seed=7, device="cpu", **kwargs)
    model.learn(JOINT_STEPS)
    return {f"{name}/{key}": value.detach().cpu().numpy() for key, value in model.policy.state_dict().items()}


@pytest.mark.skipif(not WRITE, reason="writes the golden file (SB3_MA3PO_WRITE_GOLDEN=1)")
def test_write_golden_parameters():
    arrays: dict[str, np.ndarray] = {}
    for name in CASES:
        arrays.update(learned_parameters(name))
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **arrays)


@pytest.mark.skipif(WRITE, reason="the golden file is being rewritten")
@pytest.mark.parametrize("name", list(CASES))
def test_learned_parameters_equal_the_golden_ones(name):
    golden = np.load(GOLDEN)
    expected = {key: golden[key] for key in golden.files if key.startswith(f"{name}/")}
    actual = learned_parameters(name)
    assert sorted(actual) == sorted(expected)
    for key, value in expected.items():
        error = np.linalg.norm(actual[key] - value)
        assert error <= 1e-5 * np.linalg.norm(value) + 1e-7 * np.sqrt(value.size), (key, error / np.linalg.norm(value))
