"""iLQG against Crocoddyl on one reaching problem of the Nori-Frezza arm (Table 1).

The problem: a 0.5 s reach from the nf-fig2 start (q0 = (pi/4, pi/2) rad, at rest) to a
hand target `OFFSET` away, in N knots of the simulator's RK4 step
(`reachkit.sim.plant_step`), with the `ReachingCost` u^T R u per knot plus
w_final |p(x_N) - p*|^2 + w_velocity |qd_N|^2, unbounded or with torque bounds
+-`BOUND` N m that clamp some knots at the optimum. The weights are scaled so that
Crocoddyl's absolute tolerances (BoxQP gradient 1e-9, its regularization 1e-9) are small
against the problem's gradients.

Crocoddyl gets the problem in two forms. `crocoddyl_problem`: a Python
`crocoddyl.ActionModelAbstract` whose calc/calcDiff call reachkit's jitted knot
dynamics and cost (derivatives from JAX), so that only the solvers differ (the tests'
reference; slow, one Python-to-JAX call per knot and pass). `crocoddyl_native_problem`:
Crocoddyl's own C++ models of the same discretization, the arm as a Pinocchio model
(`reachkit.plants.urdf.to_pinocchio`) in `DifferentialActionModelFreeFwdDynamics`,
integrated by `IntegratedActionModelRK` (RK4, control held over the knot, as
`plant_step`), with the costs rewritten in Crocoddyl's 1/2 w |r|^2 form (the running
cost is integrated over the knot, hence w = 2 R_WEIGHT / dt); it agrees with the
Python form to round-off and is the one timed.

Timed (after compilation, alternately in the same process, best of `rounds`): one
`ilqg` solve (jitted, from zero controls) against Crocoddyl's SolverFDDP (unbounded)
or SolverBoxFDDP (bounded) on the native models from the same zero controls; and the
BATCH problems of `batch_costs` (targets around the start) per target, solved by
`ilqg_batch` (the problems one by one on one thread per core), by `ilqg` vmapped
(lock-step: every lane runs to the slowest one) and by Crocoddyl one after another.
Crocoddyl runs with its ShootingProblem's default `nthreads` (its calc/calcDiff over
the knots in parallel; the report prints it), `ilqg_batch` on `available_cores`
threads. Goal (reported, not asserted): iLQG at most 1.5x Crocoddyl per solve,
`ilqg_batch` below Crocoddyl per target on the same batch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import plants
from .._threads import available_cores
from ..control.optimal import ReachingCost, ilqg, ilqg_batch
from ..plants import Chain
from ..sim import plant_step

X0 = (np.pi / 4, np.pi / 2, 0.0, 0.0)  # rad, rad/s: the nf-fig2 start, at rest
OFFSET = (0.1, 0.05)  # m, the target relative to the start hand position
MOVEMENT_TIME = 0.5  # s
R_WEIGHT = 1e-2  # 1/(N m)^2 per knot
FINAL_WEIGHT = 1e4  # 1/m^2
VELOCITY_WEIGHT = 10.0  # s^2/rad^2
BOUND = 0.6  # N m: below the unbounded optimum's peak torque, so that knots clamp
BATCH = 8
BATCH_RADIUS = 0.1  # m, the batch's targets on a circle around the start hand position

solve = eqx.filter_jit(ilqg)


@eqx.filter_jit
def solve_batch(arm, costs, x0, u_init, dt):
    """`ilqg` vmapped over a batch of costs (leading axis of every array field)."""
    return jax.vmap(lambda cost: ilqg(arm, cost, x0, u_init, dt))(costs)


def problem(knots: int, bounded: bool) -> tuple[Chain, ReachingCost, jnp.ndarray, float]:
    """The arm (torque bounds +-BOUND N m if `bounded`), its reaching cost, x0 (4,) and
    dt [s] for the reach in `knots` knots."""
    if not (isinstance(knots, int) and knots >= 1):
        raise ValueError(f"knots must be a positive integer, got {knots!r}")
    arm = plants.get("nori_frezza_arm")
    if bounded:
        bounds = (-BOUND * jnp.ones(arm.nu), BOUND * jnp.ones(arm.nu))
        arm = eqx.tree_at(lambda a: (a.u_min, a.u_max), arm, bounds)
    x0 = jnp.asarray(X0)
    dt = MOVEMENT_TIME / knots
    target = arm.output(x0) + jnp.asarray(OFFSET)
    cost = reaching_cost(arm, target, dt)
    return arm, cost, x0, dt


def reaching_cost(arm: Chain, target, dt: float) -> ReachingCost:
    """The benchmark's `ReachingCost` toward `target` (2,) [m]."""
    return ReachingCost(
        arm,
        target,
        R_WEIGHT * jnp.eye(arm.nu),
        final_weight=FINAL_WEIGHT,
        velocity_weight=VELOCITY_WEIGHT,
        dt=dt,
    )


