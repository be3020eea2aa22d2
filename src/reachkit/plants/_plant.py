"""The plant interface: x' = a(x) + B(x) u, with a task output y = h(x)."""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from equinox import AbstractVar
from jax import Array

from .._validate import is_concrete


class AbstractPlant(eqx.Module):
    """What is controlled: x' = drift(x) + control_matrix(x) u (+ an external force term).

    A plant is an immutable pytree; its functions are pure, so they jit, vmap and
    differentiate. States are `(nx,)`, controls `(nu,)`, outputs `(ny,)`.

    `n_position` is the number of leading states that are positions whose time
    derivative is given by later states (a mechanical plant has q then qd); the
    semi-implicit Euler integrator updates the other states first and then the
    positions with the new values. Plants without such structure leave it at 0.

    Control bounds: every plant declares `u_min` and `u_max` (nu,), as fields (built
    with `control_bounds`, unbounded -inf and +inf by default; e.g. muscle
    activations in [0, 1]) or as properties. The simulator applies `clip_control`
    to every control; controllers and optimizers read them.
    """

    u_min: AbstractVar[Array]
    u_max: AbstractVar[Array]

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

    def clip_control(self, u: Array) -> Array:
        """u clipped to [u_min, u_max], (nu,): the control the plant can apply."""
        return jnp.clip(u, self.u_min, self.u_max)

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


def control_bounds(nu: int, u_min, u_max) -> tuple[Array, Array]:
    """Control bounds (nu,) each from scalars, arrays or None (unbounded).

    Raises ValueError for a wrong shape, NaN or a lower bound above the upper one.
    """
    bounds = []
    for name, value, default in (("u_min", u_min, -jnp.inf), ("u_max", u_max, jnp.inf)):
        value = jnp.asarray(default if value is None else value, jnp.float64)
        if value.shape not in ((), (nu,)):
            raise ValueError(f"{name} must be a scalar or have shape ({nu},), got {value.shape}")
        bounds.append(jnp.broadcast_to(value, (nu,)))
    lower, upper = bounds
    if is_concrete(lower, upper):
        lo, up = np.asarray(lower), np.asarray(upper)
        if np.any(np.isnan(lo)) or np.any(np.isnan(up)) or np.any(lo > up):
            raise ValueError(
                f"control bounds must satisfy u_min <= u_max (no NaN), got u_min {lo.tolist()} "
                f"and u_max {up.tolist()}"
            )
    return lower, upper


def plant_name(plant: AbstractPlant) -> str:
    """A plant's label for messages: its `name` field, else its class name."""
    return str(getattr(plant, "name", type(plant).__name__))
