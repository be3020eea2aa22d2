"""Nori-Frezza section 5.2 / Appendix D (experiment nf-timescale): one set of six
time-scaled primitives reaches in T / alpha; invariants, closed forms and scaling laws
recomputed from the stored arrays."""

from __future__ import annotations

import json

import equinox as eqx
import numpy as np
import pytest

import reachkit.experiments.nori_frezza.nf_timescale  # noqa: F401  (registers nf-timescale)
from reachkit import plants
from reachkit.experiments import ExperimentConfig
from reachkit.experiments.nori_frezza.nf_timescale import NFTimescale

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "nf-timescale"
FAMILY = "minimum_jerk"  # the quick run's family
CHECK_NAMES = {
    "minimum jerk: joint error at T/alpha [rad]",
    "minimum jerk: velocity error at T/alpha / alpha [rad/s]",
    "minimum jerk: normalized-time trajectories coincide [rad]",
    "minimum jerk: torque scales as alpha^2",
    "combinators solve Appendix D's matrix equation",
    "sum_k lambda_k alpha_k^2 = alpha^2, sum_k lambda_k alpha_k = alpha",
    "one primitives object for every alpha",
    "the same primitives for every alpha",
    "finite states",
    "primitives invariant except for the time scaling (after Prop. 6)",
    "torque grows as alpha^2",
}
SEED_CHECKS = {
    "primitives invariant except for the time scaling (after Prop. 6)",
    "torque grows as alpha^2",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    kinds = {r["name"]: r["kind"] for r in records}
    assert {n for n, k in kinds.items() if k == "seed"} == SEED_CHECKS
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["timescale.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_peak_joint_speed_scales_exactly_with_alpha(arrays):
    """qd_alpha(t) = alpha qd_1(alpha t): the peak joint speed of each reach, recomputed
    from the states, is alpha times alpha = 1's; the movement takes T / alpha."""
    alphas = arrays["alphas"]
    states = arrays[f"{FAMILY}/states"]  # (A, B, steps + 1, 4)
    peak = np.abs(states[..., 2:]).max(axis=(-2, -1))  # (A, B)
    reference = peak[list(alphas).index(1.0)]
    np.testing.assert_allclose(peak, alphas[:, None] * reference[None], rtol=1e-10)
    np.testing.assert_allclose(peak, arrays[f"{FAMILY}/peak_speed"])
    np.testing.assert_allclose(arrays["times"][:, -1], 1.0 / alphas, rtol=1e-12)


def test_joint_paths_are_the_minimum_jerk_quintic_in_normalized_time(arrays):
    """On the exactly linearized arm the rest-to-rest minimum-jerk reach is Flash and
    Hogan's quintic q0 + d (10 tau^3 - 15 tau^4 + 6 tau^5) in each joint, for every
    alpha: within the zero-order-hold error the experiment bounds (2 x 3 |d| / steps)."""
    tau = arrays["tau"]
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    q0, targets = arrays["q0"], arrays["targets"]
    quintic = q0 + (targets - q0)[:, None, :] * shape[None, :, None]  # (B, steps + 1, 2)
    q = arrays[f"{FAMILY}/states"][..., :2]
    bound = 2 * 3 * np.abs(targets - q0).max() / int(arrays["steps"])
    assert np.abs(q - quintic[None]).max() < bound
    # ... and the bound discriminates: the minimum-energy cubic 3 tau^2 - 2 tau^3 fails it.
    cubic = q0 + (targets - q0)[:, None, :] * (3 * tau**2 - 2 * tau**3)[None, :, None]
    assert np.abs(q - cubic[None]).max() > bound


def test_combinators_recomputed_from_appendix_d(arrays):
    """lambda solves Appendix D's matrix equation, rebuilt here with NumPy from the stored
    scales and points; sum_k lambda_k = alpha (3 - alpha) / 2 for the seed's scales."""
    scales, points = arrays["scales"], arrays["convergence_points"]
    matrix = np.vstack(
        [
            scales**2,
            scales,
            (scales[:, None] ** 2 * points[:, :2]).T,
            (scales[:, None] * points[:, 2:]).T,
        ]
    )
    for i, alpha in enumerate(arrays["alphas"]):
        for b, qf in enumerate(arrays["targets"]):
            rhs = np.concatenate([[alpha**2, alpha], alpha**2 * qf, np.zeros(2)])
            lam = np.linalg.solve(matrix, rhs)
            np.testing.assert_allclose(arrays[f"{FAMILY}/lambdas"][i, b], lam, atol=1e-12)
    alphas = arrays["alphas"]
    np.testing.assert_allclose(
        arrays[f"{FAMILY}/lambda_sum"], np.tile(alphas * (3 - alphas) / 2, (3, 1)).T, atol=1e-12
    )


def test_wrong_model_misses_the_target_but_stays_time_scaled(tmp_path):
    """A controller model with 20% too little mass misses q_f, yet the reaches still
    coincide in normalized time: plant and model both have N = 0, so the closed loop
    (u = alpha^2 u_1, M qdd + C qd = u) is exactly time-scaled whatever the error. The
    rollouts reuse the `outcome` run's compilations (same structure)."""
    arm = plants.get("nori_frezza_arm")
    wrong = eqx.tree_at(
        lambda c: (c.masses, c.inertias), arm, (0.8 * arm.masses, 0.8 * arm.inertias)
    )
    experiment = NFTimescale(controller_model=wrong)
    result = experiment.run(ExperimentConfig(size="quick", out=tmp_path))
    checks = {c.name: c for c in experiment.checks(result)}
    assert not checks["minimum jerk: joint error at T/alpha [rad]"].passed
    assert checks["minimum jerk: normalized-time trajectories coincide [rad]"].passed
    assert checks["finite states"].passed
