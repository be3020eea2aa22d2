"""Nori-Frezza Fig. 4 / Table 5: invariants pass, and the eq. (38) check can fail."""

from __future__ import annotations

import json

import numpy as np

from reachkit.experiments import ExperimentConfig
from reachkit.experiments.nori_frezza.nf_fig4_table5 import NFFig4Table5
from reachkit.report import FIELDS

ID = "nf-fig4-table5"
CHECK_NAMES = {
    "eq. 38 by Monte Carlo [standard errors]",
    "optimum beats random placements",
    "random placements |det Lambda^-1| = 1",
    "optimum attains Appendix F's minimum",
    "optimum |det Lambda| = 1",
    "Table 5 up to an orthogonal map",
    "equally spaced convergence points",
}


def test_invariants_pass_and_checks_json_has_the_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert all(list(r) == list(FIELDS) for r in records)
    kinds = {r["name"]: r["kind"] for r in records}
    assert kinds["Table 5 up to an orthogonal map"] == "seed"
    assert kinds["equally spaced convergence points"] == "seed"
    assert all(r["passed"] for r in records)  # Table 5 is reproduced up to an orthogonal map
    assert [p.name for p in outcome.figures] == ["fig4.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_arrays_hold_the_points_and_the_monte_carlo(outcome):
    with np.load(outcome.arrays) as stored:
        arrays = dict(stored)
    assert arrays["optimal_points"].shape == (3, 2)
    assert arrays["random_points"].shape == (200, 3, 2)
    # Unit disk: E[lambda^T lambda] = (1/4) 2 sqrt(3) + 1/3 at the optimum (Appendix F).
    np.testing.assert_allclose(arrays["optimal_energy"], np.sqrt(3) / 2 + 1 / 3, rtol=1e-12)
    np.testing.assert_allclose(arrays["mc_combinator_energy"], arrays["optimal_energy"], rtol=0.01)


def test_monte_carlo_check_fails_with_a_wrong_prediction_scale(tmp_path):
    experiment = NFFig4Table5(prediction_scale=1.5)  # Sigma_Delta scaled by 1.5 in eq. 38
    result = experiment.run(ExperimentConfig(size="quick", out=tmp_path))
    checks = {c.name: c for c in experiment.checks(result)}
    mc = checks["eq. 38 by Monte Carlo [standard errors]"]
    assert not mc.passed and mc.measured > 20
    assert checks["optimum |det Lambda| = 1"].passed
