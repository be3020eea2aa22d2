"""Task-oriented motion primitives with 2p + 1 primitives (Nori & Frezza section 6,
Definition 3, Problem 2, eqs. (33)-(36)) and the lower bounds of Props. 1 and 8.

Rollouts integrate the continuous-time control law (the control evaluated at every
instant, as the seed analyses it, not a sample-and-hold) with the adaptive reference
(`reachkit.sim.closed_loop_reference`, diffrax Dopri8 to 1e-12 per step), so that with
the exact model the only error left at T is the reference's: REACH_TOL bounds it (see
its comment; the slow convergence test checks that classical RK4 of the same law
converges to the same end at fourth order). The sample-and-hold path through
`simulate` is tested separately (first order in dt). Compiling dominates the run
time: each controller structure is compiled once (`fast_jit`) and reused by every
example.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import output_state
from reachkit.control.optimal.lq import MinimumJerk, integrator_chain, minimum_energy
from reachkit.control.primitives.chain_primitives import basis_convergence_points
from reachkit.control.primitives.primitive_set import table4_primitives
from reachkit.control.primitives.task_primitives import (
    TaskPrimitiveController,
    affine_hull_basis,
    affine_hull_primitive_set,
    final_output_state,
    inverse_kinematics_state,
    task_primitive_set,
    trivial_solution,
    workspace_convergence_points,
)
from reachkit.sim import closed_loop_reference, rk4_step, simulate
from reachkit.task import Task

T = 0.5
# [m, m/s]: the reference's error at T, at most its steps (< 50; 33-38 seen) times the
# per-step tolerance 1e-12 (1 + |x|), |x| < 2, times the closed loop's error growth
# (< 5): 1e-9 (1.3e-13 measured). Asserted with rtol=0.
REACH_TOL = 1e-9
KP, KD = 100.0, 20.0
GAIN = np.hstack([-KP * np.eye(2), -KD * np.eye(2)])  # G of eq. (26) on z = [y, y']

ARM = plants.get("nori_frezza_arm")  # Table 1, m = p = 2
PLANAR3 = plants.get("planar_family", n=3)  # m = 3, p = 2: redundant
CENTER = np.array([0.0, 0.45])  # a hand position well inside the arm's workspace [m]
POINTS = workspace_convergence_points(CENTER, 0.1, 0.5)  # (5, 4)
ARM_TASK = TaskPrimitiveController(
    ARM, task_primitive_set(2, T, convergence_points=POINTS, feedback=GAIN)
)


def _rollout(pair, x0, state, steps=None):
    """x(T) under u = controller.step(state, x, t), the control law evaluated at every
    instant (continuous time): by the adaptive reference, or by `steps` classical RK4
    steps of T / steps (`rk4_step`, for the convergence test)."""
    controller, plant = pair

    def law(x, t):
        return controller.step(state, x, t)[0]

    if steps is None:
        return closed_loop_reference(plant, law, x0, T)
    dt = T / steps

    def field(x, t):
        return plant.dynamics(x, law(x, t))

    return jax.lax.fori_loop(0, steps, lambda k, x: rk4_step(field, x, k * dt, dt), x0)


def _reach(pair, x0, z_f, steps):
    """The task for z_f (a target moving with velocity y'_f that is at y_f at T), the
    controller state from `init`, and the rollout: (state, z(T), x(T))."""
    controller, plant = pair
    p = plant.ny
    task = Task.moving(z_f[:p] - z_f[p:] * T, z_f[p:], T)
    state = controller.init(x0, task)
    x_T = _rollout(pair, x0, state, steps)
    return state, output_state(plant, x_T), x_T


def _reach_with(pair, x0, state):
    """(z(T), x(T)) under a given controller state (e.g. lambda = e_k)."""
    x_T = _rollout(pair, x0, state)
    return output_state(pair[1], x_T), x_T


@pytest.fixture(scope="module")
def reach(fast_jit):
    """`reach(controller, plant, x0, z_f, steps=None)`: (controller state, z(T), x(T)) by
    the reference (or `steps` RK4 steps), jitted once per controller structure and step
    count (eager JAX costs ~1 s a call)."""
    runs = {}

    def call(controller, plant, x0, z_f, steps=None):
        if steps not in runs:
            runs[steps] = fast_jit(lambda pair, x, z: _reach(pair, x, z, steps))
        state, z_T, x_T = runs[steps]((controller, plant), jnp.asarray(x0), jnp.asarray(z_f))
        return state, np.asarray(z_T), np.asarray(x_T)

    return call


@pytest.fixture(scope="module")
def reach_with(fast_jit):
    """`reach_with(controller, plant, x0, state)`: (z(T), x(T)) as NumPy."""
    run = fast_jit(_reach_with)

    def call(controller, plant, x0, state):
        z_T, x_T = run((controller, plant), jnp.asarray(x0, jnp.float64), state)
        return np.asarray(z_T), np.asarray(x_T)

    return call


@pytest.fixture(scope="module")
def hand_state(fast_jit):
    """`hand_state(plant, x)`: z = [h(q), J qd] (NumPy), jitted."""
    run = fast_jit(output_state)
    return lambda plant, x: np.asarray(run(plant, jnp.asarray(x, jnp.float64)))


_forward = jax.jit(lambda q: ARM.output(jnp.concatenate([q, jnp.zeros(2)])))


# Initial and final configurations away from the singularities q2 = 0, pi of the
# Table 1 arm (hand 0.36-0.59 m from the shoulder; workspace 0.01-0.67 m).
shoulder = st.floats(0.3, 1.3)
elbow = st.floats(1.0, 2.0)
joint_speed = st.one_of(st.just(0.0), st.floats(-1.0, 1.0))  # rest or moving
hand_speed = st.floats(0.05, 0.4).flatmap(lambda s: st.sampled_from([s, -s]))
arm_state = st.tuples(shoulder, elbow, joint_speed, joint_speed).map(np.array)
arm_target = st.tuples(shoulder, elbow, hand_speed, hand_speed)


def arm_output_target(draw_tuple):
    """z_f = [h(q_f); y'_f] from (q1_f, q2_f, y'_f1, y'_f2): y_f inside the workspace."""
    q1, q2, v1, v2 = draw_tuple
    y_f = np.asarray(_forward(jnp.array([q1, q2])))
    return np.concatenate([y_f, [v1, v2]])


# ------------------------------------------------------------------ construction


def test_workspace_points_satisfy_17_and_stay_near_center():
    """2p + 1 points, affinely independent (17), centroid [center, 0], within the
    position radius and speed: each is a reachable hand state for this arm."""
    assert POINTS.shape == (5, 4)
    affine = np.vstack([POINTS.T, np.ones(5)])
    assert np.linalg.matrix_rank(affine) == 5
    np.testing.assert_allclose(POINTS.mean(axis=0), [*CENTER, 0, 0], atol=1e-12)
    assert np.all(np.linalg.norm(POINTS[:, :2] - CENTER, axis=1) <= 0.1 + 1e-12)
    assert np.all(np.linalg.norm(POINTS[:, 2:], axis=1) <= 0.5 + 1e-12)
    # equal spacing of section 7 (a regular simplex after undoing the scaling)
    unscaled = (POINTS - [*CENTER, 0, 0]) / [0.1, 0.1, 0.5, 0.5]
    edges = [np.linalg.norm(a - b) for i, a in enumerate(unscaled) for b in unscaled[i + 1 :]]
    np.testing.assert_allclose(edges, edges[0], rtol=1e-12)
    with pytest.raises(ValueError, match="position_radius"):
        workspace_convergence_points(CENTER, 0.0, 0.5)


def test_default_set_has_explicit_combinators():
    """Default points e_1..e_2p, 0 of z-space: lambda = [z_f, 1 - sum z_f] (eq. (19)),
    which reach the full z_f (velocity included) and sum to one (15b)."""
    primitive_set = task_primitive_set(2, T)
    np.testing.assert_array_equal(primitive_set.convergence_points, basis_convergence_points(4))
    z_f = np.array([0.1, 0.4, -0.3, 0.2])
    lam = np.asarray(primitive_set.combinators(z_f))
    np.testing.assert_allclose(lam, [*z_f, 1 - z_f.sum()], atol=1e-12)
    assert task_primitive_set(3, T).convergence_points.shape == (7, 6)  # 2p + 1


def test_construction_errors():
    with pytest.raises(ValueError, match="positive integer"):
        task_primitive_set(0, T)
    with pytest.raises(ValueError, match="movement time"):
        task_primitive_set(2)
    A, B = integrator_chain(2, 2)
    with pytest.raises(ValueError, match="double integrator"):
        task_primitive_set(2, problem=minimum_energy(A - 0.5 * jnp.eye(4), B, T))  # damped
    with pytest.raises(ValueError, match="shape"):
        task_primitive_set(2, problem=MinimumJerk(3, T))  # z in R^6, not R^4
    with pytest.raises(ValueError, match="state dimension"):
        TaskPrimitiveController(ARM, task_primitive_set(3, T))


def test_table4_set_refuses_a_final_velocity_and_keeps_its_target():
    """Table 4's three points end at rest: a moving target is refused; a fixed target
    gives combinators of eq. (42) on y_f, as before (nf-fig2)."""
    controller = TaskPrimitiveController(ARM, table4_primitives(T))
    x0 = jnp.array([np.pi / 4, np.pi / 2, 0.0, 0.0])
    with pytest.raises(ValueError, match="end at rest"):
        controller.init(x0, Task.moving([0.0, 0.45], [0.1, 0.0], T))
    y_f = np.array([0.1, 0.4])
    state = controller.init(x0, Task.reach(y_f, T))
    np.testing.assert_allclose(state.final_state, [*y_f, 0, 0], atol=1e-15)
    np.testing.assert_allclose(state.combinators, [1 - y_f[1], 1 - y_f[0], y_f.sum() - 1])
    with pytest.raises(ValueError, match="duration"):
        controller.init(x0, Task.reach(y_f, 2 * T))


# ------------------------------------------------------ Problem 2 on the Table 1 arm


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x0=arm_state, target=arm_target)
def test_five_primitives_reach_any_output_state(reach, x0, target):
    """u = sum_k lambda_k(z_f) Phi^k (eqs. (33), (36)) with 2p + 1 = 5 primitives
    drives z = [y, y'] to z_f with y'_f != 0 from any initial state (Problem 2)."""
    z_f = arm_output_target(target)
    state, z_T, _ = reach(ARM_TASK, ARM, x0, z_f)
    np.testing.assert_allclose(state.final_state, z_f, atol=1e-12)  # z_f from the task
    lam = np.asarray(state.combinators)
    np.testing.assert_allclose(lam.sum(), 1.0, atol=1e-12)  # (15b)
    np.testing.assert_allclose(lam @ POINTS, z_f, atol=1e-12)  # (15a)
    np.testing.assert_allclose(z_T, z_f, rtol=0, atol=REACH_TOL)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x0=arm_state, k=st.integers(0, 4))
