"""Todorov-Li-Pan section 5.1 (experiment tlp-fig5): trivial versus adapted high-level
dynamics. Slow (iLQG on the arm and on the augmented plant of the implicit method, minutes
even at the quick size): `pytest -m slow`."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.todorov_li_pan.tlp_fig5  # noqa: F401  (registers tlp-fig5)
from reachkit.experiments.todorov_li_pan.tlp_fig5 import DISTANCE, MAIN, STEPS

pytestmark = pytest.mark.slow

ID = "tlp-fig5"
CHECK_NAMES = {
    "every reach finite",
    "every cost finite",
    "iLQG converged on every reach",
    "the optimum is below every two-level controller",
    "variance of p'' explained by the affine fit (about the mean)",
    "variance of r explained (about the mean)",
    "total cost reduction of the adapted controller",
    "share of adapted paths curved (straightness > 1%)",
    "implicit method: cost reduction",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert [p.name for p in outcome.figures] == ["fig5.png"]


def test_reaches_are_the_seeds_and_the_trivial_paths_are_straight(arrays):
    """Eight targets 0.3 m from the start, 500 steps; the trivial controller (eq. 51)
    makes the hand a point mass under an isotropic LQ law, whose path to a target from
    rest is the straight segment: the paths deviate from the chord by far less than the
    1% that counts as curved (the law is computed on the Euler-discretized model, the
    arm stepped by RK4)."""
    paths = arrays[f"{MAIN}/trivial/paths"]
    targets = arrays[f"{MAIN}/targets"]
    assert paths.shape == (8, STEPS + 1, 2)
    np.testing.assert_allclose(np.linalg.norm(targets - paths[:, 0], axis=1), DISTANCE, rtol=1e-12)
    assert np.all(arrays[f"{MAIN}/trivial/straightness"] < 1e-2)
