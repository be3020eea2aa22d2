"""Todorov, Li & Pan 2005, section 5.2 (Figs. 6b, 6c): hierarchical control of the
six-muscle arm against the iLQG optimum.

The plant is `reachkit.plants.muscle_arm` (shared/reference/muscle_arm.md). Reaches of
RADIUS = 15 cm in eight directions from q = (pi/4, pi/2) at rest, 0.5 s, cost of eq.
(60) per step: s(t) |p - p*|^2 + u^T R u, s = 1 after T_ON = 0.4 s (the final state
included), R = r diag(PCSA) / mean(PCSA) (`effort`). Controllers:

- optimal: iLQG on the arm (`ilqg_batch`, u in [0, 1] in its backward pass, RK4 with
  the control held over each step as the simulator holds it), from u = U_START on every
  muscle, designed for the evaluation's control-multiplicative noise (sigma = NOISE);
  run as its feedback law (`ILQGController`);
- y = [p; p'] and y = p: the implicit method of eq. (37). The low level solves eq. (7)
  with the predictive a~, B~ of eq. (27) (the plant is third order: H B = 0 for both)
  as the box QP `mixed_cost_qp` (eq. 15 with 0 <= u <= 1 as constraints: defined for
  every command, eq. 7's QP wherever the box can meet it), warm-started from the last
  step's u in the simulation; iLQG on the augmented plant (`AugmentedPlant`,
  `LowLevelCost`, Euler steps of the low level's u(v, x_k) held over each step) gives
  the high-level feedback controller (`ImplicitHierarchy`). y = [p; p'] commands hand
  acceleration (the point mass of eq. 51, G = [0; I]); y = p hand velocity (G = I).

Choices where the seed is silent (each in the output):

- time step DT = 1 ms, R's scale r = R_SCALE (readings at R_SCALES for the optimum);
- a resting tone a(0) = TONE on every muscle, for every controller: at a = 0 the
  tension has dA/da = 0, so the predictive dynamics (eq. 27, linearized at x) give
  H B~ = 0 and the hierarchical low level cannot act (and an optimizer at a = 0 has no
  gradient); the optimum from a(0) = 0 is reported beside;
- the prediction step PREDICTION = 50 ms (the activation time constant tau), with
  T(X, n) of eq. (23) at n = PREDICTION_SUBSTEPS; with Delta -> 0 both low levels
  reduce to the same family of activations (H_p B~ and H_p' B~ both tend to
  J M^-1 Marm^T dF/da up to a factor), so the difference between them rests on Delta;
- the QP's row weights lambda_1 = ROW_WEIGHT tr(R) / tr(X_r^T X_r) at the start state
  (X_r the rows a controller commands): the equality residual is then 1e-8 of the
  cost's scale; y = p is written on the task map [p; p'] with its p' rows weighted 0
  (the same low level as the task map p, `test_tlp_fig6`), so both hierarchies share
  one compiled solver;
- the hierarchies' iLQG starts from the commands that ask for what u = U_START did
  (`implicit_commands`), as the optimum starts from u = U_START, and runs a budget of
  iterations (`sizes`); its cost is the simulated one;
- noise: 100 % control-multiplicative, u_i (1 + eps_i), eps ~ N(0, 1) per step and
  muscle, the noisy control clipped to [0, 1] by the simulator; TRIALS per target;
- the stillness reading: the cost as written leaves the hand moving at 0.5 s; the
  optimum with a joint-velocity term VELOCITY_WEIGHT |q'(T)|^2 is reported beside.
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
from ...analysis.muscle_activity import brake_fraction, map_similarity
from ...control.hierarchical import HierarchicalLowLevel, LinearHighLevelDynamics
from ...control.hierarchical.implicit import (
    AugmentedPlant,
    ImplicitHierarchy,
    LowLevelCost,
    implicit_commands,
)
from ...control.optimal import ILQGOptions, ilqg_batch
from ...control.optimal.ilqg import CONVERGED, STATUS_NAMES, ILQGController, ReachingCost, rollout
from ...plants.muscle import MUSCLES, START_POSTURE, MuscleArm, effort
from ...sim import simulate
from ...task import Task
from ...tasks import CentreOut
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    by_size,
    count_check,
    invariant,
    register,
    seed,
)

DT = 1e-3  # s
STEPS = 500  # 0.5 s
T_ON = 0.4  # s, s(t) = 1 after it
RADIUS = 0.15  # m
DIRECTIONS = 8
R_SCALE = 1e-4  # r of R = r diag(PCSA) / mean(PCSA)
R_SCALES = (1e-5, 1e-4, 1e-3)
TONE = 0.05  # a(0) on every muscle
U_START = 0.1  # the optimizers' initial control
PREDICTION = 0.05  # s, Delta of eq. (27)
PREDICTION_SUBSTEPS = 16  # n of T(X, n), eq. (23)
ROW_WEIGHT = 1e8
NOISE = 1.0
VELOCITY_WEIGHT = 1e-2  # s^2/rad^2, the stillness reading
CONTROLLERS = ("optimal", "y = [p; p']", "y = p")
HIERARCHIES = CONTROLLERS[1:]
#: The movement phase of the variability measures [s] (before the cost window).
MOVEMENT = T_ON
#: An agonist's burst: its activation peaks in the first BURST seconds.
BURST = 0.2
OPTIMAL_OPTIONS = ILQGOptions(max_iterations=200, tolerance=1e-6)

SEED_COST = (
    "high-level commands related to hand force rather than velocity afford hierarchical "
    "control that is much closer to optimal. (section 5.2)"
)
SEED_MAPS = (
    "The muscle activations found by the y=[p;p'] controller are quite similar to the "
    "optimal muscle activations ... the y=p controller misses the elaborate temporal "
    "pattern of muscle activation, although it still activates the appropriate muscles. "
    "(section 5.2, Fig. 6c)"
)
SEED_NOISE = (
    "The differences on the level of kinematics are small, although they increase "
    "(especially for the y=p controller) when noise is added. (section 5.2, Fig. 6b)"
)
SEED_OPTIMAL_NOISE = (
    "the optimal controller allows more variability during the movement but reaches the "
    "target more accurately (than y=[p;p']). (section 5.2, Fig. 6b)"
)


def reaches(arm: MuscleArm, directions: int = DIRECTIONS) -> CentreOut:
    """The centre-out reaches: the first `directions` of the DIRECTIONS targets."""
    full = CentreOut.circle(arm, START_POSTURE, DIRECTIONS, RADIUS, STEPS * DT)
    keep = slice(0, directions)
    return CentreOut(arm, full.q0, full.angles[keep], full.radii[keep], full.movement_time)


def start_state(arm: MuscleArm, tone: float = TONE) -> jax.Array:
    """At rest at START_POSTURE with activation `tone` on every muscle (10,)."""
    return arm.start_state().at[4:].set(tone)


def reach_cost(arm: MuscleArm, target, R, velocity_weight: float = 0.0) -> ReachingCost:
    """Eq. (60) per step: u^T R u + s(t) |p - p*|^2, the final state included."""
    return ReachingCost(
        arm,
        target,
        R,
        final_weight=1.0,
        window_weight=1.0,
        t_on=T_ON,
        dt=DT,
        velocity_weight=velocity_weight,
    )


def costs_for(arm, targets, R, velocity_weight: float = 0.0):
    """The batch of `reach_cost`s, one per target (B, 2)."""
    return jax.vmap(lambda t: reach_cost(arm, t, R, velocity_weight))(jnp.asarray(targets))


def optimum(arm, x0, targets, R, *, noise=NOISE, velocity_weight=0.0, options=OPTIMAL_OPTIONS):
    """iLQG on the arm for each target, from u = U_START (`ilqg_batch`)."""
    u0 = jnp.full((STEPS, arm.nu), U_START)
    costs = costs_for(arm, targets, R, velocity_weight)
    noise = jnp.asarray(noise, jnp.float64)  # traced: one compiled solver for every level
    return ilqg_batch(arm, costs, x0, u0, DT, noise=noise, options=options)


def command_rows(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(G (4, 2), rows (4,) bool): the command matrix on y = [p; p'] and the rows of
    eq. (7) the controller `kind` commands."""
    eye, zero = np.eye(2), np.zeros((2, 2))
    if kind == "y = [p; p']":
        return np.vstack([zero, eye]), np.ones(4, bool)
    if kind == "y = p":
        return np.vstack([eye, zero]), np.array([True, True, False, False])
    raise ValueError(f"kind must be one of {HIERARCHIES}, got {kind!r}")


