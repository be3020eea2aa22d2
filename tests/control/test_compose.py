"""Controller composition: cascades, multi-rate loops and the Todorov-Li-Pan hierarchy.

Every composed controller is checked against the same law written another way:
the cascade of a minimum-jerk reference and a computed-torque tracker against
`ComputedTorque`, the multi-rate loop against a hand-written pair of nested
`lax.scan`s (the outer level every k steps, the inner level every step) and
against its call schedule in closed form, the hierarchy against the law written
directly and against the closed-form solution of its linear closed loop.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from reachkit.control import (
    AbstractController,
    AbstractLowLevel,
    AbstractOuterController,
    Cascade,
    ComputedTorque,
    ComputedTorqueTracker,
    InverseDynamicsLowLevel,
    JointPD,
    JointPDTracker,
    MinimumJerkReference,
    MotionReference,
    MultiRate,
    hierarchy,
)
from reachkit.plants import double_integrator, get, planar_family
from reachkit.sim import rk4_step, simulate
from reachkit.task import Task

EPS = np.finfo(float).eps

ARM = get("nori_frezza_arm")
Q0 = np.array([0.3, 1.5])  # rad
X0 = np.concatenate([Q0, np.zeros(2)])
T = 0.3  # s, movement time
DT, STEPS = 0.002, 260  # 0.52 s: both targets reached


def hand(q):
    return np.asarray(ARM.output(jnp.concatenate([jnp.asarray(q), jnp.zeros(2)])))


Y0 = hand(Q0)
TASKS = {
    # A jump at T/2 re-plans from the current reference.
    "output": Task.jumps([Y0 + np.array([0.1, 0.05]), Y0 + np.array([-0.05, 0.1])], [0.0, 0.15], T),
    "joint": Task.reach(Q0 + np.array([0.4, -0.3]), T, space="joint"),
}


# ---------------------------------------------------------------- cascade = ComputedTorque


CASCADE = Cascade(MinimumJerkReference(ARM), ComputedTorqueTracker(ARM, kp=300.0, kd=35.0))
DIRECT = ComputedTorque(ARM, kp=300.0, kd=35.0)


@pytest.mark.parametrize(
    "space",
    [pytest.param("output", marks=pytest.mark.slow), "joint"],  # output: 13 s
)
def test_minimum_jerk_into_computed_torque_is_computed_torque(space, close):
    task = TASKS[space]
    controllers = {"cascade": CASCADE}
    if space == "output":  # MultiRate(outer, 1) is the outer level itself
        controllers["every step"] = Cascade(MultiRate(CASCADE.outer, 1), CASCADE.inner)
    direct = simulate(ARM, DIRECT, X0, task, DT, STEPS)
    for name, controller in controllers.items():
        ours = simulate(ARM, controller, X0, task, DT, STEPS)
        # The same operations in the same order: equal to round-off (here to the bit).
        close(f"{name}: states", ours.states, direct.states, rtol=10 * EPS)
        close(f"{name}: controls", ours.controls, direct.controls, rtol=10 * EPS)
    # And the reach happened: on target (re-planned after the jump) at the end.
    assert bool(direct.all_finite)
    final = direct.outputs[-1] if space == "output" else direct.states[-1, :2]
    np.testing.assert_allclose(final, task.targets[-1], atol=1e-4)


@pytest.mark.parametrize("space", ["output", "joint"])
def test_composition_adds_no_operation(space):
    """One step of the cascade traces to ComputedTorque's operations, one for one."""
    x, task = jnp.asarray(X0), TASKS[space]

    def step_jaxpr(controller):
        state = controller.init(x, task)
        return str(jax.make_jaxpr(lambda s, x, t: controller.step(s, x, t)[0])(state, x, 0.1))

    assert step_jaxpr(CASCADE) == step_jaxpr(DIRECT)


def test_joint_pd_is_the_tracker_toward_the_target_at_rest(random_chain):
    chain = random_chain(np.random.default_rng(1), ("revolute", "prismatic", "revolute"))
    rng = np.random.default_rng(2)
    x = jnp.asarray(rng.normal(size=6))
    q_star, qd_ref = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
    kp, kd = jnp.array([30.0, 50.0, 20.0]), 4.0
    pd = JointPD(chain, kp=kp, kd=kd)
    tracker = JointPDTracker(chain, kp=kp, kd=kd)

    @jax.jit
    def torques(x, q_star, qd_ref):
        tau_pd, _ = pd.step(pd.init(x, Task.reach(q_star, 1.0, space="joint")), x, 0.3)
        at_rest = MotionReference(q_star, jnp.zeros(3), jnp.zeros(3))
        # Along a moving reference the reference's acceleration is not used.
        moving = MotionReference(q_star, qd_ref, jnp.full(3, 1e3))
        return (
            tau_pd,
            tracker.track(None, x, 0.3, at_rest)[0],
            tracker.track(None, x, 0.3, moving)[0],
        )

    tau_pd, tau_at_rest, tau = torques(x, q_star, qd_ref)
    np.testing.assert_array_equal(tau_pd, tau_at_rest)
    # Kp (q_d - q) + Kd (qd_d - qd) + g(q).
    expected = kp * (q_star - x[:3]) + kd * (qd_ref - x[3:]) + chain.gravity(x[:3])
    np.testing.assert_allclose(tau, expected, rtol=1e-14)


