"""Todorov-Li-Pan section 5.1 (experiment tlp-fig4): the five methods' indices, with
the stored torques of the 2-link arm recomputed by eq. (54)'s forms and the stored
energies and noiseless residuals by plain forward dynamics of the chain."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit.experiments.todorov_li_pan.tlp_fig4  # noqa: F401  (registers tlp-fig4)
from reachkit import plants
from reachkit.control.baselines.operational_space import eq54_forms
from reachkit.experiments.todorov_li_pan.tlp_fig4 import METHODS, TLPFig4

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "tlp-fig4"
CHECK_NAMES = {
    "every index finite",
    "noiseless residual away from singular states [m/s^2]",
    "the literal kinematic recipe misses by Jdot qd (in round-off allowances)",
    "all methods identical at 2 DOF (relative torque difference)",
    "energy: hierarchical < operational space < kinematic (means)",
    "error: hierarchical < operational space < kinematic (means)",
    "kinematic and dynamic methods reach p''* without noise [m/s^2]",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records} == CHECK_NAMES
    assert [p.name for p in outcome.figures] == ["fig4.png"]


def test_stored_two_link_torques_match_eq_54(arrays):
    """The database is regenerated from its seed (the experiment's rng per manipulator);
    the stored OS and hierarchical torques equal eq. (54)'s weighted forms, and the
    stored energies are |tau|^2."""
    arm = plants.planar_family(2)
    count = TLPFig4().states("quick")
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, (count, 2))
    qd = rng.uniform(-1, 1, (count, 2))
    pdd = rng.uniform(-10, 10, (count, 2))
    os_form, hier = jax.jit(jax.vmap(lambda *a: eq54_forms(arm, *a)))(
        *map(jnp.asarray, (q, qd, pdd))
    )
    regular = arrays["n2/allowance"] <= 1e-8
    for stored, form in (("operational_space", os_form), ("hierarchical", hier)):
        tau = arrays[f"n2/{stored}/tau"]
        scale = np.abs(tau[regular]).max()
        np.testing.assert_allclose(tau[regular], np.asarray(form)[regular], atol=1e-9 * scale)
        np.testing.assert_allclose(arrays[f"n2/{stored}/energy"], np.sum(tau**2, axis=1))


def test_residuals_by_the_chains_forward_dynamics(arrays):
    """The stored noiseless residual of the hierarchical torque on the 2-link arm, by
    `Chain.forward_dynamics` (the experiment uses J M^-1 (tau - n) + Jdot qd)."""
    arm = plants.planar_family(2)
    count = TLPFig4().states("quick")
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, (count, 2))
    qd = rng.uniform(-1, 1, (count, 2))
    pdd = rng.uniform(-10, 10, (count, 2))
    tau = arrays["n2/hierarchical/tau"]

    def residual(q, qd, pdd, tau):
        qdd = arm.forward_dynamics(q, qd, tau)
        return jnp.linalg.norm(arm.output_jacobian(q) @ qdd + arm.output_jdot_qdot(q, qd) - pdd)

    measured = jax.jit(jax.vmap(residual))(*map(jnp.asarray, (q, qd, pdd, tau)))
    regular = arrays["n2/allowance"] <= 1e-8
    assert np.all(np.asarray(measured)[regular] <= 1e-8)
    assert set(METHODS) <= {k.split("/")[1] for k in arrays if k.startswith("n2/")}
