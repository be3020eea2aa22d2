"""Hersch-Billard Fig. 13 (experiment hb-fig13): no singularity for the multi-referential
law; cond(J_m^#) recomputed from the stored joint paths with NumPy (finite-difference
Jacobian, eq. 28 weights written out), and the resolved-rate failure observed."""

from __future__ import annotations

import json

import numpy as np
from test_hb_table1 import hand_numpy  # the same directory (rootdir-relative import)

import reachkit.experiments.hersch_billard.hb_fig13  # noqa: F401  (registers hb-fig13)
from reachkit.experiments.hersch_billard.hb_fig13 import HBFig13

ID = "hb-fig13"
LOWER = np.deg2rad([-90.0, -180.0, -90.0, -115.0])  # hoap2_arm's box
UPPER = np.deg2rad([150.0, 0.0, 90.0, 0.0])
GAMMA = 0.05


def hand(q: np.ndarray) -> np.ndarray:
    """hoap2_arm's hand at hoap2 angles q (..., 4) [rad] (Table 1's map inverted)."""
    theta = np.rad2deg(q).copy()
    theta[..., 1] = -180.0 - theta[..., 1]
    return hand_numpy(theta)


def jacobian(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences (3, 4) [m/rad]: truncation O(h^2 |K'''|) ~ 1e-13 m/rad,
    round-off ~1e-16 / h ~ 1e-10 m/rad."""
    steps = h * np.eye(4)
    return np.stack([(hand(q + e) - hand(q - e)) / (2 * h) for e in steps], axis=-1)


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    seeds = {r["name"] for r in records if r["kind"] == "seed"}
    assert seeds == {
        "cm: cond(J_m^#) in the first order of magnitude",
        "m: cond(J_m^#) in the first order of magnitude",
        "Moore-Penrose not computable at the stretched arm",
    }
    assert "resolved rate fails on this task" in {r["name"] for r in records}
    assert [p.name for p in outcome.figures] == ["fig13.png"]


def test_condition_number_recomputed_with_numpy(arrays):
    """cond(I + J W_theta^-1 J^T / L^2), W_theta^-1 = gamma (1 - cos 2 pi s) / 2 (eq. 28),
    from the stored paths: equal to the stored cond to the finite-difference error
    (relative 1e-8 allows ~1e-9 relative error in J), and under eq. (32)."""
    for unit, name in ((0.01, "cm"), (1.0, "m")):
        theta = arrays[f"multiref/{name}/theta"][::25]
        for q, stored in zip(theta, arrays[f"multiref/{name}/cond"][::25], strict=True):
            s = (q - LOWER) / (UPPER - LOWER)
            w = GAMMA * (1 - np.cos(2 * np.pi * s)) / 2
            J = jacobian(q) / unit
            cond = np.linalg.cond(np.eye(3) + J @ np.diag(w) @ J.T)
            np.testing.assert_allclose(cond, stored, rtol=1e-8)
            assert cond <= 1 + GAMMA * np.linalg.norm(J, 2) ** 2 + 1e-9


def test_start_is_singular_for_moore_penrose_but_not_for_j_m(arrays):
    """At the stretched arm J has rank 2 (no radial velocity): J J^T is singular, while
    J_m^# = I + J W J^T has every eigenvalue >= 1. The resolved-rate reach from it is
    non-finite after its first step; the multi-referential reach ends on target."""
    q0 = arrays["multiref/cm/theta"][0]
    np.testing.assert_allclose(hand(q0), [0, 0, -0.201], atol=1e-15)
    J = jacobian(q0)
    sigma = np.linalg.svd(J, compute_uv=False)
    assert sigma[-1] < 1e-9 * sigma[0]
    assert not np.isfinite(arrays["resolved_rate/stretched/theta"][1]).all()
    assert arrays["multiref/cm/error"][-1] < 1e-4
    np.testing.assert_allclose(np.linalg.norm(arrays["target"]), 0.201 - 1e-5, rtol=1e-12)


def test_tables_list_every_run(arrays):
    table = HBFig13().tables(arrays)["Fig. 13 reaches"]
    assert len(table["run"]) == 4
    assert np.isnan(table["first non-finite step"][:2]).all()  # the multi-referential runs
    assert table["first non-finite step"][2] == 1.0
