"""Motion primitives for kinematic chains by state feedback linearization
(Nori & Frezza 2005, section 5.1).

The input to state linearizing feedback u = M(q) v + C(q, qd) qd + N(q, qd)
(eq. (28)) turns the chain (1) into the double integrator qdd = v, whose state
space realization z' = A z + B v, A = [[0, I], [0, 0]], B = [[0], [I]] (eq. (29))
has the chain's state as its state, z = x = [q, qd] (n = 2 m). The linear
primitives phi^k of section 4.2 (eq. (26), `PrimitiveSet`) for (29), with n + 1
convergence points x_f^k, combine with combinators lambda(x_f) that sum to one
(eq. (15)), so that

    u = M(q) sum_k lambda_k phi^k + C qd + N = sum_k lambda_k Phi^k(x0, x, t),
    Phi^k(x0, x, t) = M(q) phi^k(x0, x, t) + C(q, qd) qd + N(q, qd),

and each Phi^k alone drives the chain to x_f^k from any x0 in time T: the n + 1
primitives Phi^k solve problem 1 for the nonlinear chain.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape, is_concrete
from ...plants import AbstractMechanicalPlant, check_mechanical
from ...task import Task
from .._controller import AbstractController
from ..optimal.lq import AbstractFixedFinalState, double_integrator_problem
from .primitive_set import ConstantGain, PrimitiveSet, TerminalGain


def basis_convergence_points(n: int) -> Array:
    """The n + 1 convergence points e_1, ..., e_n, 0 of R^n, (n + 1, n).

    They satisfy the solvability condition (17) (the differences e_k - 0 span R^n),
    and their combinators are explicit: lambda_k(x_f) = x_f,k for k <= n and
    lambda_{n+1} = 1 - sum_k x_f,k (eq. (19)). Units are those of the state
    x = [q, qd]: e_k is 1 rad (or m) on joint k for k <= m, 1 rad/s on joint k - m
    for k > m.
    """
    return jnp.vstack([jnp.eye(n), jnp.zeros((1, n))])


def joint_final_state(nq: int, target: Array) -> Array:
    """x_f (2 nq,) from a joint-space target x_f (2 nq,) or q_f (nq,) (then qd_f = 0)."""
    target = jnp.asarray(target, jnp.float64)
    if target.shape == (nq,):
        return jnp.concatenate([target, jnp.zeros(nq)])
    check_shape("target", target, (2 * nq,))
    return target


def check_planned_task(controller: str, task: Task, movement_time: Array, hint: str = "") -> None:
    """Raise ValueError unless `task` has one target segment and a duration equal to
    `movement_time` (when both are concrete); `hint` ends the duration message.

    Motion primitives are planned once, from the initial state, towards one target:
    a later segment (a target jump) would be ignored, so it is refused."""
    segments = task.targets.shape[-2]
    if segments != 1:
        raise ValueError(
            f"{controller} plans its primitives once, towards one target: the task has "
            f"{segments} target segments (jumps), give it a single-segment task "
            "(Task.reach or Task.moving), or use ComputedTorque, which re-plans at jumps"
        )
    if is_concrete(task.duration, movement_time) and not np.isclose(task.duration, movement_time):
        raise ValueError(
            f"the task's duration {float(task.duration)} s differs from the primitives' "
            f"movement time {float(movement_time)} s{hint}"
        )


def check_joint_task(
    controller: str, nq: int, task: Task, movement_time: Array, hint: str = ""
) -> None:
    """`check_planned_task` for a joint-space task with target x_f (2 nq,) or q_f (nq,)."""
    if task.space != "joint" or task.dim not in (nq, 2 * nq):
        raise ValueError(
            f"{controller} needs a joint-space task with target x_f ({2 * nq},) or "
            f"q_f ({nq},), got a {task.space} task of dimension {task.dim}"
        )
    check_planned_task(controller, task, movement_time, hint)


class ChainPrimitivesState(eqx.Module):
    """The state of `ChainPrimitives`: the initial state x0 (2 m,) the primitives
    are planned from, and the combinators lambda (n + 1,) of the target."""

    x0: Array
    combinators: Array


class ChainPrimitives(AbstractController):
    """u = sum_k lambda_k(x_f) Phi^k(x0, x, t) for a kinematic chain (section 5.1).

    Parameters
    ----------
    model: the controller's `Chain` model (M, C, N of eq. (28)); the simulated
        plant may differ from it.
    T: movement time (s) of the primitives (used unless `problem` is given).
    convergence_points: (K, 2 m) states x_f^k = [q_f^k, qd_f^k], K >= 2 m + 1,
        satisfying (17); default `basis_convergence_points(2 m)` (the unit basis of
        the state space and the origin).
    problem: the reaching problem on the double integrator (29) whose gains build
        the phi^k (eq. (23)); default `minimum_energy(A, B, T)` (eq. (11)).
    feedback: the gain G (m, 2 m) of eq. (26) on the error z - z_d^k (an array,
        `ConstantGain` or `TerminalGain`), e.g. G = [-Kp I, -Kd I]; None for the
        feedforward primitives alone (the linearization (28) is feedback anyway).

    Task: `Task.reach(target, T, space="joint")` with target either the full
    final state x_f = [q_f, qd_f] (2 m,) or the final joint angles q_f (m,),
    meaning x_f = [q_f, 0] (rest at the end). Only single-segment tasks are
    accepted (no re-planning on jumps); the task's duration must equal the
    primitives' T when both are concrete. The primitives are defined on
    [0, T]; beyond T they extrapolate the gains of eq. (22) and mean nothing.

    Raises
    ------
    ValueError: a model that is not a AbstractMechanicalPlant, convergence points of the wrong
        shape or violating (17) (from `PrimitiveSet`), a problem whose (A, B) are
        not those of (29).
    """

    model: AbstractMechanicalPlant
    primitive_set: PrimitiveSet

    def __init__(
        self,
        model: AbstractMechanicalPlant,
        T=None,
        *,
        convergence_points=None,
        problem: AbstractFixedFinalState | None = None,
        feedback: Array | ConstantGain | TerminalGain | None = None,
    ):
        check_mechanical("model", model)
        m = model.nq
        problem = double_integrator_problem(m, T, problem)
        if convergence_points is None:
            convergence_points = basis_convergence_points(2 * m)
        self.model = model
        self.primitive_set = PrimitiveSet(problem, convergence_points, feedback=feedback)

    @property
    def T(self) -> Array:
        """The movement time of the primitives (s)."""
        return self.primitive_set.problem.T

    @property
    def convergence_points(self) -> Array:
        """x_f^k (K, 2 m), the state each Phi^k drives the chain to."""
        return self.primitive_set.convergence_points

    def final_state(self, target: Array) -> Array:
        """x_f (2 m,) from a target x_f (2 m,) or q_f (m,) (then qd_f = 0)."""
        return joint_final_state(self.model.nq, target)

    def combinators(self, target: Array) -> Array:
        """lambda (K,) with sum 1 and sum_k lambda_k x_f^k = x_f, eqs. (15), (19)."""
        return self.primitive_set.combinators(self.final_state(target))

    def linear_primitives(self, x0: Array, x: Array, t: Array) -> Array:
        """phi^k(x0, x, t) (K, m) of the double integrator (29), eq. (26)."""
        return self.primitive_set.primitives(x0, x, t)

    def primitives(self, x0: Array, x: Array, t: Array) -> Array:
        """Every Phi^k(x0, x, t) = M(q) phi^k(x0, x, t) + C(q, qd) qd + N(q, qd), (K, m)
        [N m] (section 5.1; N includes gravity and the model's joint friction)."""
        m = self.model.nq
        q, qd = x[:m], x[m:]
        phi = self.linear_primitives(x0, x, t)
        return phi @ self.model.mass_matrix(q).T + self.model.bias(q, qd)

    def control(self, x0: Array, x: Array, t: Array, target: Array) -> Array:
        """u = sum_k lambda_k(x_f) Phi^k(x0, x, t) (m,), section 5.1."""
        return self.combinators(target) @ self.primitives(x0, x, t)

    def init(self, x0: Array, task: Task) -> ChainPrimitivesState:
        m = self.model.nq
        check_joint_task("ChainPrimitives", m, task, self.T)
        x0 = jnp.asarray(x0, jnp.float64)
        check_shape("x0", x0, (2 * m,))
        return ChainPrimitivesState(x0, self.combinators(task.targets[0]))

    def step(self, state: ChainPrimitivesState, x: Array, t: Array):
        return state.combinators @ self.primitives(state.x0, x, t), state