# ---------------------------------------------------------------- multi-rate

LINE = double_integrator(2)  # y'' = u in 2-D, a pass-through low level u = v


class PassThrough(AbstractLowLevel):
    """The trivial low level: task parameters y = x, control u = v."""

    nx: int = eqx.field(static=True)

    @property
    def nv(self) -> int:
        return self.nx // 2

    def task_parameters(self, x):
        return x

    def control(self, v, x):
        return v


class Clock(AbstractOuterController):
    """v = [t, number of calls so far, this one included]: the call schedule."""

    def init(self, y0, task):
        return jnp.zeros(())

    def reference(self, state, y, t):
        calls = state + 1
        return jnp.stack([t, calls]), calls


@pytest.mark.parametrize("every", [1, 4])
def test_multi_rate_calls_the_outer_level_every_k_steps_and_holds(every):
    dt, steps = 0.01, 13
    controller = hierarchy(MultiRate(Clock(), every), PassThrough(LINE.nx))
    traj = simulate(LINE, controller, np.zeros(4), Task.reach([0.0, 0.0], 1.0), dt, steps)
    n = np.arange(steps)
    last_update = n - n % every
    # Called at steps 0, k, 2k, ... (times k j dt), once each, and held in between.
    np.testing.assert_array_equal(traj.controls[:, 0], last_update * dt)
    np.testing.assert_array_equal(traj.controls[:, 1], last_update // every + 1)


class JointVITE(AbstractOuterController):
    """A joint-space VITE, r'' = alpha (-r' + beta (q_T - r)) (Hersch-Billard eq. (3)),
    integrated by semi-implicit Euler with its own step `period` [s]: the reference
    (r, r', r'') of its state before the step."""

    period: float
    alpha: float = 20.0  # 1/s
    beta: float = 10.0  # 1/s

    def init(self, y0, task):
        q0 = y0[: task.dim]
        return q0, jnp.zeros_like(q0), task

    def reference(self, state, y, t):
        r, rd, task = state
        rdd = self.alpha * (-rd + self.beta * (task.target_at(t) - r))
        rd_next = rd + self.period * rdd
        r_next = r + self.period * rd_next
        return MotionReference(r, rd, rdd), (r_next, rd_next, task)


def hand_written_multi_rate(plant, outer, inner, x0, task, dt, every, updates):
    """The multi-rate loop written out: `updates` outer steps, each followed by
    `every` inner steps of RK4 with the control held, (updates * every + 1, nx)."""

    def plant_step(carry, n):
        x, inner_state, reference = carry
        t = n * dt
        u, inner_state = inner.track(inner_state, x, t, reference)
        x = rk4_step(lambda x, t: plant.dynamics(x, u), x, t, dt)
        return (x, inner_state, reference), x

    def outer_step(carry, j):
        x, outer_state, inner_state = carry
        reference, outer_state = outer.reference(outer_state, x, j * every * dt)
        steps = j * every + jnp.arange(every)
        (x, inner_state, _), states = jax.lax.scan(plant_step, (x, inner_state, reference), steps)
        return (x, outer_state, inner_state), states

    carry = (x0, outer.init(x0, task), inner.init(x0, task))
    _, states = jax.lax.scan(outer_step, carry, jnp.arange(updates))
    return jnp.concatenate([x0[None], states.reshape(-1, x0.shape[0])])


@pytest.mark.slow
def test_multi_rate_cascade_is_the_hand_written_loop(random_chain, close):
    """Hersch-Billard's loop: a kinematic controller at 20 Hz (k = 50 steps of 1 ms)
    feeds joint references to a PD position controller with gravity compensation."""
    chain = random_chain(np.random.default_rng(3), ("revolute",) * 3, friction=False)
    dt, every, updates = 1e-3, 50, 6
    vite = JointVITE(period=every * dt)
    tracker = JointPDTracker(chain, kp=50.0, kd=5.0)
    x0 = jnp.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0])
    task = Task.reach([0.5, 0.2, -0.1], 0.3, space="joint")
    ours = simulate(chain, Cascade(MultiRate(vite, every), tracker), x0, task, dt, every * updates)
    loop = eqx.filter_jit(hand_written_multi_rate)(
        chain, vite, tracker, x0, task, dt, every, updates
    )
    assert bool(ours.all_finite)
    assert np.abs(np.asarray(ours.states[-1, :3] - x0[:3])).max() > 0.1  # it moved
    close("states", ours.states, loop, rtol=1e-12)


