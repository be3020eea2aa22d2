"""Feedback linearization, Nori-Frezza eqs. (28)-(29), (34)-(35), Table 3 and Note 10."""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from reachkit.control.baselines.feedback_linearization import (
    IOLinearizingController,
    io_linearization,
    io_linearizing_torque,
    linearized_output_system,
    linearized_state_system,
    output_drift,
    output_state,
    state_linearizing_torque,
)
from reachkit.control.optimal.minimum_jerk import minimum_jerk
from reachkit.plants import double_integrator, get, planar_chain
from reachkit.sim import simulate
from reachkit.task import Task

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)
CHAINS = {
    "nori_frezza_arm": get("nori_frezza_arm"),
    "planar_family3": get("planar_family", n=3),
    "hoap2_arm": get("hoap2_arm"),
}
#: Secondary tasks y_hat(q) (m - p = 1) for the redundant chains (Note 10): the
#: orientation of the last planar link, and the humeral rotation of HOAP-2.
SECONDARY = {
    "planar_family3": lambda q: jnp.atleast_1d(q.sum() - 1.6),
    "hoap2_arm": lambda q: q[2:3] - 0.2,
}
MAX_CONDITION = 1e3


def _output_acceleration(chain, q, qd, qdd):
    """y'' by forward-mode autodiff of y(t) = h(q + qd t + qdd t^2 / 2) twice at t = 0.

    Independent of `jdot_qdot` and of the Jacobian used by the linearization.
    """
    axes = jnp.asarray(chain.task_axes)

    def y(t):
        return chain.fk(q + qd * t + 0.5 * qdd * t**2)[axes]

    return jax.jacfwd(jax.jacfwd(y))(jnp.asarray(0.0))


@functools.cache
def _linearization_checks(name: str):
    """One jitted function per chain (one compilation) returning every residual:

    y'' - v under u = alpha v + beta, for the plain law and, on redundant
    chains, with null-space damping and with the secondary task (y_hat'' +
    kd y_hat' + kp y_hat for the latter); qdd - w under eq. (28); z and
    Jdot qd against autodiff; and the condition numbers of J and [J; J_hat].
    """
    chain = CHAINS[name]
    redundant = chain.ny < chain.nq
    kp, kd = 50.0, 12.0
    modes = {"plain": {}}
    if redundant:
        secondary = SECONDARY[name]
        modes["null"] = {"null_damping": 3.0}
        modes["secondary"] = {"secondary": secondary, "secondary_gains": (kp, kd)}

    @jax.jit
    def check(x, v, w):
        q, qd = x[: chain.nq], x[chain.nq :]
        out = {}
        for mode, kwargs in modes.items():
            alpha, beta = io_linearization(chain, x, **kwargs)
            qdd = chain.forward_dynamics(q, qd, alpha @ v + beta)
            out[mode] = _output_acceleration(chain, q, qd, qdd) - v
            if mode == "secondary":
                path = lambda t, qdd=qdd: secondary(q + qd * t + 0.5 * qdd * t**2)  # noqa: E731
                rate, acceleration = jax.jacfwd(path)(0.0), jax.jacfwd(jax.jacfwd(path))(0.0)
                out["secondary_dynamics"] = acceleration + kd * rate + kp * path(0.0)
        out["state"] = chain.forward_dynamics(q, qd, state_linearizing_torque(chain, x, w)) - w
        y, yd = jax.jvp(lambda qq: chain.fk(qq)[jnp.asarray(chain.task_axes)], (q,), (qd,))
        out["output_state"] = output_state(chain, x) - jnp.concatenate([y, yd])
        ydd = _output_acceleration(chain, q, qd, jnp.zeros(chain.nq))
        out["output_drift"] = output_drift(chain, x) - ydd
        jac = chain.output_jacobian(q)
        condition = jnp.linalg.cond(jac)
        if redundant:
            augmented = jnp.concatenate([jac, jax.jacfwd(secondary)(q)])
            condition = jnp.maximum(condition, jnp.linalg.cond(augmented))
        return out, condition

    return check


def _vectors(n: int, bound: float):
    return st.lists(st.floats(-bound, bound), min_size=n, max_size=n).map(np.asarray)


