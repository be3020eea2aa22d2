"""Linear plants, the double integrator, the telescopic arm and the kinematic plant."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm

import reachkit  # noqa: F401  (enables float64)
from reachkit.control import ConstantControl
from reachkit.plants import (
    KinematicPlant,
    LinearPlant,
    double_integrator,
    get,
    nori_frezza_arm,
    telescopic_arm,
)
from reachkit.plants.models import (
    TELESCOPIC_CO_CONTRACTION,
    TELESCOPIC_TRACKING_ERROR,
    telescopic_equilibrium,
)
from reachkit.sim import simulate
from reachkit.task import Task

# ---------------------------------------------------------------- LinearPlant


def test_linear_plant_dynamics_and_output():
    rng = np.random.default_rng(0)
    A, B, C = rng.normal(size=(4, 4)), rng.normal(size=(4, 2)), rng.normal(size=(3, 4))
    plant = LinearPlant(A, B, C, n_position=2)
    assert (plant.nx, plant.nu, plant.ny, plant.n_position) == (4, 2, 3, 2)
    x, u = rng.normal(size=4), rng.normal(size=2)
    np.testing.assert_allclose(plant.dynamics(x, u), A @ x + B @ u, rtol=1e-14)
    np.testing.assert_allclose(plant.output(x), C @ x, rtol=1e-14)
    np.testing.assert_array_equal(plant.control_matrix(x), B)


def test_linear_plant_defaults_to_identity_output_and_column_input():
    plant = LinearPlant(np.zeros((3, 3)), np.ones(3))
    assert plant.B.shape == (3, 1) and plant.ny == 3 and plant.n_position == 0
    np.testing.assert_array_equal(plant.output(jnp.arange(3.0)), [0.0, 1.0, 2.0])


def test_linear_plant_rejects_bad_matrices():
    with pytest.raises(ValueError, match="A must be a square matrix"):
        LinearPlant(np.zeros((2, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="A must be a square matrix"):
        LinearPlant(np.zeros(3), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"B must have shape \(3, \*\)"):
        LinearPlant(np.zeros((3, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"C must have shape \(\*, 3\)"):
        LinearPlant(np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="A must be finite"):
        LinearPlant([[np.nan]], [[1.0]])
    with pytest.raises(ValueError, match=r"n_position must be in \[0, 1\]"):
        LinearPlant(np.zeros((3, 3)), np.zeros((3, 1)), n_position=2)


# ---------------------------------------------------------------- double integrator


@pytest.mark.parametrize("dim", [1, 3])
def test_double_integrator_is_qdd_equals_u(dim):
    plant = double_integrator(dim)
    assert (plant.nx, plant.nu, plant.ny, plant.n_position) == (2 * dim, dim, dim, dim)
    rng = np.random.default_rng(dim)
    q, qd, u = rng.normal(size=(3, dim))
    np.testing.assert_allclose(plant.dynamics(np.concatenate([q, qd]), u), np.r_[qd, u])
    np.testing.assert_allclose(plant.output(np.concatenate([q, qd])), q)


@pytest.mark.parametrize("dim", [0, -1, 1.5])
def test_double_integrator_rejects_non_positive_dimensions(dim):
    with pytest.raises(ValueError, match="dim must be a positive integer"):
        double_integrator(dim)


def test_double_integrator_is_in_the_registry():
    assert get("double_integrator", dim=2).nx == 4


# ---------------------------------------------------------------- telescopic arm

REST = 0.3


def newton_telescopic(x, u, b=10.0, k=10.0, tau=0.04):
    """x' of the telescopic arm from Newton's law on two unit point masses.

    E at q1 and H at q1 + q2 on a line; actuator 1 joins base and E (length q1),
    2 joins E and H (q2), 3 joins base and H (q1 + q2). An actuator of force f
    (positive: extending) pushes its two ends apart: +f on the outer point and
    -f on the inner one (the base absorbs its share).
    """
    q1, q2, qd1, qd2 = x[:4]
    activations = x[4:7]
    e, h = q1, q1 + q2  # positions of the two masses
    ed, hd = qd1, qd1 + qd2
    lengths = np.array([e - 0.0, h - e, h - 0.0])
    speeds = np.array([ed, hd - ed, hd])
    f = activations - b * speeds - k * (lengths - REST)
    force_e = f[0] - f[1]  # actuator 1 pushes E out, actuator 2 pushes E back
    force_h = f[1] + f[2]
    edd, hdd = force_e / 1.0, force_h / 1.0
    qdd1, qdd2 = edd, hdd - edd
    activation_rate = (u - activations) / tau
    return np.concatenate([[qd1, qd2, qdd1, qdd2], activation_rate, [0.0, 0.0]])


def test_telescopic_arm_matches_an_independent_newton_derivation():
    plant = telescopic_arm()
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = rng.normal(size=9)
        x[7] = 1.0  # the constant state that carries the rest length
        u = rng.normal(size=3)
        np.testing.assert_allclose(
            plant.dynamics(x, u), newton_telescopic(x, u), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(plant.output(x), [x[0] + x[1]], rtol=1e-15)


def test_telescopic_arm_parameters_enter_as_documented():
    plant = telescopic_arm(damping=3.0, stiffness=7.0, tau=0.05)
    rng = np.random.default_rng(6)
    x, u = rng.normal(size=9), rng.normal(size=3)
    x[7] = 1.0
    np.testing.assert_allclose(
        plant.dynamics(x, u), newton_telescopic(x, u, b=3.0, k=7.0, tau=0.05), atol=1e-12
    )


def test_telescopic_arm_spring_equilibrium_balances_the_actuators():
    """u = a = 0, qd = 0: solving qdd = 0 gives f1 = f2 and f2 + f3 = 0, q1 = q2 = 0.2 m."""
    A = np.asarray(telescopic_arm().A)
    # qdd rows (2, 3) restricted to q = (x0, x1) with the constant x7 = 1.
    q = np.linalg.solve(A[2:4, 0:2], -A[2:4, 7])
    k = 10.0
    f = -k * (np.array([q[0], q[1], q[0] + q[1]]) - REST)
    assert f[0] == pytest.approx(f[1], abs=1e-12)
    assert f[1] + f[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(q, [0.2, 0.2], atol=1e-12)
    x = np.zeros(9)
    x[[0, 1, 7]] = q[0], q[1], 1.0
    np.testing.assert_allclose(A @ x, 0.0, atol=1e-12)


def test_telescopic_arm_settles_at_the_spring_equilibrium():
    plant = telescopic_arm()
    A = np.asarray(plant.A)
    # The moving part (q, qd, a) is stable; the two constant states have zero rate.
    assert np.linalg.eigvals(A[:7, :7]).real.max() < 0
    x0 = np.zeros(9)
    x0[[0, 1, 7, 8]] = 0.5, 0.1, 1.0, 0.4
    traj = simulate(plant, ConstantControl(jnp.zeros(3)), x0, Task.reach([0.0], 1.0), 0.01, 600)
    np.testing.assert_allclose(traj.states[-1], expm(6.0 * A) @ x0, atol=1e-8)
    np.testing.assert_allclose(traj.states[:, 7:], np.tile([1.0, 0.4], (601, 1)), rtol=0)
    np.testing.assert_allclose((expm(100.0 * A) @ x0)[:2], [0.2, 0.2], atol=1e-10)


def test_telescopic_arm_energy_balance():
    """d/dt [(Ed^2 + Hd^2) / 2 + k sum_i (q_i - rest)^2 / 2] = sum_i (a_i - b qd_i) qd_i:
    the actuators' active and damping power (the springs conserve energy), which tests
    the force signs without writing Newton's law."""
    b, k = 3.0, 7.0
    plant = telescopic_arm(damping=b, stiffness=k)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.normal(size=9)
        x[7] = 1.0
        xd = np.asarray(plant.dynamics(x, rng.normal(size=3)))
        q1, q2, qd1, qd2 = x[:4]
        qdd1, qdd2 = xd[2:4]
        lengths = np.array([q1, q2, q1 + q2]) - REST
        speeds = np.array([qd1, qd2, qd1 + qd2])
        energy_rate = qd1 * qdd1 + (qd1 + qd2) * (qdd1 + qdd2) + k * lengths @ speeds
        power = (x[4:7] - b * speeds) @ speeds
        # round-off of sums of terms of order 1e2 (|A| |x| with k, b, 1/tau of order 10)
        assert energy_rate == pytest.approx(power, abs=1e3 * np.finfo(float).eps * 1e2)


