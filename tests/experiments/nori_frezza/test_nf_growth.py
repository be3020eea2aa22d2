"""nf-growth (Nori-Frezza 5.3, Prop. 7, Note 8): invariants pass, and the arrays obey
the scaling of a geometrically similar arm."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.nori_frezza.nf_growth  # noqa: F401  (registers nf-growth)
from reachkit.experiments.nori_frezza import nf_growth
from reachkit.experiments.nori_frezza.nf_growth import NFGrowth, growth_path

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "nf-growth"
CHECK_NAMES = {
    "combinators mu sum to one",
    "mu reproduces each member's dynamics",
    "eq. (32) = each arm's own primitives [rad]",
    "one joint trajectory for every member [rad]",
    "adapted members reach [rad]",
    "finite states",
    "same trajectories, only mu recomputed",
    "recomputing mu is needed",
    "number of primitives",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    kinds = {r["name"]: r["kind"] for r in records}
    assert kinds["same trajectories, only mu recomputed"] == "seed"
    assert kinds["one joint trajectory for every member [rad]"] == "invariant"
    assert [p.name for p in outcome.figures] == ["growth.png"]


def test_an_isometrically_grown_arm_needs_torques_scaled_by_the_cube(arrays):
    # The path starts and ends with all four scales equal (0.6 and 1.2): M and C scale
    # with mass x length^2 = s^3, so along the same trajectory the torques scale by
    # (0.6 / 1.2)^3 exactly, whatever the combinators mu of the two arms are.
    members = arrays["members"]
    first, last = 0, len(growth_path(3, 0.6, 1.2)) - 1
    assert np.all(members[first] == 0.6) and np.all(members[last] == 1.2)
    np.testing.assert_allclose(
        arrays["adapted/states"][first], arrays["adapted/states"][last], atol=1e-12
    )
    np.testing.assert_allclose(
        arrays["adapted/controls"][first],
        0.125 * arrays["adapted/controls"][last],
        rtol=1e-9,
        atol=1e-12,
    )


def test_the_reference_combinators_drive_small_arms_off_the_trajectory(arrays):
    deviation = np.abs(arrays["unadapted/states"] - arrays["adapted/states"]).max(axis=(1, 2, 3))
    ones = np.all(arrays["members"] == 1.0, axis=1)
    assert np.all(deviation[~ones] > 0.01)


def test_a_full_run_is_resumable_and_equals_the_in_memory_run(
    arrays, full_run_resumes, monkeypatch
):
    # The quick run's members (3 path stages, the first 2 random members) as a full run,
    # one member per chunk: chunked on disk, it must equal the quick run in memory.
    monkeypatch.setattr(nf_growth, "MEMBER_CHUNK", 1)
    full_run_resumes(NFGrowth(stages=3, full_random_members=2), arrays, n_chunks=5)
