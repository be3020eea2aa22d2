"""Finite-horizon LQR, discrete and continuous time: python-control's infinite-horizon
gains as the limit, brute-force least squares over the whole horizon, the continuous
limit of zero-order-hold discretizations, validation, status and transformations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import control
import reachkit  # noqa: F401  (enables float64)
from reachkit.control.optimal import DiscreteLQ, continuous_lqr, discrete_lqr, stationary_lqr

EPS = np.finfo(float).eps
GRID = 11  # output times of the continuous solves: one compilation for all the tests


def random_psd(rng, n, rank=None):
    factor = rng.normal(size=(n, n if rank is None else rank))
    return factor @ factor.T


def random_system(rng, nx, nu):
    """(A, B) with A's eigenvalues of order one (some unstable) and B generic."""
    return rng.normal(size=(nx, nx)) / np.sqrt(nx) * 1.2, rng.normal(size=(nx, nu))


def zoh(A, B, dt):
    """Zero-order-hold discretization (A_d, B_d) = (e^{A dt}, int_0^dt e^{As} ds B), from
    the block exponential exp([[A, B], [0, 0]] dt) (Van Loan 1978)."""
    nx, nu = B.shape
    block = np.zeros((nx + nu, nx + nu))
    block[:nx, :nx], block[:nx, nx:] = A, B
    flow = scipy.linalg.expm(block * dt)
    return flow[:nx, :nx], flow[:nx, nx:]


