"""Hersch-Billard Table 1 / Fig. 14 (experiment hb-table1): joint-limit avoidance by
eq. (28); the stored paths recomputed with an independent NumPy forward kinematics in
Table 1's convention, and variants that must fail the invariants."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.hersch_billard.hb_table1  # noqa: F401  (registers hb-table1)
from reachkit.experiments import ExperimentConfig
from reachkit.experiments.hersch_billard.hb_table1 import HBTable1

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "hb-table1"
JOINTS = ("SFE", "SAA", "SHR", "EB")
INVARIANTS = {
    "without avoidance: joint stops act",
    "without avoidance: closest approach = limit [deg]",
    "with avoidance: joint stops never act",
    "with avoidance: every joint strictly inside [deg]",
    "target reached in both [m]",
    "theta_T found on the manifold",
    "finite states",
}
SEEDS = {f"{j} closest approach {m} avoidance [deg]" for j in JOINTS for m in ("with", "without")}


def hand_numpy(theta_table1_deg: np.ndarray) -> np.ndarray:
    """The hand (..., 3) [m] of hoap2_arm written out: q_SAA = -180 deg - theta_SAA,
    p = R_y(q1) R_z(q2) R_x(q3) (l1 e_x + R_y(q4) l2 e_x), l1 = 0.101, l2 = 0.100 m."""
    t = np.deg2rad(theta_table1_deg)
    q1, q2, q3, q4 = t[..., 0], -np.pi - t[..., 1], t[..., 2], t[..., 3]
    forearm = np.stack([np.cos(q4), 0 * q4, -np.sin(q4)], -1) * 0.100
    p = forearm + np.array([0.101, 0.0, 0.0])
    p = np.stack([p[..., 0], np.cos(q3) * p[..., 1] - np.sin(q3) * p[..., 2],
                  np.sin(q3) * p[..., 1] + np.cos(q3) * p[..., 2]], -1)  # fmt: skip
    p = np.stack([np.cos(q2) * p[..., 0] - np.sin(q2) * p[..., 1],
                  np.sin(q2) * p[..., 0] + np.cos(q2) * p[..., 1], p[..., 2]], -1)  # fmt: skip
    return np.stack([np.cos(q1) * p[..., 0] + np.sin(q1) * p[..., 2], p[..., 1],
                     -np.sin(q1) * p[..., 0] + np.cos(q1) * p[..., 2]], -1)  # fmt: skip


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    kinds = {r["name"]: r["kind"] for r in records}
    assert {n for n, k in kinds.items() if k == "invariant"} == INVARIANTS
    assert {n for n, k in kinds.items() if k == "seed"} == SEEDS
    assert [p.name for p in outcome.figures] == ["table1_fig14.png"]


def test_paths_are_the_table1_convention_of_hoap2_arm(arrays):
    """The stored hand paths are K(theta) of the stored Table 1 angles, by a forward
    kinematics written here (round-off ~1e-16 m); the start is behind the head (not in
    front, above the shoulder, on the midline side) and the target in front."""
    for key in ("cm/with", "cm/without", "m/with", "m/without"):
        np.testing.assert_allclose(
            hand_numpy(arrays[f"{key}/theta_deg"]), arrays[f"{key}/hand"], atol=1e-13
        )
    start = hand_numpy(arrays["start_deg"])
    assert start[0] <= 0.01 and start[1] > 0.05 and start[2] > 0.05
    assert arrays["target"][0] > 0.1
    np.testing.assert_allclose(arrays["lower_deg"], [-90, -180, -90, -115], atol=1e-12)


def test_closest_approaches_and_joint_stops_agree(arrays):
    """The closest approach is the minimum over the stored path; without avoidance a
    joint sits exactly on its limit only in steps after the stop clipped it; with it
    the stops never act and every joint is inside."""
    lower = arrays["lower_deg"]
    for mode in ("with", "without"):
        theta = arrays[f"cm/{mode}/theta_deg"]
        np.testing.assert_array_equal(arrays[f"cm/{mode}/closest_deg"], theta.min(axis=0))
        at_limit = np.isclose(theta[1:], lower, rtol=0, atol=1e-9).any(axis=1)
        assert not (at_limit & ~np.maximum.accumulate(arrays[f"cm/{mode}/clipped"])).any()
    assert arrays["cm/without/clipped"].any() and not arrays["cm/with/clipped"].any()
    assert (arrays["cm/with/theta_deg"] > lower).all()


def test_in_metres_the_modulation_barely_matters(arrays):
    """In metres gamma = 0.05 is nearly pure joint control: the Cartesian share of eq.
    (14), J W_theta^-1 J^T against W_x^-1 = I, is at most gamma sum(l_i^2) = 0.005 (eq.
    32's global bound minus 1), so the two reaches differ by at most that fraction of
    the largest joint displacement, and no stop acts in either."""
    with_, without = arrays["m/with/theta_deg"], arrays["m/without/theta_deg"]
    displacement = np.abs(with_ - with_[0]).max()
    share = 0.05 * (2 * 0.201**2 + 2 * 0.100**2)
    assert np.abs(with_ - without).max() <= share * displacement
    assert not arrays["m/with/clipped"].any() and not arrays["m/without/clipped"].any()


@pytest.mark.slow
def test_invariants_fail_where_they_must(tmp_path):
    """gamma = 0 (pure joint control) never hits a stop, so 'joint stops act' fails; a
    target whose closest theta_T lies on the SHR limit drives SHR onto it even with
    eq. (28) when theta_T may sit on the limit (target_margin = 0), so 'strictly inside'
    fails there, and holds with the controller's margin. The runs reuse the fixture's
    compilation."""
    config = ExperimentConfig(size="quick", out=tmp_path)
    joint = HBTable1(gamma=0.0, units=(0.01,))
    checks = {c.name: c for c in joint.checks(joint.run(config))}
    assert not checks["without avoidance: joint stops act"].passed
    assert checks["target reached in both [m]"].passed
    inside = "with avoidance: every joint strictly inside [deg]"
    edge = HBTable1(target=(0.15, 0.0, 0.0), units=(0.01,), target_margin=0.0)
    assert not {c.name: c for c in edge.checks(edge.run(config))}[inside].passed
    edge = HBTable1(target=(0.15, 0.0, 0.0), units=(0.01,))
    assert {c.name: c for c in edge.checks(edge.run(config))}[inside].passed


def test_tables_print_table1_beside_ours(outcome, arrays):
    tables = HBTable1().tables(arrays)
    table = tables["Table 1, lengths in cm"]
    assert list(table["row"])[0] == "lower boundary"
    np.testing.assert_array_equal(table["SHR [deg]"][[0, 2, 4]], [-90.0, -90.0, -89.9])
