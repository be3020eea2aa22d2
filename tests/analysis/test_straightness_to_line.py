"""`straightness(..., to="line")`: the lateral deviation from the line through the end
points, against closed forms and the segment variant."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reachkit  # noqa: F401  (enables float64)
from reachkit.analysis import straightness

EPS = float(np.finfo(float).eps)


def test_an_overshoot_along_the_line_counts_for_the_segment_only():
    """A straight reach that goes 3% past its end and comes back: 0.03 from the
    segment, 0 from the line."""
    along = np.concatenate([np.linspace(0.0, 1.03, 50), np.linspace(1.03, 1.0, 10)])
    path = np.stack([along, 2 * along, -along], axis=1) * 0.1  # chord |(0.1, 0.2, -0.1)|
    assert float(straightness(path)) == pytest.approx(0.03, rel=1e-12)
    assert float(straightness(path, to="line")) < 10 * EPS


def test_circular_arc_has_the_sagitta_over_the_chord():
    """An arc of radius r and half-angle phi: sagitta r (1 - cos phi), chord 2 r sin phi,
    to the line and (the arc lies over the chord) to the segment."""
    radius, phi = 0.3, 0.4
    angle = np.linspace(-phi, phi, 4001)  # odd count: the apex is a sample
    path = radius * np.stack([np.sin(angle), np.cos(angle)], axis=1)
    expected = (1 - np.cos(phi)) / (2 * np.sin(phi))
    for to in ("line", "segment"):
        assert float(straightness(path, to=to)) == pytest.approx(expected, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(arrays(float, (6, 3), elements=st.floats(-1.0, 1.0, allow_subnormal=False)))
def test_the_line_deviation_never_exceeds_the_segment_deviation(path):
    line, segment = float(straightness(path, to="line")), float(straightness(path))
    assert line <= segment * (1 + 1e-12) or np.isinf(segment)


def test_an_unknown_reference_raises():
    with pytest.raises(ValueError, match="'segment' or 'line'"):
        straightness(np.zeros((3, 2)), to="chord")
