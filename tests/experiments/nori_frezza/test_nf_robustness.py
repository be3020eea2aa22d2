"""nf-robustness: feedback on the nominal trajectory (Nori-Frezza 4.2, Note 7) under noise,
a force pulse and a mass mismatch.

The fast tests check the pieces against closed forms (the zero-order-hold error map,
the error dynamics (27) driven by a disturbance, Note 7's gain, the scaled chain);
the experiment's quick run (about a minute of compiling) feeds the rest.
"""

from __future__ import annotations

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import reachkit.experiments.nori_frezza.nf_robustness  # noqa: F401  (registers nf-robustness)
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import io_linearization
from reachkit.control.optimal.lq import integrator_chain
from reachkit.experiments.nori_frezza.nf_robustness import (
    CONDITIONS,
    VARIANTS,
    NFRobustness,
    hand_mobility,
    scaled_inertia,
    terminal_error,
    terminal_gain,
    zoh_error_map,
)

ID = "nf-robustness"
T, DT = 0.5, 1e-3
CHECK_KINDS = {
    "nominal: feedforward only reaches [mm]": "invariant",
    "nominal: Table 4 constant G reaches [mm]": "invariant",
    "nominal: Note 7 time-varying G(t) reaches [mm]": "invariant",
    **{
        f"{c}: {v} beats feedforward": "invariant"
        for c in ("control noise", "force pulse", "mass mismatch")
        for v in ("Table 4 constant G", "Note 7 time-varying G(t)")
    },
    "control noise: time-varying gain reaches [mm]": "invariant",
    "force pulse: time-varying gain reaches [mm]": "invariant",
    "mass mismatch: time-varying gain reaches [mm]": "invariant",
    "pulse: eq. (27) predicts the feedforward only deviation": "invariant",
    "pulse: eq. (27) predicts the Table 4 constant G deviation": "invariant",
    "time-varying gain stable at dt": "invariant",
    "finite states": "invariant",
    "4.2: feedforward primitives are not robust": "seed",
    "section 8: Table 4's constant G makes the primitives robust": "seed",
    "Note 7: a time-varying gain annihilates the error at T": "seed",
}


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


def random_states(arm, count, seed):
    """Arm states around the reaching workspace (elbow 40-140 degrees, away from J's
    singularities) with joint velocities up to 2 rad/s."""
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(0, np.pi / 2, count), rng.uniform(0.7, 2.4, count)], -1)
    qd = rng.uniform(-2, 2, (count, arm.nq))
    return np.concatenate([q, qd], -1)


# ------------------------------------------------------------ the mismatched model


@eqx.filter_jit
def _dynamics_terms(chain, x):
    """M(q), C qd and y = h(q) of a batch of states, compiled once per chain structure."""
    q, qd = x[:, :2], x[:, 2:]
    return jax.vmap(chain.mass_matrix)(q), jax.vmap(chain.bias)(q, qd), jax.vmap(chain.output)(x)


def test_scaled_inertia_scales_every_inertial_parameter_and_the_dynamics(arm):
    heavy = scaled_inertia(arm, 1.2)
    # m, m c and the rotational inertia at the joint (eq. (64)'s parameters), all x 1.2.
    np.testing.assert_allclose(heavy.link_parameters(), 1.2 * arm.link_parameters(), rtol=1e-14)
    x = jnp.asarray(random_states(arm, 5, seed=1))
    (M_heavy, bias_heavy, y_heavy), (M, bias, y) = (_dynamics_terms(c, x) for c in (heavy, arm))
    np.testing.assert_allclose(M_heavy, 1.2 * M, rtol=1e-13)
    np.testing.assert_allclose(bias_heavy, 1.2 * bias, rtol=1e-12)
    np.testing.assert_array_equal(y_heavy, y)
    assert heavy.name == arm.name


@pytest.mark.parametrize("factor", [0.0, -1.2, float("nan"), float("inf"), "1.2"])
def test_scaled_inertia_refuses_a_bad_factor(arm, factor):
    with pytest.raises(ValueError, match="positive"):
        scaled_inertia(arm, factor)


@eqx.filter_jit
def _hand_acceleration(arm, model, x, v):
    """y'' of the true arm under u = alpha_hat v + beta_hat from `model`, the applied u,
    and the hand mobility J M^-1 of the true arm, for a batch of states."""

    def one(x, v):
        alpha, beta = io_linearization(model, x)
        u = alpha @ v + beta
        q, qd = x[:2], x[2:]
        qdd = arm.dynamics(x, u)[2:]
        J = arm.output_jacobian(q)
        hand = J @ qdd + arm.jdot_qdot(q, qd)[:2]
        return hand, J @ jnp.linalg.solve(arm.mass_matrix(q), u)

    return jax.vmap(one)(x, v)


