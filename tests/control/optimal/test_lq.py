"""Fixed-final-state LQ (Nori & Frezza eqs. (20)-(23)): Gramian, reaching, optimality,
the minimum-energy closed form (eq. (11)) and minimum jerk (eq. (40), Table 4)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.optimal.lq import (
    FixedFinalStateLQ,
    MinimumJerk,
    _check_controllable,
    controllability_gramian,
    integrator_chain,
    minimum_energy,
)
from reachkit.control.optimal.minimum_jerk import minimum_jerk, quintic_coefficients, quintic_state
from reachkit.sim import reference_solution


def random_spd(rng, n, *, semi=False):
    """A random symmetric positive definite (or semidefinite, rank n - 1) matrix."""
    L = rng.normal(size=(n, n - 1 if semi else n))
    return L @ L.T + (0.0 if semi else 0.1 * np.eye(n))


def random_system(rng, n, m):
    """A random (A, B) with eigenvalues of A of order one."""
    return rng.normal(size=(n, n)) / np.sqrt(n), rng.normal(size=(n, m))


def scipy_gramian(A, B, T, Rinv):
    """int_0^T e^{As} B R^-1 B^T e^{A^T s} ds by adaptive quadrature."""

    def integrand(s):
        E = scipy.linalg.expm(A * s)
        return E @ B @ Rinv @ B.T @ E.T

    return scipy.integrate.quad_vec(integrand, 0.0, T, epsabs=1e-13, epsrel=1e-12)[0]


def sine_basis(t, m, T):
    """(m, 4 m): sin(j pi t / T), j = 1..4, on each input; zero at t = 0 and T."""
    return jnp.kron(jnp.eye(m), jnp.sin(jnp.arange(1, 5) * jnp.pi * t / T))


@functools.partial(
    jax.jit,
    compiler_options={"xla_backend_optimization_level": 0},  # compiles 2-3x faster
)
def reference_final(problem, z0, zf, perturbation):
    """z(T) and the cost 1/2 int (z'Qz + v'Rv) of z' = A z + B v by the adaptive
    reference (diffrax Dopri8 to 1e-12 per step), where v = the LQ control +
    sine_basis(t) @ perturbation."""
    A, B, Q, R = problem.A, problem.B, problem.Q, problem.R
    m = B.shape[1]

    def f(y, t):
        z = y[:-1]
        v = problem.control(z0, zf, t) + sine_basis(t, m, problem.T) @ perturbation
        return jnp.append(A @ z + B @ v, 0.5 * (z @ Q @ z + v @ R @ v))

    y = reference_solution(f, jnp.append(z0, 0.0), problem.T)
    return y[:-1], y[-1]


@pytest.mark.parametrize("T", [0.3, 1.0, 2.5])
def test_gramian_of_double_integrator_is_closed_form(T, close):
    A, B = integrator_chain(2, 1)
    expected = np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    close("W_T", controllability_gramian(A, B, T), expected, rtol=1e-12)
    close("jit W_T", jax.jit(controllability_gramian)(A, B, T), expected, rtol=1e-12)


def test_weighted_gramian_matches_quadrature(close):
    rng = np.random.default_rng(0)
    A, B = random_system(rng, 4, 2)
    R = random_spd(rng, 2)
    ours = controllability_gramian(A, B, 1.7, R)
    close("R-weighted W_T", ours, scipy_gramian(A, B, 1.7, np.linalg.inv(R)), rtol=1e-10)


@pytest.mark.slow
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    shape=st.sampled_from([(2, 1), (4, 2)]),  # (n, m): few shapes, few compilations
    seed=st.integers(0, 2**32 - 1),
    T=st.floats(0.5, 2.0),
    weighted=st.booleans(),
)
def test_lq_solution_reaches_goal(shape, seed, T, weighted):
    (n, m), rng = shape, np.random.default_rng(seed)
    A, B = random_system(rng, n, m)
    assume(np.linalg.cond(controllability_gramian(A, B, T)) < 1e6)
    Q = random_spd(rng, n, semi=True) if weighted else np.zeros((n, n))
    R = random_spd(rng, m) + np.eye(m) if weighted else np.eye(m)
    problem = FixedFinalStateLQ(A, B, Q, R, T)
    # The closed form loses accuracy as eps e^(2 mu T) (see FixedFinalStateLQ).
    assume(np.linalg.eigvals(problem.hamiltonian).real.max() * T < 5)
    z0, zf = rng.normal(size=n), rng.normal(size=n)
    end, _ = reference_final(problem, z0, zf, np.zeros(4 * m))
    scale = 1 + np.abs(zf).max()
    assert np.abs(end - zf).max() < 1e-6 * scale, f"reference z(T) {end} != zf {zf}"
    nominal = jax.vmap(lambda t: problem.nominal_state(z0, zf, t))(jnp.array([0.0, T]))
    assert np.abs(nominal - np.stack([z0, zf])).max() < 1e-8 * scale


def test_lq_control_is_optimal_among_reaching_controls():
    """Perturbations in the null space of the reaching constraint raise the cost (20)
    quadratically and symmetrically: the first variation of the cost vanishes."""
    rng = np.random.default_rng(3)
    n, m, T = 4, 2, 1.5
    A, B = random_system(rng, n, m)
    problem = FixedFinalStateLQ(A, B, random_spd(rng, n, semi=True), random_spd(rng, m), T)
    z0, zf = rng.normal(size=n), rng.normal(size=n)

    nodes, weights = np.polynomial.legendre.leggauss(40)
    s = 0.5 * T * (nodes + 1)
    reach = sum(
        0.5 * T * w * scipy.linalg.expm(A * (T - si)) @ B @ np.asarray(sine_basis(si, m, T))
        for si, w in zip(s, weights, strict=True)
    )
    coefficients = scipy.linalg.null_space(reach) @ rng.normal(size=8 - n)
    costs = {}
    for eps in (-0.1, 0.0, 0.1):
        end, costs[eps] = reference_final(problem, z0, zf, eps * coefficients)
        assert np.abs(end - zf).max() < 1e-8, f"perturbed control misses zf by {end - zf}"
    up, down = costs[0.1] - costs[0.0], costs[-0.1] - costs[0.0]
    assert up > 0 and down > 0, f"cost {costs} not minimal at the LQ control"
    assert abs(up - down) < 1e-6 * up, f"first variation {up - down} != 0"


def test_q_zero_matches_minimum_energy_closed_form(close):
    """Eq. (11): v = R^-1 B^T e^{A^T (T-t)} W_T^-1 (zf - e^{AT} z0), W_T R^-1-weighted."""
    rng = np.random.default_rng(1)
    A, B = random_system(rng, 4, 2)
    R, T = random_spd(rng, 2), 1.2
    problem = FixedFinalStateLQ(A, B, np.zeros((4, 4)), R, T)
    W = scipy_gramian(A, B, T, np.linalg.inv(R))
    for t in (0.0, 0.4, 1.2):
        H2 = np.linalg.solve(R, B.T) @ scipy.linalg.expm(A.T * (T - t)) @ np.linalg.inv(W)
        H1 = -H2 @ scipy.linalg.expm(A * T)
        ours = problem.gains(t)
        close(f"H1({t})", ours[0], H1, rtol=1e-8)
        close(f"H2({t})", ours[1], H2, rtol=1e-8)
    ours = minimum_energy(A, B, T).gains(0.4)[1]
    W = scipy_gramian(A, B, T, np.eye(2))
    close("minimum_energy H2", ours, B.T @ scipy.linalg.expm(A.T * 0.8) @ np.linalg.inv(W))


@pytest.fixture(scope="session")
def trajectory_and_control(fast_jit):
    """`(problem, z0, zf, t) -> (states (len(t), n), controls (len(t), m))`, compiled."""
    return fast_jit(_trajectory_and_control)


def _trajectory_and_control(problem, z0, zf, t):
    states = jax.vmap(lambda t: problem.nominal_state(z0, zf, t))(t)
    return states, jax.vmap(lambda t: problem.control(z0, zf, t))(t)


def test_minimum_jerk_matches_flash_hogan_and_table4(trajectory_and_control, close):
    """Rest to rest: the quintic y0 + (yf - y0)(10 s^3 - 15 s^4 + 6 s^5) of
    `minimum_jerk`, and Table 4's expressions written with (y0 - yf)."""
    T = 0.8
    problem = MinimumJerk(2, T)
    y0, yf = np.array([0.2, -0.3]), np.array([0.5, 0.4])
    z0, zf = np.append(y0, [0.0, 0.0]), np.append(yf, [0.0, 0.0])
    t = np.linspace(0.0, T, 9)
    s = t / T
    states, controls = trajectory_and_control(problem, z0, zf, t)
    p, v, a = jax.vmap(lambda t: minimum_jerk(y0, yf, T, t))(t)
    close("position", states[:, :2], p, rtol=1e-10)
    close("velocity", states[:, 2:], v, rtol=1e-10)
    close("v = acceleration", controls, a, rtol=1e-10)
    d = y0 - yf
    table4_v = np.outer(180 * t**2 / T**4 - 120 * t**3 / T**5 - 60 * t / T**3, d)
    table4_y = y0 + np.outer(15 * s**4 - 6 * s**5 - 10 * s**3, d)
    table4_yd = np.outer(60 * t**3 / T**4 - 30 * t**4 / T**5 - 30 * t**2 / T**3, d)
    close("Table 4 zeta", controls, table4_v, rtol=1e-10)
    close("Table 4 z_d position", states[:, :2], table4_y, rtol=1e-10)
    close("Table 4 z_d velocity", states[:, 2:], table4_yd, rtol=1e-10)


