"""Smoke tests of the primitives benchmark (reachkit.benchmarks.primitives) at tiny sizes.

No timing is asserted (the machines are noisy): the rows must be finite and
positive, and the reaches they time must be correct ones: they end within 1 mm of
their targets, and the plain NumPy + Pinocchio loop (the closed-form law
v = a_d + G (z - z_d) on the Flash-Hogan quintic) lands where the library's
batch of Table 4 primitives lands. The whole `measure` at tiny sizes compiles
about twenty rollouts (minutes on a shared machine): it is marked slow; the reach
row, the real check, runs by default.
"""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest

from reachkit import plants
from reachkit.benchmarks import composition, primitives

ENDPOINT_TOLERANCE = 1e-3  # m, the reaching experiments' invariant


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


@pytest.fixture(scope="module")
def rows():
    return primitives.measure(batches=(1, 3), steps=2, reaches=6, chunk=3, reference_reaches=2)


def _timings(row) -> dict[str, float]:
    return {
        f.name: getattr(row, f.name)
        for f in dataclasses.fields(row)
        if isinstance(getattr(row, f.name), float)
    }


@pytest.mark.slow
def test_synthesis_rows_cover_the_four_problems(rows):
    assert [r.problem for r in rows.synthesis] == list(
        primitives.primitive_builders(plants.get("nori_frezza_arm"))
    )
    # Table 4's three points for the task sets, the 2 m + 1 = 5 basis points of (29).
    assert [(r.K, r.n) for r in rows.synthesis] == [(3, 4), (3, 4), (3, 4), (5, 4)]
    for r in rows.synthesis:
        for name, value in _timings(r).items():
            assert math.isfinite(value) and value > 0, (r.problem, name, value)


@pytest.mark.slow
def test_step_rows_cover_controllers_integrators_and_batches(rows):
    combos = {(r.controller, r.integrator, r.batch) for r in rows.steps}
    assert len(combos) == len(rows.steps) == 2 * 2 * 2
    assert {r.integrator for r in rows.steps} == {"rk4", "semi_implicit"}
    assert {r.batch for r in rows.steps} == {1, 3}
    for r in rows.steps:
        for name, value in _timings(r).items():
            assert math.isfinite(value) and value > 0, (r, name)


def _check_reach_row(r, reaches: int, chunks: int, reference_reaches: int) -> None:
    assert (r.reaches, r.chunks, r.finite, r.reference_reaches) == (
        reaches,
        chunks,
        reaches,
        reference_reaches,
    )
    for name in ("wall", "steady_rate", "reference_per_reach"):
        value = getattr(r, name)
        assert math.isfinite(value) and value > 0, (name, value)
    # Targets lie 5-15 cm from the start: within 1 mm means the reach happened.
    assert 0 < r.median_error <= r.max_error < ENDPOINT_TOLERANCE
    # The closed-form NumPy + Pinocchio loop and the library's primitives agree.
    assert r.reference_gap < 1e-9


@pytest.mark.slow
def test_reaches_end_on_target_and_match_the_reference_loop(arm):
    row = primitives.reach_row(arm, reaches=4, chunk=2, reference_reaches=2)
    _check_reach_row(row, 4, 2, 2)


@pytest.mark.slow
def test_measure_reach_row(rows):
    _check_reach_row(rows.reaches, 6, 2, 2)


def test_random_targets_lie_on_the_stated_radii(arm):
    reaches = primitives.centre_out(arm, 1000, seed=3)
    radius = np.linalg.norm(reaches.targets - reaches.start, axis=-1)
    assert radius.min() >= primitives.RADII[0] and radius.max() <= primitives.RADII[1]
    assert np.all(np.linalg.norm(reaches.targets, axis=-1) < arm.output_reach())
    again = primitives.centre_out(arm, 1000, seed=3).targets
    np.testing.assert_array_equal(reaches.targets, again)


