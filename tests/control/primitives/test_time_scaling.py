"""Time-scaled motion primitives (Nori & Frezza section 5.2, Prop. 6, eq. (30);
Appendix D, eqs. (62)-(63)): one fixed set of n + 2 primitives phi^k reaches any zf in
T / alpha with combinators lambda(zf, alpha)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.control.optimal.lq import MinimumJerk, integrator_chain, minimum_energy
from reachkit.control.primitives.chain_primitives import ChainPrimitives
from reachkit.control.primitives.time_scaling import (
    TimeScaledController,
    TimeScaledPrimitives,
    check_time_scaled_choice,
    combinator_rhs,
    denormalize_state,
    normalize_state,
    seed_convergence_points,
    seed_time_scales,
    time_scaled_combinator_matrix,
    time_scaled_combinators,
)
from reachkit.sim import closed_loop_reference, reference_solution
from reachkit.task import Task

T = 1.0
NQ = 2
N = 2 * NQ
ALPHAS = (0.5, 1.0, 1.7, 3.0)
ENERGY = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, NQ), T))
JERK = TimeScaledPrimitives(MinimumJerk(NQ, T))

# Gauss-Legendre on [0, tau] is exact for the polynomial integrands below (v is linear
# for minimum energy, cubic for minimum jerk, so (tau - s) v(s) has degree <= 4).
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)


def _final_state(v_of_t, z0, tau):
    """z(tau) of qdd = v from z0, exactly for polynomial v of degree <= 14:
    q(tau) = q0 + qd0 tau + int_0^tau (tau - s) v(s) ds, qd(tau) = qd0 + int v."""
    s = 0.5 * tau * (_NODES + 1.0)
    w = 0.5 * tau * _WEIGHTS
    v = jax.vmap(v_of_t)(jnp.asarray(s))  # (nodes, nq)
    q0, qd0 = z0[:NQ], z0[NQ:]
    q = q0 + qd0 * tau + ((tau - s) * w) @ v
    qd = qd0 + w @ v
    return jnp.concatenate([q, qd])


@eqx.filter_jit
def _reach(prims, z0, zf, alpha):
    """z(T / alpha) under eq. (63)'s v(t) = sum_k lambda_k(zf, alpha) phi^k(z0, z, alpha t)."""
    return _final_state(lambda t: prims.control(z0, z0, t, zf, alpha), z0, T / alpha)


@pytest.mark.parametrize("prims", [ENERGY, JERK], ids=["min_energy", "min_jerk"])
@pytest.mark.parametrize("alpha", ALPHAS)
def test_same_primitives_reach_random_targets_in_T_over_alpha(prims, alpha):
    rng = np.random.default_rng(int(10 * alpha))
    for _ in range(3):
        z0, zf = rng.normal(size=N), rng.normal(size=N)
        zT = _reach(prims, jnp.asarray(z0), jnp.asarray(zf), jnp.asarray(alpha))
        np.testing.assert_allclose(zT, zf, atol=1e-9)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_combined_control_equals_eq62(alpha):
    rng = np.random.default_rng(3)
    z0, zf = rng.normal(size=N), rng.normal(size=N)
    t = jnp.linspace(0.0, T / alpha, 7)
    combined = jax.vmap(lambda t: JERK.control(z0, z0, t, zf, alpha))(t)
    direct = jax.vmap(lambda t: JERK.scaled_direct(z0, zf, t, alpha))(t)
    np.testing.assert_allclose(combined, direct, atol=1e-9)


@eqx.filter_jit
def _alone(prims, z0, a, k):
    """z(T / a) under phi^k(z0, z, a t) alone (a and k traced: one compilation)."""
    return _final_state(lambda t: prims.primitives(z0, z0, a * t)[k], z0, T / a)