def test_each_primitive_reaches_its_own_convergence_point(reach, x0, k):
    """Definition 3: Phi^k alone drives z to its own z_f^k from any x0. With K = 2p + 1
    the combinators of z_f^k are unique (eq. (19)): lambda(z_f^k) = e_k, so the
    controller's reach to z_f^k is Phi^k alone."""
    state, z_T, _ = reach(ARM_TASK, ARM, x0, POINTS[k])
    np.testing.assert_allclose(state.combinators, np.eye(5)[k], atol=1e-12)
    np.testing.assert_allclose(z_T, POINTS[k], rtol=0, atol=REACH_TOL)


@pytest.mark.slow
def test_rk4_error_is_fourth_order(reach):
    """Classical RK4 of the same law (`rk4_step`, an integrator independent of the
    reference) misses z_f by an error that drops ~16x when the step halves (10 ms ->
    5 ms): it converges to z_f, so the law reaches z_f exactly and REACH_TOL bounds
    integration error, not a modelling error. The reference's own endpoint error is
    below REACH_TOL and far below RK4's at 5 ms."""
    x0 = np.array([0.6, 1.7, 0.5, -0.8])
    z_f = arm_output_target((1.0, 1.2, 0.3, -0.25))
    steps = (50, 100)
    errors = [np.linalg.norm(reach(ARM_TASK, ARM, x0, z_f, n)[1] - z_f) for n in steps]
    print("RK4 endpoint errors", dict(zip(steps, errors, strict=True)))
    assert 10 < errors[0] / errors[1] < 24, errors
    reference = np.linalg.norm(reach(ARM_TASK, ARM, x0, z_f)[1] - z_f)
    assert reference < min(REACH_TOL, 1e-3 * errors[1]), (reference, errors)


