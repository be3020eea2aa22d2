"""Coherence constraint, Hersch-Billard eqs. (6-14): both forms against each other, the
closed forms they generalize (Moore-Penrose resolved rate, DLS eq. 29) and the KKT
system of eqs. (9-11) solved independently by NumPy.

Tolerances: a Cholesky solve of A y = b is backward stable, so its forward error is
at most c k eps cond(A) |y| (k the size; Golub & Van Loan 4.2). Each check uses
TOL_FACTOR * (m + n) * eps * (condition numbers of the systems involved) * scale.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reachkit.control.multiref.coherence import (
    coherence,
    damped_least_squares,
    jm_sharp,
    weighted_norm,
)

EPS = float(np.finfo(float).eps)
TINY = float(np.finfo(float).tiny)  # the smallest normal float
TOL_FACTOR = 20.0
SHAPES = [(3, 4), (2, 5)]

eq14 = jax.jit(coherence)
eq13 = jax.jit(functools.partial(coherence, form="eq13"))
dls = jax.jit(damped_least_squares)


@st.composite
def problems(draw, weight_min: float = 0.1):
    """(J, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv), entries of J and the desired
    velocities in [-1, 1], inverse weights in [weight_min, 10]."""
    m, n = draw(st.sampled_from(SHAPES))
    unit = st.floats(-1.0, 1.0, allow_subnormal=False)  # XLA on CPU flushes subnormals
    weight = st.floats(weight_min, 10.0, allow_subnormal=False)
    return (
        draw(arrays(float, (m, n), elements=unit)),
        draw(arrays(float, (n,), elements=unit)),
        draw(arrays(float, (m,), elements=unit)),
        draw(arrays(float, (n,), elements=weight)),
        draw(arrays(float, (m,), elements=weight)),
    )


def _tolerance(J, *conds, scale) -> float:
    m, n = J.shape
    return TOL_FACTOR * (m + n) * EPS * sum(conds) * (scale + EPS)


def _conds(J, w_theta_inv, w_x_inv) -> tuple[float, float]:
    jn = np.diag(1 / w_theta_inv) + J.T @ np.diag(1 / w_x_inv) @ J
    jm = np.diag(w_x_inv) + J @ np.diag(w_theta_inv) @ J.T
    return np.linalg.cond(jn), np.linalg.cond(jm)


@settings(max_examples=60, deadline=None)
@given(problems())
def test_eq13_and_eq14_agree(problem):
    J, thd, xd, wt, wx = problem
    theta13, x13 = map(np.asarray, eq13(*problem))
    theta14, x14 = map(np.asarray, eq14(*problem))
    scale = np.linalg.norm(theta13) + np.linalg.norm(thd) + np.linalg.norm(xd)
    tol = _tolerance(J, *_conds(J, wt, wx), scale=scale)
    assert np.linalg.norm(theta13 - theta14) <= tol
    assert np.linalg.norm(x13 - x14) <= tol * (1 + np.linalg.norm(J, 2))


@settings(max_examples=60, deadline=None)
@given(problems())
def test_solution_solves_the_kkt_system_of_eqs_9_to_11(problem):
    """Eqs. (9), (10), (7) as one linear system in (theta_dot, x_dot, lambda), solved
    by NumPy; and the residual of eq. (11) at eq. (14)'s solution."""
    J, thd, xd, wt, wx = problem
    m, n = J.shape
    w_theta, w_x = np.diag(1 / wt), np.diag(1 / wx)
    kkt = np.block(
        [
            [w_theta, np.zeros((n, m)), J.T],
            [np.zeros((m, n)), w_x, -np.eye(m)],
            [J, -np.eye(m), np.zeros((m, m))],
        ]
    )
    rhs = np.concatenate([w_theta @ thd, w_x @ xd, np.zeros(m)])
    reference = np.linalg.solve(kkt, rhs)
    theta, x = map(np.asarray, eq14(*problem))
    cond_n, cond_m = _conds(J, wt, wx)
    scale = np.linalg.norm(reference)
    tol = _tolerance(J, cond_n, cond_m, np.linalg.cond(kkt), scale=scale)
    np.testing.assert_allclose(np.concatenate([theta, x]), reference[: n + m], rtol=0, atol=tol)
    residual_11 = w_theta @ (theta - thd) + J.T @ w_x @ (x - xd)
    size_n = np.linalg.norm(w_theta, 2) + np.linalg.norm(J, 2) ** 2 * np.linalg.norm(w_x, 2)
    assert np.linalg.norm(residual_11) <= size_n * _tolerance(J, cond_n, cond_m, scale=scale)
    coherent_gap = np.abs(x - J @ theta)
    # Round-off of two dot products, plus up to TINY per product where XLA flushes a
    # subnormal result to zero (the standard model with underflow, Higham 2.8).
    assert np.all(coherent_gap <= 4 * n * EPS * (np.abs(J) @ np.abs(theta)) + 2 * n * TINY)


