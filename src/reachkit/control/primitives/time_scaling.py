"""Time-scaled motion primitives for the double integrator and kinematic chains
(Nori & Frezza 2005, section 5.2, Prop. 6, eq. (30); proof in Appendix D, eqs. (62)-(63)).

Time scaling of the double integrator qdd = v (eq. (29)), z = [q, qd] (n = 2 nq): if
v(s), s in [0, T], drives q(s) from [q_i, qd_i], then alpha^2 v(alpha t), t in
[0, T / alpha], drives q(alpha t) from [q_i, alpha qd_i] (its velocity is alpha qd).
Applied to the two-point gains of eq. (22), v = H1(t) z0 + H2(t) zf with the columns
split as H = [H_q, H_qd], this gives eq. (62):

    v(t) = [alpha^2 H1_q(alpha t), alpha H1_qd(alpha t)] z0
         + [alpha^2 H2_q(alpha t), alpha H2_qd(alpha t)] zf,   t in [0, T / alpha],

which drives z0 to zf in T / alpha. Appendix D builds K = n + 2 primitives with fixed
scales alpha_k (independent of the task and of alpha):

    phi^k(z0, z, t) = [alpha_k^2 H1_q(t), alpha_k H1_qd(t)] z0
                    + [alpha_k^2 H2_q(t), alpha_k H2_qd(t)] zf^k,       k = 1 .. n + 2,

and evaluates them at the scaled time alpha t, eq. (63):

    v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t).

Expanding (63) and matching it with (62) term by term (q0, qd0, q_f, qd_f each multiply
one gain block) gives the n + 2 linear conditions of Appendix D's matrix equation

    [ alpha_1^2       ...  alpha_K^2       ]          [ alpha^2     ]
    [ alpha_1         ...  alpha_K         ] lambda = [ alpha       ]
    [ alpha_1^2 q_f^1 ...  alpha_K^2 q_f^K ]          [ alpha^2 q_f ]
    [ alpha_1 qd_f^1  ...  alpha_K qd_f^K  ]          [ alpha qd_f  ]

(the matrix must be invertible). The seed's choice: alpha_1 = ... = alpha_{n+1} = 1,
alpha_{n+2} = 2, zf^k = e_k for k <= n, zf^{n+1} = zf^{n+2} = 0; its determinant is
det [[1, 4], [1, 2]] = -2 (up to sign), so it is invertible for every n.

Consistency with the seed: the printed relations (62), (63) and the matrix equation
are mutually consistent and are implemented as printed. Only typos in the prose of
Appendix D were corrected: "from [q_i; q_i] to [q_f; q_f]" below (62) means from
[q_0; qd_0] to [q_f; qd_f], and "to [q_i; qd_f]" means to [q_f; qd_f]. Note that the
lambda_k do not sum to one (sum_k lambda_k alpha_k^2 = alpha^2 instead), so the chain
torque is formed as u = M(q) v + C qd + N (section 5.1, eq. (28)) rather than as
sum_k lambda_k Phi^k; Appendix D's "adding one primitive so as to force the sum of the
combinators to be one" is the zero primitive Phi^0 = C qd + N with weight
1 - sum_k lambda_k, which `chain_primitives` / `chain_combinators` expose.

Feedback on the nominal trajectory (eqs. (24)-(26), our extension: Appendix D
time-scales the feedforward primitives only). Write D_a z = [q, qd / a] and let
zeta(s; z0, zf), z_d(s; z0, zf) be the unscaled primitive and its nominal state on
[0, T] (`problem.gains`, `problem.state_gains`). Appendix D's phi^k is
alpha_k^2 zeta(s; D_k z0, D_k zf^k), so we take, with a gain G(s) (m, n) on [0, T],

    phi^k(z0, z, s) = alpha_k^2 [zeta(s; D_k z0, D_k zf^k)
                                 + G(s) (D_k z - z_d(s; D_k z0, D_k zf^k))]
                    = zeta^k(z0, s) + [alpha_k^2 G_q(s), alpha_k G_qd(s)] (z - z_d^k(z0, s)),
    z_d^k(z0, s) = D_k^-1 z_d(s; D_k z0, D_k zf^k),

z_d^k being the state phi^k(alpha_k t) alone drives z0 to by t = s / alpha_k: position
q_d(s), velocity alpha_k qd_d(s). phi^k(alpha_k t) alone still reaches zf^k in
T / alpha_k (in w(s) = D_k z(s / alpha_k) it is the unscaled primitive). The sum (63)
is linear in the boundary states, and the rows of Appendix D's matrix equation give
sum_k lambda_k alpha_k^2 D_k z = alpha^2 D_alpha z (first two rows; for z and z0) and
sum_k lambda_k alpha_k^2 D_k zf^k = alpha^2 D_alpha zf (last two rows), so

    sum_k lambda_k phi^k(z0, z, alpha t)
        = alpha^2 [zeta(a t; D_a z0, D_a zf) + G(a t) (D_a z - z_d(a t; D_a z0, D_a zf))]
        = v of (62) + [alpha^2 G_q(alpha t), alpha G_qd(alpha t)] (z - z_d(t)),

(a = alpha) with the scaled combined nominal z_d(t) = D_a^-1 z_d(a t; D_a z0, D_a zf):
position q_d(alpha t), velocity alpha qd_d(alpha t), the state (62) drives z0 to by t.
The primitives' nominals combine to it with the weights of the matrix equation, not
with the lambda_k (which do not sum to one):

    sum_k lambda_k alpha_k^2 q_d^k(alpha t) = alpha^2 q_d(t),
    sum_k lambda_k alpha_k qd_d^k(alpha t) = alpha qd_d(t).

On the double integrator the closed loop is then the unscaled one in normalized time
s = alpha t: w(s) = D_alpha z(s / alpha) obeys the alpha = 1 closed loop from D_alpha z0.

`TimeScaledController` runs (63) on a chain through eq. (28), u = M(q) v + C qd + N
(Prop. 6, eq. (30)), for a joint-space reach in T / alpha.

Note 9: "Since the input to output feedback linearization leads to a double
integrator, results in section 5.2 can be applied to solve problem 2 with arbitrary
execution time." `TimeScaledTaskController` does so: the same construction on the
p-dimensional double integrator y'' = v of eq. (35), z = [y, y'] (nq = p, K = 2p + 2
primitives), through u = alpha(x) v + beta(x) (eq. (34)), so that
Phi^k(x0, x, alpha t) = alpha(x) phi^k(z0, z, alpha t) + beta(x) (eq. (36)) drive the
task output to z_f in T / alpha. Both controllers share `AbstractTimeScaledController`
and differ only in z(x) and the linearizing feedback; both re-plan at target jumps.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._linalg import singular_value_rank
from ..._validate import check_finite, check_positive, check_shape, is_concrete
from ...plants import AbstractMechanicalPlant, check_mechanical, plant_name
from ...task import Task
from ..baselines.feedback_linearization import (
    SecondaryTask,
    _check_chain,
    _check_secondary,
    state_linearizing_torque,
)
from ..optimal.lq import AbstractFixedFinalState, double_integrator_problem
from .chain_primitives import (
    AbstractPrimitiveController,
    ChainPrimitivesState,
    check_joint_task,
    joint_arrival_state,
    joint_final_state,
)
from .primitive_set import ConstantGain, TerminalGain
from .task_primitives import (
    AbstractTaskOrientedController,
    TaskPrimitiveState,
    check_output_task,
    final_output_state,
)


def seed_time_scales(n: int) -> Array:
    """Appendix D's scales alpha_1 = ... = alpha_{n+1} = 1, alpha_{n+2} = 2, (n + 2,)."""
    return jnp.concatenate([jnp.ones(n + 1), jnp.array([2.0])])


