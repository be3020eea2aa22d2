"""Activation-map measures (reachkit.analysis.muscle_activity) and the effort matrix of
eq. (60), on closed-form inputs."""

from __future__ import annotations

import numpy as np
import pytest

from reachkit import plants
from reachkit.analysis import brake_fraction, map_similarity
from reachkit.plants.muscle import effort

ARM = plants.get("muscle_arm")
DT = 1e-3


def test_effort_is_proportional_to_pcsa():
    R = np.asarray(effort(ARM, 2e-4))
    pcsa = np.asarray(ARM.params.pcsa)
    np.testing.assert_allclose(np.diag(R), 2e-4 * pcsa / pcsa.mean(), rtol=1e-15)
    np.testing.assert_array_equal(R - np.diag(np.diag(R)), 0.0)


def test_map_similarity_is_the_per_muscle_correlation():
    rng = np.random.default_rng(1)
    maps = rng.uniform(size=(4, 50, 6))
    other = maps + 0.3 * rng.normal(size=maps.shape)
    expected = [np.corrcoef(maps[..., k].ravel(), other[..., k].ravel())[0, 1] for k in range(6)]
    np.testing.assert_allclose(map_similarity(maps, other), expected, rtol=1e-12)
    np.testing.assert_allclose(map_similarity(maps, 2 * maps + 1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(map_similarity(maps, -maps), -1.0, rtol=1e-12)
    constant = maps.copy()
    constant[..., 3] = 0.5
    assert np.isnan(map_similarity(constant, maps)[3])


def test_brake_fraction_finds_the_burst_then_the_brake():
    """EF bursts at 0.1 s, its antagonist EX at 0.3 s: a brake; swapped times: none."""
    t = np.arange(500) * DT
    controls = np.zeros((2, 500, 6))
    controls[:, :, 0] = np.exp(-(((t - 0.1) / 0.03) ** 2))  # EF
    controls[:, :, 1] = 0.5 * np.exp(-(((t - 0.3) / 0.03) ** 2))  # EX
    assert brake_fraction(controls, DT, 0.2) == 1.0
    controls[1, :, 1] = 0.5 * np.exp(-(((t - 0.05) / 0.03) ** 2))  # EX before EF
    assert brake_fraction(controls, DT, 0.2) == 0.5


def test_inputs_are_validated():
    with pytest.raises(ValueError, match="one shape"):
        map_similarity(np.zeros((2, 3, 6)), np.zeros((2, 4, 6)))
    with pytest.raises(ValueError, match="activations"):
        brake_fraction(np.zeros((2, 3, 5)), DT, 0.001)
    with pytest.raises(ValueError, match="burst"):
        brake_fraction(np.zeros((2, 3, 6)), DT, 1.0)
