"""Task-oriented motion primitives (Nori & Frezza 2005, section 6, eqs. (33)-(36), (41)).

The input to output linearization u = alpha(x) v + beta(x) (eq. (34), Table 3) makes
the task output y = h(q) in R^p a double integrator y'' = v with state
z = [y; y'] in R^{2p} (eq. (35)). Primitives phi^k(z0, z, t) of that linear system
(a `PrimitiveSet`, section 4.2) become task-oriented primitives of the chain
(Definition 3),

    Phi^k(x0, x, t) = alpha(x) phi^k(z0, z, t) + beta(x),            (36)

and u = sum_k lambda_k(z_f) Phi^k (eq. (33)) drives the output to z_f whatever x0
is, because the combinators sum to one (eq. (15b)). With K = 2p + 1 convergence
points z_f^k in z-space satisfying (17) (`task_primitive_set`) every
z_f = [y_f; y'_f] is reached, a nonzero final hand velocity included: Problem 2 is
solved with 2p + 1 primitives, fewer than the n + 1 = 2m + 1 of the "trivial
solution" (inverse kinematics, then section 5.1's state primitives,
`trivial_solution`) when the chain is redundant (p < m).

Lower bounds. Prop. 1 (section 3.1) proves K >= n for Problem 1 and Prop. 8
(section 6.1.1) K >= 2p for Problem 2, both from the injectivity of lambda (Lemma
1): nothing smaller can work for *any* primitives. For primitives built from
convergence points and combinators that sum to one (eq. (15)), Prop. 5 needs
K >= 2p + 1 (condition (17)); with fewer points `PrimitiveSet` refuses. With K
affinely independent points, K <= 2p, the reachable final states are exactly their
affine hull, of dimension K - 1 < 2p (`affine_hull_primitive_set`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_finite, check_shape, is_concrete
from ...plants import AbstractMechanicalPlant, plant_name
from ...task import Task
from ..baselines.feedback_linearization import (
    SecondaryTask,
    _check_chain,
    io_linearizing_torque,
    output_state,
)
from ..optimal.lq import (
    AbstractFixedFinalState,
    double_integrator_problem,
    integrator_chain,
    minimum_energy,
)
from .chain_primitives import (
    AbstractPrimitiveController,
    ChainPrimitives,
    arrival_target,
    basis_convergence_points,
    check_planned_task,
)
from .combinators import affine_dimension
from .convergence_points import optimal_convergence_points
from .primitive_set import (
    TABLE4_CONVERGENCE_POINTS,
    TABLE4_GAIN,
    ConstantGain,
    PrimitiveSet,
    TerminalGain,
)


def _check_task_dimension(p) -> int:
    if isinstance(p, bool) or not isinstance(p, int | np.integer) or p < 1:
        raise ValueError(f"the task dimension p must be a positive integer, got {p!r}")
    return int(p)


def workspace_convergence_points(center, position_radius: float, speed: float) -> np.ndarray:
    """2p + 1 convergence points z_f^k = [y_f^k; y'_f^k] around the hand position
    `center` (p,) [m], (2p + 1, 2p).

    Section 7's regular simplex (`optimal_convergence_points(2p)`, eq. (39), the
    equally spaced minimum-variance placement) with unit circumradius, centred at
    [center; 0] and scaled by `position_radius` [m] in the position and `speed`
    [m/s] in the velocity coordinates. Every point has |y_f^k - center| <=
    position_radius and |y'_f^k| <= speed, so for a center inside the workspace and
    a small radius each single primitive's convergence point is a reachable hand
    state (Definition 3), unlike `basis_convergence_points(2p)` (1 m from the
    base). The seed is silent on the placement in z-space (Table 4 places three
    points at rest, Table 5 a simplex with zero velocity); the scaling is ours.

    Raises ValueError for a non-finite center or non-positive radius or speed.
    """
    center = np.asarray(center, dtype=float)
    if center.ndim != 1 or center.size < 1:
        raise ValueError(f"center must be a hand position (p,), got shape {center.shape}")
    check_finite("center", center)
    if not (np.isfinite(position_radius) and position_radius > 0):
        raise ValueError(f"position_radius must be a positive length [m], got {position_radius}")
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive speed [m/s], got {speed}")
    p = center.size
    simplex = optimal_convergence_points(2 * p)
    simplex = simplex - simplex.mean(axis=0)
    simplex /= np.linalg.norm(simplex, axis=1).max()
    scale = np.concatenate([np.full(p, position_radius), np.full(p, speed)])
    return np.concatenate([center, np.zeros(p)]) + simplex * scale


def task_primitive_set(
    p: int,
    T=None,
    *,
    convergence_points=None,
    problem: AbstractFixedFinalState | None = None,
    feedback: Array | ConstantGain | TerminalGain | None = None,
) -> PrimitiveSet:
    """K = 2p + 1 task-oriented primitives phi^k on z = [y; y'] (section 6.1.2, eq. (36)).

    A `PrimitiveSet` on the output double integrator z' = A z + B v (eq. (35),
    `integrator_chain(2, p)`) whose combinators target the full output state
    z_f = [y_f; y'_f] (output matrix I): u = sum_k lambda_k(z_f) Phi^k reaches any
    z_f, a nonzero final velocity included (Props. 4-5, eqs. (15)-(19)).

    Parameters
    ----------
    p: the task dimension (e.g. 2 for the planar hand).
    T: movement time [s] (used unless `problem` is given).
    convergence_points: (K, 2p) points z_f^k = [y_f^k, y'_f^k] [m, m/s] satisfying
        (17), so K >= 2p + 1; default `basis_convergence_points(2p)` (e_1, ..., e_2p,
        0: explicit combinators lambda = [z_f, 1 - sum z_f], eq. (19)). For a
        chain, `workspace_convergence_points` places them where each primitive
        alone can go.
    problem: the reaching problem whose gains build the zeta^k (eq. (23)), posed
        on (35); default `minimum_energy(A, B, T)` (Q = 0, R = I).
    feedback: the gain G (p, 2p) of eq. (26) (array, `ConstantGain` or
        `TerminalGain`); None for the feedforward primitives alone.

    Raises
    ------
    ValueError: p not a positive integer, neither T nor problem, a problem not on
        (35), and (from `PrimitiveSet`) fewer than 2p + 1 points ("the combinator
        system (15) ... is rank-deficient") or points violating (17).
    """
    p = _check_task_dimension(p)
    problem = double_integrator_problem(p, T, problem, name="(35)")
    if convergence_points is None:
        convergence_points = basis_convergence_points(2 * p)
    return PrimitiveSet(problem, convergence_points, feedback=feedback)


def affine_hull_basis(points) -> np.ndarray:
    """An orthonormal basis (K - 1, n) (rows) of the directions of the affine hull of
    K points (K, n): span(z_f^k - z_f^K), the left side of eq. (18).

    Raises ValueError when the points are affinely dependent (the differences span
    fewer than K - 1 dimensions: `affine_dimension`, reachkit's one rank test) or
    K < 2.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[0] < 2:
        raise ValueError(f"points must be (K, n) with K >= 2, got shape {points.shape}")
    check_finite("points", points)
    dimension = affine_dimension(points)
    if dimension < points.shape[0] - 1:
        raise ValueError(
            f"the {points.shape[0]} points are affinely dependent: their differences "
            f"z_f^k - z_f^K span {dimension} < {points.shape[0] - 1} dimensions"
        )
    return np.linalg.svd(points[:-1] - points[-1], full_matrices=False)[2]


def affine_hull_primitive_set(
    convergence_points,
    T=None,
    *,
    problem: AbstractFixedFinalState | None = None,
    feedback: Array | ConstantGain | TerminalGain | None = None,
) -> PrimitiveSet:
    """K <= 2p affinely independent task primitives with least-squares combinators:
    the lower bound of Props. 1 and 8 made visible (sections 3.1, 6.1.1).

    With K < 2p + 1 points the combinator system (15) is rank-deficient and
    `task_primitive_set` refuses. Here the combinators solve eq. (18) in the least
    squares sense under the exact constraint (15b), sum_k lambda_k = 1: the
    `PrimitiveSet`'s output matrix C (K - 1, 2p) is an orthonormal basis of the
    directions of the points' affine hull (`affine_hull_basis`), so that
    sum_k lambda_k z_f^k is the orthogonal projection of the target z_f onto the
    hull. Because the lambda_k still sum to one the combination is a primitive
    (Prop. 3) and drives every z0 to that projection: the reachable final states
    are the affine hull, of dimension K - 1 < 2p, and a target off it is missed by
    exactly its distance to the hull. Give the controller the task's full z_f; it
    targets C z_f.

    Parameters: `convergence_points` (K, 2p) with K <= 2p, the others as in
    `task_primitive_set`. Raises ValueError for K > 2p (use `task_primitive_set`)
    or affinely dependent points.
    """
    points = np.asarray(convergence_points, dtype=float)
    if points.ndim != 2 or points.shape[1] % 2:
        raise ValueError(
            f"convergence_points must be (K, 2p) output states [y, y'], got {points.shape}"
        )
    K, n = points.shape
    if K > n:
        raise ValueError(
            f"{K} points in R^{n} can span it (K >= 2p + 1 = {n + 1} solves Problem 2): "
            "use task_primitive_set"
        )
    problem = double_integrator_problem(n // 2, T, problem, name="(35)")
    return PrimitiveSet(problem, points, output_matrix=affine_hull_basis(points), feedback=feedback)


class TaskPrimitiveState(eqx.Module):
    """The state of the task-oriented primitive controllers (`TaskPrimitiveController`,
    `TimeScaledTaskController`): the task, its segment in force (int), the time t0 [s]
    the primitives were (re-)planned at, the output state z0 (2p,) at t0, the final
    output state z_f (2p,) they aim at, and its combinators lambda (K,)."""

    task: Task
    segment: Array
    t0: Array
    z0: Array
    final_state: Array
    combinators: Array


def final_output_state(task: Task, T, segment=0, t0=0.0) -> Array:
    """z_f = [y_f; y'_f] (2p,) for primitives started at t0 [s] toward the task's
    `segment` (default: the first, at t0 = 0) that last T [s]: the target at t0 + T.

    A `Task.reach(y_f, T)` gives z_f = [y_f; 0] (rest at the end); a
    `Task.moving(start, velocity, T)` gives z_f = [start + velocity T; velocity]:
    the hand meets the moving target at T with the target's velocity
    (interception). The final hand velocity is thus the segment's target velocity.
    """
    return jnp.concatenate(arrival_target(task, segment, t0 + T))


def check_output_task(
    controller: str,
    model: AbstractMechanicalPlant,
    task: Task,
    movement_time: Array,
    hint: str = "",
) -> None:
    """`check_planned_task` for an output-space task of the model's dimension p."""
    p = model.ny
    if task.space != "output" or task.dim != p:
        raise ValueError(
            f"{controller} needs an output-space task of dimension {p} for "
            f"{plant_name(model)}, got a {task.space} task of dimension {task.dim}"
        )
    check_planned_task(controller, task, movement_time, hint)


class AbstractTaskOrientedController(AbstractPrimitiveController):
    """What the task-oriented primitive controllers share (section 6.1.2): the state
    z = [y, y'] of the input-output linearized chain y'' = v (eq. (35)) and the
    linearizing feedback u = alpha(x) v + beta(x) (eq. (34)), with the redundancy
    options of Note 10 (`io_linearization`)."""

    model: eqx.AbstractVar[AbstractMechanicalPlant]
    primitives: eqx.AbstractVar[eqx.Module]
    null_damping: eqx.AbstractVar[float]
    secondary: eqx.AbstractVar[SecondaryTask | None]
    secondary_gains: eqx.AbstractVar[tuple[float, float]]

    def linear_state(self, x: Array) -> Array:
        """z = [h(q); J(q) qd] (2p,) [m, m/s] of the plant state x (Table 3)."""
        return output_state(self.model, x)

    def linearizing_torque(self, x: Array, v: Array) -> Array:
        """u = alpha(x) v + beta(x) (m,) [N m] for the output acceleration v (p,), eq. (34)."""
        return io_linearizing_torque(
            self.model,
            x,
            v,
            null_damping=self.null_damping,
            secondary=self.secondary,
            secondary_gains=self.secondary_gains,
        )


class TaskPrimitiveController(AbstractTaskOrientedController):
    """Task-oriented motion primitives, Nori-Frezza eqs. (33), (36) and (41).

    z = output_state(model, x) = [y, J qd] and v = sum_k lambda_k(z_f) phi^k(z0, z, t)
    from `primitives` (a `PrimitiveSet` on the linearized output system y'' = v),
    then u = alpha(x) v + beta(x) (eq. (34)) from the controller's `model`.

    Target. z_f = `final_output_state(task, T)`: [y_f; 0] for `Task.reach`,
    [start + velocity T; velocity] for `Task.moving` (a nonzero final hand velocity
    y'_f is asked for by a moving target). The combinators target C z_f with C the
    set's output matrix: the full z_f for `task_primitive_set` (2p + 1 points),
    the position y_f for Table 4's three points (which end at rest: a nonzero
    target velocity is refused), the projection onto the hull for
    `affine_hull_primitive_set`. When both are concrete, the task's duration must
    equal the primitives' T. Target jumps re-plan: at a switch the primitives restart
    from the current output state, z0 := z(t), t0 := t, toward the new segment's
    target z_f = `final_output_state(task, T, segment, t0)` (a moving one where it is
    at t0 + T), and are evaluated at t - t0 (Note 1).

    Redundant chains (p < m, Note 10): `null_damping` kn [1/s] damps the joint
    velocity in the null space of J, or `secondary` (q -> y_hat (m - p,)) is
    driven to zero with `secondary_gains` (see `io_linearization`); the default
    kn = 0 leaves the null-space motion undamped.
    """

    model: AbstractMechanicalPlant
    primitives: PrimitiveSet
    null_damping: float = 0.0
    secondary: SecondaryTask | None = eqx.field(static=True, default=None)
    secondary_gains: tuple[float, float] = (100.0, 20.0)

    def __check_init__(self):
        _check_chain(self.model)
        n = 2 * self.model.ny
        if self.primitives.problem.A.shape != (n, n):
            raise ValueError(
                f"the primitives must act on z = [y, y'] ({n},) of {plant_name(self.model)}, got a "
                f"problem of state dimension {self.primitives.problem.A.shape[0]}"
            )

    @property
    def T(self) -> Array:
        """The movement time of the primitives (s)."""
        return self.primitives.problem.T

    def combinators(self, z_f: Array) -> Array:
        """lambda (K,) for the final output state z_f (2p,): those of C z_f, eq. (15)."""
        return self.primitives.combinators(self.primitives.output_matrix @ z_f)

    def validate(self, x0: Array, task: Task) -> None:
        p = self.model.ny
        check_output_task("TaskPrimitiveController", self.model, task, self.T)
        C = self.primitives.output_matrix
        if is_concrete(task.velocities, C):
            blind = np.allclose(np.asarray(C)[:, p:], 0.0)
            if blind and np.any(np.asarray(task.velocities) != 0):
                raise ValueError(
                    "these primitives end at rest (their combinators see only the position): "
                    "a moving target's final velocity needs 2p + 1 points in z-space "
                    "(task_primitive_set)"
                )
        check_shape("x0", x0, (self.model.nx,))

    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> TaskPrimitiveState:
        """The primitives started from the output state of x (2 m,) at t0 [s] toward the
        target of `segment`, reached at t0 + T (`final_output_state`)."""
        z_f = final_output_state(task, self.T, segment, t0)
        return TaskPrimitiveState(
            task, segment, t0, self.linear_state(x), z_f, self.combinators(z_f)
        )

    def planned_control(self, state: TaskPrimitiveState, x: Array, t: Array) -> Array:
        """u = alpha(x) v + beta(x) (m,) [N m], v = sum_k lambda_k phi^k(z0, z, t - t0)."""
        z = self.linear_state(x)
        v = state.combinators @ self.primitives.primitives(state.z0, z, t - state.t0)
        return self.linearizing_torque(x, v)


def inverse_kinematics_state(
    model: AbstractMechanicalPlant, z_f, q_guess, *, iterations: int = 50, tolerance: float = 1e-10
) -> Array:
    """A chain state x_f = [q_f, qd_f] (2m,) whose output state is z_f = [y_f; y'_f]
    (section 6, the inverse kinematic step of the "trivial solution").

    q_f by Newton steps q <- q + J^+ (y_f - h(q)) from `q_guess` (m,) (J^+ the
    Moore-Penrose pseudo-inverse, so for p < m the minimum-norm correction: a
    solution near the guess), then qd_f = J^+(q_f) y'_f (the minimum-norm joint
    velocity). The seed does not say which of the many x_f of a redundant chain to
    take; this is our choice.

    Raises ValueError for wrong shapes, or (concrete inputs) when the output
    residual |h(q_f) - y_f| after `iterations` steps exceeds `tolerance` [m]
    (a target outside the workspace or a singular guess).
    """
    _check_chain(model)
    p, m = model.ny, model.nq
    z_f = jnp.asarray(z_f, jnp.float64)
    q = jnp.asarray(q_guess, jnp.float64)
    check_shape("z_f", z_f, (2 * p,))
    check_shape("q_guess", q, (m,))
    y_f, yd_f = z_f[:p], z_f[p:]

    def output(q):
        return model.output(jnp.concatenate([q, jnp.zeros(m)]))

    def newton(_, q):
        return q + jnp.linalg.pinv(model.output_jacobian(q)) @ (y_f - output(q))

    q = jax.lax.fori_loop(0, iterations, newton, q)
    residual = jnp.linalg.norm(output(q) - y_f)
    if is_concrete(residual) and not float(residual) <= tolerance:
        raise ValueError(
            f"inverse kinematics did not reach y_f = {np.asarray(y_f).tolist()} from "
            f"q_guess = {np.asarray(q_guess).tolist()}: residual {float(residual):.3g} m "
            f"> {tolerance:g} m"
        )
    return jnp.concatenate([q, jnp.linalg.pinv(model.output_jacobian(q)) @ yd_f])


def trivial_solution(
    model: AbstractMechanicalPlant, T, z_f, q_guess, **primitive_options
) -> tuple[ChainPrimitives, Task]:
    """Section 6's "trivial solution" of Problem 2: the state x_f =
    `inverse_kinematics_state(model, z_f, q_guess)` and section 5.1's K = n + 1 =
    2m + 1 state primitives (`ChainPrimitives(model, T, **primitive_options)`)
    that reach it. Returns the controller and the joint-space task
    `Task.reach(x_f, T, space="joint")`. Its primitives are not task oriented:
    each drives the whole state, and there are 2m + 1 >= 2p + 1 of them.
    """
    x_f = inverse_kinematics_state(model, z_f, q_guess)
    return ChainPrimitives(model, T, **primitive_options), Task.reach(x_f, T, space="joint")


def minimum_energy_primitives(T) -> PrimitiveSet:
    """Section 8's minimum-energy primitives: Q = 0, R = I on the planar double
    integrator y'' = v (n = 4), with Table 4's three convergence points (1, 0),
    (0, 1), (1, 1) at rest, combinators of eq. (42) on the position and Table 4's
    gain G: the same construction as `table4_primitives`, with the minimum-energy
    problem in place of minimum jerk."""
    problem = minimum_energy(*integrator_chain(2, 2), T)
    return PrimitiveSet(
        problem, TABLE4_CONVERGENCE_POINTS, output_matrix=jnp.eye(2, 4), feedback=TABLE4_GAIN
    )