def seed_convergence_points(n: int) -> Array:
    """Appendix D's points zf^k = e_k (k <= n), zf^{n+1} = zf^{n+2} = 0, (n + 2, n)."""
    return jnp.vstack([jnp.eye(n), jnp.zeros((2, n))])


def time_scaled_combinator_matrix(scales: Array, convergence_points: Array) -> Array:
    """The (n + 2, K) matrix of Appendix D, rows [alpha_k^2; alpha_k; alpha_k^2 q_f^k;
    alpha_k qd_f^k], for scales (K,) and points zf^k = [q_f^k, qd_f^k] (K, n)."""
    scales = jnp.asarray(scales, jnp.float64)
    points = jnp.asarray(convergence_points, jnp.float64)
    nq = points.shape[1] // 2
    return jnp.vstack(
        [
            scales**2,
            scales,
            (scales[:, None] ** 2 * points[:, :nq]).T,
            (scales[:, None] * points[:, nq:]).T,
        ]
    )


def combinator_rhs(zf: Array, alpha: Array) -> Array:
    """The right-hand side [alpha^2; alpha; alpha^2 q_f; alpha qd_f] (n + 2,)."""
    zf = jnp.asarray(zf, jnp.float64)
    nq = zf.shape[0] // 2
    return jnp.concatenate([jnp.stack([alpha**2, alpha]), alpha**2 * zf[:nq], alpha * zf[nq:]])


