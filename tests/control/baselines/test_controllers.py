"""Computed torque along minimum-jerk references, and joint PD with gravity compensation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import fsolve

import reachkit  # noqa: F401  (enables float64)
from reachkit.control import ComputedTorque, JointPD
from reachkit.plants import get
from reachkit.plants.chain import Chain
from reachkit.sim import simulate
from reachkit.task import Task

# ---------------------------------------------------------------- the Nori-Frezza arm

ARM = get("nori_frezza_arm")
L1, L2 = 0.33, 0.34  # m
Q0 = np.array([0.3, 1.5])
X0 = np.concatenate([Q0, np.zeros(2)])
T = 0.5  # s, movement time
DT, STEPS = 0.002, 450  # 0.9 s; every computed-torque rollout below has this length
SETTLED = round((T + 0.1) / DT)  # index of t = T + 0.1 s


def hand(q):
    """Hand position (x, y) [m] of the planar 2-link arm, for q of shape (..., 2)."""
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([L1 * np.cos(q1) + L2 * np.cos(q12), L1 * np.sin(q1) + L2 * np.sin(q12)], -1)


def hand_velocity(q, qd):
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    xd = -(L1 * s1 + L2 * s12) * qd[..., 0] - L2 * s12 * qd[..., 1]
    yd = (L1 * c1 + L2 * c12) * qd[..., 0] + L2 * c12 * qd[..., 1]
    return np.stack([xd, yd], -1)


Y0 = hand(Q0)
CT = ComputedTorque(ARM)


def rollout(task):
    traj = simulate(ARM, CT, X0, task, DT, STEPS)
    states = np.asarray(traj.states)
    assert bool(traj.all_finite)
    return traj, states[:, :2], states[:, 2:]


@pytest.mark.slow
def test_outputs_are_the_hand_position():
    traj, q, _ = rollout(Task.reach(Y0 + np.array([0.1, 0.05]), T))
    np.testing.assert_allclose(traj.outputs, hand(q), atol=1e-14)


def test_reaches_a_fixed_target_on_a_straight_minimum_jerk_path():
    displacement = np.array([0.12, -0.08])  # m
    target = Y0 + displacement
    traj, q, qd = rollout(Task.reach(target, T))
    y = hand(q)
    # On target from T + 0.1 s on.
    assert np.linalg.norm(y[SETTLED:] - target, axis=1).max() < 1e-4
    # Straight: the largest distance from the segment is < 1e-3 of its length.
    length = np.linalg.norm(displacement)
    unit = displacement / length
    offsets = y - Y0
    perpendicular = offsets - np.outer(offsets @ unit, unit)
    assert np.linalg.norm(perpendicular, axis=1).max() < 1e-3 * length
    # Tracking error against the closed-form minimum-jerk path.
    s = np.clip(np.asarray(traj.times) / T, 0.0, 1.0)
    path = Y0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, displacement)
    # The control is held over each step: the hand lags the reference by O(dt).
    tracking = np.linalg.norm(y - path, axis=1).max()
    assert tracking < 1e-4
    # Speed profile: 30 D s^2 (1 - s)^2 / T, the Flash-Hogan bell.
    speed = np.linalg.norm(hand_velocity(q, qd), axis=1)
    bell = 30 * length * s**2 * (1 - s) ** 2 / T
    peak = 1.875 * length / T
    assert np.abs(speed - bell).max() < 5e-3 * peak  # the same O(dt) lag in velocity
    assert np.argmax(speed) == pytest.approx(round(T / 2 / DT), abs=1)


@pytest.mark.slow
def test_follows_a_jump_and_ends_at_the_second_target():
    first, second = Y0 + np.array([0.1, 0.1]), Y0 + np.array([-0.05, 0.15])
    # The jump at T/2: the first reach is at peak speed, with zero acceleration.
    task = Task.jumps([first, second], [0.0, 0.25], T)
    traj, q, _ = rollout(task)
    y = hand(q)
    settled = round((0.25 + T + 0.1) / DT)
    assert np.linalg.norm(y[settled:] - second, axis=1).max() < 1e-4
    np.testing.assert_array_equal(traj.targets[-1], second)
    # Before the jump it was heading for the first target along the straight line.
    before = y[round(0.25 / DT)] - Y0
    direction = (first - Y0) / np.linalg.norm(first - Y0)
    assert np.linalg.norm(before - (before @ direction) * direction) < 1e-4
    # The path stays inside the region spanned by its three way points (no overshoot).
    assert np.linalg.norm(y - second, axis=1).max() <= np.linalg.norm(Y0 - second) + 1e-4


def test_follows_a_jump_during_acceleration_without_overshoot():
    first, second = Y0 + np.array([0.1, 0.1]), Y0 + np.array([-0.05, 0.15])
    traj, q, _ = rollout(Task.jumps([first, second], [0.0, 0.125], T))
    y = hand(q)
    far = max(np.linalg.norm(Y0 - second), np.linalg.norm(first - second))
    assert np.linalg.norm(y - second, axis=1).max() <= far + 1e-3
    assert np.linalg.norm(y[round((0.125 + T + 0.1) / DT) :] - second, axis=1).max() < 1e-4


def test_tracks_a_moving_target():
    start, velocity = Y0 + np.array([0.05, 0.0]), np.array([0.1, 0.05])  # m, m/s
    task = Task.moving(start, velocity, T)
    traj, q, qd = rollout(task)
    y = hand(q)
    moving = start + np.outer(np.asarray(traj.times), velocity)
    error = np.linalg.norm(y - moving, axis=1)
    assert error[SETTLED:].max() < 1e-4
    # It moves with the target, too.
    np.testing.assert_allclose(hand_velocity(q[-1], qd[-1]), velocity, atol=1e-3)


def test_reaches_a_joint_space_target_along_a_minimum_jerk_joint_path():
    q_target = np.array([0.8, 1.0])
    traj, q, qd = rollout(Task.reach(q_target, T, space="joint"))
    distance = np.abs(q_target - Q0).max()  # 0.5 rad
    assert np.abs(q[SETTLED:] - q_target).max() < 5e-4 * distance
    assert np.abs(q[-1] - q_target).max() < 1e-5
    assert np.abs(qd[-1]).max() < 1e-4
    s = np.clip(np.asarray(traj.times) / T, 0.0, 1.0)
    path = Q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, q_target - Q0)
    assert np.abs(q - path).max() < 1e-3 * distance


def test_computed_torque_rejects_a_wrong_target_dimension():
    x0 = jnp.asarray(X0)
    with pytest.raises(ValueError, match="output-space task for nori_frezza_arm needs targets"):
        CT.init(x0, Task.reach([0.1, 0.2, 0.3], T))
    with pytest.raises(ValueError, match="joint-space task .* dimension 2, got 3"):
        CT.init(x0, Task.reach([0.1, 0.2, 0.3], T, space="joint"))
    # Through simulate, the joint-space dimension is the controller's check.
    with pytest.raises(ValueError, match="joint-space task .* dimension 2, got 3"):
        simulate(ARM, CT, X0, Task.reach([0.1, 0.2, 0.3], T, space="joint"), DT, STEPS)


# ---------------------------------------------------------------- joint PD with gravity

G = 9.81
M1, M2, LINK1, LINK2, C1, C2, I1, I2 = 2.0, 1.5, 0.4, 0.35, 0.2, 0.15, 0.03, 0.02


def vertical_arm(gravity):
    """A 2-link arm in the vertical x-y plane; gravity along -y; q = 0 is horizontal."""
    return Chain(
        ("revolute", "revolute"),
        [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
        np.tile(np.eye(3), (2, 1, 1)),
        [[0.0, 0.0, 0.0], [LINK1, 0.0, 0.0]],
        [M1, M2],
        [[C1, 0.0, 0.0], [C2, 0.0, 0.0]],
        [np.eye(3) * I1, np.eye(3) * I2],
        tip_translation=[LINK2, 0.0, 0.0],
        gravity_vector=(0.0, -gravity, 0.0),
        task_axes=(0, 1),
        name="vertical arm",
    )


def gravity_torque(q):
    """g(q) [N m] of the vertical arm, closed form."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(M1 * C1 + M2 * LINK1) * G * c1 + M2 * C2 * G * c12, M2 * C2 * G * c12])


