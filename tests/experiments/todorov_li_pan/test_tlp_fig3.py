"""Todorov-Li-Pan section 2.2 (experiment tlp-fig3): the pointer task under iLQG and
under a joint-space tracker; the stored analyses checked against their definitions."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

import reachkit.experiments.todorov_li_pan.tlp_fig3  # noqa: F401  (registers tlp-fig3)
from reachkit.experiments.todorov_li_pan.tlp_fig3 import CONTROLLERS, MIDDLE, _turns

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "tlp-fig3"
INVARIANTS = {
    "iLQG solves converged",
    "the noise term lowers the expected cost under the noise",
    "trials finite",
    "no outlier movements",
    "UCM split defined",
}
SEEDS = {
    "TIP 1 less variable than TIP 2 (optimal, variance ratio)",
    "TIP 1 smaller near the targets than mid-movement (optimal)",
    "TIP 2 smaller near the targets than mid-movement (optimal)",
    "effect stronger for TIP 1 (optimal, TIP 1 ratio / TIP 2 ratio)",
    "joint tracker: more control energy (tracker / optimal)",
    "joint tracker: larger TIP 1 errors (tracker / optimal)",
    "minimal intervention at the target: UCM ratio at the end (optimal / tracker)",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records if r["kind"] == "invariant"} == INVARIANTS
    assert {r["name"] for r in records if r["kind"] == "seed"} == SEEDS
    assert [p.name for p in outcome.figures] == ["fig3.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_variance_is_the_trace_of_the_stored_covariance(arrays):
    """Positional variance (Fig. 3(c)) is the trace of the covariance per sample point."""
    for name in CONTROLLERS:
        for tip in (1, 2):
            covariance = arrays[f"{name}/tip{tip}_covariance"]
            trace = np.trace(covariance, axis1=-2, axis2=-1)
            np.testing.assert_allclose(arrays[f"{name}/tip{tip}_variance"], trace, rtol=1e-12)


def test_movements_are_chained_each_starts_where_the_previous_ended(arrays):
    """The trials run the cycle without reset: the start of movement m is the end of
    movement m - 1, trial by trial, so both tips' mean and covariance at the path's
    first sample equal those at the previous movement's last sample, to round-off."""
    for name in CONTROLLERS:
        for tip in (1, 2):
            mean = arrays[f"{name}/tip{tip}_mean"]
            covariance = arrays[f"{name}/tip{tip}_covariance"]
            np.testing.assert_allclose(mean[1:, 0], mean[:-1, -1], rtol=0, atol=1e-12)
            scale = covariance.max()
            np.testing.assert_allclose(
                covariance[1:, 0], covariance[:-1, -1], rtol=0, atol=1e-12 * scale
            )


def test_seed_ratios_recomputed_from_the_curves(outcome, arrays):
    """The seed checks' ratios follow from the stored curves (Fig. 3(c): the mean of
    the three movements), recomputed here from their definitions."""
    records = {r["name"]: r for r in json.loads((outcome.folder / "checks.json").read_text())}
    first, second = (arrays[f"optimal/tip{t}_variance"].mean(axis=0) for t in (1, 2))
    ends = [0.5 * (c[0] + c[-1]) / c[MIDDLE].mean() for c in (first, second)]
    expected = {
        "TIP 1 less variable than TIP 2 (optimal, variance ratio)": first.mean() / second.mean(),
        "TIP 1 smaller near the targets than mid-movement (optimal)": ends[0],
        "TIP 2 smaller near the targets than mid-movement (optimal)": ends[1],
        "effect stronger for TIP 1 (optimal, TIP 1 ratio / TIP 2 ratio)": ends[0] / ends[1],
        "joint tracker: more control energy (tracker / optimal)": (
            arrays["joint_tracking/energy"].mean() / arrays["optimal/energy"].mean()
        ),
    }
    for name, value in expected.items():
        assert records[name]["measured"] == pytest.approx(value, rel=1e-12), name


def test_turns_are_whole_turns_of_the_joint_angles_only():
    """`_turns` keeps the nearest multiple of 2 pi of each joint angle and no velocity."""
    offset = jnp.array([2 * np.pi + 0.3, -2 * np.pi - 0.2, 0.4, 7.0, -9.0, 0.1])
    np.testing.assert_allclose(
        _turns(offset, 3), [2 * np.pi, -2 * np.pi, 0.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-15
    )
