"""The multi-referential controller (Hersch-Billard section 3.5, eqs. 19-27).

One step against eqs. (19)-(27) written out in NumPy; the pure joint limit
gamma = 0 against the lone VITE; reaches from random starts to round-off with
theta_T on the target manifold; eq. (28) and the joint stops; the length unit of
the weights; the decaying gamma (section 3.8); the default inputs (section 3.9);
a ramp target's VITE lag; a 7-DOF chain from URDF; the validation.

Every hoap2 rollout goes through one jitted `rollout` of STEPS steps (the controller
is traced, so gamma, length_unit, base and the VITE's parameters do not
recompile; `joint_limit_avoidance` is static and compiles a second one).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control.multiref import Vite, analytic_manifold, numerical_manifold
from reachkit.control.multiref.controller import MultiReferential, MultirefState, reach_error
from reachkit.plants import get, load_urdf
from reachkit.plants.chain import Chain

ARM = get("hoap2_arm")
MANIFOLD = analytic_manifold(ARM)
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
#: Steps of every rollout: the VITE's error decays by |lambda| = sqrt(1 - alpha tau) =
#: 0.959 per step at the seed's alpha = 0.08 (vite.py), 0.959^1200 < 1e-21.
STEPS = 1200
EPS = np.finfo(float).eps


@eqx.filter_jit
def rollout(controller, state, x_targets, xd_targets):
    return controller.rollout(state, x_targets, xd_targets)


def run(controller, state, xd_target=None):
    """STEPS steps from `state` toward its target, moving at xd_target [m/step]."""
    xd = np.zeros(controller.chain.ny) if xd_target is None else np.asarray(xd_target)
    k = np.arange(STEPS)[:, None]
    x_targets = np.asarray(state.x_target) + k * float(controller.vite.tau) * xd
    return rollout(
        controller, state, jnp.asarray(x_targets), jnp.asarray(np.broadcast_to(xd, x_targets.shape))
    )


def inside(rng, low=0.05, high=0.95, chain=ARM):
    lower, upper = np.asarray(chain.lower), np.asarray(chain.upper)
    return lower + rng.uniform(low, high, chain.nq) * (upper - lower)


# Eager chain kinematics dispatch op by op (seconds a call on a busy machine): jit them.
_FK = jax.jit(lambda q: ARM.fk(q))
_JACOBIAN = jax.jit(lambda q: ARM.output_jacobian(q))
_FK_BATCH = jax.jit(jax.vmap(lambda q: ARM.fk(q)))
#: retarget (keep, project or re-sample theta_T) on each of a rollout's states.
_RETARGET = eqx.filter_jit(
    lambda controller, states: jax.vmap(controller.retarget)(states, states.x_target)
)


def output(theta):
    return np.asarray(_FK(jnp.asarray(theta)))


def jac(theta):
    return np.asarray(_JACOBIAN(jnp.asarray(theta)))


@eqx.filter_jit
def init(controller, theta0, x_target):
    return controller.init(theta0, x_target)


@eqx.filter_jit
def final_error(controller, states, x_target):
    return reach_error(controller, states, x_target)[-1]


# ------------------------------------------------------------ one step by hand


def hand_step(controller, state, xd_target):
    """Eqs. (19)-(27) in NumPy (theta_T on the manifold: no re-sampling), with
    eq. (28)'s weights, W_x^-1 = length_unit^2 I and the joint stops."""
    alpha, beta, tau = (
        float(v) for v in (controller.vite.alpha, controller.vite.beta, controller.vite.tau)
    )
    theta, theta_dot, x_dot = (np.asarray(v) for v in (state.theta, state.theta_dot, state.x_dot))
    theta_target, x_target = np.asarray(state.theta_target), np.asarray(state.x_target)
    gamma, base, unit = (
        float(state.gamma),
        np.asarray(controller.base),
        float(controller.length_unit),
    )
    J = jac(theta)
    theta_dot_d = theta_dot + tau * alpha * (-theta_dot + beta * (theta_target - theta))  # (19-20)
    x_dot_d = x_dot + tau * alpha * (-x_dot + beta * (x_target - output(theta)))  # (21-22)
    s = (theta - LOWER) / (UPPER - LOWER)
    w_theta_inv = gamma * base * (1 - np.cos(2 * np.pi * s)) / 2  # (28)
    gram = unit**2 * np.eye(3) + J @ np.diag(w_theta_inv) @ J.T
    theta_dot = theta_dot_d + w_theta_inv * (J.T @ np.linalg.solve(gram, x_dot_d - J @ theta_dot_d))
    theta_next = np.clip(theta + tau * theta_dot, LOWER, UPPER)  # (25), joint stops
    theta_dot = (theta_next - theta) / tau
    J_T = jac(theta_target)
    pinv = J_T.T @ np.linalg.inv(J_T @ J_T.T)
    theta_target = (
        theta_target
        + (pinv @ J_T - np.eye(4)) @ (theta_target - theta_next)
        + pinv @ (tau * xd_target + x_target - output(theta_target))
    )  # (27)
    return {
        "theta": theta_next,
        "theta_dot": theta_dot,
        "x_dot": J @ theta_dot,  # (24)
        "theta_target": np.clip(theta_target, LOWER, UPPER),
        "x_target": x_target + tau * xd_target,
        "gamma": gamma * float(controller.gamma_decay),
    }


