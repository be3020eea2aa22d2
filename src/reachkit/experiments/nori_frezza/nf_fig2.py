"""Nori & Frezza 2005, Fig. 2: reaching with task-oriented motion primitives.

Section 8 drives the arm of Table 1 with three hand-space primitives for the
input-output linearized arm y'' = v (Tables 3-4), u = sum_k lambda_k(y_f) Phi^k
(eq. (41)), once with minimum-energy primitives (Q = 0, R = I) and once with
minimum-jerk primitives, and compares hand paths, tangential velocity and joint
angles, velocities and accelerations with Morasso's (1981) human reaches.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from matplotlib.figure import Figure

from ... import plants
from ...control.primitives.primitive_set import table4_primitives
from ...control.primitives.task_primitives import TaskPrimitiveController, minimum_energy_primitives
from ...plants import Chain
from ...sim import simulate_batch
from ...tasks import CentreOut
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    count_check,
    invariant,
    register,
    seed,
)
from ..demo.demo_reach import _trajectory_arrays, angle_deg
from ..reach_checks import (
    STRAIGHTNESS_TOLERANCE,
    endpoint_check,
    finite_check,
    reach_metrics,
    single_peak_check,
    straightness_check,
)

SYMMETRY_TOLERANCE = 0.05  # |peak time / T - 0.5|
FAMILIES = ("minimum_energy", "minimum_jerk")
FAMILY_LABELS = {"minimum_energy": "minimum energy", "minimum_jerk": "minimum jerk"}
SEED_CLAIM = (
    "Simulated and real data have many features in common: (a) reaching tasks are "
    "performed following a linear trajectory from the start to the end positions; (b) the "
    "tangential velocity profile is single peaked and displays a strong symmetry. These "
    "similarities, achieved with the minimum energy and the minimum jerk paradigm, ..."
)


@dataclass(frozen=True)
class NFFig2(Experiment):
    """Center-out reaches of the Table 1 arm with minimum-energy and minimum-jerk
    task-oriented primitives (Nori & Frezza 2005, section 8, Fig. 2 rows 2-3).

    The arm (`plants.get("nori_frezza_arm")`, horizontal plane, no gravity) starts
    at rest at q0 = (pi/4, pi/2) rad, the hand at (-0.007, 0.474) m. The seed does
    not give Morasso's targets: we reach `n_targets` = 8 targets every 45 degrees
    on a circle of `radius` = 0.12 m around the start (0.35 to 0.59 m from the
    shoulder, inside the workspace 0.01-0.67 m). Movement time T = 0.5 s (the seed
    gives none; a typical 10-15 cm human reach); the rollout lasts exactly T.

    Primitives: three per family, Table 4's convergence points with null final
    velocity (the seed's K = 3 case), combinators of eq. (42), Table 4's constant
    gain G for both families (the seed gives G only for minimum jerk):
    `minimum_energy_primitives(T)` and `table4_primitives(T)`. Controller:
    `TaskPrimitiveController(model, primitives)`; `controller_model` None means the
    plant itself (an exact model), so the checks on it are invariants. dt = 1 ms,
    RK4, all reaches of a family in one `simulate_batch` call. Joint accelerations
    are central differences of the simulated joint velocities. With the exact model
    the endpoint error (the checks "endpoint error [mm]" measure it) is the zero-order
    hold of v over each step, which Table 4's weak G does not correct: it is first
    order in dt (it halves when dt halves).
    """

    id: ClassVar[str] = "nf-fig2"
    title: ClassVar[str] = (
        "Nori-Frezza Fig. 2: reaching with minimum-energy and minimum-jerk task primitives"
    )
    seed: ClassVar[str] = "nori-frezza-2005-motion-primitives, section 8, Fig. 2"
    description: ClassVar[str] = (
        "Section 8, Fig. 2: the arm of Table 1 reaches 8 targets with three hand-space "
        "primitives of the input-output linearized arm y'' = v (Tables 3-4, eq. (41)), "
        "once with minimum-energy and once with minimum-jerk primitives. It compares the "
        "hand paths, the tangential speed and the joint trajectories with the straight, "
        "bell-shaped human reaches the seed cites (Morasso 1981)."
    )

    q0: tuple[float, float] = (np.pi / 4, np.pi / 2)
    radius: float = 0.12
    n_targets: int = 8
    movement_time: float = 0.5
    dt: float = 1e-3
    controller_model: Chain | None = None

    def run(self, config: ExperimentConfig) -> Result:
        """Simulate both families. Every size runs the same reaches: quick because the
        run takes seconds; full because the seed gives neither Morasso's targets nor a
        number of reaches and the reaches are deterministic (no statistic grows with
        more of them)."""
        arm = plants.get("nori_frezza_arm")
        model = arm if self.controller_model is None else self.controller_model
        reaches = CentreOut.circle(arm, self.q0, self.n_targets, self.radius, self.movement_time)
        task, x0s = reaches.tasks(), reaches.initial_states()
        steps = round(self.movement_time / self.dt)
        sets = {
            "minimum_energy": minimum_energy_primitives(self.movement_time),
            "minimum_jerk": table4_primitives(self.movement_time),
        }
        result: Result = {
            "angles": reaches.angles,
            "start": reaches.start,
            "movement_time": np.asarray(self.movement_time),
            "dt": np.asarray(self.dt),
        }
        for family, primitive_set in sets.items():
            controller = TaskPrimitiveController(model, primitive_set)
            trajectory = simulate_batch(arm, controller, x0s, task, self.dt, steps)
            arrays = _trajectory_arrays(trajectory)
            qd = arrays["states"][..., arm.nq :]
            arrays["joint_accelerations"] = np.gradient(qd, self.dt, axis=1)
            arrays.update(_metrics(trajectory.outputs, jnp.asarray(reaches.targets), self.dt))
            for key in ("times", "targets"):
                result[key] = arrays.pop(key)
            result.update({f"{family}/{k}": v for k, v in arrays.items()})
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants: endpoint error (both), minimum-jerk straightness and symmetric
        single-peaked speed, finite states. Seed: section 8's claims (a) and (b) on
        the minimum-energy reaches."""
        checks = [
            endpoint_check(
                f"{FAMILY_LABELS[family]}: endpoint error [mm]", result[f"{family}/endpoint_error"]
            )
            for family in FAMILIES
        ]
        jerk_symmetry = result["minimum_jerk/symmetry"]
        worst = float(jerk_symmetry[np.argmax(np.abs(jerk_symmetry - 0.5))])
        finite = np.stack([result[f"{f}/finite"] for f in FAMILIES]).all(axis=-1)
        checks += [
            straightness_check(
                "minimum jerk: straightness [%]", result["minimum_jerk/straightness"]
            ),
            single_peak_check(
                "minimum jerk: single-peaked speed", result["minimum_jerk/peak_count"]
            ),
            invariant(
                "minimum jerk: speed symmetry",
                "peak time / T within 0.5 +- 0.05 for every reach (the farthest from 0.5)",
                worst,
                "==",
                SYMMETRY_TOLERANCE,
                expected=0.5,
            ),
            finite_check(finite, "every state of every rollout of both families is finite"),
        ]
        energy_straight = 100 * result["minimum_energy/straightness"].max()
        energy_peaks = result["minimum_energy/peak_count"]
        energy_symmetry = result["minimum_energy/symmetry"]
        energy_worst = float(energy_symmetry[np.argmax(np.abs(energy_symmetry - 0.5))])
        energy_asym = result["minimum_energy/asymmetry"].max()
        energy_shaped = (energy_peaks == 1) & (np.abs(energy_symmetry - 0.5) <= SYMMETRY_TOLERANCE)
        ratio = {f: result[f"{f}/peak_to_mean"].mean() for f in FAMILIES}
        checks += [
            seed(
                "minimum energy: straight paths (a)",
                SEED_CLAIM + " [(a): linear trajectory]",
                energy_straight,
                "<=",
                100 * STRAIGHTNESS_TOLERANCE,
                note="largest deviation from the straight segment [% of its length]. Minimum "
                "energy on the linearized hand system y'' = v is a cubic along the straight "
                "segment; with the exact model the hand follows it.",
            ),
            count_check(
                "seed",
                "minimum energy: single-peaked symmetric speed (b)",
                SEED_CLAIM + " [(b): single peaked, strong symmetry]",
                energy_shaped,
                note=f"reaches out of {energy_shaped.size} whose speed has one peak at peak "
                f"time / T 0.5 +- {SYMMETRY_TOLERANCE:g}: peak counts "
                f"{sorted({int(p) for p in energy_peaks})}, worst peak time / T "
                f"{energy_worst:.3f}, largest asymmetry |s(t) - s(T-t)|/|s| {energy_asym:.2g}. "
                "Minimum energy gives a parabolic speed profile (peak / mean speed "
                f"{ratio['minimum_energy']:.3f}; 1.5 in theory) against minimum jerk's bell "
                f"({ratio['minimum_jerk']:.3f}; 1.875 in theory): both single peaked and "
                "symmetric, but the minimum-energy profile starts and ends with a nonzero "
                "acceleration, unlike Morasso's human profiles.",
            ),
        ]
        return checks

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 2 rows 2-3: per family, hand paths, tangential velocity, joint angles,
        joint velocities and joint accelerations."""
        figure = Figure(figsize=(18, 7), layout="constrained")
        axes = figure.subplots(2, 5)
        start, times = result["start"], result["times"]
        for row, family in zip(axes, FAMILIES, strict=True):
            label = FAMILY_LABELS[family]
            states = result[f"{family}/states"]
            for k in range(len(result["angles"])):
                color = f"C{k % 10}"
                path = 100 * (result[f"{family}/outputs"][k] - start)
                target = 100 * (result["targets"][k, -1] - start)
                row[0].plot(path[:, 0], path[:, 1], color=color)
                row[0].plot(*target, "o", color=color, fillstyle="none", markersize=8)
                row[1].plot(times, result[f"{family}/speed"][k], color=color)
                for j, style in enumerate(("-", "--")):
                    row[2].plot(times, np.rad2deg(states[k, :, j]), style, color=color)
                    row[3].plot(times, np.rad2deg(states[k, :, 2 + j]), style, color=color)
                    accel = result[f"{family}/joint_accelerations"][k, :, j]
                    row[4].plot(times, np.rad2deg(accel), style, color=color)
            row[0].set(xlabel="x - x0 [cm]", ylabel="y - y0 [cm]", aspect="equal")
            row[0].set_title(f"{label}: hand paths")
            row[1].set(xlabel="time [s]", ylabel="tangential velocity [m/s]")
            row[2].set(xlabel="time [s]", ylabel="joint angle [deg]")
            row[3].set(xlabel="time [s]", ylabel="joint velocity [deg/s]")
            row[4].set(xlabel="time [s]", ylabel="joint acceleration [deg/s²]")
            for ax, name in zip(
                row[1:], ("speed", "angles", "velocities", "accelerations"), strict=True
            ):
                ax.set_title(
                    f"{label}: {name}" + (" (— shoulder, -- elbow)" if ax is row[2] else "")
                )
        figure.suptitle(self.title)
        path = Path(folder) / "fig2.png"
        figure.savefig(path, dpi=100)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per family and target: endpoint error, straightness, peak speed and time."""
        degrees = np.array([angle_deg(a) for a in result["angles"]])
        return {
            f"{FAMILY_LABELS[family]} reaches": {
                "target [deg]": degrees,
                "endpoint error [mm]": 1e3 * result[f"{family}/endpoint_error"],
                "straightness [%]": 100 * result[f"{family}/straightness"],
                "peak speed [m/s]": result[f"{family}/peak_speed"],
                "peak time / T": result[f"{family}/symmetry"],
                "peak / mean speed": result[f"{family}/peak_to_mean"],
            }
            for family in FAMILIES
        }


def _metrics(outputs: Array, targets: Array, dt: float) -> Result:
    """Per reach: endpoint error [m], straightness, path length [m], speed [m/s] and
    its shape (peak count, time, speed, symmetry, asymmetry, peak / mean speed)."""
    return {k: np.asarray(v) for k, v in _measure(outputs, targets, dt).items()}


@eqx.filter_jit
def _measure(outputs: Array, targets: Array, dt: float):
    def one(outputs, target):
        metrics = reach_metrics(outputs, target, dt)
        return {**metrics, "peak_to_mean": metrics["peak_speed"] / jnp.mean(metrics["speed"])}

    return jax.vmap(one)(outputs, targets)


register(NFFig2())
