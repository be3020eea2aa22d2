"""The demonstration experiment: checks pass with the exact model and can fail without it."""

from __future__ import annotations

import json

import equinox as eqx
import numpy as np
import pytest

from reachkit import plants
from reachkit.experiments import DemoReach, ExperimentConfig

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "demo-nf-circle"


def test_demo_invariants_pass(outcome):
    assert outcome.passed, outcome.failed_invariants
    assert {c.kind for c in outcome.checks} == {"invariant"}
    names = {c.name for c in outcome.checks}
    assert {"endpoint error [mm]", "straightness [%]", "single-peaked speed", "finite states"} <= (
        names
    )


def test_demo_writes_its_outputs(outcome):
    folder = outcome.folder
    assert folder.name == ID
    assert [p.name for p in outcome.figures] == ["reaches.png"]
    assert all(p.stat().st_size > 10_000 for p in outcome.figures)
    records = json.loads((folder / "checks.json").read_text())
    assert len(records) == len(outcome.checks) and all(r["passed"] for r in records)


def test_targets_lie_on_the_circle_in_the_workspace(arrays):
    start, targets = arrays["start"], arrays["targets"][:, -1]
    np.testing.assert_allclose(arrays["outputs"][:, 0], np.tile(start, (8, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(targets - start, axis=-1), 0.10, rtol=1e-12)
    offsets = targets - start
    np.testing.assert_allclose(
        np.rad2deg(np.arctan2(offsets[:, 1], offsets[:, 0])) % 360,
        [0, 45, 90, 135, 180, 225, 270, 315],
        atol=1e-9,
    )
    reach = np.linalg.norm(targets, axis=-1)  # the shoulder is at the origin
    assert np.all((reach > 0.3) & (reach < 0.6))  # the arm reaches 0.01 to 0.67 m


def test_metrics_are_computed_from_the_simulation(arrays):
    final = arrays["outputs"][:, -1]
    np.testing.assert_allclose(
        arrays["endpoint_error"], np.linalg.norm(final - arrays["targets"][:, -1], axis=-1)
    )
    np.testing.assert_allclose(arrays["times"][-1], 0.5)
    assert arrays["outputs"].shape == (8, 501, 2) and arrays["controls"].shape == (8, 500, 2)
    assert np.all(arrays["endpoint_error"] < 1e-4)  # exact model: errors are O(dt), ~10 um
    np.testing.assert_allclose(arrays["path_length"], 0.10, rtol=1e-3)
    np.testing.assert_allclose(arrays["peak_time"], 0.25, atol=2e-3)  # minimum jerk: T/2


def test_endpoint_check_fails_when_the_controller_model_is_wrong(tmp_path):
    arm = plants.get("nori_frezza_arm")
    # The controller underestimates every mass and inertia by 20%.
    scaled = (0.8 * arm.masses, 0.8 * arm.inertias)
    wrong = eqx.tree_at(lambda c: (c.masses, c.inertias), arm, scaled)
    experiment = DemoReach(controller_model=wrong)
    result = experiment.run(ExperimentConfig(size="quick", out=tmp_path))
    checks = {c.name: c for c in experiment.checks(result)}
    endpoint = checks["endpoint error [mm]"]
    assert not endpoint.passed and endpoint.measured > 1.0
    assert np.all(result["endpoint_error"] > 1e-3)
    assert checks["finite states"].passed
