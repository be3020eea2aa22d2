"""Computed-torque control in joint or task space: along a minimum-jerk reference
(`ComputedTorque`) or along an outer controller's reference
(`ComputedTorqueTracker`), by one torque law (`computed_torque`)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ...plants import AbstractMechanicalPlant, check_mechanical, plant_name
from ...task import Task
from .._controller import AbstractController
from ..compose.cascade import AbstractInnerController
from ..compose.minimum_jerk_reference import MinimumJerkReference, MinimumJerkState
from ..compose.reference import (
    MotionReference,
    check_motion_reference,
    space_dimension,
    task_space_state,
)


def computed_torque(
    model: AbstractMechanicalPlant,
    x: Array,
    reference: MotionReference,
    kp: float,
    kd: float,
    null_damping: float,
) -> Array:
    """Computed torque (feedback linearization) along `reference`, (nq,) [N m].

    The commanded acceleration is
        a = r'' + Kd (r' - y') + Kp (r - y)
    in the reference's space: joint space (y = q, qdd = a) or output space (y the
    end-effector output, qdd = J^+ (a - Jdot qd) - Kn (I - J^+ J) qd, the null
    space damped). Then tau = M(q) qdd + C qd + g + F qd from `model` (exact
    tracking when the model is the plant).

    x = [q, qd] (2 nq,); `reference` (r, r', r'') of dimension nq or ny; Kp
    [1/s^2], Kd [1/s], Kn = `null_damping` [1/s] (redundant chains only).
    """
    y, yd = task_space_state(model, reference.space, x)
    a = reference.acceleration + kd * (reference.velocity - yd) + kp * (reference.position - y)
    q, qd = x[: model.nq], x[model.nq :]
    if reference.space == "joint":
        qdd = a
    else:
        jac = model.output_jacobian(q)
        pinv = jnp.linalg.pinv(jac)
        drift = model.output_jdot_qdot(q, qd)
        null = jnp.eye(model.nq) - pinv @ jac
        qdd = pinv @ (a - drift) - null_damping * null @ qd
    return model.inverse_dynamics(q, qd, qdd)


class ComputedTorque(AbstractController):
    """Computed torque (feedback linearization) along a minimum-jerk reference.

    The reference r(t) goes from the initial state to the task's target in the
    task's movement time (re-planned from the current reference when the target
    jumps; `MinimumJerkReference`), in the task's space, and the torque is
    `computed_torque`'s: a = r'' + Kd (r' - y') + Kp (r - y), then
    tau = M(q) qdd + C qd + g + F qd for qdd = a (joint space) or
    qdd = J^+ (a - Jdot qd) - Kn (I - J^+ J) qd (output space).
    Gains in 1/s^2 and 1/s (defaults: natural frequency 20 rad/s, critical
    damping); `null_damping` [1/s] acts only on redundant chains. It is the
    cascade of `MinimumJerkReference` and `ComputedTorqueTracker` written as one
    controller.
    """

    model: AbstractMechanicalPlant
    kp: float = 400.0
    kd: float = 40.0
    null_damping: float = 10.0

    def init(self, x0: Array, task: Task) -> MinimumJerkState:
        return MinimumJerkReference(self.model).init(x0, task)

    def step(self, state: MinimumJerkState, x: Array, t: Array):
        reference, state = MinimumJerkReference(self.model).reference(state, x, t)
        tau = computed_torque(self.model, x, reference, self.kp, self.kd, self.null_damping)
        return tau, state


class ComputedTorqueTracker(AbstractInnerController):
    """The inner level of a cascade: `computed_torque` along a `MotionReference`
    in joint (dimension nq) or output space (dimension ny).

    Fields as `ComputedTorque`'s: `model` (any mechanical plant), `kp` [1/s^2],
    `kd` [1/s], `null_damping` [1/s].
    """

    model: AbstractMechanicalPlant
    kp: float = 400.0
    kd: float = 40.0
    null_damping: float = 10.0

    def __check_init__(self):
        check_mechanical("model", self.model)

    def init(self, x0: Array, task: Task) -> None:
        return None

    def check_reference(self, reference) -> None:
        check_motion_reference(
            f"ComputedTorqueTracker of {plant_name(self.model)}",
            reference,
            {space: space_dimension(self.model, space) for space in ("joint", "output")},
        )

    def track(
        self, state: None, x: Array, t: Array, reference: MotionReference
    ) -> tuple[Array, None]:
        return computed_torque(self.model, x, reference, self.kp, self.kd, self.null_damping), state
