"""Feedback linearization of kinematic chains, Nori-Frezza sections 5.1 and 6.1.2.

* Input to state (eqs. 28-29): u = M(q) v + C(q, qd) qd + N(q, qd) turns the chain
  M qdd + C qd + N = u (eq. 1) into the double integrator qdd = v.
* Input to output (eqs. 34-35, Table 3): for the task output y = h(q) in R^p,
  u = alpha(x) v + beta(x) gives y'' = v; the state of the linear system is
  z = [h(q); J(q) qd] (Table 3).
* Redundant tasks, p < m (Note 10): the m - p degrees of freedom that the task
  leaves free are controlled by an additional task y_hat in R^(m-p) driven to
  zero (Samson et al. 1991): either a position-level task y_hat = h_hat(q)
  (`secondary`), or the joint velocity in the null space of J, damped by
  `null_damping` on top of the pseudo-inverse solution (kn = 0, the default, is
  the minimum-norm acceleration and leaves the null-space motion undamped).

In reachkit N(q, qd) = g(q) + F qd (gravity and viscous friction), so that
C qd + N is `Chain.bias(q, qd)`. Every function here is pure and jittable; at a
singular configuration (J not of full row rank) the result is not finite.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape, is_concrete
from ...plants import AbstractMechanicalPlant, check_mechanical, plant_name
from ...plants.linear import double_integrator
from ...task import Task
from .._controller import AbstractController
from ..compose.minimum_jerk_reference import MinimumJerkReference, MinimumJerkState

SecondaryTask = Callable[[Array], Array]


def _check_chain(chain: AbstractMechanicalPlant) -> None:
    check_mechanical("chain", chain)
    if chain.ny > chain.nq:
        raise ValueError(
            f"input-output linearization needs p <= m: {plant_name(chain)} has a task of dimension "
            f"p = {chain.ny} but only m = {chain.nq} joints (Nori-Frezza 6.1 assumes p <= m)"
        )


def _split(chain: AbstractMechanicalPlant, x: Array) -> tuple[Array, Array]:
    x = jnp.asarray(x)
    check_shape("x", x, (chain.nx,))
    return x[: chain.nq], x[chain.nq :]


def state_linearizing_torque(chain: AbstractMechanicalPlant, x: Array, v: Array) -> Array:
    """Input to state linearizing feedback, Nori-Frezza eq. (28).

    u = M(q) v + C(q, qd) qd + N(q, qd), so that the chain's acceleration is
    qdd = v: the double integrator of eq. (29).

    Parameters
    ----------
    chain: the chain model.
    x: state [q, qd], (2 m,) [rad, rad/s].
    v: commanded joint acceleration, (m,) [rad/s^2].

    Returns the joint torques u, (m,) [N m].
    """
    check_mechanical("chain", chain)
    q, qd = _split(chain, x)
    v = jnp.asarray(v)
    check_shape("v", v, (chain.nq,))
    return chain.mass_matrix(q) @ v + chain.bias(q, qd)


def linearized_state_system(chain: AbstractMechanicalPlant) -> tuple[Array, Array]:
    """(A, B) of the linearized chain, Nori-Frezza eq. (29).

    z' = A z + B v with z = x = [q, qd], A = [[0, I], [0, 0]], B = [[0], [I]]
    ((2 m, 2 m) and (2 m, m)): `reachkit.plants.double_integrator(m)`'s matrices.
    """
    check_mechanical("chain", chain)
    plant = double_integrator(chain.nq)
    return plant.A, plant.B


def linearized_output_system(chain: AbstractMechanicalPlant) -> tuple[Array, Array]:
    """(A, B) of the input-output linearized chain, Nori-Frezza eq. (35).

    z' = A z + B v with z = [y, y'] (2 p,), the p-dimensional double integrator.
    """
    _check_chain(chain)
    plant = double_integrator(chain.ny)
    return plant.A, plant.B


def output_state(chain: AbstractMechanicalPlant, x: Array) -> Array:
    """z = [h(q); J(q) qd], the state of the linearized output system (Table 3), (2 p,).

    h is the chain's task output (the end-effector coordinates `task_axes`) [m]
    and J its Jacobian, so z = [y; y'] [m, m/s].
    """
    check_mechanical("chain", chain)
    q, qd = _split(chain, x)
    return jnp.concatenate([chain.output(jnp.asarray(x)), chain.output_jacobian(q) @ qd])


def output_drift(chain: AbstractMechanicalPlant, x: Array) -> Array:
    """Jdot(q, qd) qd of the task output, (p,) [m/s^2]: y'' = J qdd + Jdot qd."""
    q, qd = _split(chain, x)
    return chain.output_jdot_qdot(q, qd)


def _secondary_parts(secondary: SecondaryTask, q: Array, qd: Array):
    """y_hat, its Jacobian J_hat and J_hat_dot qd, by forward-mode autodiff."""
    y_hat = secondary(q)
    j_hat = jax.jacfwd(secondary)(q)
    drift = jax.jvp(lambda qq: jax.jacfwd(secondary)(qq) @ qd, (q,), (qd,))[1]
    return y_hat, j_hat, drift


def _check_secondary(chain: AbstractMechanicalPlant, secondary: SecondaryTask) -> None:
    if not callable(secondary):
        raise TypeError(f"secondary must be a function q -> y_hat, got {type(secondary).__name__}")
    free = chain.nq - chain.ny
    if free == 0:
        raise ValueError(
            f"{plant_name(chain)} is not redundant (p = m = {chain.nq}): there is no secondary task"
        )
    shape = jax.eval_shape(secondary, jax.ShapeDtypeStruct((chain.nq,), jnp.float64)).shape
    if shape != (free,):
        raise ValueError(
            f"the secondary task y_hat = secondary(q) must have shape (m - p,) = ({free},) "
            f"for {plant_name(chain)}, got {shape}"
        )


def io_linearization(
    chain: AbstractMechanicalPlant,
    x: Array,
    *,
    null_damping: float | Array = 0.0,
    secondary: SecondaryTask | None = None,
    secondary_gains: tuple[float, float] = (100.0, 20.0),
) -> tuple[Array, Array]:
    """Input to output linearizing feedback u = alpha(x) v + beta(x), Nori-Frezza eq. (34).

    With it the task output y = h(q) obeys y'' = v exactly (eq. 35). It follows
    from y'' = J qdd + Jdot qd and the dynamics M qdd + C qd + N = u (eq. 1).

    Non-redundant tasks (p = m, Table 3):
        alpha = M J^-1,    beta = C qd + N - M J^-1 Jdot qd.
    Table 3 prints beta = [-C + M J dJ/dt] qd: the signs of both terms are
    flipped (so that it is the negative of the right C qd - M J^-1 Jdot qd, with
    N = 0 for that arm), and J stands where J^-1 must. As printed it does not give
    y'' = v (the tests show it numerically).

    Redundant tasks (p < m, Note 10): the seed augments y with an additional
    task y_hat in R^(m-p) (it writes n - p; with m joints the complement has
    m - p dimensions) "that has to be driven to zero" (Samson et al. 1991). Two
    forms of that are implemented; both keep y'' = v exact:

    * `secondary` given: a position-level task y_hat = secondary(q), (m - p,),
      with Jacobian J_hat. The augmented output [y; y_hat] is square; with
      J_a = [J; J_hat] and
          qdd = J_a^-1 ([v; v_hat] - Jdot_a qd),  v_hat = -kp y_hat - kd y_hat',
      y_hat obeys y_hat'' + kd y_hat' + kp y_hat = 0 (`secondary_gains` =
      (kp, kd) [1/s^2, 1/s]). Then alpha = M J_a^-1[:, :p] and
      beta = C qd + N + M J_a^-1 ([0; v_hat] - Jdot_a qd). J_a must be invertible
      (the secondary task must not be singular together with the main task).
    * otherwise: the velocity-level task y_hat' = (I - J^+ J) qd, the joint
      velocity in the null space of J, damped by `null_damping` = kn [1/s]:
          qdd = J^+ (v - Jdot qd) - kn (I - J^+ J) qd,   J^+ = J^T (J J^T)^-1,
      alpha = M J^+, beta = C qd + N - M J^+ Jdot qd - kn M (I - J^+ J) qd.
      kn = 0 is the minimum-norm acceleration solution (the null-space motion is
      then left undamped).

    Parameters
    ----------
    chain: the chain model; its task output y has p = chain.ny <= m = chain.nq.
    x: state [q, qd], (2 m,).
    null_damping: kn >= 0 [1/s], redundant chains without `secondary` only
        (ignored when p = m: there is no null space).
    secondary: q -> y_hat (m - p,), redundant chains only.
    secondary_gains: (kp, kd) of the secondary task's error dynamics.

    Returns (alpha (m, p) [N m s^2 / m], beta (m,) [N m]).

    Raises ValueError when x has the wrong shape, p > m, or `secondary` is given
    for a non-redundant chain or returns the wrong shape.
    """
    _check_chain(chain)
    q, qd = _split(chain, x)
    p, m = chain.ny, chain.nq
    if secondary is not None:
        _check_secondary(chain, secondary)
        if is_concrete(null_damping) and np.any(np.asarray(null_damping) != 0):
            raise ValueError("give either a secondary task or null_damping, not both")
    if is_concrete(null_damping) and np.any(np.asarray(null_damping) < 0):
        raise ValueError(f"null_damping must be non-negative, got {null_damping}")
    mass = chain.mass_matrix(q)
    bias = chain.bias(q, qd)
    jac = chain.output_jacobian(q)
    drift = output_drift(chain, x)
    if secondary is not None:
        kp, kd = secondary_gains
        y_hat, j_hat, hat_drift = _secondary_parts(secondary, q, qd)
        v_hat = -kp * y_hat - kd * (j_hat @ qd)
        j_aug = jnp.concatenate([jac, j_hat])
        inv_aug = jnp.linalg.inv(j_aug)
        alpha = mass @ inv_aug[:, :p]
        correction = jnp.concatenate([jnp.zeros(p), v_hat]) - jnp.concatenate([drift, hat_drift])
        return alpha, bias + mass @ (inv_aug @ correction)
    if p == m:
        inv = jnp.linalg.inv(jac)
        alpha = mass @ inv
        return alpha, bias - alpha @ drift
    pinv = jac.T @ jnp.linalg.inv(jac @ jac.T)
    null = jnp.eye(m) - pinv @ jac
    alpha = mass @ pinv
    return alpha, bias - alpha @ drift - null_damping * (mass @ (null @ qd))


def io_linearizing_torque(
    chain: AbstractMechanicalPlant,
    x: Array,
    v: Array,
    *,
    null_damping: float | Array = 0.0,
    secondary: SecondaryTask | None = None,
    secondary_gains: tuple[float, float] = (100.0, 20.0),
) -> Array:
    """u = alpha(x) v + beta(x) (eq. 34) for the commanded output acceleration v (p,).

    See `io_linearization` for the options; returns the torques u (m,) [N m].
    """
    v = jnp.asarray(v)
    _check_chain(chain)
    check_shape("v", v, (chain.ny,))
    alpha, beta = io_linearization(
        chain, x, null_damping=null_damping, secondary=secondary, secondary_gains=secondary_gains
    )
    return alpha @ v + beta


class IOLinearizingController(AbstractController):
    """Input-output linearization (eq. 34) tracking a minimum-jerk output reference.

    The reference r(t) is the minimum-jerk (quintic) path of the output from its
    initial value to the task's target in the task's movement time (Flash &
    Hogan; `reachkit.control.optimal.minimum_jerk`; re-planned when the target jumps).
    On the linearized system y'' = v the command is
        v = r'' + Kd (r' - y') + Kp (r - y),
    and u = alpha(x) v + beta(x) from the controller's `model`. With the model
    equal to the plant the error obeys e'' + Kd e' + Kp e = 0.

    Fields: `model` (the chain), `kp` [1/s^2], `kd` [1/s] (defaults: 20 rad/s,
    critically damped), and for redundant chains (Note 10) `null_damping` [1/s]
    or a `secondary` task q -> y_hat driven to zero with `secondary_gains`.
    """

    model: AbstractMechanicalPlant
    kp: float = 400.0
    kd: float = 40.0
    null_damping: float = 0.0
    secondary: SecondaryTask | None = eqx.field(static=True, default=None)
    secondary_gains: tuple[float, float] = (100.0, 20.0)

    def __check_init__(self):
        _check_chain(self.model)
        if self.secondary is not None:
            _check_secondary(self.model, self.secondary)

    def init(self, x0: Array, task: Task) -> MinimumJerkState:
        if task.space != "output" or task.dim != self.model.ny:
            raise ValueError(
                f"IOLinearizingController needs an output-space task of dimension "
                f"{self.model.ny} for {plant_name(self.model)}, got a {task.space} task of "
                f"dimension {task.dim}"
            )
        return MinimumJerkReference(self.model).init(x0, task)

    def step(self, state: MinimumJerkState, x: Array, t: Array) -> tuple[Array, MinimumJerkState]:
        reference, state = MinimumJerkReference(self.model).reference(state, x, t)
        z = output_state(self.model, x)
        y, yd = z[: self.model.ny], z[self.model.ny :]
        r, rd, rdd = reference.position, reference.velocity, reference.acceleration
        v = rdd + self.kd * (rd - yd) + self.kp * (r - y)
        u = io_linearizing_torque(
            self.model,
            x,
            v,
            null_damping=self.null_damping,
            secondary=self.secondary,
            secondary_gains=self.secondary_gains,
        )
        return u, state
