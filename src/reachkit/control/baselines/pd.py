"""Joint-space PD control with optional gravity compensation: along a joint
reference from an outer controller (`JointPDTracker`, the law) or toward the
task's target at rest (`JointPD`, the same law); gains for a chosen closed-loop
frequency and damping per joint (`inertia_scaled_gains`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ..._validate import check_finite, check_positive, check_shape, is_concrete
from ...plants import AbstractMechanicalPlant
from ...task import Task
from .._controller import AbstractController
from ..compose.cascade import AbstractInnerController
from ..compose.reference import MotionReference, check_motion_reference


def inertia_scaled_gains(
    model: AbstractMechanicalPlant, q0: ArrayLike, omega: float, zeta: float
) -> tuple[Array, Array]:
    """PD gains per joint for a natural frequency omega and damping ratio zeta on the
    diagonal of the mass matrix at q0: kp_i = M_ii(q0) omega^2, kd_i = 2 zeta omega M_ii(q0).

    With the other joints held and M frozen at q0 (gravity compensated), joint i obeys
    M_ii qdd + kd_i qd + kp_i q = 0, whose characteristic roots
    -zeta omega +- omega sqrt(zeta^2 - 1) have modulus omega (zeta <= 1) and damping
    ratio zeta. The coupled loop's modes (off-diagonal M) differ from these.

    Args:
        model: a mechanical plant with `mass_matrix` (nq, nq) [kg m^2] (rotary joints).
        q0: (nq,) configuration [rad] at which M is evaluated.
        omega: natural frequency > 0 [rad/s].
        zeta: damping ratio >= 0 [dimensionless].

    Returns:
        (kp [N m / rad], kd [N m s / rad]), each (nq,).

    Raises TypeError for a model that is not an `AbstractMechanicalPlant`, ValueError
    for q0 of the wrong shape or not finite, omega not a finite scalar > 0, or zeta not
    a finite scalar >= 0.
    """
    if not isinstance(model, AbstractMechanicalPlant):
        raise TypeError(f"model must be an AbstractMechanicalPlant, got {type(model).__name__}")
    check_shape("q0", q0, (model.nq,))
    check_finite("q0", q0)
    for name, value in (("omega", omega), ("zeta", zeta)):
        if np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
        check_finite(name, value)
    check_positive("omega", omega)
    if is_concrete(zeta) and not zeta >= 0:
        raise ValueError(f"zeta must be >= 0, got {zeta!r}")
    inertia = jnp.diag(model.mass_matrix(jnp.asarray(q0, dtype=float)))
    return inertia * omega**2, 2 * zeta * omega * inertia


class JointPDTracker(AbstractInnerController):
    """tau = Kp (q_d - q) + Kd (qd_d - qd) (+ g(q) when `gravity_compensation`).

    The inner level of a cascade: it tracks a joint `MotionReference` (q_d [rad],
    qd_d [rad/s]); the reference's acceleration is not used (a position
    controller, as the robot's own in Hersch-Billard section 4). g(q) comes from
    the controller's `model`. Gains in N m / rad and N m s / rad, scalars or one
    per joint (stored as (nq,)).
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

    def init(self, x0: Array, task: Task) -> None:
        return None

    def check_reference(self, reference) -> None:
        check_motion_reference("JointPDTracker", reference, {"joint": self.model.nq})

    def track(
        self, state: None, x: Array, t: Array, reference: MotionReference
    ) -> tuple[Array, None]:
        q, qd = x[: self.model.nq], x[self.model.nq :]
        tau = self.kp * (reference.position - q) + self.kd * (reference.velocity - qd)
        if self.gravity_compensation:
            tau = tau + self.model.gravity(q)
        return tau, state


class JointPD(AbstractController):
    """tau = Kp (q*(t) - q) - Kd qd (+ g(q) when `gravity_compensation`).

    The target q*(t) is the task's joint-space target schedule: `JointPDTracker`'s
    law along the reference (q*(t), 0). Gains in N m / rad and N m s / rad,
    scalars or one per joint.
    """

    tracker: JointPDTracker

    def __init__(
        self, model: AbstractMechanicalPlant, kp=100.0, kd=20.0, gravity_compensation: bool = True
    ):
        self.tracker = JointPDTracker(model, kp, kd, gravity_compensation)

    @property
    def model(self) -> AbstractMechanicalPlant:
        return self.tracker.model

    @property
    def kp(self) -> Array:
        return self.tracker.kp

    @property
    def kd(self) -> Array:
        return self.tracker.kd

    def init(self, x0: Array, task: Task) -> Task:
        if task.space != "joint" or task.dim != self.model.nq:
            raise ValueError(
                f"JointPD needs a joint-space task with {self.model.nq} coordinates, "
                f"got a {task.space} task of dimension {task.dim}"
            )
        return task

    def step(self, state: Task, x: Array, t: Array) -> tuple[Array, Task]:
        # qd_d = 0: Kd (0 - qd) is -Kd qd to the bit (IEEE negation is exact).
        target = state.target_at(t)
        zero = jnp.zeros_like(target)
        tau, _ = self.tracker.track(None, x, t, MotionReference(target, zero, zero))
        return tau, state
