"""The six-muscle arm of tlp-fig6 (Todorov-Li-Pan 5.2): one iLQG reach and one step of a
hierarchical controller with its QP.

- reach: the eight reaches of tlp-fig6 (eq. 60, 500 steps of 1 ms, RK4, u in [0, 1],
  from u = 0.1) solved as one batch by `ilqg_batch` (one problem per thread), after a
  compiling run on the same problems; the time per target is the batch's wall time over
  its targets, the time per iteration one problem's solve time over its iterations
  (the first target, solved alone). Goal: under 2 s per target on the project's
  2-core CPU.
- step: the low level of each hierarchy (predictive dynamics of eq. 27 and the box QP
  `mixed_cost_qp`, warm-started from the last step's u as in the simulation) on states
  of a deterministic tlp-fig6 reach, timed inside one `lax.scan` (a jitted call per
  step would time JAX's dispatch), per step; beside it the same QPs solved by
  proxsuite (the C++ ProxQP of the QP tests), one after another, in the same process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import plants
from .._threads import available_cores
from ..control.hierarchical.redundancy import mixed_cost_qp
from ..control.optimal import ILQGOptions
from ..experiments.todorov_li_pan.tlp_fig6 import (
    HIERARCHIES,
    OPTIMAL_OPTIONS,
    R_SCALE,
    low_level,
    optimum,
    reaches,
    start_state,
)
from ..plants.muscle import effort

REACH_GOAL = 2.0  # s per target


@dataclass(frozen=True)
class ReachRow:
    targets: int
    workers: int
    seconds: float  # the batch's wall time
    per_iteration: float  # one problem's solve time / its iterations
    iterations: float  # mean over the targets
    converged: int


@dataclass(frozen=True)
class StepRow:
    controller: str
    steps: int
    low_level: float  # s per step: prediction + QP
    qp: float  # s per step: the QP alone (X, c given)
    proxsuite: float  # s per step: the same QPs by proxsuite


def reach_row(directions: int = 8, options: ILQGOptions = OPTIMAL_OPTIONS) -> ReachRow:
    """The timed batch of reaches and one reach alone (module docstring)."""
    arm = plants.get("muscle_arm")
    targets = jnp.asarray(reaches(arm, directions).targets)
    x0, R = start_state(arm), effort(arm, R_SCALE)
    optimum(arm, x0, targets, R, options=options)  # compiles
    start = time.perf_counter()
    batch = optimum(arm, x0, targets, R, options=options)
    seconds = time.perf_counter() - start
    start = time.perf_counter()
    one = optimum(arm, x0, targets[:1], R, options=options)
    alone = time.perf_counter() - start
    return ReachRow(
        directions,
        min(available_cores(), directions),
        seconds,
        alone / max(int(one.iterations[0]), 1),
        float(np.mean(np.asarray(batch.iterations))),
        int((np.asarray(batch.status) == 0).sum()),
    )


def _problems(low, states, commands):
    """The QP data (X, c) of the low level at each state and command."""
    return jax.vmap(lambda x, v: low.constraint(v, x))(states, commands)


def step_rows(steps: int = 500, rounds: int = 3) -> list[StepRow]:
    """Per hierarchy: the low level and its QP alone, in a scan over `steps` states of
    a reach from u = 0.1 with random commands, and proxsuite on the same QPs."""
    import proxsuite

    arm = plants.get("muscle_arm")
    x0, R = start_state(arm), effort(arm, R_SCALE)
    rng = np.random.default_rng(0)
    states = [x0]
    for _ in range(steps - 1):  # the arm under u = 0.1 (cheap: Euler of the plant)
        states.append(states[-1] + 1e-3 * arm.dynamics(states[-1], jnp.full(6, 0.1)))
    states = jnp.stack(states)
    commands = jnp.asarray(rng.normal(scale=0.3, size=(steps, 2)))
    rows = []
    for kind in HIERARCHIES:
        low = low_level(arm, R, kind, x0)

        @jax.jit
        def low_steps(states, commands, low=low):
            def one(u, xv):
                u = low.mixed_qp(xv[1], xv[0], u)
                return u, u

            return jax.lax.scan(one, jnp.zeros(6), (states, commands))[1]

        X, c = _problems(low, states, commands)
        weight = low.row_weights

        @jax.jit
        def qp_steps(X, c, weight=weight):
            def one(u, Xc):
                u, _ = mixed_cost_qp(Xc[0], Xc[1], R, weight, None, arm.u_min, arm.u_max, u)
                return u, u

            return jax.lax.scan(one, jnp.zeros(6), (X, c))[1]

        ours = _best(lambda: low_steps(states, commands), rounds) / steps
        qp = _best(lambda X=X, c=c: qp_steps(X, c), rounds) / steps
        reference = _proxsuite_time(proxsuite, np.asarray(X), np.asarray(c), R, weight, rounds)
        rows.append(StepRow(kind, steps, ours, qp, reference / steps))
    return rows


def _best(call, rounds: int) -> float:
    jax.block_until_ready(call())
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        jax.block_until_ready(call())
        best = min(best, time.perf_counter() - start)
    return best


def _proxsuite_time(proxsuite, X, c, R, weight, rounds: int) -> float:
    """proxsuite's dense QP on each (X, c): the Hessian and linear term of
    `mixed_cost_qp`, box 0 <= u <= 1, warm-started from the last step's solution."""
    R, weight = np.asarray(R), np.asarray(weight)
    best = np.inf
    for _ in range(rounds + 1):  # the first round warms proxsuite up
        start = time.perf_counter()
        u = np.zeros(6)
        for Xk, ck in zip(X, c, strict=True):
            weighted = weight[:, None] * Xk
            H, g = R + 2 * Xk.T @ weighted, -2 * weighted.T @ ck
            qp = proxsuite.proxqp.dense.QP(6, 0, 6)
            qp.settings.eps_abs = 1e-12
            qp.init(H, g, None, None, np.eye(6), np.zeros(6), np.ones(6))
            qp.solve(u, None, None)
            u = qp.results.x
        best = min(best, time.perf_counter() - start)
    return best


