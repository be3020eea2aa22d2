"""Demonstration: the Nori-Frezza arm reaching 8 targets on a circle under computed torque.

Not a figure of a seed: it exercises the whole pipeline (plant, controller,
batched simulation, analysis, checks, figures) on the arm of Nori-Frezza Table 1.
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

from ... import analysis, plants
from ...control import ComputedTorque
from ...plants import Chain
from ...sim import Trajectory, simulate_batch
from ...tasks import CentreOut
from ..base import Check, Experiment, ExperimentConfig, Result, Table, invariant, register
from ..reach_checks import (
    endpoint_check,
    finite_check,
    reach_metrics,
    single_peak_check,
    straightness_check,
)

CONDITION_LIMIT = 10.0  # largest hand-Jacobian condition number along the paths


@dataclass(frozen=True)
class DemoReach(Experiment):
    """Center-out reaches of the Nori-Frezza arm to targets on a circle.

    The arm (`plants.get("nori_frezza_arm")`, horizontal plane, no gravity)
    starts at rest at q0 = (pi/4, pi/2) rad: shoulder at 45 degrees, elbow
    bent at a right angle, the hand 0.474 m from the shoulder at (-0.007,
    0.474) m. The `n_targets` targets lie every 360/n_targets degrees (every
    45 degrees for 8) on a circle of `radius` = 0.10 m around that hand
    position, 0.37 to 0.57 m from the shoulder: inside the workspace (0.01 to
    0.67 m) with the elbow between 62 and 112 degrees, far from the
    straight-arm and folded-arm singularities (the run checks the hand
    Jacobian's condition number along every path).

    Controller: `ComputedTorque(controller_model, kp, kd)` tracking a
    minimum-jerk reference in hand (output) space; `controller_model` None
    means the plant itself (an exact model), so the checks are invariants.
    Movement time 0.5 s (our choice: a typical duration of a 10 cm human
    reach); the rollout lasts exactly the movement time, so the endpoint error
    is the hand's distance to the target at t = T. dt = 1 ms, RK4, all targets
    in one `simulate_batch` call.
    """

    id: ClassVar[str] = "demo-nf-circle"
    title: ClassVar[str] = "Nori-Frezza arm: computed-torque reaches to 8 targets on a 10 cm circle"
    seed: ClassVar[str] = "none (pipeline demonstration on the arm of Nori-Frezza Table 1)"
    description: ClassVar[str] = (
        "Not a figure of a seed: the arm of Nori-Frezza Table 1 reaches 8 targets on a 10 "
        "cm circle under computed torque with minimum-jerk references. It exercises the "
        "whole pipeline (plant, controller, batched simulation, analysis, checks, "
        "figures) and checks that every reach ends on target with a single-peaked speed "
        "profile."
    )

    q0: tuple[float, float] = (np.pi / 4, np.pi / 2)
    radius: float = 0.10
    n_targets: int = 8
    movement_time: float = 0.5
    dt: float = 1e-3
    kp: float = 400.0
    kd: float = 40.0
    controller_model: Chain | None = None

    def run(self, config: ExperimentConfig) -> Result:
        """Simulate the reaches and measure them. Every size runs the same reaches:
        quick because the run takes seconds, most of them compiling; full because the
        demonstration has no seed size and its reaches are deterministic (no statistic
        grows with more of them)."""
        arm = plants.get("nori_frezza_arm")
        model = arm if self.controller_model is None else self.controller_model
        reaches = CentreOut.circle(arm, self.q0, self.n_targets, self.radius, self.movement_time)
        steps = round(self.movement_time / self.dt)
        controller = ComputedTorque(model, self.kp, self.kd)
        x0, task = reaches.initial_states(), reaches.tasks()
        trajectory = simulate_batch(arm, controller, x0, task, self.dt, steps, integrator="rk4")
        return {
            "angles": reaches.angles,
            "start": reaches.start,
            "movement_time": np.asarray(self.movement_time),
            "dt": np.asarray(self.dt),
            **_trajectory_arrays(trajectory),
            **_metrics(arm, trajectory, reaches.targets, self.dt),
        }

    def checks(self, result: Result) -> list[Check]:
        """Endpoint error, straightness, single-peaked speed, finite states, conditioning."""
        finite = result["finite"].all(axis=-1)
        condition = result["condition"].max()
        return [
            endpoint_check("endpoint error [mm]", result["endpoint_error"]),
            straightness_check("straightness [%]", result["straightness"]),
            single_peak_check("single-peaked speed", result["peak_count"]),
            finite_check(finite),
            invariant(
                "Jacobian condition",
                f"hand Jacobian's condition number <= {CONDITION_LIMIT:g} along the paths",
                condition,
                "<=",
                CONDITION_LIMIT,
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Hand paths to the targets and their tangential-velocity profiles."""
        figure = Figure(figsize=(10, 4.5), layout="constrained")
        paths, speeds = figure.subplots(1, 2)
        start = result["start"]
        for k, angle in enumerate(result["angles"]):
            color = f"C{k % 10}"
            path = 100 * (result["outputs"][k] - start)
            target = 100 * (result["targets"][k, -1] - start)
            paths.plot(path[:, 0], path[:, 1], color=color)
            paths.plot(*target, "o", color=color, fillstyle="none", markersize=9)
            label = f"{angle_deg(angle)}°"
            speeds.plot(result["times"], result["speed"][k], color=color, label=label)
        paths.plot(0, 0, "k+", markersize=10)
        paths.set(
            xlabel="x - x0 [cm]",
            ylabel="y - y0 [cm]",
            title="hand paths (circles: targets)",
            aspect="equal",
        )
        speeds.set(
            xlabel="time [s]",
            ylabel="tangential velocity [m/s]",
            title="speed profiles (one per target)",
        )
        speeds.legend(fontsize="small", ncols=2)
        figure.suptitle(self.title)
        path = Path(folder) / "reaches.png"
        figure.savefig(path, dpi=120)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per target: endpoint error, straightness, path length and speed peak."""
        return {
            "reaches per target": {
                "target [deg]": np.array([angle_deg(a) for a in result["angles"]]),
                "endpoint error [mm]": 1e3 * result["endpoint_error"],
                "straightness [%]": 100 * result["straightness"],
                "path length [mm]": 1e3 * result["path_length"],
                "peak speed [m/s]": result["peak_speed"],
                "peak time [s]": result["peak_time"],
            }
        }


def angle_deg(angle: float) -> int:
    """A target's direction in whole degrees."""
    return round(float(np.rad2deg(angle)))


def _trajectory_arrays(trajectory: Trajectory) -> Result:
    """The batch of rollouts as NumPy arrays (one shared time axis)."""
    return {
        "times": np.asarray(trajectory.times[0]),
        "states": np.asarray(trajectory.states),
        "controls": np.asarray(trajectory.controls),
        "outputs": np.asarray(trajectory.outputs),
        "targets": np.asarray(trajectory.targets),
        "finite": np.asarray(trajectory.finite),
    }


def _metrics(arm: Chain, trajectory: Trajectory, targets: np.ndarray, dt: float) -> Result:
    """Per target: endpoint error [m], straightness, path length [m], speed [m/s] and its
    peaks, and the largest hand-Jacobian condition number along the path."""
    q = trajectory.states[..., : arm.nq]
    metrics = _measure(arm, trajectory.outputs, jnp.asarray(targets), q, dt)
    return {k: np.asarray(v) for k, v in metrics.items()}


@eqx.filter_jit
def _measure(arm: Chain, outputs: jax.Array, targets: jax.Array, q: jax.Array, dt: float):
    """The metrics of `_metrics`, vmapped over the batch and compiled once."""

    def one(outputs, target, q):
        condition = jax.vmap(lambda qk: analysis.jacobian_condition(arm.output_jacobian(qk)))(q)
        return {**reach_metrics(outputs, target, dt), "condition": jnp.max(condition)}

    return jax.vmap(one)(outputs, targets, q)


register(DemoReach())