def test_each_primitive_at_its_own_scale_reaches_its_point():
    """phi^k(alpha_k t) alone drives z0 to zf^k in T / alpha_k (Appendix D)."""
    z0 = np.random.default_rng(4).normal(size=N)
    for k, (a, zk) in enumerate(zip(ENERGY.scales, ENERGY.convergence_points, strict=True)):
        zT = _alone(ENERGY, jnp.asarray(z0), a, jnp.asarray(k))
        np.testing.assert_allclose(zT, zk, atol=1e-9)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_combinators_solve_appendix_d_matrix_equation(alpha):
    rng = np.random.default_rng(5)
    zf = rng.normal(size=N)
    lam = ENERGY.combinators(zf, alpha)
    scales, points = np.asarray(ENERGY.scales), np.asarray(ENERGY.convergence_points)
    np.testing.assert_allclose(np.sum(lam * scales**2), alpha**2, atol=1e-12)
    np.testing.assert_allclose(np.sum(lam * scales), alpha, atol=1e-12)
    np.testing.assert_allclose((lam * scales**2) @ points[:, :NQ], alpha**2 * zf[:NQ], atol=1e-12)
    np.testing.assert_allclose((lam * scales) @ points[:, NQ:], alpha * zf[NQ:], atol=1e-12)
    matrix = time_scaled_combinator_matrix(scales, points)
    np.testing.assert_allclose(matrix @ lam, combinator_rhs(zf, alpha), atol=1e-12)
    # seed choice in closed form: lambda_k = alpha^2 q_f,k, alpha qd_f,k for k <= n; the
    # last two solve [[1, 4], [1, 2]] [l_{n+1}, l_{n+2}] = [alpha^2 (1 - S_q), alpha - a S_qd].
    np.testing.assert_allclose(lam[:NQ], alpha**2 * zf[:NQ], atol=1e-12)
    np.testing.assert_allclose(lam[NQ:N], alpha * zf[NQ:], atol=1e-12)
    jitted = jax.jit(time_scaled_combinators)(zf, alpha, scales, points)
    np.testing.assert_allclose(jitted, lam, atol=1e-12)


