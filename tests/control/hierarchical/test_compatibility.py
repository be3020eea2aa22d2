"""Dynamic compatibility (Todorov-Li-Pan section 3.2): T(X, inf), T(X, n) and T-bar
against closed forms (the point mass of the seed, nilpotent series, eigen-decompositions,
scipy's expm), the convergence of T(X, n) at first order in 1/n, and the predictive
dynamics' Euler step against the exact zero-order-hold step of linear plants."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit import plants
from reachkit.control.hierarchical import (
    euler_step_matrix,
    implicit_step_matrix,
    predictive_dynamics,
    step_matrix,
)
from reachkit.plants import LinearPlant

EPS = np.finfo(float).eps
DT = 0.01  # s

step = jax.jit(step_matrix)


def random_matrix(seed: int, k: int, scale: float = 1.0) -> np.ndarray:
    return scale * np.random.default_rng(seed).normal(size=(k, k)) / np.sqrt(k)


def test_point_mass_example_gives_the_seed_matrix():
    """The seed's example: x = [p; v], a = [v; 0], B = [0; 1], y = p. A = [0, 1; 0, 0]
    is nilpotent, so T(dt A, inf) = I + dt A / 2 = [1, dt/2; 0, 1] exactly, and
    H B~ = dt/2 where H B = 0."""
    plant = plants.double_integrator(1)
    x = jnp.array([0.3, -0.7])
    a_tilde, b_tilde = predictive_dynamics(plant, x, DT)
    T = step(DT * jnp.array([[0.0, 1.0], [0.0, 0.0]]))
    np.testing.assert_allclose(T, [[1.0, DT / 2], [0.0, 1.0]], rtol=0, atol=4 * EPS)
    H = jnp.array([[1.0, 0.0]])
    assert float((H @ plant.control_matrix(x))[0, 0]) == 0.0
    np.testing.assert_allclose(H @ b_tilde, [[DT / 2]], rtol=4 * EPS)
    np.testing.assert_allclose(a_tilde, plant.drift(x), rtol=0, atol=4 * EPS)  # T a = a


@pytest.mark.parametrize("k", [1, 3, 5])
def test_nilpotent_x_sums_its_finite_series(k):
    """For a strictly upper-triangular X, X^k = 0 and phi_1(X) = sum_{j<k} X^j/(j+1)!
    is a finite sum: exact, though X is singular (eq. 25 does not apply)."""
    X = np.triu(random_matrix(k, k, 2.0), 1)
    series = sum(np.linalg.matrix_power(X, j) / math.factorial(j + 1) for j in range(k))
    np.testing.assert_allclose(step(X), series, rtol=0, atol=64 * EPS * np.abs(series).max())
    assert np.all(np.isfinite(step(np.zeros((k, k)))))
    np.testing.assert_allclose(step(np.zeros((k, k))), np.eye(k), rtol=0, atol=0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.floats(0.05, 1.0))
def test_invertible_x_matches_scipy_expm(seed, k, scale):
    """Eq. (25) where it applies: (expm(X) - I) X^-1 with scipy's expm and solve. The two
    differ by the round-off of each, amplified by cond(X) in the solve, and by the
    reference's cancellation in expm(X) - I.

    |X| of order one, the predictive step's range (X = dt A, dt A << 1 for the arms at
    millisecond steps). Beyond it `jax.scipy.linalg.expm` is less accurate than this
    bound: its scaling leaves the Pade approximant outside its backward-stable range
    (`reachkit.control.optimal.lq`), as this test found with scales up to 3."""
    X = random_matrix(seed, k, scale)
    exponential = scipy.linalg.expm(X)
    reference = np.linalg.solve(X.T, (exponential - np.eye(k)).T).T
    # The reference's own error: expm(X) - I cancels to an absolute error of order
    # eps |expm(X)|, which X^-1 amplifies (hypothesis found k = 1, X = -7e-4: the
    # reference is off by 3e-13 relative there, T(X, inf) is not).
    cancellation = np.abs(exponential).max() * np.linalg.norm(np.linalg.inv(X), np.inf)
    bound = 256 * EPS * (np.linalg.cond(X) * np.abs(reference).max() + cancellation)
    np.testing.assert_allclose(step(X), reference, rtol=0, atol=bound)


def expm_minus_identity(X):
    """exp(X) - I in extended precision (np.longdouble, 64-bit mantissa on x86-64): the
    Taylor series of F(Y) = exp(Y) - I at Y = X / 2^j with |Y|_1 <= 1/2 (30 terms, below
    extended precision), then F(2Y) = F(Y)^2 + 2 F(Y) j times, which never subtracts I.
    SciPy's expm is not accurate enough as this reference: at X = [[0.352, -0.170],
    [-0.185, 4.163]] (eigenvalues 0.34 and 4.17) it is off by about 3,000 eps relative
    (hypothesis found it), against a few eps for the block exponential."""
    Y = np.asarray(X, np.longdouble)
    squarings = max(0, math.ceil(math.log2(max(float(np.linalg.norm(X, 1)), 1e-300) / 0.5)))
    Y = Y / np.longdouble(2) ** squarings
    term, F = Y.copy(), Y.copy()
    for n in range(2, 30):
        term = term @ Y / n
        F = F + term
    for _ in range(squarings):
        F = F @ F + 2 * F
    return F


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.integers(0, 5))
def test_defining_identity_holds_for_singular_x(seed, k, rank):
    """T(X, inf) X = X T(X, inf) = expm(X) - I for any X, rank-deficient included."""
    rng = np.random.default_rng(seed)
    rank = min(rank, k)
    X = rng.normal(size=(k, rank)) @ rng.normal(size=(rank, k)) / np.sqrt(k)
    T = np.asarray(step(X))
    target = expm_minus_identity(X).astype(float)
    # T is a block of E = expm([[X, I], [0, 0]]): scaling and squaring takes s squarings,
    # s = ceil(log2(|block|_1 / theta_13)) (Higham 2005, theta_13 = 5.37), and each can
    # double the normwise relative error of the Pade approximant, c k eps |E|_1 (c =
    # 64); T X errs by that times |X|_1, and an entry by at most the 1-norm. The
    # reference is exact to double precision (`expm_minus_identity`).
    block_norm = max(np.linalg.norm(X, 1), 1.0)
    squarings = max(0, math.ceil(math.log2(block_norm / 5.37)))
    block_exponential = max(np.linalg.norm(target, 1), np.linalg.norm(T, 1)) + 1.0
    scale = 2**squarings * 64 * k * EPS * block_exponential * block_norm
    np.testing.assert_allclose(T @ X, target, rtol=0, atol=scale)
    np.testing.assert_allclose(X @ T, target, rtol=0, atol=scale)


def test_euler_sum_matches_its_eigen_closed_form():
    """Eq. (23) on a diagonalizable X = V diag(l) V^-1, zero eigenvalues included: T(X, n)
    = V diag(((1 + l/n)^n - 1) / l) V^-1, with the factor n^-1 sum_j 1 = 1 where l = 0."""
    rng = np.random.default_rng(3)
    V = rng.normal(size=(4, 4))
    eigenvalues = np.array([0.0, -1.3, 0.4, 2.0])
    X = V @ np.diag(eigenvalues) @ np.linalg.inv(V)
    for n in (1, 2, 7, 64):
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = ((1 + eigenvalues / n) ** n - 1) / eigenvalues
        factor[eigenvalues == 0] = 1.0
        expected = V @ np.diag(factor) @ np.linalg.inv(V)
        bound = 1e3 * EPS * np.linalg.cond(V) * np.abs(expected).max()
        np.testing.assert_allclose(euler_step_matrix(X, n), expected, rtol=0, atol=bound)
    np.testing.assert_allclose(euler_step_matrix(X, 1), np.eye(4), rtol=0, atol=1e-14)


def test_euler_sum_converges_to_the_exact_step_at_first_order():
    """T(X, n) -> T(X, inf) as n grows (the seed's numerical observation, here for a
    singular X too): for the scalar, ((1 + x/n)^n - 1)/x = (e^x - 1)/x - x e^x / (2n) +
    O(1/n^2), and the matrix error likewise is -X exp(X) / (2n) + O(1/n^2): n times the
    error tends to -X exp(X) / 2, at the rate 1/n."""
    X = np.triu(random_matrix(5, 4), 0)
    X[0, 0] = 0.0  # singular
    assert abs(np.linalg.det(X)) < 1e-12
    exact = np.asarray(step(X))
    limit = -X @ scipy.linalg.expm(X) / 2
    gaps = []
    for n in (100, 200, 400, 800):
        scaled = n * (np.asarray(euler_step_matrix(X, n)) - exact)
        gaps.append(np.abs(scaled - limit).max())
    # O(1/n): each doubling of n halves the gap, to within the O(1/n^2) remainder.
    ratios = np.array(gaps[1:]) / np.array(gaps[:-1])
    np.testing.assert_allclose(ratios, 0.5, atol=0.05)


def test_implicit_step_matrix_inverts_i_minus_x():
    X = random_matrix(7, 4, 0.5)
    T_bar = np.asarray(implicit_step_matrix(X))
    np.testing.assert_allclose((np.eye(4) - X) @ T_bar, np.eye(4), rtol=0, atol=64 * EPS)
    # both are exact to first order: T(X, inf) - T-bar(X) = X/2 - X + O(|X|^2)
    small = 1e-4 * X
    gap = np.asarray(step(small)) - np.asarray(implicit_step_matrix(small))
    np.testing.assert_allclose(gap, -small / 2, rtol=0, atol=4 * np.abs(small).max() ** 2)


@pytest.mark.parametrize("seed", [0, 1])
def test_predictive_euler_step_is_the_exact_linear_step(seed):
    """For x' = A x + B u, Euler integration of (a~, B~) (eq. 27) is the exact zero-order-
    hold step e^{A dt} x + int_0^dt e^{A s} ds B u: eq. (26) is exact on linear plants."""
    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    plant = LinearPlant(A, B)
    x, u, dt = rng.normal(size=4), rng.normal(size=2), 0.05
    a_tilde, b_tilde = predictive_dynamics(plant, jnp.asarray(x), dt)
    euler = x + dt * (np.asarray(a_tilde) + np.asarray(b_tilde) @ u)
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4:] = A * dt, B * dt
    flow = scipy.linalg.expm(block)
    exact = flow[:4, :4] @ x + flow[:4, 4:] @ u
    np.testing.assert_allclose(euler, exact, rtol=0, atol=256 * EPS * np.abs(exact).max())
    # with n Euler sub-steps instead (method n), the step is n Euler steps of the plant
    a_n, b_n = predictive_dynamics(plant, jnp.asarray(x), dt, method=3)
    z = x
    for _ in range(3):
        z = z + dt / 3 * (A @ z + B @ u)
    np.testing.assert_allclose(x + dt * (a_n + b_n @ u), z, rtol=0, atol=1e-13)


def test_validation():
    plant = plants.double_integrator(1)
    with pytest.raises(ValueError, match="square matrix"):
        step_matrix(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="X must be finite"):
        step_matrix(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="n must be a positive integer"):
        euler_step_matrix(np.eye(2), 0)
    with pytest.raises(ValueError, match="method must be one of"):
        predictive_dynamics(plant, jnp.zeros(2), DT, method="rk4")
    with pytest.raises(ValueError, match="dt must be positive"):
        predictive_dynamics(plant, jnp.zeros(2), 0.0)
    with pytest.raises(ValueError, match="x must have shape"):
        predictive_dynamics(plant, jnp.zeros(3), DT)
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        predictive_dynamics("plant", jnp.zeros(2), DT)
