"""Motion primitives for linear systems (Nori & Frezza 2005, section 4).

A set of K feedforward primitives zeta^k(z0, t) = H1(t) z0 + H2(t) zf^k (eq. (23)),
each driving z' = A z + B v from any z0 to its convergence point zf^k in time T
(eqs. (10)-(11)), combined with combinators lambda(zf) that sum to one (eq. (15)),
reach any zf (Props. 3-5). Feedback on each primitive's nominal trajectory makes
them robust: phi^k(z0, z, t) = zeta^k(z0, t) + G(t) (z - z_d^k(z0, t)) (eqs. (24)-(26)).

Convergence points may be chosen in a task subspace: with an output matrix C (p, n)
the combinators solve [C zf^1 ... C zf^K; 1 ... 1] lambda = [y_f; 1], as eq. (42) does
for Table 4's three planar minimum-jerk primitives with zero final velocity.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array
from scipy.optimize import linprog

from ..._validate import check_finite, check_shape, is_concrete
from ..optimal.lq import (
    AbstractFixedFinalState,
    FixedFinalStateLQ,
    MinimumJerk,
    integrator_chain,
    minimum_energy,
)
from .combinators import affine_combinators, check_solvability, combinator_matrix

#: The constant feedback gain G of Table 4 (m = 2, n = 4), acting on the error in
#: [x_P, y_P, x_P', y_P']: a stiffness (N/m per unit mass) and a viscosity block,
#: "chosen as in (Shadmehr & Mussa-Ivaldi, 1994)".
TABLE4_GAIN = np.array([[-15.0, -6.0, -2.3, -0.9], [-6.0, -16.0, -0.9, -2.4]])

#: Table 4's convergence points z_f^1, z_f^2, z_f^3 (m), zero final velocity.
TABLE4_CONVERGENCE_POINTS = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]]
)

#: A free term of eq. (11): (z0, t) -> (w(t), z_w(t)), the extra input and the
#: state it has driven 0 to by time t; it must drive 0 to 0, z_w(0) = z_w(T) = 0.
FreeTerm = Callable[[Array, Array], tuple[Array, Array]]


class ConstantGain(eqx.Module):
    """A time-invariant feedback gain G (m, n) (section 4.2, eq. (27) with A + BG stable)."""

    G: Array

    def __call__(self, t: Array) -> Array:
        return self.G


class TerminalGain(eqx.Module):
    """The time-varying gain of Note 7: the exact fixed-final-state LQ feedback
    G(t) = R^-1 B^T F12(T - t)^-1 F11(T - t) that annihilates the error at T
    (`FixedFinalStateLQ.feedback_gain`), for the weights Q, R of `problem`.

    The exact gain is unbounded as t -> T (for the double integrator its fastest
    closed-loop pole is near -6 / (T - t)), so it is held at its value at
    T - `min_horizon` over the last `min_horizon` seconds (default 0.01 T). The error
    left at T then grows with `min_horizon` (about 1e-2 of the feedforward error for
    the default on Table 4's problem), and a fixed-step integrator needs steps well
    below `min_horizon` / 2 to stay stable under the held gain.
    """

    problem: FixedFinalStateLQ
    min_horizon: Array

    def __init__(self, problem: FixedFinalStateLQ, min_horizon=None):
        self.problem = problem
        self.min_horizon = jnp.asarray(
            0.01 * problem.T if min_horizon is None else min_horizon, jnp.float64
        )

    def __call__(self, t: Array) -> Array:
        return self.problem.feedback_gain(jnp.minimum(t, self.problem.T - self.min_horizon))


class PrimitiveSet(eqx.Module):
    """K motion primitives for z' = A z + B v with convergence points zf^k (section 4).

    Parameters
    ----------
    problem: the reaching problem whose gains build the primitives, eq. (23), e.g.
        `FixedFinalStateLQ`, `minimum_energy(...)` or `MinimumJerk`.
    convergence_points: (K, n) the states zf^k.
    output_matrix: (p, n) C, the task output the combinators target (default: the
        identity, p = n). The points C zf^k must satisfy (17) in R^p, so K >= p + 1.
    feedback: the gain G of eqs. (24)-(26), a constant (m, n) array, a `ConstantGain`
        or a `TerminalGain`; None (default) for the feedforward primitives alone.
    free_term: an optional `FreeTerm` w of eq. (11) added to every primitive; it
        must drive 0 to 0 (not checked).

    Raises
    ------
    ValueError: wrong shapes, non-finite points, fewer than p + 1 points or points
        that violate (17).
    """

    problem: AbstractFixedFinalState
    convergence_points: Array
    output_matrix: Array
    task_points: Array
    feedback: ConstantGain | TerminalGain | None
    free_term: FreeTerm | None

    def __init__(
        self,
        problem: AbstractFixedFinalState,
        convergence_points,
        *,
        output_matrix=None,
        feedback=None,
        free_term: FreeTerm | None = None,
    ):
        m, n = problem.B.shape[1], problem.A.shape[0]
        points = jnp.asarray(convergence_points, jnp.float64)
        check_shape("convergence_points", points, (None, n))
        check_finite("convergence_points", points)
        C = jnp.eye(n) if output_matrix is None else jnp.asarray(output_matrix, jnp.float64)
        check_shape("output_matrix", C, (None, n))
        if is_concrete(points, C):
            check_solvability(points @ C.T)
        if feedback is not None and not isinstance(feedback, ConstantGain | TerminalGain):
            feedback = ConstantGain(jnp.asarray(feedback, jnp.float64))
        if feedback is not None:
            check_shape("feedback gain G", feedback(jnp.zeros(())), (m, n))
        self.problem = problem
        self.convergence_points = points
        self.output_matrix = C
        self.task_points = points @ C.T
        self.feedback = feedback
        self.free_term = free_term

    def combinators(self, target: Array) -> Array:
        """lambda (K,) with sum 1 and sum_k lambda_k C zf^k = target (p,), eq. (15).

        For K = p + 1 the unique solution of eq. (19), lambda = Lambda^-1 [target; 1];
        for K > p + 1 the minimum-norm solution (`affine_combinators` of the C zf^k).
        """
        return affine_combinators(self.task_points, target)

    def nonnegative_combinators(self, target) -> np.ndarray:
        """lambda >= 0 (K,) with sum 1 reaching `target` (p,) (Note 6), by linear
        programming (scipy `linprog`, not jittable).

        Raises ValueError when `target` lies outside the convex hull of the C zf^k.
        """
        target = np.asarray(target, dtype=float)
        check_shape("target", target, (self.output_matrix.shape[0],))
        K = self.convergence_points.shape[0]
        result = linprog(
            np.zeros(K),
            A_eq=np.asarray(combinator_matrix(self.task_points)),
            b_eq=np.append(target, 1.0),
            bounds=(0.0, None),
            method="highs",
        )
        if result.status != 0:
            raise ValueError(
                f"target {target.tolist()} lies outside the convex hull of the convergence "
                f"points: no nonnegative combinators sum to one and reach it ({result.message})"
            )
        return result.x

    def feedforward(self, z0: Array, t: Array) -> Array:
        """zeta^k(z0, t) = H1(t) z0 + H2(t) zf^k (+ w(z0, t)) for all k: (K, m), eqs. (11), (23)."""
        H1, H2 = self.problem.gains(t)
        zeta = H1 @ z0 + self.convergence_points @ H2.T
        return zeta if self.free_term is None else zeta + self.free_term(z0, t)[0]

    def nominal(self, z0: Array, t: Array) -> Array:
        """z_d^k(z0, t) (K, n), the state each feedforward primitive drives z0 to by t."""
        N1, N2 = self.problem.state_gains(t)
        z = N1 @ z0 + self.convergence_points @ N2.T
        return z if self.free_term is None else z + self.free_term(z0, t)[1]

    def primitives(self, z0: Array, z: Array, t: Array) -> Array:
        """phi^k(z0, z, t) = zeta^k(z0, t) + G(t)(z - z_d^k(z0, t)) (K, m), eq. (26)."""
        zeta = self.feedforward(z0, t)
        if self.feedback is None:
            return zeta
        return zeta + (z - self.nominal(z0, t)) @ self.feedback(t).T

    def control(self, z0: Array, z: Array, t: Array, target: Array) -> Array:
        """v = sum_k lambda_k(target) phi^k(z0, z, t) (m,), eqs. (9), (24), (26)."""
        return self.combinators(target) @ self.primitives(z0, z, t)

    def trajectory(self, z0: Array, t: Array, target: Array) -> Array:
        """z_d(z0, t) = sum_k lambda_k z_d^k(z0, t) (n,), eqs. (14), (25)."""
        return self.combinators(target) @ self.nominal(z0, t)


def table4_primitives(T, *, feedback=None) -> PrimitiveSet:
    """Table 4's three planar minimum-jerk primitives for y'' = v, y = [x_P, y_P]:
    convergence points at (1, 0), (0, 1), (1, 1) with zero velocity, combinators of
    eq. (42) on the position, and Table 4's constant gain G unless `feedback` is given
    (e.g. a `TerminalGain` for Note 7's time-varying gain).
    """
    return _planar_minimum_jerk(
        T, TABLE4_CONVERGENCE_POINTS, TABLE4_GAIN if feedback is None else feedback
    )


def _planar_minimum_jerk(T, convergence_points, feedback) -> PrimitiveSet:
    """Table 4's construction: minimum jerk on y'' = v (`MinimumJerk(2, T)`), the
    combinators on the position (output matrix eye(2, 4)), the given points and G."""
    return PrimitiveSet(
        MinimumJerk(2, T), convergence_points, output_matrix=jnp.eye(2, 4), feedback=feedback
    )


def feedforward_primitives(T) -> PrimitiveSet:
    """Table 4's three minimum-jerk primitives zeta^k without feedback (section 4.1, eq. (23)):
    v = sum_k lambda_k zeta^k(z0, t), the same convergence points and combinators (42)
    as `table4_primitives`, G = 0."""
    return _planar_minimum_jerk(T, TABLE4_CONVERGENCE_POINTS, None)


def terminal_gain(T) -> TerminalGain:
    """Note 7's time-varying gain for the linearized hand y'' = v: the fixed-final-state
    LQ feedback G(t) = R^-1 B^T F12(T - t)^-1 F11(T - t) with Q = 0, R = I, which drives
    the error eta = z - z_d to 0 at T (per axis G = -[6 / tau^2, 4 / tau], tau = T - t).

    The minimum-jerk problem (`MinimumJerk`) has no such gain: its state is the
    triple integrator's [y, y', y''] and the primitives feed back z = [y, y'] only,
    so the error is annihilated with the double integrator's minimum-energy gain.
    """
    return TerminalGain(minimum_energy(*integrator_chain(2, 2), T))


def spinal_primitive_sets(convergence_point, T: float, spacing: float = 0.1):
    """Two `PrimitiveSet`s, keyed "constant" (Table 4's G) and "terminal" (Note 7's G(t),
    `terminal_gain`), whose primitive k = 0 is the minimum-jerk primitive of Table 4's
    construction (`MinimumJerk(2, T)`, output matrix eye(2, 4)) converging to
    z_f = [convergence_point, 0] (2,) [m]: the primitive whose spinal field eq. (43)
    section 8 draws in Fig. 3.

    The set's two other points (convergence_point + spacing e_x, + spacing e_y) only
    make its combinators well posed (K = 3 affinely independent points); row 0 of
    `primitives` does not depend on them. G(t) is `TerminalGain` of the minimum-energy
    double integrator (Q = 0, R = I): `MinimumJerk` has no closed-loop gain of the
    double integrator's state, and the seed names no Q, R for Note 7.

    Raises ValueError for a convergence point that is not a finite (2,) position.
    """
    y_c = np.asarray(convergence_point, dtype=float)
    check_shape("convergence_point", y_c, (2,))
    check_finite("convergence_point", y_c)
    points = np.stack([y_c, y_c + [spacing, 0.0], y_c + [0.0, spacing]])
    z_f = np.concatenate([points, np.zeros_like(points)], -1)
    feedbacks = {"constant": ConstantGain(jnp.asarray(TABLE4_GAIN)), "terminal": terminal_gain(T)}
    return {gain: _planar_minimum_jerk(T, z_f, feedback) for gain, feedback in feedbacks.items()}