def low_level(arm: MuscleArm, R, kind: str, x0) -> HierarchicalLowLevel:
    """The implicit low level of `kind` (module docstring) on y = [p; p']."""
    G, rows = command_rows(kind)
    dynamics = LinearHighLevelDynamics(np.zeros((4, 4)), G)
    base = HierarchicalLowLevel(
        arm,
        arm.hand_state,
        dynamics,
        R,
        prediction=PREDICTION,
        method=PREDICTION_SUBSTEPS,
        implicit=True,
        solver="mixed_qp",
        row_weights=jnp.ones(4),
    )
    X = np.asarray(base.constraint(jnp.zeros(2), x0)[0])[rows]
    weight = ROW_WEIGHT * float(jnp.trace(R)) / float(np.trace(X.T @ X))
    return eqx.tree_at(lambda low: low.row_weights, base, jnp.where(rows, weight, 0.0))


def hierarchy(arm, low, x0, targets, R, options: ILQGOptions):
    """iLQG on the augmented plant of `low` for each target, from the commands of the
    u = U_START rollout (`implicit_commands`)."""
    costs = costs_for(arm, targets, R)
    u0 = jnp.full((STEPS, arm.nu), U_START)
    states, _ = rollout(arm, reach_cost(arm, targets[0], R), x0, u0, DT)
    v0 = implicit_commands(low, states[:-1], u0)
    plant_costs = jax.vmap(lambda c: LowLevelCost(c, low))(costs)
    return ilqg_batch(
        AugmentedPlant(arm, low), plant_costs, x0, v0, DT, integrator="euler", options=options
    )