def check_time_scaled_choice(scales, convergence_points) -> None:
    """Raise ValueError unless Appendix D's matrix is square and invertible (full rank
    n + 2 by reachkit's one rank test, `reachkit._linalg`)."""
    scales = np.asarray(scales, dtype=float)
    points = np.asarray(convergence_points, dtype=float)
    if points.ndim != 2 or points.shape[1] % 2:
        raise ValueError(f"convergence points must be (K, 2 nq), got shape {points.shape}")
    n = points.shape[1]
    if scales.shape != (points.shape[0],):
        raise ValueError(
            f"need one scale alpha_k per convergence point: {scales.shape} scales for "
            f"{points.shape[0]} points"
        )
    if points.shape[0] != n + 2:
        raise ValueError(
            f"Appendix D needs K = n + 2 = {n + 2} time-scaled primitives for n = {n}, "
            f"got {points.shape[0]}"
        )
    if not np.all(np.isfinite(scales)) or not np.all(scales > 0):
        raise ValueError(f"the scales alpha_k must be finite and > 0, got {scales.tolist()}")
    matrix = np.asarray(time_scaled_combinator_matrix(scales, points))
    singular = np.linalg.svd(matrix, compute_uv=False)
    if singular_value_rank(singular, matrix.shape) < n + 2:
        raise ValueError(
            "the time-scaled combinator matrix of Appendix D "
            "[alpha_k^2; alpha_k; alpha_k^2 q_f^k; alpha_k qd_f^k] is singular "
            f"(singular values {singular.tolist()}): choose the alpha_k and zf^k so that "
            "it is invertible, e.g. alpha = (1, ..., 1, 2) with zf^k = e_k, 0, 0"
        )


def time_scaled_combinators(zf: Array, alpha: Array, scales: Array, convergence_points: Array):
    """lambda(zf, alpha) (K,) solving Appendix D's matrix equation. Pure and jittable;
    no check of invertibility (see `check_time_scaled_choice`)."""
    matrix = time_scaled_combinator_matrix(scales, convergence_points)
    return jnp.linalg.solve(matrix, combinator_rhs(zf, jnp.asarray(alpha, jnp.float64)))


def _scale_columns(H: Array, scale: Array, nq: int) -> Array:
    """[scale^2 H_q, scale H_qd] for H (m, 2 nq) and a scalar scale."""
    return jnp.concatenate([scale**2 * H[:, :nq], scale * H[:, nq:]], axis=1)


def normalize_state(z: Array, scale: Array, nq: int) -> Array:
    """D_a z = [q, qd / a] (..., 2 nq): the state in the normalized time s = a t, in
    which a movement run a times faster (q_a(t) = q(a t)) is the unscaled one."""
    return jnp.concatenate([z[..., :nq], z[..., nq:] / scale], axis=-1)