def batch_costs(arm: Chain, cost: ReachingCost, batch: int = BATCH) -> ReachingCost:
    """`cost` with `batch` targets on a circle of BATCH_RADIUS around the start hand."""
    angles = 2 * np.pi * np.arange(batch) / batch
    offsets = BATCH_RADIUS * np.stack([np.cos(angles), np.sin(angles)], -1)
    targets = arm.output(jnp.asarray(X0)) + jnp.asarray(offsets)
    return jax.vmap(lambda t: eqx.tree_at(lambda c: c.target, cost, t))(targets)


@eqx.filter_jit
def _knot(arm, cost, x, u, k, dt):
    return plant_step(arm, x, u, dt, "rk4"), cost.running(x, u, k)


@eqx.filter_jit
def _knot_derivatives(arm, cost, x, u, k, dt):
    fx, fu = jax.jacfwd(lambda x, u: plant_step(arm, x, u, dt, "rk4"), (0, 1))(x, u)
    lx, lu = jax.grad(cost.running, (0, 1))(x, u, k)
    (lxx, lxu), (_, luu) = jax.hessian(cost.running, (0, 1))(x, u, k)
    return fx, fu, lx, lu, lxx, luu, lxu


@eqx.filter_jit
def _final(cost, x):
    return cost.final(x), jax.grad(cost.final)(x), jax.hessian(cost.final)(x)


def crocoddyl_problem(arm: Chain, cost: ReachingCost, x0, dt: float, knots: int):
    """The same problem as a `crocoddyl.ShootingProblem` of `JaxActionModel`s (control
    bounds from the arm when they are finite)."""
    import crocoddyl

    class JaxActionModel(crocoddyl.ActionModelAbstract):
        """Knot k of the reachkit problem (k None: the terminal model, l_f only)."""

        def __init__(self, k):
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(arm.nx), arm.nu, 0)
            self.k = None if k is None else np.asarray(k)  # traced, not static
            if k is not None and np.all(np.isfinite(np.asarray(arm.u_min))):
                self.u_lb, self.u_ub = np.asarray(arm.u_min), np.asarray(arm.u_max)

        def calc(self, data, x, u=None):
            if self.k is None:
                data.cost = float(_final(cost, x)[0])
                return
            xnext, value = _knot(arm, cost, x, u, self.k, dt)
            data.xnext, data.cost = np.asarray(xnext), float(value)

        def calcDiff(self, data, x, u=None):
            if self.k is None:
                _, data.Lx, data.Lxx = (np.asarray(a) for a in _final(cost, x))
                return
            fx, fu, lx, lu, lxx, luu, lxu = (
                np.asarray(a) for a in _knot_derivatives(arm, cost, x, u, self.k, dt)
            )
            data.Fx, data.Fu, data.Lx, data.Lu = fx, fu, lx, lu
            data.Lxx, data.Luu, data.Lxu = lxx, luu, lxu

    running = [JaxActionModel(k) for k in range(knots)]
    return crocoddyl.ShootingProblem(np.asarray(x0), running, JaxActionModel(None))


