"""The angle convention of Hersch-Billard's Table 1 for the 4-DOF HOAP-2 arm.

`hoap2_arm` (models.py) uses a public simulator's convention: SFE about y, SAA about
z, SHR about x, EB about y, the arm along +x (forward) at q = 0. In it the seed's
lower limits SFE -90 and SAA -180 deg together hang the arm straight down, so no
reach "from behind the neck to the front" (section 5.4) can approach all four lower
limits of Table 1. The authors' controller used its own convention (sign flips and
offsets against the robot's). We read Table 1 in the convention

    theta = sign * (q - offset),  sign = (1, -1, 1, 1),  offset = (0, -pi, 0, 0),

i.e. theta_SAA = -pi - q_SAA and the other joints unchanged: the one sign/offset map
that keeps hoap2_arm's joint box and its range per joint, keeps the seed's lower
values as the lower limits, and puts the corner SFE = -90, SAA = -180 deg at the arm
raised straight up (q_SFE = -90 deg, q_SAA = 0: the upper arm along +z). At that
corner SHR = -90 deg turns the forearm toward the midline and EB = -115 deg (full
flexion) folds it behind the head: the corner of Table 1's lower limits is the hand
behind the neck. In hoap2_arm's terms, Table 1's SAA lower boundary -180 deg is
q_SAA's upper limit 0 deg (no abduction from the raised arm); the other three
boundaries are hoap2_arm's own lower limits.

The map is an offset and a sign per joint, so it preserves everything the
multi-referential controller uses: the joint box (as a set), eq. (28)'s modulation
(symmetric under s -> 1 - s), Euclidean distances in joint space (section 3.4) and
the coherence projection. A controller on hoap2_arm is therefore the same controller
in Table 1's convention; only reported angles are mapped. Angles in radians.
"""

from __future__ import annotations

import numpy as np
from jax.typing import ArrayLike

from .._validate import check_finite

#: Per-joint sign of the map theta = sign * (q - offset) (SFE, SAA, SHR, EB).
TABLE1_SIGN = np.array([1.0, -1.0, 1.0, 1.0])

#: Per-joint offset [rad] of the map theta = sign * (q - offset).
TABLE1_OFFSET = np.array([0.0, -np.pi, 0.0, 0.0])


def to_table1(q: ArrayLike) -> np.ndarray:
    """hoap2_arm joint angles q (..., 4) [rad] in Table 1's convention (..., 4) [rad]:
    theta = sign * (q - offset). Raises ValueError for a last axis other than 4 or
    non-finite values."""
    q = _angles("q", q)
    return TABLE1_SIGN * (q - TABLE1_OFFSET)


def from_table1(theta: ArrayLike) -> np.ndarray:
    """Table 1 joint angles theta (..., 4) [rad] as hoap2_arm angles (..., 4) [rad]:
    q = offset + sign * theta (the inverse of `to_table1`)."""
    theta = _angles("theta", theta)
    return TABLE1_OFFSET + TABLE1_SIGN * theta


def table1_limits(lower: ArrayLike, upper: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The joint box [lower, upper] (4,) [rad] of hoap2_arm in Table 1's convention:
    (lower (4,), upper (4,)) [rad], the mapped box sorted per joint (a sign flip swaps
    the ends)."""
    ends = np.stack([to_table1(lower), to_table1(upper)])
    return ends.min(axis=0), ends.max(axis=0)


def _angles(name: str, value: ArrayLike) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.ndim == 0 or value.shape[-1] != 4:
        raise ValueError(f"{name} must have shape (..., 4) (SFE, SAA, SHR, EB), got {value.shape}")
    check_finite(name, value)
    return value