@st.composite
def _states(draw, name: str):
    chain = CHAINS[name]
    q = draw(_vectors(chain.nq, np.pi))
    if name == "hoap2_arm":
        # Away from the gimbal SAA = -90 deg, where M(q) is singular.
        assume(abs(np.cos(q[1])) > 0.25)
    qd = draw(_vectors(chain.nq, 3.0))
    v = draw(_vectors(chain.ny, 3.0))
    w = draw(_vectors(chain.nq, 3.0))
    return np.concatenate([q, qd]), v, w


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CHAINS))
def test_linearizations_over_random_states(name):
    """Eq. (35): y'' = v to 1e-9 under u = alpha v + beta (plain; on redundant
    chains also null-space damped and with the secondary task of Note 10, whose
    y_hat obeys its error dynamics); eq. (28): qdd = v; z and Jdot qd of Table 3.
    States with cond(J) (or cond([J; J_hat])) above 1e3 are rejected."""
    check = _linearization_checks(name)

    @SETTINGS
    @given(_states(name))
    def run(sample):
        x, v, w = (jnp.asarray(a) for a in sample)
        residuals, condition = check(x, v, w)
        assume(float(condition) < MAX_CONDITION)
        for label, residual in residuals.items():
            assert np.abs(np.asarray(residual)).max() < 1e-9, (label, residual)

    run()


def test_linearized_state_system_is_eq_29_and_matches_the_closed_loop():
    chain = CHAINS["nori_frezza_arm"]
    a, b = linearized_state_system(chain)
    m = chain.nq
    np.testing.assert_array_equal(
        a, np.block([[np.zeros((m, m)), np.eye(m)], [np.zeros((m, 2 * m))]])
    )
    np.testing.assert_array_equal(b, np.vstack([np.zeros((m, m)), np.eye(m)]))
    np.testing.assert_array_equal(a, double_integrator(m).A)
    x, v = jnp.array([0.4, 1.1, -0.5, 2.0]), jnp.array([3.0, -1.0])
    closed_loop = jax.jit(lambda x, v: chain.dynamics(x, state_linearizing_torque(chain, x, v)))
    np.testing.assert_allclose(closed_loop(x, v), a @ x + b @ v, atol=1e-12)
    a_y, b_y = linearized_output_system(CHAINS["hoap2_arm"])
    assert a_y.shape == (6, 6) and b_y.shape == (6, 3)


# ------------------------------------------------------------------ Table 3


def _table3_h(q):
    return jnp.array(
        [
            0.33 * jnp.sin(q[0]) + 0.34 * jnp.sin(q[0] + q[1]),
            0.33 * jnp.cos(q[0]) + 0.34 * jnp.cos(q[0] + q[1]),
        ]
    )


def _table3_j(q):
    s1, c1 = jnp.sin(q[0]), jnp.cos(q[0])
    s12, c12 = jnp.sin(q[0] + q[1]), jnp.cos(q[0] + q[1])
    return jnp.array([[0.33 * c1 + 0.34 * c12, 0.34 * c12], [-0.33 * s1 - 0.34 * s12, -0.34 * s12]])


def _table2_m(q):
    c2 = jnp.cos(q[1])
    return jnp.array([[0.0953 * c2 + 0.1529, 0.0477 * c2 + 0.0368], [0.0477 * c2 + 0.0368, 0.0368]])


def _table2_c(q, qd):
    """Table 2's C, its garbled first row read as the standard [-h qd2, -h (qd1 + qd2)]."""
    h = 0.0477 * jnp.sin(q[1])
    return jnp.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def test_table3_h_and_j_are_our_output_with_x_and_y_exchanged():
    chain = CHAINS["nori_frezza_arm"]
    swap = jnp.array([1, 0])

    @jax.jit
    @jax.vmap
    def errors(q):
        x = jnp.concatenate([q, jnp.zeros(2)])
        return (
            _table3_h(q) - chain.output(x)[swap],
            _table3_j(q) - chain.output_jacobian(q)[swap],
            _table3_j(q) - jax.jacfwd(_table3_h)(q),
            # Table 2's M is printed at half the value derived from Table 1.
            2 * _table2_m(q) - chain.mass_matrix(q),
            # Table 3's alpha = M J^-1 (J in either frame: the row swap moves to alpha's
            # columns), here under jit and vmap.
            io_linearization(chain, jnp.concatenate([q, jnp.ones(2)]))[0][:, swap]
            - chain.mass_matrix(q) @ jnp.linalg.inv(_table3_j(q)),
        )

    rng = np.random.default_rng(2)
    q = np.stack([rng.uniform(-np.pi, np.pi, 20), rng.uniform(0.3, np.pi - 0.3, 20)], -1)
    h_error, j_error, j_autodiff, m_error, alpha_error = errors(jnp.asarray(q))
    for error in (h_error, j_error, j_autodiff):
        np.testing.assert_allclose(error, 0.0, atol=1e-14)
    np.testing.assert_allclose(m_error, 0.0, atol=2e-4)
    np.testing.assert_allclose(alpha_error, 0.0, atol=1e-10)


