"""Hersch & Billard 2008, Figs. 10-12 (section 5.2): a 3-D reach, target redundancy
and quasi-straight hand paths of the multi-referential controller on the 4-DOF arm.

Fig. 10: joint trajectories of a 3-D point-to-point reach (simulation only: we have
no robot). Fig. 11 left: theta_T (eq. 27) moving on the target manifold Theta_T
toward theta, drawn in two joint coordinates; right: the bell-shaped end-effector
speed and the joint speeds. Fig. 12: quasi-horizontal reaches in front of the
robot for several weight configurations (gamma of eq. 28, from pure joint control
to nearly Cartesian control), with their straightness and speed profiles.

Time: one controller step is `planner.step_duration` = 50 / 7 ms (Fig. 10's "about
7 ms", the 20 Hz command rate of section 4 with 7 steps per command).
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
from ...control.multiref import analytic_manifold, closest_sample, initial_target
from ...control.multiref.controller import DRIFT_TOL, MultiReferential
from ...control.multiref.planner import COMMAND_PERIOD, STEPS_PER_COMMAND
from ...plants.inverse_kinematics import hoap2_link_lengths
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
from ..reach_checks import endpoint_check, finite_check, reach_metrics, single_peak_check
from . import SEED_LENGTH_UNIT

#: One controller step [s] (section 4 and Fig. 10).
STEP_DURATION = COMMAND_PERIOD / STEPS_PER_COMMAND
#: Ripple allowed in a "smooth" speed profile: no peak of prominence above 1% of the
#: peak speed (a bell has one peak of prominence above 5%, `single_peak_check`).
SMOOTH_THRESHOLD = 0.01
#: Our reading of "quasi-straight": lateral deviation at most 10% of the chord.
QUASI_STRAIGHT = 0.10
JOINTS = ("SFE", "SAA", "SHR", "EB")
#: The pairs of joints in which Fig. 11 draws Theta_T (EB is constant on Theta_T:
#: the elbow angle fixes the shoulder-to-hand distance).
MANIFOLD_AXES = ((0, 1), (1, 2))
SEED_STRAIGHT = (
    "Quasi-horizontal movements in front of the robot are depicted in Fig. 12. The "
    "controller produces quasi-straight trajectories, when the reaching is performed in "
    "the workspace center. (section 5.2)"
)
SEED_CLOSEST = (
    "In joint space, the system aims at the closest joint angle configuration that "
    "corresponds to the target in Cartesian space. (Fig. 11, section 5.2)"
)


def round_off_bound(arm) -> float:
    """[m] round-off of |K(theta) - x| at a converged point: 100 n eps times the arm's
    reach (each of the n joint transforms adds a few eps of relative error)."""
    return 100 * arm.nq * float(np.finfo(float).eps) * float(sum(hoap2_link_lengths(arm)))


@eqx.filter_jit
def multiref_reach(controller: MultiReferential, posture, x_start, x_target, steps: int) -> dict:
    """A reach from rest at the configuration of Theta(x_start) closest to `posture`
    (n,) [rad] to x_target (m,) [m], `steps` steps. Rows 0..steps of theta, theta_T
    [rad], the hand x [m]; whether Theta(x_start) and Theta(x_target) have valid
    samples; the drift |K(theta_T) - x_T| [m] after each step and of
    the theta_T each step uses (after `retarget`); the reach metrics (`reach_metrics`,
    dt one step) and the count of peaks at `SMOOTH_THRESHOLD`."""
    theta0, start_found = initial_target(controller.manifold, x_start, posture)
    state0 = controller.init(theta0, x_target)
    states = controller.rollout(state0, jnp.broadcast_to(x_target, (steps, x_target.size)))
    stacked = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), state0, states)
    used = jax.vmap(lambda s: controller.retarget(s, x_target).theta_target)(stacked)
    hand = jax.vmap(controller.output)(stacked.theta)
    drift = jax.vmap(lambda q: jnp.linalg.norm(controller.output(q) - x_target))
    metrics = reach_metrics(hand, x_target, STEP_DURATION)
    smooth = analysis.velocity_profile(metrics["speed"], STEP_DURATION, threshold=SMOOTH_THRESHOLD)
    return {
        **metrics,
        "line_straightness": analysis.straightness(hand, to="line"),
        "smooth_peak_count": smooth.peak_count,
        "theta": stacked.theta,
        "theta_target": stacked.theta_target,
        "hand": hand,
        "drift": drift(stacked.theta_target),
        "used_drift": drift(used[:-1]),
        "resampled": jnp.sum(states.reinitialized),
        "found": start_found & state0.found,
        "joint_speed": jnp.gradient(stacked.theta, STEP_DURATION, axis=0),
    }


@eqx.filter_jit
def manifold_samples(controller: MultiReferential, x_target, theta):
    """Valid samples of Theta(x_target) (S, n) [rad] with their mask (S,), and the
    sample closest to theta (n,) with its nearest-neighbour distance [rad]."""
    samples, valid = controller.manifold.sample(x_target)
    closest, _ = closest_sample(samples, valid, theta)
    gaps = jnp.where(valid, jnp.linalg.norm(samples - closest, axis=1), jnp.inf)
    spacing = jnp.min(jnp.where(gaps > 0, gaps, jnp.inf))
    return samples, valid, closest, spacing


@dataclass(frozen=True)
class HBFig10to12(Experiment):
    """Figs. 10-12 of Hersch & Billard on `hoap2_arm` (fields: our choices; the seed
    gives neither the start and target points nor the length unit).

    Every reach starts at rest at the configuration of Theta(start) closest to
    `posture_deg` (the manifold initialization of section 3.4) and runs `steps`
    controller steps. `gamma`, in rad^2 / length_unit^2, is the Fig. 10-11 controller's
    (the seed's 0.05); `gammas` are Fig. 12's weight configurations by size. The
    length unit is 1 cm: with the arm's 0.2 m reach, J W_theta^-1 J^T is about
    gamma (20 cm)^2 / (1 cm)^2 = 20 against W_x^-1 = I at gamma = 0.05 (a compromise
    between the two sub-controllers, as section 5.2 describes), while in metres it
    would be 0.002 (pure joint control).
    """

    id: ClassVar[str] = "hb-fig10-12"
    title: ClassVar[str] = "Hersch-Billard Figs. 10-12: 3-D reach, target manifold, paths"
    seed: ClassVar[str] = "hersch-billard-2008, section 5.2, Figs. 10-12"
    description: ClassVar[str] = (
        "The multi-referential controller (eqs. 19-27) reaches in 3-D on the 4-DOF arm: "
        "joint trajectories (Fig. 10), theta_T moving on the target manifold toward the "
        "closest configuration by eq. 27 and bell-shaped speeds (Fig. 11). Quasi-horizontal "
        "reaches in front of the robot for gamma from 0 (pure joint control) to nearly "
        "Cartesian control (eq. 28) get straighter toward the Cartesian end (Fig. 12)."
    )

    posture_deg: tuple = (60.0, -60.0, 0.0, -60.0)
    start: tuple = (0.06, -0.14, -0.10)  # Fig. 10 [m], shoulder frame (x forward, z up)
    target: tuple = (0.10, -0.04, 0.06)
    line_start: tuple = (0.12, -0.14, -0.05)  # Fig. 12: 14 cm to the left, 5 cm below
    line_end: tuple = (0.12, 0.0, -0.05)
    gamma: float = 0.05
    length_unit: float = SEED_LENGTH_UNIT  # m
    steps: int = 400

    def gammas(self, size: str) -> np.ndarray:
        """Fig. 12's gamma [rad^2 / length_unit^2], increasing (0: pure joint control),
        with the Fig. 10 controller's `gamma` among them."""
        sweep = by_size(
            size,
            quick=(0.0, 5.0),
            default=(0.0, 0.005, 0.02, 0.2, 1.0, 5.0),
            full=(0.0, 0.005, 0.02, 0.2, 1.0, 5.0),
        )
        return np.union1d(sweep, [self.gamma])

    def controller(self, arm, gamma: float) -> MultiReferential:
        return MultiReferential(analytic_manifold(arm), gamma=gamma, length_unit=self.length_unit)

    def run(self, config: ExperimentConfig) -> Result:
        arm = plants.get("hoap2_arm")
        posture = jnp.deg2rad(jnp.asarray(self.posture_deg))
        fig10 = self.controller(arm, self.gamma)
        target = jnp.asarray(self.target)
        main = multiref_reach(fig10, posture, jnp.asarray(self.start), target, self.steps)
        samples, valid, closest, spacing = manifold_samples(fig10, target, main["theta"][-1])
        gammas = self.gammas(config.size)
        lines = [
            multiref_reach(
                self.controller(arm, g),
                posture,
                jnp.asarray(self.line_start),
                jnp.asarray(self.line_end),
                self.steps,
            )
            for g in gammas
        ]
        result = {f"fig10/{k}": np.asarray(v) for k, v in main.items()}
        result |= {f"fig12/{k}": np.stack([np.asarray(r[k]) for r in lines]) for k in main}
        return result | {
            "manifold": np.asarray(samples)[np.asarray(valid)],
            "closest_sample": np.asarray(closest),
            "sample_spacing": np.asarray(spacing),
            "gammas": gammas,
            "gamma": np.asarray(self.gamma),
            "length_unit": np.asarray(self.length_unit),
            "target": np.asarray(self.target),
            "line_end": np.asarray(self.line_end),
            "step_duration": np.asarray(STEP_DURATION),
            "drift_tol": np.asarray(DRIFT_TOL),
            "round_off": np.asarray(round_off_bound(arm)),
        }

    def checks(self, result: Result) -> list[Check]:
        errors = np.append(result["fig12/endpoint_error"], result["fig10/endpoint_error"])
        peaks = np.append(result["fig12/peak_count"], result["fig10/peak_count"])
        smooth = np.append(result["fig12/smooth_peak_count"], result["fig10/smooth_peak_count"])
        used = np.append(result["fig12/used_drift"], result["fig10/used_drift"])
        drift = np.append(result["fig12/drift"], result["fig10/drift"])
        resampled = int(result["fig10/resampled"] + result["fig12/resampled"].sum())
        line = result["fig12/line_straightness"]
        increases = np.diff(line) > 0
        theta_t = result["fig10/theta_target"]
        to_closest = float(np.linalg.norm(theta_t[-1] - result["closest_sample"]))
        finite = [np.all(np.isfinite(result[k])) for k in result if k.endswith("theta")]
        found = np.append(result["fig12/found"], result["fig10/found"])
        at_seed = float(line[np.argmin(np.abs(result["gammas"] - result["gamma"]))])
        return [
            count_check(
                "invariant",
                "start and target reachable",
                "Theta(start) and Theta(target) of every reach have valid samples (section 3.4)",
                found,
            ),
            endpoint_check("target reached (Figs. 10, 12)", errors),
            invariant(
                "theta_T on the target manifold at every step (eq. 16) [m]",
                "largest |K(theta_T) - x_T| of the theta_T each step of eq. 27 starts from "
                "<= the drift guard's tolerance",
                float(used.max()),
                "<=",
                float(result["drift_tol"]),
                note=f"after eq. 27's first-order step the drift reaches {drift.max():.2g} m "
                f"before the guard re-samples theta_T ({resampled} re-samplings in all reaches)",
            ),
            invariant(
                "theta_T on the target manifold at the end, to round-off [m]",
                "largest final |K(theta_T) - x_T| <= 100 n eps * arm reach",
                float(drift.reshape(len(errors), -1)[:, -1].max()),
                "<=",
                float(result["round_off"]),
            ),
            invariant(
                "theta_T ends at the manifold point closest to the final theta [rad]",
                "|theta_T(end) - closest sample of Theta_T to theta(end)| <= the spacing of "
                "the samples there (Fig. 10 reach)",
                to_closest,
                "<=",
                float(result["sample_spacing"]),
                note=f"|theta_T(end) - theta(end)| = "
                f"{np.linalg.norm(theta_t[-1] - result['fig10/theta'][-1]):.2g} rad",
            ),
            single_peak_check("bell-shaped hand speed (Figs. 11, 12)", peaks),
            count_check(
                "invariant",
                "smooth hand speed (Figs. 11, 12)",
                f"no ripple of prominence above {SMOOTH_THRESHOLD:.0%} of the peak speed: one "
                "peak at that threshold",
                smooth == 1,
                note="peak counts " + ", ".join(str(int(p)) for p in smooth),
            ),
            count_check(
                "invariant",
                "straighter toward the Cartesian end (Fig. 12)",
                "the lateral deviation of the hand path from its chord does not grow with "
                "gamma (count of non-increasing consecutive pairs)",
                ~increases,
                note="lateral deviation / chord by increasing gamma: "
                + ", ".join(f"{s:.4f}" for s in line),
            ),
            finite_check(np.asarray(finite)),
            seed(
                "quasi-straight paths in the workspace centre (Fig. 12)",
                SEED_STRAIGHT,
                at_seed,
                "<=",
                QUASI_STRAIGHT,
                note=f"lateral deviation / chord at gamma = {float(result['gamma'])} (Fig. 14's) "
                f"(length unit {100 * float(result['length_unit']):g} cm; our reading of "
                f"quasi-straight: <= {QUASI_STRAIGHT:.0%}); {line[0]:.3f} with pure joint "
                f"control (gamma = 0), {line[-1]:.4f} at gamma = {result['gammas'][-1]:g}. "
                "Relative to the closed segment the nearly Cartesian paths keep "
                f"{result['fig12/straightness'][-1]:.4f}: the discrete VITE's overshoot past "
                "the target at alpha = 0.08, beta = 0.03 (hb-vite).",
            ),
            seed(
                "theta aims at the closest configuration of Theta_T (Fig. 11)",
                SEED_CLOSEST,
                to_closest,
                "<=",
                float(result["sample_spacing"]),
                note="distance [rad] of theta_T(end) from the sample of Theta_T closest to "
                "theta(end); theta_T started at the sample closest to theta(0) (section 3.4)",
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """fig10.png (3-D hand path, joint angles), fig11.png (Theta_T in two joint
        planes; hand and joint speeds), fig12.png (hand paths, speeds, joint angles)."""
        folder = Path(folder)
        return [
            _plot_fig10(result, folder / "fig10.png"),
            _plot_fig11(result, folder / "fig11.png"),
            _plot_fig12(result, folder / "fig12.png"),
        ]

    def tables(self, result: Result) -> dict[str, Table]:
        """Fig. 12: per gamma, straightness, speed peak and endpoint error."""
        return {
            "Fig. 12 reaches": {
                "gamma [rad^2/cm^2]": result["gammas"],
                "lateral deviation / chord": result["fig12/line_straightness"],
                "deviation from segment / chord": result["fig12/straightness"],
                "peak speed [m/s]": result["fig12/peak_speed"],
                "peak time [s]": result["fig12/peak_time"],
                "endpoint error [m]": result["fig12/endpoint_error"],
                "theta_T re-samplings": result["fig12/resampled"],
            }
        }


def _joint_angles(ax, theta, step_duration) -> None:
    steps = np.arange(theta.shape[0])
    for j, name in enumerate(JOINTS):
        ax.plot(steps, np.rad2deg(theta[:, j]), label=name)
    ax.set(xlabel=f"step ({1e3 * step_duration:.2f} ms)", ylabel="joint angle [deg]")
    ax.legend(fontsize="small")


def _plot_fig10(result: Result, path: Path) -> Path:
    figure = Figure(figsize=(11, 4.5), layout="constrained")
    hand_ax = figure.add_subplot(1, 2, 1, projection="3d")
    hand = 100 * result["fig10/hand"]
    hand_ax.plot(*hand.T)
    hand_ax.plot(*(100 * result["target"]), "o", fillstyle="none")
    hand_ax.set(xlabel="x [cm]", ylabel="y [cm]", zlabel="z [cm]", title="hand path")
    joints_ax = figure.add_subplot(1, 2, 2)
    _joint_angles(joints_ax, result["fig10/theta"], float(result["step_duration"]))
    joints_ax.set_title("joint angles (Fig. 10 right)")
    figure.savefig(path, dpi=90)
    return path


def _plot_fig11(result: Result, path: Path) -> Path:
    figure = Figure(figsize=(15, 4.5), layout="constrained")
    axes = figure.subplots(1, len(MANIFOLD_AXES) + 1)
    manifold = np.rad2deg(result["manifold"])
    theta, theta_t = np.rad2deg(result["fig10/theta"]), np.rad2deg(result["fig10/theta_target"])
    for ax, (i, j) in zip(axes, MANIFOLD_AXES, strict=False):
        ax.plot(manifold[:, i], manifold[:, j], ".", color="0.6", ms=2, label="Theta_T samples")
        ax.plot(theta[:, i], theta[:, j], label="theta")
        ax.plot(theta_t[:, i], theta_t[:, j], "r-", lw=3, label="theta_T")
        ax.plot(theta_t[0, i], theta_t[0, j], "rs", fillstyle="none", ms=9, label="theta_T (0)")
        ax.plot(theta_t[-1, i], theta_t[-1, j], "k.", label="theta_T (end)")
        ax.set(xlabel=f"{JOINTS[i]} [deg]", ylabel=f"{JOINTS[j]} [deg]")
        ax.legend(fontsize="small")
    speed_ax = axes[-1]
    time = np.arange(theta.shape[0]) * float(result["step_duration"])
    speed_ax.plot(time, result["fig10/speed"], "k", label="hand [m/s]")
    for j, name in enumerate(JOINTS):
        speed_ax.plot(time, 0.1 * np.abs(result["fig10/joint_speed"][:, j]), lw=0.8, label=name)
    speed_ax.set(xlabel="time [s]", ylabel="hand [m/s]; |joint| / 10 [rad/s]", title="speeds")
    speed_ax.legend(fontsize="small")
    figure.suptitle("Fig. 11: theta_T on the target manifold; speeds")
    figure.savefig(path, dpi=90)
    return path


def _plot_fig12(result: Result, path: Path) -> Path:
    figure = Figure(figsize=(15, 4.5), layout="constrained")
    paths_ax, speed_ax, joints_ax = figure.subplots(1, 3)
    time = np.arange(result["fig12/speed"].shape[1]) * float(result["step_duration"])
    for k, gamma in enumerate(result["gammas"]):
        hand = 100 * result["fig12/hand"][k]
        paths_ax.plot(hand[:, 1], hand[:, 0], label=f"gamma = {gamma:g}")
        speed_ax.plot(time, result["fig12/speed"][k])
    paths_ax.plot(100 * result["line_end"][1], 100 * result["line_end"][0], "ko", fillstyle="none")
    paths_ax.set(xlabel="y [cm]", ylabel="x (forward) [cm]", aspect="equal", title="hand paths")
    paths_ax.legend(fontsize="small")
    speed_ax.set(xlabel="time [s]", ylabel="hand speed [m/s]", title="speed profiles")
    _joint_angles(joints_ax, result["fig12/theta"][-1], float(result["step_duration"]))
    joints_ax.set_title(f"joint angles, gamma = {result['gammas'][-1]:g}")
    figure.savefig(path, dpi=90)
    return path


register(HBFig10to12())