@pytest.mark.parametrize("scale", [0.8, 1.2, 2.0])
def test_a_uniform_mass_mismatch_is_a_hand_acceleration_disturbance(arm, scale):
    # u = alpha_hat v + beta_hat from a model with M, C scaled by s gives, on the true arm,
    # y'' = v + (1 - 1/s) J M^-1 u: the disturbance that the error dynamics (27) see.
    x = jnp.asarray(random_states(arm, 6, seed=3))
    v = jnp.asarray(np.random.default_rng(2).normal(0, 2, (6, 2)))
    hand, mobility_u = _hand_acceleration(arm, scaled_inertia(arm, scale), x, v)
    np.testing.assert_allclose(hand, v + (1 - 1 / scale) * mobility_u, rtol=1e-10, atol=1e-10)
    # The exact model gives y'' = v (eq. (35)).
    hand, _ = _hand_acceleration(arm, arm, x, v)
    np.testing.assert_allclose(hand, v, rtol=1e-10, atol=1e-10)


def test_hand_mobility_is_the_hand_acceleration_per_unit_force(arm):
    # Lambda^-1 F is what a force F at the hand adds to y'' (the plant's force effect).
    force = jnp.array([3.0, -2.0])

    @jax.jit
    def both(x):
        qdd = arm.external_force_effect(x, force)[2:]
        return arm.output_jacobian(x[:2]) @ qdd, hand_mobility(arm, x[:2]) @ force

    hand, predicted = jax.vmap(both)(jnp.asarray(random_states(arm, 4, seed=4)))
    np.testing.assert_allclose(hand, predicted, rtol=1e-12)


# ------------------------------------------------------------ error dynamics (27)


def test_zoh_error_map_is_the_exact_discretization_of_eq_27():
    A, B = integrator_chain(2, 2)
    augmented = np.zeros((6, 6))
    augmented[:4, :4], augmented[:4, 4:] = A, B
    flow = scipy.linalg.expm(DT * augmented)
    Phi, Gamma = flow[:4, :4], flow[:4, 4:]
    G = np.random.default_rng(5).normal(0, 50, (2, 4))
    np.testing.assert_allclose(zoh_error_map(G, DT), Phi + Gamma @ G, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(zoh_error_map(np.zeros((2, 4)), DT), Phi, atol=1e-15)


def test_terminal_error_of_a_pulse_without_feedback_is_the_double_integral():
    # G = 0: y(T) = int (T - s) d(s) ds = d tau (T - t_mid), y'(T) = d tau, exact under
    # the zero-order hold for piecewise-constant d.
    steps, first, count = 500, 142, 50
    d = np.zeros((steps, 2))
    d[first : first + count] = [1.5, -0.5]
    tau, t_mid = count * DT, (first + count / 2) * DT
    eta = terminal_error(np.zeros((2, 4)), d, DT)
    expected = np.concatenate([d[first] * tau * (T - t_mid), d[first] * tau])
    np.testing.assert_allclose(eta, expected, rtol=1e-11)


def test_terminal_error_with_feedback_propagates_an_impulse_through_the_closed_loop():
    G = np.random.default_rng(6).normal(0, 10, (2, 4))
    steps, k = 40, 7
    d = np.zeros((steps, 2))
    d[k] = [2.0, 1.0]
    Gamma = np.vstack([0.5 * DT**2 * np.eye(2), DT * np.eye(2)])
    step_map = np.asarray(zoh_error_map(G, DT))
    expected = np.linalg.matrix_power(step_map, steps - k - 1) @ Gamma @ d[k]
    np.testing.assert_allclose(terminal_error(G, d, DT), expected, rtol=1e-10)
    # A per-step gain sequence equal to G gives the same.
    np.testing.assert_allclose(
        terminal_error(np.broadcast_to(G, (steps, 2, 4)), d, DT), expected, rtol=1e-12
    )


def test_note7_gain_is_the_double_integrators_terminal_feedback_held_near_T():
    gain = terminal_gain(T)
    for t in (0.0, 0.1, 0.3, 0.49):
        tau = T - t
        expected = -np.hstack([6 / tau**2 * np.eye(2), 4 / tau * np.eye(2)])
        np.testing.assert_allclose(gain(t), expected, rtol=1e-8)
    # Held at its value at T - 0.01 T over the last 5 ms.
    np.testing.assert_allclose(gain(T), gain(T - 0.005), rtol=1e-12)


def test_the_held_gain_is_stable_below_half_the_hold_and_unstable_above():
    # The stability bound of TerminalGain's docstring: dt well below min_horizon / 2.
    held = terminal_gain(T)(T)

    def radius(dt):
        return np.max(np.abs(np.linalg.eigvals(np.asarray(zoh_error_map(held, dt)))))

    assert radius(1e-3) < 0.6
    assert radius(2e-3) < 1
    assert radius(3e-3) > 1


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: zoh_error_map(np.zeros((2, 3)), DT), "gain must be"),
        (lambda: zoh_error_map(np.zeros((2, 4)), 0.0), "dt must be"),
        (lambda: terminal_error(np.zeros((2, 4)), np.zeros(5), DT), "disturbances must be"),
        (lambda: terminal_error(np.zeros((3, 2, 4)), np.zeros((5, 2)), DT), "gains must be"),
    ],
)
def test_error_dynamics_refuse_wrong_shapes(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ------------------------------------------------------------ the experiment's parameters


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, "dt must be"),
        ({"noise": 0.0}, "noise must be"),
        ({"noise_keys": 0}, "noise_keys must be"),
        ({"pulse_center": 1.5}, "pulse_center"),
        ({"pulse_duration": 0.4, "pulse_center": 0.2}, "does not fit"),
        ({"mass_scale": -1.0}, "mass_scale must be"),
        ({"pulse_force": (0.0, 0.0)}, "pulse_force must be"),
        ({"pulse_force": (1.0, 2.0, 3.0)}, "pulse_force must be"),
    ],
)
def test_experiment_refuses_bad_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NFRobustness(**kwargs)