def test_multi_rate_refuses_a_bad_period():
    with pytest.raises(ValueError, match="every must be >= 1 plant step, got 0"):
        MultiRate(Clock(), 0)
    for bad in (2.5, True):
        with pytest.raises(TypeError, match="every must be an integer number of plant steps"):
            MultiRate(Clock(), bad)
    with pytest.raises(TypeError, match="MultiRate wraps an AbstractOuterController, got JointPD"):
        MultiRate(JointPD(ARM), 2)


# ---------------------------------------------------------------- Todorov-Li-Pan hierarchy

SCALAR = double_integrator(1)


class LinearHighLevel(AbstractOuterController):
    """v = -K (y - y*(t)), y* = [target, its velocity]: a state feedback on y."""

    gain: jax.Array

    def init(self, y0, task):
        return task

    def reference(self, task, y, t):
        goal = jnp.concatenate([task.target_at(t), task.velocities[task.segment_at(t)]])
        return -self.gain @ (y - goal), task


class LinearFeedback(AbstractController):
    """The same law written directly: u = -K (x - x*(t))."""

    gain: jax.Array

    def init(self, x0, task):
        return task

    def step(self, task, x, t):
        goal = jnp.concatenate([task.target_at(t), task.velocities[task.segment_at(t)]])
        return -self.gain @ (x - goal), task


def test_hierarchy_on_the_double_integrator_is_the_direct_law_and_the_closed_form(close):
    A, B = np.asarray(SCALAR.A), np.asarray(SCALAR.B)
    Q, R = np.diag([100.0, 1.0]), np.eye(1)
    K = np.linalg.solve(R, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, R))  # LQR
    task, dt, steps = Task.reach([0.7], 1.0), 0.01, 150
    x0 = np.array([-0.2, 0.5])
    composed = hierarchy(LinearHighLevel(jnp.asarray(K)), PassThrough(2))
    ours = simulate(SCALAR, composed, x0, task, dt, steps)
    direct = simulate(SCALAR, LinearFeedback(jnp.asarray(K)), x0, task, dt, steps)
    close("states", ours.states, direct.states, rtol=10 * EPS)
    # RK4 with the control held is exact for x' = A x + B u (A^2 = 0): x_{n+1} =
    # (I + dt A) x_n + dt (I + dt A / 2) B u_n, so with u = -K (x - x*), A x* = 0,
    # the error e = x - x* obeys e_n = P^n e_0, P = I + dt A - dt (I + dt A / 2) B K.
    eye = np.eye(2)
    P = eye + dt * A - dt * (eye + dt * A / 2) @ B @ K
    goal = np.array([0.7, 0.0])
    expected = goal + np.stack(
        [np.linalg.matrix_power(P, n) @ (x0 - goal) for n in range(steps + 1)]
    )
    close("closed form", ours.states, expected, rtol=1e-13)


class JointServo(AbstractOuterController):
    """A high level on y = x = [q, qd]: v = Kp (q* - q) - Kd qd."""

    kp: float
    kd: float

    def init(self, y0, task):
        return task

    def reference(self, task, y, t):
        n = task.dim
        return self.kp * (task.target_at(t) - y[:n]) - self.kd * y[n:], task


@pytest.fixture(scope="module")
def chain(random_chain):
    return random_chain(np.random.default_rng(4), ("revolute", "prismatic", "revolute"))


def test_inverse_dynamics_low_level_gives_the_commanded_acceleration(chain, close):
    low = InverseDynamicsLowLevel(chain)
    rng = np.random.default_rng(5)
    x, v = jnp.asarray(rng.normal(size=(20, 6))), jnp.asarray(rng.normal(size=(20, 3)))

    def acceleration(x, v):
        return chain.forward_dynamics(x[:3], x[3:], low.control(v, x))

    qdd = jax.jit(jax.vmap(acceleration))(x, v)
    # Round-off of M^-1 (M v): a few cond(M) eps |v|; cond(M) < 100 on these states (73).
    close("qdd", qdd, v, rtol=1e3 * EPS)
    np.testing.assert_array_equal(low.task_parameters(x[0]), x[0])