@pytest.mark.slow
def test_simulate_sample_and_hold_error_is_first_order(hand_state):
    """Through `simulate` (the control held over each step) the error at T is the
    sample-and-hold's, first order in dt: it halves with dt (two compilations: slow)."""
    x0 = jnp.array([0.6, 1.7, 0.5, -0.8])
    z_f = arm_output_target((1.0, 1.2, -0.3, 0.25))
    task = Task.moving(z_f[:2] - z_f[2:] * T, z_f[2:], T)
    errors = []
    for dt in (1e-3, 5e-4):
        trajectory = simulate(ARM, ARM_TASK, x0, task, dt, round(T / dt))
        errors.append(np.linalg.norm(hand_state(ARM, trajectory.states[-1]) - z_f))
    print("sample-and-hold endpoint errors at dt = 1, 0.5 ms:", errors)
    assert 1.8 < errors[0] / errors[1] < 2.2, errors


@pytest.mark.slow
def test_simulate_accepts_a_moving_target_in_the_workspace(hand_state):
    """`simulate` validates the moving target (its segment start) against the
    workspace: this path passes, and the hand ends on z_f up to the sample-and-hold
    error (dt = 1 ms: measured |z(T) - z_f| = 2.1e-5, first order in dt, see the slow
    test; the bound allows 5x that)."""
    x0 = jnp.array([0.6, 1.7, 0.5, -0.8])
    z_f = arm_output_target((1.0, 1.2, -0.3, 0.25))
    task = Task.moving(z_f[:2] - z_f[2:] * T, z_f[2:], T)
    np.testing.assert_allclose(final_output_state(task, T), z_f, atol=1e-12)
    trajectory = simulate(ARM, ARM_TASK, x0, task, 1e-3, round(T / 1e-3))
    assert bool(trajectory.all_finite)
    np.testing.assert_allclose(trajectory.targets[-1], z_f[:2], atol=1e-12)
    error = np.linalg.norm(hand_state(ARM, trajectory.states[-1]) - z_f)
    assert error < 1e-4, error
    with pytest.raises(ValueError, match="outside the workspace"):
        simulate(ARM, ARM_TASK, x0, Task.moving([0.7, 0.0], [0.1, 0.0], T), 1e-3, 10)


