"""Finite-horizon linear-quadratic regulators, discrete and continuous time.

Discrete time, time-varying, with a target and control-multiplicative noise
(Todorov 2005's model with the state fully observed and no state-dependent noise):

    x_{k+1} = A_k x_k + B_k u_k + sum_i C_{k,i} u_k eps_{i,k} + xi_k,
    J = E[ sum_{k<N} ((x_k - r_k)' Q_k (x_k - r_k) + u_k' R_k u_k)
           + (x_N - r_N)' Q_f (x_N - r_N) ],

eps_{i,k} standard normal, xi_k zero-mean with covariance Omega_k. The cost has NO
factor 1/2 (python-control's `dlqr`/`lqr` convention), here and in every cost of
this module. The optimal law is u_k = -L_k x_k + l_k and the optimal cost-to-go is
V_k(x) = x' S_k x - 2 s_k' x + c_k, from the backward Riccati recursion

    H_k = R_k + B_k' S_{k+1} B_k + sum_i C_{k,i}' S_{k+1} C_{k,i},
    L_k = H_k^-1 B_k' S_{k+1} A_k,          l_k = H_k^-1 B_k' s_{k+1},
    S_k = Q_k + A_k' S_{k+1} (A_k - B_k L_k),  s_k = Q_k r_k + (A_k - B_k L_k)' s_{k+1},
    c_k = c_{k+1} + r_k' Q_k r_k + tr(S_{k+1} Omega_k) - s_{k+1}' B_k l_k,

S_N = Q_f, s_N = Q_f r_N, c_N = r_N' Q_f r_N (Todorov 2005's control law with the
state fully observed: the noise adds sum_i C_i' S C_i to R + B'S B;
without noise, C = 0 and Omega = 0, the classic LQR recursion, Lewis & Syrmos 1995,
section 2.2, whose L_k converges to `control.dlqr`'s gain as N - k grows).

Continuous time: x' = A(t) x + B(t) u, J = int_0^T (x'Q x + u'R u) dt + x(T)' Q_f x(T):
the Riccati differential equation -S' = A'S + S A - S B R^-1 B' S + Q, S(T) = Q_f,
integrated backward with diffrax; u = -K(t) x, K(t) = R^-1 B(t)' S(t) (Lewis & Syrmos
1995, section 3.3), whose K(0) converges to `control.lqr`'s gain as T grows.

Why a recursion of our own: the discrete recursion is a dozen lines of `lax.scan`
that must carry the multiplicative-noise term and the affine target terms that
iLQG and the experiments need, and jit, vmap and differentiate; neither
python-control (infinite horizon, NumPy) nor trajax (no multiplicative noise) offers
that. The continuous equation is integrated by diffrax, not by hand.

References
----------
Todorov, E. (2005). Stochastic optimal control and estimation methods adapted to the
    noise characteristics of the sensorimotor system. Neural Computation 17, 1084-1108.
Lewis, F. L. & Syrmos, V. L. (1995). Optimal Control, 2nd ed., sections 2.2 and 3.3.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax import Array

from ..._validate import (
    check_finite,
    check_shape,
    check_symmetric_positive_definite,
    is_concrete,
)


def _stack(name: str, value, shape: tuple[int, ...], horizon: int) -> Array:
    """`value` of `shape` (constant) or (horizon,) + shape (time-varying), as a float64
    stack (horizon,) + shape. Raises ValueError for any other shape or a non-finite
    entry."""
    value = jnp.asarray(value, jnp.float64)
    if value.shape == shape:
        value = jnp.broadcast_to(value, (horizon, *shape))
    check_shape(f"{name} (constant {shape} or time-varying (N, ...))", value, (horizon, *shape))
    check_finite(name, value)
    return value


def _horizon(horizon: int | None, arrays: dict[str, tuple[object, int]]) -> int:
    """The horizon N: `horizon`, else the leading size of the time-varying arrays
    (name -> (value, ndim of a constant); a target (N + 1, nx) counts as N).

    Raises ValueError when they disagree or none gives N."""
    sizes = {}
    for name, (value, ndim) in arrays.items():
        shape = np.shape(value)
        if len(shape) == ndim + 1:
            sizes[name] = shape[0] - (1 if name == "target" else 0)
    if horizon is not None:
        if not (isinstance(horizon, int | np.integer) and horizon >= 1):
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        sizes["horizon"] = int(horizon)
    if not sizes:
        raise ValueError("give the horizon N, or time-varying matrices of shape (N, ...)")
    if len(set(sizes.values())) > 1:
        raise ValueError(f"the horizons of the arguments disagree: {sizes}")
    return next(iter(sizes.values()))


class LQRSolution(eqx.Module):
    """The optimal affine law u_k = -L_k x_k + l_k and cost-to-go
    V_k(x) = x' S_k x - 2 s_k' x + c_k of a `DiscreteLQ` problem.

    gains L (N, nu, nx); feedforward l (N, nu); S (N + 1, nx, nx); s (N + 1, nx);
    c (N + 1,); ok: () bool, False when a factorization of H_k failed or a value is
    not finite (the recursion's status inside jit).
    """

    gains: Array
    feedforward: Array
    S: Array
    s: Array
    c: Array
    ok: Array

    def control(self, x: Array, k) -> Array:
        """u_k = -L_k x + l_k (nu,) for the state x (nx,) at step k."""
        return -self.gains[k] @ x + self.feedforward[k]

    def cost_to_go(self, x: Array, k=0) -> Array:
        """V_k(x) = x' S_k x - 2 s_k' x + c_k: the optimal expected cost from x at step k."""
        return x @ self.S[k] @ x - 2 * self.s[k] @ x + self.c[k]

    def expected_cost_to_go(self, mean: Array, cov: Array, k=0) -> Array:
        """E[V_k(x)] for x with mean (nx,) and covariance (nx, nx) at step k:
        V_k(mean) + tr(S_k cov) (V_k quadratic), the optimal expected cost of a random
        start."""
        return self.cost_to_go(mean, k) + jnp.trace(self.S[k] @ cov)


class DiscreteLQ(eqx.Module):
    """A finite-horizon discrete-time LQ problem with a target and control-multiplicative
    noise (the module docstring's system and cost), each matrix stacked over the horizon.

    Parameters
    ----------
    A: (nx, nx) or (N, nx, nx). B: (nx, nu) or (N, nx, nu).
    Q: (nx, nx) or (N, nx, nx), symmetric PSD. R: (nu, nu) or (N, nu, nu), SPD.
    Qf: (nx, nx), symmetric PSD, the final-state weight.
    horizon: N, required when every matrix is constant.
    target: r, (nx,) or (N + 1, nx); zero by default (regulation to the origin).
    noise_matrices: C, (p, nx, nu) or (N, p, nx, nu): the control-multiplicative noise
        sum_i C_i u eps_i (see `reachkit.control.optimal.multiplicative_noise`); none
        by default.
    noise_cov: Omega, (nx, nx) or (N, nx, nx), symmetric PSD, of the additive noise xi;
        zero by default.

    Units are the plant's (x in the state's units, u in the control's, per step).

    Raises
    ------
    ValueError: a shape, a horizon that the arguments disagree on, a non-finite value,
        Q, Qf or Omega not symmetric PSD, R not SPD.
    """

    A: Array
    B: Array
    Q: Array
    R: Array
    Qf: Array
    target: Array
    noise_matrices: Array
    noise_cov: Array

    def __init__(
        self, A, B, Q, R, Qf, *, horizon=None, target=None, noise_matrices=None, noise_cov=None
    ):
        A0 = np.shape(A)
        if len(A0) not in (2, 3) or A0[-1] != A0[-2]:
            raise ValueError(f"A must have shape (nx, nx) or (N, nx, nx), got {A0}")
        nx = A0[-1]
        B0 = np.shape(B)
        if len(B0) not in (2, 3) or B0[-2] != nx:
            raise ValueError(f"B must have shape ({nx}, nu) or (N, {nx}, nu), got {B0}")
        nu = B0[-1]
        given = {"A": (A, 2), "B": (B, 2), "Q": (Q, 2), "R": (R, 2)}
        given |= {"target": (target, 1)} if target is not None else {}
        given |= {"noise_matrices": (noise_matrices, 3)} if noise_matrices is not None else {}
        given |= {"noise_cov": (noise_cov, 2)} if noise_cov is not None else {}
        N = _horizon(horizon, given)
        self.A = _stack("A", A, (nx, nx), N)
        self.B = _stack("B", B, (nx, nu), N)
        self.Q = _stack("Q", Q, (nx, nx), N)
        self.R = _stack("R", R, (nu, nu), N)
        self.Qf = _stack("Qf", Qf, (nx, nx), 1)[0]
        self.target = _stack("target", jnp.zeros(nx) if target is None else target, (nx,), N + 1)
        C = jnp.zeros((0, nx, nu)) if noise_matrices is None else noise_matrices
        p = np.shape(C)[-3] if np.ndim(C) >= 3 else 0
        self.noise_matrices = _stack("noise_matrices (C_i)", C, (p, nx, nu), N)
        Omega = jnp.zeros((nx, nx)) if noise_cov is None else noise_cov
        self.noise_cov = _stack("noise_cov (Omega)", Omega, (nx, nx), N)
        for name, stack in (("Q", self.Q), ("Omega", self.noise_cov), ("Qf", self.Qf[None])):
            check_symmetric_positive_definite(name, stack, semi=True)
        check_symmetric_positive_definite("R", self.R)

    @property
    def horizon(self) -> int:
        """N, the number of control steps."""
        return self.A.shape[0]

    def stages(self) -> tuple[Array, ...]:
        """(A, B, Q, R, r, C, Omega), each stacked over the N control steps (r without
        its final r_N): what a `lax.scan` over the horizon reads at each step."""
        return (
            self.A,
            self.B,
            self.Q,
            self.R,
            self.target[:-1],
            self.noise_matrices,
            self.noise_cov,
        )

    def solve(self) -> LQRSolution:
        """The optimal law and cost-to-go by the backward Riccati recursion (module
        docstring), one `lax.scan`. Pure: jit, vmap and differentiate."""
        return _solve(self)


def _riccati_step(carry, stage):
    """One backward step k+1 -> k of the recursion of the module docstring."""
    S, s, c = carry
    A, B, Q, R, r, C, Omega = stage
    H = R + B.T @ S @ B + jnp.einsum("iab,ac,icd->bd", C, S, C)
    factor = jsl.cho_factor(H)
    L = jsl.cho_solve(factor, B.T @ S @ A)
    l = jsl.cho_solve(factor, B.T @ s)
    closed = A - B @ L
    S_k = Q + A.T @ S @ closed
    S_k = 0.5 * (S_k + S_k.T)
    s_k = Q @ r + closed.T @ s
    c_k = c + r @ Q @ r + jnp.trace(S @ Omega) - s @ B @ l
    return (S_k, s_k, c_k), (L, l, S_k, s_k, c_k)


def _riccati(problem: DiscreteLQ) -> LQRSolution:
    r_N = problem.target[-1]
    final = (problem.Qf, problem.Qf @ r_N, r_N @ problem.Qf @ r_N)
    _, (L, l, S, s, c) = jax.lax.scan(_riccati_step, final, problem.stages(), reverse=True)
    S = jnp.concatenate([S, final[0][None]])
    s = jnp.concatenate([s, final[1][None]])
    c = jnp.concatenate([c, final[2][None]])
    ok = jnp.all(jnp.isfinite(L)) & jnp.all(jnp.isfinite(S)) & jnp.all(jnp.isfinite(l))
    return LQRSolution(L, l, S, s, c, ok)


_solve = jax.jit(_riccati)  # compiled once per problem shape


def discrete_lqr(A, B, Q, R, Qf, *, horizon=None, target=None) -> LQRSolution:
    """The finite-horizon discrete LQR law u_k = -L_k x_k + l_k (a target r pulls the
    state to r_k) and its cost-to-go: `DiscreteLQ(...).solve()` without noise. Shapes,
    validation and the cost (no factor 1/2) as `DiscreteLQ`."""
    return DiscreteLQ(A, B, Q, R, Qf, horizon=horizon, target=target).solve()


class StationaryLQR(NamedTuple):
    """The stationary discrete LQR law u = -L x approached by the finite-horizon
    recursion (`stationary_lqr`)."""

    gain: np.ndarray  # L (nu, nx), the first knot's gain
    change: float  # |L_0 - L_(N/2)| / |L_0|: how far the recursion still moved
    condition: float  # cond(R + B'S_1 B), the round-off scale of the first knot's solve


def stationary_lqr(A, B, Q, R, steps: int) -> StationaryLQR:
    """The stationary gain of x_{k+1} = A x + B u with cost x'Qx + u'Ru per step (no
    factor 1/2, as `discrete_lqr`), as the first knot of the finite-horizon recursion
    over `steps` steps with Qf = 0, reported with its convergence (the relative change
    from the knot steps/2 steps from the end) and the condition of R + B'S B.

    For (A, B) stabilizable and (A, Q) detectable the knot converges to the DARE's gain
    (Lewis & Syrmos 1995, section 2.2), `control.dlqr`'s. The recursion also serves
    where a DARE solver does not: constant states carried in x (a target, the 1 of an
    affine model, as in Todorov-Li-Pan's section 5.3) are uncontrollable modes of
    eigenvalue 1, and the average-cost optimum about them is still the recursion's
    limit. A (nx, nx), B (nx, nu), Q (nx, nx) symmetric PSD, R (nu, nu) SPD, steps >= 2.

    Raises ValueError for a shape, a non-finite value, Q or R outside their cones or a
    bad step count, FloatingPointError if the recursion produced a non-finite value.
    """
    if not (isinstance(steps, int | np.integer) and not isinstance(steps, bool) and steps >= 2):
        raise ValueError(f"steps must be an integer >= 2, got {steps!r}")
    A, B, Q, R = (np.asarray(a, float) for a in (A, B, Q, R))
    check_shape("A", A, (None, None))
    nx = A.shape[0]
    check_shape("A", A, (nx, nx))
    check_shape("B", B, (nx, None))
    check_shape("Q", Q, (nx, nx))
    check_shape("R", R, (B.shape[1], B.shape[1]))
    for name, value in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        check_finite(name, value)
    check_symmetric_positive_definite("Q", Q, semi=True)
    check_symmetric_positive_definite("R", R)
    first, half, S, ok = map(np.asarray, _stationary_knots(A, B, Q, R, int(steps)))
    if not ok:
        raise FloatingPointError("the Riccati recursion produced a non-finite value")
    change = float(np.linalg.norm(first - half) / np.linalg.norm(first))
    return StationaryLQR(first, change, float(np.linalg.cond(R + B.T @ S @ B)))


@jax.jit(static_argnames=("steps",))
def _stationary_knots(A, B, Q, R, steps: int):
    """L at knots 0 and steps // 2, S at knot 1 and the status of `discrete_lqr` over
    `steps` steps, in one compiled program (traced, `DiscreteLQ` leaves its checks of
    the constant matrices to `stationary_lqr`, which made them once)."""
    solution = discrete_lqr(A, B, Q, R, jnp.zeros_like(Q), horizon=steps)
    return solution.gains[0], solution.gains[steps // 2], solution.S[1], solution.ok


class ContinuousLQRSolution(eqx.Module):
    """The continuous-time LQR law u = -K(t) x on a time grid.

    ts (M,) s, ascending in [0, T]; S (M, nx, nx) the cost-to-go matrices S(t);
    gains K (M, nu, nx), K(t) = R^-1 B(t)' S(t); ok: () bool, False when diffrax did
    not succeed or a value is not finite (the status inside jit).
    """

    ts: Array
    S: Array
    gains: Array
    ok: Array


class _Constant(eqx.Module):
    """A constant matrix as a function of t: a pytree, so that repeated solves of the
    same shapes reuse one compilation of the Riccati equation."""

    value: Array

    def __call__(self, t: Array) -> Array:
        return self.value


def _matrix_of_time(name: str, value, shape: tuple[int, ...]) -> Callable[[Array], Array]:
    """A function t -> (shape) float64 from a constant matrix or a callable of t (s),
    its value at t = 0 checked for shape and finiteness."""
    function = value if callable(value) else _Constant(jnp.asarray(value, jnp.float64))
    at_zero = function(jnp.zeros(()))
    check_shape(f"{name}(t)", at_zero, shape)
    check_finite(f"{name}(0)", at_zero)
    return function


def continuous_lqr(
    A,
    B,
    Q,
    R,
    Qf,
    T,
    *,
    ts=None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 100_000,
) -> ContinuousLQRSolution:
    """The Riccati differential equation -S' = A'S + SA - S B R^-1 B'S + Q, S(T) = Q_f,
    integrated backward from T to 0 (module docstring), and K(t) = R^-1 B(t)' S(t).

    Main arguments: A (nx, nx) and B (nx, nu), constant or callables of t (s) returning
    those shapes (a time-varying plant); Q (nx, nx) symmetric PSD, R (nu, nu) SPD,
    Qf (nx, nx) symmetric PSD; T the horizon (s), > 0. Other: ts the output times (M,)
    in [0, T], ascending (default: 0 and T); rtol, atol the tolerances of diffrax's
    adaptive step-size controller (8th-order Dormand-Prince), which bound the local
    error of each step of S; max_steps as diffrax's.

    Pure: jit (T and ts may be traced; the checks of concrete values are then skipped),
    vmap and differentiate (through diffrax).

    Raises ValueError for a shape, a non-finite value, Q or Qf not symmetric PSD, R not
    SPD, T <= 0 or output times outside [0, T] or not ascending.
    """
    Q, R, Qf = (jnp.asarray(v, jnp.float64) for v in (Q, R, Qf))
    nx = np.shape(Q)[-1] if np.ndim(Q) == 2 else None
    check_shape("Q", Q, (nx, nx))
    A_of = _matrix_of_time("A", A, (nx, nx))
    nu = np.shape(R)[-1] if np.ndim(R) == 2 else None
    check_shape("R", R, (nu, nu))
    B_of = _matrix_of_time("B", B, (nx, nu))
    check_shape("Qf", Qf, (nx, nx))
    for name, value in (("Q", Q), ("R", R), ("Qf", Qf)):
        check_finite(name, value)
    check_symmetric_positive_definite("Q", Q, semi=True)
    check_symmetric_positive_definite("Qf", Qf, semi=True)
    check_symmetric_positive_definite("R", R)
    T = jnp.asarray(T, jnp.float64)
    check_shape("T", T, ())
    if is_concrete(T) and not (np.isfinite(T) and T > 0):
        raise ValueError(f"T (horizon, s) must be positive and finite, got {T}")
    ts = jnp.stack([jnp.zeros(()), T]) if ts is None else jnp.asarray(ts, jnp.float64)
    check_shape("ts", ts, (None,))
    if is_concrete(ts, T) and not (np.all(np.diff(ts) > 0) and ts[0] >= 0 and ts[-1] <= T):
        raise ValueError(f"ts must be ascending times in [0, {T}] s, got {np.asarray(ts)}")
    return _riccati_ode(A_of, B_of, Q, R, Qf, T, ts, rtol, atol, max_steps)


def _riccati_field(tau, S, args):
    """dS/dtau = A'S + SA - S B R^-1 B'S + Q at t = T - tau (symmetrized)."""
    A_of, B_of, Q, R, T = args
    t = T - tau
    A, B = jnp.asarray(A_of(t), jnp.float64), jnp.asarray(B_of(t), jnp.float64)
    SB = S @ B
    dS = A.T @ S + S @ A - SB @ jnp.linalg.solve(R, SB.T) + Q
    return 0.5 * (dS + dS.T)


_RICCATI_TERM = diffrax.ODETerm(_riccati_field)


def _riccati_ode(A_of, B_of, Q, R, Qf, T, ts, rtol, atol, max_steps) -> ContinuousLQRSolution:
    """Integrate `_riccati_field` in tau = T - t from S = Qf at tau = 0, saving at
    tau = T - ts (descending ts, so ascending tau)."""
    solution = diffrax.diffeqsolve(
        _RICCATI_TERM,
        diffrax.Dopri8(),
        0.0,
        T,
        None,
        Qf,
        args=(A_of, B_of, Q, R, T),
        saveat=diffrax.SaveAt(ts=(T - ts)[::-1]),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        throw=False,
    )
    S = solution.ys[::-1]
    gains = jax.vmap(lambda t, S_t: jnp.linalg.solve(R, jnp.asarray(B_of(t)).T @ S_t))(ts, S)
    ok = (solution.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(gains))
    return ContinuousLQRSolution(ts, S, gains, ok)