def test_seed_choice_defaults():
    np.testing.assert_array_equal(seed_time_scales(N), [1, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(seed_convergence_points(N)[N:], np.zeros((2, N)))
    assert (
        abs(
            np.linalg.det(
                np.asarray(
                    time_scaled_combinator_matrix(seed_time_scales(N), seed_convergence_points(N))
                )
            )
        )
        > 1
    )


def test_singular_or_malformed_choice_raises():
    problem = minimum_energy(*integrator_chain(2, NQ), T)
    points = seed_convergence_points(N)
    with pytest.raises(ValueError, match="singular"):
        TimeScaledPrimitives(problem, scales=np.ones(N + 2))  # rows alpha^2, alpha equal
    with pytest.raises(ValueError, match="singular"):
        check_time_scaled_choice(seed_time_scales(N), np.zeros((N + 2, N)))
    with pytest.raises(ValueError, match="n \\+ 2"):
        check_time_scaled_choice(np.ones(N + 1), points[: N + 1])
    with pytest.raises(ValueError, match="> 0"):
        check_time_scaled_choice(-seed_time_scales(N), points)
    with pytest.raises(ValueError, match="double integrator"):
        A, B = integrator_chain(2, NQ)
        TimeScaledPrimitives(minimum_energy(A - 0.5 * jnp.eye(N), B, T))  # damped, not (29)


@eqx.filter_jit
def _reference_chain(arm, prims, x0, xf, alpha):
    """x(T / alpha) of the arm under u = M v + C qd + N, the adaptive reference (u at
    every instant)."""

    def control(x, t):
        return prims.chain_control(arm, x0, x, t, xf, alpha)

    return closed_loop_reference(arm, control, x0, T / alpha)


@eqx.filter_jit
def _chain_checks(arm, prims, x0, xf, alpha):
    """(sum of the chain weights, eq. (30) as sum_k w_k Phi^k, as M v + C qd + N, x(T/a))."""
    w = prims.chain_combinators(xf, alpha)
    x, t = x0 + 0.1, 0.2 / alpha
    superposed = w @ prims.chain_primitives(arm, x0, x, alpha * t)
    direct = prims.chain_control(arm, x0, x, t, xf, alpha)
    return jnp.sum(w), superposed, direct, _reference_chain(arm, prims, x0, xf, alpha)


@pytest.mark.slow
def test_chain_version_reaches_target_and_weights_sum_to_one():
    arm = plants.get("nori_frezza_arm")
    assert arm.nq == NQ
    rng = np.random.default_rng(6)
    x0, xf = jnp.asarray(0.3 * rng.normal(size=N)), jnp.asarray(0.3 * rng.normal(size=N))
    for alpha in (0.5, 3.0):
        total, superposed, direct, xT = _chain_checks(arm, ENERGY, x0, xf, jnp.asarray(alpha))
        np.testing.assert_allclose(total, 1.0, atol=1e-12)
        np.testing.assert_allclose(superposed, direct, atol=1e-9)
        # the reference's error: below 1e-10 (tolerance 1e-12, a few steps, |x| < 2)
        np.testing.assert_allclose(xT, xf, rtol=0, atol=1e-10)


# ---------------------------------------------------------------------------------------
# TimeScaledController: eq. (30) on a chain, u = M(q) v + C qd + N with v of eq. (63).

ARM = plants.get("nori_frezza_arm")
PLANAR3 = plants.get("planar_family", n=3)
SAMPLES = 50  # saved states per movement, whatever its duration T / alpha
GAIN = np.hstack([-100.0 * np.eye(NQ), -20.0 * np.eye(NQ)])  # e'' + 20 e' + 100 e = 0


def _rollout(pair, x0, xf, alpha):
    """States (SAMPLES + 1, 2 m) of the plant under `TimeScaledController(model, prims,
    alpha)` from x0 to the task x_f in T / alpha, at the times k T / (alpha SAMPLES), by
    the adaptive reference with the control evaluated at every instant (the
    continuous-time law of Prop. 6, no sample-and-hold). alpha is traced: one
    compilation serves every alpha, x0 and x_f."""
    plant, model, prims = pair
    controller = TimeScaledController(model, prims, alpha)
    state = controller.init(x0, Task.reach(xf, controller.movement_time, space="joint"))
    times = jnp.linspace(0.0, controller.movement_time, SAMPLES + 1)

    return closed_loop_reference(
        plant,
        lambda x, t: controller.step(state, x, t)[0],
        x0,
        controller.movement_time,
        saveat_times=times,
    )


def _unscaled_rollout(pair, x0, xf):
    """States (SAMPLES + 1, 2 m) under section 5.1's `ChainPrimitives` (n + 1 primitives,
    movement time T) at the times k T / SAMPLES: an independent implementation of the
    alpha = 1 reach."""
    plant, controller = pair
    state = controller.init(x0, Task.reach(xf, T, space="joint"))
    times = jnp.linspace(0.0, T, SAMPLES + 1)

    return closed_loop_reference(
        plant, lambda x, t: controller.step(state, x, t)[0], x0, T, saveat_times=times
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    "chain, prims",
    [
        (ARM, ENERGY),
        pytest.param(ARM, JERK, marks=pytest.mark.slow),
        (PLANAR3, None),
    ],
    ids=["arm-min_energy", "arm-min_jerk", "planar3-min_energy"],
)
def test_controller_reaches_target_at_T_over_alpha(fast_jit, chain, prims):
    """x(T / alpha) = x_f for alpha in {0.5, 1, 1.7, 3}: the reference's error only
    (tolerance 1e-12 per step; below 1e-10 over the reach, 1e-14 measured), with one
    compilation for every alpha (alpha is traced)."""
    m = chain.nq
    if prims is None:
        prims = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, m), T))
    rng = np.random.default_rng(11 + m)
    q0 = np.concatenate([[0.3], np.full(m - 1, 0.8)])  # elbows bent: away from q = 0
    x0 = jnp.asarray(np.concatenate([q0, 0.2 * rng.normal(size=m)]))
    xf = jnp.asarray(np.concatenate([q0 + 0.5 * rng.normal(size=m), 0.3 * rng.normal(size=m)]))
    for alpha in ALPHAS:
        states = np.asarray(fast_jit(_rollout)((chain, chain, prims), x0, xf, alpha))
        assert np.all(np.isfinite(states))
        np.testing.assert_allclose(states[-1], xf, rtol=0, atol=1e-10, err_msg=f"alpha = {alpha}")


_angle = st.floats(-1.0, 1.0)
_elbow = st.floats(0.4, 2.0)  # away from the straight arm (q2 = 0)
_speed = st.floats(-0.5, 0.5)
_state = st.tuples(_angle, _elbow, _speed, _speed).map(np.array)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(_state, _state, st.sampled_from(ALPHAS) | st.floats(0.4, 3.5))
def test_trajectory_is_the_unscaled_reach_time_compressed(fast_jit, x0, xf, alpha):
    """Prop. 6 / Appendix D's observation on the arm: q_alpha(t) = q_1(alpha t) and
    qd_alpha(t) = alpha qd_1(alpha t), where q_1 is section 5.1's reach in T (the
    `ChainPrimitives`, independent code) between the velocity-rescaled states
    D_alpha x = [q, qd / alpha]. Sample k is the same normalized time k T / SAMPLES in
    both runs."""
    scaled = np.asarray(
        fast_jit(_rollout)((ARM, ARM, ENERGY), jnp.asarray(x0), jnp.asarray(xf), alpha)
    )
    unscaled = np.asarray(
        fast_jit(_unscaled_rollout)(
            (ARM, ChainPrimitives(ARM, T)),
            normalize_state(jnp.asarray(x0), alpha, NQ),
            normalize_state(jnp.asarray(xf), alpha, NQ),
        )
    )
    np.testing.assert_allclose(scaled[-1], xf, rtol=0, atol=1e-10)
    np.testing.assert_allclose(scaled[:, :NQ], unscaled[:, :NQ], atol=1e-9)
    np.testing.assert_allclose(scaled[:, NQ:], alpha * unscaled[:, NQ:], atol=1e-9 * alpha)