def _printed_beta(m, c, jac, jdot, qd):
    """Table 3's beta as printed: [-C + M J dJ/dt] qd."""
    return (-c + m @ jac @ jdot) @ qd


def test_table3_printed_beta_is_garbled():
    """As printed, Table 3's beta does not give y'' = v; its corrected form does."""
    q, qd = jnp.array([0.5, 1.2]), jnp.array([2.0, -3.0])
    v = jnp.array([1.0, -0.5])
    out = jax.jit(_table3_printed_beta_quantities)(q, qd, v)
    np.testing.assert_allclose(out["alpha_error"], 0.0, atol=1e-12)
    # As printed, with our M and C and with Table 2's (doubled, see above): y'' != v.
    assert float(jnp.abs(out["printed_ours"]).max()) > 1.0, out["printed_ours"]
    assert float(jnp.abs(out["printed_table2"]).max()) > 1.0, out["printed_table2"]
    # The printed form with J^-1 in place of J is the negative of the right beta (N = 0).
    np.testing.assert_allclose(out["flipped_plus_beta"], 0.0, atol=1e-12)
    # The corrected law with Table 2's M and C (doubled) is right up to their rounding.
    assert float(jnp.abs(out["corrected_table2"]).max()) < 0.05, out["corrected_table2"]
    # And ours is exact.
    np.testing.assert_allclose(out["ours"], 0.0, atol=1e-9)


def _table3_printed_beta_quantities(q, qd, v):
    chain = CHAINS["nori_frezza_arm"]
    x = jnp.concatenate([q, qd])
    jac = chain.output_jacobian(q)
    jac_inv = jnp.linalg.inv(jac)
    jdot = jax.jvp(chain.output_jacobian, (q,), (qd,))[1]
    ours_m, ours_c = chain.mass_matrix(q), chain.coriolis_matrix(q, qd)
    m2, c2 = 2 * _table2_m(q), 2 * _table2_c(q, qd)
    alpha, beta = io_linearization(chain, x)

    def y_error(u):
        # The arm's own dynamics M qdd + C qd = u (N = 0), then y'' = J qdd + Jdot qd.
        qdd = jnp.linalg.solve(ours_m, u - ours_c @ qd)
        return jac @ qdd + jdot @ qd - v

    return {
        "alpha_error": alpha - ours_m @ jac_inv,
        "printed_ours": y_error(alpha @ v + _printed_beta(ours_m, ours_c, jac, jdot, qd)),
        "printed_table2": y_error(m2 @ jac_inv @ v + _printed_beta(m2, c2, jac, jdot, qd)),
        "flipped_plus_beta": _printed_beta(ours_m, ours_c, jac_inv, jdot, qd) + beta,
        "corrected_table2": y_error(m2 @ jac_inv @ (v - jdot @ qd) + c2 @ qd),
        "ours": y_error(alpha @ v + beta),
    }


# ------------------------------------------------------------------ closed loop


def _straight_reach(chain, controller, q0, goal, duration=0.6, steps=400, dt=0.002):
    x0 = jnp.concatenate([jnp.asarray(q0), jnp.zeros(chain.nq)])
    task = Task.reach(goal, duration)
    return x0, simulate(chain, controller, x0, task, dt, steps)


@pytest.mark.slow
def test_closed_loop_tracks_a_straight_hand_path_on_the_nori_frezza_arm():
    chain = CHAINS["nori_frezza_arm"]
    controller = IOLinearizingController(chain)
    q0 = jnp.array([0.3, 1.6])
    start = chain.fk(q0)[:2]
    goal = start + jnp.array([0.15, 0.12])
    x0, traj = _straight_reach(chain, controller, q0, goal)
    assert bool(traj.all_finite)
    length = float(jnp.linalg.norm(goal - start))
    direction = (goal - start) / length
    offsets = traj.outputs - start
    perpendicular = offsets - (offsets @ direction)[:, None] * direction
    assert float(jnp.abs(jnp.linalg.norm(perpendicular, axis=-1)).max()) < 1e-3 * length
    assert float(jnp.linalg.norm(traj.outputs[-1] - goal)) < 1e-4 * length
    # The hand follows the minimum-jerk reference itself.
    reference = jax.vmap(lambda t: minimum_jerk(start, goal, 0.6, t)[0])(traj.times)
    assert float(jnp.abs(traj.outputs - reference).max()) < 1e-3 * length


