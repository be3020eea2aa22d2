"""The multi-referential controller of Hersch-Billard section 3.5 (eqs. 19-27).

Two VITE systems, one on the joint angles theta (target theta_T) and one on the
end-effector position x = K(theta) (target x_T), each propose a velocity
(eqs. 19-22); the coherence projection of eq. (14) makes them agree (eqs. 23-24);
theta integrates (eq. 25) and x follows (eq. 26); theta_T moves on the target
manifold toward theta (eq. 27). The weights are eq. (28)'s (W_x^-1 = I in the
controller's length unit) and gamma may decay (section 3.8).

The controller integrates its own joint trajectory theta (a kinematic controller,
section 6.1): a robot tracks theta with its position loop (`planner.py`), and
`MultirefState.theta` may be reset to a measured configuration (feedback).

Units. Angles in radians; lengths in metres; one step is tau of `vite` (1 in the
seed, which counts time in steps; `planner.py` maps steps to seconds). The weight
ratio w_x / w_theta has units of length^-2 (rad^2 / length^2): gamma means a
different controller in metres and in centimetres. `length_unit` [m] is the
length in which W_x^-1 = I and gamma are expressed: internally
w_x_inv = length_unit^2 [m^2] with x in metres, which is eq. (14) written in
coordinates x / length_unit (the projection is equivariant under that scaling).

Joint stops. theta is clipped to the joint box after eq. (25) (the robot's
mechanical limits), and the clipped joints' velocity is the displacement they
really made; with eq. (28)'s modulation the clip never acts (the weight ratio
vanishes at the limits and the joint VITE does not overshoot into them), without
it the limits are hit (Table 1).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array, lax

from ..._validate import check_finite, check_positive, check_shape, is_concrete
from ...plants.chain import Chain
from .coherence import coherence
from .target_manifold import TargetManifold, closest_sample, update_target_configuration
from .vite import Vite
from .weights import inverse_joint_weights

#: Drift |K(theta_T) - x_T| [m] above which theta_T is re-sampled from the manifold.
DRIFT_TOL = 1e-6

#: Default-input policies when the target is lost (section 3.9).
DEFAULT_INPUTS = ("last", "current", "rest")


def _scalar(value) -> Array:
    return jnp.asarray(value, jnp.float64)


class MultirefState(eqx.Module):
    """The controller's state after step t (shapes for n joints, m outputs).

    theta (n,) [rad], theta_dot (n,) [rad/step]: the integrated joint trajectory;
    x_dot (m,) [m/step]: the end-effector velocity J theta_dot (eq. 24);
    theta_target (n,) [rad]: theta_T on the manifold of x_target (m,) [m];
    gamma (): the current maximal weight ratio (decays by `gamma_decay` per step);
    found (): bool, theta_T lies on the manifold (a valid sample exists);
    reinitialized (): bool, theta_T was re-sampled in this step;
    clipped (): bool, a joint stop acted in this step;
    steps (): int32, steps taken.
    """

    theta: Array
    theta_dot: Array
    x_dot: Array
    theta_target: Array
    x_target: Array
    gamma: Array
    found: Array
    reinitialized: Array
    clipped: Array
    steps: Array


class MultiReferential(eqx.Module):
    """Hersch-Billard's controller: two coherent VITEs on theta and x (eqs. 19-27).

    Fields:
        manifold: the target manifold sampler (`analytic_manifold` for the 4-DOF
            arm, `numerical_manifold` for any chain); its chain is the kinematics K.
        vite: the VITE of both sub-systems (alpha, beta, tau; seed defaults).
        gamma: eq. (28)'s maximal weight ratio, >= 0, in rad^2 / length_unit^2
            (0: pure joint control).
        length_unit: [m] the length in which W_x^-1 = I (and gamma) are expressed.
        base: (n,) per-joint scales of W_theta^-1 (ones: the seed; 1 /
            `lever_lengths` in length units: the authors' code).
        gamma_decay: gamma is multiplied by it each step (section 3.8); 1: constant.
        joint_limit_avoidance: eq. (28)'s modulation on (True) or W_theta^-1 =
            gamma base everywhere (False, "without avoidance" of Table 1).
        drift_tol: [m] re-sample theta_T when |K(theta_T) - x_T| exceeds it.
        rest: (n,) [rad] the rest posture of the "rest" default input.

    `init` and `step` are pure and jittable, vmap over states and targets, and
    never recompile for new values of the array fields.
    """

    manifold: TargetManifold
    vite: Vite = Vite()
    gamma: Array = eqx.field(default=0.05, converter=_scalar)
    length_unit: Array = eqx.field(default=1.0, converter=_scalar)
    base: Array | None = None
    gamma_decay: Array = eqx.field(default=1.0, converter=_scalar)
    joint_limit_avoidance: bool = eqx.field(default=True, static=True)
    drift_tol: float = eqx.field(default=DRIFT_TOL, static=True)
    rest: Array | None = None

    def __post_init__(self):
        n = self.manifold.chain.nq
        base = np.ones(n) if self.base is None else self.base
        rest = (self.lower + self.upper) / 2 if self.rest is None else self.rest
        object.__setattr__(self, "base", jnp.broadcast_to(jnp.asarray(base, jnp.float64), (n,)))
        object.__setattr__(self, "rest", jnp.asarray(rest, jnp.float64))

    def __check_init__(self):
        if not isinstance(self.manifold, TargetManifold):
            raise TypeError(f"manifold must be a TargetManifold, got {type(self.manifold)}")
        if not isinstance(self.vite, Vite):
            raise TypeError(f"vite must be a Vite, got {type(self.vite).__name__}")
        chain = self.chain
        if not np.all(np.isfinite(np.asarray(chain.lower))) or not np.all(
            np.isfinite(np.asarray(chain.upper))
        ):
            raise ValueError(f"{chain.name} needs finite joint limits (eq. 28 and joint stops)")
        for name in ("gamma", "length_unit", "gamma_decay"):
            value = getattr(self, name)
            if np.ndim(value) != 0:
                raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
            check_finite(name, value)
        if is_concrete(self.gamma) and float(self.gamma) < 0:
            raise ValueError(f"gamma must be >= 0 (the largest weight ratio), got {self.gamma}")
        check_positive("length_unit", self.length_unit)
        if is_concrete(self.gamma_decay) and not 0 < float(self.gamma_decay) <= 1:
            raise ValueError(f"gamma_decay must be in (0, 1], got {float(self.gamma_decay)}")
        check_shape("base", self.base, (chain.nq,))
        check_positive("base", self.base)
        check_shape("rest", self.rest, (chain.nq,))
        check_finite("rest", self.rest)
        check_positive("drift_tol", self.drift_tol)

    # ------------------------------------------------------------ kinematics

    @property
    def chain(self) -> Chain:
        return self.manifold.chain

    @property
    def lower(self) -> Array:
        return self.manifold.chain.lower

    @property
    def upper(self) -> Array:
        return self.manifold.chain.upper

    def output(self, theta: Array) -> Array:
        """x = K(theta) (m,) [m], eq. (26)."""
        return self.chain.fk(theta)[jnp.asarray(self.chain.task_axes)]

    def weights(self, theta: Array, gamma: Array) -> tuple[Array, Array]:
        """(w_theta_inv (n,), w_x_inv (m,)) at theta, in metres: eq. (28) (or gamma base
        without avoidance) and W_x^-1 = length_unit^2 I."""
        if self.joint_limit_avoidance:
            w_theta_inv = inverse_joint_weights(theta, self.lower, self.upper, gamma, self.base)
        else:
            w_theta_inv = gamma * self.base
        return w_theta_inv, jnp.full(self.chain.ny, self.length_unit**2)

    def scaled_jacobian(self, theta: Array) -> Array:
        """J / length_unit (m, n): the Jacobian in the controller's length unit, the one
        eqs. (31)-(32) are stated in."""
        return self.chain.output_jacobian(theta) / self.length_unit

    # ------------------------------------------------------------ the system

    def init(self, theta0, x_target, theta_dot0=None) -> MultirefState:
        """The state at rest (or moving with theta_dot0 [rad/step]) at theta0 (n,) [rad],
        with theta_T the manifold sample of x_target (m,) [m] closest to theta0
        (section 3.4). Raises ValueError for wrong shapes or non-finite values."""
        theta0 = self._vector("theta0", theta0, self.chain.nq)
        x_target = self._vector("x_target", x_target, self.chain.ny)
        theta_dot0 = (
            jnp.zeros_like(theta0)
            if theta_dot0 is None
            else self._vector("theta_dot0", theta_dot0, self.chain.nq)
        )
        theta_target, found = closest_sample(*self.manifold.sample(x_target), theta0)
        false = jnp.zeros((), bool)
        return MultirefState(
            theta0,
            theta_dot0,
            self.chain.output_jacobian(theta0) @ theta_dot0,
            theta_target,
            x_target,
            self.gamma,
            found,
            false,
            false,
            jnp.zeros((), jnp.int32),
        )

    def retarget(self, state: MultirefState, x_target: Array) -> MultirefState:
        """theta_T for x_target (m,) [m]: kept if it lies within `drift_tol` of the target
        manifold, else re-sampled closest to theta (a sudden target displacement, or
        eq. (27)'s drift; section 3.4). Sampling runs under `lax.cond` only when needed
        (under vmap the condition becomes a select and both branches run: a batch
        calls `retarget` once per block of steps, see `advance`)."""
        drift = jnp.linalg.norm(self.output(state.theta_target) - x_target)
        needed = drift > self.drift_tol

        def resample(_):
            return closest_sample(*self.manifold.sample(x_target), state.theta)

        theta_target, found = lax.cond(
            needed, resample, lambda _: (state.theta_target, state.found), operand=None
        )
        return eqx.tree_at(
            lambda s: (s.theta_target, s.x_target, s.found, s.reinitialized),
            state,
            (theta_target, x_target, found, needed),
        )

    def advance(self, state: MultirefState, x_target: Array, xd_target: Array) -> MultirefState:
        """One step of eqs. (19)-(27) toward x_target (m,) [m] moving at xd_target (m,)
        [m/step], without re-sampling theta_T: eq. (27) is clipped to the joint box.

        theta_T after the step lies on the manifold of x_target + tau xd_target to
        first order (eq. 16); its drift is checked by the next `retarget`.
        """
        tau = self.vite.tau
        theta, chain = state.theta, self.chain
        x = self.output(theta)
        jacobian = chain.output_jacobian(theta)
        theta_dot_d = self.vite.desired_velocity(theta, state.theta_dot, state.theta_target)
        x_dot_d = self.vite.desired_velocity(x, state.x_dot, x_target)
        w_theta_inv, w_x_inv = self.weights(theta, state.gamma)
        theta_dot, _ = coherence(jacobian, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv)
        theta_next = jnp.clip(theta + tau * theta_dot, self.lower, self.upper)
        clipped = jnp.any(theta_next != theta + tau * theta_dot)
        theta_dot = (theta_next - theta) / tau
        theta_target = jnp.clip(
            update_target_configuration(
                chain, state.theta_target, theta_next, x_target, xd_target, tau
            ),
            self.lower,
            self.upper,
        )
        return MultirefState(
            theta_next,
            theta_dot,
            jacobian @ theta_dot,
            theta_target,
            x_target + tau * xd_target,
            state.gamma * self.gamma_decay,
            state.found,
            state.reinitialized,
            clipped,
            state.steps + 1,
        )

    def step(self, state: MultirefState, x_target, xd_target=None) -> MultirefState:
        """`retarget` then `advance`: one guarded step of eqs. (19)-(27) toward
        x_target (m,) [m], moving at xd_target (m,) [m/step] (default 0)."""
        x_target = jnp.asarray(x_target, jnp.float64)
        xd_target = jnp.zeros_like(x_target) if xd_target is None else xd_target
        return self.advance(self.retarget(state, x_target), x_target, xd_target)

    def rollout(self, state: MultirefState, x_targets, xd_targets=None) -> MultirefState:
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

    def reach(self, theta0, x_target, steps: int) -> MultirefState:
        """A reach to a fixed x_target from rest at theta0: the states after steps
        1..steps (steps, ...)."""
        if not (isinstance(steps, int | np.integer) and steps >= 1):
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        state = self.init(theta0, x_target)
        return self.rollout(state, jnp.broadcast_to(state.x_target, (steps, self.chain.ny)))

    def default_target(self, state: MultirefState, policy: str) -> Array:
        """The input when the target is lost (section 3.9): "last" the last target,
        "current" the current hand position K(theta), "rest" K(rest)."""
        if policy not in DEFAULT_INPUTS:
            raise ValueError(f"policy must be one of {DEFAULT_INPUTS}, got {policy!r}")
        if policy == "last":
            return state.x_target
        return self.output(state.theta if policy == "current" else self.rest)

    def _vector(self, name: str, value, n: int) -> Array:
        value = jnp.asarray(value, jnp.float64)
        check_shape(name, value, (n,))
        check_finite(name, value)
        return value


def reach_error(controller: MultiReferential, states: MultirefState, x_target) -> Array:
    """|K(theta_t) - x_T| [m] along a rollout's states (steps, ...) to a fixed target."""
    return jnp.linalg.norm(jax.vmap(controller.output)(states.theta) - x_target, axis=-1)
