"""Todorov, Li & Pan 2005, section 5.1 (Fig. 5): trivial versus adapted high-level
dynamics on the 2-link arm with gravity.

The arm is `planar_family(2, gravity=9.81)` (the 1 m, 1 kg arm of Fig. 4 in a vertical
plane, gravity along -y). From rest, reaches of 0.3 m in eight directions, 500 steps of
1 ms, cost of eq. (57): |p(T) - p*|^2 + w dt sum |tau|^2, w = 1e-4.

- Trivial: y = [p; p'], the point mass of eq. (51) on the low level of eq. (11)
  (`HierarchicalLowLevel`), and the finite-horizon LQ law of eq. (59) with R = w dt I on
  the high level (`LQHighLevel`).
- Adapted: the 4,000 entries (p, p', p'', v~, r) of the trivial reaches, v~ = (J J^T)^-1
  J tau the hand force and r = w dt |tau|^2, fitted by least squares (eq. 58):
  p'' = F [p; p'] + G v~ and r = v~^T R v~ (`fit_dynamics`, `fit_quadratic_cost`); the
  fitted model is the low level's prescribed dynamics (eq. 11 with the fitted f, G) and
  the high level's LQ model with the fitted R. Eq. (58) as printed has no constant
  term, which a linear model needs to represent gravity's pull at the hand; both are
  run: "eq. 58" (as printed) and "affine" (p'' = F [p; p'] + f0 + G v~), the one the
  checks use.
- Refitted: section 3.4's iterative design, the affine model fitted again to the data
  of the last adapted controller.
- Optimal: iLQG on the arm (`ilqg_batch`), the yardstick of the nonlinear optimum.
- Implicit: eq. (37)'s low level (H B u = G v, the passive dynamics left to the high
  level) and iLQG on the augmented plant (`AugmentedPlant`, `LowLevelCost`) for the
  high-level commands, warm-started from the trivial reaches (`implicit_commands`) and
  run as a feedback controller (`ImplicitHierarchy`). Its iLQG uses Euler steps (the
  low level's u(v, x_k) held over each step, as the simulator holds it) and a budget
  of iterations; its cost is the simulated one.

The seed gives no start posture. The default posture puts the hand 0.5 m in front of
the shoulder at its height with the elbow below ("front"); the others put it 0.5 m
below ("below") or above ("above") the shoulder, and "front, no gravity" repeats the
default in the horizontal plane, where the adapted model has no gravity to exploit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ...analysis.trajectory import straightness
from ...control.compose.hierarchy import hierarchy
from ...control.hierarchical import (
    HierarchicalLowLevel,
    LQHighLevel,
    fit_hand_model,
    hand_model_data,
    point_mass_dynamics,
    refit,
)
from ...control.hierarchical.implicit import (
    AugmentedPlant,
    ImplicitHierarchy,
    LowLevelCost,
    implicit_commands,
)
from ...control.optimal import ILQGOptions, ilqg_batch
from ...control.optimal.ilqg import CONVERGED, ReachingCost
from ...plants.chain import Chain
from ...sim import simulate, simulate_batch
from ...task import Task, stack_tasks
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    by_size,
    count_check,
    register,
    seed,
)

W = 1e-4  # the control cost weight of eq. (57)
DT = 1e-3  # s, the step
STEPS = 500  # T of eq. (57): 0.5 s
DISTANCE = 0.3  # m, the reach
GRAVITY = 9.81  # m/s^2
DIRECTIONS = 8
#: Start postures (q1, q2) [rad], each with the hand 0.5 m from the shoulder, and
#: whether gravity acts (module docstring).
POSTURES = {
    "front": ((-np.pi / 3, 2 * np.pi / 3), True),
    "below": ((-5 * np.pi / 6, 2 * np.pi / 3), True),
    "above": ((np.pi / 6, 2 * np.pi / 3), True),
    "front, no gravity": ((-np.pi / 3, 2 * np.pi / 3), False),
}
MAIN = "front"
MODELS = ("eq58", "affine")
#: iLQG of the implicit method: Euler steps and an iteration budget (module docstring).
IMPLICIT_OPTIONS = ILQGOptions(max_iterations=30, tolerance=1e-8)
CONTROLLERS = ("trivial", "eq58", "affine", "implicit", "optimal")
LABELS = {
    "trivial": "trivial (eq. 51)",
    "eq58": "adapted, eq. 58 as printed",
    "affine": "adapted, affine",
    "implicit": "implicit method (eq. 37)",
    "optimal": "iLQG optimum",
}
SEED_VARIANCE = (
    "The fit accounted for 87% of the variance in p'' and 95% of the variance in r, "
    "despite the nonlinear dynamics of the manipulator. (section 5.1)"
)
SEED_REDUCTION = "the total cost (57) was reduced by 23%. (section 5.1, Fig. 5)"
SEED_CURVED = (
    "For the trivial dynamics (before learning) the end-effector paths were straight as "
    "expected. For the adapted dynamics (after learning) the paths became systematically "
    "curved. (section 5.1, Fig. 5)"
)
SEED_GRAVITY = (
    "The improvement was largely due to the adapted controller's ability to take "
    "advantage of gravity. (section 5.1)"
)
SEED_IMPLICIT = (
    "This modified version of our hierarchical scheme is likely to yield better "
    "performance (section 3.4, the implicit method)"
)
#: A path counts as curved when its largest deviation from the chord exceeds this share
#: of the chord (`straightness`); the trivial paths deviate by the LQ law's round-off.
CURVED = 0.01


def arm(gravity: bool) -> Chain:
    """`planar_family(2)` in the vertical plane, or in the horizontal one with the same
    name (so both share compiled code)."""
    vertical = plants.planar_family(2, gravity=GRAVITY)
    if gravity:
        return vertical
    return eqx.tree_at(lambda c: c.gravity_vector, vertical, jnp.zeros(3))


def reaches(chain: Chain, posture) -> tuple[jax.Array, jax.Array]:
    """The start state x0 (4,) at rest in `posture` and the targets (DIRECTIONS, 2), at
    DISTANCE in equally spaced directions from the start's hand position."""
    x0 = jnp.concatenate([jnp.asarray(posture, jnp.float64), jnp.zeros(2)])
    angles = 2 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    offsets = DISTANCE * np.stack([np.cos(angles), np.sin(angles)], 1)
    return x0, chain.output(x0) + jnp.asarray(offsets)


