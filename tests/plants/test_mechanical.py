"""The mechanical-plant interface: a plant that is not a Chain satisfies it and the
rigid-body controllers run on it; control bounds are declared by the plant."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (float64)
from reachkit import plants
from reachkit.control import ComputedTorque, JointPD
from reachkit.plants import AbstractMechanicalPlant, LinearPlant, check_mechanical
from reachkit.task import Task

GRAVITY = 9.81


class Pendulum(AbstractMechanicalPlant):
    """A point mass m on a massless rod of length l, hinged at the origin, gravity
    along -y; y = the mass's (x, y). Written from its closed form, not a Chain."""

    mass: float = 1.5
    length: float = 0.4

    @property
    def nq(self) -> int:
        return 1

    @property
    def u_min(self):
        return jnp.full(1, -jnp.inf)

    @property
    def u_max(self):
        return jnp.full(1, jnp.inf)

    @property
    def ny(self) -> int:
        return 2

    def mass_matrix(self, q):
        return jnp.array([[self.mass * self.length**2]])

    def gravity(self, q):
        return jnp.array([self.mass * GRAVITY * self.length * jnp.cos(q[0])])

    def bias(self, q, qd):
        return self.gravity(q)

    def fk(self, q):
        return self.length * jnp.array([jnp.cos(q[0]), jnp.sin(q[0]), 0.0])

    def jacobian(self, q):
        return self.length * jnp.array([[-jnp.sin(q[0])], [jnp.cos(q[0])], [0.0]])

    def output(self, x):
        return self.fk(x[:1])[:2]

    def output_jacobian(self, q):
        return self.jacobian(q)[:2]


def test_the_interface_derives_the_plant_from_the_rigid_body_terms():
    pendulum = Pendulum()
    x, tau = jnp.array([0.3, -0.7]), jnp.array([0.2])
    ml2 = pendulum.mass * pendulum.length**2
    expected = (tau[0] - pendulum.mass * GRAVITY * pendulum.length * np.cos(0.3)) / ml2
    np.testing.assert_allclose(pendulum.dynamics(x, tau), [-0.7, expected], rtol=1e-14)
    np.testing.assert_allclose(
        pendulum.drift(x) + pendulum.control_matrix(x) @ tau, pendulum.dynamics(x, tau)
    )
    # Jdot qd of the circle: the centripetal acceleration -l qd^2 (cos q, sin q).
    q, qd = jnp.array([0.3]), jnp.array([-0.7])
    np.testing.assert_allclose(
        pendulum.output_jdot_qdot(q, qd), -0.4 * 0.49 * np.array([np.cos(0.3), np.sin(0.3)])
    )
    with pytest.raises(NotImplementedError, match="no dynamics regressor"):
        pendulum.regressor(q, qd, qd)


def test_operational_space_inertia_inverts_the_hand_mobility():
    arm = plants.get("nori_frezza_arm")
    q = jnp.array([0.4, 1.2])
    jac, mass = np.asarray(arm.output_jacobian(q)), np.asarray(arm.mass_matrix(q))
    np.testing.assert_allclose(arm.hand_mobility(q), jac @ np.linalg.solve(mass, jac.T))
    np.testing.assert_allclose(
        arm.operational_space_inertia(q) @ arm.hand_mobility(q), np.eye(2), atol=1e-12
    )


def test_rigid_body_controllers_accept_any_mechanical_plant():
    """Computed torque on the pendulum (not a Chain) cancels its dynamics exactly:
    one step's acceleration is the commanded one."""
    pendulum = Pendulum()
    controller = ComputedTorque(pendulum)
    task = Task.reach([0.8], 1.0, space="joint")
    x0 = jnp.array([0.1, 0.0])
    state = controller.init(x0, task)
    tau, _ = controller.step(state, x0, jnp.asarray(0.0))
    # At t = 0 the minimum-jerk reference starts at rest with zero acceleration.
    np.testing.assert_allclose(pendulum.dynamics(x0, tau)[1], 0.0, atol=1e-12)
    pd = JointPD(pendulum, kp=10.0, kd=1.0)
    tau, _ = pd.step(pd.init(x0, task), x0, jnp.asarray(0.0))
    np.testing.assert_allclose(tau, 10.0 * 0.7 + pendulum.gravity(x0[:1]), rtol=1e-14)


def test_a_plant_that_is_not_mechanical_is_refused_by_name():
    with pytest.raises(TypeError, match="mechanical plant"):
        check_mechanical("model", plants.get("telescopic_arm"))
    with pytest.raises(TypeError, match="mechanical plant"):
        from reachkit.control.baselines.feedback_linearization import state_linearizing_torque

        state_linearizing_torque(plants.get("double_integrator"), jnp.zeros(2), jnp.zeros(1))


def test_control_bounds_default_to_unbounded_and_are_declared_by_the_plant():
    arm = plants.get("nori_frezza_arm")
    assert np.all(np.isneginf(arm.u_min)) and np.all(np.isposinf(arm.u_max))
    bounded = eqx.tree_at(lambda c: (c.u_min, c.u_max), arm, (-jnp.ones(2), jnp.ones(2)))
    np.testing.assert_allclose(bounded.clip_control(jnp.array([3.0, -0.5])), [1.0, -0.5])
    linear = LinearPlant(np.zeros((2, 2)), np.eye(2), u_min=0.0, u_max=[1.0, 2.0])
    np.testing.assert_allclose(linear.u_min, [0.0, 0.0])
    np.testing.assert_allclose(linear.clip_control(jnp.array([-1.0, 5.0])), [0.0, 2.0])
    # Bounds are traced leaves: a vmap over them needs no new plant class.
    clipped = jax.vmap(
        lambda hi: eqx.tree_at(lambda p: p.u_max, linear, hi).clip_control(jnp.array([5.0, 5.0]))
    )(jnp.array([[1.0, 1.0], [3.0, 4.0]]))
    np.testing.assert_allclose(clipped, [[1.0, 1.0], [3.0, 4.0]])


@pytest.mark.parametrize(
    ("u_min", "u_max", "message"),
    [(1.0, 0.0, "u_min <= u_max"), ([0.0, 0.0, 0.0], 1.0, "shape"), (np.nan, 1.0, "NaN")],
)
def test_invalid_control_bounds_say_what_is_expected(u_min, u_max, message):
    with pytest.raises(ValueError, match=message):
        LinearPlant(np.zeros((2, 2)), np.eye(2), u_min=u_min, u_max=u_max)
    with pytest.raises(ValueError, match=message):
        plants.planar_chain(
            [0.3, 0.3], [1.0, 1.0], [0.15, 0.15], [0.01, 0.01], u_min=u_min, u_max=u_max
        )
