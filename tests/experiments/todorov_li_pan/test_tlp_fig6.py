"""Todorov-Li-Pan 5.2, Figs. 6b-6c (experiment tlp-fig6): its quick run's checks, and its
stored costs recomputed from the stored trajectories by an independent NumPy
transcription of eq. (60)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.todorov_li_pan.tlp_fig6  # noqa: F401  (registers tlp-fig6)
from reachkit.experiments.todorov_li_pan.tlp_fig6 import CONTROLLERS, DT, R_SCALE, T_ON

#: The quick run compiles three iLQG problems (over 2 minutes on the 2-core CI machine).
pytestmark = pytest.mark.slow

ID = "tlp-fig6"
INVARIANTS = [
    "iLQG optimum within [0, 1]",
    "bounds in iLQG's backward pass",
    "iLQG optimum converged",
    "simulated optimum is the iLQG trajectory",
]


def test_invariants_pass_and_every_claim_is_recorded(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert [r["name"] for r in records if r["kind"] == "invariant"] == INVARIANTS
    assert len([r for r in records if r["kind"] == "seed"]) == 6
    assert [p.name for p in outcome.figures] == ["fig6b.png", "fig6c.png"]


def numpy_cost(states, controls, target, pcsa):
    """Eq. (60): sum over knots after T_ON and the final state of |p - p*|^2, plus
    u^T R u at every knot, R = R_SCALE diag(PCSA) / mean(PCSA); hand of the two links
    (l1 = 0.30 m, l2 = 0.33 m, the reference file)."""
    q1, q12 = states[:, 0], states[:, 0] + states[:, 1]
    hand = np.stack([0.3 * np.cos(q1) + 0.33 * np.cos(q12), 0.3 * np.sin(q1) + 0.33 * np.sin(q12)])
    error = ((hand.T - target) ** 2).sum(axis=1)
    knots = np.arange(controls.shape[0])
    window = error[:-1][knots * DT > T_ON].sum() + error[-1]
    weights = R_SCALE * pcsa / pcsa.mean()
    return window + (controls**2 * weights).sum()


def test_costs_are_eq_60_of_the_stored_trajectories(arrays):
    pcsa = np.array([18.0, 14.0, 22.0, 12.0, 5.0, 10.0])
    for i in range(len(CONTROLLERS)):
        for b, target in enumerate(arrays["targets"]):
            expected = numpy_cost(
                arrays[f"{i}_states"][b], arrays[f"{i}_controls"][b], target, pcsa
            )
            np.testing.assert_allclose(arrays[f"{i}_cost"][b], expected, rtol=1e-12)