def test_minimum_jerk_with_boundary_velocities_is_the_quintic(trajectory_and_control, close):
    T, problem = 1.3, MinimumJerk(2, 1.3)
    z0, zf = np.array([0.1, 0.3, 0.7, -1.0]), np.array([-0.4, 0.2, -0.2, 0.5])
    zero = np.zeros(2)
    c = quintic_coefficients((z0[:2], z0[2:], zero), (zf[:2], zf[2:], zero), T)
    t = np.linspace(0.0, T, 7)
    p, v, a = jax.vmap(lambda t: quintic_state(c, t))(t)
    states, controls = trajectory_and_control(problem, z0, zf, t)
    close("z", states, np.concatenate([p, v], axis=1), rtol=1e-10)
    close("v", controls, a, rtol=1e-10)


def test_feedback_gain_of_scalar_integrator_is_minus_one_over_time_to_go(close):
    problem = minimum_energy(np.zeros((1, 1)), np.ones((1, 1)), 2.0)
    close("G(0.5)", problem.feedback_gain(0.5), [[-1 / 1.5]], rtol=1e-12)


def test_gains_jit_vmap_without_nans():
    problem = FixedFinalStateLQ(*integrator_chain(2, 2), np.eye(4), np.eye(2), 1.0)
    H1, H2 = jax.jit(jax.vmap(problem.gains))(jnp.linspace(0.0, 1.0, 11))
    assert H1.shape == H2.shape == (11, 2, 4)
    assert np.all(np.isfinite(H1)) and np.all(np.isfinite(H2))


