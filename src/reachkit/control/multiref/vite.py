"""The VITE dynamical system, Hersch & Billard 2008, section 2.2.1 and section 3.5.

One VITE acts on any vector variable r (n,): the joint angles theta [rad] or the
end-effector position x [m] of the multi-referential controller. Every component
follows the same scalar law, independently of the others.

Continuous form, eq. (3) (eqs. (1)-(2) with a step-like go signal):

    r'' = alpha (-r' + beta (r_T - r)),        alpha [1/s], beta [1/s].

Discrete form, eqs. (19)-(20) (eqs. (21)-(22) in Cartesian space), with the position
update of eq. (25) taken without a coherence projection (a lone VITE):

    a_t     = alpha (-v_t + beta (r_T - r_t)),             (19)
    v_{t+1} = v_t + tau a_t,                               (20)
    r_{t+1} = r_t + tau v_{t+1},                           (25)

with tau [s] the step. The seed counts time in steps (tau = 1, the default here), so
its alpha = 0.08, beta = 0.03 (Fig. 1) are rates per step.

Relation between the two forms. (19), (20), (25) are the semi-implicit (symplectic)
Euler method applied to eq. (3) with step tau: the discrete states approach the
continuous solution at t = k tau with a global error O(tau) (first order). Its
numerical damping is larger than the continuous one: per step the discrete
determinant is 1 - alpha tau, the exact flow's exp(-alpha tau) >= 1 - alpha tau.

Both forms are linear in the error e = r - r_T, per component.

Continuous: e'' + alpha e' + alpha beta e = 0, characteristic polynomial
s^2 + alpha s + alpha beta, roots s = (-alpha +- sqrt(alpha^2 - 4 alpha beta)) / 2.
Stable for every alpha, beta > 0. From rest (e'(0) = 0) the error never changes sign
(no overshoot) iff the roots are real, alpha >= 4 beta; alpha = 4 beta is critical
damping (double root -alpha/2, e(t) = e(0) (1 + alpha t / 2) exp(-alpha t / 2)); for
alpha < 4 beta the damping ratio is zeta = sqrt(alpha / (4 beta)) and the first overshoot
is exp(-pi zeta / sqrt(1 - zeta^2)) times the initial distance.

Discrete: with p = alpha tau and q = alpha beta tau^2, the state (e_t, v_t) evolves by
the companion matrix

    M = [[1 - q, tau (1 - p)], [-alpha beta tau, 1 - p]],

so e_{t+1} = (2 - p - q) e_t - (1 - p) e_{t-1}, characteristic polynomial
lambda^2 - (2 - p - q) lambda + (1 - p), discriminant (p + q)^2 - 4 q.

- Stability (Jury's conditions): |lambda| < 1 for both roots iff 0 < p < 2 and
  2 p + q < 4 (q > 0 holds for positive parameters).
- No overshoot from rest (v_0 = 0, e_t e_0 >= 0 for all t >= 0) iff both roots are
  real and the largest in modulus is positive, which reduces to

      p + q <= 2 - 2 sqrt(max(1 - p, 0)).

  Derivation: from rest e_{-1} = e_0, and e_1 = (1 - q) e_0. Complex roots oscillate.
  Two roots in [0, 1): e_t = c1 l1^t + c2 l2^t with c1 (1 - l1) / l1 = -c2 (1 - l2) / l2,
  so c1 has the sign of e_0, c2 the opposite, and (l1 / l2)^t >= 1 > -c2 / c1: no sign
  change. For p < 1 real positive roots mean sqrt(q) <= 1 - sqrt(1 - p), i.e.
  q <= (1 - sqrt(1 - p))^2, the inequality above. For p >= 1 the roots are real with
  l1 > 0 >= l2; c1, c2 have the sign of e_0 and the odd terms c1 l1^t - c2 |l2|^t stay
  of that sign iff l1 > |l2|, i.e. l1 + l2 = 2 - p - q > 0. Two negative roots mean
  q > 1, so e_1 = (1 - q) e_0 overshoots at once. The no-overshoot region lies inside
  the stability region (p < 1 with q <= (1 - sqrt(1 - p))^2, or 1 <= p < 2 with
  2 p + q < 2 + p < 4).
- Critical damping: the double root, (p + q)^2 = 4 q with p < 1, i.e.
  sqrt(q) = 1 - sqrt(1 - p), lambda = sqrt(1 - p). As tau -> 0 both the no-overshoot
  and the critical condition tend to the continuous alpha >= 4 beta and alpha = 4 beta;
  for tau > 0 the discrete bound on beta, (1 - sqrt(1 - alpha tau))^2 / (alpha tau^2),
  is above alpha / 4.

Fig. 1's default, alpha = 0.08, beta = 0.03 at tau = 1: alpha < 4 beta and
sqrt(alpha beta) > 1 - sqrt(1 - alpha), so it is underdamped in both forms and
overshoots (continuous zeta = sqrt(2/3), overshoot exp(-pi sqrt(2)) of the initial
distance, about 1.2 %), although the seed's text says alpha > 4 beta avoids overshoot.
The seed's text does not list the other (alpha, beta) of Fig. 1; `overshoots` and
`continuous_overshoots` classify any pair.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_finite, check_shape, is_concrete


def _as_scalar(value) -> Array:
    return jnp.asarray(value, jnp.float64)


def _check_rate(name: str, value) -> None:
    if np.ndim(value) != 0:
        raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
    if is_concrete(value) and not 0 < float(value) < np.inf:
        raise ValueError(f"{name} must be positive and finite, got {float(value)!r}")


class Vite(eqx.Module):
    """The VITE system of Hersch & Billard eqs. (3) and (19)-(22) on a vector (n,).

    Fields: `alpha` [1/s], `beta` [1/s], `tau` [s] (the step of the discrete form;
    1, the seed's step count, by default), positive finite scalars (the seed takes
    alpha, beta in [0, 1]; any positive value is accepted, and stability of the
    discrete form is reported by `is_stable`, not enforced). Defaults alpha = 0.08,
    beta = 0.03 (Fig. 1). The fields are float64 arrays, so a family of VITEs vmaps
    and a jitted function of a Vite compiles once for all parameter values.

    Raises ValueError for a non-scalar, non-positive or non-finite parameter.
    """

    alpha: Array = eqx.field(default=0.08, converter=_as_scalar)
    beta: Array = eqx.field(default=0.03, converter=_as_scalar)
    tau: Array = eqx.field(default=1.0, converter=_as_scalar)

    def __check_init__(self):
        for name in ("alpha", "beta", "tau"):
            _check_rate(name, getattr(self, name))

    # ----------------------------------------------------------------- the laws

    def acceleration(self, position: Array, velocity: Array, target: Array) -> Array:
        """r'' = alpha (-r' + beta (r_T - r)), eq. (3) = eqs. (19), (21); (n,) each.

        position r, target r_T in the variable's unit (rad or m), velocity r' in that
        unit per second; returns r'' in that unit per second squared.
        """
        position, velocity, target = _check_vectors(position, velocity, target)
        return self.alpha * (-velocity + self.beta * (target - position))

    def field(self, state: Array, target: Array) -> Array:
        """The continuous form, eq. (3), as a first-order field: state (2n,) =
        [r, r'], target r_T (n,); returns [r', r''] (2n,)."""
        state = jnp.asarray(state, jnp.float64)
        check_shape("state", state, (None,))
        if state.shape[0] % 2:
            raise ValueError(f"state must be [position, velocity] (2n,), got {state.shape}")
        position, velocity = jnp.split(state, 2)
        return jnp.concatenate([velocity, self.acceleration(position, velocity, target)])

    def desired_velocity(self, position: Array, velocity: Array, target: Array) -> Array:
        """v^d = v_t + tau alpha (-v_t + beta (r_T - r_t)), eqs. (19)-(20) or (21)-(22):
        the sub-controller's velocity before the coherence projection; (n,) each."""
        return velocity + self.tau * self.acceleration(position, velocity, target)

    def step(self, position: Array, velocity: Array, target: Array) -> tuple[Array, Array]:
        """One step of the discrete form: eqs. (19)-(20) and the position update (25),
        r_{t+1} = r_t + tau v_{t+1}. Arguments (n,) each; returns (r_{t+1}, v_{t+1})."""
        velocity = self.desired_velocity(position, velocity, target)
        return jnp.asarray(position, jnp.float64) + self.tau * velocity, velocity

    def rollout(
        self, position: Array, velocity: Array, target: Array, steps: int
    ) -> tuple[Array, Array]:
        """`steps` discrete steps toward a fixed target, by `lax.scan`.

        position r_0, velocity v_0, target r_T (n,); steps a non-negative int (static
        under jit). Returns positions and velocities (steps + 1, n), row k the state
        after k steps (row 0 the initial state).
        """
        if not (isinstance(steps, int | np.integer) and steps >= 0):
            raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
        position, velocity, target = _check_vectors(position, velocity, target)

        def one(carry, _):
            carry = self.step(*carry, target)
            return carry, carry

        _, (positions, velocities) = jax.lax.scan(one, (position, velocity), length=steps)
        return (
            jnp.concatenate([position[None], positions]),
            jnp.concatenate([velocity[None], velocities]),
        )

    # ------------------------------------------------------------- the analysis

    def transition_matrix(self) -> Array:
        """The discrete form's companion matrix M (2, 2) on one component's error
        state (e_t, v_t), e = r - r_T: (e_{t+1}, v_{t+1}) = M (e_t, v_t)."""
        p, q = self.alpha * self.tau, self.alpha * self.beta * self.tau**2
        return jnp.array([[1 - q, self.tau * (1 - p)], [-self.alpha * self.beta * self.tau, 1 - p]])

    def is_stable(self) -> Array:
        """Jury's conditions for the discrete form: 0 < alpha tau < 2 and
        2 alpha tau + alpha beta tau^2 < 4 (both eigenvalues of M inside the unit
        circle). A boolean array ()."""
        p, q = self.alpha * self.tau, self.alpha * self.beta * self.tau**2
        return (p < 2) & (2 * p + q < 4)

    def overshoot_margin(self) -> Array:
        """2 - 2 sqrt(max(1 - p, 0)) - (p + q), p = alpha tau, q = alpha beta tau^2:
        >= 0 iff the discrete form started at rest never overshoots (module
        docstring); 0 on the boundary (critical damping for p < 1). Dimensionless ()."""
        p, q = self.alpha * self.tau, self.alpha * self.beta * self.tau**2
        return 2 - 2 * jnp.sqrt(jnp.maximum(1 - p, 0.0)) - (p + q)

    def overshoots(self) -> Array:
        """True iff the discrete form, from rest, overshoots the target:
        `overshoot_margin() < 0`. A boolean array ()."""
        return self.overshoot_margin() < 0

    def continuous_overshoots(self) -> Array:
        """True iff eq. (3) from rest overshoots: alpha < 4 beta (complex roots of
        s^2 + alpha s + alpha beta). A boolean array ()."""
        return self.alpha < 4 * self.beta

    def continuous_overshoot(self) -> Array:
        """The first overshoot of eq. (3) from rest, as a fraction of the initial
        distance: exp(-pi zeta / sqrt(1 - zeta^2)), zeta = sqrt(alpha / (4 beta)), for
        alpha < 4 beta; 0 otherwise (no overshoot). Dimensionless ()."""
        zeta_squared = self.alpha / (4 * self.beta)
        ratio = jnp.sqrt(jnp.where(zeta_squared < 1, zeta_squared / (1 - zeta_squared), 1.0))
        return jnp.where(zeta_squared < 1, jnp.exp(-jnp.pi * ratio), 0.0)

    def continuous_peak_time(self) -> Array:
        """The time of eq. (3)'s first overshoot, pi / omega_d [s], omega_d =
        sqrt(alpha beta - alpha^2 / 4); NaN unless alpha < 4 beta."""
        square = self.alpha * self.beta - self.alpha**2 / 4
        return jnp.where(square > 0, jnp.pi / jnp.sqrt(jnp.where(square > 0, square, 1.0)), jnp.nan)

    def critical_beta(self) -> Array:
        """The beta [1/s] of critical damping of the discrete form at this alpha and
        tau, (1 - sqrt(1 - alpha tau))^2 / (alpha tau^2) (-> alpha / 4 as tau -> 0);
        defined for alpha tau <= 1 (NaN above, where no beta gives a double positive
        root)."""
        return (1 - jnp.sqrt(1 - self.alpha * self.tau)) ** 2 / (self.alpha * self.tau**2)


def _check_vectors(position, velocity, target) -> tuple[Array, Array, Array]:
    """The three vectors as float64 arrays (n,) of one size, checked finite where
    concrete."""
    position = jnp.asarray(position, jnp.float64)
    check_shape("position", position, (None,))
    arrays = [position]
    for name, value in (("velocity", velocity), ("target", target)):
        value = jnp.asarray(value, jnp.float64)
        check_shape(name, value, position.shape)
        arrays.append(value)
    for name, value in zip(("position", "velocity", "target"), arrays, strict=True):
        check_finite(name, value)
    return tuple(arrays)