def crocoddyl_native_problem(arm: Chain, cost: ReachingCost, x0, dt: float, knots: int):
    """The same problem with Crocoddyl's native models (see the module docstring)."""
    import crocoddyl
    import pinocchio

    from ..plants.urdf import to_pinocchio

    model, tip = to_pinocchio(arm)
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    nu = actuation.nu
    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, np.asarray(x0[: arm.nq]))
    target = np.array([*np.asarray(cost.target), data.oMf[tip].translation[2]])  # planar
    running = crocoddyl.CostModelSum(state, nu)
    control = crocoddyl.ResidualModelControl(state, nu)
    running.addCost("control", crocoddyl.CostModelResidual(state, control), 2 * R_WEIGHT / dt)
    terminal = crocoddyl.CostModelSum(state, nu)
    hand = crocoddyl.ResidualModelFrameTranslation(state, tip, target, nu)
    terminal.addCost("hand", crocoddyl.CostModelResidual(state, hand), 2 * FINAL_WEIGHT)
    velocities = crocoddyl.ActivationModelWeightedQuad(np.r_[np.zeros(arm.nq), np.ones(arm.nq)])
    rest = crocoddyl.ResidualModelState(state, np.zeros(arm.nx), nu)
    terminal.addCost(
        "velocity", crocoddyl.CostModelResidual(state, velocities, rest), 2 * VELOCITY_WEIGHT
    )
    dynamics = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, running)
    if np.all(np.isfinite(np.asarray(arm.u_min))):
        dynamics.u_lb, dynamics.u_ub = np.asarray(arm.u_min), np.asarray(arm.u_max)
    final = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, terminal)
    four = crocoddyl.RKType.four
    knot = crocoddyl.IntegratedActionModelRK(dynamics, four, dt)
    end = crocoddyl.IntegratedActionModelRK(final, four, 0.0)
    return crocoddyl.ShootingProblem(np.asarray(x0), [knot] * knots, end)


def crocoddyl_solver(shooting, bounded: bool, max_iterations: int = 500):
    """SolverBoxFDDP (bounded) or SolverFDDP, stopping at Crocoddyl's criterion 1e-16,
    and a function that solves from zero controls and returns the solver."""
    import crocoddyl

    solver = (crocoddyl.SolverBoxFDDP if bounded else crocoddyl.SolverFDDP)(shooting)
    solver.th_stop = 1e-16
    x0, knots, nu = shooting.x0, shooting.T, shooting.runningModels[0].nu

    def run():
        solver.solve([x0] * (knots + 1), [np.zeros(nu)] * knots, max_iterations, False)
        return solver

    return solver, run


@dataclass(frozen=True)
class Row:
    knots: int
    bounded: bool
    ilqg_time: float  # s per solve
    ilqg_iterations: int
    crocoddyl_time: float  # s per solve
    crocoddyl_iterations: int
    cost_gap: float  # |J_ilqg - J_crocoddyl| / J_crocoddyl
    crocoddyl_threads: int  # the ShootingProblem's nthreads
    # The batch (NaN / 0 where not timed): s per target, and iterations summed over it.
    batched_time: float = float("nan")  # ilqg_batch
    batched_iterations: int = 0
    threads: int = 0  # ilqg_batch's threads
    vmapped_time: float = float("nan")  # jax.vmap(ilqg), lock-step
    crocoddyl_batch_time: float = float("nan")  # Crocoddyl, one after another
    crocoddyl_batch_iterations: int = 0