@eqx.filter_jit
def _simulate(arm, controllers, x0, targets, noise, keys):
    """Each of the batched controllers on its target; keys (B,) for the noise."""

    def one(controller, target, key):
        task = Task.reach(target, STEPS * DT)
        return simulate(arm, controller, x0, task, DT, STEPS, noise=noise, key=key)

    return jax.vmap(one)(controllers, targets, keys)


def simulated(arm, controllers, x0, targets, trials: int, key) -> dict[str, np.ndarray]:
    """Deterministic states (B, N+1, 10), controls (B, N, 6) and `trials` noisy ones per
    target (B, trials, ...)."""
    n = targets.shape[0]
    keys = jax.random.split(key, n * trials)
    deterministic = _simulate(arm, controllers, x0, targets, jnp.asarray(0.0), keys[:n])
    repeat = jax.tree.map(lambda leaf: jnp.repeat(leaf, trials, axis=0), controllers)
    noise = jnp.asarray(NOISE)
    noisy = _simulate(arm, repeat, x0, jnp.repeat(targets, trials, axis=0), noise, keys)
    shape = (n, trials)
    return {
        "states": np.asarray(deterministic.states),
        "controls": np.asarray(deterministic.controls),
        "noisy_states": np.asarray(noisy.states).reshape(shape + noisy.states.shape[1:]),
        "noisy_controls": np.asarray(noisy.controls).reshape(shape + noisy.controls.shape[1:]),
    }