def test_long_horizon_first_gain_converges_to_dlqr():
    """The Riccati recursion's distance to the stationary solution S_inf obeys the exact
    identity (the Riccati difference equation, de Souza, Gevers & Goodwin 1986)

        S_k - S_inf = (A - B L_k)^T (S_{k+1} - S_inf) (A - B K),

    K, S_inf `control.dlqr`'s: checked at every knot, to the round-off of the products
    and of the DARE solution (its residual is checked first). Unrolled,
    S_0 - S_inf = Phi^T (Q_f - S_inf) Acl^N with Acl = A - B K stable (rho < 1), so the
    first gain converges geometrically, and at N = 300 (rho^300 < 1e-15) L_0 equals K
    to round-off (1e-12 relative: the recursion's per-step round-off, damped by the
    contraction)."""
    rng = np.random.default_rng(1)
    A, B = random_system(rng, 4, 2)
    Q, R, Qf = random_psd(rng, 4) + np.eye(4), random_psd(rng, 2) + np.eye(2), np.zeros((4, 4))
    K, S_inf, poles = control.dlqr(A, B, Q, R)
    rho = np.abs(poles).max()
    assert rho < 0.95
    scale = np.abs(S_inf).max()
    gain = np.linalg.solve(R + B.T @ S_inf @ B, B.T @ S_inf @ A)
    dare = A.T @ S_inf @ A - S_inf - A.T @ S_inf @ B @ gain + Q
    assert np.abs(dare).max() <= 1e-13 * scale
    solution = discrete_lqr(A, B, Q, R, Qf, horizon=300)
    S, L = np.asarray(solution.S), np.asarray(solution.gains)
    closed = A - B @ K
    for k in range(300):
        predicted = (A - B @ L[k]).T @ (S[k + 1] - S_inf) @ closed
        np.testing.assert_allclose(S[k] - S_inf, predicted, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(solution.gains[0], K, rtol=0, atol=1e-12 * np.abs(K).max())
    np.testing.assert_allclose(solution.S[0], S_inf, rtol=0, atol=1e-11 * scale)
    assert bool(solution.ok)


def test_long_horizon_continuous_gain_converges_to_lqr():
    """K(0) of the Riccati ODE over T -> control.lqr's gain: the error decays as
    e^{-2 lambda T}, lambda = -max Re eig(A - B K) > 0; with T = 40 / lambda it is below
    e^{-80}. What is left is the integration error: diffrax's rtol = 1e-10 per step on a
    backward-stable (contracting) flow, allowed 1e-8 relative."""
    rng = np.random.default_rng(2)
    A, B = random_system(rng, 3, 2)
    Q, R, Qf = np.eye(3), np.diag([1.0, 2.0]), np.eye(3)
    K, S_inf, poles = control.lqr(A, B, Q, R)
    decay = -poles.real.max()
    T = 40.0 / decay
    solution = continuous_lqr(A, B, Q, R, Qf, T, ts=np.linspace(0.0, T, GRID))
    assert bool(solution.ok)
    np.testing.assert_allclose(solution.gains[0], K, rtol=0, atol=1e-8 * np.abs(K).max())
    np.testing.assert_allclose(solution.S[0], S_inf, rtol=0, atol=1e-8 * np.abs(S_inf).max())
    np.testing.assert_allclose(solution.S[-1], Qf, atol=1e-14)  # S(T) = Q_f


@pytest.fixture(scope="module")
def solve_small():
    """One jitted solve shared by the least-squares properties (one compilation)."""
    return jax.jit(lambda problem: problem.solve())


def least_squares(A, B, Q, R, Qf, target, x0):
    """The optimal controls U (N, nu) and cost of the whole-horizon quadratic: stack
    X = [x_0; ...; x_N] = Phi x0 + Gamma U and minimize (X - r)'Qbar(X - r) + U'Rbar U."""
    N, nx, nu = B.shape
    Phi = np.zeros(((N + 1) * nx, nx))
    Gamma = np.zeros(((N + 1) * nx, N * nu))
    transition = np.eye(nx)
    Phi[:nx] = transition
    for k in range(N):
        rows = slice((k + 1) * nx, (k + 2) * nx)
        Phi[rows] = A[k] @ Phi[k * nx : (k + 1) * nx]
        Gamma[rows] = A[k] @ Gamma[k * nx : (k + 1) * nx]
        Gamma[rows, k * nu : (k + 1) * nu] = B[k]
    Qbar = scipy.linalg.block_diag(*Q, Qf)
    Rbar = scipy.linalg.block_diag(*R)
    residual = Phi @ x0 - target.ravel()
    hessian = Gamma.T @ Qbar @ Gamma + Rbar
    U = -np.linalg.solve(hessian, Gamma.T @ Qbar @ residual)
    X = residual + Gamma @ U
    return U.reshape(N, nu), X @ Qbar @ X + U @ Rbar @ U, np.linalg.cond(hessian)


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1))
def test_recursion_equals_brute_force_least_squares(solve_small, seed):
    """Time-varying A_k, B_k, Q_k (some singular), R_k, a final weight and a moving
    target: the recursion's closed-loop controls from x0 and its V_0(x0) equal the
    least-squares optimum over the whole horizon to round-off: 100 cond(H) eps relative,
    H the stacked Hessian (the forward error of either solve is about cond(H) eps)."""
    rng = np.random.default_rng(seed)
    N, nx, nu = 5, 3, 2
    A = rng.normal(size=(N, nx, nx))
    B = rng.normal(size=(N, nx, nu))
    Q = np.stack([random_psd(rng, nx, rank=2) for _ in range(N)])
    R = np.stack([random_psd(rng, nu) + 0.1 * np.eye(nu) for _ in range(N)])
    Qf = random_psd(rng, nx)
    target = rng.normal(size=(N + 1, nx))
    x0 = rng.normal(size=nx)
    solution = solve_small(DiscreteLQ(A, B, Q, R, Qf, target=target))
    x, controls = x0, []
    for k in range(N):
        controls.append(np.asarray(solution.control(jnp.asarray(x), k)))
        x = A[k] @ x + B[k] @ controls[-1]
    U, cost, condition = least_squares(A, B, Q, R, Qf, target, x0)
    bound = 100 * condition * EPS  # forward error of the solves, with margin
    assert bound < 1e-8  # R_k >= 0.1 I keeps H well conditioned: the test discriminates
    np.testing.assert_allclose(np.array(controls), U, rtol=0, atol=bound * np.abs(U).max())
    np.testing.assert_allclose(solution.cost_to_go(jnp.asarray(x0)), cost, rtol=bound)
    assert bool(solution.ok)


