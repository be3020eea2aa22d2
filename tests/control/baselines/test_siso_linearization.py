"""Input-output feedback linearization, Todorov-Li-Pan eqs. (38)-(42).

Tolerances are round-off bounds: a few hundred eps times the magnitude of the terms
that are summed (or cancel) in the quantity compared, never a printed value.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax import Array

from reachkit.control.baselines.siso_linearization import (
    io_linearizing_control,
    iterated_lie_derivative,
    lie_derivative,
    plant_fields,
    relative_degree,
)
from reachkit.control.hierarchical import HierarchicalLowLevel, velocity_command_dynamics
from reachkit.plants import AbstractPlant, LinearPlant
from reachkit.plants._plant import control_bounds

EPS = float(np.finfo(np.float64).eps)
#: XLA on CPU flushes subnormal results to zero: each term can lose up to the smallest
#: normal number beyond its round-off (the standard model with underflow, Higham 2.8).
TINY = float(np.finfo(np.float64).tiny)
SETTINGS = settings(max_examples=15, deadline=None)
DAMPING = 0.7  # c of the pendulum [1/s]


class FieldPlant(AbstractPlant):
    """x' = a(x) + b(x) u from two functions x (nx,) -> (nx,); y = x[:1]."""

    a_fn: Callable = eqx.field(static=True)
    b_fn: Callable = eqx.field(static=True)
    dim: int = eqx.field(static=True)
    u_min: Array
    u_max: Array

    def __init__(self, a_fn, b_fn, dim):
        self.a_fn, self.b_fn, self.dim = a_fn, b_fn, dim
        self.u_min, self.u_max = control_bounds(1, None, None)

    @property
    def nx(self) -> int:
        return self.dim

    @property
    def nu(self) -> int:
        return 1

    @property
    def ny(self) -> int:
        return 1

    def drift(self, x):
        return self.a_fn(x)

    def control_matrix(self, x):
        return self.b_fn(x)[:, None]

    def output(self, x):
        return x[:1]


def _gain(q):
    """k(q) = 1 / (2 + cos q): a configuration-dependent inverse inertia [1/(kg m^2)]."""
    return 1.0 / (2.0 + jnp.cos(q))


def _pendulum_a(x):
    q, qd = x
    return jnp.stack([qd, -jnp.sin(q) - DAMPING * qd])


def _pendulum_b(x):
    return jnp.stack([jnp.zeros_like(x[0]), _gain(x[0])])


#: q'' = -sin q - c qd + k(q) u, x = [q, qd].
PENDULUM = FieldPlant(_pendulum_a, _pendulum_b, 2)


def _third_a(x):
    x1, x2, x3 = x
    return jnp.stack([jnp.sin(x2), x3 + x1**2, -x3 - jnp.sin(x1)])


def _third_b(x):
    return jnp.stack([0.0 * x[0], 0.0 * x[0], 1.0 + x[0] ** 2])


#: A nonlinear plant whose y = x1 has relative degree 3 where cos x2 != 0.
THIRD = FieldPlant(_third_a, _third_b, 3)


def _third_lie(x):
    """Closed forms: L_a h, L_a^2 h, L_a^3 h and L_b L_a^2 h of y = x1 on THIRD."""
    x1, x2, x3 = x
    s, c, w = np.sin(x2), np.cos(x2), x3 + x1**2
    la3 = 2 * x1 * c * s - s * w**2 + c * (-x3 - np.sin(x1))
    return s, c * w, la3, c * (1 + x1**2)


def _y_q(x):
    return x[0]


def _y_qd(x):
    return x[1]


def _y_mixed(x):
    """y = qd + 0.3 sin q: relative degree 1 with a state-dependent H = [0.3 cos q, 1]."""
    return x[1] + 0.3 * jnp.sin(x[0])


def _chain(order: int) -> LinearPlant:
    """y^(order) = u with state [y, y', ...]: `integrator_chain`'s (A, B), in NumPy."""
    A = np.eye(order, k=1)
    B = np.eye(order)[:, -1:]
    return LinearPlant(A, B, np.eye(order)[:1])


