"""Hersch-Billard Fig. 1 and eq. (29) (experiment hb-vite): the stored VITE reaches
recomputed independently (NumPy recurrence, SciPy expm), the errata and their checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

import reachkit.experiments.hersch_billard.hb_vite  # noqa: F401  (registers hb-vite)
from reachkit.experiments.hersch_billard.hb_vite import DEFAULT, GRID_PER_STEP, HBVite

ID = "hb-vite"
SEED_CHECKS = {"Fig. 1's defaults do not overshoot", "eq. (29) as printed"}
# Round-off of a few hundred steps of a contracting recurrence on states of size <= 1.
RECURRENCE_ATOL = 1e-11
# Dopri8 at rtol = atol = 1e-12 (reachkit.sim.reference) against the exact flow.
ODE_ATOL = 1e-9


def test_invariants_pass_and_the_errata_are_recorded(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    seeds = {r["name"]: r for r in records if r["kind"] == "seed"}
    assert set(seeds) == SEED_CHECKS
    assert all(r["erratum"] and not r["passed"] for r in seeds.values())
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["fig1.png"]


def test_discrete_reaches_are_the_recurrence_of_eqs_19_20_25(arrays):
    """v_{t+1} = v_t + alpha (-v_t + beta (1 - r_t)), r_{t+1} = r_t + v_{t+1}, by NumPy."""
    for (alpha, beta), stored in zip(arrays["pairs"], arrays["discrete"], strict=True):
        r, v, path = 0.0, 0.0, [0.0]
        for _ in range(stored.size - 1):
            v += alpha * (-v + beta * (1 - r))
            r += v
            path.append(r)
        np.testing.assert_allclose(stored, path, atol=RECURRENCE_ATOL, rtol=0)


def test_continuous_reaches_are_the_exact_flow_of_eq_3(arrays):
    """e(t) = expm(A t) e(0), A = [[0, 1], [-alpha beta, -alpha]], e(0) = (-1, 0)."""
    times = arrays["grid"][:: 50 * GRID_PER_STEP]
    for (alpha, beta), stored in zip(arrays["pairs"], arrays["continuous"], strict=True):
        a = np.array([[0.0, 1.0], [-alpha * beta, -alpha]])
        exact = [1 + (scipy.linalg.expm(a * t) @ [-1.0, 0.0])[0] for t in times]
        np.testing.assert_allclose(stored[:: 50 * GRID_PER_STEP], exact, atol=ODE_ATOL, rtol=0)


def test_default_overshoot_is_exp_minus_pi_sqrt_2(arrays):
    """zeta = sqrt(alpha / (4 beta)) = sqrt(2/3) for the defaults: the continuous first
    overshoot is exp(-pi zeta / sqrt(1 - zeta^2)) = exp(-pi sqrt(2))."""
    default = int(np.flatnonzero(np.all(arrays["pairs"] == DEFAULT, axis=1))[0])
    assert arrays["at_peak"][default] - 1 == pytest.approx(
        np.exp(-np.pi * np.sqrt(2)), abs=ODE_ATOL
    )
    assert arrays["discrete"][default].max() > 1  # and the discrete form overshoots too


def test_printed_eq_29_is_undefined_and_the_corrected_one_holds():
    rng = np.random.default_rng(0)
    jacobian = rng.normal(size=(3, 4))
    gram = 0.1 * np.eye(4) + jacobian.T @ jacobian
    with pytest.raises(ValueError):
        np.linalg.solve(gram, jacobian)  # (eps I_n + J^T J)^-1 J: 4 x 4 against 3 x 4
    np.testing.assert_allclose(
        np.linalg.solve(gram, jacobian.T),
        jacobian.T @ np.linalg.inv(0.1 * np.eye(3) + jacobian @ jacobian.T),
        atol=1e-13,
    )


def test_checks_fail_on_a_wrong_prediction_or_a_wrong_dls(arrays):
    """The invariants can fail: a flipped overshoot prediction and a coherence gap above
    its bound are caught, and so is a damped_least_squares gap alone."""
    experiment = HBVite()
    wrong = dict(arrays)
    wrong["discrete_predicted"] = ~arrays["discrete_predicted"]
    wrong["coherence_gap"] = 2 * arrays["coherence_bound"]
    failed = {c.name for c in experiment.checks(wrong) if not c.passed}
    assert {
        "discrete overshoot iff the derived condition fails",
        "coherence gives the DLS inverse (eq. 14 -> eq. 29)",
    } <= failed
    wrong_dls = dict(arrays, dls_gap=2 * arrays["coherence_bound"])
    failed = {
        c.name for c in experiment.checks(wrong_dls) if c.kind == "invariant" and not c.passed
    }
    assert failed == {"coherence gives the DLS inverse (eq. 14 -> eq. 29)"}
