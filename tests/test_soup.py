"""Weight soups: the ends of the sweep are the two networks, the middle is their layer-wise mix."""
from __future__ import annotations

import numpy as np
import pytest

from forgeplus_control.errors import PolicyError
from forgeplus_control.features import ACT_DIM, OBS_DIM
from forgeplus_control.model import MlpPolicy
from forgeplus_train.soup import soup


def _net(seed: int, hidden: int = 12) -> MlpPolicy:
    rng = np.random.default_rng(seed)
    layers = [(rng.normal(0, 0.3, (hidden, OBS_DIM)), rng.normal(0, 0.1, hidden)),
              (rng.normal(0, 0.3, (ACT_DIM, hidden)), rng.normal(0, 0.1, ACT_DIM))]
    # different standardizations, as two rounds of one training have
    return MlpPolicy.from_layers(layers, rng.normal(0, 1, OBS_DIM), rng.uniform(0.5, 2, OBS_DIM),
                                 rng.normal(0, 1e-3, 7), rng.uniform(1e-4, 1e-3, 7), {"gripper": "franka_hand"})


def test_the_ends_of_a_soup_are_its_two_networks():
    a, b = _net(1), _net(2)
    x = np.random.default_rng(3).normal(size=(20, OBS_DIM)) * a.obs_std + a.obs_mean
    pure_a, pure_b = soup(a, b, 1.0), soup(a, b, 0.0)
    assert np.allclose([pure_a(v) for v in x], [a(v) for v in x], rtol=1e-9, atol=1e-12)  # a, restandardized
    assert all(np.array_equal(p(v), b(v)) for v in x for p in (pure_b,))  # b itself
    assert np.array_equal(pure_a.obs_mean, b.obs_mean) and pure_a.meta["soup"]["alpha"] == 1.0


def test_a_soup_mixes_every_layer_in_one_standardization():
    a, b = _net(1), _net(2)
    folded = a.restandardized(b.obs_mean, b.obs_std, b.act_mean, b.act_std)
    mixed = soup(a, b, 0.15)
    for wm, wa, wb in zip(mixed.weights + mixed.biases, folded.weights + folded.biases, b.weights + b.biases):
        assert np.allclose(wm, 0.15 * wa + 0.85 * wb)
    assert "weight soup 0.15" in mixed.meta["trained"]
    with pytest.raises(PolicyError, match="same layers"):
        soup(_net(1, hidden=8), b, 0.5)
    with pytest.raises(PolicyError, match=r"alpha is in \[0, 1\]"):
        soup(a, b, 1.5)