#: (plant, h, r) with y^(r) = v under eq. (41).
CASES = {
    "pendulum y=q": (PENDULUM, _y_q, 2),
    "pendulum y=qd": (PENDULUM, _y_qd, 1),
    "pendulum y=qd+0.3 sin q": (PENDULUM, _y_mixed, 1),
    "third order": (THIRD, _y_q, 3),
    "4 integrators": (_chain(4), _y_q, 4),
}

STATE = st.floats(-1.2, 1.2, allow_subnormal=False)  # XLA flushes subnormals
COMMAND = st.floats(-10.0, 10.0, allow_subnormal=False)


def _state(plant, values):
    return jnp.asarray(values[: plant.nx], jnp.float64)


# --------------------------------------------------------------------------- eq. (39)


@functools.cache
def _pendulum_lie():
    a, b = plant_fields(PENDULUM)

    def vector_h(x):
        q, qd = x
        return jnp.stack([jnp.sin(q) * qd, q**2])

    @jax.jit
    def f(x):
        return (
            lie_derivative(_y_q, a)(x),
            lie_derivative(_y_q, b)(x),
            iterated_lie_derivative(_y_q, a, 2)(x),
            lie_derivative(lie_derivative(_y_q, a), b)(x),
            iterated_lie_derivative(_y_q, a, 0)(x),
            lie_derivative(vector_h, a)(x),
            jax.jacfwd(vector_h)(x) @ a(x),
        )

    return f


@SETTINGS
@given(q=STATE, qd=STATE)
def test_lie_derivatives_of_the_pendulum_match_closed_forms(q, qd):
    """y = q: L_a h = qd, L_b h = 0, L_a^2 h = -sin q - c qd, L_b L_a h = k(q); and for
    h = [sin(q) qd, q^2], L_a h = H a = [cos(q) qd^2 + sin(q) qd', 2 q qd] (eq. 39)."""
    x = jnp.array([q, qd])
    la, lb, la2, lbla, l0, vec, h_a = _pendulum_lie()(x)
    qdd = -np.sin(q) - DAMPING * qd
    assert float(la) == qd
    assert float(lb) == 0.0
    assert float(l0) == q
    # A few terms of magnitude <= 2: 16 eps each, and a flushed subnormal per term.
    atol = 16 * EPS * (abs(np.sin(q)) + abs(qd)) + 4 * TINY
    np.testing.assert_allclose(la2, qdd, rtol=0, atol=atol)
    np.testing.assert_allclose(lbla, 1 / (2 + np.cos(q)), rtol=16 * EPS)
    closed = np.array([np.cos(q) * qd**2 + np.sin(q) * qdd, 2 * q * qd])
    scale = 16 * EPS * (np.abs(closed) + np.abs(np.sin(q) * qdd) + 4) + 8 * TINY
    np.testing.assert_array_less(np.abs(np.asarray(vec) - closed), scale)
    np.testing.assert_array_less(np.abs(np.asarray(vec) - np.asarray(h_a)), scale)


@functools.cache
def _third_lie_jit():
    a, b = plant_fields(THIRD)

    @jax.jit
    def f(x):
        lower = iterated_lie_derivative(_y_q, a, 2)
        return (
            lie_derivative(_y_q, a)(x),
            lower(x),
            lie_derivative(lower, a)(x),
            lie_derivative(lower, b)(x),
            lie_derivative(_y_q, b)(x),
            lie_derivative(lie_derivative(_y_q, a), b)(x),
        )

    return f


@SETTINGS
@given(x1=STATE, x2=STATE, x3=STATE)
def test_iterated_lie_derivatives_match_closed_forms(x1, x2, x3):
    """L_a^k h (k <= 3) and L_b L_a^k h of the relative-degree-3 example, by hand."""
    x = np.array([x1, x2, x3])
    la, la2, la3, lbla2, lb, lbla = _third_lie_jit()(jnp.asarray(x))
    closed = _third_lie(x)
    # With |x_i| <= 1.2 the terms of L_a^3 h sum in magnitude to < 12 (|2 x1 c s| <= 2.4,
    # |s w^2| < 7 with w <= 2.64, |c (x3 + sin x1)| < 2.2), and those of the lower
    # derivatives to less: 128 eps per unit of it bounds the round-off of both evaluations.
    tol = 128 * EPS * 12
    for actual, expected in zip((la, la2, la3, lbla2), closed, strict=True):
        assert abs(float(actual) - expected) <= tol
    assert float(lb) == 0.0
    assert float(lbla) == 0.0


