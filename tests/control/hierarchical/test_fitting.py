"""High-level model fitting (Todorov-Li-Pan eqs. 32-35, 58): exact recovery of known
linear models and quadratic costs from noiseless data, the two variance-explained
conventions on noisy data, and eq. (35)'s infinitesimal check against the linear case
(eq. 36) in closed form; eq. (58)'s hand model from data, and section 3.4's refit
loop."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit import plants
from reachkit.control.hierarchical import (
    fit_dynamics,
    fit_hand_model,
    fit_quadratic_cost,
    hand_model_data,
    least_squares_fit,
    null_space_basis,
    passive_mismatch,
    refit,
)
from reachkit.plants import LinearPlant

EPS = np.finfo(float).eps


def test_noiseless_linear_model_is_recovered_exactly():
    """Eq. (58): p'' = F [p; p'] + G v~, from samples of a known F (2, 4), G (2, 2)."""
    rng = np.random.default_rng(0)
    F, G = rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    ys, commands = rng.normal(size=(200, 4)), rng.normal(size=(200, 2))
    rates = ys @ F.T + commands @ G.T
    model = fit_dynamics(ys, commands, rates, passive_basis=lambda y: y)
    np.testing.assert_allclose(model.passive.T, F, atol=1e-12)
    np.testing.assert_allclose(model.command[0], G, atol=1e-12)
    np.testing.assert_allclose(model.fit.variance_explained, 1.0, atol=1e-12)


def test_state_dependent_command_basis():
    """G(y) = Gamma_0 + y_0 Gamma_1 with psi(y) = [1, y_0], and phi(y) = [1, y]: an
    affine f (a constant term, as gravity gives) and a G that varies with y."""
    rng = np.random.default_rng(1)
    theta = rng.normal(size=(3, 2))  # phi = [1, y0, y1] -> 2 rates
    gammas = rng.normal(size=(2, 2, 2))
    ys, commands = rng.normal(size=(300, 2)), rng.normal(size=(300, 2))
    features = np.concatenate([np.ones((300, 1)), ys], 1)
    rates = features @ theta
    rates += np.einsum("rv,bv->br", gammas[0], commands)
    rates += ys[:, :1] * np.einsum("rv,bv->br", gammas[1], commands)
    model = fit_dynamics(
        ys,
        commands,
        rates,
        passive_basis=lambda y: jnp.concatenate([jnp.ones(1), y]),
        command_basis=lambda y: jnp.stack([1.0, y[0]]),
    )
    np.testing.assert_allclose(model.passive, theta, atol=1e-12)
    np.testing.assert_allclose(model.command, gammas, atol=1e-12)


def test_variance_explained_about_the_mean_and_about_zero():
    """Targets t = 3 + x + noise (sigma 0.5, x ~ N(0, 1)), fitted on x alone: about the
    mean 1 - SS_res/SS_tot, about zero 1 - SS_res/sum t^2. The unexplained offset
    leaves residual variance 0.25 + 9; both ratios follow, within the sampling error
    of N = 20000 samples (relative standard error sqrt(2 / N) = 1%)."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(20000, 1))
    t = 3 + x[:, 0] + 0.5 * rng.normal(size=20000)
    fit = least_squares_fit(x, t)
    # slope stays near 1; the residual carries the offset 3 and the noise
    residual = 9 + 0.25
    np.testing.assert_allclose(fit.variance_explained, 1 - residual / 1.25, rtol=0.05)
    np.testing.assert_allclose(fit.variance_explained_raw, 1 - residual / (9 + 1.25), rtol=0.05)
    with_offset = least_squares_fit(np.concatenate([np.ones((20000, 1)), x], 1), t)
    np.testing.assert_allclose(with_offset.variance_explained, 1 - 0.25 / 1.25, rtol=0.05)
    assert with_offset.variance_explained_raw[0] > with_offset.variance_explained[0]


def test_quadratic_cost_is_recovered():
    """Eq. (58)'s r = v~^T R v~ for a symmetric R, from noiseless samples."""
    rng = np.random.default_rng(3)
    factor = rng.normal(size=(3, 3))
    R = factor @ factor.T
    commands = rng.normal(size=(100, 3))
    costs = np.einsum("bi,ij,bj->b", commands, R, commands)
    fitted, fit = fit_quadratic_cost(commands, costs)
    np.testing.assert_allclose(fitted, R, atol=1e-12)
    np.testing.assert_allclose(fit.variance_explained, 1.0, atol=1e-12)


def test_passive_mismatch_is_h_a_n_for_linear_plants():
    """Linear h = H x and a = A x (eq. 36): D(H a) N = H A N, zero iff A maps the null
    space of H into itself. A block-triangular A keeps null(H) = span(e_3, e_4)
    invariant; a generic A does not."""
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    rng = np.random.default_rng(4)
    invariant = rng.normal(size=(4, 4))
    invariant[:2, 2:] = 0.0  # A e_3, A e_4 stay in span(e_3, e_4)
    generic = rng.normal(size=(4, 4))
    x = jnp.asarray(rng.normal(size=4))
    for A, zero in ((invariant, True), (generic, False)):
        plant = LinearPlant(A, np.zeros((4, 1)))
        mismatch = np.asarray(passive_mismatch(plant, lambda x: jnp.asarray(H) @ x, x))
        expected = H @ A @ np.asarray(null_space_basis(H))
        np.testing.assert_allclose(mismatch, expected, rtol=0, atol=16 * EPS)
        assert (np.abs(mismatch).max() <= 16 * EPS) == zero


def test_a_redundant_arm_violates_eq_35():
    """y = [p; p'] on the 3-link arm: the hand's passive acceleration
    changes within the level set (postures and velocities with the same hand state),
    so no exact f(y) exists and the adapted model is only a fit."""
    arm = plants.planar_family(3)

    def hand_state(x):
        q, qd = x[:3], x[3:]
        return jnp.concatenate([arm.output(x), arm.output_jacobian(q) @ qd])

    x = jnp.array([0.3, 0.8, -0.4, 0.2, -0.1, 0.3])
    mismatch = np.asarray(jax.jit(lambda x: passive_mismatch(arm, hand_state, x))(x))
    assert mismatch.shape == (4, 2)
    assert np.abs(mismatch[2:]).max() > 1e-3  # the acceleration rows


def test_validation():
    with pytest.raises(ValueError, match="at least as many samples as features"):
        least_squares_fit(np.ones((2, 3)), np.ones(2))
    with pytest.raises(ValueError, match="targets must have shape"):
        least_squares_fit(np.ones((4, 2)), np.ones((3, 1)))
    with pytest.raises(ValueError, match="features must be finite"):
        least_squares_fit(np.full((4, 2), np.nan), np.ones(4))
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        passive_mismatch("arm", lambda x: x, jnp.zeros(2))


def test_fitted_second_order_model_becomes_high_level_dynamics():
    """Eq. (58) fitted with phi(y) = [y, 1] (an affine passive term, as gravity), then
    `second_order_dynamics`: y' = [p'; F y + f0 + G v] equals the generating model."""
    from reachkit.control.hierarchical import second_order_dynamics

    rng = np.random.default_rng(5)
    F, G, f0 = rng.normal(size=(2, 4)), rng.normal(size=(2, 2)), rng.normal(size=2)
    ys, commands = rng.normal(size=(100, 4)), rng.normal(size=(100, 2))
    accelerations = ys @ F.T + f0 + commands @ G.T
    model = fit_dynamics(
        ys, commands, accelerations, passive_basis=lambda y: jnp.concatenate([y, jnp.ones(1)])
    )
    dynamics = second_order_dynamics(model.passive[:4].T, model.command[0], model.passive[4])
    y, v = jnp.asarray(ys[0]), jnp.asarray(commands[0])
    rate = dynamics.f(y) + dynamics.G(y) @ v
    np.testing.assert_allclose(rate[:2], ys[0][2:], atol=1e-12)
    np.testing.assert_allclose(rate[2:], accelerations[0], atol=1e-12)
    np.testing.assert_allclose(second_order_dynamics(np.zeros((2, 4)), np.eye(2)).F, point_mass_F())


def point_mass_F():
    from reachkit.control.hierarchical import point_mass_dynamics

    return point_mass_dynamics(2).F


def test_basis_dynamics_is_the_fitted_model_on_the_low_level():
    """`BasisDynamics` of a fit with a nonlinear command basis psi(y) = [1, y_0] gives
    f(y) = Theta^T phi(y) and G(y) = Gamma_0 + y_0 Gamma_1 (first-order), and with the
    linear basis and `second_order` it is `second_order_dynamics(Theta^T, Gamma)`."""
    from reachkit.control.hierarchical import second_order_dynamics
    from reachkit.control.hierarchical.fitting import BasisDynamics

    rng = np.random.default_rng(8)
    theta, gammas = rng.normal(size=(3, 2)), rng.normal(size=(2, 2, 2))
    ys, commands = rng.normal(size=(300, 2)), rng.normal(size=(300, 2))

    def phi(y):
        return jnp.concatenate([jnp.ones(1), y])

    def psi(y):
        return jnp.stack([1.0, y[0]])

    rates = np.asarray(jax.vmap(phi)(ys)) @ theta
    rates += np.einsum("rv,bv->br", gammas[0], commands)
    rates += ys[:, :1] * np.einsum("rv,bv->br", gammas[1], commands)
    dynamics = BasisDynamics(fit_dynamics(ys, commands, rates, phi, psi), phi, psi)
    y = jnp.asarray(ys[3])
    np.testing.assert_allclose(dynamics.f(y), theta.T @ np.asarray(phi(y)), atol=1e-12)
    np.testing.assert_allclose(dynamics.G(y), gammas[0] + ys[3, 0] * gammas[1], atol=1e-12)
    assert (dynamics.ny, dynamics.nv) == (2, 2)

    F, G = rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    ys4 = rng.normal(size=(100, 4))
    fit = fit_dynamics(ys4, commands[:100], ys4 @ F.T + commands[:100] @ G.T, lambda y: y)
    second = BasisDynamics(fit, lambda y: y, second_order=True)
    reference = second_order_dynamics(F, G)
    y4 = jnp.asarray(ys4[0])
    np.testing.assert_allclose(second.f(y4), reference.f(y4), atol=1e-12)
    np.testing.assert_allclose(second.G(y4), reference.G(y4), atol=1e-12)
    with pytest.raises(ValueError, match="passive_basis gives"):
        BasisDynamics(fit, lambda y: jnp.concatenate([y, y]), second_order=True)


@pytest.mark.slow
def test_task_rates_and_hand_force():
    """task_rates is H (a + B u) (the chain's own y' = [p'; J qdd + Jdot qd]); the hand
    force solves J^T f = tau exactly on the 2-link arm and in the least-squares sense
    (J (J^T f - tau) = 0) on the redundant 3-link arm."""
    from reachkit.control.hierarchical.fitting import hand_force, task_rates

    rng = np.random.default_rng(9)
    for n in (2, 3):
        arm = plants.planar_family(n, gravity=9.81)
        x = jnp.asarray(rng.normal(size=(5, 2 * n)))
        tau = jnp.asarray(rng.normal(size=(5, n)))

        def reference(x, tau, arm=arm, n=n):
            q, qd = x[:n], x[n:]
            qdd = arm.forward_dynamics(q, qd, tau)
            pdd = arm.output_jacobian(q) @ qdd + arm.output_jdot_qdot(q, qd)
            return jnp.concatenate([arm.output_jacobian(q) @ qd, pdd])

        rates, expected, forces, jacobians = jax.jit(
            lambda x, tau, arm=arm, reference=reference, n=n: (
                task_rates(arm, arm.hand_state, x, tau),
                jax.vmap(reference)(x, tau),
                hand_force(arm, x, tau),
                jax.vmap(lambda x: arm.output_jacobian(x[:n]))(x),
            )
        )(x, tau)
        np.testing.assert_allclose(rates, expected, rtol=0, atol=1e3 * EPS * np.abs(expected).max())
        for J, ti, fi in zip(
            np.asarray(jacobians), np.asarray(tau), np.asarray(forces), strict=True
        ):
            residual = J.T @ fi - ti
            scale = 64 * EPS * np.linalg.cond(J) ** 2 * np.abs(ti).max()
            if n == 2:
                np.testing.assert_allclose(residual, 0.0, atol=scale)
            np.testing.assert_allclose(J @ residual, 0.0, atol=scale * np.abs(J).max())


def test_pooled_variance_explained_is_the_share_of_the_total_sum_of_squares():
    """1 - SS_res / SS over both targets at once, computed directly from the residuals of
    the fitted coefficients, about the mean and about zero; 1 for a noiseless fit."""
    from reachkit.control.hierarchical.fitting import pooled_variance_explained

    rng = np.random.default_rng(12)
    features = rng.normal(size=(200, 3))
    targets = features @ rng.normal(size=(3, 2)) + rng.normal(size=(200, 2)) * [0.1, 2.0] + 5
    fit = least_squares_fit(features, targets)
    residual = targets - features @ fit.coefficients
    centred = targets - targets.mean(axis=0)
    expected = 1 - np.sum(residual**2) / np.sum(centred**2)
    raw = 1 - np.sum(residual**2) / np.sum(targets**2)
    np.testing.assert_allclose(pooled_variance_explained(fit, targets), expected, rtol=1e-12)
    np.testing.assert_allclose(
        pooled_variance_explained(fit, targets, about_mean=False), raw, rtol=1e-12
    )
    exact = least_squares_fit(features, features @ np.ones((3, 2)))
    np.testing.assert_allclose(
        pooled_variance_explained(exact, features @ np.ones((3, 2))), 1.0, atol=1e-12
    )
    with pytest.raises(ValueError, match="targets must have shape"):
        pooled_variance_explained(fit, np.ones((200, 3)))


def test_hand_model_recovers_an_affine_second_order_model_and_its_cost():
    """Eq. (58) with a constant term: data from p'' = F y + f0 + G v~ and r = v~^T R v~
    exactly give back F, f0, G and R, all variance explained, and the model's y' =
    [p'; p'']. Least squares on exact data: error below c eps cond(features) times the
    coefficients' size, c = 64."""
    rng = np.random.default_rng(4)
    F, f0, G = rng.normal(size=(2, 4)), rng.normal(size=2), rng.normal(size=(2, 2))
    root = rng.normal(size=(2, 2))
    R = root @ root.T + np.eye(2)
    y, force = rng.normal(size=(300, 4)), rng.normal(size=(300, 2))
    data = {
        "y": y,
        "force": force,
        "pdd": y @ F.T + f0 + force @ G.T,
        "r": np.einsum("ni,ij,nj->n", force, R, force),
    }
    model = fit_hand_model(data, affine=True)
    features = np.concatenate([y, np.ones((300, 1)), force], 1)
    tol = 64 * EPS * np.linalg.cond(features) * max(np.abs(F).max(), np.abs(G).max(), 1.0)
    system = model.dynamics
    np.testing.assert_allclose(np.asarray(system.G_matrix)[2:], G, rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(system.F)[2:], F, rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(system.f0)[2:], f0, rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(system.F)[:2], np.eye(4)[2:], rtol=0, atol=0)
    products = np.stack([force[:, 0] ** 2, force[:, 0] * force[:, 1], force[:, 1] ** 2], 1)
    np.testing.assert_allclose(
        model.R, R, rtol=0, atol=64 * EPS * np.linalg.cond(products) * np.abs(R).max()
    )
    # The fitted p'' errs by at most tol per coefficient times |features|_1 per sample,
    # so the unexplained share is below that squared over the variance of p''.
    miss = tol * np.abs(features).sum(axis=1).max()
    assert 1 - model.stats["pdd_explained"] <= miss**2 / data["pdd"].var(axis=0).min()
    # Weyl: the eigenvalues move by at most |R_fit - R|_2 <= 2 max|R_fit - R| (2 x 2).
    R_error = 2 * np.abs(model.R - R).max()
    assert abs(model.stats["R_min_eigenvalue"] - np.linalg.eigvalsh(R).min()) <= R_error + 4 * EPS
    without = fit_hand_model(data, affine=False)  # eq. (58) as printed: f0 unexplained
    assert without.stats["pdd_explained"] < model.stats["pdd_explained"]
    assert np.all(np.asarray(without.dynamics.f0) == 0)


@jax.jit
def _at_the_hand(arm, x, tau):
    """Independent per-sample references: J, M's condition's inputs, qdd and p''."""
    q, qd = x[:2], x[2:]
    J = arm.output_jacobian(q)
    qdd = arm.forward_dynamics(q, qd, tau)
    return J, arm.mass_matrix(q), qdd, J @ qdd + arm.output_jdot_qdot(q, qd), arm.output(x)


def test_hand_model_data_is_the_forward_dynamics_at_the_hand():
    """y = [p; J qd], p'' = J M^-1 (tau - n) + Jdot qd (the chain's forward dynamics),
    v~ = (J J^T)^-1 J tau and r = weight |tau|^2 for samples of the 2-link arm, to the
    round-off of the M solve (64 eps cond(M) of the accelerations' size)."""
    arm = plants.planar_family(2, gravity=9.81)
    rng = np.random.default_rng(5)
    states = np.concatenate([rng.uniform(-3, 3, (4, 2)), rng.uniform(-1, 1, (4, 2))], 1)
    torques = rng.normal(size=(4, 2))
    data = hand_model_data(arm, states, torques, 0.5)
    J, M, qdd, expected, p = map(
        np.asarray, jax.vmap(_at_the_hand, (None, 0, 0))(arm, states, torques)
    )
    for i, tau in enumerate(torques):
        cond = np.linalg.cond(M[i])
        # The same formulas in two programs: a few roundings of the reach and of |J| |qd|.
        size = np.concatenate(
            [np.full(2, arm.output_reach()), np.abs(J[i]) @ np.abs(states[i, 2:])]
        )
        y = np.concatenate([p[i], J[i] @ states[i, 2:]])
        assert np.all(np.abs(data["y"][i] - y) <= 16 * EPS * size)
        scale = np.abs(J[i]).max() * np.abs(qdd[i]).max() + np.abs(expected[i]).max()
        np.testing.assert_allclose(
            data["pdd"][i], expected[i], rtol=0, atol=64 * EPS * cond * scale
        )
        residual = J[i].T @ data["force"][i] - tau
        np.testing.assert_allclose(
            residual, 0, atol=64 * EPS * np.linalg.cond(J[i]) ** 2 * np.abs(tau).max()
        )
        assert data["r"][i] == pytest.approx(0.5 * tau @ tau, rel=4 * EPS)


def test_refit_runs_count_rounds_and_stops_where_no_model_is_fitted():
    """Section 3.4's loop: each round fits to the last trajectory and runs the new model;
    a fit that returns None ends it; a negative count is refused."""
    fitted, ran = [], []

    def fit(trajectory):
        fitted.append(trajectory)
        return None if trajectory >= 3 else trajectory + 0.5

    def run(model):
        ran.append(model)
        return int(model + 0.5)

    rounds = refit(fit, run, 0, count=10)
    assert rounds == [(0.5, 1), (1.5, 2), (2.5, 3)]
    assert fitted == [0, 1, 2, 3] and ran == [0.5, 1.5, 2.5]
    assert refit(fit, run, 0, count=2) == [(0.5, 1), (1.5, 2)]
    assert refit(fit, run, 0, count=0) == []
    with pytest.raises(ValueError, match="count must be an integer >= 0"):
        refit(fit, run, 0, count=-1)