def test_constant_matrices_broadcast_over_the_horizon(solve_small):
    """Constant (A, B, Q, R) and one target equal their explicit stacks, bit for bit."""
    rng = np.random.default_rng(3)
    A, B = random_system(rng, 3, 2)
    Q, R, Qf, r = np.eye(3), np.eye(2), 2 * np.eye(3), rng.normal(size=3)
    constant = solve_small(DiscreteLQ(A, B, Q, R, Qf, horizon=5, target=r))
    stacks = [np.broadcast_to(M, (5, *M.shape)) for M in (A, B, Q, R)]
    stacked = solve_small(DiscreteLQ(*stacks, Qf, target=np.broadcast_to(r, (6, 3))))
    for name in ("gains", "feedforward", "S", "s", "c"):
        np.testing.assert_array_equal(getattr(constant, name), getattr(stacked, name))


def test_discrete_gains_converge_to_continuous_as_dt_shrinks():
    """ZOH discretization A_d = e^{A dt}, B_d = int e^{As} ds B, Q_d = Q dt, R_d = R dt
    (the Riemann sums of the continuous cost): the discrete L_k differs from K(k dt) by
    O(dt). Halving dt halves the largest gain error over the grid t = 0, 0.1, ..., 1 s
    (ratio within [1.8, 2.2]: first order, the O(dt^2) remainder small at these dt)."""
    rng = np.random.default_rng(4)
    A, B = random_system(rng, 3, 2)
    Q, R, Qf, T = np.eye(3), np.eye(2), np.eye(3), 1.0
    grid = np.linspace(0.0, T, GRID)
    K = np.asarray(continuous_lqr(A, B, Q, R, Qf, T, ts=grid).gains)
    errors = []
    for dt in (T / 100, T / 200):
        Ad, Bd = zoh(A, B, dt)
        N = round(T / dt)
        L = np.asarray(discrete_lqr(Ad, Bd, Q * dt, R * dt, Qf, horizon=N).gains)
        every = N // 10
        L_on_grid = np.concatenate([L[::every], L[-1:]])  # t = 0, 0.1, ..., 0.9, (1 - dt)
        errors.append(np.abs(L_on_grid - K).max())
    assert 1.8 <= errors[0] / errors[1] <= 2.2, errors
    assert errors[1] < 0.05 * np.abs(K).max()


def test_time_varying_continuous_plant():
    """B(t) = (1 + t) B as a callable, the solve jitted over T and ts: S(t) equals
    SciPy's solve_ivp (RK45 to 1e-11) of the same Riccati equation, an independent
    integrator (1e-8 relative: both tolerances with margin), and K = R^-1 B(t)' S(t)."""
    rng = np.random.default_rng(5)
    A, B = random_system(rng, 3, 2)
    Q, R, Qf, T = np.eye(3), np.eye(2), np.eye(3), 1.0
    ts = np.linspace(0.0, T, GRID)
    solve = jax.jit(lambda T, ts: continuous_lqr(A, lambda t: (1 + t) * B, Q, R, Qf, T, ts=ts))
    solution = solve(T, ts)  # traced horizon and output times

    def backward(tau, flat):  # dS/dtau at t = T - tau
        S, Bt = flat.reshape(3, 3), (1 + T - tau) * B
        return (A.T @ S + S @ A - S @ Bt @ np.linalg.solve(R, Bt.T @ S) + Q).ravel()

    reference = (
        scipy.integrate.solve_ivp(
            backward, (0.0, T), Qf.ravel(), t_eval=T - ts[::-1], rtol=1e-11, atol=1e-13
        )
        .y.T[::-1]
        .reshape(-1, 3, 3)
    )
    np.testing.assert_allclose(solution.S, reference, rtol=0, atol=1e-8 * np.abs(reference).max())
    expected = (
        np.einsum("ab,kbc->kac", np.linalg.solve(R, B.T), reference) * (1 + ts)[:, None, None]
    )
    np.testing.assert_allclose(solution.gains, expected, rtol=0, atol=1e-8 * np.abs(expected).max())
    assert bool(solution.ok)