def denormalize_state(w: Array, scale: Array, nq: int) -> Array:
    """D_a^-1 w = [q, a qd] (..., 2 nq), the inverse of `normalize_state`."""
    return jnp.concatenate([w[..., :nq], scale * w[..., nq:]], axis=-1)


class TimeScaledPrimitives(eqx.Module):
    """The n + 2 time-scaled primitives phi^k of Appendix D for the double integrator.

    Parameters
    ----------
    problem: a two-point reaching problem on the double integrator (29) with state
        [q, qd] (e.g. `minimum_energy(*integrator_chain(2, nq), T)` or `MinimumJerk`);
        its gains H1, H2 of eq. (22) are those of the unscaled primitives on [0, T].
    scales: (n + 2,) alpha_k > 0; default `seed_time_scales(n)`.
    convergence_points: (n + 2, n) zf^k; default `seed_convergence_points(n)`.
    feedback: the gain G(s) (m, n) on the normalized error (module docstring), an
        array, `ConstantGain` or `TerminalGain` defined on the unscaled [0, T]; each
        primitive applies it time-scaled, [alpha_k^2 G_q, alpha_k G_qd], and the
        combination (63) as [alpha^2 G_q(alpha t), alpha G_qd(alpha t)]. None (the
        default) for Appendix D's feedforward primitives, in which z is unused.

    Raises
    ------
    ValueError: a problem not on (29), wrong shapes, K != n + 2, or a singular
        combinator matrix.
    """

    problem: AbstractFixedFinalState
    scales: Array
    convergence_points: Array
    feedback: ConstantGain | TerminalGain | None
    nq: int = eqx.field(static=True)

    def __init__(
        self,
        problem: AbstractFixedFinalState,
        scales=None,
        convergence_points=None,
        *,
        feedback: Array | ConstantGain | TerminalGain | None = None,
    ):
        n = problem.A.shape[0]
        if n % 2:
            raise ValueError(f"the double integrator has an even state dimension, got {n}")
        nq = n // 2
        problem = double_integrator_problem(nq, problem=problem)
        scales = seed_time_scales(n) if scales is None else jnp.asarray(scales, jnp.float64)
        points = (
            seed_convergence_points(n)
            if convergence_points is None
            else jnp.asarray(convergence_points, jnp.float64)
        )
        check_shape("convergence_points", points, (None, n))
        check_finite("convergence_points", points)
        if is_concrete(scales, points):
            check_time_scaled_choice(scales, points)
        if feedback is not None and not isinstance(feedback, ConstantGain | TerminalGain):
            feedback = ConstantGain(jnp.asarray(feedback, jnp.float64))
        if feedback is not None:
            check_shape("feedback gain G", feedback(jnp.zeros(())), (nq, n))
        self.problem, self.scales, self.convergence_points, self.nq = problem, scales, points, nq
        self.feedback = feedback

    @property
    def T(self) -> Array:
        """The unscaled movement time T; the scaled movement lasts T / alpha."""
        return self.problem.T

    def feedforward(self, z0: Array, t: Array) -> Array:
        """zeta^k(z0, t) = [a_k^2 H1_q(t), a_k H1_qd(t)] z0 + [a_k^2 H2_q(t), a_k H2_qd(t)] zf^k
        (K, nq), Appendix D's primitives."""
        H1, H2 = self.problem.gains(t)
        first = jnp.stack([_scale_columns(H1, a, self.nq) @ z0 for a in self.scales])
        second = jnp.stack(
            [
                _scale_columns(H2, a, self.nq) @ zk
                for a, zk in zip(self.scales, self.convergence_points, strict=True)
            ]
        )
        return first + second

    def nominal(self, z0: Array, t: Array) -> Array:
        """z_d^k(z0, t) = D_k^-1 z_d(t; D_k z0, D_k zf^k) (K, n): the state phi^k(alpha_k t')
        alone drives z0 to by t' = t / alpha_k (position q_d(t), velocity alpha_k qd_d(t))."""
        N1, N2 = self.problem.state_gains(t)
        scales = self.scales[:, None]
        starts = jnp.broadcast_to(z0, self.convergence_points.shape)
        starts = normalize_state(starts, scales, self.nq)
        goals = normalize_state(self.convergence_points, scales, self.nq)
        return denormalize_state(starts @ N1.T + goals @ N2.T, scales, self.nq)

    def primitives(self, z0: Array, z: Array, t: Array) -> Array:
        """phi^k(z0, z, t) = zeta^k(z0, t) + [a_k^2 G_q(t), a_k G_qd(t)] (z - z_d^k(z0, t))
        (K, nq); Appendix D's feedforward zeta^k alone when `feedback` is None."""
        zeta = self.feedforward(z0, t)
        if self.feedback is None:
            return zeta
        G = self.feedback(t)
        gains = jnp.stack([_scale_columns(G, a, self.nq) for a in self.scales])
        return zeta + jnp.einsum("kmn,kn->km", gains, z - self.nominal(z0, t))

    def combinators(self, zf: Array, alpha: Array) -> Array:
        """lambda(zf, alpha) (K,) of Appendix D's matrix equation."""
        return time_scaled_combinators(zf, alpha, self.scales, self.convergence_points)

    def control(self, z0: Array, z: Array, t: Array, zf: Array, alpha: Array) -> Array:
        """v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t) (nq,), eq. (63);
        reaches zf at t = T / alpha."""
        return self.combinators(zf, alpha) @ self.primitives(z0, z, alpha * t)

    def trajectory(self, z0: Array, t: Array, zf: Array, alpha: Array) -> Array:
        """The scaled combined nominal z_d(t) (n,) from the primitives' nominals z_d^k(z0,
        alpha t) with the matrix equation's weights: q_d = sum_k lambda_k a_k^2 q_d^k /
        alpha^2, qd_d = sum_k lambda_k a_k qd_d^k / alpha (module docstring)."""
        lam = self.combinators(zf, alpha)
        nominal = self.nominal(z0, alpha * t)
        q = (lam * self.scales**2) @ nominal[:, : self.nq] / alpha**2
        qd = (lam * self.scales) @ nominal[:, self.nq :] / alpha
        return jnp.concatenate([q, qd])

    def scaled_direct(self, z0: Array, zf: Array, t: Array, alpha: Array) -> Array:
        """Eq. (62): [a^2 H1_q(a t), a H1_qd(a t)] z0 + [a^2 H2_q(a t), a H2_qd(a t)] zf."""
        H1, H2 = self.problem.gains(alpha * t)
        return _scale_columns(H1, alpha, self.nq) @ z0 + _scale_columns(H2, alpha, self.nq) @ zf

    def scaled_nominal(self, z0: Array, zf: Array, t: Array, alpha: Array) -> Array:
        """The state (62) drives z0 to by t (n,), D_alpha^-1 z_d(alpha t; D_alpha z0,
        D_alpha zf): position q_d(alpha t), velocity alpha qd_d(alpha t)."""
        w = self.problem.nominal_state(
            normalize_state(z0, alpha, self.nq), normalize_state(zf, alpha, self.nq), alpha * t
        )
        return denormalize_state(w, alpha, self.nq)

    def scaled_feedback_gain(self, t: Array, alpha: Array) -> Array:
        """[alpha^2 G_q(alpha t), alpha G_qd(alpha t)] (m, n): the gain (63) applies to
        z - z_d(t) when `feedback` is given (zero otherwise)."""
        if self.feedback is None:
            return jnp.zeros((self.nq, 2 * self.nq))
        return _scale_columns(self.feedback(alpha * t), alpha, self.nq)

    def chain_combinators(self, zf: Array, alpha: Array) -> Array:
        """[lambda_1 .. lambda_K, 1 - sum_k lambda_k] (K + 1,), weights that sum to one
        for `chain_primitives` (Appendix D's extra primitive)."""
        lam = self.combinators(zf, alpha)
        return jnp.append(lam, 1.0 - jnp.sum(lam))

    def chain_primitives(
        self, model: AbstractMechanicalPlant, x0: Array, x: Array, t: Array
    ) -> Array:
        """Phi^k = M(q) phi^k(x0, x, t) + C qd + N (K + 1, nq) [N m], with the extra
        primitive Phi^{K+1} = C qd + N (phi = 0) last; eq. (30) is
        u = chain_combinators(xf, alpha) @ chain_primitives(model, x0, x, alpha t)."""
        q, qd = x[: self.nq], x[self.nq :]
        phi = jnp.vstack([self.primitives(x0, x, t), jnp.zeros((1, self.nq))])
        return phi @ model.mass_matrix(q).T + model.bias(q, qd)

    def chain_control(
        self, model: AbstractMechanicalPlant, x0: Array, x: Array, t: Array, xf: Array, alpha: Array
    ) -> Array:
        """u = M(q) v + C qd + N (nq,), v of eq. (63): reaches xf at T / alpha, eq. (30)."""
        q, qd = x[: self.nq], x[self.nq :]
        return model.mass_matrix(q) @ self.control(x0, x, t, xf, alpha) + model.bias(q, qd)