# --------------------------------------------------------------------------- eq. (40)


@pytest.mark.parametrize(
    "name, state",
    [
        ("pendulum y=q", [0.3, -0.4]),
        ("pendulum y=qd", [0.3, -0.4]),
        ("pendulum y=qd+0.3 sin q", [-1.1, 0.8]),
        ("third order", [0.5, 0.9, -0.2]),
        ("4 integrators", [0.1, 0.2, 0.3, 0.4]),
    ],
)
def test_relative_degree_of_the_examples(name, state):
    plant, h, r = CASES[name]
    assert relative_degree(plant, h, jnp.asarray(state)) == r


@pytest.mark.parametrize("order", [1, 2, 3])
def test_relative_degree_of_an_integrator_chain(order):
    """y = x_1 of the chain y^(order) = u has degree `order` at any state (and
    "4 integrators" above)."""
    assert relative_degree(_chain(order), _y_q, np.linspace(-1.0, 1.0, order)) == order


def test_relative_degree_is_pointwise():
    """y = qd^2 / 2: L_b h = qd k(q), so r = 1 where qd != 0 and r = 2 at qd = 0."""

    def h(x):
        return 0.5 * x[1] ** 2

    assert relative_degree(PENDULUM, h, jnp.array([0.4, 0.5])) == 1
    assert relative_degree(PENDULUM, h, jnp.array([0.4, 0.0])) == 2


def test_relative_degree_tolerance_is_round_off():
    """y = q + (0.1 + 0.2 - 0.3) qd: the coefficient is 5.6e-17 in float64, not 0, so
    L_b h = 5.6e-17 k(q). Relative to the terms of dh/dx (a + b), of order 1, it is
    round-off: r = 2; the exact test atol = 0 sees it as nonzero: r = 1. A small but
    real coupling, y = q + 1e-9 qd (1e-9 of the terms, far above 1000 eps), is not
    round-off: r = 1."""

    def h(x):
        return x[0] + 0.1 * x[1] + 0.2 * x[1] - 0.3 * x[1]

    def h_small(x):
        return x[0] + 1e-9 * x[1]

    x = np.array([0.4, 0.5])
    assert relative_degree(PENDULUM, h, x) == 2
    assert relative_degree(PENDULUM, h, x, atol=0.0) == 1
    assert relative_degree(PENDULUM, h_small, x) == 1


# --------------------------------------------------------------------------- eq. (41)


def _time_derivatives(h, field, order):
    """x -> [h, L h, ..., L^order h] along `field`, from one nested forward-mode pass:
    the primal of each jvp is the lower derivative (a test-side reference of eq. 39)."""

    def derivatives(x):
        return jnp.atleast_1d(h(x))

    for _ in range(order):

        def derivatives(x, lower=derivatives):
            values, rates = jax.jvp(lower, (x,), (field(x),))
            return jnp.concatenate([values[:1], rates])

    return derivatives


@functools.cache
def _closed_loop(name):
    """Jitted (v, x) -> (y^(0..r) along x' = a + b u(v, x), L_a^k h (k < r), scale)."""
    plant, h, r = CASES[name]
    a, b = plant_fields(plant)

    @jax.jit
    def f(v, x):
        def closed(z):
            return a(z) + b(z) * io_linearizing_control(plant, h, r, v, z)[0]

        derivatives = _time_derivatives(h, closed, r)(x)
        open_loop = _time_derivatives(h, a, r - 1)
        jacobian, open_loop = jax.jacfwd(lambda z: (open_loop(z),) * 2, has_aux=True)(x)
        # The terms summed in y^(r) = d(L_a^(r-1) h)/dx (a + b u): their magnitude.
        u = io_linearizing_control(plant, h, r, v, x)[0]
        scale = jnp.abs(v) + jnp.abs(jacobian[-1]) @ (jnp.abs(a(x)) + jnp.abs(b(x) * u))
        return derivatives, open_loop, scale

    return f