def test_jit_vmap_grad(solve_small):
    """vmap over targets equals one solve per target; the gradient of V_0(x0) with
    respect to the control weight is finite and matches a central difference. (The
    brute-force test's shapes, so the one-by-one solves reuse its compilation.)"""
    rng = np.random.default_rng(6)
    A, B = random_system(rng, 3, 2)
    x0 = jnp.array([1.0, -0.5, 0.2])

    def value(rho, target, solve=DiscreteLQ.solve):
        problem = DiscreteLQ(A, B, np.eye(3), rho * jnp.eye(2), np.eye(3), horizon=5, target=target)
        return solve(problem).cost_to_go(x0)

    def one(rho, target):
        return value(rho, target, solve_small)

    targets = jnp.asarray(rng.normal(size=(3, 3)))
    batched = jax.jit(jax.vmap(value, in_axes=(None, 0)))(0.5, targets)
    np.testing.assert_allclose(batched, [one(0.5, t) for t in targets], rtol=1e-13)
    grad = jax.jit(jax.grad(value))(0.5, targets[0])
    h = 1e-5  # central difference: truncation O(h^2), round-off O(eps / h)
    central = (one(0.5 + h, targets[0]) - one(0.5 - h, targets[0])) / (2 * h)
    assert np.isfinite(grad)
    np.testing.assert_allclose(grad, central, rtol=1e-7)


def test_status_reports_a_failed_factorization_inside_jit():
    """Validation is skipped for traced arguments, so an indefinite R reaches the
    recursion; the factorization of H fails and `ok` is False (not silent garbage)."""
    A, B = np.eye(2), np.array([[0.0], [1.0]])

    @jax.jit
    def ok(R):
        return DiscreteLQ(A, B, np.eye(2), R, np.zeros((2, 2)), horizon=3).solve().ok

    assert bool(ok(jnp.eye(1)))
    assert not bool(ok(-jnp.eye(1)))


def test_stationary_lqr_is_dlqr_and_serves_uncontrollable_constant_states():
    """Controllable (A, B): the first knot equals `control.dlqr`'s gain to the bound of
    the test above (1e-12 relative: the horizon 300 contracts the initial error below
    round-off), and `change` is |L_0 - L_150| / |L_0| of `discrete_lqr`'s knots (to
    that bound on each gain). With a constant state appended (x = [x_c; 1], A = [[A_c,
    a], [0, 1]]: an uncontrollable mode of eigenvalue 1, outside a DARE solver's
    assumptions) and Q = 0 on it, the recursion's x_c block is the original one
    (A is block triangular and Q, B vanish on the constant), so the gain's x_c columns
    are the same gain, to the same bound; the constant's column steers to the
    least-cost steady state: L [x_c*; 1] = -u* with x_c* = A_c x_c* + a + B u*, from
    the KKT system of min x'Qx + u'Ru, to the gain's bound and the KKT solve's
    round-off (64 eps cond(KKT))."""
    rng = np.random.default_rng(3)
    A, B = random_system(rng, 3, 2)
    Q, R = random_psd(rng, 3) + np.eye(3), random_psd(rng, 2) + np.eye(2)
    K, _, _ = control.dlqr(A, B, Q, R)
    bound = 1e-12 * np.abs(K).max()
    result = stationary_lqr(A, B, Q, R, 300)
    np.testing.assert_allclose(result.gain, K, rtol=0, atol=bound)
    solution = discrete_lqr(A, B, Q, R, np.zeros((3, 3)), horizon=300)
    gains = np.asarray(solution.gains)
    change = np.linalg.norm(gains[0] - gains[150]) / np.linalg.norm(gains[0])
    assert abs(result.change - change) <= 2 * np.sqrt(6) * bound / np.linalg.norm(gains[0])
    # cond(R + B'S_1 B): S_1 to the same relative bound, which moves cond by at most
    # 2 cond times it.
    cond = np.linalg.cond(R + B.T @ np.asarray(solution.S[1]) @ B)
    assert result.condition == pytest.approx(cond, rel=2 * cond * 1e-12)
    A1, B1, Q1, a = _with_constant(A, B, Q, rng)
    gain = stationary_lqr(A1, B1, Q1, R, 300).gain
    np.testing.assert_allclose(gain[:, :3], K, rtol=0, atol=bound)
    kkt = np.block(
        [
            [Q, np.zeros((3, 2)), (A - np.eye(3)).T],
            [np.zeros((2, 3)), R, B.T],
            [A - np.eye(3), B, np.zeros((3, 3))],
        ]
    )
    steady = np.linalg.solve(kkt, np.concatenate([np.zeros(5), -a]))
    x_star, u_star = steady[:3], steady[3:5]
    kkt_error = 64 * EPS * np.linalg.cond(kkt) * np.abs(steady).max()
    atol = bound * (np.abs(x_star).sum() + 1) + (np.abs(gain).sum(axis=1).max() + 1) * kkt_error
    np.testing.assert_allclose(-gain @ np.append(x_star, 1.0), u_star, rtol=0, atol=atol)
    with pytest.raises(ValueError, match="steps must be an integer >= 2"):
        stationary_lqr(A, B, Q, R, 1)
    with pytest.raises(ValueError, match="positive semidefinite"):
        stationary_lqr(A, B, -Q, R, 10)
    with pytest.raises(ValueError, match="B must have shape"):
        stationary_lqr(A, B[:2], Q, R, 10)


