"""Todorov-Li-Pan hierarchical control: the tlp-fig4 evaluation end to end, and one
low-level controller step of a 7-DOF robot with and without its QP, next to the
operational space controller.

- fig4: `tlp_fig4.evaluate` (the five methods of Fig. 4 plus the three literal
  kinematic recipes, each torque's energy, noiseless and noisy hand acceleration)
  over STATES states of `planar_family(n)`, n = 2..10, as the experiment runs it
  (`tlp_fig4.evaluate_database`: vmapped in chunks, every solve pure JAX), jitted per
  manipulator; the time after compilation (best of `rounds`), per manipulator and
  summed. Goal (reported): the sum under FIG4_GOAL seconds at the seed's 50,000
  states.
- step: the Panda from example-robot-data (`load_urdf`, hand tip), y = [p; p'] with
  point-mass dynamics (eq. 51) and R = I: `HierarchicalLowLevel.control` by the
  range-space solve ("constrained") and by the QP with the arm's torque bounds
  ("qp", cold start), against `operational_space_torque`, at batch 1 and 4096, vmapped
  and jitted; microseconds per state.
- solves: the pure-JAX small solves the fig4 evaluation runs on (`reachkit._linalg`:
  `spd_solve`, Cholesky; `lu_solve`, pivoted LU), vmapped over a batch of random k x k
  systems, against `jnp.linalg.solve` (LAPACK) mapped over the same batch one system
  after another (`lax.map`: the way LAPACK is safe here, jaxlib 0.10's batched kernels
  can deadlock a 2-core machine); microseconds per system and the ratio.

The machine is shared: only the printed times and ratios are compared, never asserted.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import plants
from .._linalg import lu_solve, spd_solve
from ..control.baselines import operational_space_torque
from ..control.hierarchical import HierarchicalLowLevel, point_mass_dynamics
from ..experiments.todorov_li_pan.tlp_fig4 import evaluate_database
from .composition import alternating_best_times

STATES = 50_000  # the seed's database per manipulator
SOLVE_SIZES = (2, 7, 10)
SOLVE_BATCH = 4096
DOFS = tuple(range(2, 11))
FIG4_GOAL = 10.0  # s, the goal for the 9 manipulators after compilation
BATCHES = (1, 4096)


@dataclass(frozen=True)
class Fig4Row:
    dof: int
    states: int
    seconds: float  # after compilation, best of rounds


@dataclass(frozen=True)
class SolveRow:
    k: int
    solver: str  # "spd_solve" or "lu_solve"
    ours: float  # s per system, vmapped pure JAX
    lapack: float  # s per system, jnp.linalg.solve one system after another


@dataclass(frozen=True)
class StepRow:
    batch: int
    constrained: float  # s per state
    qp: float  # s per state
    operational_space: float  # s per state


def database(n: int, count: int, seed: int = 0):
    """tlp-fig4's database for the n-link arm: q, qd, p''*, eps."""
    rng = np.random.default_rng(seed)
    return tuple(
        jnp.asarray(a)
        for a in (
            rng.uniform(-np.pi, np.pi, (count, n)),
            rng.uniform(-1, 1, (count, n)),
            rng.uniform(-10, 10, (count, 2)),
            rng.normal(size=(count, n)),
        )
    )


def fig4_rows(states: int = STATES, dofs=DOFS, rounds: int = 2) -> list[Fig4Row]:
    """The evaluation of each manipulator, timed after its compilation."""
    rows = []
    for n in dofs:
        chain = plants.planar_family(n)
        args = database(n, states)
        best = alternating_best_times(
            {"fig4": lambda c=chain, a=args: evaluate_database(c, *a)}, rounds
        )
        rows.append(Fig4Row(n, states, best["fig4"]))
    return rows


def panda():
    """The Panda arm from example-robot-data, tip at the hand, torque bounds from URDF."""
    from ..plants.urdf import example_robot_urdf, load_urdf

    return load_urdf(
        example_robot_urdf("panda_description/urdf/panda.urdf"),
        tip="panda_hand",
        lock_branches=True,
    )


def step_rows(batches=BATCHES, rounds: int = 5) -> list[StepRow]:
    """One low-level step of the Panda per state (module docstring)."""
    arm = panda()
    n = arm.nq

    def hand_state(x):
        return jnp.concatenate([arm.output(x), arm.output_jacobian(x[:n]) @ x[n:]])

    args = (arm, hand_state, point_mass_dynamics(3), np.eye(n))
    lows = {
        "constrained": HierarchicalLowLevel(*args),
        "qp": HierarchicalLowLevel(*args, solver="qp"),
    }
    steps = {name: eqx.filter_jit(jax.vmap(low.control)) for name, low in lows.items()}
    os_step = jax.jit(jax.vmap(lambda q, qd, v: operational_space_torque(arm, q, qd, v)))
    rows = []
    for batch in batches:
        q, qd, v = _states(arm, batch)
        x = jnp.concatenate([q, qd], 1)
        calls = {name: functools.partial(step, v, x) for name, step in steps.items()}
        calls["operational_space"] = functools.partial(os_step, q, qd, v)
        best = alternating_best_times(calls, rounds)
        per_state = (best[k] / batch for k in ("constrained", "qp", "operational_space"))
        rows.append(StepRow(batch, *per_state))
    return rows