@pytest.mark.parametrize("name", [name for name in CASES if name != "4 integrators"])
@SETTINGS
@given(values=st.tuples(STATE, STATE, STATE, STATE), v=COMMAND)
def test_closed_loop_output_is_an_integrator_chain(name, values, v):
    """Eq. (41) gives y^(r) = v, and y^(k) = L_a^k h (k < r): u does not reach them.

    y^(k) are iterated Lie derivatives of h along the closed-loop field a + b u(v, x).
    Round-off: the two terms L_a^r h and L_b L_a^(r-1) h u cancel to v; each is accurate
    to a few eps times the terms summed in it (`scale`): 512 eps * scale bounds it. The
    lower derivatives differ from L_a^k h only by 0 * u terms: 64 eps of their magnitude
    (at least 1).
    """
    plant, _, r = CASES[name]
    x = _state(plant, values)
    derivatives, open_loop, scale = _closed_loop(name)(jnp.asarray(v), x)
    derivatives, open_loop = np.asarray(derivatives), np.asarray(open_loop)
    assert abs(derivatives[r] - v) <= 512 * EPS * float(scale) + 16 * TINY
    np.testing.assert_array_less(
        np.abs(derivatives[:r] - open_loop), 64 * EPS * (1 + np.abs(open_loop))
    )


@functools.cache
def _pendulum_control():
    """Jitted (v, x) -> (u, q'' = (a + b u)[1] from eq. 38)."""

    @jax.jit
    def f(v, x):
        u = io_linearizing_control(PENDULUM, _y_q, 2, v, x)
        return u, PENDULUM.dynamics(x, u)[1]

    return f


@SETTINGS
@given(q=STATE, qd=STATE, v=COMMAND)
def test_pendulum_control_closed_form(q, qd, v):
    """y = q: u = (v + sin q + c qd) (2 + cos q), and then q'' = v directly from eq. (38)."""
    x = jnp.array([q, qd])
    u, qdd = _pendulum_control()(jnp.asarray(v), x)
    assert u.shape == (1,)
    expected = (v + np.sin(q) + DAMPING * qd) * (2 + np.cos(q))
    magnitude = (abs(v) + abs(np.sin(q)) + abs(DAMPING * qd)) * (2 + np.cos(q))
    assert abs(float(u[0]) - expected) <= 16 * EPS * magnitude + 4 * TINY
    assert abs(float(qdd) - v) <= 32 * EPS * magnitude + 8 * TINY


def test_control_jit_vmap_grad():
    """vmapped over states: finite; du/dv = 1 / (L_b L_a h) = 2 + cos q (eq. 41)."""
    states = np.stack([np.linspace(-2, 2, 7), np.linspace(1, -1, 7)], -1)

    def control(v, x):
        return io_linearizing_control(PENDULUM, _y_q, 2, v, x)[0]

    batch = jax.jit(jax.vmap(jax.value_and_grad(control), in_axes=(None, 0)))
    u, du_dv = batch(jnp.asarray(1.5), jnp.asarray(states))
    assert u.shape == (7,) and np.all(np.isfinite(u))
    np.testing.assert_allclose(du_dv, 2 + np.cos(states[:, 0]), rtol=16 * EPS)


# --------------------------------------------------------------------------- eq. (42)


#: Relative-degree-1 outputs of the pendulum: y = qd (H b = k(q)), and y = qd + 0.3 sin q
#: (H = [0.3 cos q, 1] depends on the state).
FIRST_ORDER = ("pendulum y=qd", "pendulum y=qd+0.3 sin q")