def test_inverse_dynamics_hierarchy_is_the_discrete_double_integrator(chain, close):
    """qdd = v exactly: with Euler steps the chain's state under the high level
    v = Kp (q* - q) - Kd qd follows e_{n+1} = P e_n, P = [[I, dt I], [-dt Kp I,
    (1 - dt Kd) I]], e = x - [q*, 0], in closed form."""
    kp, kd, dt, steps = 40.0, 9.0, 0.005, 400
    q_star = np.array([0.4, -0.1, 0.6])
    x0 = np.array([0.0, 0.2, -0.3, 0.5, 0.0, -0.4])
    controller = hierarchy(JointServo(kp, kd), InverseDynamicsLowLevel(chain))
    task = Task.reach(q_star, 1.0, space="joint")
    ours = simulate(chain, controller, x0, task, dt, steps, integrator="euler")
    eye = np.eye(3)
    P = np.block([[eye, dt * eye], [-dt * kp * eye, (1 - dt * kd) * eye]])
    goal = np.concatenate([q_star, np.zeros(3)])
    expected = goal + np.stack(
        [np.linalg.matrix_power(P, n) @ (x0 - goal) for n in range(steps + 1)]
    )
    # Each step adds dt times the round-off of qdd (cond(M) eps |v|); P is stable,
    # so the errors add up to at most steps dt cond(M) eps max|v| < 1e-11.
    close("closed form", ours.states, expected, rtol=1e-11)
    np.testing.assert_allclose(ours.states[-1, :3], q_star, atol=2e-3)  # and it converges


# ---------------------------------------------------------------- validation


def test_a_cascade_refuses_levels_of_the_wrong_type():
    with pytest.raises(TypeError, match="outer level of a Cascade must be an Abstract"):
        Cascade(JointPD(ARM), JointPDTracker(ARM))
    with pytest.raises(TypeError, match="inner level of a Cascade must be an Abstract"):
        Cascade(MinimumJerkReference(ARM), JointPD(ARM))
    with pytest.raises(TypeError, match="low_level must be an AbstractLowLevel"):
        hierarchy(Clock(), JointPDTracker(ARM))
    with pytest.raises(TypeError, match="model must be a mechanical plant"):
        MinimumJerkReference(SCALAR)


def test_a_cascade_refuses_a_reference_of_the_wrong_kind():
    x0 = jnp.asarray(X0)
    output_into_pd = Cascade(MinimumJerkReference(ARM), JointPDTracker(ARM))
    with pytest.raises(
        TypeError, match="JointPDTracker tracks references in joint space, got one in output"
    ):
        output_into_pd.init(x0, TASKS["output"])
    output_into_pd.init(x0, TASKS["joint"])  # a joint-space plan it tracks
    # A motion reference where a low level needs a command v, and the reverse.
    with pytest.raises(TypeError, match="needs a high-level command v, an array of shape .2,."):
        Cascade(MinimumJerkReference(ARM), InverseDynamicsLowLevel(ARM)).init(x0, TASKS["joint"])
    with pytest.raises(TypeError, match="tracks a MotionReference .* got an array"):
        Cascade(JointServo(1.0, 1.0), ComputedTorqueTracker(ARM)).init(x0, TASKS["joint"])


def test_a_cascade_refuses_wrong_dimensions():
    x0 = jnp.asarray(X0)
    three = planar_family(3)
    with pytest.raises(ValueError, match="tracks joint-space references of dimension 3, got"):
        Cascade(MinimumJerkReference(ARM), ComputedTorqueTracker(three)).init(x0, TASKS["joint"])
    with pytest.raises(ValueError, match=r"plans from must have shape \(4\), got \(6,\)"):
        Cascade(MinimumJerkReference(ARM), JointPDTracker(three)).init(
            jnp.zeros(6), Task.reach(np.zeros(3), T, space="joint")
        )
    with pytest.raises(ValueError, match="joint-space task for nori_frezza_arm needs targets of"):
        Cascade(MinimumJerkReference(ARM), JointPDTracker(ARM)).init(
            x0, Task.reach(np.zeros(3), T, space="joint")
        )
    with pytest.raises(
        ValueError, match=r"command v of PassThrough must have shape \(1\), got \(2,\)"
    ):
        hierarchy(MultiRate(Clock(), 3), PassThrough(2)).init(jnp.zeros(2), Task.reach([0.0], 1))
    # Through simulate, too.
    with pytest.raises(ValueError, match="tracks joint-space references of dimension 2"):
        simulate(
            three,
            Cascade(MinimumJerkReference(three), JointPDTracker(ARM)),
            np.zeros(6),
            Task.reach(np.zeros(3), T, space="joint"),
            DT,
            2,
        )


def test_motion_references_are_validated():
    with pytest.raises(ValueError, match="reference space must be one of"):
        MotionReference(jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), "cartesian")
    with pytest.raises(ValueError, match=r"reference velocity must have shape \(2\), got \(3,\)"):
        MotionReference(jnp.zeros(2), jnp.zeros(3), jnp.zeros(2))
    with pytest.raises(ValueError, match="must be a vector"):
        MotionReference(jnp.zeros((2, 2)), jnp.zeros((2, 2)), jnp.zeros((2, 2)))