@pytest.mark.parametrize(
    ("A", "B", "Q", "R", "T", "message"),
    [
        (np.zeros((2, 3)), np.ones((2, 1)), np.zeros((2, 2)), np.eye(1), 1.0, "square"),
        (np.zeros((2, 2)), np.ones((3, 1)), np.zeros((2, 2)), np.eye(1), 1.0, "B must have"),
        (np.zeros((2, 2)), np.ones((2, 1)), np.zeros((3, 3)), np.eye(1), 1.0, "Q must have"),
        (np.eye(2, k=1), [[0], [1]], [[0, 1], [0, 0]], np.eye(1), 1.0, "symmetric"),
        (np.eye(2, k=1), [[0], [1]], -np.eye(2), np.eye(1), 1.0, "semidefinite"),
        (np.eye(2, k=1), [[0], [1]], np.eye(2), [[0.0]], 1.0, "positive definite"),
        (np.eye(2, k=1), [[0], [1]], np.eye(2), np.eye(1), 0.0, "positive"),
        (np.eye(2, k=1), [[0], [1]], np.eye(2), np.eye(1), np.nan, "finite"),
        (np.diag([1.0, 2.0]), [[1], [0]], np.eye(2), np.eye(1), 1.0, "controllable"),
        ([[800.0]], [[1.0]], np.eye(1), np.eye(1), 1.0, "finite controllability Gramian"),
    ],
)
def test_invalid_problems_raise(A, B, Q, R, T, message):
    with pytest.raises(ValueError, match=message):
        FixedFinalStateLQ(A, B, Q, R, T)


