"""Motion primitives for a kinematic chain by state feedback linearization (Nori &
Frezza section 5.1): Phi^k = M phi^k + C qd + N, the superposition
u = sum_k lambda_k(x_f) Phi^k (eqs. (28)-(29) with (26)) on the Nori-Frezza arm."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import state_linearizing_torque
from reachkit.control.primitives.chain_primitives import (
    ChainPrimitives,
    ChainPrimitivesState,
    basis_convergence_points,
)
from reachkit.sim import closed_loop_reference, simulate
from reachkit.task import Task

T = 1.0
STEPS = 200  # dt = T / 200
KP, KD = 100.0, 20.0  # critically damped error dynamics e'' + 20 e' + 100 e = 0
GAIN = np.hstack([-KP * np.eye(2), -KD * np.eye(2)])  # G = [-Kp I, -Kd I] of eq. (26)
DISTURBANCE = np.array([0.1, -0.05])  # constant torque on the plant [N m]
NO_DISTURBANCE = np.zeros(2)

ARM = plants.get("nori_frezza_arm")
FEEDFORWARD = ChainPrimitives(ARM, T)
FEEDBACK = ChainPrimitives(ARM, T, feedback=GAIN)


def planned_state(x0, weights):
    """A controller state planned from x0 at t0 = 0 with the given combinators, for a
    single-segment task (so `step` never re-plans)."""
    task = Task.reach(jnp.zeros(4), T, space="joint")
    return ChainPrimitivesState(task, jnp.asarray(0, jnp.int32), jnp.asarray(0.0), x0, weights)


def _rollout(pair, x0, weights, disturbance):
    """x(T) of the plant under u = weights @ Phi(x0, x, t) + disturbance, by the
    adaptive reference (diffrax Dopri8 to 1e-12 per step) with the control evaluated at
    every instant (the continuous-time law the paper analyses, not a sample-and-hold):
    the states, weights and disturbance are arguments, so every call on one controller
    structure shares one compilation."""
    controller, plant = pair
    state = planned_state(x0, weights)

    def law(x, t):
        return controller.step(state, x, t)[0] + disturbance

    return closed_loop_reference(plant, law, x0, T)


@pytest.fixture(scope="module")
def reach(fast_jit):
    """`reach(controller, x0, weights, disturbance=0)`: x(T) on the arm."""
    run = fast_jit(_rollout)

    def call(controller, x0, weights, disturbance=NO_DISTURBANCE):
        return np.asarray(run((controller, ARM), jnp.asarray(x0), weights, disturbance))

    return call


angle = st.floats(-1.0, 1.0)
elbow = st.floats(0.3, 2.0)  # away from the straight arm (q2 = 0)
speed = st.floats(-0.5, 0.5)
state = st.tuples(angle, elbow, speed, speed).map(np.array)


def test_basis_convergence_points_and_combinators():
    """Default points e_1..e_4, 0; lambda = [x_f, 1 - sum x_f] (eq. (19)), sum one."""
    np.testing.assert_array_equal(FEEDFORWARD.convergence_points, basis_convergence_points(4))
    xf = np.array([0.3, -0.2, 0.5, 0.1])
    lam = FEEDFORWARD.combinators(xf)
    np.testing.assert_allclose(lam, [0.3, -0.2, 0.5, 0.1, 0.3], atol=1e-12)
    np.testing.assert_allclose(lam @ FEEDFORWARD.convergence_points, xf, atol=1e-12)
    # A target of joint angles alone means rest at q_f.
    np.testing.assert_allclose(
        FEEDFORWARD.combinators(xf[:2]), FEEDFORWARD.combinators([0.3, -0.2, 0.0, 0.0])
    )


def _identity_terms(controller, x0, x, t, xf):
    """(sum lambda Phi, M sum lambda phi + C qd + N, control(...), Phi, lambda, and
    the linearizing torque of each phi^k)."""
    Phi = controller.primitives(x0, x, t)
    lam = controller.combinators(xf)
    v = controller.primitive_set.control(x0, x, t, xf)
    linearized = state_linearizing_torque(controller.model, x, v)
    phi = controller.linear_primitives(x0, x, t)
    each = jax.vmap(lambda v_k: state_linearizing_torque(controller.model, x, v_k))(phi)
    return lam @ Phi, linearized, controller.control(x0, x, t, xf), Phi, lam, each


def test_superposition_equals_linearized_control(fast_jit):
    """sum_k lambda_k Phi^k = M sum_k lambda_k phi^k + C qd + N on random states, since
    the combinators sum to one (section 5.1)."""
    rng = np.random.default_rng(0)
    terms = fast_jit(jax.vmap(_identity_terms, in_axes=(None, 0, 0, 0, 0)))
    x0, x, xf = rng.uniform(-1, 1, (3, 8, 4))
    t = rng.uniform(0, T, 8)
    for controller in (FEEDFORWARD, FEEDBACK):
        superposed, linearized, control, Phi, lam, each = terms(controller, x0, x, t, xf)
        assert Phi.shape == (8, 5, 2)
        np.testing.assert_allclose(lam.sum(-1), 1.0, atol=1e-12)
        np.testing.assert_allclose(superposed, linearized, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(control, linearized, rtol=1e-10, atol=1e-10)
        # Each Phi^k is the linearizing torque of its own phi^k (section 5.1's definition).
        np.testing.assert_allclose(Phi, each, rtol=1e-10, atol=1e-10)


@pytest.mark.slow
@settings(max_examples=5, deadline=None)
@given(x0=state, xf=state)
def test_superposition_reaches_final_state(reach, x0, xf):
    """u = sum lambda_k(x_f) Phi^k drives the arm from x0 to x_f at T.

    Feedforward: the linearized arm is exactly qdd = v with v affine in t (minimum
    energy, eq. (11)), so q is cubic in t and the reference (Dopri8, exact for
    polynomials of degree 8) integrates it exactly: round-off only (7e-15 seen; 1e-10
    asserted). Feedback: the closed loop adds the error dynamics (poles at -10) and the
    reference's global error, at most its ~60 steps times the per-step tolerance
    1e-12 (1 + |x|) times the error dynamics' transient growth (< 5): 1e-9 asserted
    (2e-13 seen).
    """
    for controller, tol in ((FEEDFORWARD, 1e-10), (FEEDBACK, 1e-9)):
        xT = reach(controller, x0, controller.combinators(xf))
        np.testing.assert_allclose(xT, xf, rtol=0, atol=tol)


def test_feedback_rejects_constant_disturbance(reach):
    """A constant torque d on the plant: without feedback the error grows as
    M^-1 d T^2 / 2 (several rad here); with G = [-Kp I, -Kd I] it settles near
    M^-1 d / Kp (about 2e-2 rad): more than 20 times closer (about 180 seen)."""
    x0 = np.array([0.2, 1.0, 0.3, -0.2])
    xf = np.array([-0.5, 1.5, 0.1, 0.2])
    errors = [
        np.abs(reach(c, x0, c.combinators(xf), DISTURBANCE) - xf).max()
        for c in (FEEDFORWARD, FEEDBACK)
    ]
    assert errors[0] > 0.5
    assert errors[1] < 0.05
    assert errors[0] > 20 * errors[1], errors


def test_each_primitive_reaches_its_convergence_point(reach):
    """u = Phi^k alone (lambda = e_k) drives the arm to x_f^k from either x0 (Def. 1);
    the tolerances are those of the superposition test."""
    starts = (np.array([0.2, 1.0, 0.3, -0.2]), np.array([-0.7, 0.5, -0.4, 0.4]))
    for controller, tol in ((FEEDFORWARD, 1e-10), (FEEDBACK, 1e-9)):
        points = np.asarray(controller.convergence_points)
        for k, weights in enumerate(np.eye(len(points))):
            for x0 in starts:
                xT = reach(controller, x0, weights)
                np.testing.assert_allclose(xT, points[k], rtol=0, atol=tol, err_msg=f"k={k}")


def test_simulate_with_joint_task():
    """Through `simulate` (RK4, control held over each step of T/200) and a q_f-only
    task (rest at q_f). The sample-and-hold makes the error first order in dt: 3.6e-4
    seen at T/200 with feedback, half that at T/400; 2e-3 asserted."""
    x0 = np.array([0.2, 1.0, 0.3, -0.2])
    qf = np.array([-0.5, 1.5])
    trajectory = simulate(ARM, FEEDBACK, x0, Task.reach(qf, T, space="joint"), T / STEPS, STEPS)
    np.testing.assert_allclose(trajectory.states[-1], [*qf, 0.0, 0.0], atol=2e-3)


def test_init_checks_task():
    x0 = np.zeros(4)
    with pytest.raises(ValueError, match="joint-space task"):
        FEEDFORWARD.init(x0, Task.reach([0.3, 0.2], T))
    with pytest.raises(ValueError, match="duration"):
        FEEDFORWARD.init(x0, Task.reach([0.3, 0.2], 2 * T, space="joint"))
    state0 = FEEDFORWARD.init(x0, Task.reach([0.3, 0.2, 0.1, 0.0], T, space="joint"))
    np.testing.assert_allclose(state0.combinators, [0.3, 0.2, 0.1, 0.0, 0.4], atol=1e-12)
    with pytest.raises(TypeError):
        ChainPrimitives(plants.get("double_integrator", dim=2), T)