def check_time_scale(
    model: AbstractMechanicalPlant, primitives: TimeScaledPrimitives, alpha, dimension: int, what
) -> Array:
    """alpha as a float64 scalar, after checking that `primitives` are `TimeScaledPrimitives`
    (else TypeError) on a double integrator of `dimension` degrees of freedom, which
    `what` names for the model (else ValueError), and that alpha is a finite scalar > 0."""
    if not isinstance(primitives, TimeScaledPrimitives):
        raise TypeError(f"primitives must be TimeScaledPrimitives, got {type(primitives).__name__}")
    if primitives.nq != dimension:
        raise ValueError(
            f"the primitives act on a double integrator with nq = {primitives.nq}, but "
            f"{plant_name(model)} has {what}"
        )
    alpha = jnp.asarray(alpha, jnp.float64)
    check_shape("alpha (time scale)", alpha, ())
    check_finite("alpha (time scale)", alpha)
    check_positive("alpha (time scale)", alpha)
    return alpha


class AbstractTimeScaledController(AbstractPrimitiveController):
    """Time-scaled primitives (Prop. 6, Appendix D) on a feedback-linearized chain: what
    the joint-space (`TimeScaledController`) and the task-space
    (`TimeScaledTaskController`, Note 9) variants share.

    A linearizing feedback u = `linearizing_torque(x, v)` makes the chain a double
    integrator with state z = `linear_state(x)` (eq. (29) or (35)); on it
    v = sum_k lambda_k(z_f, alpha) phi^k(z0, z, alpha (t - t0)) (eq. (63)) reaches z_f
    at t0 + T / alpha. The primitives are fixed; only the combinators depend on the
    target and on alpha. At a target jump the primitives restart from z0 := z(t),
    t0 := t (`replan_at_switch`).
    """

    primitives: eqx.AbstractVar[TimeScaledPrimitives]
    alpha: eqx.AbstractVar[Array]

    @abc.abstractmethod
    def linear_state(self, x: Array) -> Array:
        """z (2 nq,) of the linearized double integrator for the plant state x."""

    @abc.abstractmethod
    def linearizing_torque(self, x: Array, v: Array) -> Array:
        """The torque u (m,) [N m] that gives the double integrator the input v."""

    @property
    def movement_time(self) -> Array:
        """T / alpha (s), the duration of the time-scaled movement."""
        return self.primitives.T / self.alpha

    def planned_control(self, state: eqx.Module, x: Array, t: Array) -> Array:
        """u (m,) [N m] for v = sum_k lambda_k phi^k(z0, z, alpha (t - t0)) of the plan."""
        phi = self.primitives.primitives(
            state.z0, self.linear_state(x), self.alpha * (t - state.t0)
        )
        return self.linearizing_torque(x, state.combinators @ phi)