VERTICAL = vertical_arm(G)
KP, KD = 50.0, 5.0  # N m / rad, N m s / rad (stable with held control at PD_DT)
Q_STAR = np.array([0.5, -0.3])
PD_TASK = Task.reach(Q_STAR, 1.0, space="joint")
PD_DT, PD_STEPS = 0.002, 2000  # 4 s


def pd_final_state(model):
    controller = JointPD(model, kp=KP, kd=KD)
    # Euler: the equilibrium f(x*) = 0 is the same for every integrator.
    traj = simulate(VERTICAL, controller, np.zeros(4), PD_TASK, PD_DT, PD_STEPS, integrator="euler")
    return np.asarray(traj.states[-1])


def test_the_vertical_arms_gravity_torque_is_the_closed_form():
    qs = np.array([[0.0, 0.0], [0.4, -1.1], [-2.0, 0.7]])
    got = jax.jit(jax.vmap(lambda q: VERTICAL.gravity(q)))(jnp.asarray(qs))
    np.testing.assert_allclose(got, [gravity_torque(q) for q in qs], rtol=1e-12, atol=1e-12)


def test_pd_with_gravity_compensation_converges_to_the_target():
    final = pd_final_state(VERTICAL)
    np.testing.assert_allclose(final[:2], Q_STAR, atol=1e-6)
    np.testing.assert_allclose(final[2:], 0.0, atol=1e-5)


