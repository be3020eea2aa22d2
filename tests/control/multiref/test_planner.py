"""Online use of the multi-referential controller (Hersch-Billard sections 3.9, 4).

`MultirefPlanner` at 20 Hz in a cascade over a 1 kHz PD position loop on the
hoap2 arm's rigid-body model: the tracker receives the controller's own
trajectory sampled every `steps_per_command` steps, linearly interpolated; the
arm reaches. `interpolate` in closed form. `CommandStream`: one compilation, the
three default inputs of section 3.9, validation.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control import Cascade, JointPDTracker, MultiRate
from reachkit.control.compose import CommandSegment, LinearInterpolation, interpolate
from reachkit.control.multiref import analytic_manifold
from reachkit.control.multiref.controller import MultiReferential
from reachkit.control.multiref.planner import CommandStream, MultirefPlanner
from reachkit.plants import get
from reachkit.sim import simulate
from reachkit.task import Task

ARM = get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
# Eager chain kinematics dispatch op by op (seconds a call on a busy machine): jit them.
_FK = jax.jit(lambda q: ARM.fk(q))
_GRAVITY = jax.jit(jax.vmap(lambda q: ARM.gravity(q)))


def output(theta):
    return np.asarray(_FK(jnp.asarray(theta)))


CONTROLLER = MultiReferential(analytic_manifold(ARM), gamma=0.05)
PLANNER = MultirefPlanner(CONTROLLER)  # 50 ms, 7 steps per command
DT, EVERY = 1e-3, 50  # s, plant steps per command: 20 Hz over 1 kHz
COMMANDS = 60  # 3 s: 420 controller steps
K = PLANNER.steps_per_command
# Start and target away from the gimbal configuration SAA = -90 deg, where the
# arm's mass matrix is singular (plants/models.py).
Q0 = LOWER + np.array([0.4, 0.75, 0.5, 0.5]) * (UPPER - LOWER)
X_TARGET = output(LOWER + np.array([0.55, 0.7, 0.6, 0.4]) * (UPPER - LOWER))


@eqx.filter_jit
def rollout(controller, state, x_targets):
    return controller.rollout(state, x_targets)


@pytest.fixture(scope="module")
def trajectory():
    """The controller's own trajectory theta_0, theta_1, ... (COMMANDS K + 1, 4)."""
    state = eqx.filter_jit(lambda c: c.init(Q0, X_TARGET))(CONTROLLER)
    states = rollout(CONTROLLER, state, jnp.broadcast_to(jnp.asarray(X_TARGET), (COMMANDS * K, 3)))
    return np.concatenate([Q0[None], np.asarray(states.theta)])


@pytest.fixture(scope="module")
def cascade():
    """The seed's loop: the planner every 50 plant steps, its commands interpolated to
    a PD loop with gravity compensation, on the arm's rigid-body model (RK4, 1 ms).
    Gains per joint kp = M_ii(q0) w^2, kd = 2 M_ii(q0) w, w = 30 rad/s: the closed
    loop's frequencies stay below 60 rad/s (w dt << 1 for RK4)."""
    diagonal = np.diag(np.asarray(jax.jit(lambda q: ARM.mass_matrix(q))(jnp.asarray(Q0))))
    w = 30.0
    tracker = JointPDTracker(ARM, kp=diagonal * w**2, kd=2 * diagonal * w)
    controller = Cascade(MultiRate(PLANNER, every=EVERY), LinearInterpolation(tracker))
    x0 = np.concatenate([Q0, np.zeros(4)])
    traj = simulate(ARM, controller, x0, Task.reach(X_TARGET, 1.0), DT, COMMANDS * EVERY)
    return tracker, traj


@pytest.mark.slow
def test_the_tracker_receives_the_interpolated_controller_trajectory(trajectory, cascade):
    """At plant step i (t = i dt, command j = i // 50, s = (i mod 50) / 50) the PD loop
    tracks q_d = c_j + s (c_{j+1} - c_j), qd_d = (c_{j+1} - c_j) / 50 ms, with c_j the
    controller's theta after j K steps (feedback=False): its torque is
    kp (q_d - q) + kd (qd_d - qd) + g(q) at the simulated state."""
    tracker, traj = cascade
    commands = trajectory[::K]  # c_0 = q0, c_1, ..., c_COMMANDS
    i = np.arange(COMMANDS * EVERY)
    j, s = i // EVERY, (i % EVERY) / EVERY
    q_d = commands[j] + s[:, None] * (commands[j + 1] - commands[j])
    qd_d = (commands[j + 1] - commands[j]) / PLANNER.command_period
    states = np.asarray(traj.states[:-1])
    q, qd = states[:, :4], states[:, 4:]
    gravity = np.asarray(_GRAVITY(jnp.asarray(q)))
    kp, kd = np.asarray(tracker.kp), np.asarray(tracker.kd)
    expected = kp * (q_d - q) + kd * (qd_d - qd) + gravity
    # Round-off: the commands agree to 1e-12 rad (two compilations of the same
    # steps), times kp < 3 N m / rad and kd / 50 ms < 0.2 N m / rad: 1e-11 N m.
    np.testing.assert_allclose(np.asarray(traj.controls), expected, rtol=0, atol=1e-11)


