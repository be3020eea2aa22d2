"""Nori-Frezza Fig. 3 (eq. (43)): the clamped limb's force field of a minimum-jerk
primitive, against closed forms derived here independently of the library."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.nori_frezza.nf_fig3  # noqa: F401  (registers nf-fig3)
from reachkit.control.primitives.primitive_set import TABLE4_GAIN
from reachkit.experiments import ExperimentConfig
from reachkit.experiments.nori_frezza.nf_fig3 import NFFig3, intervals

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "nf-fig3"
INVARIANTS = {
    "field vanishes at the convergence point [N]",
    "eq. (43) equals the operational-space force",
    "no force at t = 0 [N]",
    "the gains agree at t = 0 [N]",
    "grid inverse kinematics [m]",
    "grid away from singularities",
    "finite fields",
}
SEED_CHECKS = {
    "single convergence point (a)",
    "orientation almost constant (b)",
    "constant G: magnitude increases monotonically (c)",
    "time-varying G: magnitude peaks then decreases (d)",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    kinds = {r["name"]: r["kind"] for r in records}
    assert set(kinds) == INVARIANTS | SEED_CHECKS
    assert {n for n, k in kinds.items() if k == "invariant"} == INVARIANTS
    assert {n for n, k in kinds.items() if k == "seed"} == SEED_CHECKS
    assert [p.name for p in outcome.figures] == ["fig3.png", "fig3_time.png"]
    assert all(p.stat().st_size > 10_000 for p in outcome.figures)


def _quintic(t, T):
    """Flash-Hogan rest-to-rest profile s(t), s'(t) and s''(t) = a(t) for a unit step."""
    w = t / T
    s = 10 * w**3 - 15 * w**4 + 6 * w**5
    sd = (30 * w**2 - 60 * w**3 + 30 * w**4) / T
    sdd = (60 * w - 180 * w**2 + 120 * w**3) / T**2
    return s, sd, sdd


def _task_inertia(q0s):
    """Lambda(q0) = (J M^-1 J^T)^-1 (P, 2, 2) from Table 1's closed forms (angles from
    the x axis): M11 = I1 + I2 + m1 c1^2 + m2 (l1^2 + c2^2 + 2 l1 c2 cos q2), M12 =
    I2 + m2 (c2^2 + l1 c2 cos q2), M22 = I2 + m2 c2^2."""
    m1, m2, c1, c2, i1, i2, l1, l2 = 1.93, 1.52, 0.165, 0.19, 0.0141, 0.0188, 0.33, 0.34
    q1, q2 = q0s[:, 0], q0s[:, 1]
    m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * np.cos(q2))
    m12 = i2 + m2 * (c2**2 + l1 * c2 * np.cos(q2))
    m22 = np.full_like(q2, i2 + m2 * c2**2)
    M = np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)
    s1, s12, k1, k12 = np.sin(q1), np.sin(q1 + q2), np.cos(q1), np.cos(q1 + q2)
    J = np.stack(
        [
            np.stack([-l1 * s1 - l2 * s12, -l2 * s12], -1),
            np.stack([l1 * k1 + l2 * k12, l2 * k12], -1),
        ],
        -2,
    )
    return np.linalg.inv(J @ np.linalg.solve(M, np.swapaxes(J, -1, -2)))


def test_fields_equal_the_closed_form_of_the_clamped_primitive(arrays):
    # With the limb held at x0, z = z0 = [y0, 0] and z_d^k = [y0 + d s, d s'], d = y_c - y0,
    # so phi^k = s'' d + G (z0 - z_d^k) = [s'' I - G_p s - G_v s'] d (eq. (26), Table 4),
    # with the stiffness -G_p and viscosity -G_v positive definite,
    # and F = Lambda(q0) phi^k (no bias at rest, no gravity). Note 7's G(t) for Q = 0,
    # R = I on y'' = v is -[6 / tau^2 I, 4 / tau I], tau = T - t (held below 0.01 T).
    T, times = float(arrays["movement_time"]), arrays["times"]
    d = arrays["convergence_point"] - arrays["positions"]  # (P, 2)
    s, sd, sdd = (v[:, None, None] for v in _quintic(times, T))
    eye = np.eye(2)
    tau = np.maximum(T - times, 0.01 * T)[:, None, None]
    gains = {
        "constant": (
            np.broadcast_to(-TABLE4_GAIN[:, :2], s.shape[:1] + (2, 2)),
            np.broadcast_to(-TABLE4_GAIN[:, 2:], s.shape[:1] + (2, 2)),
        ),
        "terminal": (6 / tau**2 * eye, 4 / tau * eye),
    }
    lam = _task_inertia(arrays["q0"])
    for gain, (stiffness, viscosity) in gains.items():
        P = sdd * eye + stiffness * s + viscosity * sd  # (N, 2, 2)
        phi = np.einsum("nij,pj->npi", P, d)
        force = np.einsum("pij,npj->npi", lam, phi)
        scale = np.abs(force).max(axis=(1, 2), keepdims=True) + 1e-300
        atol = 1e-9 * np.abs(phi).max()
        np.testing.assert_allclose(arrays[f"{gain}/phi"], phi, atol=atol, rtol=1e-7)
        assert np.all(np.abs(arrays[f"{gain}/field"] - force) <= 1e-8 * scale), gain


def test_terminal_field_keeps_its_direction_and_grows_until_the_hold(arrays):
    # Isotropic G(t): F = c(t) Lambda(q0) d with c > 0, so it always points within
    # 90 deg of Lambda d and its magnitude grows with 1 / (T - t)^2.
    m = arrays["terminal/magnitude"]
    off = np.arange(m.shape[1]) != int(arrays["centre_index"])
    assert np.all(np.diff(m[:, off], axis=0) >= -1e-12 * m.max())
    assert np.all(arrays["terminal/towards_fraction"][1:] == 1.0)
    # The constant gain's field reverses somewhere in the second half (a(t) < 0 there).
    assert arrays["constant/towards_fraction"].min() < 1.0


def test_intervals_lists_the_runs_of_a_mask():
    # The field measures themselves are tested in tests/analysis/test_fields.py.
    assert intervals(np.array([False, True, True, False, True]), np.linspace(0, 1, 5)) == (
        "[0.25, 0.50] and [1.00, 1.00] T"
    )
    assert intervals(np.zeros(3, bool), np.linspace(0, 1, 3)) == "never"


def test_the_grid_size_is_validated():
    # The inverse kinematics and the primitive sets are tested with the library
    # (tests/plants/test_inverse_kinematics.py, tests/control/primitives/).
    with pytest.raises(ValueError, match="n_grid must be odd"):
        NFFig3(n_grid=4).run(ExperimentConfig(size="default"))
