"""SB3's policy-only save (``model.policy.save`` / ``PolicyClass.load``) for every algorithm of the package."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_ma3po import COMIX, COVDN, IPPO, MA3PO, MADDPG, MAPPO, FacMADDPG

ON_POLICY = {"n_steps": 16, "batch_size": 32}
OFF_POLICY = {"learning_starts": 0, "batch_size": 16, "train_freq": 8}


@pytest.mark.parametrize("cls", [MA3PO, MAPPO, IPPO, MADDPG, FacMADDPG, COVDN, COMIX])
def test_a_saved_policy_loads_with_its_class_and_acts_the_same(cls, tmp_path, hopper):
    kwargs = ON_POLICY if cls in (MA3PO, MAPPO, IPPO) else OFF_POLICY
    model = cls("MlpPolicy", hopper, seed=0, device="cpu", **kwargs)
    model.learn(32)
    model.policy.save(tmp_path / "policy.pth")
    loaded = type(model.policy).load(tmp_path / "policy.pth", device="cpu")
    for (name, a), (_, b) in zip(model.policy.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert th.equal(a, b), name
    obs = hopper.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
