"""`inertia_scaled_gains`: the closed form on the Nori-Frezza arm, whose mass matrix is
computed here from its Table 1 parameters, and the frozen 1-DOF loop's roots."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.baselines.pd import inertia_scaled_gains
from reachkit.plants import get

ARM = get("nori_frezza_arm")
gains = jax.jit(inertia_scaled_gains)  # one compile for every (omega, zeta)
EPS = float(np.finfo(float).eps)
Q0 = np.array([0.3, 1.5])
# Table 1: masses [kg], centres of mass [m], inertias about them [kg m^2], l1 [m].
M1, M2, C1, C2, I1, I2, L1 = 1.93, 1.52, 0.165, 0.19, 0.0141, 0.0188, 0.33


def mass_diagonal(q2: float) -> np.ndarray:
    """M11, M22 of the planar 2-link arm (textbook Lagrangian, independent of the model)."""
    m11 = I1 + I2 + M1 * C1**2 + M2 * (L1**2 + C2**2 + 2 * L1 * C2 * np.cos(q2))
    return np.array([m11, I2 + M2 * C2**2])


@pytest.mark.parametrize(("omega", "zeta"), [(40.0, 1.0), (10.0, 0.3)])
def test_gains_are_the_closed_form_on_the_mass_diagonal(omega, zeta):
    kp, kd = gains(ARM, Q0, omega, zeta)
    inertia = mass_diagonal(Q0[1])
    # M's entries are sums of a few products: relative round-off below 16 eps.
    np.testing.assert_allclose(kp, inertia * omega**2, rtol=16 * EPS)
    np.testing.assert_allclose(kd, 2 * zeta * omega * inertia, rtol=16 * EPS)


def test_each_frozen_joint_loop_has_the_chosen_frequency_and_damping():
    """M_ii s^2 + kd_i s + kp_i = 0 (NumPy's roots): |s| = omega, -Re s / |s| = zeta."""
    omega, zeta = 10.0, 0.3
    kp, kd = gains(ARM, Q0, omega, zeta)
    for inertia, p, d in zip(mass_diagonal(Q0[1]), np.asarray(kp), np.asarray(kd), strict=True):
        roots = np.roots([inertia, d, p])
        # roots of a well-conditioned quadratic (distinct, complex): round-off ~ eps
        np.testing.assert_allclose(np.abs(roots), omega, rtol=1e-12)
        np.testing.assert_allclose(-roots.real / np.abs(roots), zeta, rtol=1e-12)


@pytest.mark.parametrize(
    ("args", "error", "message"),
    [
        ((object(), Q0, 1.0, 1.0), TypeError, "AbstractMechanicalPlant"),
        ((ARM, np.zeros(3), 1.0, 1.0), ValueError, "q0 must have shape"),
        ((ARM, np.array([np.nan, 0.0]), 1.0, 1.0), ValueError, "q0 must be finite"),
        ((ARM, Q0, 0.0, 1.0), ValueError, "omega must be positive"),
        ((ARM, Q0, jnp.ones(2), 1.0), ValueError, "omega must be a scalar"),
        ((ARM, Q0, 1.0, -0.1), ValueError, "zeta must be >= 0"),
        ((ARM, Q0, 1.0, np.inf), ValueError, "zeta must be finite"),
    ],
)
def test_invalid_inputs_raise(args, error, message):
    with pytest.raises(error, match=message):
        inertia_scaled_gains(*args)
