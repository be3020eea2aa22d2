"""Metrics of one trajectory over time: accuracy, effort, path shape, smoothness.

Time leads a trajectory: positions (task outputs y, e.g. hand positions in m, or
joint angles in rad) are sampled at ``t_k = k dt`` with shape ``(steps+1, d)``;
controls are held constant over each step (zero-order hold) with shape
``(steps, nu)``. Every function is pure ``jax.numpy``: it jits, and a batch of
trajectories is ``jax.vmap(fn)``. Each public function checks its arguments (shapes
at trace time, values such as dt > 0 only when they are concrete) and then calls a
jitted private core, so that eager calls compile once per shape.

Norms go through `_norm`, whose gradient at zero is zero rather than NaN, so the
metrics can be differentiated through paths with stationary segments (a hand at
rest before and after a reach).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from reachkit._validate import check_finite, check_positive, check_shape, is_concrete

__all__ = [
    "VelocityProfile",
    "control_energy",
    "endpoint_error",
    "integrated_squared_jerk",
    "path_length",
    "straightness",
    "tangential_velocity",
    "velocity_profile",
]


def _norm(x: Array) -> Array:
    """Euclidean norm over the last axis, with a zero (not NaN) gradient at zero."""
    squared = jnp.sum(x**2, axis=-1)
    nonzero = squared > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, squared, 1.0)), 0.0)


def _check_positions(positions: ArrayLike, min_points: int) -> Array:
    """Return positions as an array after checking it is (steps+1, d) with enough samples."""
    shape = np.shape(positions)
    if len(shape) != 2:
        raise ValueError(f"positions must have shape (steps+1, d) with time leading, got {shape}")
    if shape[0] < min_points:
        raise ValueError(f"positions needs at least {min_points} samples, got {shape[0]}")
    check_finite("positions", positions)
    return jnp.asarray(positions, dtype=float)


def _check_dt(dt: ArrayLike) -> Array:
    """Return dt as an array after checking it is a positive scalar (when concrete)."""
    if np.ndim(dt) != 0:
        raise ValueError(f"dt must be a scalar time step in s, got shape {np.shape(dt)}")
    check_positive("dt", dt)
    return jnp.asarray(dt, dtype=float)


def endpoint_error(positions: ArrayLike, target: ArrayLike) -> Array:
    """Distance from the final position to the target, ``|y_N - y*|``.

    Args:
        positions: ``(steps+1, d)`` trajectory of the output y.
        target: ``(d,)`` target output, same units as ``positions``.

    Returns:
        Scalar error in the units of ``positions`` (m for hand positions).
    """
    positions = _check_positions(positions, 1)
    check_shape("target", target, (positions.shape[1],))
    check_finite("target", target)
    return _endpoint_error(positions, jnp.asarray(target, dtype=float))


@jax.jit
def _endpoint_error(positions: Array, target: Array) -> Array:
    return _norm(positions[-1] - target)


def control_energy(controls: ArrayLike, dt: ArrayLike) -> Array:
    """Control energy ``integral of |u(t)|^2 dt`` over the movement.

    Exact for zero-order-hold controls: ``sum_k |u_k|^2 dt``.

    Args:
        controls: ``(steps, nu)`` controls, ``u_k`` held on ``[k dt, (k+1) dt)``.
        dt: step length in s, > 0.

    Returns:
        Scalar energy in (units of u)^2 s, e.g. N^2 m^2 s for torques.
    """
    shape = np.shape(controls)
    if len(shape) != 2:
        raise ValueError(f"controls must have shape (steps, nu) with time leading, got {shape}")
    check_finite("controls", controls)
    return _control_energy(jnp.asarray(controls, dtype=float), _check_dt(dt))


@jax.jit
def _control_energy(controls: Array, dt: Array) -> Array:
    return jnp.sum(controls**2) * dt


def path_length(positions: ArrayLike) -> Array:
    """Length of the polygonal path through the samples, ``sum_k |y_{k+1} - y_k|``.

    Args:
        positions: ``(steps+1, d)`` trajectory.

    Returns:
        Scalar length in the units of ``positions``.
    """
    return _path_length(_check_positions(positions, 1))


@jax.jit
def _path_length(positions: Array) -> Array:
    return jnp.sum(_norm(jnp.diff(positions, axis=0)))


def straightness(positions: ArrayLike, *, to: str = "segment") -> Array:
    """Largest deviation from the straight segment, relative to the segment's length.

    ``max_k dist(y_k, [y_0, y_N]) / |y_N - y_0|``, the distance being to the closed
    segment between the first and last samples (``to="segment"``), or to the
    infinite line through them (``to="line"``: the lateral deviation only, blind to
    an overshoot along the line past either end). 0 for a straight path, 0.5 for a
    semicircle. Invariant under rotation, translation and scaling of the path. A
    path that ends where it started has no segment: the result is ``inf``, or 0 if
    the path never moved.

    Args:
        positions: ``(steps+1, d)`` trajectory.
        to: ``"segment"`` or ``"line"``.

    Returns:
        Dimensionless scalar >= 0.
    """
    if to not in ("segment", "line"):
        raise ValueError(f"to must be 'segment' or 'line', got {to!r}")
    return _straightness(_check_positions(positions, 1), to == "segment")


@functools.partial(jax.jit, static_argnums=1)
def _straightness(positions: Array, segment: bool) -> Array:
    start, chord = positions[0], positions[-1] - positions[0]
    length_squared = jnp.sum(chord**2)
    has_chord = length_squared > 0
    safe_length_squared = jnp.where(has_chord, length_squared, 1.0)
    along = (positions - start) @ chord / safe_length_squared
    along = jnp.clip(along, 0.0, 1.0) if segment else along
    deviation = jnp.max(_norm(positions - start - along[:, None] * chord))
    ratio = deviation / jnp.sqrt(safe_length_squared)
    return jnp.where(has_chord, ratio, jnp.where(deviation > 0, jnp.inf, 0.0))


def tangential_velocity(positions: ArrayLike, dt: ArrayLike) -> Array:
    """Speed ``|dy/dt|`` at every sample, by second-order finite differences.

    Central differences inside, one-sided second-order differences at both ends
    (``numpy.gradient(positions, dt, axis=0, edge_order=2)``), then the norm.

    Args:
        positions: ``(steps+1, d)`` trajectory, at least 3 samples.
        dt: sampling step in s, > 0.

    Returns:
        ``(steps+1,)`` speed in (units of positions)/s, e.g. m/s.
    """
    return _tangential_velocity(_check_positions(positions, 3), _check_dt(dt))


@jax.jit
def _tangential_velocity(positions: Array, dt: Array) -> Array:
    first = -1.5 * positions[0] + 2.0 * positions[1] - 0.5 * positions[2]
    inside = 0.5 * (positions[2:] - positions[:-2])
    last = 1.5 * positions[-1] - 2.0 * positions[-2] + 0.5 * positions[-3]
    velocity = jnp.concatenate([first[None], inside, last[None]]) / dt
    return _norm(velocity)


class VelocityProfile(NamedTuple):
    """Shape of a speed profile; every field is an array (a batch under ``vmap``).

    Attributes:
        peak_count: number of peaks of prominence above ``threshold * peak_speed``
            (int; see `velocity_profile`).
        peak_time: time of the largest sample, in s from the first sample.
        peak_speed: largest speed, in the units of the profile.
        symmetry: ``peak_time / T``, with ``T = steps dt`` the duration; 0.5 for a
            symmetric bell, < 0.5 when the peak comes early.
        asymmetry: ``|s(t) - s(T - t)| / |s|`` over the samples; 0 for a
            mirror-symmetric profile.

    A profile that is zero throughout has no peak; its time, symmetry and asymmetry
    are 0.
    """

    peak_count: Array
    peak_time: Array
    peak_speed: Array
    symmetry: Array
    asymmetry: Array


def _zigzag_step(carry: tuple, value: Array) -> tuple:
    """One sample of the hysteresis scan of `_count_peaks`; the carry holds the prominence."""
    rising, extreme, count, prominence = carry
    extreme = jnp.where(rising, jnp.minimum(extreme, value), jnp.maximum(extreme, value))
    rose = rising & (value - extreme > prominence)
    fell = ~rising & (extreme - value > prominence)
    switched = rose | fell
    return (rising ^ switched, jnp.where(switched, value, extreme), count + fell, prominence), None


def _count_peaks(signal: Array, prominence: Array) -> Array:
    """Number of maxima of `signal` whose rise before and fall after both exceed `prominence`.

    A hysteresis (zigzag) scan: while rising, track the lowest value since the last
    counted peak and switch to falling once the signal climbs more than `prominence`
    above it; while falling, track the highest value and count a peak once the
    signal drops more than `prominence` below it.
    """
    start = (jnp.array(True), signal[0], jnp.array(0), prominence)
    (_, _, count, _), _ = jax.lax.scan(_zigzag_step, start, signal[1:])
    return count


def velocity_profile(
    speed: ArrayLike, dt: ArrayLike, *, threshold: float = 0.05
) -> VelocityProfile:
    """Peak count, peak time and speed, and symmetry of a speed profile.

    Peak counting: with ``h = threshold * max(speed)``, a peak is a local maximum
    that the speed reaches by rising more than ``h`` from the lowest value since the
    previous peak (or since the start) and leaves by falling more than ``h`` before
    the next rise (or the end). Equivalently, the peaks of topographic prominence
    more than ``h``, as ``scipy.signal.find_peaks(speed, prominence=h)`` counts them,
    except that two equally high maxima separated by a dip of at most ``h`` count as
    one (scipy counts each). Small ripples and noise below ``h`` are ignored; a speed
    that is still rising at the end, or falling from the start, has no peak there.
    The count is a ``lax.scan``, so it jits and vmaps.

    Args:
        speed: ``(steps+1,)`` speed samples at ``t_k = k dt`` (e.g. from
            `tangential_velocity`), >= 0, at least 2 samples.
        dt: sampling step in s, > 0.
        threshold: peak prominence as a fraction of the peak speed, in [0, 1).

    Returns:
        A `VelocityProfile`.
    """
    shape = np.shape(speed)
    if len(shape) != 1:
        raise ValueError(f"speed must have shape (steps+1,), got {shape}")
    if shape[0] < 2:
        raise ValueError(f"speed needs at least 2 samples, got {shape[0]}")
    check_finite("speed", speed)
    dt = _check_dt(dt)
    if is_concrete(threshold) and not 0 <= threshold < 1:
        raise ValueError(f"threshold must be in [0, 1), got {threshold}")
    return _velocity_profile(jnp.asarray(speed, dtype=float), dt, jnp.asarray(threshold, float))


@jax.jit
def _velocity_profile(speed: Array, dt: Array, threshold: Array) -> VelocityProfile:
    peak_index = jnp.argmax(speed)
    peak_speed = speed[peak_index]
    peak_time = peak_index * dt
    norm = _norm(speed)
    asymmetry = jnp.where(
        norm > 0, _norm(speed - speed[::-1]) / jnp.where(norm > 0, norm, 1.0), 0.0
    )
    return VelocityProfile(
        peak_count=_count_peaks(speed, threshold * peak_speed),
        peak_time=peak_time,
        peak_speed=peak_speed,
        symmetry=peak_time / ((speed.shape[0] - 1) * dt),
        asymmetry=asymmetry,
    )


def integrated_squared_jerk(positions: ArrayLike, dt: ArrayLike) -> Array:
    """Integrated squared jerk ``integral of |d^3y/dt^3|^2 dt`` over the movement.

    The third difference ``(y_{k+3} - 3 y_{k+2} + 3 y_{k+1} - y_k) / dt^3`` is the
    jerk, to second order, at the middle of step ``[t_{k+1}, t_{k+2}]``; it is held
    over that step, and over the first and last two steps at the ends, so that the
    steps cover ``[0, T]``. Second-order accurate in dt; exact for cubic paths.
    720 D^2 / T^5 for a minimum-jerk movement of amplitude D and duration T.

    Args:
        positions: ``(steps+1, d)`` trajectory, at least 4 samples.
        dt: sampling step in s, > 0.

    Returns:
        Scalar in (units of positions)^2 / s^5, e.g. m^2/s^5.
    """
    return _integrated_squared_jerk(_check_positions(positions, 4), _check_dt(dt))


@jax.jit
def _integrated_squared_jerk(positions: Array, dt: Array) -> Array:
    jerk = jnp.diff(positions, n=3, axis=0) / dt**3
    squared = jnp.sum(jerk**2, axis=-1)
    return (jnp.sum(squared) + squared[0] + squared[-1]) * dt