def _best_times(calls: dict, rounds: int) -> dict[str, float]:
    """Each call's best wall time of `rounds`, the calls alternating."""
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def row(knots: int, bounded: bool, rounds: int = 3, *, batched: bool = True) -> Row:
    """Time the solves on the problem of `knots` knots (see the module); without
    `batched`, the batch is left out (its fields NaN / 0)."""
    arm, cost, x0, dt = problem(knots, bounded)
    u_init = jnp.zeros((knots, arm.nu))
    shooting = crocoddyl_native_problem(arm, cost, x0, dt, knots)
    solver, run_crocoddyl = crocoddyl_solver(shooting, bounded)
    calls = {
        "ilqg": lambda: jax.block_until_ready(solve(arm, cost, x0, u_init, dt)),
        "crocoddyl": run_crocoddyl,
    }
    if batched:
        costs = batch_costs(arm, cost)
        crocoddyl_batch = [
            crocoddyl_solver(crocoddyl_native_problem(arm, one, x0, dt, knots), bounded)
            for one in (jax.tree.map(lambda leaf, i=i: leaf[i], costs) for i in range(BATCH))
        ]
        calls |= {
            "batch": lambda: ilqg_batch(arm, costs, x0, u_init, dt),
            "vmap": lambda: jax.block_until_ready(solve_batch(arm, costs, x0, u_init, dt)),
            "crocoddyl batch": lambda: [run() for _, run in crocoddyl_batch],
        }
    results = {name: call() for name, call in calls.items()}  # compiles
    best = _best_times(calls, rounds)
    ours = results["ilqg"]
    gap = abs(float(ours.cost) - solver.cost) / abs(solver.cost)
    common = (knots, bounded, best["ilqg"], int(ours.iterations), best["crocoddyl"])
    common += (int(solver.iter), gap, int(shooting.nthreads))
    if not batched:
        return Row(*common)
    return Row(
        *common,
        batched_time=best["batch"] / BATCH,
        batched_iterations=int(np.sum(results["batch"].iterations)),
        threads=min(available_cores(), BATCH),
        vmapped_time=best["vmap"] / BATCH,
        crocoddyl_batch_time=best["crocoddyl batch"] / BATCH,
        crocoddyl_batch_iterations=sum(int(s.iter) for s, _ in crocoddyl_batch),
    )


def measure(quick: bool = False, *, rounds: int = 3) -> list[Row]:
    """One row per bound setting: 500 knots (quick: 100)."""
    knots = 100 if quick else 500
    return [row(knots, bounded, rounds) for bounded in (False, True)]


def report(rows: list[Row], console) -> None:
    """Print the rows as tables on a rich `console`."""
    single = [
        (str(r.knots), _bounds(r), f"{1e3 * r.ilqg_time:.2f}", str(r.ilqg_iterations),
         f"{1e3 * r.crocoddyl_time:.2f}", str(r.crocoddyl_iterations),
         f"{r.ilqg_time / r.crocoddyl_time:.2f}", f"{r.cost_gap:.1e}")
        for r in rows
    ]  # fmt: skip
    console.print(
        _table(
            "iLQG against Crocoddyl (FDDP unbounded, BoxFDDP bounded), Nori-Frezza arm "
            "reach, RK4 knots, Crocoddyl's native Pinocchio models (milliseconds)",
            ("knots", "bounds", "iLQG", "iters", "Crocoddyl", "iters", "ratio", "|dJ|/J"),
            single,
        )
    )
    timed = [r for r in rows if r.batched_iterations]
    batch = [
        (str(r.knots), _bounds(r), f"{1e3 * r.batched_time:.2f}", str(r.batched_iterations),
         f"{1e3 * r.vmapped_time:.2f}", f"{1e3 * r.crocoddyl_batch_time:.2f}",
         str(r.crocoddyl_batch_iterations), f"{r.batched_time / r.crocoddyl_batch_time:.2f}",
         f"{r.vmapped_time / r.crocoddyl_batch_time:.2f}")
        for r in timed
    ]  # fmt: skip
    if batch:
        console.print(
            _table(
                f"The same reach to {BATCH} targets {BATCH_RADIUS:g} m around the start, "
                "per target (milliseconds; iterations summed over the batch)",
                (
                    "knots",
                    "bounds",
                    "ilqg_batch",
                    "iters",
                    "vmapped ilqg",
                    "Crocoddyl",
                    "iters",
                    "ratio",
                    "ratio vmapped",
                ),  # fmt: skip
                batch,
            )
        )
    threads = ", ".join(sorted({f"Crocoddyl nthreads {r.crocoddyl_threads}" for r in rows}))
    workers = ", ".join(sorted({f"ilqg_batch threads {r.threads}" for r in timed}))
    console.print(
        "Goal: ratio <= 1.5 per solve, and ilqg_batch < 1 per target on the batch "
        f"(Crocoddyl solving the same problems one after another); {threads}; {workers}"
    )


def _table(title: str, columns: tuple[str, ...], cells: list[tuple[str, ...]]):
    from rich.table import Table

    table = Table(title=title)
    for column in columns:
        table.add_column(column, justify="right")
    for row_cells in cells:
        table.add_row(*row_cells)
    return table


def _bounds(r: Row) -> str:
    return f"+-{BOUND:g} N m" if r.bounded else "none"
