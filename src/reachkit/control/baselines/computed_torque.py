"""Computed-torque control tracking a minimum-jerk reference, in joint or task space."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ...plants import AbstractMechanicalPlant, plant_name
from ...task import Task
from .._controller import AbstractController
from ..optimal.minimum_jerk import MinimumJerkPlan, follow_schedule, plan_toward, reference_at


class ComputedTorqueState(eqx.Module):
    task: Task
    plan: MinimumJerkPlan


class ComputedTorque(AbstractController):
    """Computed torque (feedback linearization) along a minimum-jerk reference.

    The reference r(t) goes from the initial state to the task's target in the
    task's movement time (re-planned from the current reference when the target
    jumps). The commanded acceleration is
        a = r'' + Kd (r' - y') + Kp (r - y)
    in the task's space: joint space (y = q, qdd = a) or output space (y the
    end-effector output, qdd = J^+ (a - Jdot qd) - Kn (I - J^+ J) qd, the null
    space damped). Then tau = M(q) qdd + C qd + g + F qd from the controller's
    `model` (exact tracking when the model is the plant).
    Gains in 1/s^2 and 1/s (defaults: natural frequency 20 rad/s, critical
    damping); `null_damping` [1/s] acts only on redundant chains.
    """

    model: AbstractMechanicalPlant
    kp: float = 400.0
    kd: float = 40.0
    null_damping: float = 10.0

    def _task_state(self, task: Task, x: Array) -> tuple[Array, Array]:
        q, qd = x[: self.model.nq], x[self.model.nq :]
        if task.space == "joint":
            return q, qd
        return self.model.output(x), self.model.output_jacobian(q) @ qd

    def init(self, x0: Array, task: Task) -> ComputedTorqueState:
        expected = self.model.nq if task.space == "joint" else self.model.ny
        if task.dim != expected:
            raise ValueError(
                f"the {task.space}-space task for {plant_name(self.model)} needs targets of "
                f"dimension {expected}, got {task.dim}"
            )
        y0, yd0 = self._task_state(task, x0)
        plan = plan_toward(task, jnp.asarray(0), jnp.asarray(0.0), (y0, yd0, jnp.zeros_like(y0)))
        return ComputedTorqueState(task, plan)

    def step(self, state: ComputedTorqueState, x: Array, t: Array):
        task = state.task
        plan = follow_schedule(task, state.plan, t)
        r, rd, rdd = reference_at(task, plan, t)
        y, yd = self._task_state(task, x)
        a = rdd + self.kd * (rd - yd) + self.kp * (r - y)
        q, qd = x[: self.model.nq], x[self.model.nq :]
        if task.space == "joint":
            qdd = a
        else:
            jac = self.model.output_jacobian(q)
            pinv = jnp.linalg.pinv(jac)
            drift = self.model.output_jdot_qdot(q, qd)
            null = jnp.eye(self.model.nq) - pinv @ jac
            qdd = pinv @ (a - drift) - self.null_damping * null @ qd
        tau = self.model.inverse_dynamics(q, qd, qdd)
        return tau, ComputedTorqueState(task, plan)