@settings(max_examples=40, deadline=None)
@given(problems(), st.floats(0.1, 10.0))
def test_pure_cartesian_is_the_moore_penrose_resolved_rate_law(problem, scale_theta):
    """W_x^-1 = 0, W_theta^-1 = c I (the limit W_theta = 0, W_x = I of section 3.3):
    theta_dot = J^+ x_dot_d + (I - J^+ J) theta_dot_d, exactly J^+ x_dot_d when
    theta_dot_d = 0, and the Cartesian target is met (J theta_dot = x_dot_d)."""
    J, thd, xd, _, _ = problem
    m, n = J.shape
    cond_j = np.linalg.cond(J)
    assume(cond_j < 1e4)
    # J W_theta^-1 J^T must not underflow (|J| above the square root of the smallest
    # normal float): with W_x^-1 = 0 it is the whole matrix eq. (14) inverts.
    assume(np.abs(J).max() > 1e-150)
    pinv = np.linalg.pinv(J)
    w_theta_inv, w_x_inv = np.full(n, scale_theta), np.zeros(m)
    for desired in (np.zeros(n), thd):
        theta, x = map(np.asarray, eq14(J, desired, xd, w_theta_inv, w_x_inv))
        expected = pinv @ xd + (np.eye(n) - pinv @ J) @ desired
        tol = _tolerance(J, cond_j**2, scale=np.linalg.norm(expected) + np.linalg.norm(desired))
        assert np.linalg.norm(theta - expected) <= tol
        assert np.linalg.norm(x - xd) <= tol * np.linalg.norm(J, 2)


@settings(max_examples=40, deadline=None)
@given(problems(), st.floats(1e-3, 1.0))
def test_zero_desired_joint_velocity_gives_the_dls_inverse_of_eq_29(problem, damping):
    """theta_dot_d = 0, W_theta = I, W_x^-1 = epsilon I: theta_dot = J^* x_dot_d with
    J^* = J^T (epsilon I_m + J J^T)^-1 = (epsilon I_n + J^T J)^-1 J^T (eq. 29)."""
    J, _, xd, _, _ = problem
    m, n = J.shape
    theta, _ = map(np.asarray, eq14(J, np.zeros(n), xd, np.ones(n), np.full(m, damping)))
    via_m = J.T @ np.linalg.solve(damping * np.eye(m) + J @ J.T, xd)
    via_n = np.linalg.solve(damping * np.eye(n) + J.T @ J, J.T @ xd)
    cond = np.linalg.cond(damping * np.eye(n) + J.T @ J)
    tol = _tolerance(J, cond, scale=np.linalg.norm(via_m))
    assert np.linalg.norm(theta - via_m) <= tol
    assert np.linalg.norm(theta - via_n) <= tol


def test_dls_limit_is_finite_at_a_singular_jacobian():
    """A rank-1 J (a stretched arm): eq. 14 with W_x^-1 > 0 stays defined (section 3.7)."""
    J = np.array([[0.0, 0.0, 0.0, 0.0], [0.2, 0.1, 0.0, 0.1], [0.0, 0.0, 0.0, 0.0]])
    theta, x = map(np.asarray, eq14(J, np.zeros(4), np.ones(3), np.ones(4), np.full(3, 0.01)))
    expected = J.T @ np.linalg.solve(0.01 * np.eye(3) + J @ J.T, np.ones(3))
    np.testing.assert_allclose(theta, expected, rtol=1e-12, atol=1e-14)
    assert np.all(np.isfinite(x))