class TimeScaledController(AbstractTimeScaledController):
    """u = M(q) v + C qd + N with v = sum_k lambda_k(x_f, alpha) phi^k(x0, x, alpha t):
    the time-scaled primitives of Prop. 6 (eqs. (28), (30), (63)) on a chain.

    Equivalently u = sum_k w_k Phi^k(x0, x, alpha t) over the K + 1 primitives of
    Appendix D (`TimeScaledPrimitives.chain_primitives`), whose weights sum to one. The
    primitives are fixed; only the combinators depend on the target and on alpha, and
    the movement lasts T / alpha.

    Parameters
    ----------
    model: the controller's `Chain` model (M, C, N of eq. (28)); the simulated plant
        may differ from it.
    primitives: the `TimeScaledPrimitives` (on the double integrator (29) with
        nq = model.nq), with or without feedback.
    alpha: the time scale, > 0 (scalar); it may be traced (jit, vmap over alpha).

    Task: `Task.reach(target, T / alpha, space="joint")` with target x_f = [q_f, qd_f]
    (2 m,) or q_f (m,), meaning x_f = [q_f, 0] (as for `ChainPrimitives`); its
    duration must equal T / alpha when both are concrete. Target jumps re-plan as for
    `ChainPrimitives`: from a switch at t0 the primitives restart from x(t0) and run at
    alpha (t - t0), reaching the new target (a moving one where it is then) at
    t0 + T / alpha. Beyond that the primitives extrapolate and mean nothing.

    Raises
    ------
    TypeError: a model that is not a AbstractMechanicalPlant, primitives that are not
        `TimeScaledPrimitives`.
    ValueError: primitives for another number of joints, alpha not a finite positive
        scalar.
    """

    model: AbstractMechanicalPlant
    primitives: TimeScaledPrimitives
    alpha: Array

    def __init__(self, model: AbstractMechanicalPlant, primitives: TimeScaledPrimitives, alpha):
        check_mechanical("model", model)
        what = f"m = {model.nq} joints"
        self.alpha = check_time_scale(model, primitives, alpha, model.nq, what)
        self.model, self.primitives = model, primitives

    def final_state(self, target: Array) -> Array:
        """x_f (2 m,) from a target x_f (2 m,) or q_f (m,) (then qd_f = 0)."""
        return joint_final_state(self.model.nq, target)

    def combinators(self, target: Array) -> Array:
        """lambda(x_f, alpha) (n + 2,) of Appendix D's matrix equation."""
        return self.primitives.combinators(self.final_state(target), self.alpha)

    def linear_state(self, x: Array) -> Array:
        """z = x = [q, qd] (eq. (29))."""
        return x

    def linearizing_torque(self, x: Array, v: Array) -> Array:
        """u = M(q) v + C qd + N (m,) [N m], eq. (28)."""
        return state_linearizing_torque(self.model, x, v)

    def control(self, x0: Array, x: Array, t: Array, target: Array) -> Array:
        """u = M(q) v + C qd + N (m,) [N m], v = sum_k lambda_k phi^k(x0, x, alpha t)."""
        v = self.combinators(target) @ self.primitives.primitives(x0, x, self.alpha * t)
        return self.linearizing_torque(x, v)

    def validate(self, x0: Array, task: Task) -> None:
        hint = ", T / alpha: reach with Task.reach(target, T / alpha, ...)"
        check_joint_task("TimeScaledController", self.model.nq, task, self.movement_time, hint)
        check_shape("x0", x0, (self.model.nx,))

    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> ChainPrimitivesState:
        """The primitives started from x (2 m,) at t0 [s] toward the target of `segment`,
        reached at t0 + T / alpha (`joint_arrival_state`)."""
        x_f = joint_arrival_state(self.model.nq, task, segment, t0 + self.movement_time)
        return ChainPrimitivesState(task, segment, t0, x, self.combinators(x_f))