def random_state(rng, controller):
    """A moving state with theta_T on the manifold of x_T = K(theta_T), away from the
    gimbal configuration (sigma_min(J_T) >= 0.03 m, so eq. (27)'s inverse is well
    conditioned)."""
    while True:
        theta_target = inside(rng, 0.2, 0.8)
        if np.linalg.svd(jac(theta_target), compute_uv=False)[-1] >= 0.03:
            break
    return MultirefState(
        jnp.asarray(inside(rng, 0.1, 0.9)),
        jnp.asarray(rng.normal(0, 0.02, 4)),
        jnp.asarray(rng.normal(0, 0.004, 3)),
        jnp.asarray(theta_target),
        jnp.asarray(output(theta_target)),
        jnp.asarray(rng.uniform(0, 2.0)),
        jnp.asarray(True),
        jnp.asarray(False),
        jnp.asarray(False),
        jnp.asarray(0, jnp.int32),
    )


@pytest.mark.slow
def test_one_step_is_eqs_19_to_27_written_out():
    rng = np.random.default_rng(0)
    for trial in range(4):
        controller = MultiReferential(
            MANIFOLD,
            vite=Vite(rng.uniform(0.02, 0.5), rng.uniform(0.01, 0.2), rng.uniform(0.5, 1.5)),
            gamma=1.0,
            length_unit=rng.uniform(0.3, 2.0),
            base=rng.uniform(0.5, 2.0, 4),
            gamma_decay=rng.uniform(0.9, 1.0),
        )
        state = random_state(rng, controller)
        xd_target = rng.normal(0, 0.003, 3)
        after = jax.tree.map(lambda a: a[0], run(controller, state, xd_target))
        # Round-off: cond(J_T)^2 <= 50 and cond(J_m^#) <= 1 + 2 max(base) |J|^2 / unit^2,
        # times eps on quantities below 2 rad: 1e-12 bounds both.
        for name, expected in hand_step(controller, state, xd_target).items():
            np.testing.assert_allclose(
                np.asarray(getattr(after, name)),
                expected,
                rtol=0,
                atol=1e-12,
                err_msg=f"{trial} {name}",
            )
        assert int(after.steps) == 1 and not bool(after.reinitialized)
        # Eq. (24): the coherent velocity pair, x_dot = J theta_dot, at the step's J.
        np.testing.assert_allclose(
            np.asarray(after.x_dot), jac(state.theta) @ np.asarray(after.theta_dot), atol=1e-15
        )


