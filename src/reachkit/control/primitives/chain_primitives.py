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

Target schedules. Note 1 defines the primitives for a generic initial time t0,
Phi^k(x(t0), x(t), t - t0). The primitive controllers (`AbstractPrimitiveController`)
use it to follow a task's schedule: at each switch of the target (a jump) they
restart the primitives from the current state, x0 := x(t), t0 := t, with the
combinators of the new target, which is reached at t0 + T (`replan_at_switch`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import TypeVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape, is_concrete
from ...plants import AbstractMechanicalPlant, check_mechanical
from ...task import Task
from .._controller import AbstractController
from ..optimal.lq import AbstractFixedFinalState, double_integrator_problem
from .primitive_set import ConstantGain, PrimitiveSet, TerminalGain

S = TypeVar("S", bound=eqx.Module)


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


def arrival_target(task: Task, segment: Array, arrival: Array) -> tuple[Array, Array]:
    """The target of the task's `segment` at time `arrival` [s] and its velocity, (d,) each.

    Primitives (re-)planned at t0 toward a segment meet its target at t0 + T: they aim
    at where a moving target is then, with its velocity (a fixed target: the target at
    rest). On the first segment at t0 = 0 this is targets[0] + velocities[0] T."""
    velocity = task.velocities[segment]
    return task.targets[segment] + velocity * (arrival - task.switch_times[segment]), velocity


def joint_arrival_state(nq: int, task: Task, segment: Array, arrival: Array) -> Array:
    """x_f (2 nq,) that a joint-space task's `segment` asks for at `arrival` [s]
    (`arrival_target`): [q_f(arrival), its velocity] for targets q_f (nq,) (a fixed
    q_f: rest at q_f, as `joint_final_state`), the target state x_f(arrival) itself
    for targets x_f (2 nq,)."""
    position, velocity = arrival_target(task, segment, arrival)
    if task.dim == nq:
        return jnp.concatenate([position, velocity])
    return position


def replan_at_switch(plan: Callable[..., S], state: S, x: Array, t: Array) -> S:
    """The controller state at time t [s]: `state` while the task's segment is the one
    it was planned for; from a switch (a target jump) on, `plan(task, segment, t, x)`,
    the primitives restarted from the current state x at t0 = t toward the new
    segment's target (Note 1's primitives Phi^k(x(t0), x(t), t - t0) with t0 the switch).

    `state` has fields `task` and `segment`. Both states are computed and one is chosen
    with jnp.where (no Python branch on traced values): jittable and vmappable. A task of
    one segment (a static shape) never switches: its state is returned as it is, so the
    compiled step is the plan's alone."""
    if state.task.targets.shape[-2] == 1:
        return state
    segment = state.task.segment_at(t).astype(state.segment.dtype)
    switched = segment != state.segment
    replanned = plan(state.task, segment, t, x)
    return jax.tree.map(lambda new, old: jnp.where(switched, new, old), replanned, state)


def check_planned_task(controller: str, task: Task, movement_time: Array, hint: str = "") -> None:
    """Raise ValueError unless the task's duration equals `movement_time` (when both are
    concrete): the primitives reach each segment's target in their own movement time,
    which the task must ask for; `hint` ends the message. Any number of segments
    (target jumps) is accepted: the controllers re-plan at each (`replan_at_switch`)."""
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
    """The state of the joint-space primitive controllers (`ChainPrimitives`,
    `TimeScaledController`, `ParameterInvariantPrimitives`): the task, its segment in
    force (int), the time t0 [s] the primitives were (re-)planned at, the state x0
    (2 m,) at t0 they start from, and the combinators lambda (K,) of that segment's
    target."""

    task: Task
    segment: Array
    t0: Array
    x0: Array
    combinators: Array

    @property
    def z0(self) -> Array:
        """The start state of the linearized system (29), z0 = x0 (eq. (28) keeps z = x)."""
        return self.x0


class AbstractPrimitiveController(AbstractController):
    """A motion-primitive controller that follows the task's schedule.

    `plan(task, segment, t0, x)` gives the state of primitives started from the plant
    state x at time t0 toward the target of `segment`; `planned_control(state, x, t)`
    evaluates them at t - t0. `init` plans from x0 at t0 = 0 toward segment 0, and
    `step` re-plans when the target jumps (`follow`, `replan_at_switch`), then applies
    the plan. A continuous-time rollout can call `follow` at the start of each step and
    `planned_control` at every stage.
    """

    @abc.abstractmethod
    def validate(self, x0: Array, task: Task) -> None:
        """Raise ValueError unless the task and the initial state x0 suit the controller."""

    @abc.abstractmethod
    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> eqx.Module:
        """The controller state of primitives started from x at t0 toward `segment`."""

    @abc.abstractmethod
    def planned_control(self, state: eqx.Module, x: Array, t: Array) -> Array:
        """The control u (nu,) of the plan in `state` at time t in state x (no re-plan)."""

    def init(self, x0: Array, task: Task) -> eqx.Module:
        x0 = jnp.asarray(x0, jnp.float64)
        self.validate(x0, task)
        return self.plan(task, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.float64), x0)

    def follow(self, state: S, x: Array, t: Array) -> S:
        """`state`, or the plan from (x, t) when the task's segment has switched."""
        return replan_at_switch(self.plan, state, x, t)

    def step(self, state: eqx.Module, x: Array, t: Array) -> tuple[Array, eqx.Module]:
        state = self.follow(state, x, t)
        return self.planned_control(state, x, t), state


class ChainPrimitives(AbstractPrimitiveController):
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
    meaning x_f = [q_f, 0] (rest at the end); the task's duration must equal the
    primitives' T when both are concrete. Target jumps (`Task.jumps`) re-plan: at a
    switch the primitives restart from the current state, x0 := x(t), t0 := t, with
    the combinators of the new target, and are evaluated at t - t0 (Note 1); a moving
    target (a segment with a velocity) is aimed at where it is at t0 + T, with its
    velocity (`joint_arrival_state`). The primitives are defined on [t0, t0 + T];
    beyond it (until the next switch) they extrapolate the gains of eq. (22) and mean
    nothing.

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

    def validate(self, x0: Array, task: Task) -> None:
        check_joint_task("ChainPrimitives", self.model.nq, task, self.T)
        check_shape("x0", x0, (self.model.nx,))

    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> ChainPrimitivesState:
        """The primitives started from the state x (2 m,) at t0 [s] toward the target of
        `segment`, which they reach at t0 + T (`joint_arrival_state`)."""
        x_f = joint_arrival_state(self.model.nq, task, segment, t0 + self.T)
        return ChainPrimitivesState(task, segment, t0, x, self.combinators(x_f))

    def planned_control(self, state: ChainPrimitivesState, x: Array, t: Array) -> Array:
        """u = sum_k lambda_k Phi^k(x0, x, t - t0) (m,) [N m] of the plan in `state`."""
        return state.combinators @ self.primitives(state.x0, x, t - state.t0)
