"""A minimum-jerk reference generator: the outer level of a planner-tracker cascade."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..._validate import check_shape
from ...plants import AbstractMechanicalPlant, check_mechanical
from ...task import Task
from ..optimal.minimum_jerk import MinimumJerkPlan, follow_schedule, plan_toward, reference_at
from .cascade import AbstractOuterController
from .reference import MotionReference, check_task_dimension, task_space_state


class MinimumJerkState(eqx.Module):
    task: Task
    plan: MinimumJerkPlan


class MinimumJerkReference(AbstractOuterController):
    """The minimum-jerk reference r(t) toward the task's targets (Flash & Hogan 1985).

    In the task's space (joint: r = q_d [rad]; output: r = y_d [m]), from the
    measured position and velocity of the initial state x0 = [q, qd] and zero
    acceleration, to the target in the task's movement time T, arriving with the
    target's velocity (`reachkit.control.optimal.minimum_jerk`); re-planned from
    the current reference (position, velocity, acceleration) when the target
    jumps, and the target itself once reached. The reference is a
    `MotionReference` (r, r', r'') of the task's space.

    It reads the whole plant state x (as a tracker's task parameters) through its
    `model`, a mechanical plant.
    """

    model: AbstractMechanicalPlant

    def __check_init__(self):
        check_mechanical("model", self.model)

    def init(self, y0: Array, task: Task) -> MinimumJerkState:
        check_shape("the plant state x0 that MinimumJerkReference plans from", y0, (self.model.nx,))
        check_task_dimension(self.model, task)
        p0, v0 = task_space_state(self.model, task.space, y0)
        plan = plan_toward(task, jnp.asarray(0), jnp.asarray(0.0), (p0, v0, jnp.zeros_like(p0)))
        return MinimumJerkState(task, plan)

    def reference(
        self, state: MinimumJerkState, y: Array, t: Array
    ) -> tuple[MotionReference, MinimumJerkState]:
        task = state.task
        plan = follow_schedule(task, state.plan, t)
        r, rd, rdd = reference_at(task, plan, t)
        return MotionReference(r, rd, rdd, task.space), MinimumJerkState(task, plan)