@functools.cache
def _low_level_pairs():
    """Jitted (v, x) -> for each FIRST_ORDER output, (the hierarchical u (1,), eq. (41)'s
    u (1,) with r = 1, the round-off scale (|v| + |H| |a|) / |H b|), in one program."""
    cases = []
    for name in FIRST_ORDER:
        plant, h, _ = CASES[name]
        low = HierarchicalLowLevel(
            plant=plant,
            task_map=lambda x, h=h: jnp.atleast_1d(h(x)),
            dynamics=velocity_command_dynamics(1),
            R=jnp.eye(1),
        )
        cases.append((plant, h, low))

    @jax.jit
    def f(v, x):
        out = []
        for plant, h, low in cases:
            a, b = plant_fields(plant)
            H = jax.grad(h)(x)
            scale = (jnp.abs(v) + jnp.abs(H) @ jnp.abs(a(x))) / jnp.abs(H @ b(x))
            u = low.control(jnp.atleast_1d(v), x)
            out.append((u, io_linearizing_control(plant, h, 1, v, x), scale))
        return out

    return f


@SETTINGS
@given(q=STATE, qd=STATE, v=COMMAND)
def test_eq42_is_the_hierarchical_law(q, qd, v):
    """For r = 1, eq. (41) is u = (v - H a) / (H b) (eq. 42): the low level's eq. (11)
    for f(y) = 0, G = 1 and the cost u^2 / 2 (`velocity_command_dynamics(1)`, R = 1).
    Round-off of both: a few eps times (|v| + |H| |a|) / |H b|; 256 eps of it bounds the
    difference."""
    pairs = _low_level_pairs()(jnp.asarray(v), jnp.array([q, qd]))
    for name, (hierarchical, linearizing, scale) in zip(FIRST_ORDER, pairs, strict=True):
        assert hierarchical.shape == linearizing.shape == (1,), name
        difference = abs(float(hierarchical[0]) - float(linearizing[0]))
        assert difference <= 256 * EPS * float(scale) + 8 * TINY, name


# --------------------------------------------------------------------------- validation


def test_validation_errors():
    two_inputs = LinearPlant(np.zeros((2, 2)), np.eye(2))
    x = jnp.array([0.3, 0.1])
    with pytest.raises(ValueError, match="nu = 2"):
        relative_degree(two_inputs, _y_q, x)
    with pytest.raises(ValueError, match="nu = 2"):
        io_linearizing_control(two_inputs, _y_q, 1, 0.0, x)
    for h in (lambda x: x, lambda x: x[:1]):
        with pytest.raises(ValueError, match="must be a scalar"):
            relative_degree(PENDULUM, h, x)
        with pytest.raises(ValueError, match="must be a scalar"):
            io_linearizing_control(PENDULUM, h, 1, 0.0, x)
    with pytest.raises(ValueError, match="x must have shape"):
        relative_degree(PENDULUM, _y_q, jnp.zeros(3))
    with pytest.raises(ValueError, match="x must have shape"):
        io_linearizing_control(PENDULUM, _y_q, 2, 0.0, jnp.zeros(3))
    with pytest.raises(ValueError, match="v must have shape"):
        io_linearizing_control(PENDULUM, _y_q, 2, jnp.zeros(2), x)
    for r in (0, 1.0, True):
        with pytest.raises(ValueError, match="r must be"):
            io_linearizing_control(PENDULUM, _y_q, r, 0.0, x)
    with pytest.raises(ValueError, match="max_order must be"):
        relative_degree(PENDULUM, _y_q, x, max_order=0)
    with pytest.raises(TypeError, match="h must be a function"):
        lie_derivative(1.0, _pendulum_a)
    with pytest.raises(ValueError, match="concrete state"):
        jax.jit(lambda x: relative_degree(PENDULUM, _y_q, x))(x)


def test_no_relative_degree_within_max_order():
    """L_b L_a^k h = 0 for every k < max_order: a ValueError, not a degree."""
    # y = q of the pendulum has degree 2: not found with max_order = 1.
    with pytest.raises(ValueError, match="vanishes at x for every k < max_order = 1"):
        relative_degree(PENDULUM, _y_q, jnp.array([0.3, 0.1]), max_order=1)
    # The input never reaches x1: L_b L_a^k h = 0 identically.
    unreachable = LinearPlant(np.zeros((2, 2)), np.array([[0.0], [1.0]]))
    with pytest.raises(ValueError, match="vanishes at x for every k < max_order = 2"):
        relative_degree(unreachable, _y_q, jnp.array([0.3, 0.1]))