def test_the_pulse_lies_on_the_step_grid_around_T_over_3():
    experiment = NFRobustness()
    pulse = experiment.pulse()
    times = DT * jnp.arange(500)
    active = np.flatnonzero(np.any(np.asarray(jax.vmap(pulse.at)(times)) != 0, axis=-1))
    assert len(active) == 50
    assert abs(DT * (active[0] + active[-1] + 1) / 2 - T / 3) <= DT
    np.testing.assert_allclose(pulse.start / DT, round(pulse.start / DT), atol=1e-9)


# ------------------------------------------------------------ the experiment


def test_invariants_pass_and_checks_json_has_the_documented_names_and_kinds(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"]: r["kind"] for r in records} == CHECK_KINDS
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["robustness.png"]
    assert outcome.figures[0].stat().st_size > 50_000


def test_endpoint_errors_are_the_distances_to_the_targets(arrays):
    for variant in VARIANTS:
        for condition in CONDITIONS:
            goals = arrays["noise_targets" if condition == "noise" else "targets"]
            final = arrays[f"{variant}/{condition}/outputs"][:, -1]
            np.testing.assert_allclose(
                arrays[f"{variant}/{condition}/endpoint_error"],
                np.linalg.norm(final - goals, axis=-1),
            )


def test_mismatch_deviation_follows_the_error_dynamics_with_the_mismatch_disturbance(arrays, arm):
    # Independent of the pulse check: d_k = (1 - 1/s) J M^-1 u_k from the mismatch run's
    # own states and torques drives eq. (27); its eta(T) must be the simulated deviation
    # from the nominal run, for G = 0 and for Table 4's G.
    from reachkit.control.primitives.primitive_set import TABLE4_GAIN

    s = float(arrays["mass_scale"])

    @jax.jit
    def disturbance(x, u):
        q = x[:2]
        return (1 - 1 / s) * arm.output_jacobian(q) @ jnp.linalg.solve(arm.mass_matrix(q), u)

    for variant, G in (("feedforward", np.zeros((2, 4))), ("constant_gain", TABLE4_GAIN)):
        states = arrays[f"{variant}/mismatch/states"][:, :-1]
        controls = arrays[f"{variant}/mismatch/controls"]
        measured = (
            arrays[f"{variant}/mismatch/outputs"][:, -1]
            - arrays[f"{variant}/nominal/outputs"][:, -1]
        )

        for k in range(len(states)):
            d = jax.vmap(disturbance)(jnp.asarray(states[k]), jnp.asarray(controls[k]))
            predicted = np.asarray(terminal_error(G, d, DT))[:2]
            # d is held over each 1 ms step: first order in dt, about 1e-3 relative.
            miss = np.linalg.norm(predicted - measured[k])
            assert miss < 5e-3 * np.linalg.norm(measured[k]), (variant, k, miss)
    # The mismatch moves the feedforward endpoint by far more than the hold error does.
    ratio = (
        arrays["feedforward/mismatch/endpoint_error"] / arrays["feedforward/nominal/endpoint_error"]
    )
    assert ratio.min() > 100


def test_table_lists_every_condition_for_every_variant(outcome, arrays):
    table = NFRobustness().tables(arrays)["endpoint error at T"]
    assert len(table["variant"]) == len(VARIANTS)
    assert len(table) == 1 + 2 * len(CONDITIONS)
    for column in table.values():
        assert len(column) == len(VARIANTS)
