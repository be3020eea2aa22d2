"""Kinematic controllers in steps: what `MultirefPlanner` drives.

A kinematic controller integrates its own joint trajectory theta toward a Cartesian
target, one step at a time (Hersch-Billard section 6.1); a robot tracks theta with its
position loop. `MultiReferential` (eqs. 19-27) and the resolved-rate baseline
(`reachkit.control.baselines.ResolvedRate`) share this interface: a subclass provides
`chain` (the kinematics K = fk[task_axes]), `rest` (n,) [rad], `init` and `step`; the
rollouts, the output and the default inputs of section 3.9 are written once here.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array, lax

from ..._validate import check_finite, check_shape

#: Default-input policies when the target is lost (section 3.9).
DEFAULT_INPUTS = ("last", "current", "rest")


class KinematicController(eqx.Module):
    """The step interface of a kinematic reaching controller (module docstring).

    Subclasses provide `chain` (a `reachkit.plants.chain.Chain`, field or property),
    `rest` (n,) [rad], `init(theta0,
    x_target, theta_dot0=None)` -> state and `step(state, x_target, xd_target=None)`
    -> state; a state has `theta` and `x_target`.
    """

    @abc.abstractmethod
    def init(self, theta0, x_target, theta_dot0=None):
        """The state at theta0 (n,) [rad] (at rest, or moving at theta_dot0) toward
        x_target (m,) [m]."""

    @abc.abstractmethod
    def step(self, state, x_target, xd_target=None):
        """One step toward x_target (m,) [m] moving at xd_target (m,) [m/step]."""

    @property
    def lower(self) -> Array:
        return self.chain.lower

    @property
    def upper(self) -> Array:
        return self.chain.upper

    def output(self, theta: Array) -> Array:
        """x = K(theta) (m,) [m] (Hersch-Billard eq. 26)."""
        return self.chain.fk(theta)[jnp.asarray(self.chain.task_axes)]

    def rollout(self, state, x_targets, xd_targets=None):
        """Steps toward a target sequence x_targets (steps, m) [m] (velocities
        (steps, m) [m/step], default 0), by `lax.scan`. Returns the states after each
        step, stacked (steps, ...)."""
        x_targets = jnp.asarray(x_targets, jnp.float64)
        if x_targets.ndim != 2 or x_targets.shape[1] != self.chain.ny:
            raise ValueError(
                f"x_targets must be (steps, {self.chain.ny}), got shape {x_targets.shape}"
            )
        xd_targets = jnp.zeros_like(x_targets) if xd_targets is None else xd_targets
        check_shape("xd_targets", xd_targets, x_targets.shape)

        def one(state, target):
            state = self.step(state, *target)
            return state, state

        return lax.scan(one, state, (x_targets, jnp.asarray(xd_targets, jnp.float64)))[1]

    def reach(self, theta0, x_target, steps: int):
        """A reach to a fixed x_target from rest at theta0: the states after steps
        1..steps (steps, ...)."""
        if not (isinstance(steps, int | np.integer) and steps >= 1):
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        state = self.init(theta0, x_target)
        return self.rollout(state, jnp.broadcast_to(state.x_target, (steps, self.chain.ny)))

    def default_target(self, state, policy: str) -> Array:
        """The input when the target is lost (section 3.9): "last" the last target,
        "current" the current hand position K(theta), "rest" K(rest)."""
        if policy not in DEFAULT_INPUTS:
            raise ValueError(f"policy must be one of {DEFAULT_INPUTS}, got {policy!r}")
        if policy == "last":
            return state.x_target
        return self.output(state.theta if policy == "current" else self.rest)

    def _start(self, theta0, x_target, theta_dot0) -> tuple[Array, Array, Array, Array]:
        """theta0 (n,), x_target (m,), theta_dot0 (n,) (zeros for None) validated, and
        the hand velocity J theta_dot0 (m,): the start of a state. Raises ValueError for
        wrong shapes or non-finite values."""
        theta0 = self._vector("theta0", theta0, self.chain.nq)
        x_target = self._vector("x_target", x_target, self.chain.ny)
        theta_dot0 = (
            jnp.zeros_like(theta0)
            if theta_dot0 is None
            else self._vector("theta_dot0", theta_dot0, self.chain.nq)
        )
        return theta0, x_target, theta_dot0, self.chain.output_jacobian(theta0) @ theta_dot0

    def _vector(self, name: str, value, n: int) -> Array:
        value = jnp.asarray(value, jnp.float64)
        check_shape(name, value, (n,))
        check_finite(name, value)
        return value
