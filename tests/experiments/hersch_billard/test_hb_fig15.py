"""Hersch-Billard Fig. 15 (experiment hb-fig15): target jumps during a reach. The
jump-induced velocity change is recomputed from the stored arrays with NumPy's
eq. (14), and the counterfactual sequences are checked against the schedule."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.hersch_billard.hb_fig15  # noqa: F401  (registers hb-fig15)
from reachkit import plants
from reachkit.experiments.hersch_billard.hb_fig15 import target_sequences

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "hb-fig15"
CHECK_NAMES = {
    "finite states",
    "no joint stop acts",
    "theta_T re-initialized at each jump",
    "jump-induced velocity change / bound",
    "every target reached [mm]",
    "continuous velocity across the jumps",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert {r["name"] for r in records if r["kind"] == "seed"} == {
        "continuous velocity across the jumps"
    }
    assert [p.name for p in outcome.figures] == ["fig15.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_jump_velocity_change_is_eq14_of_the_target_jumps(arrays):
    """From the same state the two steps differ by eq. (14) applied to
    tau alpha beta (Delta theta_T, Delta x_T), a linear map: recomputed here with NumPy
    (the (m, m) solve of J_m^#) it matches to round-off, and a first-order system's
    jump beta |Delta theta_T| is far larger."""
    gain = float(arrays["tau"] * arrays["alpha"] * arrays["beta"])
    delta = arrays["jump_velocity"] - arrays["no_jump_velocity"]
    target_jump = arrays["theta_target_new"] - arrays["theta_target_old"]
    hand_jump = np.diff(arrays["targets"], axis=0)
    for k in range(len(delta)):
        J = arrays["jacobian"][k]
        w_theta_inv, w_x_inv = 1 / arrays["w_theta"][k], 1 / arrays["w_x"][k]
        theta_d, x_d = gain * target_jump[k], gain * hand_jump[k]
        gram = np.diag(w_x_inv) + (J * w_theta_inv) @ J.T
        expected = theta_d + w_theta_inv * (J.T @ np.linalg.solve(gram, x_d - J @ theta_d))
        np.testing.assert_allclose(delta[k], expected, atol=1e-12 * np.abs(expected).max())
        assert np.linalg.norm(delta[k]) < 0.2 * float(arrays["beta"]) * np.linalg.norm(
            target_jump[k]
        )


def test_new_theta_target_lies_on_the_new_target_manifold(arrays):
    """theta_T re-sampled at each jump reaches its new target: K(theta_T) = x_T (the
    analytic inverse kinematics is exact to round-off), and lies in the joint box."""
    arm = plants.get("hoap2_arm")
    for theta, target in zip(arrays["theta_target_new"], arrays["targets"][1:], strict=True):
        np.testing.assert_allclose(np.asarray(arm.fk(theta)), target, atol=1e-9)
        assert np.all(theta >= np.asarray(arm.lower)) and np.all(theta <= np.asarray(arm.upper))


def test_target_sequences_follow_the_schedule_then_hold():
    targets = np.arange(6.0).reshape(3, 2)
    sequences = target_sequences(targets, np.array([0, 2, 4]), 6)
    np.testing.assert_array_equal(sequences[2, :, 0], [0, 0, 2, 2, 4, 4])
    np.testing.assert_array_equal(sequences[1, :, 0], [0, 0, 2, 2, 2, 2])
    np.testing.assert_array_equal(sequences[0, :, 1], [1] * 6)