def test_pd_without_gravity_compensation_settles_at_the_gravity_offset():
    # The controller's model has no gravity: it compensates nothing (same compiled rollout
    # as the compensated case; JointPD(..., gravity_compensation=False) is the same law).
    final = pd_final_state(vertical_arm(0.0))
    q = final[:2]
    np.testing.assert_allclose(KP * (Q_STAR - q), gravity_torque(q), atol=1e-5)
    equilibrium = fsolve(lambda q: KP * (Q_STAR - q) - gravity_torque(q), Q_STAR)
    np.testing.assert_allclose(q, equilibrium, atol=1e-7)
    assert np.abs(q - Q_STAR).min() > 0.01  # a real offset, about Kp^-1 g(q)
    np.testing.assert_allclose(Q_STAR - q, gravity_torque(Q_STAR) / KP, rtol=0.2)


def test_pd_without_gravity_compensation_flag_is_the_same_law():
    x = np.array([0.2, -0.4, 0.3, 0.1])

    def torque(gravity_compensation):
        pd = JointPD(VERTICAL, kp=KP, kd=KD, gravity_compensation=gravity_compensation)
        step = jax.jit(lambda x: pd.step(pd.init(x, PD_TASK), x, 0.0)[0])
        return np.asarray(step(jnp.asarray(x)))

    expected = KP * (Q_STAR - x[:2]) - KD * x[2:]
    np.testing.assert_allclose(torque(False), expected, rtol=1e-14)
    np.testing.assert_allclose(torque(True), expected + gravity_torque(x[:2]), rtol=1e-12)


def test_pd_gains_broadcast_per_joint():
    pd = JointPD(VERTICAL, kp=[10.0, 20.0], kd=3.0)
    np.testing.assert_array_equal(pd.kp, [10.0, 20.0])
    np.testing.assert_array_equal(pd.kd, [3.0, 3.0])


def test_joint_pd_rejects_an_output_space_task():
    pd = JointPD(VERTICAL)
    with pytest.raises(ValueError, match="JointPD needs a joint-space task with 2 coordinates"):
        pd.init(jnp.zeros(4), Task.reach([0.1, 0.2], 1.0))
    with pytest.raises(ValueError, match="JointPD needs a joint-space task with 2 coordinates"):
        pd.init(jnp.zeros(4), Task.reach([0.1, 0.2, 0.3], 1.0, space="joint"))


def test_joint_pd_is_a_pytree_that_jax_jit_accepts():
    pd = JointPD(VERTICAL, kp=KP, kd=KD)
    x = jnp.array([0.2, -0.4, 0.3, 0.1])
    tau = jax.jit(lambda pd, x: pd.step(pd.init(x, PD_TASK), x, 0.0)[0])(pd, x)
    assert tau.shape == (2,)
