"""iLQG against Crocoddyl on the same discrete problem: the reaching task of the
Nori-Frezza arm of `reachkit.benchmarks.ilqg`, unbounded (SolverFDDP) and with active
torque bounds (SolverBoxFDDP, and SolverBoxDDP in the slow run).

Crocoddyl solves it through the benchmark's `JaxActionModel`, whose calc/calcDiff call
reachkit's jitted knot dynamics x_{k+1} = plant_step(arm, x_k, u_k, dt, "rk4") and the
`ReachingCost`, derivatives from JAX: the same problem, only the solvers differ. The
benchmark's native Crocoddyl models (Pinocchio dynamics, RK4) are checked too.
"""

from __future__ import annotations

import crocoddyl
import jax.numpy as jnp
import numpy as np
import pytest
from rich.console import Console

from reachkit.benchmarks import ilqg as bench
from reachkit.control.optimal.ilqg import CONVERGED

KNOTS = 100  # the default run; 500 (the benchmark's size) in the slow run


def crocoddyl_solution(knots: int, bounded: bool, solver_class=None):
    arm, cost, x0, dt = bench.problem(knots, bounded)
    shooting = bench.crocoddyl_problem(arm, cost, x0, dt, knots)
    solver, run = bench.crocoddyl_solver(shooting, bounded)
    if solver_class is not None:
        solver = solver_class(shooting)
        solver.th_stop = 1e-16
        solver.solve([shooting.x0] * (knots + 1), [np.zeros(2)] * knots, 500, False)
    else:
        run()
    return solver


def compare(knots: int, bounded: bool, solver_class=None):
    """Solve with both; assert the same cost, controls and states; return both."""
    arm, cost, x0, dt = bench.problem(knots, bounded)
    ours = bench.solve(arm, cost, x0, jnp.zeros((knots, 2)), dt)
    solver = crocoddyl_solution(knots, bounded, solver_class)
    xs, us, J_croc = np.array(solver.xs), np.array(solver.us), solver.cost
    assert int(ours.status) == CONVERGED
    J = float(ours.cost)
    # Same optimal cost: both stop within ~1e-10 relative of the same optimum.
    assert abs(J - J_croc) <= 1e-6 * abs(J_croc), (J, J_croc)
    # Same controls: near a strict local minimum whose Hessian is >= lambda I,
    # |u - u*|_2^2 <= 2 (J(u) - J*) / lambda. The control cost alone gives
    # lambda = 2 R_WEIGHT; lambda = R_WEIGHT leaves half of it to the (indefinite)
    # curvature of the position term. J* is taken as the lower of the two costs less
    # iLQG's stopping tolerance (1e-10 relative).
    J_star = min(J, J_croc) - 1e-10 * abs(J)
    tol_u = sum(np.sqrt(2 * (value - J_star) / bench.R_WEIGHT) for value in (J, J_croc))
    du = np.asarray(ours.u) - us
    assert np.linalg.norm(du) <= tol_u, (np.linalg.norm(du), tol_u)
    # Same states: to first order dx_k = sum_j Phi(k, j+1) Fu_j du_j, so
    # |dx_k|_inf <= max_j |du_j|_inf sum_j |Phi(k, j+1) Fu_j|_inf (Crocoddyl's Fx, Fu),
    # with a factor 2 for the second-order remainder.
    sensitivity, gain = 0.0, np.zeros((4, 2 * knots))
    for k, data in enumerate(solver.problem.runningDatas):
        gain = data.Fx @ gain
        gain[:, 2 * k : 2 * k + 2] = data.Fu
        sensitivity = max(sensitivity, np.abs(gain).sum(axis=1).max())
    tol_x = 2 * sensitivity * np.abs(du).max() + 1e-12
    assert np.abs(np.asarray(ours.x) - xs).max() <= tol_x
    return ours, us


# The unbounded case is slow (its own compilation of the solver without the box QP) and
# also checked at 500 knots by the slow test below; the default run keeps the bounded one.
@pytest.mark.slow
@pytest.mark.parametrize("bounded", [pytest.param(False, marks=pytest.mark.slow), True])
def test_reaching_matches_crocoddyl(bounded):
    ours, us = compare(KNOTS, bounded)
    if bounded:
        assert np.all(np.abs(np.asarray(ours.u)) <= bench.BOUND)
        clamped = np.isclose(np.abs(us), bench.BOUND, rtol=0, atol=1e-12)
        assert clamped.any(), "the torque bounds must be active at the optimum"
        assert np.array_equal(~np.asarray(ours.free), clamped), "the same controls clamp"
    else:
        assert np.abs(np.asarray(ours.u)).max() > bench.BOUND, "BOUND must cut the optimum"


@pytest.mark.slow
@pytest.mark.parametrize(
    "bounded, solver_class",
    [(False, None), (True, None), (True, crocoddyl.SolverBoxDDP)],
)
def test_reaching_matches_crocoddyl_500_knots(bounded, solver_class):
    compare(500, bounded, solver_class)


@pytest.mark.slow
@pytest.mark.parametrize("bounded", [False, True])
def test_native_crocoddyl_models_solve_the_same_problem(bounded):
    """Crocoddyl's own Pinocchio/RK4 models (the benchmark's reference) reach the same
    optimum as iLQG: the two discretizations agree to round-off (Pinocchio's and
    reachkit's dynamics agree to 1e-9, tests/reference/test_chain_vs_pinocchio.py)."""
    arm, cost, x0, dt = bench.problem(KNOTS, bounded)
    ours = bench.solve(arm, cost, x0, jnp.zeros((KNOTS, 2)), dt)
    shooting = bench.crocoddyl_native_problem(arm, cost, x0, dt, KNOTS)
    solver, run = bench.crocoddyl_solver(shooting, bounded)
    run()
    assert abs(float(ours.cost) - solver.cost) <= 1e-6 * solver.cost


@pytest.mark.slow
def test_benchmark_runs_and_finds_crocoddyl_cost():
    rows = [bench.row(KNOTS, bounded=True, rounds=1)]
    assert rows[0].cost_gap <= 1e-6
    assert rows[0].ilqg_iterations >= 1 and rows[0].crocoddyl_iterations >= 1
    # every problem of the batch takes at least one iteration, in both solvers
    assert rows[0].batched_iterations >= bench.BATCH
    assert rows[0].crocoddyl_batch_iterations >= bench.BATCH
    assert all(t > 0 for t in (rows[0].batched_time, rows[0].crocoddyl_batch_time))
    console = Console(record=True, width=160)
    bench.report(rows, console)
    text = console.export_text()
    assert "Crocoddyl" in text and "ilqg_batch" in text and "nan" not in text.lower()
