"""The VITE system (Hersch & Billard eqs. (3), (19)-(22)): closed forms of the
recurrence and of the ODE, SciPy's dlsim and expm, diffrax, and the derived stability,
overshoot and critical-damping conditions over random parameters."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from reachkit.control.multiref.vite import Vite
from reachkit.sim.reference import reference_solution

# Round-off of the recurrence: each step rounds at eps = 2.2e-16 relative to the
# state's size; over a few hundred steps of a contracting map the accumulated error
# stays below 1e-13 for states of size <= 1, so 1e-11 leaves a wide margin.
RECURRENCE_ATOL = 1e-11
# diffrax's Dopri8 at rtol = atol = 1e-12 on a stable linear system of size <= 1.
REFERENCE_ATOL = 1e-9

rollout = eqx.filter_jit(Vite.rollout)  # one compilation per number of steps


def _pq(alpha, beta, tau):
    return alpha * tau, alpha * beta * tau**2


def _roots(alpha, beta, tau):
    """Roots of lambda^2 - (2 - p - q) lambda + (1 - p), from the recurrence."""
    p, q = _pq(alpha, beta, tau)
    return np.roots([1.0, -(2 - p - q), 1 - p])


def _first_error(alpha, beta, tau, e0, v0):
    """e_1 from eqs. (19), (20), (25) written out by hand."""
    return e0 + tau * (v0 + tau * alpha * (-v0 - beta * e0))


def _errors(vite, e0, v0, target, steps):
    positions, _ = rollout(vite, target + e0, v0, target, steps)
    return np.asarray(positions) - target


params = st.tuples(
    st.floats(0.01, 1.0), st.floats(0.01, 1.0), st.floats(0.1, 20.0)
)  # alpha [1/s], beta [1/s], tau [s]


@pytest.mark.parametrize(
    "alpha, beta, tau",
    [(0.08, 0.03, 1.0), (0.5, 0.05, 1.0), (0.6, 0.1, 2.0)],
    ids=["default-complex", "real-positive", "one-negative-root"],
)
def test_rollout_matches_closed_form_of_recurrence(alpha, beta, tau):
    e0, v0, target = np.array([1.0, -0.4]), np.array([0.0, 0.3]), np.array([0.2, -0.1])
    lam = _roots(alpha, beta, tau).astype(complex)
    e1 = _first_error(alpha, beta, tau, e0, v0)
    c = np.linalg.solve(np.array([[1, 1], lam]), np.stack([e0, e1]))  # (2, n)
    t = np.arange(201)[:, None]
    expected = (c[0] * lam[0] ** t + c[1] * lam[1] ** t).real
    errors = _errors(Vite(alpha, beta, tau), e0, v0, target, 200)
    np.testing.assert_allclose(errors, expected, rtol=0, atol=RECURRENCE_ATOL)


@pytest.mark.parametrize("alpha, tau", [(0.08, 1.0), (0.3, 2.0)])
def test_critical_beta_gives_double_root_and_its_closed_form(alpha, tau):
    vite = Vite(alpha, Vite(alpha, 1.0, tau).critical_beta(), tau)
    lam = np.sqrt(1 - alpha * tau)
    np.testing.assert_allclose(
        np.linalg.eigvals(np.asarray(vite.transition_matrix())), lam, atol=1e-7
    )
    e0, v0 = np.array([1.0]), np.array([0.0])
    e1 = _first_error(alpha, float(vite.beta), tau, e0, v0)
    t = np.arange(151)[:, None]
    expected = (e0 + (e1 / lam - e0) * t) * lam**t
    errors = _errors(vite, e0, v0, np.zeros(1), 150)
    np.testing.assert_allclose(errors, expected, rtol=0, atol=RECURRENCE_ATOL)
    assert np.all(errors >= 0)


def amplified_round_off(m, steps: int, size: float) -> float:
    """A bound on how far two evaluations of the recurrence x_{t+1} = M x_t + b that
    round differently can drift apart within `steps` steps: each step rounds at a few
    eps relative to the state's size, and an error made at step s grows by M^(t - s),
    so 8 eps size sum_t |M^t|_inf. Negligible for a contracting M; for an unstable one
    (alpha tau > 1, a random draw) the recurrence amplifies its own round-off and the
    two evaluations part at that rate, whatever the accuracy of either."""
    powers = [np.linalg.matrix_power(m, t) for t in range(steps + 1)]
    return 8 * np.finfo(float).eps * size * sum(np.abs(p).sum(axis=1).max() for p in powers)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(params, st.lists(st.floats(-1, 1), min_size=9, max_size=9))
@example((1.0, 1.0, 2.0), [0.3976661951863697] + [0.0] * 5 + [0.3976661951863697, 0.0, 0.0])
def test_rollout_matches_dlsim_and_matrix_power(abt, values):
    """Both references to 1e-10 of the states' size, plus the round-off that an
    unstable recurrence amplifies (`amplified_round_off`)."""
    alpha, beta, tau = abt
    assume(tau <= 5)
    r0, v0, target = np.reshape(values, (3, 3))
    p, q = _pq(alpha, beta, tau)
    a = np.array([[1 - q, tau * (1 - p)], [-alpha * beta * tau, 1 - p]])
    b = np.array([[q], [alpha * beta * tau]])
    vite = Vite(alpha, beta, tau)
    positions, velocities = rollout(vite, r0, v0, target, 40)
    m = np.asarray(vite.transition_matrix())
    round_off = amplified_round_off(m, 40, max(1.0, np.abs(values).max()))
    for i in range(3):
        _, _, states = scipy.signal.dlsim(
            (a, b, np.eye(2), np.zeros((2, 1)), 1.0),
            np.full(41, target[i]),
            x0=[r0[i], v0[i]],
        )
        got = np.stack([positions[:, i], velocities[:, i]], axis=1)
        scale = max(1.0, np.abs(states).max())
        np.testing.assert_allclose(got, states, rtol=0, atol=1e-10 * scale + round_off)
    power = np.linalg.matrix_power(m, 40) @ np.stack([r0 - target, v0])
    scale = max(1.0, np.abs(power).max())
    np.testing.assert_allclose(
        positions[-1] - target, power[0], rtol=0, atol=1e-10 * scale + round_off
    )
    expected_polynomial = [1.0, -(2 - p - q), 1 - p]  # the recurrence's
    np.testing.assert_allclose(np.poly(m), expected_polynomial, atol=1e-12 * scale)


@settings(max_examples=40, deadline=None)
@given(params, st.floats(0.1, 1.0))
def test_converges_iff_jury_conditions(abt, e0):
    vite = Vite(*abt)
    radius = np.abs(_roots(*abt)).max()
    assume(abs(radius - 1) > 0.02)
    assert bool(vite.is_stable()) == (radius < 1)
    assert bool(vite.is_stable()) or bool(vite.overshoots())  # no overshoot => stable
    errors = _errors(vite, np.array([e0]), np.array([0.3]), np.array([0.5]), 2000)
    if radius < 1:  # |e_N| <= (c1 + c2 N) radius^N <= 1e-12 for radius <= 0.98
        assert abs(errors[-1, 0]) < 1e-8
    else:
        assert not abs(errors[-1, 0]) < 1e6  # diverged (possibly to inf or NaN)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.02, 1.0), st.floats(0.02, 1.0), st.floats(0.5, 3.0), st.floats(0.1, 1.0))
def test_no_overshoot_from_rest_iff_derived_condition(alpha, beta, tau, e0):
    vite = Vite(alpha, beta, tau)
    lam = _roots(alpha, beta, tau)
    assume(np.abs(lam).max() < 0.99)
    margin = float(vite.overshoot_margin())
    assume(abs(margin) > 0.02)
    if np.iscomplexobj(lam) and np.abs(lam.imag).max() > 0:  # the first crossing comes
        assume(np.pi / np.abs(np.angle(lam)).max() < 1000)  # within half a period
    errors = _errors(vite, np.array([e0]), np.zeros(1), np.array([0.5]), 3000)[:, 0] / e0
    if margin > 0:
        assert errors.min() >= -1e-13  # round-off of positions near the target
        assert not bool(vite.overshoots())
    else:
        assert errors.min() < -1e-10
        assert bool(vite.overshoots())


def test_default_parameters_overshoot_in_both_forms():
    vite = Vite()
    assert (float(vite.alpha), float(vite.beta), float(vite.tau)) == (0.08, 0.03, 1.0)
    assert bool(vite.overshoots()) and bool(vite.continuous_overshoots())
    assert float(vite.alpha) / 4 < float(vite.critical_beta()) < float(vite.beta)
    assert not bool(Vite(0.08, 0.02).overshoots())


@pytest.mark.parametrize("p", [1e-4, 1e-2, 0.3, 0.5])
def test_discrete_critical_beta_tends_to_alpha_over_four(p):
    """(1 - sqrt(1 - p))^2 / (alpha tau^2) = alpha / 4 (1 + p / 4 + O(p^2))^2, in
    [alpha / 4, alpha / 4 (1 + p)] for p <= 0.5."""
    alpha = 0.08
    ratio = float(Vite(alpha, 1.0, p / alpha).critical_beta()) / (alpha / 4)
    assert 1 <= ratio <= 1 + p
    np.testing.assert_allclose(ratio, 1 + p / 2, atol=p**2)


def _vite_field(vite, target, x, t):
    return vite.field(x, target)


def _reference(vite, state0, target, times):
    field = eqx.Partial(_vite_field, vite, jnp.asarray(target))
    return np.asarray(reference_solution(field, state0, times[-1], saveat_times=times))


@pytest.mark.parametrize("alpha, beta", [(0.08, 0.03), (0.8, 0.05), (0.5, 0.125)])
def test_continuous_form_matches_diffrax_and_expm(alpha, beta):
    target = np.array([0.3, -0.2])
    state0 = np.array([1.0, 0.1, -0.5, 0.2])
    times = np.linspace(1.0, 60.0, 7)
    got = _reference(Vite(alpha, beta), state0, target, times)
    a = np.array([[0.0, 1.0], [-alpha * beta, -alpha]])
    e0 = np.stack([state0[:2] - target, state0[2:]])
    expected = np.stack([scipy.linalg.expm(a * t) @ e0 for t in times])  # (S, 2, n)
    np.testing.assert_allclose(got[:, :2] - target, expected[:, 0], atol=REFERENCE_ATOL)
    np.testing.assert_allclose(got[:, 2:], expected[:, 1], atol=REFERENCE_ATOL)


def test_continuous_critical_damping_and_overshoot_closed_forms():
    alpha = 0.4
    times = np.linspace(0.5, 80.0, 12)
    critical = _reference(Vite(alpha, alpha / 4), np.array([1.0, 0.0]), np.zeros(1), times)
    expected = (1 + alpha * times / 2) * np.exp(-alpha * times / 2)
    np.testing.assert_allclose(critical[:, 0], expected, atol=REFERENCE_ATOL)
    assert np.all(critical[:, 0] > 0)
    beta = alpha / 4 / 0.8  # zeta^2 = alpha / (4 beta) = 0.8
    zeta, omega = np.sqrt(0.8), np.sqrt(alpha * beta - alpha**2 / 4)
    first_min = _reference(
        Vite(alpha, beta), np.array([1.0, 0.0]), np.zeros(1), np.array([np.pi / omega])
    )
    np.testing.assert_allclose(
        first_min[0], [-np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)), 0.0], atol=REFERENCE_ATOL
    )
    assert bool(Vite(alpha, beta).continuous_overshoots())
    assert not bool(Vite(alpha, alpha / 4).continuous_overshoots())


def test_discrete_form_converges_to_continuous_at_first_order():
    alpha, beta, duration = 0.5, 0.1, 20.0
    state0, target = np.array([1.0, 0.0]), np.zeros(1)
    exact = _reference(Vite(alpha, beta), state0, target, np.array([duration]))[0]
    errors = []
    for tau in (0.4, 0.2, 0.1):
        positions, velocities = rollout(
            Vite(alpha, beta, tau), state0[:1], state0[1:], target, round(duration / tau)
        )
        errors.append(np.hypot(positions[-1, 0] - exact[0], velocities[-1, 0] - exact[1]))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 2.0, rtol=0.15)  # O(tau): halving tau halves it


def test_vmap_over_states_and_parameters_equals_loop():
    rng = np.random.default_rng(0)
    r0, v0, target = rng.uniform(-1, 1, (3, 4, 2))
    vite = Vite(0.2, 0.04)
    batched = jax.vmap(lambda r, v, t: vite.rollout(r, v, t, 30))(r0, v0, target)
    for k in range(4):
        single = rollout(vite, r0[k], v0[k], target[k], 30)
        np.testing.assert_array_equal(batched[0][k], single[0])
        np.testing.assert_array_equal(batched[1][k], single[1])
    alphas = jnp.array([0.1, 0.3, 0.6])
    family = jax.vmap(lambda a: Vite(a, 0.05).step(r0[0], v0[0], target[0]))(alphas)
    for k, a in enumerate(alphas):
        np.testing.assert_array_equal(family[0][k], Vite(a, 0.05).step(r0[0], v0[0], target[0])[0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"alpha": 0.0},
        {"alpha": -0.1},
        {"beta": np.nan},
        {"tau": np.inf},
        {"beta": np.array([0.1, 0.2])},
    ],
)
def test_invalid_parameters_raise(kwargs):
    with pytest.raises(ValueError, match="alpha|beta|tau"):
        Vite(**kwargs)


def test_invalid_arguments_raise():
    vite = Vite()
    with pytest.raises(ValueError, match="target"):
        vite.step(np.zeros(3), np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="position"):
        vite.step(np.zeros((3, 1)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        vite.step(np.array([np.nan]), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="state"):
        vite.field(np.zeros(3), np.zeros(1))
    with pytest.raises(ValueError, match="steps"):
        vite.rollout(np.zeros(1), np.zeros(1), np.zeros(1), -1)


@pytest.mark.parametrize(("alpha", "beta"), [(0.08, 0.03), (0.5, 1.0), (2.0, 0.9)])
def test_continuous_overshoot_and_peak_time_against_scipy(alpha, beta):
    """The first overshoot of eq. (3) from rest and its time, against SciPy's DOP853 on
    Vite.field (rtol 1e-12): the minimum of e(t) = r(t) - r_T over the first half
    period after pi / omega_d is attained at the predicted time and depth."""
    from scipy.integrate import solve_ivp

    vite = Vite(alpha, beta)
    t_peak = float(vite.continuous_peak_time())
    field = jax.jit(lambda y: vite.field(y, jnp.zeros(1)))
    solution = solve_ivp(
        lambda t, y: np.asarray(field(jnp.asarray(y))),
        (0.0, 2 * t_peak),
        [1.0, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
    )
    times = np.linspace(0.5 * t_peak, 1.5 * t_peak, 20001)
    error = solution.sol(times)[0]
    # The dense output's error is of the order of the tolerance; the grid resolves the
    # peak's time to half a spacing (t_peak / 20000) and its depth to second order in it.
    assert -error.min() == pytest.approx(float(vite.continuous_overshoot()), abs=1e-9)
    assert times[error.argmin()] == pytest.approx(t_peak, abs=t_peak / 20000)


def test_no_continuous_overshoot_when_alpha_is_at_least_4_beta():
    assert float(Vite(0.4, 0.1).continuous_overshoot()) == 0.0
    assert np.isnan(float(Vite(0.4, 0.1).continuous_peak_time()))
    assert float(Vite(0.5, 0.1).continuous_overshoot()) == 0.0
