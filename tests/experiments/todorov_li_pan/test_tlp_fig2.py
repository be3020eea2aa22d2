"""Todorov-Li-Pan section 2.1 (experiment tlp-fig2): the optimal controller of the
redundant task x1 + x2 = T against the fixed-point controller; the exact moments
recomputed from the stored gains by an independent NumPy propagation."""

from __future__ import annotations

import json

import numpy as np

import reachkit.experiments.todorov_li_pan.tlp_fig2  # noqa: F401  (registers tlp-fig2)
from reachkit.experiments.todorov_li_pan.tlp_fig2 import CONTROLLERS, REDUNDANT, TASK, TLPFig2

ID = "tlp-fig2"
CHECK_NAMES = {
    "optimal law: u1 = u2, a function of x1 + x2",
    "exact moments agree with Monte Carlo",
    "each law is optimal for its own cost",
    "exact expected cost = Riccati cost-to-go",
    "Riccati recursions succeeded",
    "less control energy (optimal / fixed point)",
    "less variance in the task direction (optimal / fixed point)",
    "more variance in the redundant direction (optimal / fixed point)",
}
SEED_CHECKS = {name for name in CHECK_NAMES if "(optimal / fixed point)" in name}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert {r["name"] for r in records if r["kind"] == "seed"} == SEED_CHECKS
    assert [p.name for p in outcome.figures] == ["fig2.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def numpy_moments(a, sigma, gains, feedforward, cov0):
    """Mean and covariance of x_{t+1} = a x + u (1 + sigma eps), u = -L x + l, x0 ~
    N(0, cov0), by the elementwise form of the noise: Cov[u * eps] = sigma^2 diag(E[u u'])."""
    mean, cov = np.zeros(2), cov0
    for L, l in zip(gains, feedforward, strict=True):
        u_mean, u_cov = -L @ mean + l, L @ cov @ L.T
        second = u_cov + np.outer(u_mean, u_mean)
        closed = a * np.eye(2) - L
        cov = closed @ cov @ closed.T + sigma**2 * np.diag(np.diag(second))
        mean = a * mean + u_mean
    return mean, cov


def test_final_moments_recomputed_with_numpy(arrays):
    """The stored exact final mean and covariance of both controllers equal an
    independent NumPy propagation from the stored gains, to round-off."""
    for name in CONTROLLERS:
        mean, cov = numpy_moments(
            float(arrays["a"]),
            float(arrays["sigma"]),
            arrays[f"{name}/gains"],
            arrays[f"{name}/feedforward"],
            arrays["initial_cov"],
        )
        np.testing.assert_allclose(arrays[f"{name}/mean"][-1], mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(arrays[f"{name}/cov"][-1], cov, rtol=0, atol=1e-12 * cov.max())


def test_optimal_means_are_symmetric_and_fixed_point_covariance_is_isotropic(arrays):
    """By symmetry both final means lie on the diagonal x1 = x2; the fixed-point law
    treats both directions alike (its final weight is isotropic), so its covariance
    has equal task and redundant variances, and the optimal law's does not."""
    for name in CONTROLLERS:
        mean = arrays[f"{name}/mean"][-1]
        assert abs(mean[0] - mean[1]) <= 1e-14
    cov = arrays["fixed_point/cov"][-1]
    np.testing.assert_allclose(TASK @ cov @ TASK, REDUNDANT @ cov @ REDUNDANT, rtol=1e-12)
    cov = arrays["optimal/cov"][-1]
    assert REDUNDANT @ cov @ REDUNDANT > 10 * TASK @ cov @ TASK


def test_no_noise_leaves_the_redundant_direction_untouched(tmp_path):
    """Without noise (sigma = 0) and with a = 1 the optimal law never acts in the
    redundant direction: its final redundant variance is the initial one exactly, and
    the checks still pass."""
    from reachkit.experiments import ExperimentConfig

    experiment = TLPFig2(sigma=0.0)
    result = experiment.run(ExperimentConfig(size="quick", out=tmp_path))
    initial = REDUNDANT @ result["initial_cov"] @ REDUNDANT
    final = REDUNDANT @ result["optimal/cov"][-1] @ REDUNDANT
    np.testing.assert_allclose(final, initial, rtol=1e-12)
    checks = {c.name: c for c in experiment.checks(result)}
    assert checks["optimal law: u1 = u2, a function of x1 + x2"].passed
    assert checks["each law is optimal for its own cost"].passed
