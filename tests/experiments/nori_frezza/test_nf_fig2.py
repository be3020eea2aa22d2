"""Nori-Frezza Fig. 2: invariants pass with the exact model and can fail without it."""

from __future__ import annotations

import json

import equinox as eqx
import numpy as np
import pytest

from reachkit import plants
from reachkit.experiments import ExperimentConfig
from reachkit.experiments.nori_frezza.nf_fig2 import NFFig2

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "nf-fig2"
CHECK_NAMES = {
    "minimum energy: endpoint error [mm]",
    "minimum jerk: endpoint error [mm]",
    "minimum jerk: straightness [%]",
    "minimum jerk: single-peaked speed",
    "minimum jerk: speed symmetry",
    "finite states",
    "minimum energy: straight paths (a)",
    "minimum energy: single-peaked symmetric speed (b)",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    kinds = {r["name"]: r["kind"] for r in records}
    assert kinds["minimum energy: straight paths (a)"] == "seed"
    assert kinds["minimum jerk: straightness [%]"] == "invariant"
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["fig2.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_the_two_families_have_their_speed_shapes(arrays):
    # Rest to rest on y'' = v: minimum energy is a cubic (parabolic speed, peak / mean
    # 1.5), minimum jerk a quintic (bell, peak / mean 1.875); both end on target.
    np.testing.assert_allclose(arrays["minimum_energy/peak_to_mean"], 1.5, atol=0.01)
    np.testing.assert_allclose(arrays["minimum_jerk/peak_to_mean"], 1.875, atol=0.01)
    for family in ("minimum_energy", "minimum_jerk"):
        final = arrays[f"{family}/outputs"][:, -1]
        np.testing.assert_allclose(
            arrays[f"{family}/endpoint_error"],
            np.linalg.norm(final - arrays["targets"][:, -1], axis=-1),
        )
        np.testing.assert_allclose(
            arrays[f"{family}/path_length"], 0.12, rtol=5e-3
        )  # overshoot < 1 mm
        assert arrays[f"{family}/joint_accelerations"].shape == (8, 501, 2)


def test_endpoint_check_fails_when_the_controller_model_is_wrong(tmp_path):
    arm = plants.get("nori_frezza_arm")
    # The controller underestimates every mass and inertia by 20%.
    scaled = (0.8 * arm.masses, 0.8 * arm.inertias)
    wrong = eqx.tree_at(lambda c: (c.masses, c.inertias), arm, scaled)
    experiment = NFFig2(controller_model=wrong)
    result = experiment.run(ExperimentConfig(size="quick", out=tmp_path))
    checks = {c.name: c for c in experiment.checks(result)}
    for family in ("minimum energy", "minimum jerk"):
        endpoint = checks[f"{family}: endpoint error [mm]"]
        assert not endpoint.passed and endpoint.measured > 1.0
    assert checks["finite states"].passed