@dataclass(frozen=True)
class TLPFig6(Experiment):
    """Figs. 6(b) and 6(c) of section 5.2 (module docstring)."""

    id: ClassVar[str] = "tlp-fig6"
    title: ClassVar[str] = (
        "Todorov-Li-Pan section 5.2, Fig. 6(b, c): hierarchical control of the six-muscle "
        "arm against the iLQG optimum"
    )
    seed: ClassVar[str] = "todorov-li-pan-2005-hierarchical-control, section 5.2, Fig. 6"
    description: ClassVar[str] = (
        "Reaches of 15 cm in eight directions with the six-muscle arm, cost of eq. (60): "
        "the iLQG optimum against the two hierarchical controllers of section 5.2 (y = p "
        "and y = [p; p'], predictive dynamics, a QP low level with 0 <= u <= 1, the "
        "implicit method), deterministic and with 100 % control-multiplicative noise: "
        "costs, hand paths, activation maps."
    )

    key: int = 0

    def sizes(self, size: str) -> dict[str, object]:
        """Directions, noisy trials per direction, the hierarchies' iLQG iterations and
        the R scales of the optimum's readings at `size`."""
        return {
            "directions": by_size(size, quick=2, default=DIRECTIONS, full=DIRECTIONS),
            "trials": by_size(size, quick=2, default=8, full=32),
            "iterations": by_size(size, quick=3, default=20, full=100),
            "r_scales": by_size(size, quick=(R_SCALE,), default=R_SCALES, full=R_SCALES),
        }

    def work(self, size: str) -> float:
        sizes = self.sizes(size)
        solves = sizes["directions"] * (len(sizes["r_scales"]) + 2)
        return float(solves + 2 * sizes["directions"] * sizes["iterations"] / 4)

    def run(self, config: ExperimentConfig) -> Result:
        sizes = self.sizes(config.size)
        arm = plants.get("muscle_arm")
        setup = reaches(arm, sizes["directions"])
        targets = jnp.asarray(setup.targets)
        x0 = start_state(arm)
        R = effort(arm, R_SCALE)
        hierarchy_options = ILQGOptions(max_iterations=sizes["iterations"], tolerance=1e-6)
        key = jax.random.key(self.key)
        out: dict[str, np.ndarray] = {"targets": np.asarray(targets), "start": setup.start}

        solutions = {"optimal": optimum(arm, x0, targets, R)}
        best = solutions["optimal"]
        gains = jnp.any(best.K != 0, axis=-1)  # (B, N, 6): a control with feedback
        out["clamped_with_gain"] = np.asarray(jnp.sum(gains & ~best.free))
        out["clamped_share"] = np.asarray(jnp.mean(~best.free))
        controllers = {"optimal": jax.vmap(lambda s: ILQGController(arm, s))(solutions["optimal"])}
        for kind in HIERARCHIES:
            low = low_level(arm, R, kind, x0)
            solutions[kind] = hierarchy(arm, low, x0, targets, R, hierarchy_options)
            controllers[kind] = jax.vmap(lambda s, low=low: ImplicitHierarchy(low, s))(
                solutions[kind]
            )
        costs = costs_for(arm, targets, R)
        total = jax.vmap(lambda c, s, u: c.total(s, u))
        for i, kind in enumerate(CONTROLLERS):
            runs = simulated(arm, controllers[kind], x0, targets, sizes["trials"], key)
            noisy_costs = jax.vmap(total, (None, 1, 1), 1)(
                costs, runs["noisy_states"], runs["noisy_controls"]
            )
            out |= {f"{i}_{name}": value for name, value in runs.items()}
            out |= {
                f"{i}_cost": np.asarray(total(costs, runs["states"], runs["controls"])),
                f"{i}_noisy_cost": np.asarray(noisy_costs),
                f"{i}_design_cost": np.asarray(solutions[kind].cost),
                f"{i}_nominal": np.asarray(solutions[kind].u),
                f"{i}_iterations": np.asarray(solutions[kind].iterations),
                f"{i}_status": np.asarray(solutions[kind].status),
            }
        out |= self._readings(arm, targets, sizes["r_scales"])
        return out

    def _readings(self, arm, targets, r_scales) -> dict[str, np.ndarray]:
        """The optimum (deterministic design) at each R scale, without the resting tone,
        and with the stillness term: cost, final error, final hand speed, peak
        activation, iterations and status of each solve."""
        runs = [("R", scale, TONE, 0.0) for scale in r_scales]
        runs += [("tone 0", R_SCALE, 0.0, 0.0), ("stillness", R_SCALE, TONE, VELOCITY_WEIGHT)]
        out: dict[str, list] = {k: [] for k in ("cost", "error", "speed", "peak", "iter", "ok")}
        for _, scale, tone, weight in runs:
            solution = optimum(
                arm, start_state(arm, tone), targets, effort(arm, scale), noise=0.0,
                velocity_weight=weight,
            )  # fmt: skip
            final = solution.x[:, -1]
            hand = jax.vmap(arm.hand_state)(final)
            out["cost"].append(np.asarray(solution.cost).sum())
            out["error"].append(np.linalg.norm(np.asarray(hand[:, :2]) - targets, axis=1).mean())
            out["speed"].append(np.linalg.norm(np.asarray(hand[:, 2:]), axis=1).max())
            out["peak"].append(float(solution.u.max()))
            out["iter"].append(float(solution.iterations.max()))
            out["ok"].append(float((solution.status == CONVERGED).mean()))
        labels = [f"r = {scale:g}" if kind == "R" else f"{kind} (r = {scale:g})"
                  for kind, scale, _, _ in runs]  # fmt: skip
        return {"reading_labels": np.asarray(labels)} | {
            f"reading_{k}": np.asarray(v, float) for k, v in out.items()
        }

    # ------------------------------------------------------------------ measures

    def _hand(self, result, i: int, noisy: bool = False) -> np.ndarray:
        states = result[f"{i}_noisy_states" if noisy else f"{i}_states"]
        return _hand_positions(states)

    def measures(self, result: Result) -> dict[str, np.ndarray]:
        """Per controller (CONTROLLERS order): total deterministic cost, mean noisy cost,
        final error [m] deterministic and noisy (mean), the noisy hands' spread during the
        movement and at the end [m] (mean over targets of the across-trial standard
        deviation), the noisy paths' mean distance from the deterministic one [m], the
        map similarity to the optimum (mean correlation over muscles), the brake share."""
        targets = result["targets"]
        optimal_controls = result["0_controls"]
        movement = int(round(MOVEMENT / DT))
        rows: dict[str, list] = {}
        for i in range(len(CONTROLLERS)):
            hand, noisy = self._hand(result, i), self._hand(result, i, noisy=True)
            spread = np.sqrt(noisy.var(axis=1).sum(-1))  # (B, N+1)
            similarity = map_similarity(result[f"{i}_controls"], optimal_controls)
            values = {
                "cost": result[f"{i}_cost"].sum(),
                "noisy cost": result[f"{i}_noisy_cost"].mean(axis=1).sum(),
                "final error": np.linalg.norm(hand[:, -1] - targets, axis=-1).mean(),
                "noisy final error": np.linalg.norm(
                    noisy[:, :, -1] - targets[:, None], axis=-1
                ).mean(),
                "movement spread": spread[:, :movement].mean(),
                "final spread": spread[:, -1].mean(),
                "noise deviation": np.linalg.norm(noisy - hand[:, None], axis=-1).mean(),
                "similarity": np.nanmean(similarity),
                "brake": brake_fraction(result[f"{i}_controls"], DT, BURST),
            }
            for name, value in values.items():
                rows.setdefault(name, []).append(float(value))
        return {name: np.asarray(v) for name, v in rows.items()}

    def checks(self, result: Result) -> list[Check]:
        m = self.measures(result)
        ratio = m["cost"] / m["cost"][0]
        nominal = result["0_nominal"]
        design_gap = np.abs(result["0_cost"] - result["0_design_cost"]) / result["0_design_cost"]
        status = result["0_status"]
        per_muscle = (
            map_similarity(result["1_controls"], result["0_controls"]),
            map_similarity(result["2_controls"], result["0_controls"]),
        )
        muscles = "; ".join(
            f"{name} {a:.2f} / {b:.2f}" for name, a, b in zip(MUSCLES, *per_muscle, strict=True)
        )
        iterations = ", ".join(
            f"{kind}: {int(result[f'{i}_iterations'].max())} "
            f"({int((result[f'{i}_status'] == CONVERGED).sum())} converged)"
            for i, kind in enumerate(CONTROLLERS)
        )
        return [
            invariant(
                "iLQG optimum within [0, 1]",
                "the optimum's controls lie in [0, 1] (largest excess)",
                float(max(-nominal.min(), nominal.max() - 1.0, 0.0)),
                "==",
                0.0,
                expected=0.0,
            ),
            invariant(
                "bounds in iLQG's backward pass",
                "a control clamped at a bound by the box QP of its knot has no feedback "
                "(K row 0), so the policy does not rely on clipping (count of clamped "
                "controls with a gain)",
                int(result["clamped_with_gain"]),
                "==",
                0,
                expected=0,
                note=f"{100 * float(result['clamped_share']):.1f} % of the optimum's knot "
                "controls are clamped; the simulator clips every noisy command to [0, 1].",
            ),
            count_check(
                "invariant",
                "iLQG optimum converged",
                "every target's iLQG solve stops on its tolerance (status converged)",
                status == CONVERGED,
                note="status: " + ", ".join(STATUS_NAMES[s] for s in status),
            ),
            invariant(
                "simulated optimum is the iLQG trajectory",
                "the simulator (RK4, control held) replays the optimum's nominal "
                "trajectory: the relative gap of their eq. (60) costs (largest)",
                float(design_gap.max()),
                "<=",
                1e-9,
            ),
            seed(
                "cost ratio to the optimum, y = [p; p'] below y = p",
                SEED_COST,
                float(ratio[2] - ratio[1]),
                ">=",
                0.0,
                note=f"total eq. (60) cost over the targets / the optimum's: y = [p; p'] "
                f"{ratio[1]:.3f}, y = p {ratio[2]:.3f} (measured: their difference). "
                f"iLQG iterations (largest): {iterations}. The hierarchies' iLQG runs a "
                "budget of iterations from the commands of u = 0.1; several local optima "
                "exist (reference file), so ratios within a few percent do not separate "
                "the controllers.",
            ),
            seed(
                "activation maps: similarity to the optimum, y = [p; p'] above y = p",
                SEED_MAPS,
                float(m["similarity"][1] - m["similarity"][2]),
                ">=",
                0.0,
                note=f"mean correlation over muscles of the deterministic activation maps "
                f"(directions x time) with the optimum's: y = [p; p'] "
                f"{m['similarity'][1]:.3f}, y = p {m['similarity'][2]:.3f} (measured: "
                f"their difference). Per muscle (y = [p; p'] / y = p): {muscles}.",
            ),
            seed(
                "noise moves y = p most",
                SEED_NOISE,
                float(m["noise deviation"][2] - m["noise deviation"][1]),
                ">=",
                0.0,
                note="mean distance of the noisy hand paths from the deterministic one [mm]: "
                + ", ".join(
                    f"{k} {1e3 * v:.2f}"
                    for k, v in zip(CONTROLLERS, m["noise deviation"], strict=True)
                )
                + " (measured: y = p less y = [p; p'], m)",
            ),
            seed(
                "the optimum varies more during the movement",
                SEED_OPTIMAL_NOISE,
                float(m["movement spread"][0] - m["movement spread"][1]),
                ">=",
                0.0,
                note="across-trial spread of the noisy hand during the first "
                f"{MOVEMENT:g} s [mm]: "
                + ", ".join(
                    f"{k} {1e3 * v:.2f}"
                    for k, v in zip(CONTROLLERS, m["movement spread"], strict=True)
                )
                + " (measured: optimal less y = [p; p'], m)",
            ),
            seed(
                "the optimum ends more accurately",
                SEED_OPTIMAL_NOISE,
                float(m["noisy final error"][1] - m["noisy final error"][0]),
                ">=",
                0.0,
                note="mean final error with noise [mm]: "
                + ", ".join(
                    f"{k} {1e3 * v:.2f}"
                    for k, v in zip(CONTROLLERS, m["noisy final error"], strict=True)
                )
                + " (measured: y = [p; p'] less optimal, m)",
            ),
            seed(
                "agonist burst, then antagonist brake (optimum)",
                "Agonist bursts, antagonist brakes at 0.3-0.4 s (reference file, from an "
                "independent implementation)",
                float(m["brake"][0]),
                ">=",
                0.5,
                note="share of reaches whose most active muscle in the first "
                f"{BURST:g} s peaks before its antagonist: "
                + ", ".join(f"{k} {v:.2f}" for k, v in zip(CONTROLLERS, m["brake"], strict=True)),
            ),
        ]

    def tables(self, result: Result) -> dict[str, Table]:
        m = self.measures(result)
        scale = {"final error", "noisy final error", "movement spread", "final spread"}
        controllers = {"controller": list(CONTROLLERS)} | {
            (f"{k} [mm]" if k in scale else k): (1e3 * v if k in scale else v)
            for k, v in m.items()
            if k != "noise deviation"
        }
        controllers["cost / optimum"] = m["cost"] / m["cost"][0]
        readings = {
            "optimum": list(result["reading_labels"]),
            "total cost": result["reading_cost"],
            "final error [mm]": 1e3 * result["reading_error"],
            "final hand speed [m/s]": result["reading_speed"],
            "peak activation": result["reading_peak"],
            "iterations": result["reading_iter"],
            "converged share": result["reading_ok"],
        }
        return {"Controllers (Fig. 6b, 6c)": controllers, "Readings of the optimum": readings}

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """fig6b.png (hand paths, deterministic and noisy), fig6c.png (activation maps)."""
        folder = Path(folder)
        figure = Figure(figsize=(12, 8), layout="constrained")
        axes = figure.subplots(2, 3, sharex=True, sharey=True)
        targets = result["targets"]
        for i, kind in enumerate(CONTROLLERS):
            hand, noisy = self._hand(result, i), self._hand(result, i, noisy=True)
            for row, paths in enumerate((hand[:, None], noisy)):
                axis = axes[row, i]
                for b in range(paths.shape[0]):
                    for path in paths[b]:
                        axis.plot(path[:, 0], path[:, 1], color=f"C{b}", lw=0.8)
                axis.plot(targets[:, 0], targets[:, 1], "ko", mfc="none")
                axis.set(title=f"{kind}, {('deterministic', 'noise 100 %')[row]}", aspect="equal")
        _label_edges(axes, "x [m]", "y [m]")
        paths = [folder / "fig6b.png"]
        figure.savefig(paths[-1], dpi=90)

        figure = Figure(figsize=(10, 11), layout="constrained")
        axes = figure.subplots(len(MUSCLES), len(CONTROLLERS), sharex=True, sharey=True)
        offsets = (targets - result["start"]).T
        angles = np.rad2deg(np.mod(np.arctan2(offsets[1], offsets[0]), 2 * np.pi))
        order = np.argsort(angles)  # columns by direction, whatever the targets' order
        half = 180.0 / DIRECTIONS
        extent = (angles[order[0]] - half, angles[order[-1]] + half, STEPS * DT, 0.0)
        for i, kind in enumerate(CONTROLLERS):
            controls = result[f"{i}_controls"][order]
            for k, name in enumerate(MUSCLES):
                axis = axes[k, i]
                axis.imshow(
                    controls[:, :, k].T,
                    aspect="auto",
                    cmap="gray_r",
                    vmin=0.0,
                    vmax=1.0,
                    extent=extent,
                    interpolation="nearest",
                )
                axis.set_title(f"{name}, {kind}", fontsize="small")
        _label_edges(axes, "direction [deg]", "time [s]")
        paths.append(folder / "fig6c.png")
        figure.savefig(paths[-1], dpi=90)
        return paths


def _label_edges(axes, xlabel: str, ylabel: str) -> None:
    """x labels on the bottom row of a grid of axes, y labels on its left column."""
    for axis in axes[-1]:
        axis.set_xlabel(xlabel)
    for axis in axes[:, 0]:
        axis.set_ylabel(ylabel)


def _hand_positions(states: np.ndarray) -> np.ndarray:
    """The hand positions (..., 2) of states (..., 10)."""
    arm = plants.get("muscle_arm")
    flat = jnp.asarray(states.reshape(-1, states.shape[-1]))
    return np.asarray(jax.vmap(arm.output)(flat)).reshape(states.shape[:-1] + (2,))


register(TLPFig6())
