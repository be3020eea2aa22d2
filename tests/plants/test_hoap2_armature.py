"""hoap2_arm(armature): the shoulder rotor adds armature to M's SFE and SAA diagonal,
changes nothing else, and makes M regular at the SAA = -90 deg gimbal configuration."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from reachkit import plants

ARMATURE = 2e-4  # kg m^2


GIMBAL = np.deg2rad([30.0, -90.0, 10.0, -60.0])  # SAA = -90 deg: SFE and SHR aligned


@jax.jit
def _terms(arm, q, qd):
    """M, g, fk and bias of `arm` at a batch of states (one compile for both arms)."""
    return jax.vmap(lambda q, qd: (arm.mass_matrix(q), arm.gravity(q), arm.fk(q),
                                   arm.bias(q, qd)))(q, qd)  # fmt: skip


@pytest.fixture(scope="module")
def terms():
    """Both arms' terms at 5 random states and, last, the gimbal configuration at rest."""
    rigid, rotor = plants.get("hoap2_arm"), plants.get("hoap2_arm", armature=ARMATURE)
    rng = np.random.default_rng(0)
    q = rng.uniform(np.asarray(rigid.lower), np.asarray(rigid.upper), size=(6, 4))
    qd = rng.normal(size=(6, 4))
    q[-1], qd[-1] = GIMBAL, 0.0
    return _terms(rigid, q, qd), _terms(rotor, q, qd)


def test_armature_adds_to_the_sfe_and_saa_diagonal_only(terms):
    (m0, g0, x0, b0), (m1, g1, x1, b1) = terms
    expected = np.broadcast_to(np.diag([ARMATURE, ARMATURE, 0, 0]), m0.shape)
    np.testing.assert_allclose(np.asarray(m1 - m0), expected, atol=1e-15)
    np.testing.assert_allclose(g1, g0, atol=1e-15)
    np.testing.assert_allclose(x1, x0, atol=0)
    # The rotor's inertia is isotropic about a fixed point: its kinetic energy
    # armature (qd_SFE^2 + qd_SAA^2) / 2 has a constant metric, so no velocity torque.
    np.testing.assert_allclose(b1, b0, atol=1e-14)


def test_mass_matrix_regular_at_the_gimbal_configuration_only_with_armature(terms):
    (m0, *_), (m1, *_) = terms
    assert np.linalg.eigvalsh(np.asarray(m0[-1]))[0] < 1e-15
    # The rigid null vector moves SFE and SHR against each other; the rotor adds
    # armature v_SFE^2 / |v|^2 > 0 to its Rayleigh quotient: M becomes regular.
    assert np.linalg.eigvalsh(np.asarray(m1[-1]))[0] > 0.1 * ARMATURE


@pytest.mark.parametrize("armature", [-1e-4, np.inf, np.nan, [1e-4, 1e-4]])
def test_invalid_armature_raises(armature):
    with pytest.raises(ValueError, match="armature"):
        plants.get("hoap2_arm", armature=armature)