def test_gamma_zero_is_the_joint_vite_alone():
    """W_theta^-1 = 0: theta_dot = theta_dot_d (eq. 23), the VITE of eqs. (19)-(20), (25)
    toward theta_T. From rest with theta_0 - theta_T in the row space of J_T, theta
    moves on the segment to theta_T, eq. (27)'s null-space term vanishes and theta_T
    stays put: theta is the lone VITE toward a fixed theta_T (`Vite.rollout`, written
    out in NumPy here)."""
    controller = MultiReferential(MANIFOLD, gamma=0.0)
    rng = np.random.default_rng(1)
    theta_target = inside(rng, 0.4, 0.6)
    offset = jac(theta_target).T @ rng.normal(size=3)
    theta0 = theta_target + 0.5 * offset / np.abs(offset).max()
    state = eqx.tree_at(
        lambda s: s.theta_target,
        init(controller, theta0, output(theta_target)),
        jnp.asarray(theta_target),
    )
    states = run(controller, state)
    vite = controller.vite
    alpha, beta, tau = float(vite.alpha), float(vite.beta), float(vite.tau)
    positions, velocities = [theta0], [np.zeros(4)]
    for _ in range(STEPS):  # eqs. (19), (20), (25)
        velocity = velocities[-1] + tau * alpha * (
            -velocities[-1] + beta * (theta_target - positions[-1])
        )
        positions.append(positions[-1] + tau * velocity)
        velocities.append(velocity)
    positions, velocities = np.asarray(positions), np.asarray(velocities)
    # Round-off: theta_T random-walks along the manifold by |J_T^+| eps |x| < 2e-15 rad
    # a step (|J_T^+| < 1 / 0.03 m^-1 here, |x| < 0.2 m), theta follows it: over
    # STEPS steps below 5e-12 rad.
    np.testing.assert_allclose(np.asarray(states.theta), positions[1:], rtol=0, atol=5e-12)
    np.testing.assert_allclose(np.asarray(states.theta_dot), velocities[1:], rtol=0, atol=5e-12)
    np.testing.assert_allclose(
        np.asarray(states.theta_target), theta_target[None].repeat(STEPS, 0), atol=5e-12
    )
    assert not np.any(np.asarray(states.reinitialized))


@pytest.fixture(scope="module")
def reaches():
    """Reaches with the seed's gamma = 0.05 (metres) from random starts in the box to
    K of random configurations."""
    controller = MultiReferential(MANIFOLD, gamma=0.05)
    rng = np.random.default_rng(2)
    out = []
    for _ in range(4):
        x_target = output(inside(rng))
        states = run(controller, init(controller, inside(rng), x_target))
        out.append((x_target, states))
    return controller, out


def test_reaches_from_random_starts_end_on_target_to_round_off(reaches):
    controller, runs = reaches
    for x_target, states in runs:
        error = float(final_error(controller, states, x_target))
        # The closed loop's error decays below 0.959^STEPS of the initial 0.4 m; what
        # is left is fk's round-off (eps times the 0.2 m reach, amplified by the loop):
        # 1e-12 m.
        assert error < 1e-12, error
        assert np.all(np.asarray(states.found))
        theta = np.asarray(states.theta)
        assert np.all((theta >= LOWER) & (theta <= UPPER))


def test_theta_target_stays_on_the_target_manifold(reaches):
    """Each step's `advance` uses a theta_T within drift_tol of the manifold (by an
    independent fk): the previous step's theta_T after `retarget` (kept, projected back
    or re-sampled)."""
    controller, runs = reaches
    for x_target, states in runs:
        used = _RETARGET(controller, states)
        drift = np.linalg.norm(np.asarray(_FK_BATCH(used.theta_target)) - x_target, axis=-1)
        assert np.all(drift <= controller.drift_tol), drift.max()
        final = np.linalg.norm(np.asarray(_FK_BATCH(states.theta_target[-1:])) - x_target)
        assert final <= controller.drift_tol


_SAMPLES = jax.jit(jax.vmap(MANIFOLD.sample))


