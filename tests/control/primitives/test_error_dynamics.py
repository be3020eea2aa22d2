"""The error dynamics of feedback primitives (Nori-Frezza eq. (27), Note 7) in their
zero-order-hold form (reachkit.control.primitives.error_dynamics), against the exact
discretization by SciPy's expm, closed forms of a pulse, and the plant's own force
effect."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from reachkit import plants
from reachkit.control.optimal.lq import integrator_chain
from reachkit.control.primitives.error_dynamics import (
    force_terminal_error,
    terminal_error,
    zoh_error_map,
    zoh_spectral_radius,
)
from reachkit.control.primitives.primitive_set import ConstantGain, terminal_gain

T, DT = 0.5, 1e-3


def test_zoh_error_map_is_the_exact_discretization_of_eq_27():
    A, B = integrator_chain(2, 2)
    augmented = np.zeros((6, 6))
    augmented[:4, :4], augmented[:4, 4:] = A, B
    flow = scipy.linalg.expm(DT * augmented)
    Phi, Gamma = flow[:4, :4], flow[:4, 4:]
    G = np.random.default_rng(5).normal(0, 50, (2, 4))
    np.testing.assert_allclose(zoh_error_map(G, DT), Phi + Gamma @ G, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(zoh_error_map(np.zeros((2, 4)), DT), Phi, atol=1e-15)


def test_terminal_error_of_a_pulse_without_feedback_is_the_double_integral():
    # G = 0: y(T) = int (T - s) d(s) ds = d tau (T - t_mid), y'(T) = d tau, exact under
    # the zero-order hold for piecewise-constant d.
    steps, first, count = 500, 142, 50
    d = np.zeros((steps, 2))
    d[first : first + count] = [1.5, -0.5]
    tau, t_mid = count * DT, (first + count / 2) * DT
    eta = terminal_error(np.zeros((2, 4)), d, DT)
    expected = np.concatenate([d[first] * tau * (T - t_mid), d[first] * tau])
    np.testing.assert_allclose(eta, expected, rtol=1e-11)


def test_terminal_error_with_feedback_propagates_an_impulse_through_the_closed_loop():
    G = np.random.default_rng(6).normal(0, 10, (2, 4))
    steps, k = 40, 7
    d = np.zeros((steps, 2))
    d[k] = [2.0, 1.0]
    Gamma = np.vstack([0.5 * DT**2 * np.eye(2), DT * np.eye(2)])
    step_map = np.asarray(zoh_error_map(G, DT))
    expected = np.linalg.matrix_power(step_map, steps - k - 1) @ Gamma @ d[k]
    np.testing.assert_allclose(terminal_error(G, d, DT), expected, rtol=1e-10)
    # A per-step gain sequence equal to G gives the same.
    np.testing.assert_allclose(
        terminal_error(np.broadcast_to(G, (steps, 2, 4)), d, DT), expected, rtol=1e-12
    )


def test_the_held_gain_is_stable_below_half_the_hold_and_unstable_above():
    # The stability bound of TerminalGain's docstring: dt well below min_horizon / 2.
    held = terminal_gain(T)(T)

    def radius(dt):
        return np.max(np.abs(np.linalg.eigvals(np.asarray(zoh_error_map(held, dt)))))

    assert radius(1e-3) < 0.6
    assert radius(2e-3) < 1
    assert radius(3e-3) > 1


def test_zoh_spectral_radius_is_the_largest_eigenvalue_over_the_time_grid():
    gain = terminal_gain(T)
    times = 0.1 + DT * np.arange(30)
    by_numpy = max(
        np.abs(np.linalg.eigvals(np.asarray(zoh_error_map(gain(t), DT)))).max() for t in times
    )
    np.testing.assert_allclose(zoh_spectral_radius(gain, DT, 30, start=0.1), by_numpy, rtol=1e-12)
    # A constant gain: the same map at every step. G = 0 leaves the double integrator's
    # Jordan block, eigenvalue 1.
    np.testing.assert_allclose(zoh_spectral_radius(ConstantGain(jnp.zeros((2, 4))), DT, 3), 1.0)
    with pytest.raises(ValueError, match="steps must be"):
        zoh_spectral_radius(gain, DT, 0)


@pytest.mark.slow
def test_a_hand_force_enters_eq_27_as_the_plant_applies_it():
    # d_k = J qdd of the force alone, from the plant's own external-force effect
    # [0; M^-1 J^T F]: the same as Lambda^-1 F = J M^-1 J^T F, so the same eta(T).
    arm = plants.get("nori_frezza_arm")
    rng = np.random.default_rng(4)
    steps = 30
    q = np.stack([rng.uniform(0, np.pi / 2, steps), rng.uniform(0.7, 2.4, steps)], -1)
    forces = rng.normal(0, 3, (steps, 2))
    G = rng.normal(0, 10, (2, 4))

    def hand_acceleration(qk, fk):
        x = jnp.concatenate([qk, jnp.zeros(2)])
        return arm.output_jacobian(qk) @ arm.external_force_effect(x, fk)[2:]

    d = jax.vmap(hand_acceleration)(jnp.asarray(q), jnp.asarray(forces))
    np.testing.assert_allclose(
        force_terminal_error(arm, jnp.asarray(q), jnp.asarray(forces), G, DT),
        terminal_error(G, d, DT),
        rtol=1e-12,
    )
    with pytest.raises(ValueError, match="forces"):
        force_terminal_error(arm, jnp.asarray(q), jnp.asarray(forces[:-1]), G, DT)
    with pytest.raises(TypeError, match="mechanical"):
        force_terminal_error(plants.double_integrator(2), jnp.asarray(q), forces, G, DT)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: zoh_error_map(np.zeros((2, 3)), DT), "gain must be"),
        (lambda: zoh_error_map(np.zeros((2, 4)), 0.0), "dt must be"),
        (lambda: terminal_error(np.zeros((2, 4)), np.zeros(5), DT), "disturbances must be"),
        (lambda: terminal_error(np.zeros((3, 2, 4)), np.zeros((5, 2)), DT), "gains must be"),
    ],
)
def test_error_dynamics_refuse_wrong_shapes(call, message):
    with pytest.raises(ValueError, match=message):
        call()