def test_sizes_are_validated(arm):
    with pytest.raises(ValueError, match="count"):
        primitives.centre_out(arm, 0)
    with pytest.raises(ValueError, match="multiple of chunk"):
        primitives.reach_row(arm, reaches=10, chunk=3, reference_reaches=1)
    with pytest.raises(ValueError, match="reference_reaches"):
        primitives.reach_row(arm, reaches=4, chunk=2, reference_reaches=3)
    with pytest.raises(ValueError, match="batches"):
        primitives.step_rows(arm, (0,))


@pytest.mark.slow
def test_report_prints_the_three_tables(rows):
    from rich.console import Console

    from reachkit.benchmarks.runner import report_primitives

    console = Console(file=io.StringIO(), width=200)
    report_primitives(rows, console)
    text = console.file.getvalue()
    for title in ("synthesis and evaluation", "Primitive control step", "6 reaches"):
        assert title in text
    assert "nan" not in text.lower()


# ---------------------------------------------------------------- composition benchmark


@pytest.fixture(scope="module")
def composition_rows():
    return composition.measure(batches=(2,), steps=3, rounds=1)


@pytest.mark.slow
def test_composition_rows_time_the_same_trajectories(composition_rows):
    rows = composition_rows
    assert [(r.space, r.batch, r.steps) for r in rows] == [("joint", 2, 3), ("output", 2, 3)]
    for r in rows:
        for name, value in _timings(r).items():
            if name != "gap":
                assert math.isfinite(value) and value > 0, (r, name)
        # The cascade and ComputedTorque compute the same operations: round-off at most.
        assert r.gap <= 1e-14, r


@pytest.mark.slow
def test_composition_report_prints_the_ratios(composition_rows):
    from rich.console import Console

    from reachkit.benchmarks.runner import report_composition

    console = Console(file=io.StringIO(), width=200)
    report_composition(composition_rows, console)
    text = console.file.getvalue()
    assert "Composition: Cascade(MinimumJerkReference, ComputedTorqueTracker)" in text
    assert "nan" not in text.lower()


def test_composition_sizes_are_validated(arm):
    with pytest.raises(ValueError, match="space must be one of"):
        composition.reaches(arm, "cartesian", 2)
    with pytest.raises(ValueError, match="batch must be a positive integer"):
        composition.reaches(arm, "joint", 0)
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        composition.row(arm, "joint", 2, steps=0)


# ---------------------------------------------------------------- hierarchical benchmark


@pytest.mark.slow
def test_hierarchical_rows_and_report():
    """The quick rows are positive and the report prints both tables."""
    from rich.console import Console

    from reachkit.benchmarks import hierarchical

    rows = hierarchical.measure(quick=True)
    assert [r.dof for r in rows.fig4] == [2, 3] and all(r.seconds > 0 for r in rows.fig4)
    assert [r.batch for r in rows.steps] == [1, 64]
    assert all(min(r.constrained, r.qp, r.operational_space) > 0 for r in rows.steps)
    assert [(r.k, r.solver) for r in rows.solves] == [
        (k, name) for k in (2, 7) for name in ("spd_solve", "lu_solve")
    ]
    assert all(min(r.ours, r.lapack) > 0 for r in rows.solves)
    console = Console(file=io.StringIO(), width=200)
    hierarchical.report(rows, console)
    text = console.file.getvalue()
    assert "tlp-fig4 evaluation" in text and "Panda" in text and "nan" not in text.lower()
    assert "Small solves" in text


@pytest.mark.slow
def test_muscle_rows_and_report():
    """The quick rows (2 reaches, 50 low-level steps) are positive, the reaches
    converge, and the report prints both tables with the goal's verdict."""
    from rich.console import Console

    from reachkit.benchmarks import muscle

    rows = muscle.measure(quick=True)
    assert rows.reach.targets == 2 and rows.reach.converged == 2
    assert min(rows.reach.seconds, rows.reach.per_iteration, rows.reach.iterations) > 0
    assert [s.controller for s in rows.steps] == list(muscle.HIERARCHIES)
    assert all(min(s.low_level, s.qp, s.proxsuite) > 0 for s in rows.steps)
    console = Console(file=io.StringIO(), width=200)
    muscle.report(rows, console)
    text = console.file.getvalue()
    assert "six-muscle arm" in text and "Goal: under 2 s per target" in text
    assert "nan" not in text.lower()