def _probe(pair, x0, x, xf, s, alphas):
    """Per alpha (vmapped, so alpha is traced): the controller's torque at (x, t = s /
    alpha); its `step`; eq. (30) as Appendix D's K + 1 weighted primitives; the sum of
    those weights; and the torques along the scaled nominal of a rest-to-rest reach to
    q_f = xf[:m] at the normalized times s (S,)."""
    model, prims = pair
    m = model.nq

    def one(alpha):
        c = TimeScaledController(model, prims, alpha)
        t = s[1] / alpha
        state = c.init(x0, Task.reach(xf, c.movement_time, space="joint"))
        weights = prims.chain_combinators(xf, alpha)
        superposed = weights @ prims.chain_primitives(model, x0, x, alpha * t)
        rest = jnp.concatenate([x0[:m], jnp.zeros(m)])
        goal = jnp.concatenate([xf[:m], jnp.zeros(m)])
        nominal = jax.vmap(lambda si: prims.problem.nominal_state(rest, goal, si))(s)
        on_path = denormalize_state(nominal, alpha, m)  # [q_1(alpha t), alpha qd_1(alpha t)]
        torques = jax.vmap(lambda xk, si: c.control(rest, xk, si / alpha, xf[:m]))(on_path, s)
        return {
            "control": c.control(x0, x, t, xf),
            "step": c.step(state, x, t)[0],
            "superposed": superposed,
            "weight_sum": jnp.sum(weights),
            "combinators": c.combinators(xf),
            "rest_combinators": c.combinators(xf[:m]),
            "rest_reference": c.combinators(jnp.concatenate([xf[:m], jnp.zeros(m)])),
            "torques": torques,
        }

    return jax.vmap(one)(alphas)


def test_controller_is_eq30_and_its_torque_scales_as_alpha_squared(fast_jit):
    """u = M v + C qd + N equals eq. (30) with Appendix D's K + 1 weights (sum one); q_f
    alone means rest at q_f; and on a rest-to-rest reach u_alpha(t) = alpha^2 u_1(alpha t)
    exactly, because N = 0 for this arm (Table 2) and C(q, qd) qd is quadratic in
    qd = alpha qd_1 (with gravity or friction it would not be)."""
    rng = np.random.default_rng(12)
    x0, x, xf = (jnp.asarray(0.3 * rng.normal(size=N)) for _ in range(3))
    x0 = x0.at[1].add(1.0)  # elbow bent
    s = jnp.linspace(0.0, T, 9)
    alphas = jnp.array(ALPHAS)
    out = {k: np.asarray(v) for k, v in fast_jit(_probe)((ARM, JERK), x0, x, xf, s, alphas).items()}
    np.testing.assert_allclose(out["weight_sum"], 1.0, atol=1e-12)
    np.testing.assert_allclose(out["control"], out["superposed"], atol=1e-12)
    np.testing.assert_allclose(out["step"], out["control"], atol=1e-12)
    np.testing.assert_allclose(out["rest_combinators"], out["rest_reference"], atol=1e-15)
    for i, alpha in enumerate(ALPHAS):
        np.testing.assert_allclose(out["combinators"][i], JERK.combinators(xf, alpha), atol=1e-12)
        np.testing.assert_allclose(
            out["torques"][i], alpha**2 * out["torques"][ALPHAS.index(1.0)], rtol=1e-10, atol=1e-13
        )
    assert np.abs(out["torques"]).max() > 0.1  # a real movement, not zeros