def reach_costs(chain: Chain, states, controls, targets) -> np.ndarray:
    """Eq. (57) of each reach (DIRECTIONS,): |p(T) - p*|^2 + w dt sum_k |tau_k|^2
    (`ReachingCost` with R = w dt I)."""

    def one(states, controls, target):
        cost = ReachingCost(chain, target, W * DT * jnp.eye(2), final_weight=1.0)
        return cost.total(states, controls)

    return np.asarray(jax.vmap(one)(states, controls, targets))


def two_level(chain: Chain, dynamics, R_high, x0, targets):
    """The reaches of the two-level controller: eq. (11)'s low level for `dynamics`
    (R = w dt I) under the LQ high level of eq. (59) with the control cost R_high."""
    low = HierarchicalLowLevel(chain, chain.hand_state, dynamics, W * DT * np.eye(2))
    high = LQHighLevel(dynamics, R_high, dt=DT, horizon=STEPS, rows=(0, 1))
    tasks = stack_tasks([Task.reach(t, STEPS * DT) for t in targets])
    x0s = jnp.tile(x0, (targets.shape[0], 1))
    return simulate_batch(chain, hierarchy(high, low), x0s, tasks, DT, STEPS)


def fit_data(chain: Chain, trajectory) -> dict[str, np.ndarray]:
    """Eq. (58)'s data set from the reaches (`hand_model_data`, r = w dt |tau|^2), N =
    reaches x steps."""
    states = trajectory.states[:, :-1].reshape(-1, chain.nx)
    return hand_model_data(chain, states, trajectory.controls.reshape(-1, chain.nu), W * DT)


