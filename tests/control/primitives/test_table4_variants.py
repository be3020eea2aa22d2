"""Table 4's construction in the variants of section 4.1, Note 7 and section 8's
Fig. 3 (reachkit.control.primitives.primitive_set): feedforward only, Note 7's
time-varying gain, and the sets whose first primitive converges to a chosen point."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control.primitives.primitive_set import (
    TABLE4_CONVERGENCE_POINTS,
    TABLE4_GAIN,
    ConstantGain,
    TerminalGain,
    feedforward_primitives,
    spinal_primitive_sets,
    table4_primitives,
    terminal_gain,
)

T = 0.5


def test_note7_gain_is_the_double_integrators_terminal_feedback_held_near_T():
    gain = terminal_gain(T)
    for t in (0.0, 0.1, 0.3, 0.49):
        tau = T - t
        expected = -np.hstack([6 / tau**2 * np.eye(2), 4 / tau * np.eye(2)])
        np.testing.assert_allclose(gain(t), expected, rtol=1e-8)
    # Held at its value at T - 0.01 T over the last 5 ms.
    np.testing.assert_allclose(gain(T), gain(T - 0.005), rtol=1e-12)


def test_feedforward_primitives_are_table4s_without_feedback():
    # Same points, combinators and feedforward zeta^k as Table 4's set; no feedback, so
    # phi^k = zeta^k whatever the state.
    ff, table4 = feedforward_primitives(T), table4_primitives(T)
    assert ff.feedback is None
    np.testing.assert_array_equal(ff.convergence_points, TABLE4_CONVERGENCE_POINTS)
    z0, z, t = jnp.array([0.1, 0.4, 0.0, 0.0]), jnp.array([0.2, 0.3, 0.5, -0.1]), 0.2
    np.testing.assert_array_equal(ff.primitives(z0, z, t), table4.feedforward(z0, t))
    np.testing.assert_array_equal(ff.combinators(z0[:2]), table4.combinators(z0[:2]))


def test_spinal_sets_converge_to_the_point_and_their_first_row_ignores_the_padding():
    y_c = np.array([0.0, 0.45])
    sets = spinal_primitive_sets(y_c, T)
    assert isinstance(sets["constant"].feedback, ConstantGain)
    assert isinstance(sets["terminal"].feedback, TerminalGain)
    np.testing.assert_array_equal(sets["constant"].feedback(0.0), TABLE4_GAIN)
    z0 = jnp.array([0.1, 0.4, 0.0, 0.0])
    for primitive_set in sets.values():
        # The nominal state of primitive 0 at T is its convergence point at rest.
        np.testing.assert_allclose(primitive_set.nominal(z0, T)[0], [*y_c, 0.0, 0.0], atol=1e-12)
    # Another spacing moves the padding points but not primitive 0 (eq. (26) per row).
    z = jnp.array([0.12, 0.41, 0.1, 0.0])
    wide = spinal_primitive_sets(y_c, T, spacing=0.3)
    for gain, primitive_set in sets.items():
        np.testing.assert_allclose(
            wide[gain].primitives(z0, z, 0.3)[0],
            primitive_set.primitives(z0, z, 0.3)[0],
            rtol=1e-12,
        )
    with pytest.raises(ValueError, match="convergence_point"):
        spinal_primitive_sets((0.0, 0.45, 0.0), T)
    with pytest.raises(ValueError, match="convergence_point"):
        spinal_primitive_sets((np.nan, 0.45), T)