class TimeScaledTaskController(AbstractTaskOrientedController, AbstractTimeScaledController):
    """Time-scaled task-oriented primitives (Note 9): Prop. 6's primitives on the input
    to output linearized chain, u = alpha(x) v + beta(x) (eq. (34)) with
    v = sum_k lambda_k(z_f, alpha) phi^k(z0, z, alpha t) (eq. (63)) on y'' = v, z = [y, y']
    (eq. (35)): one fixed set of 2p + 2 primitives drives the task output to z_f in
    T / alpha for every alpha.

    (alpha(x) of eq. (34) is the linearizing gain; the time scale is the field `alpha`.)
    As for `TimeScaledController` the lambda_k do not sum to one, so the torque is formed
    as alpha(x) v + beta(x); as 2p + 3 task-oriented primitives (eq. (36)) it is
    sum_k w_k Phi^k(x0, x, alpha t), Phi^k = alpha(x) phi^k + beta(x), with Appendix D's
    extra primitive Phi^{K+1} = beta(x) weighted 1 - sum_k lambda_k.

    Parameters
    ----------
    model: the controller's chain model (p = model.ny <= m = model.nq); the simulated
        plant may differ from it.
    primitives: `TimeScaledPrimitives` on the p-dimensional double integrator (35)
        (nq = p, state z = [y, y'] [m, m/s]), with or without feedback.
    alpha: the time scale, > 0 (scalar); it may be traced.
    null_damping, secondary, secondary_gains: redundant chains (p < m, Note 10), as
        for `TaskPrimitiveController` (`io_linearization`).

    Task: an output-space task of dimension p with duration T / alpha (checked when
    concrete): `Task.reach(y_f, T / alpha)` gives z_f = [y_f; 0], a moving target
    z_f = [its position at T / alpha; its velocity] (`final_output_state`). Target
    jumps re-plan: from a switch at t0 the primitives restart from z(t0) and run at
    alpha (t - t0), reaching the new target at t0 + T / alpha.

    Raises
    ------
    TypeError: a model that is not a mechanical plant, primitives that are not
        `TimeScaledPrimitives`, a secondary task that is not a function.
    ValueError: p > m, primitives for another output dimension, alpha not a finite
        positive scalar, a secondary task of the wrong shape or for p = m.
    """

    model: AbstractMechanicalPlant
    primitives: TimeScaledPrimitives
    alpha: Array
    null_damping: float
    secondary: SecondaryTask | None = eqx.field(static=True)
    secondary_gains: tuple[float, float]

    def __init__(
        self,
        model: AbstractMechanicalPlant,
        primitives: TimeScaledPrimitives,
        alpha,
        *,
        null_damping: float = 0.0,
        secondary: SecondaryTask | None = None,
        secondary_gains: tuple[float, float] = (100.0, 20.0),
    ):
        _check_chain(model)
        if secondary is not None:
            _check_secondary(model, secondary)
        what = f"a task output of dimension p = {model.ny} (z = [y, y'], eq. (35))"
        self.alpha = check_time_scale(model, primitives, alpha, model.ny, what)
        self.model, self.primitives = model, primitives
        self.null_damping = null_damping
        self.secondary = secondary
        self.secondary_gains = secondary_gains

    def combinators(self, z_f: Array) -> Array:
        """lambda(z_f, alpha) (2p + 2,) of Appendix D's matrix equation for z_f (2p,)."""
        return self.primitives.combinators(z_f, self.alpha)

    def validate(self, x0: Array, task: Task) -> None:
        hint = ", T / alpha: reach with Task.reach(y_f, T / alpha)"
        name = "TimeScaledTaskController"
        check_output_task(name, self.model, task, self.movement_time, hint)
        check_shape("x0", x0, (self.model.nx,))

    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> TaskPrimitiveState:
        """The primitives started from the output state of x at t0 [s] toward the target
        of `segment`, reached at t0 + T / alpha (`final_output_state`)."""
        z_f = final_output_state(task, self.movement_time, segment, t0)
        return TaskPrimitiveState(
            task, segment, t0, self.linear_state(x), z_f, self.combinators(z_f)
        )


__all__ = [
    "AbstractTimeScaledController",
    "TimeScaledController",
    "TimeScaledTaskController",
    "check_time_scale",
    "TimeScaledPrimitives",
    "check_time_scaled_choice",
    "time_scaled_combinator_matrix",
    "combinator_rhs",
    "denormalize_state",
    "normalize_state",
    "seed_convergence_points",
    "seed_time_scales",
    "time_scaled_combinators",
]
