"""Hersch-Billard Fig. 16 (experiment hb-fig16): a force pulse on the cascaded arm.

Fast: the experiment's tracker gains' closed form and the RK4 amplification of the frozen PD loop
against NumPy. Slow (the quick run compiles a 1 kHz rollout of the whole cascade,
about 25 s unloaded): the invariants, and that the checks fail without the push."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import reachkit.experiments.hersch_billard.hb_fig16  # noqa: F401  (registers hb-fig16)
from reachkit.control.baselines.pd import inertia_scaled_gains
from reachkit.experiments.hersch_billard.hb_fig16 import HBFig16, rk4_amplification

ID = "hb-fig16"
CHECK_NAMES = {
    "finite states",
    "RK4 amplification of the PD loop",
    "deviation caused by the force [mm]",
    "perturbed multi-referential endpoint error [mm]",
    "the arm smoothly adapts and reaches",
}


@pytest.fixture(scope="module")
def setup():
    experiment = HBFig16()
    arm = experiment.arm()
    theta0 = np.deg2rad(np.asarray(experiment.theta0))
    kp, kd = inertia_scaled_gains(arm, theta0, experiment.omega, experiment.zeta)
    return experiment, arm, theta0, np.asarray(kp), np.asarray(kd)


def test_gains_give_each_decoupled_joint_the_chosen_frequency_and_damping(setup):
    experiment, arm, theta0, kp, kd = setup
    inertia = np.diag(np.asarray(arm.mass_matrix(theta0)))
    omega, zeta = np.sqrt(kp / inertia), kd / (2 * np.sqrt(kp * inertia))
    np.testing.assert_allclose(omega, experiment.omega, rtol=1e-12)
    np.testing.assert_allclose(zeta, experiment.zeta, rtol=1e-12)


def test_rk4_amplification_matches_numpy_and_detects_a_too_long_step(setup):
    """|R(lambda dt)| from NumPy's eigenvalues of [[0, I], [-M^-1 Kp, -M^-1 Kd]]; RK4's
    stability interval on the negative real axis ends near -2.785, so a step of 3 / |lambda|max
    amplifies the stiffest (real, critically damped) mode."""
    experiment, arm, theta0, kp, kd = setup
    M = np.asarray(arm.mass_matrix(theta0))
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-np.linalg.solve(M, np.diag(kp)),
                  -np.linalg.solve(M, np.diag(kd))]])  # fmt: skip
    eigenvalues = np.linalg.eigvals(A)

    def amplification(dt):
        z = eigenvalues * dt
        return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24).max()

    dt = experiment.dt
    compiled = jax.jit(rk4_amplification)  # one compile for both steps
    assert float(compiled(arm, theta0, kp, kd, dt)) == pytest.approx(amplification(dt), rel=1e-10)
    assert amplification(dt) < 1
    long_step = 3.0 / np.abs(eigenvalues).max()
    assert float(compiled(arm, theta0, kp, kd, long_step)) > 1


@pytest.mark.slow
def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert [p.name for p in outcome.figures] == ["fig16.png"]


@pytest.mark.slow
def test_checks_fail_without_the_push(arrays):
    """With the pushed run replaced by the nominal one (no force), the deviation
    invariant fails: the force is what the check sees."""
    unpushed = dict(arrays)
    for key in ("states", "hand", "finite", "endpoint_error", "time_to_reach", "rk4"):
        unpushed[f"multiref/perturbed/{key}"] = arrays[f"multiref/nominal/{key}"]
    unpushed["multiref/deviation"] = np.zeros_like(arrays["multiref/deviation"])
    checks = {c.name: c for c in HBFig16().checks(unpushed)}
    assert not checks["deviation caused by the force [mm]"].passed
    assert checks["perturbed multi-referential endpoint error [mm]"].passed


@pytest.mark.slow
def test_push_deflects_the_hand_only_after_it_starts(arrays):
    """Before the pulse the pushed and nominal rollouts are identical (same compiled
    rollout, a zero force adds exactly nothing); after it they differ."""
    k = round(float(arrays["start"]) / float(arrays["dt"]))
    deviation = arrays["multiref/deviation"]
    assert np.all(deviation[: k + 1] == 0.0)
    assert deviation[k + 2 :].max() > 5e-3
