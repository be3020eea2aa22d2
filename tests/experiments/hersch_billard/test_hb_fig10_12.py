"""Hersch-Billard Figs. 10-12 (experiment hb-fig10-12): the stored reaches recomputed
(forward kinematics, NumPy straightness), target-manifold invariants, the length unit."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit.experiments.hersch_billard.hb_fig10_12  # noqa: F401  (registers hb-fig10-12)
from reachkit import plants
from reachkit.experiments.hersch_billard.hb_fig10_12 import HBFig10to12, multiref_reach

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "hb-fig10-12"
CHECK_NAMES = {
    "start and target reachable",
    "target reached (Figs. 10, 12)",
    "theta_T on the target manifold at every step (eq. 16) [m]",
    "theta_T on the target manifold at the end, to round-off [m]",
    "theta_T ends at the manifold point closest to the final theta [rad]",
    "bell-shaped hand speed (Figs. 11, 12)",
    "smooth hand speed (Figs. 11, 12)",
    "straighter toward the Cartesian end (Fig. 12)",
    "finite states",
    "quasi-straight paths in the workspace centre (Fig. 12)",
    "theta aims at the closest configuration of Theta_T (Fig. 11)",
}
ARM = plants.get("hoap2_arm")
FK = jax.jit(jax.vmap(ARM.fk))


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["fig10.png", "fig11.png", "fig12.png"]


def test_hand_paths_are_the_forward_kinematics_of_the_joint_paths(arrays):
    for key in ("fig10", "fig12"):
        theta = arrays[f"{key}/theta"].reshape(-1, 4)
        hand = arrays[f"{key}/hand"].reshape(-1, 3)
        np.testing.assert_allclose(np.asarray(FK(theta)), hand, atol=1e-15)


def _lateral_deviation(path: np.ndarray) -> float:
    """max distance to the line through the end points / chord, by NumPy."""
    chord = path[-1] - path[0]
    relative = path - path[0]
    along = relative @ chord / (chord @ chord)
    return np.linalg.norm(relative - along[:, None] * chord, axis=1).max() / np.linalg.norm(chord)


def test_straightness_recomputed_and_decreasing_with_gamma(arrays):
    lines = [_lateral_deviation(path) for path in arrays["fig12/hand"]]
    np.testing.assert_allclose(arrays["fig12/line_straightness"], lines, rtol=1e-10)
    assert np.all(np.diff(lines) < 0)
    assert np.all(np.diff(arrays["gammas"]) > 0) and arrays["gammas"][0] == 0


def test_theta_target_ends_on_the_manifold_and_at_theta(arrays):
    """At the end theta has reached Theta_T, and eq. (27)'s fixed point is theta_T = theta."""
    final = arrays["fig10/theta_target"][-1]
    error = np.linalg.norm(np.asarray(ARM.fk(final)) - arrays["target"])
    assert error <= arrays["round_off"]
    reach_error = arrays["fig10/endpoint_error"]
    assert np.linalg.norm(final - arrays["fig10/theta"][-1]) < 1e-3 and reach_error < 1e-3


def test_checks_fail_on_a_path_that_bends_more_toward_the_cartesian_end(arrays):
    wrong = dict(arrays)
    wrong["fig12/line_straightness"] = arrays["fig12/line_straightness"][::-1]
    checks = {c.name: c for c in HBFig10to12().checks(wrong)}
    assert not checks["straighter toward the Cartesian end (Fig. 12)"].passed


def test_in_metres_gamma_0_05_is_almost_pure_joint_control(arrays):
    """The length unit matters (issue 9): with W_x^-1 = I in metres, J W_theta^-1 J^T ~
    0.05 (0.2 m)^2 << 1 and the path barely differs from gamma = 0's; in centimetres it is
    a compromise. Reuses the experiment's compilation (the unit is an array field)."""
    experiment = HBFig10to12()
    metres = HBFig10to12(length_unit=1.0)
    posture = jnp.deg2rad(jnp.asarray(experiment.posture_deg))
    ends = jnp.asarray(experiment.line_start), jnp.asarray(experiment.line_end)
    in_metres = multiref_reach(metres.controller(ARM, 0.05), posture, *ends, experiment.steps)
    pure_joint, centimetres = arrays["fig12/line_straightness"][[0, 1]]
    assert arrays["gammas"][1] == 0.05
    metres_line = float(in_metres["line_straightness"])
    assert abs(metres_line - pure_joint) < 0.01 * pure_joint
    assert centimetres < 0.7 * pure_joint
