"""The mechanical-plant interface: what controllers of rigid bodies need.

A mechanical plant has the state x = [q, qd] and the control u = tau (the
generalized forces), with the dynamics

    M(q) qdd + bias(q, qd) = tau,    bias = C(q, qd) qd + g(q) (+ friction),

and an end effector with the task output y (the hand position, or some of its
coordinates). A `Chain` satisfies it, and so does any skeleton (the telescopic
arm's, a muscle arm's): controllers depend on this interface, never on `Chain`.
"""

from __future__ import annotations

import abc

import jax
import jax.numpy as jnp
from jax import Array

from .._validate import check_shape
from ._plant import AbstractPlant, join_state, split_state


class AbstractMechanicalPlant(AbstractPlant):
    """A rigid-body plant: x = [q, qd] (2 nq,), u = tau (nq,), y = output(x) (ny,).

    Subclasses give the dimensions `nq`, `ny` and the rigid-body functions
    `mass_matrix`, `bias`, `gravity`, `fk`, `jacobian`, `output` and
    `output_jacobian`; the rest follows from them here (and may be overridden
    by faster forms): x' = [qd, M^-1 (tau - bias)], the inverse and forward
    dynamics, Jdot qd by forward-mode autodiff, the effect of a hand force, and
    the operational-space quantities J M^-1 J^T and its inverse. `regressor`
    and `inertial_parameters` exist where the dynamics are linear in known
    parameters (a `Chain`); elsewhere they raise NotImplementedError.
    """

    @property
    @abc.abstractmethod
    def nq(self) -> int:
        """The number of joints (generalized coordinates)."""

    @property
    def nx(self) -> int:
        return 2 * self.nq

    @property
    def nu(self) -> int:
        return self.nq

    @property
    def n_position(self) -> int:
        return self.nq

    # ----------------------------------------------------------- rigid body
    @abc.abstractmethod
    def mass_matrix(self, q: Array) -> Array:
        """M(q), symmetric positive (semi)definite, (nq, nq) [kg m^2 or kg]."""

    @abc.abstractmethod
    def bias(self, q: Array, qd: Array) -> Array:
        """C(q, qd) qd + g(q) (+ friction): the force for zero acceleration, (nq,)."""

    @abc.abstractmethod
    def gravity(self, q: Array) -> Array:
        """The generalized gravity force g(q), (nq,)."""

    @abc.abstractmethod
    def fk(self, q: Array) -> Array:
        """End-effector position in the base frame, (3,) [m]."""

    @abc.abstractmethod
    def jacobian(self, q: Array) -> Array:
        """Positional end-effector Jacobian d fk / dq, (3, nq)."""

    @abc.abstractmethod
    def output_jacobian(self, q: Array) -> Array:
        """Jacobian of the task output y, (ny, nq)."""

    def jdot_qdot(self, q: Array, qd: Array) -> Array:
        """Jdot(q, qd) qd of the end effector, (3,) [m/s^2]: its acceleration is
        J qdd + Jdot qd (the directional derivative of J(q) qd along qd)."""
        return jax.jvp(lambda qq: self.jacobian(qq) @ qd, (q,), (qd,))[1]

    def output_jdot_qdot(self, q: Array, qd: Array) -> Array:
        """Jdot(q, qd) qd of the task output, (ny,): y'' = J_y qdd + Jdot_y qd."""
        return jax.jvp(lambda qq: self.output_jacobian(qq) @ qd, (q,), (qd,))[1]

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array) -> Array:
        """tau = M(q) qdd + bias(q, qd), (nq,)."""
        return self.mass_matrix(q) @ qdd + self.bias(q, qd)

    def forward_dynamics(self, q: Array, qd: Array, tau: Array) -> Array:
        """qdd = M(q)^-1 (tau - bias(q, qd)), (nq,)."""
        return jnp.linalg.solve(self.mass_matrix(q), tau - self.bias(q, qd))

    def regressor(self, q: Array, qd: Array, qdd: Array) -> Array:
        """Y(q, qd, qdd) with inverse_dynamics = Y @ inertial_parameters(), where the
        dynamics are linear in known parameters (Nori-Frezza eq. (31))."""
        raise NotImplementedError(f"{type(self).__name__} has no dynamics regressor")

    def inertial_parameters(self) -> Array:
        """The parameters p in which `inverse_dynamics` is linear (see `regressor`)."""
        raise NotImplementedError(f"{type(self).__name__} has no inertial parameters")

    def hand_state(self, x: Array) -> Array:
        """y = [p; p'] = [k(q); J(q) qd] (2 ny,): the hand's position and velocity, the task
        parameters of Todorov-Li-Pan eq. (46) (a bound method is a pytree, so it serves
        as a hierarchical low level's task map)."""
        q, qd = split_state(x, self.nq)
        return jnp.concatenate([self.output(x), self.output_jacobian(q) @ qd])

    # ----------------------------------------------------------- operational space
    def hand_mobility(self, q: Array) -> Array:
        """Lambda^-1(q) = J M^-1 J^T (ny, ny): the hand acceleration per unit hand force
        (the inverse of the operational-space inertia; Khatib 1987)."""
        jac = self.output_jacobian(q)
        return jac @ jnp.linalg.solve(self.mass_matrix(q), jac.T)

    def operational_space_inertia(self, q: Array) -> Array:
        """Lambda(q) = (J M^-1 J^T)^-1 (ny, ny) [kg]: the hand force per unit hand
        acceleration from rest without gravity (Khatib 1987); singular where J is."""
        return jnp.linalg.inv(self.hand_mobility(q))

    # ----------------------------------------------------------- plant
    def drift(self, x: Array) -> Array:
        q, qd = split_state(x, self.nq)
        return join_state(qd, self.forward_dynamics(q, qd, jnp.zeros(self.nq)))

    def control_matrix(self, x: Array) -> Array:
        q, _ = split_state(x, self.nq)
        m_inv = jnp.linalg.inv(self.mass_matrix(q))
        return jnp.concatenate([jnp.zeros((self.nq, self.nq)), m_inv], 0)

    def dynamics(self, x: Array, u: Array) -> Array:
        q, qd = split_state(x, self.nq)
        return join_state(qd, self.forward_dynamics(q, qd, u))

    def position_rate(self, x: Array, u: Array) -> Array:
        return x[self.nq :]

    def external_force_effect(self, x: Array, force: Array) -> Array:
        """[0; M^-1 J_y^T f] for a force f (ny,) [N] applied at the end effector."""
        check_shape("force", force, (self.ny,))
        q, _ = split_state(x, self.nq)
        qdd = jnp.linalg.solve(self.mass_matrix(q), self.output_jacobian(q).T @ force)
        return join_state(jnp.zeros(self.nq), qdd)


def check_mechanical(name: str, plant) -> None:
    """Raise TypeError unless `plant` is an `AbstractMechanicalPlant`."""
    if not isinstance(plant, AbstractMechanicalPlant):
        raise TypeError(
            f"{name} must be a mechanical plant (AbstractMechanicalPlant: mass matrix, bias, "
            f"Jacobian, ...), got {type(plant).__name__}"
        )