def test_the_arm_reaches_the_target(trajectory, cascade):
    _, traj = cascade
    assert bool(traj.all_finite)
    # The kinematic controller is within 0.959^420 of its 0.2 m start distance
    # (< 1e-8 m); the PD loop (time constant 1 / w = 33 ms) has settled on the last
    # command within the 3 s: the hand is on target to 1 mm.
    hand = output(np.asarray(traj.states[-1, :4]))
    assert np.linalg.norm(hand - X_TARGET) < 1e-3
    assert np.linalg.norm(output(trajectory[-1]) - X_TARGET) < 1e-8
    assert np.linalg.norm(output(Q0) - X_TARGET) > 0.05  # it moved


def test_interpolate_is_the_segment_and_holds_after_the_period():
    start, end = jnp.array([0.1, -0.2]), jnp.array([0.4, 0.3])
    segment = CommandSegment(start, end, jnp.asarray(0.2), jnp.asarray(0.05))
    slope = (np.asarray(end) - np.asarray(start)) / 0.05
    for t in (0.2, 0.21, 0.2375, 0.2499):
        reference = interpolate(segment, jnp.asarray(t))
        expected = np.asarray(start) + (t - 0.2) * slope
        np.testing.assert_allclose(reference.position, expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(reference.velocity, slope, rtol=1e-14)
        np.testing.assert_array_equal(reference.acceleration, np.zeros(2))
    # (t = 0.25 itself is the next segment's start: (0.25 - 0.2) / 0.05 rounds below 1.)
    for t in (0.2501, 0.3, 1.0):
        reference = interpolate(segment, jnp.asarray(t))
        np.testing.assert_allclose(reference.position, end, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(reference.velocity, np.zeros(2))


# ------------------------------------------------------------ CommandStream

MEASURED = np.concatenate([Q0, np.zeros(4)])


@pytest.mark.slow
def test_stream_compiles_once_and_the_last_target_goes_on(trajectory):
    """default "last": losing the target changes nothing (the commands are the
    controller's trajectory every K steps); switching None <-> target does not
    recompile."""
    stream = CommandStream(PLANNER, MEASURED, X_TARGET, default_input="last")
    for j in range(1, 13):
        target = X_TARGET if j % 3 else None
        command = stream.update(MEASURED, target)
        np.testing.assert_allclose(command, trajectory[j * K], rtol=0, atol=1e-12, err_msg=str(j))
    assert stream.compilations == 1


@pytest.mark.slow
def test_stream_current_holds_the_hand_where_the_target_was_lost():
    """default "current": each update aims at K(theta) of the last command, so the
    commands brake and come to rest; the hand stops short of the lost target."""
    stream = CommandStream(PLANNER, MEASURED, X_TARGET, default_input="current")
    for _ in range(4):
        command = stream.update(MEASURED, X_TARGET)
    at_loss = output(command)
    commands = [command]
    for _ in range(80):
        previous = commands[-1]
        commands.append(stream.update(MEASURED, None))
        np.testing.assert_allclose(stream.state.x_target, output(previous), rtol=0, atol=1e-15)
    commands = np.asarray(commands)
    assert np.abs(commands[-1] - commands[-2]).max() < 1e-9  # at rest
    left = np.linalg.norm(at_loss - X_TARGET)
    assert np.linalg.norm(output(commands[-1]) - X_TARGET) > 0.5 * left
    assert stream.compilations == 1


@pytest.mark.slow
def test_stream_rest_reaches_the_rest_hand_position():
    stream = CommandStream(PLANNER, MEASURED, X_TARGET, default_input="rest")
    for _ in range(100):  # 700 steps
        command = stream.update(MEASURED)
    rest_hand = output(CONTROLLER.rest)
    np.testing.assert_allclose(stream.state.x_target, rest_hand, rtol=0, atol=1e-15)
    # 0.959^700 of the start distance, plus round-off: 1e-9 m.
    assert np.linalg.norm(output(command) - rest_hand) < 1e-9
    assert stream.compilations == 1


def test_validation():
    with pytest.raises(TypeError, match="MultirefPlanner"):
        CommandStream(CONTROLLER, MEASURED, X_TARGET)
    with pytest.raises(ValueError, match="default_input"):
        CommandStream(PLANNER, MEASURED, X_TARGET, default_input="home")
    with pytest.raises(ValueError, match="measured_state"):
        CommandStream(PLANNER, Q0, X_TARGET)
    with pytest.raises(ValueError, match="target0"):
        CommandStream(PLANNER, MEASURED, X_TARGET[:2])
    with pytest.raises(ValueError, match="steps_per_command"):
        MultirefPlanner(CONTROLLER, steps_per_command=0)
    with pytest.raises(ValueError, match="command_period"):
        MultirefPlanner(CONTROLLER, command_period=0.0)
    with pytest.raises(ValueError, match="output-space task"):
        PLANNER.init(MEASURED, Task.reach(Q0, 1.0, space="joint"))
    stream = CommandStream(PLANNER, MEASURED, X_TARGET)
    with pytest.raises(ValueError, match="measured_state"):
        stream.update(MEASURED[:4], X_TARGET)
    with pytest.raises(ValueError, match="target"):
        stream.update(MEASURED, np.zeros(4))
    with pytest.raises(ValueError, match="target"):
        stream.update(MEASURED, np.full(3, np.nan))
    assert stream.compilations == 0