def test_telescopic_co_contraction_moves_nothing_and_the_equilibrium_is_at_rest():
    """Activations along (1, 1, -1) exert no net force on E or H; the documented
    equilibrium q1 = q2 = 2 rest / 3 has zero rate, and a target there is the hand."""
    plant = telescopic_arm()
    x = np.zeros(9)
    x[4:7] = TELESCOPIC_CO_CONTRACTION
    np.testing.assert_allclose(np.asarray(plant.drift(x))[:4], 0.0, atol=1e-14)
    rest = telescopic_equilibrium(REST, target=0.9)
    np.testing.assert_allclose(rest[:2], [0.2, 0.2], rtol=1e-15)
    np.testing.assert_allclose(np.asarray(plant.A) @ rest, 0.0, atol=1e-13)
    x_hand = telescopic_equilibrium(REST)
    assert TELESCOPIC_TRACKING_ERROR @ x_hand == pytest.approx(0.0, abs=1e-15)


def test_telescopic_arm_is_a_registered_linear_plant():
    plant = get("telescopic_arm")
    assert isinstance(plant, LinearPlant)
    assert (plant.nx, plant.nu, plant.ny, plant.n_position) == (9, 3, 1, 2)


# ---------------------------------------------------------------- kinematic plant


def test_kinematic_plant_output_is_the_chains_forward_kinematics():
    chain = nori_frezza_arm()
    plant = KinematicPlant(chain)
    assert (plant.nx, plant.nu, plant.ny, plant.n_position) == (2, 2, 2, 0)
    q = np.array([0.4, 1.1])
    l1, l2 = 0.33, 0.34
    hand = [l1 * np.cos(q[0]) + l2 * np.cos(q.sum()), l1 * np.sin(q[0]) + l2 * np.sin(q.sum())]
    np.testing.assert_allclose(plant.output(q), hand, rtol=1e-14)
    np.testing.assert_array_equal(plant.dynamics(q, jnp.array([0.3, -0.2])), [0.3, -0.2])
    np.testing.assert_array_equal(plant.drift(q), [0.0, 0.0])
    np.testing.assert_array_equal(plant.control_matrix(q), np.eye(2))


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kinematic_plant_integrates_a_constant_joint_velocity_exactly(integrator):
    plant = KinematicPlant(nori_frezza_arm())
    u, q0, dt, steps = np.array([0.7, -1.3]), np.array([0.2, 0.9]), 0.01, 50
    traj = simulate(
        plant,
        ConstantControl(jnp.asarray(u)),
        q0,
        Task.reach([0.3, 0.3], 1.0),
        dt,
        steps,
        integrator=integrator,
    )
    expected = q0 + u * traj.times[:, None]
    np.testing.assert_allclose(traj.states, expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(traj.states[-1], q0 + u * dt * steps, atol=1e-13)
    np.testing.assert_allclose(traj.outputs, jax.vmap(plant.output)(traj.states), atol=1e-15)