def test_controller_rejects_bad_inputs():
    with pytest.raises(TypeError, match="mechanical plant"):
        TimeScaledController(plants.get("double_integrator", dim=2), ENERGY, 1.0)
    with pytest.raises(TypeError, match="TimeScaledPrimitives"):
        TimeScaledController(ARM, ChainPrimitives(ARM, T), 1.0)
    with pytest.raises(ValueError, match="nq = 3"):
        TimeScaledController(
            ARM, TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 3), T)), 1.0
        )
    for alpha in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="alpha"):
            TimeScaledController(ARM, ENERGY, alpha)
    with pytest.raises(ValueError, match="alpha"):
        TimeScaledController(ARM, ENERGY, [1.0, 2.0])
    c = TimeScaledController(ARM, ENERGY, 2.0)
    x0 = jnp.zeros(N)
    with pytest.raises(ValueError, match="T / alpha"):
        c.init(x0, Task.reach([0.1, 0.2], T, space="joint"))  # T, not T / alpha = 0.5 s
    with pytest.raises(ValueError, match="joint-space"):
        c.init(x0, Task.reach([0.1, 0.2], T / 2))  # an output task
    with pytest.raises(ValueError, match="joint-space"):
        c.init(x0, Task.reach([0.1, 0.2, 0.3], T / 2, space="joint"))
    with pytest.raises(ValueError, match="x0"):
        c.init(jnp.zeros(3), Task.reach([0.1, 0.2], T / 2, space="joint"))
    assert float(c.movement_time) == 0.5


# ---------------------------------------------------------------------------------------
# Feedback on the time-scaled nominal trajectory (module docstring).

FEEDBACK = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, NQ), T), feedback=GAIN)


def _state_by_quadrature(v_of_t, z0, t):
    """z(t) of qdd = v(t) from z0, exact for the polynomial v of eq. (62)."""
    return _final_state(v_of_t, z0, t)


@pytest.mark.parametrize("prims", [FEEDBACK, JERK], ids=["min_energy", "min_jerk"])
@pytest.mark.parametrize("alpha", ALPHAS)
def test_primitive_nominals_combine_to_the_scaled_nominal(prims, alpha):
    """sum_k lambda_k a_k^2 q_d^k(alpha t) = alpha^2 q_d(t) and sum_k lambda_k a_k
    qd_d^k(alpha t) = alpha qd_d(t), z_d(t) the state eq. (62) drives z0 to by t, here
    by exact quadrature of (62)'s v (independent of the state gains N1, N2)."""
    rng = np.random.default_rng(int(7 * alpha))
    z0, zf = jnp.asarray(rng.normal(size=N)), jnp.asarray(rng.normal(size=N))
    for t in np.linspace(0.0, T / alpha, 5):
        direct = _state_by_quadrature(lambda s: prims.scaled_direct(z0, zf, s, alpha), z0, t)
        np.testing.assert_allclose(prims.trajectory(z0, t, zf, alpha), direct, atol=1e-10)
        np.testing.assert_allclose(prims.scaled_nominal(z0, zf, t, alpha), direct, atol=1e-10)
    # The plain sum does not give it unless the lambda_k sum to one: for the seed's
    # scales (1, ..., 1, 2) the first two rows give sum_k lambda_k = alpha (3 - alpha) / 2,
    # one only for alpha = 1 (and 2).
    lam = prims.combinators(zf, alpha)
    np.testing.assert_allclose(jnp.sum(lam), alpha * (3 - alpha) / 2, atol=1e-12)
    if alpha != 1.0:
        t = 0.5 * T / alpha
        plain = lam @ prims.nominal(z0, alpha * t)
        assert np.max(np.abs(plain - prims.scaled_nominal(z0, zf, t, alpha))) > 1e-3


@eqx.filter_jit
def _feedforward_alone(prims, z0, a, k, t):
    """z(t) under the feedforward zeta^k(z0, a t') alone (a, k and t traced)."""
    return _final_state(lambda tt: prims.feedforward(z0, a * tt)[k], z0, t)