def margin_only_target(controller, rng):
    """A reachable target (K of a configuration in the joint box) whose valid manifold
    samples all lie in the margin outside `target_box`: drawn from batches of random
    configurations."""
    lower, upper = (np.asarray(b) for b in controller.target_box)
    for _ in range(20):
        targets = np.asarray(_FK_BATCH(jnp.asarray(LOWER + rng.random((256, 4)) * (UPPER - LOWER))))
        samples, valid = (np.asarray(a) for a in _SAMPLES(jnp.asarray(targets)))
        inside = valid & np.all((samples >= lower) & (samples <= upper), axis=-1)
        margin_only = valid.any(axis=1) & ~inside.any(axis=1)
        if margin_only.any():
            return targets[np.argmax(margin_only)]
    raise AssertionError("no margin-only target in 5120 random ones")


def test_a_target_reachable_only_in_the_margin_is_reached_without_re_sampling():
    """theta_T starts on the manifold in the margin (`closest_target` falls back to the
    valid samples outside `target_box`) and eq. (27) keeps it there (`box_around`): no
    step re-samples, theta_T stays on the manifold, the reach ends on target. Forced
    into `target_box` instead, theta_T would leave the manifold every step (its drift
    re-sampling it back into the margin)."""
    controller = MultiReferential(MANIFOLD, gamma=0.05)
    rng = np.random.default_rng(5)
    x_target = margin_only_target(controller, rng)
    state = init(controller, inside(rng, 0.3, 0.7), x_target)
    lower, upper = controller.target_box
    outside = (state.theta_target < lower) | (state.theta_target > upper)
    assert bool(state.found) and bool(jnp.any(outside))
    states = run(controller, state)
    assert not np.any(np.asarray(states.reinitialized))
    used = _RETARGET(controller, states)
    drift = np.linalg.norm(np.asarray(_FK_BATCH(used.theta_target)) - x_target, axis=-1)
    assert np.all(drift <= controller.drift_tol), drift.max()
    # As in test_reaches_from_random_starts_end_on_target_to_round_off: 0.959^STEPS of
    # the initial distance, and fk's round-off amplified by the loop.
    assert final_error(controller, states, x_target) < 1e-12


# ------------------------------------------------------------ eq. (28) and the stops

#: A reach whose straight hand path passes 0.034 m from the shoulder, closer than
#: the elbow's stop allows (0.108 m at EB = -115 deg): (start, target configuration)
#: [rad].
NEAR_SHOULDER = (
    np.array([-1.234, -2.456, 0.494, -0.876]),
    np.array([-0.764, -0.293, -0.977, -0.985]),
)
#: A gamma [rad^2 / m^2] at which the Cartesian VITE dominates (gamma |J|^2 ~ 8).
#: Eq. (28) keeps the stops idle only while gamma is moderate: near a limit the ratio
#: is ~ gamma pi^2 s^2 (s the distance to the limit over the range), so at larger
#: gamma the joint still arrives there with the velocity of the Cartesian VITE.
GAMMA_CARTESIAN = 200.0


@pytest.mark.parametrize("avoid", [True, False])
def test_the_joint_stops_act_only_without_eq28(avoid):
    controller = MultiReferential(MANIFOLD, gamma=GAMMA_CARTESIAN, joint_limit_avoidance=avoid)
    start, goal = NEAR_SHOULDER
    states = run(controller, init(controller, start, output(goal)))
    assert np.any(np.asarray(states.clipped)) == (not avoid)
    assert final_error(controller, states, output(goal)) < 1e-12
    if avoid:  # and toward random targets inside the box
        rng = np.random.default_rng(3)
        for _ in range(2):
            x_target = output(inside(rng, 0.1, 0.9))
            states = run(controller, init(controller, inside(rng, 0.1, 0.9), x_target))
            assert not np.any(np.asarray(states.clipped))


# ------------------------------------------------------------ units, decay, inputs