@dataclass(frozen=True)
class Rows:
    reach: ReachRow
    steps: list[StepRow]


def measure(quick: bool = False) -> Rows:
    """The reach of 8 targets and 500 low-level steps (quick: 2 targets, 50 steps)."""
    if quick:
        return Rows(reach_row(2), step_rows(50, rounds=1))
    return Rows(reach_row(), step_rows())


def report(rows: Rows, console) -> None:
    """Print the two tables on a rich `console`."""
    from rich.markup import escape
    from rich.table import Table

    r = rows.reach
    reach = Table(title="iLQG reaches of the six-muscle arm (tlp-fig6), after compilation")
    for column in ("targets", "threads", "batch [s]", "per target [s]", "per iteration [ms]",
                   "iterations (mean)", "converged"):  # fmt: skip
        reach.add_column(column, justify="right")
    reach.add_row(
        str(r.targets), str(r.workers), f"{r.seconds:.2f}", f"{r.seconds / r.targets:.3f}",
        f"{1e3 * r.per_iteration:.1f}", f"{r.iterations:.1f}", f"{r.converged}/{r.targets}",
    )  # fmt: skip
    console.print(reach)
    per_target = r.seconds / r.targets
    verdict = "met" if per_target < REACH_GOAL else "NOT met"
    console.print(
        f"Goal: under {REACH_GOAL:g} s per target with the targets as one batch: "
        f"{per_target:.3f} s, {verdict}"
    )
    step = Table(
        title="One hierarchical low-level step of the muscle arm (prediction + box QP), "
        "microseconds per step"
    )
    for column in ("controller", "steps", "low level", "QP alone", "proxsuite", "QP / proxsuite"):
        step.add_column(column, justify="right")
    for s in rows.steps:
        step.add_row(
            escape(s.controller), str(s.steps), f"{1e6 * s.low_level:.1f}", f"{1e6 * s.qp:.1f}",
            f"{1e6 * s.proxsuite:.1f}", f"{s.qp / s.proxsuite:.2f}",
        )  # fmt: skip
    console.print(step)