def optimum(chain: Chain, x0, targets):
    """iLQG on the arm for each target (`ilqg_batch`), from the torque that holds the
    start posture."""
    costs = jax.vmap(lambda t: ReachingCost(chain, t, W * DT * jnp.eye(2), final_weight=1.0))(
        targets
    )
    hold = jnp.tile(chain.gravity(x0[:2]), (STEPS, 1))
    return ilqg_batch(chain, costs, x0, hold, DT)


def implicit(chain: Chain, x0, targets, warm):
    """The implicit method (module docstring): the simulated reaches of its two-level
    controller and its iLQG solutions, warm-started from the trajectories `warm`."""
    dynamics = point_mass_dynamics(2)
    low = HierarchicalLowLevel(chain, chain.hand_state, dynamics, W * DT * np.eye(2), implicit=True)
    commands = jax.vmap(lambda s, u: implicit_commands(low, s, u))(
        warm.states[:, :-1], warm.controls
    )
    costs = jax.vmap(
        lambda t: LowLevelCost(ReachingCost(chain, t, W * DT * jnp.eye(2), final_weight=1.0), low)
    )(targets)
    solution = ilqg_batch(
        AugmentedPlant(chain, low),
        costs,
        x0,
        commands,
        DT,
        integrator="euler",
        options=IMPLICIT_OPTIONS,
    )
    tasks = stack_tasks([Task.reach(t, STEPS * DT) for t in targets])
    x0s = jnp.tile(x0, (targets.shape[0], 1))
    return _simulate_implicit(chain, low, solution, x0s, tasks), solution


@eqx.filter_jit
def _simulate_implicit(chain, low, solution, x0s, tasks):
    """The reaches of `ImplicitHierarchy` for each of the batched iLQG solutions."""

    def one(solution, x0, task):
        return simulate(chain, ImplicitHierarchy(low, solution), x0, task, DT, STEPS)

    return jax.vmap(one)(solution, x0s, tasks)


