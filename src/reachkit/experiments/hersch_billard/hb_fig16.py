"""Hersch & Billard 2008, section 5.5 and Fig. 16: a transient external force on the arm.

The kinematic multi-referential controller (eqs. 19-28) is the outer level of a
torque-level cascade on the rigid-body model of the 4-DOF arm, as on the robot
(section 4): `MultirefPlanner` (20 Hz commands of 7 controller steps, feedback from
the measured state) -> `LinearInterpolation` to a 1 kHz position stream ->
`JointPDTracker` with gravity compensation, simulated by RK4 at dt = 1 ms. A force
pulse at the hand pushes the arm off its path; the measured state enters the
controller at the next command, which re-plans from it.

Tracker. `JointPDTracker` rather than computed torque: it is the robot's own position
loop (section 4) and needs no inverse dynamics in the loop; M(q) of `hoap2_arm` is
regular only through the armature (`hoap2_arm(armature=...)`), and computed torque
would cancel the very inertia the force acts on. Gains per joint from M(q0)'s
diagonal for a closed-loop natural frequency omega and damping zeta
(`reachkit.control.baselines.pd.inertia_scaled_gains`): kp_i = M_ii omega^2,
kd_i = 2 zeta omega M_ii. With exact gravity compensation its
steady-state error at rest is zero. RK4 stability at dt: with M frozen at each
visited configuration (bias forces are quadratic in qd and gravity is compensated
exactly) the loop is x' = A x, A = [[0, I], [-M^-1 Kp, -M^-1 Kd]]; RK4 damps every
mode iff |R(lambda dt)| < 1, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, for every
eigenvalue lambda of A.

Comparison on the same perturbation (same force, time, start and target): the
Moore-Penrose resolved-rate law (`ResolvedRate`) in the same cascade, and the
Nori-Frezza task-oriented primitives (eqs. 33-36, `TaskPrimitiveController`) on the
same arm: 2p + 1 = 7 minimum-energy primitives of the hand's double integrator with a
constant PD feedback G of the same omega, zeta (eq. 26), a torque-level controller of
their own (input-output linearization, eq. 34), so no cascade. The primitives are
defined on [0, T] only (beyond T they mean nothing, `chain_primitives.py`), so their
movement time T is the whole simulated horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ...analysis.reach_metrics import time_to_reach
from ...control.baselines.pd import JointPDTracker, inertia_scaled_gains
from ...control.baselines.resolved_rate import ResolvedRate
from ...control.compose import Cascade, LinearInterpolation, MultiRate
from ...control.multiref.controller import MultiReferential
from ...control.multiref.planner import MultirefPlanner
from ...control.multiref.target_manifold import analytic_manifold
from ...control.primitives.primitive_set import ConstantGain
from ...control.primitives.task_primitives import (
    TaskPrimitiveController,
    task_primitive_set,
    workspace_convergence_points,
)
from ...plants import Chain
from ...sim import ForcePulse, simulate
from ...task import Task
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    by_size,
    invariant,
    register,
    seed,
)
from ..reach_checks import ENDPOINT_TOLERANCE, finite_check
from . import SEED_LENGTH_UNIT

CONTROLLERS = ("multiref", "resolved_rate", "primitives")
LABELS = {
    "multiref": "multi-referential",
    "resolved_rate": "resolved rate",
    "primitives": "Nori-Frezza primitives",
}
JOINTS = ("SFE", "SAA", "SHR", "EB")
VISIBLE_DEVIATION = 5e-3  # m: five times the reach tolerance
SEED_CLAIM = (
    "due the attractor nature of the system, this perturbation is handled on-line in an "
    "appropriate manner. The system smoothly adapts its trajectory to reach the target. "
    "(section 5.5, Fig. 16)"
)


def rk4_amplification(arm: Chain, q, kp, kd, dt: float) -> jax.Array:
    """max |R(lambda dt)| over the eigenvalues lambda of the frozen PD loop at q (n,)
    (module docstring); < 1: RK4 at dt damps every mode."""
    n = arm.nq
    gain = jnp.linalg.solve(arm.mass_matrix(q), jnp.concatenate([jnp.diag(kp), jnp.diag(kd)], 1))
    A = jnp.block([[jnp.zeros((n, n)), jnp.eye(n)], [-gain]])
    z = jnp.linalg.eigvals(A) * dt
    return jnp.max(jnp.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24))


@partial(jax.jit, static_argnums=5)
def _rollout(arm, controller, x0, task, pulse, steps, dt):
    """One RK4 rollout of `steps` steps of dt [s] with the force pulse (its force may be 0)."""
    return simulate(arm, controller, x0, task, dt, steps, force_pulse=pulse)


@dataclass(frozen=True)
class HBFig16(Experiment):
    """A reach of `hoap2_arm(armature)` from rest at `theta0` [deg] to `target` [m], pushed
    by `force` [N] at the hand during [`start`, `start` + `duration`) s (Fig. 16; the seed
    gives no values: ours are a 1 N push, about 2.5 times the arm's weight of 0.39 kg
    times g, for 0.1 s early in the reach), simulated for `horizon` s at `dt`.

    Inertial parameters (hoap2_arm's docstring, shared/reference/hoap2_arm.md): upper arm
    0.218 kg, centre 0.068 m along the 0.101 m link; forearm 0.168 kg, centre 0.046 m
    along the 0.100 m link, both uniform solid cylinders of 0.02 m radius (our choice:
    the public simulator model gives masses and centres only); the massless shoulder
    links get a rotor `armature` [kg m^2] on SFE and SAA (our choice, of the order of the
    links' own joint inertias; it makes M(q) regular at SAA = -90 deg). Gravity
    -9.81 m/s^2 along z.

    Tracker gains: omega = `omega` rad/s, zeta = 1 on M(theta0)'s diagonal
    (`inertia_scaled_gains`). Reach criterion: |x - x_T| <= 1 mm; the tracker's steady-state
    error at rest is zero (exact gravity compensation), so what is left at the end is
    the controllers' own convergence. Quick: the multi-referential cascade alone
    (each controller compiles its own rollout); default and full: all three.
    """

    id: ClassVar[str] = "hb-fig16"
    title: ClassVar[str] = "Hersch-Billard Fig. 16: a transient external force on the arm"
    seed: ClassVar[str] = "hersch-billard-2008-multireferential-reaching, section 5.5, Fig. 16"
    description: ClassVar[str] = (
        "Section 5.5, Fig. 16: the multi-referential controller (eqs. 19-28) cascaded at "
        "20 Hz into a 1 kHz joint PD tracker on the rigid-body HOAP-2 arm (masses 0.218 "
        "and 0.168 kg, centres 0.068 and 0.046 m along the 0.101 and 0.100 m links, from "
        "the public simulator model; cylinder inertias and a 2e-4 kg m^2 shoulder rotor "
        "are ours), pushed by a 1 N force pulse at the hand for 0.1 s. It checks that the "
        "force visibly deflects the hand and that the arm recovers and reaches, and "
        "compares endpoint error and time to reach with resolved-rate control in the same "
        "cascade and with Nori-Frezza task primitives on the same arm and perturbation."
    )

    theta0: tuple[float, ...] = (20.0, -60.0, 0.0, -60.0)
    target: tuple[float, float, float] = (0.12, 0.0, -0.05)
    force: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start: float = 0.4
    duration: float = 0.1
    horizon: float = 3.0
    dt: float = 1e-3
    armature: float = 2e-4
    omega: float = 40.0
    zeta: float = 1.0

    def controllers(self, size: str) -> tuple[str, ...]:
        """The controllers run at `size`: the multi-referential one alone when quick."""
        return by_size(size, quick=CONTROLLERS[:1], default=CONTROLLERS, full=CONTROLLERS)

    def work(self, size: str) -> float:
        """Rollouts (2 per controller) times steps."""
        return 2.0 * len(self.controllers(size)) * round(self.horizon / self.dt)

    def arm(self) -> Chain:
        return plants.get("hoap2_arm", armature=self.armature)

    def controller(self, name: str, arm: Chain, theta0: np.ndarray):
        """The controller `name` (one of `CONTROLLERS`) on `arm` from theta0 [rad]."""
        if name == "primitives":
            hand0 = np.asarray(arm.fk(jnp.asarray(theta0)))
            centre = (hand0 + np.asarray(self.target)) / 2
            points = workspace_convergence_points(centre, 0.05, 0.2)
            w, z = self.omega, self.zeta
            gain = np.hstack([-(w**2) * np.eye(3), -2 * z * w * np.eye(3)])
            primitives = task_primitive_set(
                3, self.horizon, convergence_points=points, feedback=ConstantGain(gain)
            )
            return TaskPrimitiveController(arm, primitives, null_damping=2 * self.zeta * w)
        outer = {
            "multiref": MultiReferential(analytic_manifold(arm), length_unit=SEED_LENGTH_UNIT),
            "resolved_rate": ResolvedRate(arm),
        }[name]
        kp, kd = inertia_scaled_gains(arm, theta0, self.omega, self.zeta)
        return Cascade(
            MultiRate(MultirefPlanner(outer, feedback=True), every=round(0.05 / self.dt)),
            LinearInterpolation(JointPDTracker(arm, kp, kd)),
        )

    def run(self, config: ExperimentConfig) -> Result:
        """Each controller nominal (zero force) and perturbed, one compile each."""
        arm = self.arm()
        theta0 = np.deg2rad(np.asarray(self.theta0, dtype=float))
        target = np.asarray(self.target, dtype=float)
        x0 = jnp.concatenate([jnp.asarray(theta0), jnp.zeros(arm.nq)])
        task = Task.reach(target, self.horizon)
        steps = round(self.horizon / self.dt)
        kp, kd = inertia_scaled_gains(arm, theta0, self.omega, self.zeta)
        names = self.controllers(config.size)
        result: Result = {
            "controllers": np.array(names),
            "theta0": theta0,
            "target": target,
            "force": np.asarray(self.force, dtype=float),
            "start": np.asarray(self.start),
            "duration": np.asarray(self.duration),
            "dt": np.asarray(self.dt),
            "kp": np.asarray(kp),
            "kd": np.asarray(kd),
        }
        amplification = jax.jit(jax.vmap(rk4_amplification, in_axes=(None, 0, None, None, None)))
        for name in names:
            controller = self.controller(name, arm, theta0)
            for label, force in (("nominal", np.zeros(3)), ("perturbed", result["force"])):
                pulse = ForcePulse(jnp.asarray(force), self.start, self.duration)
                trajectory = _rollout(arm, controller, x0, task, pulse, steps, self.dt)
                states, outputs = np.asarray(trajectory.states), np.asarray(trajectory.outputs)
                key = f"{name}/{label}"
                result[f"{key}/states"] = states
                result[f"{key}/hand"] = outputs
                result[f"{key}/finite"] = np.asarray(trajectory.finite)
                finite = bool(np.isfinite(outputs).all())
                result[f"{key}/endpoint_error"] = np.asarray(np.linalg.norm(outputs[-1] - target))
                result[f"{key}/time_to_reach"] = np.asarray(
                    time_to_reach(outputs, target, self.dt, ENDPOINT_TOLERANCE)
                    if finite
                    else np.inf
                )
                if name != "primitives":
                    q = jnp.asarray(states[:: round(0.05 / self.dt), : arm.nq])
                    result[f"{key}/rk4"] = np.asarray(amplification(arm, q, kp, kd, self.dt))
            result[f"{name}/deviation"] = np.linalg.norm(
                result[f"{name}/perturbed/hand"] - result[f"{name}/nominal/hand"], axis=1
            )
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants: finite rollouts, RK4 stability of the PD loop, the force visible,
        the perturbed multi-referential arm reaching. Seed: the arm smoothly adapts and
        reaches."""
        names = [str(n) for n in result["controllers"]]
        cascades = [n for n in names if n != "primitives"]
        flags = [result[f"{n}/{c}/finite"] for n in names for c in ("nominal", "perturbed")]
        rk4 = max(float(result[f"{n}/{c}/rk4"].max()) for n in cascades for c in ("nominal",
                  "perturbed"))  # fmt: skip
        deviation = float(result["multiref/deviation"].max())
        error_mm = 1e3 * float(result["multiref/perturbed/endpoint_error"])
        reach = float(result["multiref/perturbed/time_to_reach"])
        nominal = float(result["multiref/nominal/time_to_reach"])
        return [
            finite_check(np.concatenate(flags), "every state of every rollout is finite"),
            invariant(
                "RK4 amplification of the PD loop",
                "max over visited configurations and modes of |R(lambda dt)| < 1 (RK4 damps "
                "the frozen-M PD loop at dt = 1 ms)",
                rk4,
                "<=",
                1.0 - 1e-12,
            ),
            invariant(
                "deviation caused by the force [mm]",
                "max |x_perturbed(t) - x_nominal(t)| of the multi-referential arm >= 5 mm (five "
                "times the reach tolerance: the force is felt)",
                1e3 * deviation,
                ">=",
                1e3 * VISIBLE_DEVIATION,
            ),
            invariant(
                "perturbed multi-referential endpoint error [mm]",
                "|x(horizon) - x_T| <= 1 mm after the push (the tracker's steady-state error "
                "at rest is zero)",
                error_mm,
                "<=",
                1e3 * ENDPOINT_TOLERANCE,
            ),
            seed(
                "the arm smoothly adapts and reaches",
                SEED_CLAIM,
                reach,
                "<=",
                float(self.horizon),
                note=f"time [s] after which the pushed arm stays within 1 mm of the target "
                f"(unpushed: {nominal:.3g} s); the push deflects the hand by up to "
                f"{1e3 * deviation:.3g} mm and the controller re-plans from the measured "
                "state at the next 20 Hz command, with no reset or switch.",
            ),
        ]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per controller: endpoint error and time to reach, nominal and pushed."""
        names = [str(n) for n in result["controllers"]]

        def column(key, scale=1.0):
            return np.array([scale * float(result[f"{n}/{key}"]) for n in names])

        return {
            "same push, three controllers": {
                "controller": np.array([LABELS[n] for n in names]),
                "endpoint error [mm]": column("nominal/endpoint_error", 1e3),
                "pushed endpoint error [mm]": column("perturbed/endpoint_error", 1e3),
                "time to reach [s]": column("nominal/time_to_reach"),
                "pushed time to reach [s]": column("perturbed/time_to_reach"),
                "max deviation [mm]": np.array(
                    [1e3 * float(result[f"{n}/deviation"].max()) for n in names]
                ),
            }
        }

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Left: hand paths (x-z) nominal and pushed, a circle where the push starts;
        right: the pushed multi-referential arm's joint angles, a bar at the push."""
        names = [str(n) for n in result["controllers"]]
        dt, start = float(result["dt"]), float(result["start"])
        k = round(start / dt)
        figure = Figure(figsize=(13, 4.8), layout="constrained")
        left, right = figure.subplots(1, 2)
        for i, name in enumerate(names):
            for label, style in (("nominal", ":"), ("perturbed", "-")):
                hand = 1e3 * result[f"{name}/{label}/hand"]
                left.plot(hand[:, 0], hand[:, 2], style, color=f"C{i}",
                          label=f"{LABELS[name]} ({label})")  # fmt: skip
            hand = 1e3 * result[f"{name}/perturbed/hand"]
            left.plot(hand[k, 0], hand[k, 2], "o", mfc="none", mec=f"C{i}", ms=10)
        target = 1e3 * result["target"]
        left.plot(target[0], target[2], "ks", mfc="none", ms=10, label="target")
        left.set(xlabel="x [mm]", ylabel="z [mm]", title="hand paths (o: the push starts)")
        left.set_aspect("equal", adjustable="datalim")
        left.legend(fontsize="small")
        states = result["multiref/perturbed/states"]
        times = dt * np.arange(len(states))
        for n, joint in enumerate(JOINTS):
            right.plot(times, np.rad2deg(states[:, n]), label=joint)
        right.axvline(start, color="0.5", lw=1)
        right.set(xlabel="time [s]", ylabel="joint angle [deg]",
                  title="pushed multi-referential arm")  # fmt: skip
        right.legend()
        figure.suptitle(self.title)
        out = Path(folder) / "fig16.png"
        figure.savefig(out, dpi=90)
        return [out]


register(HBFig16())
