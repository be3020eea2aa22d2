"""Optimal convergence points (Nori-Frezza section 7): eqs. (19), (37)-(39), Table 5."""

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.primitives.convergence_points import (
    combinator_matrix,
    combinators,
    convergence_error,
    error_covariance,
    expected_combinator_energy,
    minimum_combinator_energy,
    normalize_placement,
    optimal_convergence_points,
    placement_invariants,
    random_placement,
    same_up_to_orthogonal,
    sample_targets,
    table5_points,
    target_second_moment,
)

DIMENSIONS = [1, 2, 3, 4, 6, 8]


def edge(n: int) -> float:
    """Edge of the optimal regular simplex: sqrt(2) (n+1)^{-1/(2n)}."""
    return np.sqrt(2.0) * (n + 1) ** (-1.0 / (2 * n))


def random_orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return a @ a.T / n + 0.1 * np.eye(n)


# --------------------------------------------------------------------------- eq. 19, 37


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_combinators_sum_to_one_and_reconstruct_target(n, seed):
    rng = np.random.default_rng(seed)
    points = random_placement(rng, n)
    z = sample_targets(rng, n, 7)
    lam = combinators(points, z)
    assert lam.shape == (7, n + 1)
    np.testing.assert_allclose(lam.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(lam @ points, z, atol=1e-9)
    np.testing.assert_allclose(combinators(points, z[0]), lam[0], atol=1e-12)


def test_convergence_error_is_weighted_sum_of_point_errors():
    rng = np.random.default_rng(0)
    points = optimal_convergence_points(3)
    z = sample_targets(rng, 3, 5)
    delta = rng.standard_normal((5, 4, 3))
    e = convergence_error(combinators(points, z), delta)
    # the system actually reaches sum_k lambda_k (z^k + Delta_k) = z + e
    reached = np.einsum("bk,bkn->bn", combinators(points, z), points + delta)
    np.testing.assert_allclose(reached, z + e, atol=1e-12)


# --------------------------------------------------------------------------- eq. 39


@pytest.mark.parametrize("n", DIMENSIONS)
def test_optimum_is_regular_simplex_with_unit_det(n):
    points = optimal_convergence_points(n)
    inv = placement_invariants(points)
    assert points.shape == (n + 1, n)
    np.testing.assert_allclose(inv.distances, edge(n), rtol=1e-12)
    assert inv.centroid_norm < 1e-12
    np.testing.assert_allclose(abs(np.linalg.det(combinator_matrix(points))), 1.0, rtol=1e-12)
    np.testing.assert_allclose(inv.volume, 1.0, rtol=1e-12)
    # Appendix F: D = Lambda_hat^{-T} M Lambda_hat^{-1} = (n+1)^{1/n} I
    v = np.ones(n)
    m = np.eye(n) + np.outer(v, v)
    hat_inv = np.linalg.inv((points[:-1] - points[-1]).T)
    np.testing.assert_allclose(
        hat_inv.T @ m @ hat_inv, (n + 1) ** (1.0 / n) * np.eye(n), atol=1e-12
    )
    for distribution in ("ball", "sphere"):
        s = target_second_moment(n, distribution=distribution)
        np.testing.assert_allclose(
            expected_combinator_energy(points, target_second_moment=s),
            minimum_combinator_energy(n, distribution=distribution),
            rtol=1e-12,
        )


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_eq39_with_another_factor_L_is_an_orthogonal_image(n):
    """Note 12: any L with L^T L = M (here the symmetric root) gives the same set up
    to an orthogonal map, found by Procrustes with the labels kept."""
    v = np.ones(n)
    m = np.eye(n) + np.outer(v, v)
    root = np.real(scipy.linalg.sqrtm(m))
    basis = np.vstack([np.eye(n), np.zeros((1, n))])
    other = ((n + 1) ** (-1 / (2 * n)) * np.linalg.solve(root.T, m @ basis.T - v[:, None])).T
    ours = optimal_convergence_points(n)
    assert same_up_to_orthogonal(ours, other, atol=1e-12)
    q, _ = scipy.linalg.orthogonal_procrustes(ours, other)
    np.testing.assert_allclose(ours @ q, other, atol=1e-12)


def test_rotation_and_center_notes_12_13():
    rng = np.random.default_rng(1)
    n = 3
    q = random_orthogonal(rng, n)
    c = np.array([0.3, -0.2, 0.1])
    rotated = optimal_convergence_points(n, rotation=q)
    np.testing.assert_allclose(rotated, optimal_convergence_points(n) @ q.T, atol=1e-12)
    np.testing.assert_allclose(
        expected_combinator_energy(rotated), minimum_combinator_energy(n), rtol=1e-12
    )
    # Note 13: targets centred at c -> optimum translated by c
    moved = optimal_convergence_points(n, rotation=q, center=c)
    s = target_second_moment(n) + np.outer(c, c)
    np.testing.assert_allclose(
        expected_combinator_energy(moved, target_mean=c, target_second_moment=s),
        minimum_combinator_energy(n),
        rtol=1e-12,
    )


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_closed_form_energy_equals_appendix_f_form(n, seed):
    """tr(G S) + 2 g^T mu + c == tr(D Cov) + (mu - z_c)^T D (mu - z_c) + 1/(n+1)."""
    rng = np.random.default_rng(seed)
    points = rng.standard_normal((n + 1, n))
    assume(np.linalg.cond(combinator_matrix(points)) < 1e6)
    mu = rng.standard_normal(n)
    cov = random_spd(rng, n)
    v = np.ones(n)
    hat_inv = np.linalg.inv((points[:-1] - points[-1]).T)
    d = hat_inv.T @ (np.eye(n) + np.outer(v, v)) @ hat_inv
    dz = mu - points.mean(axis=0)
    expected = np.trace(d @ cov) + dz @ d @ dz + 1.0 / (n + 1)
    got = expected_combinator_energy(
        points, target_mean=mu, target_second_moment=cov + np.outer(mu, mu)
    )
    np.testing.assert_allclose(got, expected, rtol=1e-9)


@pytest.mark.parametrize(("n", "distribution"), [(2, "ball"), (2, "sphere"), (3, "ball")])
def test_numerical_minimum_matches_prop9(n, distribution):
    """An independent minimisation of E[lambda^T lambda] over all placements (rescaled
    to |det Lambda| = 1) reaches the value of eq. (39) and a regular simplex."""
    rng = np.random.default_rng(2)
    s = target_second_moment(n, distribution=distribution)

    def cost(flat):
        try:
            p = normalize_placement(flat.reshape(n + 1, n))
        except ValueError:
            return 1e6
        return expected_combinator_energy(p, target_second_moment=s)

    best = min(
        (
            scipy.optimize.minimize(cost, rng.standard_normal((n + 1) * n), method="BFGS")
            for _ in range(3)
        ),
        key=lambda r: r.fun,
    )
    target = minimum_combinator_energy(n, distribution=distribution)
    np.testing.assert_allclose(best.fun, target, rtol=1e-7)
    found = normalize_placement(best.x.reshape(n + 1, n))
    assert same_up_to_orthogonal(found, optimal_convergence_points(n), atol=1e-3)


# --------------------------------------------------------------------------- Monte Carlo


@pytest.mark.parametrize(
    ("n", "distribution", "optimal"), [(2, "ball", True), (2, "sphere", False), (3, "ball", False)]
)
def test_monte_carlo_error_covariance_eq38(n, distribution, optimal):
    """E[e] = 0 and E[e e^T] = Sigma_Delta E[lambda^T lambda], within 5 standard errors."""
    rng = np.random.default_rng(3)
    size = 200_000
    points = optimal_convergence_points(n) if optimal else random_placement(rng, n)
    sigma = random_spd(rng, n)
    z = sample_targets(rng, n, size, distribution=distribution)
    delta = rng.multivariate_normal(np.zeros(n), sigma, size=(size, n + 1))
    lam = combinators(points, z)
    e = convergence_error(lam, delta)

    se_mean = e.std(axis=0) / np.sqrt(size)
    assert np.all(np.abs(e.mean(axis=0)) < 5 * se_mean), e.mean(axis=0)

    products = e[:, :, None] * e[:, None, :]
    sample_cov = products.mean(axis=0)
    se_cov = products.std(axis=0) / np.sqrt(size)
    predicted = error_covariance(
        points, sigma, target_second_moment=target_second_moment(n, distribution=distribution)
    )
    assert np.all(np.abs(sample_cov - predicted) < 5 * se_cov), (sample_cov, predicted, se_cov)

    energy = (lam**2).sum(axis=1)
    closed = expected_combinator_energy(
        points, target_second_moment=target_second_moment(n, distribution=distribution)
    )
    assert abs(energy.mean() - closed) < 5 * energy.std() / np.sqrt(size)


@pytest.mark.parametrize("centroid_scale", [0.0, 0.5])
@pytest.mark.parametrize("n", [2, 3])
def test_random_placements_have_larger_error_variance(n, centroid_scale):
    """200 random placements with |det Lambda^{-1}| = 1: the closed-form E[lambda^T
    lambda] (hence tr E[e e^T]) is never below the optimum, and the Monte Carlo
    estimates with common targets agree within 4 standard errors. Random centroids
    N(0, centroid_scale^2 I); centroid_scale = 0 isolates the shape term D."""
    rng = np.random.default_rng(4)
    z = sample_targets(rng, n, 20_000)
    best = optimal_convergence_points(n)
    best_energy = (combinators(best, z) ** 2).sum(axis=1)
    floor = minimum_combinator_energy(n)
    ratios = []
    for _ in range(200):
        points = random_placement(rng, n, centroid_scale=centroid_scale)
        np.testing.assert_allclose(abs(np.linalg.det(combinator_matrix(points))), 1.0, rtol=1e-9)
        closed = expected_combinator_energy(points)
        assert closed >= floor - 1e-12
        diff = (combinators(points, z) ** 2).sum(axis=1) - best_energy
        assert diff.mean() >= -4 * diff.std() / np.sqrt(z.shape[0]), (points, diff.mean())
        ratios.append(closed / floor)
    assert min(ratios) > 1.0


# --------------------------------------------------------------------------- Table 5


def test_table5_printed_values_equal_our_optimum_up_to_orthogonal_map():
    """Section 8 (l1 = l2 = 0.5, reachable set = unit disk, z_f^k = [y_f^k, 0]):
    Prop. 9 applied in the y-plane (n = 2). The printed Table 5 is our eq. (39)
    optimum up to an orthogonal map, to machine precision: an equilateral
    triangle of side sqrt(2)/3^{1/4} = 1.07457, centroid at the origin,
    circumradius sqrt(2/3)/3^{1/4} = 0.62040, |det Lambda| = 1."""
    printed = table5_points()
    assert printed.shape == (3, 4)
    np.testing.assert_array_equal(printed[:, 2:], 0.0)  # zero final velocity
    ours = optimal_convergence_points(2)
    inv, ref = placement_invariants(ours), placement_invariants(printed)
    np.testing.assert_allclose(ref.distances, inv.distances, atol=1e-12)
    np.testing.assert_allclose(ref.distances, np.sqrt(2) / 3**0.25, atol=1e-12)
    np.testing.assert_allclose(ref.norms, np.sqrt(2 / 3) / 3**0.25, atol=1e-12)
    assert ref.centroid_norm < 1e-12 and inv.centroid_norm < 1e-12
    np.testing.assert_allclose(ref.volume, 1.0, atol=1e-12)
    assert same_up_to_orthogonal(ours, printed, atol=1e-12)
    # the orthogonal map itself (labels kept): Procrustes residual is zero
    q, _ = scipy.linalg.orthogonal_procrustes(ours, printed[:, :2])
    np.testing.assert_allclose(ours @ q, printed[:, :2], atol=1e-12)
    np.testing.assert_allclose(
        expected_combinator_energy(printed[:, :2]), minimum_combinator_energy(2)
    )


def test_same_up_to_orthogonal_rejects_other_sets():
    ours = optimal_convergence_points(2)
    assert not same_up_to_orthogonal(ours, 1.01 * ours)
    assert not same_up_to_orthogonal(ours, ours + 0.1)
    assert not same_up_to_orthogonal(ours, optimal_convergence_points(3))


# --------------------------------------------------------------------------- errors


def test_errors():
    with pytest.raises(ValueError, match="n must be >= 1"):
        optimal_convergence_points(0)
    with pytest.raises(TypeError, match="integer"):
        optimal_convergence_points(2.0)
    with pytest.raises(ValueError, match=r"shape \(n \+ 1, n\)"):
        combinator_matrix(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="targets must have shape"):
        combinators(optimal_convergence_points(2), np.zeros(3))
    with pytest.raises(ValueError, match="eq. \\(17\\)"):
        combinators(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), np.zeros(2))
    with pytest.raises(ValueError, match="eq. \\(17\\)"):
        normalize_placement(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    with pytest.raises(ValueError, match="orthogonal"):
        optimal_convergence_points(2, rotation=2 * np.eye(2))
    with pytest.raises(ValueError, match="center"):
        optimal_convergence_points(2, center=np.zeros(3))
    with pytest.raises(ValueError, match="distribution"):
        target_second_moment(2, distribution="cube")
    with pytest.raises(ValueError, match="radius"):
        target_second_moment(2, radius=0.0)
    with pytest.raises(ValueError, match="sigma_delta"):
        error_covariance(optimal_convergence_points(2), np.eye(3))
    with pytest.raises(ValueError, match="errors must have shape"):
        convergence_error(np.ones(3), np.ones((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        combinator_matrix(np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="target_mean"):
        expected_combinator_energy(optimal_convergence_points(2), target_mean=np.zeros(3))