# --------------------------------------------------- redundant chain (p < m, Note 10)

PLANAR_CENTER = np.array([0.45, 0.45])  # [m], the planar 3-link hand reaches 1 m
PLANAR_POINTS = workspace_convergence_points(PLANAR_CENTER, 0.1, 0.5)
JOINT_GAIN_3 = np.hstack([-KP * np.eye(3), -KD * np.eye(3)])  # G on [q, qd] (m = 3)
NULL_DAMPING = 10.0  # kn [1/s] on the null-space joint velocity (I - J^+ J) qd


def planar_task(null_damping):
    # kn as an array: a traced leaf, so both dampings share one compilation
    return TaskPrimitiveController(
        PLANAR3,
        task_primitive_set(2, T, convergence_points=PLANAR_POINTS, feedback=GAIN),
        null_damping=jnp.asarray(null_damping, jnp.float64),
    )


_planar_jacobian = jax.jit(lambda q: PLANAR3.output_jacobian(q))
_planar_forward = jax.jit(lambda q: PLANAR3.output(jnp.concatenate([q, jnp.zeros(3)])))


def null_projector(plant, q):
    """I - J^+ J (m, m): the joint motion the task output does not see."""
    assert plant is PLANAR3
    jac = np.asarray(_planar_jacobian(jnp.asarray(q)))
    return np.eye(plant.nq) - np.linalg.pinv(jac) @ jac


def null_space_speed(plant, x):
    """|(I - J^+ J) qd| [rad/s]."""
    return float(np.linalg.norm(null_projector(plant, x[: plant.nq]) @ x[plant.nq :]))


