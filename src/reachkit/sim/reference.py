"""A continuous-time reference for the simulator, by diffrax.

`simulate` holds each control over its step (a zero-order hold) and integrates with
a fixed-step method, so its error is the hold's, O(dt), plus the integrator's. To
measure either, tests compare against a solution whose own error is known and
small: an adaptive 8th-order Runge-Kutta method (Dormand-Prince 8(7), `diffrax.Dopri8`)
with a PID step-size controller, run to a tight tolerance (1e-12 by default). It is
an independent, well-kept integrator, not reachkit code, and it evaluates the
control law at every instant (no hold), so it is the continuous-time law the seeds
analyse.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_finite, check_shape, is_concrete
from ..plants._plant import AbstractPlant


def _check_positive_scalar(name: str, value) -> None:
    if np.ndim(value) != 0 or (is_concrete(value) and not 0 < float(value) < np.inf):
        raise ValueError(f"{name} must be a positive, finite number, got {value!r}")


def _diffrax_field(t: Array, x: Array, field: Callable) -> Array:
    """diffrax's argument order (t, y, args), with the field passed as `args`: a field
    that is the same object, or a pytree of the same structure (an `eqx.Module`,
    `eqx.Partial`), then reuses diffeqsolve's compilation."""
    return field(x, t)


def _closed_loop_field(plant: AbstractPlant, control: Callable, x: Array, t: Array) -> Array:
    return plant.dynamics(x, plant.clip_control(control(x, t)))


def _solve(field: Callable, x0: Array, t0: Array, t1: Array, rtol, atol, max_steps: int):
    """x(t1) by Dopri8 with a PID step-size controller (the end of a step, exact to the
    tolerance)."""
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(_diffrax_field),
        diffrax.Dopri8(),
        t0,
        t1,
        dt0=None,
        y0=x0,
        args=field,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
    )
    return solution.ys[-1]


def reference_solution(
    field: Callable[[Array, Array], Array],
    x0: Array,
    t1: float | Array,
    *,
    t0: float | Array = 0.0,
    saveat_times: Array | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_steps: int = 4096,
) -> Array:
    """Solve x' = field(x, t), x(t0) = x0, adaptively to a tight tolerance.

    The reference that the simulator's sample-and-hold and integrator error are
    checked against (see the module docstring): Dormand-Prince 8(7) with a PID
    step-size controller, which keeps each step's local error estimate below
    atol + rtol |x| (RMS norm over the components). The global error is then of the
    order of the tolerance times the growth of errors along the flow: 4e-13 measured
    on a harmonic oscillator over one period at the defaults (32 steps).

    Main arguments
    --------------
    field: the vector field, field(x (n,), t ()) -> x' (n,), pure and jittable.
    x0: initial state (n,).
    t1: final time [s], > t0.

    Other arguments
    ---------------
    t0: initial time [s] (0).
    saveat_times: times (S,) in [t0, t1], non-decreasing, at which to return the
        state, or None for x(t1) alone. The solver integrates from each saved time
        to the next, so every saved state is the end of a step, as accurate as x(t1)
        (diffrax's dense output of Dopri8 is not: 6e-10 measured where the steps
        were accurate to 4e-13).
    rtol, atol: the step-size controller's relative and absolute tolerances.
    max_steps: the most steps the solver may take (per interval between saved
        times); more raises an error (inside `jit` too).

    Returns x(t1) (n,), or the states (S, n) at `saveat_times`. Jittable: x0, the
    times and the tolerances may be traced; `max_steps` is static, and so is `field`
    unless it is a pytree (an `eqx.Module` or `eqx.Partial`, whose arrays are traced).
    Called outside `jit`, a new time, tolerance or state reuses the compilation; a
    new closure as `field` compiles anew.
    Raises TypeError/ValueError for a non-callable field, a wrong shape, non-finite
    values or out-of-order times.
    """
    if not callable(field):
        raise TypeError(f"field must be a callable field(x, t), got {type(field).__name__}")
    x0 = jnp.asarray(x0, jnp.float64)
    check_shape("x0", x0, (None,))
    check_finite("x0", x0)
    for name, value in (("rtol", rtol), ("atol", atol)):
        _check_positive_scalar(name, value)
    if not (isinstance(max_steps, int | np.integer) and max_steps >= 1):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if np.ndim(t0) != 0 or np.ndim(t1) != 0:
        raise ValueError(f"t0 and t1 must be scalars [s], got {t0!r} and {t1!r}")
    if is_concrete(t0, t1) and not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"the interval must satisfy t0 < t1 (finite), got [{t0}, {t1}]")
    t0, t1 = jnp.asarray(t0, jnp.float64), jnp.asarray(t1, jnp.float64)
    tolerances = jnp.asarray(rtol, jnp.float64), jnp.asarray(atol, jnp.float64)
    if saveat_times is None:
        return _solve(field, x0, t0, t1, *tolerances, int(max_steps))
    saveat_times = jnp.asarray(saveat_times, jnp.float64)
    check_shape("saveat_times", saveat_times, (None,))
    if is_concrete(saveat_times, t0, t1):
        ts = np.asarray(saveat_times)
        if np.any(np.diff(ts) < 0) or ts.min() < t0 or ts.max() > t1:
            raise ValueError(
                f"saveat_times must be non-decreasing and in [t0, t1] = [{t0}, {t1}], "
                f"got {ts.tolist()}"
            )

    def segment(x, interval):
        x = _solve(field, x, *interval, *tolerances, int(max_steps))
        return x, x

    starts = jnp.concatenate([t0[None], saveat_times[:-1]])
    return jax.lax.scan(segment, x0, (starts, saveat_times))[1]


def closed_loop_reference(
    plant: AbstractPlant,
    control: Callable[[Array, Array], Array],
    x0: Array,
    t1: float | Array,
    **options,
) -> Array:
    """`reference_solution` of the closed loop x' = plant.dynamics(x, clip(control(x, t))).

    control(x (nx,), t ()) -> u (nu,) is evaluated at every instant the solver asks
    for (no zero-order hold: the continuous-time law), and clipped to the plant's
    bounds (`plant.clip_control`, as `simulate` does; the identity for an unbounded
    plant). `options` are those of `reference_solution` (t0, saveat_times, rtol, atol,
    max_steps). Returns x(t1) (nx,) or the states (S, nx) at `saveat_times`.
    """
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    if not callable(control):
        raise TypeError(f"control must be a callable control(x, t), got {type(control).__name__}")
    check_shape("x0", x0, (plant.nx,))
    return reference_solution(eqx.Partial(_closed_loop_field, plant, control), x0, t1, **options)