def test_each_primitive_nominal_is_its_own_scaled_reach():
    """z_d^k(z0, s) is the state phi^k(alpha_k t) alone reaches at t = s / alpha_k:
    by quadrature of the feedforward primitive, and z_d^k(z0, T) = zf^k."""
    z0 = jnp.asarray(np.random.default_rng(8).normal(size=N))
    for k, a in enumerate(np.asarray(FEEDBACK.scales)):
        for s in (0.3, T):
            alone = _feedforward_alone(FEEDBACK, z0, jnp.asarray(a), jnp.asarray(k), s / a)
            np.testing.assert_allclose(FEEDBACK.nominal(z0, s)[k], alone, atol=1e-10)
    np.testing.assert_allclose(FEEDBACK.nominal(z0, T), FEEDBACK.convergence_points, atol=1e-10)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_combined_feedback_is_the_time_scaled_gain_on_the_scaled_nominal(alpha):
    """sum_k lambda_k phi^k(z0, z, alpha t) = v of (62) + [a^2 G_q, a G_qd](z - z_d(t))."""
    rng = np.random.default_rng(9)
    z0, zf = jnp.asarray(rng.normal(size=N)), jnp.asarray(rng.normal(size=N))
    scaled_gain = np.hstack([alpha**2 * GAIN[:, :NQ], alpha * GAIN[:, NQ:]])
    for t in np.linspace(0.0, T / alpha, 4):
        z = jnp.asarray(rng.normal(size=N))
        expected = FEEDBACK.scaled_direct(z0, zf, t, alpha) + scaled_gain @ (
            z - FEEDBACK.scaled_nominal(z0, zf, t, alpha)
        )
        np.testing.assert_allclose(FEEDBACK.control(z0, z, t, zf, alpha), expected, atol=1e-10)
        np.testing.assert_allclose(FEEDBACK.scaled_feedback_gain(t, alpha), scaled_gain)
        # On the nominal the feedback vanishes: the feedforward control (62) alone.
        on_path = FEEDBACK.scaled_nominal(z0, zf, t, alpha)
        np.testing.assert_allclose(
            FEEDBACK.control(z0, on_path, t, zf, alpha), ENERGY.control(z0, on_path, t, zf, alpha)
        )


@eqx.filter_jit
def _double_integrator_closed_loop(prims, z_planned, z_start, zf, alpha, samples=100):
    """Normalized states D_alpha z (samples + 1, n) of qdd = v(63) planned from z_planned
    but started at z_start, by the adaptive reference with v at every instant, saved at
    the normalized times k T / samples."""

    def f(z, t):
        v = prims.control(z_planned, z, t, zf, alpha)
        return jnp.concatenate([z[NQ:], v])

    times = jnp.linspace(0.0, T / alpha, samples + 1)
    states = reference_solution(f, z_start, T / alpha, saveat_times=times)
    return normalize_state(states, alpha, NQ)


@pytest.mark.slow
def test_time_scaled_feedback_closed_loop_is_alpha_invariant_in_normalized_time():
    """Started off the planned state, the time-scaled feedback corrects the error the
    same way for every alpha: D_alpha z(s / alpha) is the alpha = 1 closed loop from
    D_alpha z_start (planned from D_alpha z0). Without feedback the error stays."""
    rng = np.random.default_rng(10)
    z0, zf = rng.normal(size=N), rng.normal(size=N)
    offset = np.array([0.05, -0.04, 0.0, 0.0])  # start 50 mrad off the plan
    for alpha in ALPHAS:
        alpha = jnp.asarray(alpha)
        scaled = _double_integrator_closed_loop(
            FEEDBACK, jnp.asarray(z0), jnp.asarray(z0 + offset), jnp.asarray(zf), alpha
        )
        unscaled = _double_integrator_closed_loop(
            FEEDBACK,
            normalize_state(jnp.asarray(z0), alpha, NQ),
            normalize_state(jnp.asarray(z0 + offset), alpha, NQ),
            normalize_state(jnp.asarray(zf), alpha, NQ),
            jnp.asarray(1.0),
        )
        np.testing.assert_allclose(scaled, unscaled, atol=1e-10)
        open_loop = _double_integrator_closed_loop(
            ENERGY, jnp.asarray(z0), jnp.asarray(z0 + offset), jnp.asarray(zf), alpha
        )
        final = denormalize_state(scaled[-1], alpha, NQ)
        final_open = denormalize_state(open_loop[-1], alpha, NQ)
        # Feedforward alone: the offset is carried to the end unchanged (linear system).
        np.testing.assert_allclose(final_open[:NQ] - zf[:NQ], offset[:NQ], atol=1e-9)
        assert np.max(np.abs(final[:NQ] - zf[:NQ])) < 0.2 * np.max(np.abs(offset))


def test_feedback_gain_shape_is_checked():
    with pytest.raises(ValueError, match="feedback gain"):
        TimeScaledPrimitives(minimum_energy(*integrator_chain(2, NQ), T), feedback=np.ones((2, 2)))