@pytest.mark.slow
def test_redundant_chain_reaches_with_five_primitives_and_damped_null_motion(reach):
    """planar_family(3) (m = 3, p = 2): the same 2p + 1 = 5 primitives reach z_f
    (y'' = v is exact with or without null-space damping), starting with 1 rad/s of
    pure null-space joint velocity. Undamped (kn = 0) that motion persists; with
    kn = 10 1/s it decays (Note 10; e^{-kn T} = e^{-5} without the coupling through
    dN/dt): we require it below a tenth of both its initial and its undamped value."""
    rng = np.random.default_rng(7)
    for _ in range(2):
        q0 = rng.uniform([-0.2, 0.6, 0.6], [0.4, 1.2, 1.2])
        qd0 = null_projector(PLANAR3, q0) @ rng.normal(size=3)
        x0 = np.concatenate([q0, qd0 / np.linalg.norm(qd0)])
        q_f = rng.uniform([-0.2, 0.6, 0.6], [0.4, 1.2, 1.2])
        y_f = np.asarray(_planar_forward(jnp.asarray(q_f)))
        z_f = np.concatenate([y_f, rng.choice([-1, 1], 2) * rng.uniform(0.05, 0.4, 2)])
        speeds = {}
        for kn in (0.0, NULL_DAMPING):
            state, z_T, x_T = reach(planar_task(kn), PLANAR3, x0, z_f)
            assert state.combinators.shape == (5,)
            np.testing.assert_allclose(z_T, z_f, rtol=0, atol=REACH_TOL)
            assert np.all(np.isfinite(x_T))
            speeds[kn] = null_space_speed(PLANAR3, x_T)
        print("null-space speed at T [rad/s], initial 1:", speeds)
        assert speeds[NULL_DAMPING] < 0.1
        assert speeds[NULL_DAMPING] < 0.1 * speeds[0.0]


# ------------------------------------------------- lower bounds (Props. 1, 5 and 8)


def test_fewer_than_2p_plus_1_points_are_refused():
    """K = 2p = 4 < 2p + 1: the combinator system [z^k; 1] lambda = [z_f; 1] (15) has
    5 equations and rank <= 4 -- refused; so are 5 affinely dependent points (17)."""
    with pytest.raises(ValueError, match=r"combinator system \(15\).*rank-deficient"):
        task_primitive_set(2, T, convergence_points=POINTS[:4])
    dependent = np.vstack([POINTS[:4], POINTS[:4].mean(axis=0)])  # in the hull of four
    with pytest.raises(ValueError, match=r"solvability condition \(17\)"):
        task_primitive_set(2, T, convergence_points=dependent)
    with pytest.raises(ValueError, match="task_primitive_set"):
        affine_hull_primitive_set(POINTS, T)
    with pytest.raises(ValueError, match="affinely dependent"):
        affine_hull_basis(np.vstack([POINTS[:2], POINTS[:2].mean(axis=0)]))  # collinear


def hyperplane_normal(points):
    """The normal of the hyperplane through 2p points of R^{2p}, by cofactors (the
    generalized cross product of the differences): independent of any least squares."""
    D = points[:-1] - points[-1]
    n = D.shape[1]
    return np.array([(-1) ** i * np.linalg.det(np.delete(D, i, axis=1)) for i in range(n)])


weight = st.floats(0.1, 1.0)
HULL_POINTS = POINTS[:4]  # K = 2p = 4 affinely independent points of R^4
HULL_TASK = TaskPrimitiveController(ARM, affine_hull_primitive_set(HULL_POINTS, T, feedback=GAIN))


@pytest.mark.slow
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x0=arm_state,
    offset=st.floats(0.02, 0.1),
    weights=st.lists(st.floats(0.1, 1), min_size=4, max_size=4),
)
def test_2p_points_reach_exactly_their_affine_hull(reach, x0, offset, weights):
    """Props. 1 and 8 numerically. The seed proves (Lemma 1, Props. 1 and 8) that no
    solution of Problem 2 has K < 2p primitives (lambda must be injective on the
    2p-dimensional z-space); with primitives built from convergence points and
    combinators that sum to one, Prop. 5 needs 2p + 1. We show what K = 2p points
    leave: with least-squares combinators that still sum to one (eq. (18) in least
    squares), every reach, from any x0, ends on the affine hull of the points -- a
    (K - 1 = 3)-dimensional set in R^4. A target at distance d off the hull is
    missed by exactly d (the hull's normal computed by cofactors, not by our SVD),
    toward its orthogonal projection; a target on the hull is hit."""
    normal = hyperplane_normal(HULL_POINTS)
    normal /= np.linalg.norm(normal)
    w = np.asarray(weights) / np.sum(weights)
    on_hull = w @ HULL_POINTS  # an affine (here convex) combination
    off_hull = on_hull + offset * normal
    distance = abs(normal @ (off_hull - HULL_POINTS[-1]))
    np.testing.assert_allclose(distance, offset, rtol=1e-9)
    state, z_T, _ = reach(HULL_TASK, ARM, x0, off_hull)
    np.testing.assert_allclose(np.sum(state.combinators), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(z_T - off_hull), distance, rtol=0, atol=REACH_TOL)
    np.testing.assert_allclose(z_T, off_hull - distance * normal, rtol=0, atol=REACH_TOL)
    _, z_T, _ = reach(HULL_TASK, ARM, x0, on_hull)
    np.testing.assert_allclose(z_T, on_hull, rtol=0, atol=REACH_TOL)


