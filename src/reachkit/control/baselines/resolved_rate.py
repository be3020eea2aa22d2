"""Resolved-rate control with the Moore-Penrose pseudo-inverse (Whitney 1969), the
baseline Hersch-Billard compare against (sections 3.7 and 5.3).

The Cartesian VITE alone proposes the hand velocity x_dot_d (eqs. 21-22) and the
joints follow the minimum-norm joint velocity that realizes it,

    theta_dot = J^T (J J^T)^-1 x_dot_d,

the limit W_theta -> 0, W_x = I of the coherence projection (section 3.3). Unlike
eq. (14), J J^T is singular where J loses rank (the arm stretched): the law is
then undefined, its solve returns non-finite or unbounded velocities, and the
task fails (section 5.3). Nothing is regularized here on purpose; `singular`
in the state reports steps where J J^T was numerically singular.

Same interface as `reachkit.control.multiref.MultiReferential`
(`reachkit.control.multiref.kinematic.KinematicController`: init/step/rollout/
reach/output/default_target), so `MultirefPlanner` runs either.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..._linalg import rank_rtol
from ..._validate import check_finite, check_shape
from ...plants.chain import Chain
from ..multiref.kinematic import KinematicController
from ..multiref.vite import Vite


class ResolvedRateState(eqx.Module):
    """theta (n,) [rad], theta_dot (n,) [rad/step], x_dot (m,) [m/step], x_target (m,)
    [m], singular (): bool, J J^T numerically singular at this step, steps () int32."""

    theta: Array
    theta_dot: Array
    x_dot: Array
    x_target: Array
    singular: Array
    steps: Array


class ResolvedRate(KinematicController):
    """The Cartesian VITE resolved by the Moore-Penrose inverse J^T (J J^T)^-1.

    Fields: `chain` (kinematics K = fk[task_axes]), `vite` (seed defaults), `rest`
    (n,) [rad] for the "rest" default input (mid-range by default). Joint stops
    clip theta to the box, as in `MultiReferential`.
    """

    chain: Chain
    vite: Vite = Vite()
    rest: Array | None = None

    def __post_init__(self):
        if not isinstance(self.chain, Chain):
            raise TypeError(f"chain must be a reachkit Chain, got {type(self.chain).__name__}")
        if self.rest is None:
            object.__setattr__(self, "rest", (self.chain.lower + self.chain.upper) / 2)

    def __check_init__(self):
        check_shape("rest", self.rest, (self.chain.nq,))
        check_finite("rest", self.rest)

    def init(self, theta0, x_target, theta_dot0=None) -> ResolvedRateState:
        """The state at theta0 (n,) [rad] toward x_target (m,) [m], at rest or moving at
        theta_dot0 (n,) [rad/step]. Raises ValueError for wrong shapes or non-finite
        values."""
        theta0, x_target, theta_dot0, x_dot0 = self._start(theta0, x_target, theta_dot0)
        return ResolvedRateState(
            theta0,
            theta_dot0,
            x_dot0,
            x_target,
            jnp.zeros((), bool),
            jnp.zeros((), jnp.int32),
        )

    def step(self, state: ResolvedRateState, x_target, xd_target=None) -> ResolvedRateState:
        """One step: eqs. (21)-(22), theta_dot = J^T (J J^T)^-1 x_dot_d, eq. (25)."""
        x_target = jnp.asarray(x_target, jnp.float64)
        xd_target = jnp.zeros_like(x_target) if xd_target is None else xd_target
        tau, theta = self.vite.tau, state.theta
        jacobian = self.chain.output_jacobian(theta)
        x_dot_d = self.vite.desired_velocity(self.output(theta), state.x_dot, x_target)
        gram = jacobian @ jacobian.T
        theta_dot = jacobian.T @ jnp.linalg.solve(gram, x_dot_d)
        sigma = jnp.linalg.svd(jacobian, compute_uv=False)
        singular = sigma[-1] <= rank_rtol(jacobian.shape) * sigma[0]
        theta_next = jnp.clip(theta + tau * theta_dot, self.lower, self.upper)
        theta_dot = (theta_next - theta) / tau
        return ResolvedRateState(
            theta_next,
            theta_dot,
            jacobian @ theta_dot,
            x_target + tau * xd_target,
            singular,
            state.steps + 1,
        )
