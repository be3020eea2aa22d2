"""The six-muscle human arm of Todorov-Li-Pan section 5.2 (Li & Todorov 2004).

The seed cites the model and does not print it; `shared/reference/muscle_arm.md` is
its definition in reachkit. A 2-link skeleton in the horizontal plane (no gravity),

    M(q) q'' + C(q, q') + B q' = tau,   tau = Marm(q)^T F,

M = [[a1 + 2 a2 cos q2, a3 + a2 cos q2], [a3 + a2 cos q2, a3]], C = a2 sin q2 [-q2'
(2 q1' + q2'), q1'^2], a1 = I1 + I2 + m2 l1^2, a2 = m2 l1 s2, a3 = I2 (I_i about the
joint axes), driven by six muscle groups (EF, EX, SF, SX, BF, BX) of force

    F_i = sigma PCSA_i T(a_i, l_i, v_i),   sigma = 31.8 N/cm^2,

with the Virtual Muscle tension T (Brown, Cheng & Loeb 1999, `tension`), moment arms
a + b cos(c q_j) (`moment_arms`, flexors positive), lengths l_i = l_base_i + k_i
integral of Marm_i . dq (in optimal lengths L0_i = -1 / k_i, `muscle_lengths`) and
velocities v_i = dl_i/dt = k_i Marm_i(q) q'. Activations follow the seed's filter
a' = (u - a) / tau (control-affine: x' = drift(x) + B u, which the hierarchical
framework needs), or with `activation="li_todorov"` the activation-dependent time
constant of the public implementations, t = t_deact + u (t_act - t_deact) where u > a
and t_deact elsewhere (not control-affine: the plant then gives `dynamics(x, u)` only).

State x = [q1, q2, q1', q2', a1..a6] (10,) [rad, rad/s, 1], controls u in [0, 1]^6
(the plant's bounds), output the hand position (2,) [m] with the shoulder at the
origin. Angles: q1 the shoulder's from +x, q2 the elbow's relative to the upper arm.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_finite, check_shape
from ._plant import AbstractPlant, control_bounds

#: The muscle groups, in the order of the state and the controls.
MUSCLES = ("EF", "EX", "SF", "SX", "BF", "BX")
#: The start posture of the seed's reaching task (q1, q2) [rad].
START_POSTURE = (np.pi / 4, np.pi / 2)
#: Antagonist of each muscle of MUSCLES: the flexor and extensor of the same group.
ANTAGONISTS = (1, 0, 3, 2, 5, 4)
ACTIVATIONS = ("seed", "li_todorov")


def _floats(value, shape) -> Array:
    value = jnp.asarray(value, jnp.float64)
    check_shape("parameter", value, shape)
    check_finite("parameter", value)
    return value


class MuscleArmParameters(eqx.Module):
    """The muscle arm's parameters (SI unless stated), immutable; the defaults are
    `shared/reference/muscle_arm.md`'s, collected from independent public
    implementations of Li & Todorov (2004):

    - skeleton: l1 = 0.30 m, l2 = 0.33 m, s2 = 0.16 m (elbow to the forearm's centre of
      mass), I1 = 0.025, I2 = 0.045 kg m^2 about the joint axes, m2 = 1.0 kg (three
      sources; one cites 1.1 kg from a later thesis), joint viscosity B = [[0.05,
      0.025], [0.025, 0.05]] kg m^2/s (all agreed; m1 = 1.4 kg and s1 = 0.11 m do not
      enter the dynamics);
    - muscles: PCSA (18, 14, 22, 12, 5, 10) cm^2 for (EF, EX, SF, SX, BF, BX) and
      sigma = 31.8 N/cm^2;
    - moment arms (a, b, c) per muscle at the shoulder and the elbow, a + b cos(c q)
      [m]: the original paper's form, a public fit to its figure (not printed values);
    - lengths: l_base and k = -1 / L0 per muscle (normalised lengths, tendon ignored);
    - activation time constants: tau = 0.05 s for the seed's filter (the seed gives
      no value; reachkit takes the activation constant t_act), t_act = 0.05 s and
      t_deact = 0.066 s for the activation-dependent form.
    """

    l1: Array = eqx.field(default=0.30, converter=lambda v: _floats(v, ()))
    l2: Array = eqx.field(default=0.33, converter=lambda v: _floats(v, ()))
    s2: Array = eqx.field(default=0.16, converter=lambda v: _floats(v, ()))
    i1: Array = eqx.field(default=0.025, converter=lambda v: _floats(v, ()))
    i2: Array = eqx.field(default=0.045, converter=lambda v: _floats(v, ()))
    m2: Array = eqx.field(default=1.0, converter=lambda v: _floats(v, ()))
    viscosity: Array = eqx.field(
        default=((0.05, 0.025), (0.025, 0.05)), converter=lambda v: _floats(v, (2, 2))
    )
    pcsa: Array = eqx.field(
        default=(18.0, 14.0, 22.0, 12.0, 5.0, 10.0), converter=lambda v: _floats(v, (6,))
    )
    specific_tension: Array = eqx.field(default=31.8, converter=lambda v: _floats(v, ()))
    shoulder_arms: Array = eqx.field(
        default=(
            (0.0, 0.0, 1.9),
            (0.0, 0.0, 1.9),
            (0.040, -0.008, 1.9),
            (-0.042, 0.0, 1.9),
            (0.030, -0.011, 1.9),
            (-0.039, 0.0, 1.9),
        ),
        converter=lambda v: _floats(v, (6, 3)),
    )
    elbow_arms: Array = eqx.field(
        default=(
            (0.030, -0.011, 1.9),
            (-0.019, 0.0, 1.9),
            (0.0, 0.0, 1.9),
            (0.0, 0.0, 1.9),
            (0.032, -0.010, 1.9),
            (-0.022, 0.0, 1.9),
        ),
        converter=lambda v: _floats(v, (6, 3)),
    )
    rest_lengths: Array = eqx.field(
        default=(1.1, 0.8, 1.2, 0.7, 1.1, 0.85), converter=lambda v: _floats(v, (6,))
    )
    length_gains: Array = eqx.field(
        default=(-5.2063, -7.5389, -3.9381, -3.0315, -2.5228, -1.8264),
        converter=lambda v: _floats(v, (6,)),
    )
    tau: Array = eqx.field(default=0.05, converter=lambda v: _floats(v, ()))
    tau_activation: Array = eqx.field(default=0.05, converter=lambda v: _floats(v, ()))
    tau_deactivation: Array = eqx.field(default=0.066, converter=lambda v: _floats(v, ()))

    @property
    def inertia_coefficients(self) -> tuple[Array, Array, Array]:
        """(a1, a2, a3) [kg m^2] of M(q)."""
        return self.i1 + self.i2 + self.m2 * self.l1**2, self.m2 * self.l1 * self.s2, self.i2

    @property
    def optimal_lengths(self) -> Array:
        """L0_i = -1 / k_i [m] (6,)."""
        return -1.0 / self.length_gains


# ----------------------------------------------------------------- Virtual Muscle


def fiber_exponent(length: Array) -> Array:
    """N_f(l) = 2.11 + 4.16 (1 / l - 1) of the activation-frequency relation."""
    return 2.11 + 4.16 * (1.0 / length - 1.0)


def activation_tension(activation: Array, length: Array) -> Array:
    """A(a, l) = 1 - exp(-(a / (0.56 N_f(l)))^N_f(l)), written exp(N_f log(a / (0.56
    N_f))) for a > 0 and 0 at a = 0, so that it and its derivatives stay finite (a
    plain power has infinite derivatives at a = 0 where N_f < 1, l > 1.364). Needs
    N_f > 0: l < 2.03 (every length on [0, pi]^2 is within 0.6..1.25)."""
    exponent = fiber_exponent(length)
    positive = activation > 0
    safe = jnp.where(positive, activation, 1.0)
    power = jnp.exp(exponent * jnp.log(safe / (0.56 * exponent)))
    return jnp.where(positive, 1.0 - jnp.exp(-power), 0.0)


def force_length(length: Array) -> Array:
    """F_L(l) = exp(-|(l^1.93 - 1) / 1.03|^1.87), 1 at l = 1."""
    return jnp.exp(-(jnp.abs((length**1.93 - 1.0) / 1.03) ** 1.87))


def force_velocity(length: Array, velocity: Array) -> Array:
    """F_V(l, v) [v in L0/s]: (-5.72 - v) / (-5.72 + (1.38 + 2.09 l) v) for v <= 0
    (shortening), (0.62 - (-3.12 + 4.21 l - 2.67 l^2) v) / (0.62 + v) for v > 0. Each
    branch is evaluated on its own half-line only: the v > 0 formula has a pole at v =
    -0.62, where a `where` over both would put NaN into the gradients. Continuous at
    v = 0 (both 1), with a kink."""
    shortening = jnp.minimum(velocity, 0.0)
    lengthening = jnp.maximum(velocity, 0.0)
    concentric = (-5.72 - shortening) / (-5.72 + (1.38 + 2.09 * length) * shortening)
    eccentric = (0.62 - (-3.12 + 4.21 * length - 2.67 * length**2) * lengthening) / (
        0.62 + lengthening
    )
    return jnp.where(velocity <= 0, concentric, eccentric)


def passive_force(length: Array) -> Array:
    """F_P(l) = -0.02 exp(13.8 - 18.7 l), a compressive term (it acts inside A)."""
    return -0.02 * jnp.exp(13.8 - 18.7 * length)


def tension(activation: Array, length: Array, velocity: Array) -> Array:
    """T(a, l, v) = A(a, l) (F_L(l) F_V(l, v) + F_P(l)), the normalised tension of the
    Virtual Muscle simplification (not renormalised: T(1, 1, 0) = A(1, 1) ~ 0.5)."""
    return activation_tension(activation, length) * (
        force_length(length) * force_velocity(length, velocity) + passive_force(length)
    )


# ----------------------------------------------------------------- the plant


class MuscleArm(AbstractPlant):
    """The six-muscle arm (module docstring); build it with `muscle_arm`.

    Fields: `params` (`MuscleArmParameters`), `activation` ("seed": a' = (u - a) /
    tau, control-affine; "li_todorov": the activation-dependent time constant),
    control bounds u in [0, 1]^6.
    """

    params: MuscleArmParameters
    u_min: Array
    u_max: Array
    activation: str = eqx.field(static=True, default="seed")
    name: str = eqx.field(static=True, default="muscle_arm")

    def __check_init__(self):
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")

    @property
    def nx(self) -> int:
        return 10

    @property
    def nu(self) -> int:
        return 6

    @property
    def ny(self) -> int:
        return 2

    @property
    def n_position(self) -> int:
        return 2

    @property
    def control_affine(self) -> bool:
        """Whether x' = drift(x) + control_matrix(x) u (the seed's activation filter)."""
        return self.activation == "seed"

    # ------------------------------------------------------------ muscles

    def moment_arms(self, q: Array) -> Array:
        """Marm(q) (6, 2) [m]: a + b cos(c q_j) per muscle and joint (flexors > 0)."""
        columns = []
        for j, arms in enumerate((self.params.shoulder_arms, self.params.elbow_arms)):
            a, b, c = arms[:, 0], arms[:, 1], arms[:, 2]
            columns.append(a + b * jnp.cos(c * q[j]))
        return jnp.stack(columns, axis=-1)

    def muscle_lengths(self, q: Array) -> Array:
        """l_i(q) (6,) [L0_i]: l_base_i + k_i sum_j (a q_j + (b / c) sin(c q_j)), the
        integral of the moment arms from q = 0."""
        p = self.params
        total = 0.0
        for j, arms in enumerate((p.shoulder_arms, p.elbow_arms)):
            a, b, c = arms[:, 0], arms[:, 1], arms[:, 2]
            total = total + a * q[j] + (b / c) * jnp.sin(c * q[j])
        return p.rest_lengths + p.length_gains * total

    def muscle_velocities(self, q: Array, qd: Array) -> Array:
        """v_i = dl_i/dt = k_i Marm_i(q) . q' (6,) [L0_i / s]."""
        return self.params.length_gains * (self.moment_arms(q) @ qd)

    def muscle_forces(self, x: Array) -> Array:
        """F_i = sigma PCSA_i T(a_i, l_i, v_i) (6,) [N] at the state x (10,)."""
        q, qd, a = x[:2], x[2:4], x[4:]
        p = self.params
        t = tension(a, self.muscle_lengths(q), self.muscle_velocities(q, qd))
        return p.specific_tension * p.pcsa * t

    def joint_torques(self, x: Array) -> Array:
        """tau = Marm(q)^T F (2,) [N m]."""
        return self.moment_arms(x[:2]).T @ self.muscle_forces(x)

    # ------------------------------------------------------------ skeleton

    def mass_matrix(self, q: Array) -> Array:
        """M(q) (2, 2) [kg m^2]."""
        a1, a2, a3 = self.params.inertia_coefficients
        c2 = jnp.cos(q[1])
        return jnp.array([[a1 + 2 * a2 * c2, a3 + a2 * c2], [a3 + a2 * c2, a3]])

    def coriolis(self, q: Array, qd: Array) -> Array:
        """C(q, q') (2,) [N m]: a2 sin q2 [-q2' (2 q1' + q2'), q1'^2]."""
        a2 = self.params.inertia_coefficients[1]
        s2 = jnp.sin(q[1])
        return a2 * s2 * jnp.array([-qd[1] * (2 * qd[0] + qd[1]), qd[0] ** 2])

    def joint_acceleration(self, x: Array, torque: Array) -> Array:
        """q'' = M^-1 (tau - C - B q') (2,) [rad/s^2] for a joint torque (2,)."""
        q, qd = x[:2], x[2:4]
        rhs = torque - self.coriolis(q, qd) - self.params.viscosity @ qd
        m = self.mass_matrix(q)
        det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
        return (
            jnp.array([m[1, 1] * rhs[0] - m[0, 1] * rhs[1], m[0, 0] * rhs[1] - m[1, 0] * rhs[0]])
            / det
        )

    def kinetic_energy(self, x: Array) -> Array:
        """q'^T M q' / 2 [J]."""
        qd = x[2:4]
        return 0.5 * qd @ self.mass_matrix(x[:2]) @ qd

    # ------------------------------------------------------------ the plant

    def drift(self, x: Array) -> Array:
        """a(x) (10,): [q'; q''(tau(x)); -a / tau] (the seed's filter)."""
        self._affine("drift")
        x = jnp.asarray(x, jnp.float64)
        acceleration = self.joint_acceleration(x, self.joint_torques(x))
        return jnp.concatenate([x[2:4], acceleration, -x[4:] / self.params.tau])

    def control_matrix(self, x: Array) -> Array:
        """B(x) (10, 6): I / tau in the activation rows."""
        self._affine("control_matrix")
        return jnp.concatenate([jnp.zeros((4, 6)), jnp.eye(6) / self.params.tau])

    def dynamics(self, x: Array, u: Array) -> Array:
        """x' (10,) at the state x (10,) and control u (6,)."""
        if self.control_affine:
            return self.drift(x) + self.control_matrix(x) @ u
        x = jnp.asarray(x, jnp.float64)
        p, a = self.params, x[4:]
        rising = u > a
        t = jnp.where(
            rising,
            p.tau_deactivation + u * (p.tau_activation - p.tau_deactivation),
            p.tau_deactivation,
        )
        acceleration = self.joint_acceleration(x, self.joint_torques(x))
        return jnp.concatenate([x[2:4], acceleration, (u - a) / t])

    def _affine(self, what: str) -> None:
        if not self.control_affine:
            raise TypeError(
                f"{what}: the {self.activation!r} activation is not control-affine; use "
                "dynamics(x, u), or activation='seed'"
            )

    def output(self, x: Array) -> Array:
        """The hand position (2,) [m], the shoulder at the origin."""
        l1, l2 = self.params.l1, self.params.l2
        q1, q12 = x[0], x[0] + x[1]
        return jnp.array(
            [l1 * jnp.cos(q1) + l2 * jnp.cos(q12), l1 * jnp.sin(q1) + l2 * jnp.sin(q12)]
        )

    def hand_state(self, x: Array) -> Array:
        """[p; p'] (4,): the hand position [m] and velocity J(q) q' [m/s], the task
        parameters y = [p; p'] of Todorov-Li-Pan 5.2."""
        position, velocity = jax.jvp(
            lambda q: self.output(jnp.concatenate([q, x[2:]])), (x[:2],), (x[2:4],)
        )
        return jnp.concatenate([position, velocity])

    def output_reach(self) -> float:
        return float(self.params.l1 + self.params.l2)

    def start_state(self) -> Array:
        """At rest at `START_POSTURE` with zero activation (10,)."""
        return jnp.concatenate([jnp.asarray(START_POSTURE), jnp.zeros(8)])


def effort(arm: MuscleArm, scale: float) -> Array:
    """The control cost R = scale diag(PCSA) / mean(PCSA) of Todorov-Li-Pan eq. (60):
    larger muscles cost more per unit of activation (they use more metabolic energy)."""
    pcsa = arm.params.pcsa
    return scale * jnp.diag(pcsa / jnp.mean(pcsa))


def muscle_arm(activation: str = "seed", **params) -> MuscleArm:
    """The six-muscle human arm of Todorov-Li-Pan 5.2 (module docstring): `activation`
    "seed" (a' = (u - a) / tau, control-affine) or "li_todorov"; `params` override
    `MuscleArmParameters`'s defaults."""
    lower, upper = control_bounds(6, 0.0, 1.0)
    return MuscleArm(MuscleArmParameters(**params), lower, upper, activation)
