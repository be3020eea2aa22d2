"""Kinematic quality of a posture or a joint trajectory: joint-limit margin, conditioning.

Pure ``jax.numpy`` functions: they jit, and a batch is ``jax.vmap(fn)``. Each public
function checks its arguments (shapes at trace time, values such as lower <= upper
only when they are concrete) and then calls a jitted private core.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from reachkit._validate import check_finite, check_limits, check_shape, is_concrete

__all__ = ["jacobian_condition", "joint_limit_margin"]


def joint_limit_margin(q: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> Array:
    """Smallest normalised distance to a joint limit over the joints and the trajectory.

    For joint i, ``min(q_i - lower_i, upper_i - q_i) / (upper_i - lower_i)``: 0 at a
    limit, 0.5 in the middle of the range, negative outside the limits. A joint with
    an infinite limit (one-sided or unlimited) or a zero range has no finite range to
    normalise by; its margin is ``+inf`` strictly inside its limits, 0 at a finite
    limit and ``-inf`` outside.

    Args:
        q: ``(n,)`` posture or ``(steps+1, n)`` joint trajectory, in rad (revolute)
            or m (prismatic).
        lower: ``(n,)`` lower limits, may be ``-inf``.
        upper: ``(n,)`` upper limits, may be ``+inf``; ``lower <= upper``.

    Returns:
        Dimensionless scalar, the minimum over time and joints.
    """
    shape = np.shape(q)
    if len(shape) not in (1, 2):
        raise ValueError(f"q must have shape (n,) or (steps+1, n), got {shape}")
    check_shape("lower", lower, (shape[-1],))
    check_shape("upper", upper, (shape[-1],))
    check_finite("q", q)
    if is_concrete(lower, upper) and np.any(np.isnan(lower) | np.isnan(upper)):
        raise ValueError(f"joint limits must not be NaN, got lower {lower} and upper {upper}")
    check_limits(lower, upper)
    return _joint_limit_margin(*(jnp.asarray(a, dtype=float) for a in (q, lower, upper)))


@jax.jit
def _joint_limit_margin(q: Array, lower: Array, upper: Array) -> Array:
    distance = jnp.minimum(q - lower, upper - q)
    span = upper - lower
    finite = jnp.isfinite(span) & (span > 0)
    normalised = distance / jnp.where(finite, span, 1.0)
    unnormalised = jnp.where(distance > 0, jnp.inf, jnp.where(distance < 0, -jnp.inf, 0.0))
    return jnp.min(jnp.where(finite, normalised, unnormalised))


def jacobian_condition(jacobian: ArrayLike) -> Array:
    """Condition number ``sigma_max / sigma_min`` of an ``(m, n)`` Jacobian, ``m <= n``.

    The ratio of the largest to the smallest of its m singular values, as
    ``numpy.linalg.cond``: 1 for orthonormal rows, ``inf`` when the smallest singular
    value is exactly zero (in floating point a singular posture usually gives a
    huge finite value instead).

    Args:
        jacobian: ``(m, n)`` task Jacobian ``dy/dq`` of a square or redundant limb.

    Returns:
        Dimensionless scalar >= 1, or ``inf``.
    """
    shape = np.shape(jacobian)
    if len(shape) != 2 or not 1 <= shape[0] <= shape[1]:
        raise ValueError(
            f"jacobian must have shape (m, n) with 1 <= m <= n (task dimension at most "
            f"the number of joints), got {shape}"
        )
    check_finite("jacobian", jacobian)
    return _jacobian_condition(jnp.asarray(jacobian, dtype=float))


@jax.jit
def _jacobian_condition(jacobian: Array) -> Array:
    singular_values = jnp.linalg.svd(jacobian, compute_uv=False)
    largest, smallest = singular_values[0], singular_values[-1]
    return jnp.where(smallest > 0, largest / jnp.where(smallest > 0, smallest, 1.0), jnp.inf)