def test_length_unit_scales_gamma_by_its_square():
    """Eq. (14) depends on the weights through their ratio only: (w_theta_inv, w_x_inv)
    = (g m(theta), L^2) and (g / L^2 m(theta), 1) give the same theta_dot. With L and
    g powers of two every product scales exactly, so the rollouts agree bitwise."""
    rng = np.random.default_rng(4)
    a = MultiReferential(MANIFOLD, gamma=2.0, length_unit=0.5)
    b = MultiReferential(MANIFOLD, gamma=8.0, length_unit=1.0)
    theta0, x_target = inside(rng), output(inside(rng))
    first, second = run(a, init(a, theta0, x_target)), run(b, init(b, theta0, x_target))
    for name in ("theta", "theta_dot", "x_dot", "theta_target"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name), err_msg=name)
    # And the unit matters: gamma 2 in metres is another controller (far above the
    # 1e-12 rad of round-off).
    c = MultiReferential(MANIFOLD, gamma=2.0, length_unit=1.0)
    third = run(c, init(c, theta0, x_target))
    assert np.abs(np.asarray(third.theta - first.theta)).max() > 1e-6


def test_gamma_decays_geometrically():
    controller = MultiReferential(MANIFOLD, gamma=0.3, gamma_decay=0.99)
    rng = np.random.default_rng(5)
    states = run(controller, init(controller, inside(rng), output(inside(rng))))
    expected = np.empty(STEPS)
    gamma = 0.3
    for k in range(STEPS):
        gamma *= 0.99
        expected[k] = gamma
    np.testing.assert_array_equal(np.asarray(states.gamma), expected)


def test_default_target_policies():
    rest = LOWER + 0.3 * (UPPER - LOWER)
    controller = MultiReferential(MANIFOLD, rest=rest)
    rng = np.random.default_rng(6)
    theta, x_target = inside(rng), output(inside(rng))
    state = init(controller, theta, x_target)
    default = eqx.filter_jit(lambda c, s, policy: c.default_target(s, policy))
    np.testing.assert_array_equal(default(controller, state, "last"), x_target)
    np.testing.assert_allclose(default(controller, state, "current"), output(theta), atol=1e-16)
    np.testing.assert_allclose(default(controller, state, "rest"), output(rest), atol=1e-16)
    mid = default(MultiReferential(MANIFOLD), state, "rest")
    np.testing.assert_allclose(mid, output((LOWER + UPPER) / 2), atol=1e-16)
    with pytest.raises(ValueError, match="policy must be one of"):
        controller.default_target(state, "home")


def cartesian_robot() -> Chain:
    """Three orthogonal prismatic joints: K(theta) = theta [m], J = I."""
    eye = np.eye(3)
    return Chain(
        ("prismatic",) * 3,
        eye,
        np.tile(eye, (3, 1, 1)),
        np.zeros((3, 3)),
        np.ones(3),
        np.zeros((3, 3)),
        np.tile(0.01 * eye, (3, 1, 1)),
        lower=-np.ones(3),
        upper=np.ones(3),
        name="cartesian",
    )


@pytest.mark.slow
def test_a_ramp_target_is_tracked_with_the_vite_lag():
    """On K(theta) = theta both VITEs see the same state (x = theta, x_T = theta_T:
    eq. (27) with J_T = I puts theta_T on x_T + tau xd_T exactly), the coherence
    residual x_dot_d - J theta_dot_d is 0 and the controller is one discrete VITE.
    With a ramp target x_T(k) = x_0 + k tau v its steady state has v_{k+1} = v_k = v,
    so a_k = alpha (-v + beta e) = 0: the lag e = x_T - x is v / beta per component,
    whatever gamma."""
    chain = cartesian_robot()
    controller = MultiReferential(
        numerical_manifold(chain, 1, key=jax.random.key(0), steps=2), gamma=0.5
    )
    velocity = np.array([1e-4, -2e-4, 5e-5])  # m/step
    start = np.array([-0.05, 0.2, 0.0])
    states = run(controller, init(controller, start, start), velocity)
    beta = float(controller.vite.beta)
    lag = np.asarray(states.x_target[-1] - states.theta[-1])
    # Transient below 0.959^STEPS of v / beta; round-off of positions below 1 m.
    np.testing.assert_allclose(lag, velocity / beta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(states.theta_dot[-1]), velocity, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        np.asarray(states.theta_target), np.asarray(states.x_target), rtol=0, atol=1e-14
    )