@settings(max_examples=30, deadline=None)
@given(problems(weight_min=0.0))
def test_pure_joint_control_and_coherent_inputs_are_fixed(problem):
    """W_theta^-1 = 0 returns theta_dot_d unchanged; a coherent desired pair
    (x_dot_d = J theta_dot_d) is its own projection, for any weights."""
    J, thd, xd, wt, wx = problem
    wx = wx + 0.1
    theta, x = map(np.asarray, eq14(J, thd, xd, np.zeros_like(wt), wx))
    np.testing.assert_array_equal(theta, thd)
    theta, _ = map(np.asarray, eq14(J, thd, J @ thd, wt, wx))
    # x_dot_d - J theta_dot_d is a rounding residual ~ eps |J| |thd|; the correction
    # amplifies it by at most max(w_theta_inv) |J|^2 / lambda_min(J_m^#), lambda_min >= min(wx).
    gain = 1 + wt.max() * np.linalg.norm(J, 2) ** 2 / wx.min()
    assert np.linalg.norm(theta - thd) <= _tolerance(J, gain, scale=np.linalg.norm(thd))


def test_vmap_matches_the_loop():
    rng = np.random.default_rng(0)
    J = rng.uniform(-1, 1, (5, 3, 4))
    thd, xd = rng.uniform(-1, 1, (5, 4)), rng.uniform(-1, 1, (5, 3))
    wt, wx = rng.uniform(0.1, 2, (5, 4)), rng.uniform(0.1, 2, (5, 3))
    batched = jax.vmap(coherence)(J, thd, xd, wt, wx)
    for k in range(5):
        single = eq14(J[k], thd[k], xd[k], wt[k], wx[k])
        for b, s in zip(batched, single, strict=True):
            np.testing.assert_allclose(b[k], s, rtol=1e-13, atol=1e-15)


def test_jm_sharp_is_eq_31():
    J = np.arange(12.0).reshape(3, 4) / 10
    wt, wx = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.5, 1.0, 2.0])
    np.testing.assert_allclose(jm_sharp(J, wt, wx), np.diag(wx) + J @ np.diag(wt) @ J.T)


GOOD = (jnp.eye(3, 4), jnp.zeros(4), jnp.zeros(3), jnp.ones(4), jnp.ones(3))


@pytest.mark.parametrize(
    ("index", "value", "message"),
    [
        (0, jnp.zeros(4), "matrix"),
        (1, jnp.zeros(3), "theta_dot_d must have shape"),
        (2, jnp.zeros(4), "x_dot_d must have shape"),
        (3, -jnp.ones(4), "w_theta_inv must be >= 0"),
        (4, jnp.full(3, jnp.nan), "w_x_inv must be finite"),
    ],
)
def test_invalid_inputs_raise(index, value, message):
    args = list(GOOD)
    args[index] = value
    for form in ("eq14", "eq13"):
        with pytest.raises(ValueError, match=message):
            coherence(*args, form=form)


def test_undefined_forms_raise():
    """Eq. 14 with W_x^-1 = 0 at a rank-deficient J; eq. 13 with an infinite weight."""
    J = jnp.zeros((3, 4))
    with pytest.raises(ValueError, match="positive definite"):
        coherence(J, jnp.zeros(4), jnp.zeros(3), jnp.ones(4), jnp.zeros(3))
    with pytest.raises(ValueError, match="eq. 13 needs finite weights"):
        coherence(*GOOD[:3], jnp.zeros(4), jnp.ones(3), form="eq13")
    with pytest.raises(ValueError, match="form must be one of"):
        coherence(*GOOD, form="eq15")


# ---------------------------------------------------------------- eq. (29), eq. (6)'s norm


