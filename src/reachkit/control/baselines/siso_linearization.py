"""Input-output feedback linearization of a control-affine plant, Todorov, Li & Pan
(2005) section 4.1, eqs. (38)-(42).

For a single-input single-output plant

    x' = a(x) + b(x) u,    y = h(x)                                            (38)

(a = `plant.drift`, b the one column of `plant.control_matrix`), the Lie derivative of
h along a field a is the directional derivative L_a h = (dh/dx) a (eq. 39). The plant
has relative degree r at x when L_b L_a^k h = 0 for k < r - 1 and L_b L_a^(r-1) h != 0
(eq. 40); the state feedback

    u(v, x) = (v - L_a^r h(x)) / (L_b L_a^(r-1) h(x))                          (41)

then gives the linear output dynamics y^(r) = v. With r = 1 it is
u = (v - H a) / (H b) (eq. 42), H = dh/dx: the hierarchical low level's eq. (11)
(`reachkit.control.hierarchical.HierarchicalLowLevel`) for f(y) = 0, G = 1 and the
control cost u^2 / 2 (`velocity_command_dynamics(1)`, R = 1).

The module is not named io_linearization: that is the (exported) function of
Nori-Frezza's version for kinematic chains (the output a task coordinate of relative
degree 2, any number of joints) in `feedback_linearization.py`, and a submodule of that
name would replace it as the package attribute `baselines.io_linearization`.

The derivatives are taken by forward-mode autodiff (`jax.jvp`), nested k times for
L_a^k h: exact up to round-off, at a cost that grows about as 2^k evaluations of h and a.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape, is_concrete
from ...plants._plant import AbstractPlant, plant_name

Function = Callable[[Array], Array]

#: The round-off bound of `relative_degree`, in units of eps times the scale of the terms.
ROUNDOFF_FACTOR = 1000.0


def lie_derivative(h: Function, field: Function) -> Function:
    """The Lie derivative L_field h: x -> (dh/dx)(x) field(x), Todorov-Li-Pan eq. (39).

    The directional derivative of h along the vector field, by one forward-mode pass
    (`jax.jvp`), without forming dh/dx. h maps x (nx,) to an array of any shape (a
    scalar output, or y (ny,), for which L_a h = H a with H = dh/dx (ny, nx)); field maps
    x (nx,) to (nx,). Units: those of h per second when field is a velocity [1/s].

    Returns a pure function of x, of h's output shape; it jits, vmaps and differentiates.
    """
    if not callable(h):
        raise TypeError(f"h must be a function x -> y, got {type(h).__name__}")
    if not callable(field):
        raise TypeError(f"field must be a function x -> x', got {type(field).__name__}")

    def derivative(x: Array) -> Array:
        x = jnp.asarray(x)
        return jax.jvp(h, (x,), (field(x),))[1]

    return derivative


def iterated_lie_derivative(h: Function, field: Function, k: int) -> Function:
    """L_field^k h = L_field(L_field^(k-1) h), with L_field^0 h = h (eqs. 40-41).

    k is a static non-negative integer; nested forward-mode passes (`lie_derivative`).
    """
    _check_order("k", k, minimum=0)
    for _ in range(k):
        h = lie_derivative(h, field)
    return h


def plant_fields(plant: AbstractPlant) -> tuple[Function, Function]:
    """(a, b) of eq. (38) for a single-input plant: a = drift, b = the one column of the
    control matrix, both x (nx,) -> (nx,).

    Raises ValueError unless plant.nu == 1.
    """
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    if plant.nu != 1:
        raise ValueError(
            f"input-output linearization (eq. 38) is single-input: {plant_name(plant)} has "
            f"nu = {plant.nu} controls, expected nu = 1"
        )

    def b(x: Array) -> Array:
        return plant.control_matrix(x)[:, 0]

    return plant.drift, b


def _check_output(plant: AbstractPlant, h: Function) -> None:
    if not callable(h):
        raise TypeError(f"h must be a function x -> y, got {type(h).__name__}")
    shape = jax.eval_shape(h, jax.ShapeDtypeStruct((plant.nx,), jnp.float64)).shape
    if shape != ():
        raise ValueError(
            f"the output y = h(x) must be a scalar (shape ()) for single-output "
            f"linearization (eq. 38), got shape {shape}; for a (1,) output use "
            f"lambda x: h(x)[0]"
        )


def _check_order(name: str, value, *, minimum: int) -> None:
    if not (isinstance(value, int | np.integer) and not isinstance(value, bool)):
        raise ValueError(f"{name} must be a static integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")


def _lie_derivative_stack(h: Function, field: Function, order: int) -> Function:
    """x -> [h, L h, ..., L^order h] (order + 1,) along `field`, in one nested
    forward-mode pass: the primal of each jvp is the lower derivative."""

    def stack(x: Array) -> Array:
        return jnp.atleast_1d(h(x))

    for _ in range(order):

        def stack(x: Array, lower: Function = stack) -> Array:
            values, rates = jax.jvp(lower, (x,), (field(x),))
            return jnp.concatenate([values[:1], rates])

    return stack


@eqx.filter_jit
def _input_terms(plant: AbstractPlant, h: Function, order: int, x: Array) -> tuple[Array, Array]:
    """L_b L_a^k h(x) for k < order, and the magnitudes sum_i |d(L_a^k h)/dx_i|
    (|a_i| + |b_i|) of the terms of d(L_a^k h)/dx (a + b), both (order,); one program per
    plant structure, h and order."""
    a, b = plant_fields(plant)
    jacobian = jax.jacfwd(_lie_derivative_stack(h, a, order - 1))(x)
    bx = b(x)
    return jacobian @ bx, jnp.abs(jacobian) @ (jnp.abs(a(x)) + jnp.abs(bx))


def relative_degree(
    plant: AbstractPlant,
    h: Function,
    x: Array,
    max_order: int | None = None,
    *,
    atol: float | None = None,
    rtol: float | None = None,
) -> int:
    """The relative degree r of y = h(x) at the state x, Todorov-Li-Pan eq. (40).

    The smallest r >= 1 with L_b L_a^(r-1) h(x) != 0, for the single-input plant
    x' = a(x) + b(x) u (eq. 38). Eq. (40) asks for the vanishing of the lower terms on a
    region; this checks the one state x, so at a state where a lower term vanishes by
    accident the result is larger than the degree around it (y = qd^2 / 2 of the
    pendulum q'' = u - sin q has r = 1 where qd != 0, and r = 2 at qd = 0). Concrete:
    not for use under `jit`.

    A term counts as zero when |L_b L_a^k h(x)| <= tol. By default tol is the round-off
    bound rtol * scale_k with

        scale_k = sum_i |d(L_a^k h)/dx_i| (|a_i(x)| + |b_i(x)|),

    the magnitude of the terms of the derivative of L_a^k h along a + b, and rtol =
    ROUNDOFF_FACTOR * eps (1000 eps ~ 2.2e-13 in float64). The origin is round-off: a
    dot product of nx terms is exact to nx eps times the sum of their magnitudes
    (Higham's bound), so a structural zero computes to at most that; 1000 eps leaves room
    for nx up to about 10 and for the few eps per level that the k nested derivatives
    carry into d(L_a^k h)/dx. A term at 1000 eps of its scale or below is also one that
    eq. (41) could not divide by accurately. A term whose gradient itself cancels to
    round-off (a degenerate h such as sin^2 q + cos^2 q) is not recognized as zero by a
    relative test; give atol for it. `atol` replaces the
    round-off bound by an absolute threshold [units of L_b L_a^k h].

    Parameters
    ----------
    plant: a single-input plant (nu == 1).
    h: the output, x (nx,) -> () (a scalar).
    x: the state (nx,).
    max_order: the largest r tried (default nx: the relative degree in a region is at
        most nx). Orders are evaluated in blocks of doubling size (1-2, 3-4, 5-8, ...),
        one compiled program each, so a small r costs little even when nx is large.
    atol: absolute threshold, or None for the round-off bound.
    rtol: relative threshold of the round-off bound (default ROUNDOFF_FACTOR * eps).

    Returns r (an int), 1 <= r <= max_order.

    Raises ValueError when nu != 1, h is not scalar, x has the wrong shape or is traced
    (under `jit`), max_order is
    not a positive integer, or L_b L_a^k h(x) is zero for every k < max_order (no
    relative degree up to max_order at x: the input does not reach y^(k) for k <=
    max_order).
    """
    plant_fields(plant)
    _check_output(plant, h)
    if not is_concrete(x):
        raise ValueError(
            "relative_degree needs a concrete state x (it is not jittable), got a traced one"
        )
    x = jnp.asarray(x, jnp.float64)
    check_shape("x", x, (plant.nx,))
    max_order = plant.nx if max_order is None else max_order
    _check_order("max_order", max_order, minimum=1)
    rtol = ROUNDOFF_FACTOR * float(np.finfo(np.float64).eps) if rtol is None else float(rtol)
    # Orders are tried in blocks of doubling size, each one compiled program: two
    # programs up to r = 4, and never more than twice the orders needed (the cost of
    # L_a^k h grows about as 2^k).
    start, stop = 0, min(2, max_order)
    while True:
        terms, scales = (np.asarray(value) for value in _input_terms(plant, h, stop, x))
        for k in range(start, stop):
            if abs(terms[k]) > (rtol * scales[k] if atol is None else atol):
                return k + 1
        if stop == max_order:
            break
        start, stop = stop, min(2 * stop, max_order)
    raise ValueError(
        f"L_b L_a^k h vanishes at x for every k < max_order = {max_order} on "
        f"{plant_name(plant)} (values {terms.tolist()}): the relative degree (eq. 40) is "
        f"not defined at x or exceeds max_order"
    )


def io_linearizing_control(plant: AbstractPlant, h: Function, r: int, v: Array, x: Array) -> Array:
    """u(v, x) of Todorov-Li-Pan eq. (41): (v - L_a^r h(x)) / (L_b L_a^(r-1) h(x)).

    With it the output of the plant x' = a + b u (eq. 38) obeys y^(r) = v, where r is the
    output's relative degree (eq. 40, `relative_degree`). For r = 1 it is eq. (42),
    u = (v - H a) / (H b): the hierarchical low level's eq. (11) for f = 0, G = 1, R = 1.

    Parameters
    ----------
    plant: a single-input plant (nu == 1).
    h: the output, x (nx,) -> () (a scalar).
    r: the relative degree, a static positive integer.
    v: the external reference input, the commanded y^(r), () or (1,).
    x: the state (nx,).

    Returns u (1,), the plant's control. Pure and jittable (r static, `h` a static
    function); where L_b L_a^(r-1) h(x) = 0 (r is not the relative degree at x) u is not
    finite.

    Raises ValueError when nu != 1, h is not scalar, r is not a positive integer, or v
    or x have the wrong shape.
    """
    a, b = plant_fields(plant)
    _check_output(plant, h)
    _check_order("r", r, minimum=1)
    x = jnp.asarray(x)
    check_shape("x", x, (plant.nx,))
    v = jnp.asarray(v)
    if v.shape not in ((), (1,)):
        raise ValueError(f"v must have shape () or (1,), got {v.shape}")
    lower = iterated_lie_derivative(h, a, r - 1)
    gain = lie_derivative(lower, b)(x)
    drift = lie_derivative(lower, a)(x)
    return jnp.reshape((v - drift) / gain, (1,))