# ------------------------------------------------ the trivial solution (section 6)


def test_trivial_solution_reaches_the_same_output_state(reach, reach_with):
    """Non-redundant arm (m = p = 2): inverse kinematics, then section 5.1's
    n + 1 = 2m + 1 = 5 state primitives (`ChainPrimitives`), end on the same
    z_f as the 2p + 1 = 5 task primitives."""
    x0 = np.array([0.6, 1.7, 0.5, -0.8])
    q_f = np.array([1.0, 1.2])
    z_f = arm_output_target((*q_f, 0.3, -0.25))
    chain_controller, joint_task = trivial_solution(ARM, T, z_f, q_f + 0.1, feedback=GAIN)
    x_f = np.asarray(joint_task.targets[0])
    np.testing.assert_allclose(x_f[:2], q_f, atol=1e-9)  # the elbow branch of the guess
    state = chain_controller.init(x0, joint_task)
    z_trivial, _ = reach_with(chain_controller, ARM, x0, state)
    _, z_task, _ = reach(ARM_TASK, ARM, x0, z_f)
    np.testing.assert_allclose(z_trivial, z_f, rtol=0, atol=REACH_TOL)
    np.testing.assert_allclose(z_trivial, z_task, rtol=0, atol=2 * REACH_TOL)
    assert chain_controller.convergence_points.shape[0] == 2 * ARM.nq + 1 == 5
    assert ARM_TASK.primitives.convergence_points.shape[0] == 2 * ARM.ny + 1 == 5


def test_redundant_trivial_solution_needs_more_primitives():
    """m = 3, p = 2: the trivial solution needs n + 1 = 7 primitives, the task
    primitives 2p + 1 = 5 < n + 1 (section 6)."""
    chain_controller, _ = trivial_solution(PLANAR3, T, PLANAR_POINTS[0], np.array([0.1, 0.9, 0.9]))
    assert chain_controller.convergence_points.shape[0] == 2 * PLANAR3.nq + 1 == 7
    assert planar_task(0.0).primitives.convergence_points.shape[0] == 2 * PLANAR3.ny + 1 == 5


@pytest.mark.slow
def test_redundant_trivial_solution_reaches_the_same_output_state(reach, reach_with):
    """m = 3, p = 2: 7 state primitives via inverse kinematics (minimum-norm Newton
    from a guess, qd_f = J^+ y'_f) and 5 task primitives end on the same z_f."""
    x0 = np.array([0.1, 0.8, 0.9, 0.3, -0.2, 0.4])
    z_f = PLANAR_POINTS[0] + np.array([0.02, -0.03, 0.1, 0.05])
    chain_controller, joint_task = trivial_solution(
        PLANAR3,
        T,
        z_f,
        np.array([0.1, 0.9, 0.9]),
        feedback=np.hstack([-KP * np.eye(3), -KD * np.eye(3)]),
    )
    state = chain_controller.init(x0, joint_task)
    z_trivial, _ = reach_with(chain_controller, PLANAR3, x0, state)
    _, z_task, _ = reach(planar_task(NULL_DAMPING), PLANAR3, x0, z_f)
    np.testing.assert_allclose(z_trivial, z_f, rtol=0, atol=REACH_TOL)
    np.testing.assert_allclose(z_task, z_f, rtol=0, atol=REACH_TOL)


def test_inverse_kinematics_refuses_an_unreachable_output():
    with pytest.raises(ValueError, match="inverse kinematics did not reach"):
        inverse_kinematics_state(ARM, np.array([0.8, 0.0, 0.0, 0.0]), np.array([0.3, 1.0]))