@pytest.mark.parametrize(
    ("detuning", "refused"), [(0.0, True), (1e-7, True), (1e-6, True), (1e-5, False), (1e-4, False)]
)
def test_controllability_is_decided_with_the_error_bound_of_the_gramian(detuning, refused):
    """A = diag(-1, -1 - d), B = [1, 1], T = 1 s: uncontrollable for d = 0. With
    w(a) = (1 - e^-a) / a, W_T = [[w(2), w(2 + d)], [w(2 + d), w(2 + 2d)]] and
    sigma_min / sigma_max = c d^2 + O(d^3), c = (log w)''(2) / 4 = 0.0172. The check
    refuses when sigma_min <= 2 eps sigma_max + delta; for this pair |X|_F = 2 sqrt(2),
    |L(X)| = 3.7 and delta = 162 eps sigma_max, so the boundary is
    c d^2 = 164 eps = 3.6e-14, d = 1.5e-6: d = 1e-7 (ratio 1.7e-16) and d = 1e-6
    (1.7e-14, accepted by the rank test alone, which treats W_T as exact) are refused,
    d = 1e-5 (1.7e-12) and 1e-4 accepted."""
    A, B = np.diag([-1.0, -1.0 - detuning]), np.ones((2, 1))
    if refused:
        with pytest.raises(ValueError, match="controllable.*singular values"):
            minimum_energy(A, B, 1.0)
    else:
        minimum_energy(A, B, 1.0)


def exactly_uncontrollable_pair(rng, n, m, k):
    """(A (n, n), B (n, m)) = (P^-1 M P / 8, P^-1 B0) with M = [[M11, M12], [0, M22]]
    and B0 = [B1; 0] (the last k rows uncontrolled), M in integers -8..8, B0 in -2..2
    and P unimodular (integer, det +-1, so P^-1 is integer): every product is an
    integer product, so the float64 pair is the exact one. Also returns P, M, B0."""
    c = n - k
    M = rng.integers(-8, 9, size=(n, n))
    M[c:, :c] = 0
    B0 = rng.integers(-2, 3, size=(n, m))
    B0[c:] = 0
    lower = np.tril(rng.integers(-1, 2, size=(n, n)), -1) + np.eye(n, dtype=int)
    upper = np.triu(rng.integers(-1, 2, size=(n, n)), 1) + np.eye(n, dtype=int)
    P = (lower @ upper)[rng.permutation(n)]
    P_inv = np.rint(np.linalg.inv(P)).astype(int)
    assert np.array_equal(P_inv @ P, np.eye(n, dtype=int))
    return (P_inv @ M @ P) / 8.0, (P_inv @ B0).astype(float), P, M, B0


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 5),
    m=st.integers(1, 2),
    data=st.data(),
    seed=st.integers(0, 2**32 - 1),
    T=st.floats(0.2, 3.0),
)
def test_exactly_uncontrollable_pairs_are_refused(n, m, data, seed, T):
    """P A = (M / 8) P and P B = B0 hold exactly (checked in integers), so the last k
    rows of P span a left invariant subspace of A orthogonal to B: (A, B) is
    uncontrollable in float64, and the check must refuse it whatever the rounding."""
    k = data.draw(st.integers(1, n), label="uncontrollable block size")
    A, B, P, M, B0 = exactly_uncontrollable_pair(np.random.default_rng(seed), n, m, k)
    A8 = (8 * A).astype(int)
    assert np.array_equal(8 * A, A8) and np.array_equal(P @ A8, M @ P)
    assert np.array_equal(P @ B.astype(int), B0)
    with pytest.raises(ValueError, match="must be controllable"):
        minimum_energy(A, B, T)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(2, 5),
    m=st.integers(1, 2),
    seed=st.integers(0, 2**32 - 1),
    T=st.floats(0.5, 2.0),
)
def test_well_conditioned_controllable_pairs_are_accepted(n, m, seed, T):
    """cond(W_T) < 1e6 by quadrature: sigma_min >= 1e-6 sigma_max, far above the
    check's n eps sigma_max + delta for eigenvalues of A of order one (delta of order
    |L(X)| (4 n + 1) |X|_F u |F|, a few hundred eps sigma_max)."""
    A, B = random_system(np.random.default_rng(seed), n, m)
    assume(np.linalg.cond(scipy_gramian(A, B, T, np.eye(m))) < 1e6)
    _check_controllable(A, B, T)


@pytest.mark.parametrize(("order", "dim"), [(2, 1), (2, 2), (3, 2)])
@pytest.mark.parametrize("T", [0.01, 1.0, 10.0])
def test_integrator_chains_are_accepted_over_reaching_horizons(order, dim, T):
    """The callers' pairs (joints and task outputs (29), (35); minimum jerk's triple
    integrator) from 10 ms to 10 s, cond(W_T) up to 7e10 (the triple integrator at
    10 ms)."""
    _check_controllable(*(np.asarray(v) for v in integrator_chain(order, dim)), T)
