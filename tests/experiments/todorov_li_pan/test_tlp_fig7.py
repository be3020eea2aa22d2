"""Todorov-Li-Pan section 5.3 (experiment tlp-fig7): the checks and figure of a quick run,
L° recomputed by SciPy's DARE and python-control's dlqr on the controllable subsystem in
error coordinates (the optimal steady state from its KKT system), K from the closed-form
weighted pseudo-inverse."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

import control
import reachkit.experiments.todorov_li_pan.tlp_fig7  # noqa: F401  (registers tlp-fig7)
from reachkit.experiments.todorov_li_pan.tlp_fig7 import (
    CONTROL_COST,
    CONVERGENCE,
    ROUND_OFF,
    linearization,
)
from reachkit.plants.models import TELESCOPIC_TRACKING_ERROR as TRACKING_ERROR
from reachkit.plants.models import telescopic_arm

ID = "tlp-fig7"
CHECK_NAMES = {
    "every result finite",
    "every trajectory finite",
    "Riccati converged (relative gain change, horizon N vs N/2)",
    "readings converged (largest relative gain change)",
    "closed-loop spectral radius on the controllable modes",
    "low-level constraint H B~ K = 1",
    "no offset of the implicit low level",
    "L° leaves co-contraction alone (relative gain along (1, 1, -1))",
    "L° essentially rank one: sigma2 / sigma1",
    "L°'s third singular value: sigma3 / sigma1",
    "cos(H, H°)",
    "cos(K, K°)",
    "optimal: elbow / hand noise-induced variance",
    "hierarchical: elbow / hand noise-induced variance",
}
EPS = np.finfo(float).eps
#: Entrywise error of SciPy's expm (scaling and squaring, backward stable) of a block
#: matrix M, relative to |M|: c eps with c = 100.
EXPM_ERROR = 100 * EPS


def scipy_zoh(dt):
    """(A_d, B_d, |M|) by SciPy's expm of [[A, B], [0, 0]] dt (independent of the
    library's phi_1)."""
    plant = telescopic_arm()
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    M = np.zeros((12, 12))
    M[:9, :9], M[:9, 9:] = A * dt, B * dt
    E = expm(M)
    return E[:9, :9], E[:9, 9:], np.linalg.norm(M, 2) + 1.0


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert [p.name for p in outcome.figures] == ["fig7.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_optimal_gain_by_the_dare_on_the_controllable_subsystem(arrays):
    """x = [x_c (q, qd, a); w (1, p*)]: w is constant and uncontrollable. The average-cost
    optimum drives x_c to the least-cost steady state (x_c*, u*) = (X w, U w) (KKT of
    min x'Qx + u'Ru s.t. x_c = A_cc x_c + A_cw w + B_c u), about which the cross terms
    telescope, so u = u* - L_c (x_c - x_c*) with L_c the DARE gain of (A_cc, B_c, Q_cc,
    R): L° = [-L_c, U + L_c X]. Tolerance: the experiment's convergence criterion and
    round-off (ROUND_OFF eps cond of the KKT and DARE solves), relative to |L°|."""
    dt = float(arrays["dt"])
    Ad, Bd, _ = scipy_zoh(dt)
    c, w = slice(0, 7), slice(7, 9)
    Acc, Acw, Bc = Ad[c, c], Ad[c, w], Bd[c]
    Q = np.outer(TRACKING_ERROR, TRACKING_ERROR)
    R = CONTROL_COST * np.eye(3)
    P = solve_discrete_are(Acc, Bc, Q[c, c], R)
    Lc = np.linalg.solve(R + Bc.T @ P @ Bc, Bc.T @ P @ Acc)
    Lc_control, _, _ = control.dlqr(Acc, Bc, Q[c, c], R)
    kkt = np.block(
        [
            [Q[c, c], np.zeros((7, 3)), (Acc - np.eye(7)).T],
            [np.zeros((3, 7)), R, Bc.T],
            [Acc - np.eye(7), Bc, np.zeros((7, 7))],
        ]
    )
    rhs = np.concatenate([-Q[c, w], np.zeros((3, 2)), -Acw])
    steady = np.linalg.solve(kkt, rhs)
    X, U = steady[:7], steady[7:10]
    expected = np.concatenate([-Lc, U + Lc @ X], axis=1)
    L0 = arrays["optimal/gain"]
    scale = np.linalg.norm(L0)
    cond = max(np.linalg.cond(kkt), float(arrays["optimal/cond"]))
    tolerance = (CONVERGENCE + ROUND_OFF * EPS * cond) * scale
    assert np.abs(Lc_control - Lc).max() <= tolerance
    assert np.abs(L0 - expected).max() <= tolerance
    # The steady state for p* at the passive equilibrium's hand (0.4 m, w = (1, 0.4)) is
    # that equilibrium with u* = 0: no cost at all.
    np.testing.assert_allclose(U @ [1.0, 0.4], 0.0, atol=tolerance)


def test_low_level_gain_is_the_weighted_pseudo_inverse(arrays):
    """K = R^-1 X' / (X R^-1 X') with X = H B~ = H B_d / dt (eq. 27 with the prediction
    step dt is the zero-order hold's input matrix over dt); X from SciPy's expm. X is
    small against the exponentials' entries (H B = H A B = 0), so the bound is the
    expm's entrywise error |M| EXPM_ERROR relative to |X|, doubled for K."""
    dt = float(arrays["dt"])
    _, Bd, norm = scipy_zoh(dt)
    X = TRACKING_ERROR @ Bd / dt
    Rinv = np.eye(3) / CONTROL_COST
    expected = Rinv @ X / (X @ Rinv @ X)
    relative = norm * EXPM_ERROR / (dt * np.linalg.norm(X))
    np.testing.assert_allclose(
        arrays["hierarchical/constraint_row"], X, atol=relative * np.abs(X).max()
    )
    K = arrays["hierarchical/K"]
    assert np.abs(K - expected).max() <= 2 * relative * np.linalg.norm(expected) + ROUND_OFF * EPS
    # r = K'RK and L = K g H as stored.
    r = float(arrays["hierarchical/r"])
    assert r == pytest.approx(CONTROL_COST * K @ K, rel=ROUND_OFF * EPS)
    g = float(arrays["hierarchical/g"])
    np.testing.assert_allclose(
        arrays["hierarchical/gain"], g * np.outer(K, TRACKING_ERROR), rtol=ROUND_OFF * EPS
    )


def test_the_two_laws_have_the_seeds_structure(arrays):
    """L° is rank two exactly (co-contraction unused), the hierarchical law rank one; both
    sample trajectories start at the passive equilibrium, hand on target."""
    s = np.linalg.svd(arrays["optimal/gain"], compute_uv=False)
    assert s[2] <= ROUND_OFF * EPS * float(arrays["optimal/cond"]) * s[0]
    s_h = np.linalg.svd(arrays["hierarchical/gain"], compute_uv=False)
    assert s_h[1] <= ROUND_OFF * EPS * s_h[0]
    for name in ("optimal", "hierarchical"):
        start = arrays[f"{name}/sample"][:, 0]
        np.testing.assert_allclose(start, np.tile([0.2, 0.2, 0.4], (len(start), 1)), atol=1e-15)


def test_helpers_validate_their_inputs():
    plant = telescopic_arm()
    with pytest.raises(ValueError, match="control step dt must be a positive"):
        linearization(plant, 0.0)
