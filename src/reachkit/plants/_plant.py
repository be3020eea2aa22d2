"""The plant interface: x' = a(x) + B(x) u, with a task output y = h(x)."""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jax import Array


class AbstractPlant(eqx.Module):
    """What is controlled: x' = drift(x) + control_matrix(x) u (+ an external force term).

    A plant is an immutable pytree; its functions are pure, so they jit, vmap and
    differentiate. States are `(nx,)`, controls `(nu,)`, outputs `(ny,)`.

    `n_position` is the number of leading states that are positions whose time
    derivative is given by later states (a mechanical plant has q then qd); the
    semi-implicit Euler integrator updates the other states first and then the
    positions with the new values. Plants without such structure leave it at 0.
    """

    @property
    @abc.abstractmethod
    def nx(self) -> int: ...

    @property
    @abc.abstractmethod
    def nu(self) -> int: ...

    @property
    @abc.abstractmethod
    def ny(self) -> int: ...

    @property
    def n_position(self) -> int:
        return 0

    @abc.abstractmethod
    def drift(self, x: Array) -> Array:
        """a(x), shape (nx,)."""

    @abc.abstractmethod
    def control_matrix(self, x: Array) -> Array:
        """B(x), shape (nx, nu)."""

    @abc.abstractmethod
    def output(self, x: Array) -> Array:
        """Task output y = h(x), shape (ny,)."""

    def position_rate(self, x: Array, u: Array) -> Array:
        """The time derivative of the position states, shape (n_position,)."""
        return self.dynamics(x, u)[: self.n_position]

    def output_reach(self) -> float:
        """An upper bound of |y| over all states (infinite when there is none)."""
        return float("inf")

    def dynamics(self, x: Array, u: Array) -> Array:
        """x' = a(x) + B(x) u, shape (nx,)."""
        return self.drift(x) + self.control_matrix(x) @ u

    def external_force_effect(self, x: Array, force: Array) -> Array:
        """Contribution to x' of a force applied at the end effector, shape (nx,).

        Plants without an end effector refuse a force pulse.
        """
        raise TypeError(f"{type(self).__name__} has no end effector to apply a force to")


def split_state(x: Array, nq: int) -> tuple[Array, Array]:
    """Split a mechanical state x = [q, qd] into q and qd."""
    return x[..., :nq], x[..., nq:]


def join_state(q: Array, qd: Array) -> Array:
    """Stack q and qd into x = [q, qd]."""
    return jnp.concatenate([q, qd], axis=-1)