@settings(max_examples=40, deadline=None)
@given(problems(), st.floats(1e-3, 1.0))
def test_damped_least_squares_is_the_corrected_eq_29(problem, damping):
    """J^T (eps I_m + J J^T)^-1 x_dot against NumPy's (eps I_n + J^T J)^-1 J^T x_dot: the
    gap is at most the two solves' forward-error bounds (cond of each Gram matrix); and
    it is coherence with theta_dot_d = 0, W_theta = I, W_x^-1 = eps I (the same m x m
    system, so the same round-off bound)."""
    J, _, xd, _, _ = problem
    m, n = J.shape
    theta = np.asarray(dls(J, xd, damping))
    reference = np.linalg.solve(damping * np.eye(n) + J.T @ J, J.T @ xd)
    cond_m = np.linalg.cond(damping * np.eye(m) + J @ J.T)
    cond_n = np.linalg.cond(damping * np.eye(n) + J.T @ J)
    tol = _tolerance(J, cond_m, cond_n, scale=np.linalg.norm(reference))
    assert np.linalg.norm(theta - reference) <= tol
    via_coherence, _ = eq14(J, np.zeros(n), xd, np.ones(n), np.full(m, damping))
    tol = _tolerance(J, cond_m, scale=np.linalg.norm(theta))
    assert np.linalg.norm(theta - np.asarray(via_coherence)) <= tol


def test_damped_least_squares_rejects_bad_inputs():
    J = np.eye(3, 4)
    with pytest.raises(ValueError, match="matrix"):
        damped_least_squares(np.zeros(4), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="x_dot must have shape"):
        damped_least_squares(J, np.zeros(4), 0.1)
    with pytest.raises(ValueError, match="jacobian must be finite"):
        damped_least_squares(np.full((3, 4), np.nan), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="damping must be positive"):
        damped_least_squares(J, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="damping must be a scalar"):
        damped_least_squares(J, np.zeros(3), np.ones(3))


def test_weighted_norm_closed_form_and_batch():
    """sqrt(4 * 1 + 1 * 4 + 2 * 9) = sqrt(26); a batch is the rows' norms."""
    value = weighted_norm([1.0, 2.0], [3.0], [4.0, 1.0], [2.0])
    assert float(value) == pytest.approx(np.sqrt(26.0), rel=4 * EPS)
    batch = weighted_norm([[1.0, 2.0], [0.0, 0.0]], [[3.0], [1.0]], [4.0, 1.0], [2.0])
    np.testing.assert_allclose(batch, [np.sqrt(26.0), np.sqrt(2.0)], rtol=4 * EPS)


@settings(max_examples=40, deadline=None)
@given(problems())
def test_coherence_is_a_w_orthogonal_projection(problem):
    """With W = diag(1 / w_inv): |(theta_dot, J theta_dot)|_W <= |(theta_dot_d, x_dot_d)|_W,
    and Pythagoras |d|_W^2 = |p|_W^2 + |d - p|_W^2 (the residual is W-orthogonal to the
    coherent subspace), within the solve's forward-error bound times |d|_W^2."""
    J, thd, xd, wt, wx = problem
    theta, x = map(np.asarray, eq14(*problem))
    w_theta, w_x = 1 / wt, 1 / wx
    desired = float(weighted_norm(thd, xd, w_theta, w_x))
    projected = float(weighted_norm(theta, x, w_theta, w_x))
    residual = float(weighted_norm(thd - theta, xd - x, w_theta, w_x))
    # A forward error delta in theta_dot changes a squared W-norm by at most
    # 2 |d|_W |W|^(1/2) (1 + |J|) delta.
    size = np.sqrt(max(w_theta.max(), w_x.max())) * (1 + np.linalg.norm(J, 2))
    delta = _tolerance(J, *_conds(J, wt, wx), scale=np.linalg.norm(thd) + np.linalg.norm(xd))
    slack = 2 * desired * size * delta + 8 * EPS * desired**2
    assert projected**2 <= desired**2 + slack
    assert abs(desired**2 - projected**2 - residual**2) <= 3 * slack


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (([1.0], [1.0], [1.0, 1.0], [1.0]), "same last axis"),
        ((1.0, [1.0], 1.0, [1.0]), "same last axis"),
        (([1.0], [1.0], [-1.0], [1.0]), "w_theta must be >= 0"),
        (([1.0], [np.inf], [1.0], [1.0]), "x_dot must be finite"),
    ],
)
def test_weighted_norm_rejects_bad_inputs(args, message):
    with pytest.raises(ValueError, match=message):
        weighted_norm(*args)
