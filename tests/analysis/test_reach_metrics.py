"""time_to_reach: closed forms (an exponential approach, a late excursion) and errors."""

from __future__ import annotations

import numpy as np
import pytest

from reachkit.analysis.reach_metrics import time_to_reach


def test_exponential_approach_enters_the_ball_at_the_closed_form_time():
    """y(t) = d exp(-t / c) reaches |y| <= tol first at t* = c log(d / tol); sampled at dt
    the answer is the first sample time >= t*, i.e. ceil(t* / dt) dt."""
    dt, c, d, tol = 1e-3, 0.2, 0.1, 1e-3
    t = dt * np.arange(2001)
    positions = np.stack([d * np.exp(-t / c), np.zeros_like(t)], axis=1)
    expected = np.ceil(c * np.log(d / tol) / dt) * dt
    assert float(time_to_reach(positions, np.zeros(2), dt, tol)) == pytest.approx(expected)


def test_a_late_excursion_counts_and_an_unreached_target_is_inf():
    positions = np.zeros((10, 1))
    positions[6] = 1.0  # leaves the ball at sample 6, back at 7
    assert float(time_to_reach(positions, np.zeros(1), 0.5, 0.1)) == pytest.approx(3.5)
    assert float(time_to_reach(np.zeros((4, 1)), np.zeros(1), 0.5, 0.1)) == 0.0
    positions[-1] = 1.0
    assert np.isinf(time_to_reach(positions, np.zeros(1), 0.5, 0.1))


@pytest.mark.parametrize(
    "positions, target, dt, tolerance, match",
    [
        (np.zeros(3), np.zeros(3), 0.1, 0.1, "positions"),
        (np.zeros((3, 2)), np.zeros(3), 0.1, 0.1, "target"),
        (np.zeros((3, 2)), np.zeros(2), -0.1, 0.1, "dt"),
        (np.zeros((3, 2)), np.zeros(2), 0.1, 0.0, "tolerance"),
        (np.full((3, 2), np.nan), np.zeros(2), 0.1, 0.1, "positions"),
    ],
)
def test_invalid_inputs_raise(positions, target, dt, tolerance, match):
    with pytest.raises(ValueError, match=match):
        time_to_reach(positions, target, dt, tolerance)