@dataclass(frozen=True)
class TLPFig5(Experiment):
    """Fig. 5 of section 5.1 (module docstring): per start posture, the eq. (57) cost of
    each controller's eight reaches, the fits' variance explained, the paths and their
    straightness; `refits` refits of the affine model."""

    id: ClassVar[str] = "tlp-fig5"
    title: ClassVar[str] = (
        "Todorov-Li-Pan section 5.1, Fig. 5: trivial versus adapted high-level dynamics "
        "on the 2-link arm with gravity"
    )
    seed: ClassVar[str] = "todorov-li-pan-2005-hierarchical-control, section 5.1, Fig. 5"
    description: ClassVar[str] = (
        "Section 5.1 (Fig. 5): reaches of 0.3 m in eight directions with the 2-link arm "
        "under gravity, cost of eq. (57). The hierarchical controller with the trivial "
        "point-mass dynamics (eq. 51) against linear high-level dynamics fitted to its "
        "data (eq. 58), refitted (section 3.4), the implicit method (eq. 37, iLQG on the "
        "high level) and the iLQG optimum, from several start postures."
    )

    def postures(self, size: str) -> tuple[str, ...]:
        """The postures run at `size`: the default one at quick, all otherwise."""
        return by_size(size, quick=(MAIN,), default=tuple(POSTURES), full=tuple(POSTURES))

    def refits(self, size: str) -> int:
        return by_size(size, quick=1, default=2, full=3)

    def implicit_postures(self, size: str) -> tuple[str, ...]:
        """Where the (costly) implicit method runs: the default posture, or all at full."""
        return by_size(size, quick=(MAIN,), default=(MAIN,), full=tuple(POSTURES))

    def work(self, size: str) -> float:
        return float(
            len(self.postures(size)) * (4 + self.refits(size))
            + 6 * len(self.implicit_postures(size))
        )

    def run(self, config: ExperimentConfig) -> Result:
        result: Result = {}
        for name in self.postures(config.size):
            posture, gravity = POSTURES[name]
            chain = arm(gravity)
            x0, targets = reaches(chain, posture)
            prefix = f"{name}/"
            result[prefix + "targets"] = np.asarray(targets)
            trivial = two_level(chain, point_mass_dynamics(2), W * DT * np.eye(2), x0, targets)
            self._store(result, prefix + "trivial", chain, trivial, targets)
            data = fit_data(chain, trivial)
            last = None
            for model in MODELS:
                dynamics, R, stats = fit_hand_model(data, affine=model == "affine")
                for key, value in stats.items():
                    result[f"{prefix}{model}/{key}"] = np.asarray(value)
                defined = stats["R_min_eigenvalue"] > 0  # else no cost for the LQ problem
                result[f"{prefix}{model}/defined"] = np.asarray(defined)
                if defined:
                    last = two_level(chain, dynamics, R, x0, targets)
                    self._store(result, prefix + model, chain, last, targets)
                else:
                    self._store_undefined(result, prefix + model, targets.shape[0])
                    last = None
            costs, conditions = self._refit(chain, last, x0, targets, self.refits(config.size))
            result[prefix + "refit/costs"] = costs
            result[prefix + "refit/G_condition"] = conditions
            solution = optimum(chain, x0, targets)
            result[prefix + "optimal/costs"] = np.asarray(solution.cost)
            result[prefix + "optimal/paths"] = np.asarray(
                jax.vmap(jax.vmap(chain.output))(solution.x)
            )
            result[prefix + "optimal/straightness"] = np.asarray(
                [straightness(p) for p in result[prefix + "optimal/paths"]]
            )
            result[prefix + "optimal/status"] = np.asarray(solution.status)
            result[prefix + "optimal/iterations"] = np.asarray(solution.iterations)
            if name in self.implicit_postures(config.size):
                trajectory, solution = implicit(chain, x0, targets, trivial)
                self._store(result, prefix + "implicit", chain, trajectory, targets)
                result[prefix + "implicit/model_costs"] = np.asarray(solution.cost)
                result[prefix + "implicit/iterations"] = np.asarray(solution.iterations)
        return result

    @staticmethod
    def _refit(chain: Chain, last, x0, targets, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Section 3.4's iteration (`refit`): the affine model fitted to the last
        controller's reaches, `count` times; the costs (count, DIRECTIONS) of each
        refitted controller and the condition of each fitted G (count,), NaN from the
        first refit whose data are not finite (a refitted controller can diverge) or
        whose fitted R is not positive definite (the last controller's hand forces too
        nearly collinear to identify it) on."""
        conditions = []  # of each fitted G, also of a model refused for its R

        def fit(trajectory):
            data = fit_data(chain, trajectory)
            with np.errstate(over="ignore", invalid="ignore"):
                if not all(np.all(np.isfinite(v)) for v in data.values()):
                    return None
            model = fit_hand_model(data, affine=True)
            conditions.append(np.linalg.cond(np.asarray(model.dynamics.G_matrix)[2:]))
            return model if model.stats["R_min_eigenvalue"] > 0 else None  # else no LQ cost

        def run(model):
            return two_level(chain, model.dynamics, model.R, x0, targets)

        rounds = [] if last is None else refit(fit, run, last, count)
        costs = np.full((count, targets.shape[0]), np.nan)
        for i, (_, trajectory) in enumerate(rounds):
            costs[i] = reach_costs(chain, trajectory.states, trajectory.controls, targets)
        return costs, np.asarray(conditions + [np.nan] * (count - len(conditions)))

    @staticmethod
    def _store_undefined(result: Result, key: str, reaches: int) -> None:
        """NaN results of an adapted controller whose fitted R is not positive definite."""
        result[key + "/costs"] = np.full(reaches, np.nan)
        result[key + "/paths"] = np.full((reaches, STEPS + 1, 2), np.nan)
        result[key + "/straightness"] = np.full(reaches, np.nan)
        result[key + "/finite"] = np.ones(reaches, bool)

    @staticmethod
    def _store(result: Result, key: str, chain: Chain, trajectory, targets) -> None:
        paths = np.asarray(trajectory.outputs)
        result[key + "/costs"] = reach_costs(chain, trajectory.states, trajectory.controls, targets)
        result[key + "/paths"] = paths
        result[key + "/straightness"] = np.asarray(
            [straightness(p) if np.all(np.isfinite(p)) else np.nan for p in paths]
        )
        result[key + "/finite"] = np.asarray(trajectory.all_finite)

    # ----------------------------------------------------------------- checks

    def _names(self, result: Result) -> list[str]:
        return [n for n in POSTURES if f"{n}/targets" in result]

    def checks(self, result: Result) -> list[Check]:
        names = self._names(result)
        finite = [np.all(v) for k, v in result.items() if k.endswith("/finite")]
        undefined = {
            k[: -len("defined")] for k, v in result.items() if k.endswith("/defined") and not v
        }
        costs_finite = [
            np.all(np.isfinite(v))
            for k, v in result.items()
            if k.endswith("costs")
            and "/refit/" not in k  # a refit may diverge (tables)
            and k[: -len("costs")] not in undefined  # no adapted model (tables, notes)
        ]
        converged = np.concatenate([result[f"{n}/optimal/status"] == CONVERGED for n in names])
        below = []
        for n in names:
            best = result[f"{n}/optimal/costs"]
            for c in ("trivial", "eq58", "affine"):
                if result.get(f"{n}/{c}/defined", True):
                    below.append(best <= result[f"{n}/{c}/costs"])
        checks = [
            count_check(
                "invariant",
                "every reach finite",
                "every simulated reach stays finite (count of controllers and postures)",
                finite,
            ),
            count_check(
                "invariant", "every cost finite", "every cost of eq. (57) is finite", costs_finite
            ),
            count_check(
                "invariant",
                "iLQG converged on every reach",
                "status converged for the optimum of every posture and target",
                converged,
            ),
            count_check(
                "invariant",
                "the optimum is below every two-level controller",
                "iLQG's cost <= the trivial and adapted controllers' on every reach (where the "
                "fitted R is a cost)",
                np.concatenate(below),
                note="a feasible torque sequence cannot beat the optimum of the same "
                "problem; a failure would show a local minimum of iLQG.",
            ),
        ]
        checks.extend(self._seed_checks(result, names))
        return checks

    def _total(self, result: Result, name: str, controller: str) -> float:
        return float(np.sum(result[f"{name}/{controller}/costs"]))

    def _reduction(self, result: Result, name: str, controller: str) -> float:
        return 1 - self._total(result, name, controller) / self._total(result, name, "trivial")

    def _seed_checks(self, result: Result, names: list[str]) -> list[Check]:
        main = f"{MAIN}/affine/"
        others = ", ".join(
            f"{n}: {100 * self._reduction(result, n, 'affine'):.0f}%"
            if result[f"{n}/affine/defined"]
            else f"{n}: no adapted controller (the fitted R is indefinite, eigenvalue "
            f"{float(result[f'{n}/affine/R_min_eigenvalue']):.2g})"
            for n in names
            if n != MAIN
        )
        literal = self._reduction(result, MAIN, "eq58")
        optimal = self._reduction(result, MAIN, "optimal")
        checks = [
            seed(
                "variance of p'' explained by the affine fit (about the mean)",
                SEED_VARIANCE,
                float(result[main + "pdd_explained"]),
                "==",
                0.05,
                expected=0.87,
                note=f"about zero: {float(result[main + 'pdd_explained_raw']):.3f}; eq. 58 as "
                f"printed (no constant): {float(result[f'{MAIN}/eq58/pdd_explained']):.3f}; "
                f"both components pooled, posture {MAIN!r}.",
            ),
            seed(
                "variance of r explained (about the mean)",
                SEED_VARIANCE,
                float(result[main + "r_explained"]),
                "==",
                0.05,
                expected=0.95,
                note=f"about zero: {float(result[main + 'r_explained_raw']):.3f} (the seed "
                "does not say which).",
            ),
            seed(
                "total cost reduction of the adapted controller",
                SEED_REDUCTION,
                self._reduction(result, MAIN, "affine"),
                "==",
                0.05,
                expected=0.23,
                note=f"posture {MAIN!r}, affine model; eq. 58 as printed: {100 * literal:.0f}%; "
                f"the iLQG optimum: {100 * optimal:.0f}%; other postures: {others or 'not run'}.",
            ),
            seed(
                "share of adapted paths curved (straightness > 1%)",
                SEED_CURVED,
                float(np.mean(result[main + "straightness"] > CURVED)),
                ">=",
                0.5,
                note=f"trivial paths: largest straightness "
                f"{float(np.max(result[f'{MAIN}/trivial/straightness'])):.2g}; adapted mean "
                f"{float(np.mean(result[main + 'straightness'])):.3f}.",
            ),
        ]
        if "front, no gravity" in names:
            flat = self._reduction(result, "front, no gravity", "affine")
            checks.append(
                seed(
                    "cost reduction without gravity",
                    SEED_GRAVITY,
                    flat,
                    "<=",
                    0.5 * self._reduction(result, MAIN, "affine"),
                    note="the same posture in the horizontal plane: the adapted model "
                    "should gain much less there (at most half the reduction with gravity).",
                )
            )
        if f"{MAIN}/implicit/costs" in result:
            implicit = self._reduction(result, MAIN, "implicit")
            checks.append(
                seed(
                    "implicit method: cost reduction",
                    SEED_IMPLICIT,
                    implicit,
                    ">=",
                    self._reduction(result, MAIN, "affine"),
                    note=f"the optimum: {100 * optimal:.1f}%; the implicit method at its "
                    f"iteration budget ({IMPLICIT_OPTIONS.max_iterations}) with y = [p; p'] on "
                    "a non-redundant arm, where its optimum is the plant's.",
                )
            )
        return checks

    # ----------------------------------------------------------------- output

    def tables(self, result: Result) -> dict[str, Table]:
        names = self._names(result)
        table: Table = {"posture": np.asarray(names)}
        for c in CONTROLLERS:
            table[f"{c} cost"] = np.asarray(
                [self._total(result, n, c) if f"{n}/{c}/costs" in result else np.nan for n in names]
            )
        for c in CONTROLLERS[1:]:
            table[f"{c} reduction"] = np.asarray(
                [
                    self._reduction(result, n, c) if f"{n}/{c}/costs" in result else np.nan
                    for n in names
                ]
            )
        fits: Table = {"posture / model": np.asarray([f"{n} / {m}" for n in names for m in MODELS])}
        for key in ("pdd_explained", "pdd_explained_raw", "r_explained", "r_explained_raw"):
            fits[key] = np.asarray([float(result[f"{n}/{m}/{key}"]) for n in names for m in MODELS])
        refits: Table = {"posture": np.asarray(names)}
        count = result[f"{names[0]}/refit/costs"].shape[0]
        for i in range(count):
            refits[f"refit {i + 1} cost"] = np.asarray(
                [float(np.sum(result[f"{n}/refit/costs"][i])) for n in names]
            )
            refits[f"refit {i + 1} cond(G)"] = np.asarray(
                [float(result[f"{n}/refit/G_condition"][i]) for n in names]
            )
        return {"costs of eq. (57), eight reaches": table, "fits (eq. 58)": fits, "refits": refits}

    def plot(self, result: Result, folder: Path) -> list[Path]:
        names = self._names(result)
        shown = [
            c for c in ("trivial", "affine", "implicit", "optimal") if f"{MAIN}/{c}/paths" in result
        ]
        figure = Figure(figsize=(max(7.0, 4 * len(names)), 4.6), layout="constrained")
        axes = np.atleast_1d(figure.subplots(1, len(names)))
        for ax, name in zip(axes, names, strict=True):
            targets = result[f"{name}/targets"]
            for i, c in enumerate(shown):
                key = f"{name}/{c}/paths"
                if key not in result:
                    continue
                for j, path in enumerate(result[key]):
                    ax.plot(
                        path[:, 0],
                        path[:, 1],
                        color=f"C{i}",
                        lw=1,
                        label=LABELS[c] if j == 0 else None,
                    )
            ax.plot(targets[:, 0], targets[:, 1], "k+")
            ax.set(title=name, xlabel="x [m]", ylabel="y [m] (up)", aspect="equal")
        axes[0].legend(fontsize="x-small")
        figure.suptitle(self.title, fontsize="small")
        path = Path(folder) / "fig5.png"
        figure.savefig(path, dpi=90)
        return [path]


register(TLPFig5())