@eqx.filter_jit
def _null_speed(chain, q, qd):
    """|(I - J^+ J) qd| along a trajectory."""
    jac = jax.vmap(chain.output_jacobian)(q)
    pinv = jnp.linalg.pinv(jac)
    return jnp.linalg.norm(qd - jnp.einsum("tij,tjk,tk->ti", pinv, jac, qd), axis=-1)


@pytest.mark.slow  # 13 s, among the slowest of the default run
def test_redundant_planar_null_space_motion_stays_bounded():
    """Note 10 on planar_family(3): the null-space velocity is damped to zero
    (null_damping), or the secondary task y_hat = q1 + q2 + q3 - 1.6 is driven
    to zero; the hand tracks the straight path either way."""
    chain = CHAINS["planar_family3"]
    q0 = jnp.array([0.2, 0.9, 0.8])
    start = chain.fk(q0)[:2]
    goal = start + jnp.array([-0.1, 0.15])
    length = float(jnp.linalg.norm(goal - start))
    for controller in (
        IOLinearizingController(chain, null_damping=5.0),
        IOLinearizingController(chain, secondary=SECONDARY["planar_family3"]),
    ):
        _, traj = _straight_reach(chain, controller, q0, goal, steps=750)
        assert bool(traj.all_finite)
        direction = (goal - start) / length
        offsets = traj.outputs - start
        perpendicular = offsets - (offsets @ direction)[:, None] * direction
        assert float(jnp.linalg.norm(perpendicular, axis=-1).max()) < 1e-3 * length
        q, qd = traj.states[:, :3], traj.states[:, 3:]
        # Bounded joint motion, at rest at the end.
        assert float(jnp.abs(q - q0).max()) < 1.5
        assert float(jnp.linalg.norm(qd[-1])) < 1e-3
        if controller.secondary is not None:
            y_hat = jax.vmap(SECONDARY["planar_family3"])(q)
            assert abs(float(y_hat[0, 0])) > 0.25
            assert abs(float(y_hat[-1, 0])) < 1e-3
        else:
            null_speed = _null_speed(chain, q, qd)
            assert float(null_speed.max()) < 1.0
            assert float(null_speed[-1]) < min(1e-3, 0.05 * float(null_speed.max()))


# ------------------------------------------------------------------ transformations, errors


def test_errors():
    arm, planar = CHAINS["nori_frezza_arm"], CHAINS["planar_family3"]
    with pytest.raises(ValueError, match="x must have shape"):
        io_linearization(arm, jnp.zeros(3))
    with pytest.raises(ValueError, match="v must have shape"):
        state_linearizing_torque(arm, jnp.zeros(4), jnp.zeros(3))
    with pytest.raises(ValueError, match="v must have shape"):
        io_linearizing_torque(planar, jnp.ones(6), jnp.zeros(3))
    one_link = planar_chain(lengths=[0.3], masses=[1.0], coms=[0.15], inertias=[0.01])
    with pytest.raises(ValueError, match="p <= m"):
        io_linearization(one_link, jnp.zeros(2))
    with pytest.raises(ValueError, match="not redundant"):
        io_linearization(arm, jnp.zeros(4), secondary=lambda q: q[:1])
    with pytest.raises(ValueError, match=r"shape \(m - p,\)"):
        io_linearization(planar, jnp.ones(6), secondary=lambda q: q[:2])
    with pytest.raises(ValueError, match="not both"):
        io_linearization(planar, jnp.ones(6), secondary=lambda q: q[:1], null_damping=1.0)
    with pytest.raises(ValueError, match="non-negative"):
        io_linearization(planar, jnp.ones(6), null_damping=-1.0)
    with pytest.raises(TypeError, match="mechanical plant"):
        output_state(double_integrator(2), jnp.zeros(4))
    with pytest.raises(ValueError, match="output-space task"):
        IOLinearizingController(arm).init(jnp.zeros(4), Task.reach([0.1, 0.2, 0.3], 0.5))
