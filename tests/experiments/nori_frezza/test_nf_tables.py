"""Nori-Frezza Tables 2-5 (nf-tables): every invariant passes, the errata carry their
erratum and fail as seed claims, and the measured numbers equal closed forms computed
here from the seed's Table 1 and the double integrator."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reachkit.experiments.nori_frezza.nf_tables import PRINT_HALF_UNIT, TABLE2_M, NFTables

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "nf-tables"
ERRATA = {
    "Table 2: M",
    "Table 2: C",
    "Table 2: C's first row",
    "Table 3: beta",
    "eq. (42): lambda = Lambda^-1 y_f",
    "Appendix D: (62) ends at [q_i; qd_f]",
    "Appendix D: (62) from [q_i; q_i] to [q_f; q_f]",
    "Appendix C: eq. (59)",
}
REPRODUCED = {
    "Table 3: h and J",
    "Table 3: alpha = M J^-1",
    "Table 4: zeta^k",
    "Table 4: z_d^k",
    "eq. (42): Lambda",
    "Table 5: optimal points",
}
INVARIANTS = {
    "Table 1 dynamics = Pinocchio",
    "2 x Table 2 = Table 1's M and C",
    "eq. (35): y'' = v under our alpha, beta",
    "Table 3's beta corrected",
    "eq. (62) from z0 to z_f in T / alpha",
}

# Nori-Frezza Table 1: mass [kg], centre of mass [m], inertia [kg m^2], length [m].
M1, C1, I1, L1 = 1.93, 0.165, 0.0141, 0.33
M2, C2, I2 = 1.52, 0.19, 0.0188


def test_every_invariant_passes_and_the_figure_is_written(outcome):
    assert outcome.error is None and outcome.plot_error is None
    assert outcome.passed, [c.name for c in outcome.failed_invariants]
    assert {c.name for c in outcome.invariants} == INVARIANTS
    assert [p.name for p in outcome.figures] == ["tables.png"]
    assert outcome.figures[0].stat().st_size > 10_000


def test_errata_carry_their_erratum_and_fail_as_seed_claims(outcome):
    seeds = {c.name: c for c in outcome.seed_checks}
    assert set(seeds) == ERRATA | REPRODUCED
    for name in ERRATA:
        assert seeds[name].erratum and not seeds[name].passed, name
    for name in REPRODUCED:
        assert seeds[name].passed and not seeds[name].erratum, name
    assert {c.name for c in outcome.errata} == ERRATA
    assert {c.name for c in outcome.unreproduced} == ERRATA
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"] for r in records if r["erratum"]} == ERRATA


def test_the_derived_coefficients_are_table1s_and_twice_table2s(arrays):
    """Table 2's distinct coefficients from the textbook 2-link M(q) (inertias about the
    centres of mass) with Table 1's values: the chain derives them to round-off, and
    each is twice the printed one within the print precision (5e-5 per printed
    coefficient, doubled)."""
    a = I1 + I2 + M1 * C1**2 + M2 * (L1**2 + C2**2)
    b = M2 * L1 * C2
    d = I2 + M2 * C2**2
    expected = [a, 2 * b, d, b, d, b]  # M11: 1, cos q2; M12: 1, cos q2; M22; C's h
    np.testing.assert_allclose(arrays["table2_coefficients"], expected, rtol=0, atol=1e-14)
    printed = arrays["table2_printed_coefficients"]
    np.testing.assert_allclose(expected, 2 * printed, rtol=0, atol=2 * PRINT_HALF_UNIT)
    np.testing.assert_array_equal(printed[:2], TABLE2_M[0, 0])


@pytest.mark.parametrize("matrix", ["m", "c"])
def test_table2_is_printed_at_half_to_print_precision(arrays, matrix):
    """The derived/printed ratio is 2: the bound the experiment states for ratio 1
    scales with the true ratio, so 2 allows twice it."""
    scale = float(arrays[f"table2_{matrix}_scale"])
    bound = float(arrays[f"table2_{matrix}_scale_bound"])
    assert 0 < bound < 2e-3  # 4 decimals on coefficients of .0368 and more
    assert abs(scale - 2.0) <= 2 * bound
    assert abs(scale - 1.0) > 100 * bound  # far from "as printed"


def test_table3_printed_beta_misses_and_ours_is_exact(arrays):
    """Under u = alpha v + beta, the printed beta leaves |y'' - v| of order 1 m/s^2 at
    every posture (with Table 1's or Table 2's doubled M and C); ours gives y'' = v."""
    for key in ("table3_printed_residual", "table3_table2_residual"):
        assert np.linalg.norm(arrays[key], axis=-1).min() > 0.1, key
    assert np.abs(arrays["table3_ours_residual"]).max() < 1e-10
    # The printed form with J^-1 for J is -beta.
    np.testing.assert_allclose(
        arrays["table3_flipped_beta"], -arrays["derived_beta"], rtol=0, atol=1e-12
    )


def test_appendix_d_typos_miss_by_the_boundary_states(arrays):
    """(62) ends at q_f, so the prose's target q_i misses by |q_f - q_i|, and its
    "[q_f; q_f]" by |qd - q| at the ends, from the experiment's z0 and z_f alone."""
    checks = {c.name: c for c in NFTables().checks(arrays)}
    z0, zf = arrays["timescale_start"], arrays["timescale_goal"]
    target = checks["Appendix D: (62) ends at [q_i; qd_f]"].measured
    assert target == pytest.approx(np.abs(zf[:2] - z0[:2]).max(), abs=1e-12)
    states = checks["Appendix D: (62) from [q_i; q_i] to [q_f; q_f]"].measured
    expected = max(np.abs(z0[2:] - z0[:2]).max(), np.abs(zf[2:] - zf[:2]).max())
    assert states == pytest.approx(expected, abs=1e-12)


def test_eq59_misses_by_the_free_response_difference(arrays):
    """Printed (59) minus the superposition is (e^{AT} - e^{At}) z0: for the double
    integrator [y, y'] it is [(T - t) y0', 0]."""
    experiment = NFTables()
    times = arrays["table4_times"]
    velocity = np.asarray(experiment.eq59_start)[2:]
    expected = np.concatenate(
        [np.outer(experiment.movement_time - times, velocity), np.zeros((len(times), 2))], 1
    )
    difference = arrays["eq59_printed"] - arrays["eq59_superposition"]
    np.testing.assert_allclose(difference, expected, rtol=0, atol=1e-12)


def test_table4_and_table5_are_reproduced(arrays):
    """Table 4's printed profiles end at the convergence points (zeta, velocity zero at
    T) and Table 5's points attain Appendix F's minimum E[lambda^T lambda] =
    sqrt(3)/2 + 1/3 for the unit disk."""
    end = arrays["table4_printed_nominal"][:, -1]  # (starts, K, 4) at t = T
    goals = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(end[..., :2], np.broadcast_to(goals, end[..., :2].shape))
    np.testing.assert_allclose(end[..., 2:], 0.0, atol=1e-12)
    np.testing.assert_allclose(arrays["table5_energy"], np.sqrt(3) / 2 + 1 / 3, rtol=1e-12)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"postures": ((0.1, 0.5),)}, "finite states"),
        ({"postures": ((0.3, np.pi, 1.0, 0.0),)}, r"\|sin q2\| >= 0.1"),
        ({"alpha": 0.0}, "must be > 0"),
        ({"table4_times": 1}, "table4_times >= 2"),
    ],
)
def test_bad_fields_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        NFTables(**fields)
