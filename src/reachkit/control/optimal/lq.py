"""Fixed-final-state linear-quadratic control: Gramians, LQ gains, minimum energy and jerk.

The optimal control that drives z' = A z + B v from z(0) = z0 to z(T) = zf while
minimizing 1/2 int_0^T (z^T Q z + v^T R v) dt (Nori & Frezza 2005, eqs. (20)-(21))
is linear in the two boundary states, v*(t) = H1(t) z0 + H2(t) zf (eq. (22)). These
gains build the feedforward motion primitives of eq. (23) (see `primitives.py`).

References
----------
Nori, F. & Frezza, R. (2005). Biologically inspired control of a kinematic chain
    using the superposition of motion primitives. Sections 4.1-4.2.
Lewis, F. L. & Syrmos, V. L. (1995). Optimal Control, section 3.3 (fixed final state).
Van Loan, C. F. (1978). Computing integrals involving the matrix exponential.
    IEEE Trans. Automatic Control 23(3), 395-404.
Al-Mohy, A. H. & Higham, N. J. (2009). A new scaling and squaring algorithm for the
    matrix exponential. SIAM J. Matrix Anal. Appl. 31(3), 970-989.
Higham, N. J. (2008). Functions of Matrices, sections 3.1, 10.2 and 10.3 (conditioning
    and rounding errors of e^X).
Flash, T. & Hogan, N. (1985). The coordination of arm movements. J. Neurosci. 5(7).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from jax import Array
from jax.scipy.linalg import expm

from ..._linalg import rank_rtol, singular_value_rank
from ..._validate import (
    check_finite,
    check_positive,
    check_shape,
    check_symmetric_positive_definite,
    is_concrete,
)

# Compiled once per shape: outside `jit` (building and validating a problem) the
# matrix exponential would otherwise dispatch its Pade steps op by op.
_expm = jax.jit(expm)


def controllability_gramian(A: Array, B: Array, T: Array, R: Array | None = None) -> Array:
    """The controllability Gramian W_T = int_0^T e^{A s} B R^{-1} B^T e^{A^T s} ds (n, n).

    R = I by default (the Gramian of eq. (11)); a weight R > 0 gives the Gramian of
    the R-weighted minimum-energy problem. Computed exactly, without quadrature, by
    Van Loan's block exponential: exp([[-A, B R^-1 B^T], [0, A^T]] T) =
    [[., F12], [0, F22]] and W_T = F22^T F12. Pure and jittable.
    """
    A, B = jnp.asarray(A, jnp.float64), jnp.asarray(B, jnp.float64)
    weighted = B @ B.T if R is None else B @ jnp.linalg.solve(R, B.T)
    return _gramian_from_flow(_expm(_van_loan_block(A, weighted, T, jnp)), A.shape[0])


def _van_loan_block(A, weighted, T, xp):
    """X = [[-A, G], [0, A^T]] T (2n, 2n) for G = B R^-1 B^T (n, n), in the array
    module `xp` (numpy or jax.numpy): exp(X) = [[., F12], [0, F22]] (Van Loan 1978)."""
    n = A.shape[0]
    return xp.block([[-A, weighted], [xp.zeros((n, n)), A.T]]) * T


def _gramian_from_flow(flow, n: int):
    """W_T = F22^T F12 (n, n), symmetrized, from flow = exp(X) (2n, 2n) of
    `_van_loan_block`."""
    gramian = flow[n:, n:].T @ flow[:n, n:]
    return 0.5 * (gramian + gramian.T)


def _gramian_error_bound(block: np.ndarray, B: np.ndarray, T: float, flow: np.ndarray) -> float:
    """delta: a first-order bound on |W - W_T|_2, the error of W = `_gramian_from_flow`
    computed from flow = `scipy.linalg.expm(block)`, block = X of `_van_loan_block`
    (2n, 2n) for G = B B^T, B (n, m), T (s). Norms: F Frobenius, 2 spectral; u = eps / 2.

    1. Backward error of the exponential: flow = e^{X + dX} with
       |dX|_F <= u ((4 n + 1) |X|_F + m T |B|_F^2): the entries of X = [[-A, B B^T],
       [0, A^T]] T rounded (u |X|_F + m u T |B|_F^2 for the products B B^T), the
       Pade truncation of Al-Mohy & Higham (2009) (|dX|_1 <= u |X|_1, so
       |dX|_F <= 2 n u |X|_F for the size N = 2 n of X), and its rounding errors
       taken to be of the same order (Higham 2008, section 10.3: rounding in the
       scaling and squaring method has no rigorous bound; a backward error of order u
       is what the algorithm is designed for).
    2. Forward error: |dF|_F = |flow - e^X|_F <= |L(X)| |dX|_F, where
       |L(X)| = kappa(X) |e^X|_F / |X|_F is the norm of the Frechet derivative and
       kappa(X) the relative condition number of the exponential,
       `scipy.linalg.expm_cond` (Higham 2008, section 10.2).
    3. The product W = F22^T F12 (inner size n) and its symmetrization add
       |dF|_F (|F12|_2 + |F22|_2) + (n + 1) u |F22|_F |F12|_F.

    For an exactly uncontrollable pair, any polynomial p(X) in place of e^X (the Pade
    truncation included) still gives a singular p(X)22^T p(X)12, so rounding alone
    moves sigma_min(W) off zero, and by at most delta (Weyl's inequality).
    """
    n, m = B.shape
    u = float(np.finfo(float).eps) / 2
    F12, F22 = flow[:n, n:], flow[n:, n:]
    x_norm = np.linalg.norm(block)
    if x_norm == 0.0:  # X = 0: e^X = I and W = 0, both exact
        return 0.0
    frechet = scipy.linalg.expm_cond(block) * np.linalg.norm(flow) / x_norm
    flow_error = frechet * u * ((4 * n + 1) * x_norm + m * T * np.linalg.norm(B) ** 2)
    spectral = np.linalg.norm(F12, 2) + np.linalg.norm(F22, 2)
    product_error = (n + 1) * u * np.linalg.norm(F22) * np.linalg.norm(F12)
    return float(flow_error * spectral + product_error)


def _check_controllable(A: Array, B: Array, T: Array) -> None:
    """Raise ValueError unless (A, B) (n, n), (n, m) is controllable over T (s).

    (A, B) is controllable when all n singular values of its Gramian W_T (R = I:
    controllability does not depend on R > 0) exceed n eps sigma_max + delta:
    reachkit's rank tolerance (`reachkit._linalg`, which treats the matrix as exact
    data) plus delta, the error bound of the computed W_T (`_gramian_error_bound`).
    An exactly uncontrollable pair is refused (to first order in u, with the rounding
    assumption of `_gramian_error_bound`); a controllable one is accepted when
    sigma_min(W_T) > 2 (delta + n eps sigma_max).

    W_T is computed here with `scipy.linalg.expm`, whose backward error the bound
    uses, not with `jax.scipy.linalg.expm`: that one scales X by
    2^-floor(log2(|X|_1 / theta_13)), which leaves |X / 2^s|_1 up to 2 theta_13, beyond
    the range where its degree-13 Pade approximant has backward error u.
    """
    if not is_concrete(A, B, T):
        return
    A, B, T = np.asarray(A, float), np.asarray(B, float), float(T)
    n = A.shape[0]
    block = _van_loan_block(A, B @ B.T, T, np)
    with np.errstate(over="ignore", invalid="ignore"):  # reported below
        flow = scipy.linalg.expm(block)
        gramian = _gramian_from_flow(flow, n)
    if not np.all(np.isfinite(gramian)):
        raise ValueError(
            f"(A, B) must have a finite controllability Gramian over T = {T} s: "
            f"exp([[-A, B B^T], [0, A^T]] T) or W_T overflows; expected a shorter T "
            f"or a smaller |A| T"
        )
    singular = np.linalg.svd(gramian, compute_uv=False)
    bound = _gramian_error_bound(block, B, T, flow)
    threshold = singular.max() * rank_rtol(gramian.shape) + bound
    rank = singular_value_rank(singular, gramian.shape, atol=bound)
    if rank < n:
        raise ValueError(
            f"(A, B) must be controllable: the controllability Gramian W_T over T = "
            f"{T} s has singular values {singular.tolist()}, {rank} of them above "
            f"n eps sigma_max + delta = {threshold:.3g} (the rank tolerance plus "
            f"delta = {bound:.3g}, the error bound of the computed W_T); expected all "
            f"n = {n} above it"
        )


def _check_problem(A: Array, B: Array, Q: Array, R: Array, T: Array) -> None:
    """Shapes, finite values, Q = Q^T >= 0, R = R^T > 0, T > 0 and controllability."""
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix (n, n), got shape {A.shape}")
    n = A.shape[0]
    check_shape("B", B, (n, None))
    m = B.shape[1]
    check_shape("Q", Q, (n, n))
    check_shape("R", R, (m, m))
    check_shape("T", T, ())
    for name, value in (("A", A), ("B", B), ("Q", Q), ("R", R), ("T", T)):
        check_finite(name, value)
    check_positive("T (movement time, s)", T)
    check_symmetric_positive_definite("Q", Q, semi=True)
    check_symmetric_positive_definite("R", R)
    _check_controllable(A, B, T)


class AbstractFixedFinalState(eqx.Module):
    """A reaching problem on z' = A z + B v whose optimal control and state are linear
    in the boundary states: v*(t) = H1(t) z0 + H2(t) zf (eq. (22)) and
    z*(t) = N1(t) z0 + N2(t) zf, for t in [0, T].
    """

    A: eqx.AbstractVar[Array]
    B: eqx.AbstractVar[Array]
    T: eqx.AbstractVar[Array]

    @abc.abstractmethod
    def gains(self, t: Array) -> tuple[Array, Array]:
        """(H1(t), H2(t)), each (m, n): the control gains of eq. (22)."""

    @abc.abstractmethod
    def state_gains(self, t: Array) -> tuple[Array, Array]:
        """(N1(t), N2(t)), each (n, n): the optimal state z*(t) = N1 z0 + N2 zf."""

    def control(self, z0: Array, zf: Array, t: Array) -> Array:
        """The optimal control v*(t; z0, zf) = H1(t) z0 + H2(t) zf (m,), eq. (22)."""
        H1, H2 = self.gains(t)
        return H1 @ z0 + H2 @ zf

    def nominal_state(self, z0: Array, zf: Array, t: Array) -> Array:
        """The optimal trajectory z*(t) (n,) from z0 at t = 0 to zf at t = T."""
        N1, N2 = self.state_gains(t)
        return N1 @ z0 + N2 @ zf


class FixedFinalStateLQ(AbstractFixedFinalState):
    """The fixed-final-state LQ problem of eqs. (20)-(21), solved in closed form.

    The necessary conditions of (20) are the Hamiltonian system
    [z; p]' = M [z; p], M = [[A, -B R^-1 B^T], [-Q, -A^T]], with v = -R^-1 B^T p.
    With e^{M t} = [[F11, F12], [F21, F22]], the boundary condition z(T) = zf fixes
    the initial costate p0 = F12(T)^-1 (zf - F11(T) z0) (F12(T) is invertible when
    (A, B) is controllable and Q >= 0), which gives eq. (22):

        H1(t) = -R^-1 B^T (F21(t) - F22(t) F12(T)^-1 F11(T)),
        H2(t) = -R^-1 B^T F22(t) F12(T)^-1.

    For Q = 0 this is the minimum-energy control of eq. (11),
    v = R^-1 B^T e^{A^T (T - t)} W_T^-1 (zf - e^{A T} z0), W_T the R^-1-weighted Gramian.

    Accuracy: the blocks of e^{M T} grow as e^{mu T}, mu the largest real part of
    the eigenvalues of M, and z*(T) misses zf by about eps e^{2 mu T} |z|: 1e-12 for
    mu T < 5, the range of the seed's reaching problems (mu T = 14 loses 6 digits).
    Controllability is decided on the Gramian W_T (R = I): every singular value must
    exceed reachkit's rank tolerance n eps sigma_max (`reachkit._linalg`) plus delta,
    a first-order bound on the error of the computed W_T (`_gramian_error_bound`).
    An exactly uncontrollable pair is refused; a nearly uncontrollable one passes
    when sigma_min(W_T) > 2 (delta + n eps sigma_max), and its gains then carry
    relative errors up to about cond(W_T) eps.

    Parameters
    ----------
    A: (n, n) state matrix.
    B: (n, m) input matrix; (A, B) controllable.
    Q: (n, n) state weight, symmetric positive semidefinite.
    R: (m, m) input weight, symmetric positive definite.
    T: movement time (s), > 0.

    Raises
    ------
    ValueError: a shape, a non-finite value, Q not symmetric PSD, R not SPD, T <= 0,
        or (A, B) not controllable (a singular value of W_T within the rank
        tolerance plus the error bound of zero), or a Gramian that overflows.
    """

    A: Array
    B: Array
    Q: Array
    R: Array
    T: Array
    costate_from_start: Array
    costate_from_goal: Array

    def __init__(self, A, B, Q, R, T):
        A, B, Q, R, T = (jnp.asarray(v, jnp.float64) for v in (A, B, Q, R, T))
        _check_problem(A, B, Q, R, T)
        self.A, self.B, self.Q, self.R, self.T = A, B, Q, R, T
        F11, F12, _, _ = self._flow(T)
        self.costate_from_goal = jnp.linalg.inv(F12)
        self.costate_from_start = -self.costate_from_goal @ F11

    @property
    def hamiltonian(self) -> Array:
        """M = [[A, -B R^-1 B^T], [-Q, -A^T]] (2n, 2n), the state-costate dynamics."""
        BRB = self.B @ jnp.linalg.solve(self.R, self.B.T)
        return jnp.block([[self.A, -BRB], [-self.Q, -self.A.T]])

    def _flow(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """The blocks F11, F12, F21, F22 of e^{M t}."""
        n = self.A.shape[0]
        F = _expm(self.hamiltonian * t)
        return F[:n, :n], F[:n, n:], F[n:, :n], F[n:, n:]

    def _costate_gains(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """State and costate gains: z = N1 z0 + N2 zf, p = P1 z0 + P2 zf at time t."""
        F11, F12, F21, F22 = self._flow(t)
        N1 = F11 + F12 @ self.costate_from_start
        N2 = F12 @ self.costate_from_goal
        P1 = F21 + F22 @ self.costate_from_start
        P2 = F22 @ self.costate_from_goal
        return N1, N2, P1, P2

    def gains(self, t: Array) -> tuple[Array, Array]:
        """(H1(t), H2(t)), each (m, n), of eq. (22): v*(t) = H1 z0 + H2 zf."""
        _, _, P1, P2 = self._costate_gains(t)
        minus_RinvBT = -jnp.linalg.solve(self.R, self.B.T)
        return minus_RinvBT @ P1, minus_RinvBT @ P2

    def state_gains(self, t: Array) -> tuple[Array, Array]:
        """(N1(t), N2(t)), each (n, n): the optimal state z*(t) = N1 z0 + N2 zf."""
        N1, N2, _, _ = self._costate_gains(t)
        return N1, N2

    def feedback_gain(self, t: Array) -> Array:
        """The optimal closed-loop gain G(t) (m, n) that drives z to 0 at T (t < T).

        Re-solving (20)-(21) from (t, z(t)) to zf = 0 over the remaining horizon
        tau = T - t gives v = G(t) z(t), G(t) = R^-1 B^T F12(tau)^-1 F11(tau): the
        exact fixed-final-state feedback of Note 7 (Lewis & Syrmos 1995). Its norm
        grows without bound as t -> T (G = -1/tau for z' = v).
        """
        F11, F12, _, _ = self._flow(self.T - t)
        return jnp.linalg.solve(self.R, self.B.T) @ jnp.linalg.solve(F12, F11)


def minimum_energy(A, B, T) -> FixedFinalStateLQ:
    """Minimum-energy primitives: the LQ problem (20) with Q = 0 and R = I (Uno et al.
    1989; Nori & Frezza section 8), v = B^T e^{A^T (T - t)} W_T^-1 (zf - e^{AT} z0)."""
    A, B = jnp.asarray(A, jnp.float64), jnp.asarray(B, jnp.float64)
    return FixedFinalStateLQ(A, B, jnp.zeros_like(A), jnp.eye(B.shape[-1]), T)


def integrator_chain(order: int, dim: int) -> tuple[Array, Array]:
    """(A, B) of the chain of `order` integrators in `dim` coordinates, y^(order) = v,
    with state [y, y', ..., y^(order-1)] (order * dim,); order = 2 is eq. (40)'s."""
    n = order * dim
    A = jnp.eye(n, k=dim)
    B = jnp.zeros((n, dim)).at[n - dim :].set(jnp.eye(dim))
    return A, B


def double_integrator_problem(
    dim: int, T=None, problem: AbstractFixedFinalState | None = None, *, name: str = "(29)"
) -> AbstractFixedFinalState:
    """`problem`, checked to be posed on the double integrator y'' = v in `dim`
    coordinates (eq. `name`, e.g. (29) for joints, (35) for a task output), or
    `minimum_energy` on it for movement time T when `problem` is None.

    Raises ValueError when neither is given or the problem's (A, B) differ."""
    A, B = integrator_chain(2, dim)
    if problem is None:
        if T is None:
            raise ValueError("give the movement time T or a problem")
        return minimum_energy(A, B, T)
    check_shape("problem.A", problem.A, (2 * dim, 2 * dim))
    check_shape("problem.B", problem.B, (2 * dim, dim))
    if is_concrete(problem.A, problem.B) and not (
        np.allclose(problem.A, A) and np.allclose(problem.B, B)
    ):
        raise ValueError(
            f"the problem must be posed on the double integrator {name} y'' = v with "
            f"state [y, y'] ({2 * dim},)"
        )
    return problem


class MinimumJerk(AbstractFixedFinalState):
    """Minimum-jerk reaching for the double integrator y'' = v, eq. (40) and Table 4.

    Minimizes int_0^T |y'''|^2 dt from z0 = [y0, y0'] to zf = [yf, yf'] with zero
    acceleration at both ends (Flash & Hogan 1985). It is the minimum-energy
    problem (Q = 0, R = I) of the triple integrator [y, y', y''], whose input is the
    jerk; the double integrator's input v is the acceleration state y''. Both are
    linear in (z0, zf), so this problem has the gains of eq. (22) as well.

    For rest-to-rest movements the trajectory is the Flash-Hogan quintic
    y(t) = y0 + (yf - y0)(10 s^3 - 15 s^4 + 6 s^5), s = t / T, and
    v(t) = (yf - y0)(60 t / T^3 - 180 t^2 / T^4 + 120 t^3 / T^5). Table 4 of the
    seed writes the same functions with the factor (y0 - yf) and all signs flipped:
    v = (y0 - yf)[180 t^2/T^4 - 120 t^3/T^5 - 60 t/T^3] and
    y = y0 + (y0 - yf)(15 s^4 - 6 s^5 - 10 s^3).

    Parameters
    ----------
    dim: number of coordinates of y (the state z = [y, y'] has n = 2 dim entries).
    T: movement time (s), > 0.
    """

    A: Array
    B: Array
    T: Array
    jerk_problem: FixedFinalStateLQ
    dim: int = eqx.field(static=True)

    def __init__(self, dim: int, T):
        if not isinstance(dim, int) or dim < 1:
            raise ValueError(f"dim must be a positive integer, got {dim!r}")
        self.dim = dim
        self.A, self.B = integrator_chain(2, dim)
        self.jerk_problem = minimum_energy(*integrator_chain(3, dim), T)
        self.T = self.jerk_problem.T

    def _embed(self, N: Array) -> Array:
        """Columns of a triple-integrator gain acting on [y, y', 0]: (rows, 2 dim)."""
        return N[:, : 2 * self.dim]

    def gains(self, t: Array) -> tuple[Array, Array]:
        """(H1(t), H2(t)), each (dim, 2 dim): v = y'' = H1 z0 + H2 zf."""
        N1, N2 = self.jerk_problem.state_gains(t)
        rows = slice(2 * self.dim, 3 * self.dim)
        return self._embed(N1[rows]), self._embed(N2[rows])

    def state_gains(self, t: Array) -> tuple[Array, Array]:
        """(N1(t), N2(t)), each (2 dim, 2 dim): z = [y, y'] = N1 z0 + N2 zf."""
        N1, N2 = self.jerk_problem.state_gains(t)
        rows = slice(0, 2 * self.dim)
        return self._embed(N1[rows]), self._embed(N2[rows])