def _states(arm, batch: int):
    """q uniform in the joint box, qd in [-0.5, 0.5] rad/s, v in [-1, 1] m/s^2."""
    rng = np.random.default_rng(batch)
    lower, upper = np.asarray(arm.lower), np.asarray(arm.upper)
    q = jnp.asarray(rng.uniform(lower, upper, (batch, arm.nq)))
    qd = jnp.asarray(rng.uniform(-0.5, 0.5, (batch, arm.nq)))
    return q, qd, jnp.asarray(rng.uniform(-1, 1, (batch, 3)))


def solve_rows(sizes=SOLVE_SIZES, batch: int = SOLVE_BATCH, rounds: int = 5) -> list[SolveRow]:
    """The small solves per system (module docstring): SPD systems A = X X^T + I for
    `spd_solve`, general ones (random normal) for `lu_solve`."""
    lapack = jax.jit(lambda a, b: jax.lax.map(lambda ab: jnp.linalg.solve(*ab), (a, b)))
    solvers = {"spd_solve": jax.jit(jax.vmap(spd_solve)), "lu_solve": jax.jit(jax.vmap(lu_solve))}
    rng = np.random.default_rng(0)
    rows = []
    for k in sizes:
        X = rng.normal(size=(batch, k, k))
        systems = {"spd_solve": X @ np.swapaxes(X, 1, 2) + np.eye(k), "lu_solve": X}
        b = jnp.asarray(rng.normal(size=(batch, k)))
        for name, solve in solvers.items():
            A = jnp.asarray(systems[name])
            calls = {
                "ours": functools.partial(solve, A, b),
                "lapack": functools.partial(lapack, A, b),
            }
            best = alternating_best_times(calls, rounds)
            rows.append(SolveRow(k, name, best["ours"] / batch, best["lapack"] / batch))
    return rows


@dataclass(frozen=True)
class Rows:
    fig4: list[Fig4Row]
    steps: list[StepRow]
    solves: list[SolveRow]


def measure(quick: bool = False) -> Rows:
    """fig4 at 50,000 states (quick: 1,000, n = 2, 3), the step rows (quick: batch 1,
    64) and the solve rows (quick: k = 2, 7 at batch 64)."""
    if quick:
        return Rows(
            fig4_rows(1_000, (2, 3), rounds=1),
            step_rows((1, 64), rounds=1),
            solve_rows((2, 7), 64, rounds=1),
        )
    return Rows(fig4_rows(), step_rows(), solve_rows())


def report(rows: Rows, console) -> None:
    """Print the two tables on a rich `console`."""
    from rich.table import Table

    fig4 = Table(
        title="tlp-fig4 evaluation after compilation (8 torque laws per state: the five "
        "methods and three literal kinematic recipes), seconds"
    )
    for column in ("DOF", "states", "time"):
        fig4.add_column(column, justify="right")
    for r in rows.fig4:
        fig4.add_row(str(r.dof), f"{r.states:,}", f"{r.seconds:.3f}")
    total = sum(r.seconds for r in rows.fig4)
    fig4.add_row("all", "", f"{total:.2f}")
    console.print(fig4)
    full = len(rows.fig4) == len(DOFS) and rows.fig4[0].states == STATES
    verdict = ("met" if total < FIG4_GOAL else "NOT met") if full else "not the goal's size"
    console.print(
        f"Goal: under {FIG4_GOAL:g} s for the 9 manipulators at {STATES:,} states: {verdict}"
    )
    step = Table(
        title="One low-level step of the Panda (7 DOF), y = (p, p'), microseconds per state"
    )
    for column in ("batch", "hierarchical", "hierarchical + QP", "operational space", "QP / OS"):
        step.add_column(column, justify="right")
    for r in rows.steps:
        step.add_row(
            str(r.batch),
            f"{1e6 * r.constrained:.2f}",
            f"{1e6 * r.qp:.2f}",
            f"{1e6 * r.operational_space:.2f}",
            f"{r.qp / r.operational_space:.2f}",
        )
    console.print(step)
    solves = Table(
        title="Small solves, pure JAX vmapped vs jnp.linalg.solve (LAPACK) one system "
        "after another, microseconds per system"
    )
    for column in ("k", "solver", "pure JAX", "LAPACK", "ratio"):
        solves.add_column(column, justify="right")
    for r in rows.solves:
        solves.add_row(
            str(r.k),
            r.solver,
            f"{1e6 * r.ours:.3f}",
            f"{1e6 * r.lapack:.3f}",
            f"{r.ours / r.lapack:.3f}",
        )
    console.print(solves)