# ------------------------------------------------------------ a 7-DOF chain


def panda_reaches(targets: int):
    """Reaches of the Panda (from URDF) from mid-range to K of random configurations,
    theta_T sampled by `numerical_manifold` (8 damped-Newton seeds)."""
    from reachkit.plants.urdf import example_robot_urdf

    try:
        path = example_robot_urdf("panda_description/urdf/panda.urdf")
    except ModuleNotFoundError as error:
        pytest.skip(str(error))
    panda = load_urdf(path, tip="panda_hand", lock_branches=True)
    controller = MultiReferential(numerical_manifold(panda, 8, key=jax.random.key(0)))
    lower, upper = np.asarray(panda.lower), np.asarray(panda.upper)
    rng = np.random.default_rng(7)
    for _ in range(targets):
        x_target = np.asarray(panda.fk(jnp.asarray(inside(rng, 0.1, 0.9, panda))))
        states = run(controller, init(controller, (lower + upper) / 2, x_target))
        assert np.all(np.asarray(states.found))
        # The samples lie on the manifold to tol = 1e-9 m and eq. (27)'s correction
        # then removes the residual; after STEPS the VITE's transient is below
        # 0.959^STEPS: what is left is fk's round-off, 1e-12 m bounds it.
        assert final_error(controller, states, x_target) < 1e-12
        theta = np.asarray(states.theta)
        assert not np.any(np.asarray(states.clipped))  # eq. (28): the stops stay idle
        assert np.all((theta > lower) & (theta < upper))


@pytest.mark.slow
def test_a_7_dof_arm_from_urdf_reaches():
    panda_reaches(1)


@pytest.mark.slow
def test_a_7_dof_arm_from_urdf_reaches_several_targets():
    panda_reaches(3)


# ------------------------------------------------------------ validation


def test_validation():
    with pytest.raises(TypeError, match="TargetManifold"):
        MultiReferential(ARM)
    with pytest.raises(ValueError, match="gamma must be >= 0"):
        MultiReferential(MANIFOLD, gamma=-0.1)
    with pytest.raises(ValueError, match="gamma must be a scalar"):
        MultiReferential(MANIFOLD, gamma=np.ones(2))
    for decay in (0.0, 1.5, -0.5):
        with pytest.raises(ValueError, match="gamma_decay must be in"):
            MultiReferential(MANIFOLD, gamma_decay=decay)
    with pytest.raises(ValueError, match="length_unit"):
        MultiReferential(MANIFOLD, length_unit=0.0)
    with pytest.raises(ValueError, match="base"):
        MultiReferential(MANIFOLD, base=np.ones(3))
    with pytest.raises(ValueError, match="rest"):
        MultiReferential(MANIFOLD, rest=np.zeros(2))
    unbounded = eqx.tree_at(lambda c: c.upper, ARM, jnp.full(4, jnp.inf))
    with pytest.raises(ValueError, match="finite joint limits"):
        MultiReferential(analytic_manifold(unbounded))
    controller = MultiReferential(MANIFOLD)
    with pytest.raises(ValueError, match="theta0"):
        controller.init(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="x_target"):
        controller.init(np.zeros(4), np.zeros(2))
    with pytest.raises(ValueError, match="theta0"):
        controller.init(np.full(4, np.nan), np.zeros(3))
    state = init(controller, np.zeros(4), np.zeros(3) + 0.1)
    with pytest.raises(ValueError, match="x_targets must be"):
        controller.rollout(state, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="xd_targets"):
        controller.rollout(state, np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        controller.reach(np.zeros(4), np.zeros(3), 0)
