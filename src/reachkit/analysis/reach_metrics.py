"""Reach metrics of a sampled trajectory: when it reaches its target and stays there."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .._validate import check_finite, check_positive, check_shape


def time_to_reach(
    positions: ArrayLike, target: ArrayLike, dt: ArrayLike, tolerance: ArrayLike
) -> Array:
    """The first sample time t_k = k dt [s] from which |y_j - y*| <= tolerance for every
    j >= k: the time the trajectory enters the tolerance ball for good.

    Args:
        positions: (steps+1, d) samples y_0 .. y_N of the output (time leading), y_k at
            t = k dt.
        target: (d,) the target y*, in the units of `positions`.
        dt: sample period [s] > 0.
        tolerance: radius of the ball [units of `positions`] > 0.

    Returns:
        A scalar [s]: 0 when every sample is inside, inf when the last one is outside
        (not reached within the record). Jittable and vmappable through the private
        kernel; the public function validates shapes, finiteness and signs.
    """
    shape = np.shape(positions)
    if len(shape) != 2 or shape[0] < 1:
        raise ValueError(f"positions must have shape (steps+1, d) with time leading, got {shape}")
    check_finite("positions", positions)
    check_shape("target", target, (shape[1],))
    check_finite("target", target)
    for name, value in (("dt", dt), ("tolerance", tolerance)):
        if np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
        check_positive(name, value)
    return _time_to_reach(
        jnp.asarray(positions, float), jnp.asarray(target, float), jnp.asarray(dt, float),
        jnp.asarray(tolerance, float),
    )  # fmt: skip


@jax.jit
def _time_to_reach(positions: Array, target: Array, dt: Array, tolerance: Array) -> Array:
    outside = jnp.linalg.norm(positions - target, axis=-1) > tolerance
    k = jnp.arange(outside.shape[0])
    last_outside = jnp.max(jnp.where(outside, k, -1))
    return jnp.where(outside[-1], jnp.inf, (last_outside + 1) * dt)
