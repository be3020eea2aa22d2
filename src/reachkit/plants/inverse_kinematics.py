"""Inverse kinematics: joint angles that put the task output at given positions.

The analytic solution of the planar two-link arm (Nori-Frezza Table 1's arm);
the 4-DOF arm's analytic and a numerical inverse kinematics belong here too.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._validate import check_finite, check_shape
from .chain import Chain


def link_lengths(chain: Chain) -> tuple[float, float]:
    """(l1, l2) [m] of a planar two-link chain, from its forward kinematics at q = 0.

    Raises TypeError for a plant that is not a `Chain`, ValueError unless nq = ny = 2.
    """
    _check_two_link(chain)
    zero = jnp.zeros(2)
    elbow = np.asarray(chain.frame_pose(zero, 1)[1])
    hand = np.asarray(chain.fk(zero))
    return float(np.linalg.norm(elbow)), float(np.linalg.norm(hand - elbow))


def _check_two_link(chain: Chain) -> None:
    if not isinstance(chain, Chain):
        raise TypeError(f"chain must be a reachkit Chain, got {type(chain).__name__}")
    if chain.nq != 2 or chain.ny != 2:
        raise ValueError(
            f"a planar two-link arm is expected (nq = ny = 2), got {chain.name} with "
            f"nq = {chain.nq}, ny = {chain.ny}"
        )


def elbow_inverse_kinematics(chain: Chain, positions) -> np.ndarray:
    """Joint angles q0 (N, 2) [rad] with h(q0) = positions (N, 2) [m], elbow branch q2 > 0.

    Closed form for the planar two-link arm: cos q2 = (r^2 - l1^2 - l2^2) / (2 l1 l2),
    q1 = atan2(y, x) - atan2(l2 sin q2, l1 + l2 cos q2), with q2 in (0, pi) (the
    branch of nf-fig2's q0 = (pi/4, pi/2)).

    Raises ValueError for a wrong shape, non-finite positions, or a position outside
    the open annulus |l1 - l2| < r < l1 + l2 (outside the workspace or at its
    singular boundary).
    """
    l1, l2 = link_lengths(chain)
    positions = np.asarray(positions, dtype=float)
    check_shape("positions", positions, (None, 2))
    check_finite("positions", positions)
    r = np.linalg.norm(positions, axis=-1)
    outside = (r <= abs(l1 - l2)) | (r >= l1 + l2)
    if outside.any():
        raise ValueError(
            f"{int(outside.sum())} hand positions lie outside the open workspace annulus "
            f"{abs(l1 - l2):.3f} m < r < {l1 + l2:.3f} m of {chain.name}, e.g. "
            f"{positions[outside][0].tolist()} at r = {r[outside][0]:.3f} m"
        )
    q2 = np.arccos((r**2 - l1**2 - l2**2) / (2 * l1 * l2))
    q1 = np.arctan2(positions[:, 1], positions[:, 0]) - np.arctan2(
        l2 * np.sin(q2), l1 + l2 * np.cos(q2)
    )
    return np.stack([q1, q2], -1)
