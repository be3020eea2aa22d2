"""Joint-space PD control with optional gravity compensation."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ...plants import AbstractMechanicalPlant
from ...task import Task
from .._controller import AbstractController


class JointPD(AbstractController):
    """tau = Kp (q*(t) - q) - Kd qd (+ g(q) when `gravity_compensation`).

    The target q*(t) is the task's joint-space target schedule. Gains in
    N m / rad and N m s / rad, scalars or one per joint.
    """

    model: AbstractMechanicalPlant
    kp: Array
    kd: Array
    gravity_compensation: bool = eqx.field(static=True, default=True)

    def __init__(
        self, model: AbstractMechanicalPlant, kp=100.0, kd=20.0, gravity_compensation: bool = True
    ):
        self.model = model
        self.kp = jnp.broadcast_to(jnp.asarray(kp, jnp.float64), (model.nq,))
        self.kd = jnp.broadcast_to(jnp.asarray(kd, jnp.float64), (model.nq,))
        self.gravity_compensation = gravity_compensation

    def init(self, x0: Array, task: Task) -> Task:
        if task.space != "joint" or task.dim != self.model.nq:
            raise ValueError(
                f"JointPD needs a joint-space task with {self.model.nq} coordinates, "
                f"got a {task.space} task of dimension {task.dim}"
            )
        return task

    def step(self, state: Task, x: Array, t: Array) -> tuple[Array, Task]:
        q, qd = x[: self.model.nq], x[self.model.nq :]
        tau = self.kp * (state.target_at(t) - q) - self.kd * qd
        if self.gravity_compensation:
            tau = tau + self.model.gravity(q)
        return tau, state