def _with_constant(A, B, Q, rng):
    """(A, B, Q) with the constant state 1 appended (offset a of the dynamics), and a."""
    a = rng.normal(size=3)
    A1 = np.block([[A, a[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    B1 = np.vstack([B, np.zeros((1, 2))])
    Q1 = np.zeros((4, 4))
    Q1[:3, :3] = Q
    return A1, B1, Q1, a


SOLVERS = {
    "discrete": (DiscreteLQ, {"Qf": np.eye(2), "horizon": 5}),
    "continuous": (continuous_lqr, {"Qf": np.eye(2), "T": 1.0}),
}


@pytest.mark.parametrize(
    ("solver", "arguments", "message"),
    [
        ("discrete", {"A": np.ones((2, 3))}, "A must have shape"),
        ("discrete", {"B": np.ones((3, 1))}, "B must have shape"),
        ("discrete", {"Q": np.diag([1.0, -1.0])}, "positive semidefinite"),
        ("discrete", {"Q": np.array([[1.0, 1.0], [0.0, 1.0]])}, "symmetric"),
        ("discrete", {"R": np.zeros((1, 1))}, "positive definite"),
        ("discrete", {"R": np.eye(2)}, "R"),
        ("discrete", {"Qf": np.diag([1.0, -1e-3])}, "positive semidefinite"),
        ("discrete", {"A": np.full((2, 2), np.nan)}, "finite"),
        ("discrete", {"horizon": None}, "give the horizon"),
        ("discrete", {"horizon": 0}, "positive integer"),
        ("discrete", {"A": np.ones((4, 2, 2))}, "horizons of the arguments disagree"),
        ("discrete", {"target": np.ones((3, 2))}, "horizons of the arguments disagree"),
        ("discrete", {"target": np.ones(3)}, "target"),
        ("discrete", {"noise_cov": -np.eye(2)}, "positive semidefinite"),
        ("continuous", {"T": 0.0}, "T \\(horizon, s\\) must be positive"),
        ("continuous", {"ts": [0.0, 2.0]}, "ts must be ascending"),
        ("continuous", {"ts": [0.5, 0.2]}, "ts must be ascending"),
        ("continuous", {"B": lambda t: jnp.ones((3, 1))}, "B\\(t\\) must have shape"),
        ("continuous", {"R": -np.eye(1)}, "positive definite"),
        ("continuous", {"Q": np.diag([1.0, -1.0])}, "positive semidefinite"),
    ],
)
def test_validation(solver, arguments, message):
    function, extra = SOLVERS[solver]
    problem = {"A": np.eye(2), "B": np.ones((2, 1)), "Q": np.eye(2), "R": np.eye(1)}
    problem |= extra | arguments
    with pytest.raises(ValueError, match=message):
        function(**problem)


def test_benchmark_runs_and_its_implementations_agree():
    """reachkit.benchmarks.lqr at quick size: positive times, the jitted recursion and
    the NumPy/SciPy loop give the same gains (round-off: 1e-12 of max |L|), the first
    gain equals control.dlqr's (the horizon has converged), and the report prints."""
    import io

    from rich.console import Console

    from reachkit.benchmarks import lqr

    (row,) = lqr.measure(quick=True)
    assert min(row.reachkit, row.numpy, row.dlqr) > 0
    assert row.gap <= 1e-12 and row.gap_dlqr <= 1e-12
    out = io.StringIO()
    lqr.report([row], Console(file=out, width=120))
    assert "NumPy loop" in out.getvalue()
