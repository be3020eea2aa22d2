"""Nori & Frezza 2005, section 5.2 (Prop. 6, eq. (30); Appendix D, eqs. (62)-(63)):
one set of n + 2 time-scaled primitives reaches a target in any movement time T / alpha.

The Table 1 arm reaches joint-space targets from rest with the SAME six primitives
phi^k (n = 4, K = n + 2) for several alpha: only the combinators lambda(x_f, alpha) of
Appendix D's matrix equation change, and the primitives are evaluated at the scaled
time alpha t, u = M(q) sum_k lambda_k phi^k(x0, x, alpha t) + C qd + N (eqs. (28), (63)).
Note 9 says the same holds for the task-oriented primitives of section 6.1.2 (the
input-output linearized arm is a double integrator too); this experiment runs the
joint-space (section 5.1) version only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ...control.optimal.lq import MinimumJerk, integrator_chain, minimum_energy
from ...control.primitives.time_scaling import (
    TimeScaledController,
    TimeScaledPrimitives,
    combinator_rhs,
    time_scaled_combinator_matrix,
)
from ...plants import Chain
from ...sim import Task, simulate_batch, stack_tasks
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
from ..reach_checks import finite_check

FAMILIES = ("minimum_energy", "minimum_jerk")
FAMILY_LABELS = {"minimum_energy": "minimum energy", "minimum_jerk": "minimum jerk"}
ROUND_OFF = 1e-9  # rad: what "coincide" and "exact" allow (double round-off over 1000 steps)
ALGEBRA = 1e-12  # residual of Appendix D's matrix equation
EXPONENT_TOLERANCE = 0.01
SEED_CLAIM = (
    "The coefficients lambda_k depend on the desired task and on the desired execution "
    "time. Conversely, motion primitives are almost invariant to these quantities, except "
    "for the necessary time scaling. (after Prop. 6)"
)
SEED_SCALING = (
    "Appendix D: an execution alpha-times faster can be obtained with an alpha-times "
    "faster input scaled by alpha^2 (the input v of the linearized arm (29))"
)


def primitives_for(family: str, T: float) -> TimeScaledPrimitives:
    """Appendix D's n + 2 = 6 feedforward primitives on the arm's double integrator (29)
    (scales 1, 1, 1, 1, 1, 2; points e_1 .. e_4, 0, 0) built on minimum-energy (Q = 0,
    R = I, eq. (11)) or minimum-jerk gains H1, H2 (eq. (22)) over [0, T]."""
    if family == "minimum_energy":
        return TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 2), T))
    if family == "minimum_jerk":
        return TimeScaledPrimitives(MinimumJerk(2, T))
    raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")


@dataclass(frozen=True)
class NFTimescale(Experiment):
    """Rest-to-rest joint-space reaches of the Table 1 arm in T / alpha with one fixed
    set of time-scaled primitives (Nori & Frezza 2005, section 5.2, Appendix D).

    The arm (`plants.get("nori_frezza_arm")`, horizontal plane, N = 0) starts at rest
    at q0 = (pi/4, pi/2) rad and reaches, at rest, q_f = q0 + d for the three
    `displacements` d (rad; the seed gives no targets: 0.3-0.6 rad per joint, elbow
    between 1.2 and 2.2 rad). T = 1 s (the seed gives none), so the movement times
    T / alpha for alpha = 0.5, 1, 1.7, 3 are 2, 1, 0.59 and 0.33 s: slow to fast human
    reaches. Both families (`primitives_for`) in the default run, minimum jerk alone
    with `quick` (each (family, alpha) compiles its own rollout). Full: the default's
    families, targets and alphas, because the seed states none and the reaches are
    deterministic: no statistic grows with more of them.

    Controller: `TimeScaledController(model, primitives, alpha)`, one primitives
    object per family shared by every alpha; `controller_model` None means the plant
    itself (an exact model). Rollouts: `simulate_batch`, RK4 with the control held over
    each step, `steps` = 1000 steps per movement whatever alpha (dt = T / (alpha
    steps)), so sample k is the normalized time tau = k / steps for every alpha.

    Bounds. The held control delays v by dt / 2, a first-order error; in normalized
    time it is the same for every alpha. For a rest-to-rest minimum-energy reach
    (v(0) = 6 d / T^2) it leaves |q(T / alpha) - q_f| ~ 3 |d| / steps and
    |qd(T / alpha)| ~ 6 alpha |d| / (steps T) (minimum jerk, v(0) = 0, less); the
    invariants allow twice these estimates. With the arm's N = 0, C(q, qd) qd is
    quadratic in qd, so the held-control rollouts are themselves exactly
    time-scaled: q_alpha(tau T / alpha) = q_1(tau T) and u_alpha = alpha^2 u_1 to
    round-off (with gravity or friction only up to the first-order error).
    """

    id: ClassVar[str] = "nf-timescale"
    title: ClassVar[str] = (
        "Nori-Frezza section 5.2: one set of time-scaled primitives reaches in T / alpha"
    )
    seed: ClassVar[str] = (
        "nori-frezza-2005-motion-primitives, section 5.2, Prop. 6, eq. (30), Appendix D"
    )
    description: ClassVar[str] = (
        "Section 5.2 (Prop. 6, eq. (30)) and Appendix D (eqs. (62)-(63)): one set of n + "
        "2 joint-space primitives reaches a target in any movement time T / alpha, only "
        "the combinators changing with alpha. It checks that the arm reaches at T / "
        "alpha, that the trajectories coincide in normalized time and that the torque "
        "grows as alpha^2."
    )

    q0: tuple[float, float] = (np.pi / 4, np.pi / 2)
    displacements: tuple[tuple[float, float], ...] = ((0.5, -0.4), (-0.3, 0.5), (0.4, 0.6))
    alphas: tuple[float, ...] = (0.5, 1.0, 1.7, 3.0)
    movement_time: float = 1.0
    steps: int = 1000
    controller_model: Chain | None = None

    def families(self, size: str) -> tuple[str, ...]:
        """The primitive families run at `size` (one of `SIZES`): both, or minimum jerk
        alone when quick."""
        return by_size(size, quick=("minimum_jerk",), default=FAMILIES, full=FAMILIES)

    def counts(self, size: str) -> dict[str, int]:
        """The number of primitive families run at `size`."""
        return {"families": len(self.families(size))}

    def work(self, size: str) -> float:
        """Rollout steps: families x alphas x targets x steps."""
        batch = len(self.alphas) * len(self.displacements) * self.steps
        return float(self.counts(size)["families"] * batch)

    def run(self, config: ExperimentConfig) -> Result:
        """Simulate every (family, alpha) reach batch; seconds per rollout compile."""
        if 1.0 not in self.alphas:
            raise ValueError(f"alphas must include 1 (the reference), got {self.alphas}")
        arm = plants.get("nori_frezza_arm")
        model = arm if self.controller_model is None else self.controller_model
        T, steps = self.movement_time, self.steps
        q0 = np.asarray(self.q0, dtype=float)
        x0 = np.concatenate([q0, np.zeros(2)])
        targets = q0 + np.asarray(self.displacements, dtype=float)  # (B, 2)
        goals = np.concatenate([targets, np.zeros_like(targets)], axis=1)  # x_f (B, 4)
        alphas = np.asarray(self.alphas, dtype=float)
        alpha_grid = np.linspace(0.25, 3.5, 66)
        tau = np.linspace(0.0, 1.0, steps + 1)
        families = self.families(config.size)
        result: Result = {
            "alphas": alphas,
            "alpha_grid": alpha_grid,
            "tau": tau,
            "q0": q0,
            "targets": targets,
            "movement_time": np.asarray(T),
            "steps": np.asarray(steps),
            "families": np.array(families),
            "movement_times": T / alphas,
            "times": tau[None, :] * (T / alphas)[:, None],
        }
        for family in families:
            prims = primitives_for(family, T)
            result.update(
                {
                    f"{family}/{k}": v
                    for k, v in self._family(arm, model, prims, x0, targets, goals, alphas).items()
                }
            )
        first = primitives_for(families[0], T)
        result["scales"] = np.asarray(first.scales)
        result["convergence_points"] = np.asarray(first.convergence_points)
        combinators = jax.vmap(first.combinators, in_axes=(None, 0))
        result["lambda_grid"] = np.asarray(combinators(jnp.asarray(goals[0]), alpha_grid))
        return result

    def _family(self, arm, model, prims, x0, targets, goals, alphas) -> Result:
        """One family: the batch of reaches for every alpha and what the checks need."""
        T, steps = self.movement_time, self.steps
        batch = len(targets)
        s_grid = jnp.linspace(0.0, T, 11)
        states, controls, lambdas, residuals, values, shared = [], [], [], [], [], []
        matrix = time_scaled_combinator_matrix(prims.scales, prims.convergence_points)
        for alpha in alphas:
            controller = TimeScaledController(model, prims, alpha)
            shared.append(controller.primitives is prims)
            task = stack_tasks([Task.reach(q, T / alpha, space="joint") for q in targets])
            trajectory = simulate_batch(
                arm, controller, np.tile(x0, (batch, 1)), task, T / alpha / steps, steps
            )
            states.append(np.asarray(trajectory.states))
            controls.append(np.asarray(trajectory.controls))
            lam = np.asarray(jax.vmap(controller.combinators)(jnp.asarray(targets)))
            lambdas.append(lam)
            rhs = jax.vmap(combinator_rhs, in_axes=(0, None))(jnp.asarray(goals), alpha)
            residuals.append(float(np.abs(lam @ np.asarray(matrix).T - np.asarray(rhs)).max()))
            # phi^k(x0, x0, s) of this controller's primitives on a normalized-time grid.
            phi = jax.vmap(lambda s, c=controller: c.primitives.primitives(x0, x0, s))(s_grid)
            values.append(np.asarray(phi))
        states, controls = np.stack(states), np.stack(controls)  # (A, B, steps (+1), .)
        lambdas, values = np.stack(lambdas), np.stack(values)
        reference = list(alphas).index(1.0)
        q, qd = states[..., :2], states[..., 2:]
        scales = np.asarray(prims.scales)
        speed = np.abs(qd).max(axis=(-2, -1))  # (A, B) peak joint speed [rad/s]
        peak_torque = np.abs(controls).max(axis=(1, 2, 3))  # (A,)
        exponent = np.polyfit(np.log(alphas), np.log(peak_torque), 1)[0]
        torque_scaled = controls / alphas[:, None, None, None] ** 2
        return {
            "states": states,
            "controls": controls,
            "finite": np.isfinite(states).all(axis=(-2, -1)),
            "joint_error": np.abs(q[:, :, -1] - targets[None]).max(axis=-1),  # (A, B)
            "velocity_error": np.abs(qd[:, :, -1]).max(axis=-1),  # (A, B)
            "normalized_deviation": np.abs(q - q[reference]).max(axis=(1, 2, 3)),  # (A,)
            "normalized_velocity_deviation": np.abs(
                qd / alphas[:, None, None, None] - qd[reference]
            ).max(axis=(1, 2, 3)),
            "lambdas": lambdas,
            "lambda_sum": lambdas.sum(axis=-1),
            "lambda_alpha_sum": lambdas @ scales,
            "lambda_alpha2_sum": lambdas @ scales**2,
            "matrix_residual": np.asarray(residuals),
            "primitive_values": values,
            "primitive_difference": np.abs(values - values[reference]).max(axis=(1, 2, 3)),
            "shared_primitives": np.asarray(shared),
            "peak_speed": speed,
            "peak_torque": peak_torque,
            "torque_exponent": np.asarray(exponent),
            "torque_scaling_deviation": np.abs(torque_scaled - torque_scaled[reference]).max(
                axis=(1, 2, 3)
            )
            / np.abs(controls[reference]).max(),
        }

    def _bounds(self, result: Result) -> tuple[float, float]:
        """Twice the zero-order-hold estimates: |q - q_f| [rad], |qd| / alpha [rad/s]."""
        d = float(np.abs(np.asarray(self.displacements)).max())
        steps, T = int(result["steps"]), float(result["movement_time"])
        return 2 * 3 * d / steps, 2 * 6 * d / (steps * T)

    def checks(self, result: Result) -> list[Check]:
        """Invariants: endpoints at T / alpha, normalized-time coincidence, Appendix D's
        matrix equation and its first rows, the same primitives for every alpha, exact
        alpha^2 torque scaling, finite states. Seed: the sentence after Prop. 6 and the
        alpha^2 scaling, beside the measured torque exponent."""
        families = [str(f) for f in result["families"]]
        alphas = result["alphas"]
        q_bound, v_bound = self._bounds(result)
        checks: list[Check] = []
        for family in families:
            label = FAMILY_LABELS[family]
            joint = float(result[f"{family}/joint_error"].max())
            velocity = float((result[f"{family}/velocity_error"] / alphas[:, None]).max())
            normalized = float(
                max(
                    result[f"{family}/normalized_deviation"].max(),
                    result[f"{family}/normalized_velocity_deviation"].max(),
                )
            )
            checks += [
                invariant(
                    f"{label}: joint error at T/alpha [rad]",
                    "max |q(T/alpha) - q_f| over targets and alpha below twice the "
                    "zero-order-hold estimate 3 |d| / steps",
                    joint,
                    "<=",
                    q_bound,
                ),
                invariant(
                    f"{label}: velocity error at T/alpha / alpha [rad/s]",
                    "max |qd(T/alpha)| / alpha below twice the zero-order-hold estimate "
                    "6 |d| / (steps T)",
                    velocity,
                    "<=",
                    v_bound,
                ),
                invariant(
                    f"{label}: normalized-time trajectories coincide [rad]",
                    "max |q_alpha(tau T/alpha) - q_1(tau T)| and |qd_alpha / alpha - qd_1| "
                    "over tau, targets and alpha",
                    normalized,
                    "<=",
                    ROUND_OFF,
                ),
                invariant(
                    f"{label}: torque scales as alpha^2",
                    "max |u_alpha(tau) / alpha^2 - u_1(tau)| / max |u_1| (N = 0: C qd is "
                    "quadratic in qd = alpha qd_1)",
                    float(result[f"{family}/torque_scaling_deviation"].max()),
                    "<=",
                    ROUND_OFF,
                ),
            ]
        key = families[0]
        residual = float(max(result[f"{f}/matrix_residual"].max() for f in families))
        rows = float(
            max(
                max(
                    np.abs(result[f"{f}/lambda_alpha2_sum"] - alphas[:, None] ** 2).max(),
                    np.abs(result[f"{f}/lambda_alpha_sum"] - alphas[:, None]).max(),
                )
                for f in families
            )
        )
        sums = result[f"{key}/lambda_sum"][:, 0]
        difference = float(max(result[f"{f}/primitive_difference"].max() for f in families))
        shared = np.concatenate([result[f"{f}/shared_primitives"] for f in families])
        finite = np.stack([result[f"{f}/finite"] for f in families])
        sum_text = ", ".join(f"{s:.3f}" for s in sums)
        alpha_text = ", ".join(f"{a:g}" for a in alphas)
        checks += [
            invariant(
                "combinators solve Appendix D's matrix equation",
                "max |Lambda lambda - [alpha^2; alpha; alpha^2 q_f; alpha qd_f]|",
                residual,
                "<=",
                ALGEBRA,
            ),
            invariant(
                "sum_k lambda_k alpha_k^2 = alpha^2, sum_k lambda_k alpha_k = alpha",
                "the first two rows of the matrix equation (not sum_k lambda_k = 1)",
                rows,
                "<=",
                ALGEBRA,
                note=f"sum_k lambda_k = {sum_text} for alpha = {alpha_text}: alpha (3 - alpha) "
                "/ 2 for the seed's scales (1, ..., 1, 2), one only at alpha = 1 and 2; the "
                "torque is therefore formed as M v + C qd + N (eq. (28)), i.e. with "
                "Appendix D's extra primitive C qd + N weighted 1 - sum_k lambda_k.",
            ),
            count_check(
                "invariant",
                "one primitives object for every alpha",
                "every alpha's controller holds the family's one primitives object (count of "
                "those that do)",
                shared,
            ),
            invariant(
                "the same primitives for every alpha",
                "phi^k of every alpha's controller on a normalized-time grid equal "
                "alpha = 1's (max difference)",
                difference,
                "<=",
                0.0,
            ),
            finite_check(finite),
        ]
        normalized = max(result[f"{f}/normalized_deviation"].max() for f in families)
        spread = np.ptp(result[f"{key}/lambdas"][:, 0], axis=0).max()
        checks.append(
            seed(
                "primitives invariant except for the time scaling (after Prop. 6)",
                SEED_CLAIM,
                difference,
                "<=",
                0.0,
                note="largest difference between the phi^k of any alpha and alpha = 1's on a "
                f"normalized-time grid; the lambda_k of one target vary by up to {spread:.3g} "
                f"across alpha; normalized-time joint paths differ by {normalized:.1g} rad "
                "(the invariants 'normalized-time trajectories coincide'). Reproduced, and "
                "exactly rather than 'almost': the primitives are one "
                "object and only their argument is scaled (phi^k(alpha t)); everything "
                "that depends on the task and on alpha is in lambda(x_f, alpha).",
            )
        )
        exponents = {f: float(result[f"{f}/torque_exponent"]) for f in families}
        worst = max(exponents.values(), key=lambda p: abs(p - 2))
        text = ", ".join(f"{FAMILY_LABELS[f]} {p:.6f}" for f, p in exponents.items())
        checks.append(
            seed(
                "torque grows as alpha^2",
                SEED_SCALING,
                worst,
                "==",
                EXPONENT_TOLERANCE,
                expected=2.0,
                note="peak-torque exponent (fit of log max |u| on log alpha) of the family "
                f"farthest from 2: {text}. The seed states the alpha^2 scaling for v; for the "
                "torque u = M v + C qd + N it holds exactly here too: the Coriolis and "
                "centripetal torque C(q, qd) qd is quadratic in qd = alpha qd_1, so it scales "
                "as alpha^2 like M v, and this arm has N = 0 (Table 2). Gravity (alpha^0) or joint "
                "friction (alpha^1) would make the exponent differ from 2.",
            )
        )
        return checks

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Per family: joint angles vs time and vs normalized time, torques vs time and
        u / alpha^2 vs normalized time (first target); lambda_k(alpha) and their sums."""
        families = [str(f) for f in result["families"]]
        alphas, tau = result["alphas"], result["tau"]
        figure = Figure(figsize=(20, 4 + 3.5 * len(families)), layout="constrained")
        left, right = figure.subfigures(1, 2, width_ratios=[4, 1.3])
        axes = np.atleast_2d(left.subplots(len(families), 4, squeeze=False))
        for row, family in zip(axes, families, strict=True):
            label = FAMILY_LABELS[family]
            states, controls = result[f"{family}/states"], result[f"{family}/controls"]
            for i, alpha in enumerate(alphas):
                color = f"C{i}"
                times = result["times"][i]
                for j, style in enumerate(("-", "--")):
                    angle = np.rad2deg(states[i, 0, :, j])
                    torque = controls[i, 0, :, j]
                    name = f"alpha = {alpha:g}" if j == 0 else None
                    row[0].plot(times, angle, style, color=color, label=name)
                    row[1].plot(tau, angle, style, color=color, lw=3 - 0.6 * i, label=name)
                    row[2].plot(times[:-1], torque, style, color=color, label=name)
                    row[3].plot(tau[:-1], torque / alpha**2, style, color=color, lw=3 - 0.6 * i)
            row[0].set(xlabel="time [s]", ylabel="joint angle [deg]")
            row[0].set_title(f"{label}: q (— shoulder, -- elbow)")
            row[1].set(xlabel="normalized time tau = alpha t / T", ylabel="joint angle [deg]")
            row[1].set_title(f"{label}: q vs normalized time")
            row[2].set(xlabel="time [s]", ylabel="torque [N m]")
            row[2].set_title(f"{label}: torques")
            row[3].set(xlabel="normalized time tau", ylabel="torque / alpha² [N m]")
            row[3].set_title(f"{label}: u / alpha² vs tau")
            row[0].legend(fontsize="small")
        top, bottom = right.subplots(2, 1)
        grid, lam = result["alpha_grid"], result["lambda_grid"]
        scales = result["scales"]
        for k in range(lam.shape[1]):
            top.plot(grid, lam[:, k], label=f"lambda_{k + 1} (alpha_k = {scales[k]:g})")
        for alpha in alphas:
            top.axvline(alpha, color="0.8", lw=0.8)
        top.set(xlabel="alpha", ylabel="lambda_k", title="combinators of the first target")
        top.legend(fontsize="x-small")
        bottom.plot(grid, lam.sum(axis=1), label="sum lambda_k")
        bottom.plot(grid, lam @ scales, "--", label="sum lambda_k alpha_k (= alpha)")
        bottom.plot(grid, lam @ scales**2, ":", label="sum lambda_k alpha_k² (= alpha²)")
        bottom.axhline(1.0, color="0.7", lw=0.8)
        bottom.set(xlabel="alpha", title="sums of the combinators")
        bottom.legend(fontsize="x-small")
        figure.suptitle(self.title)
        path = Path(folder) / "timescale.png"
        figure.savefig(path, dpi=90)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per family and alpha: movement time, endpoint errors, peaks, sum of lambda."""
        alphas = result["alphas"]
        tables = {}
        for family in [str(f) for f in result["families"]]:
            tables[f"{FAMILY_LABELS[family]} reaches"] = {
                "alpha": alphas,
                "T / alpha [s]": result["movement_times"],
                "joint error [mrad]": 1e3 * result[f"{family}/joint_error"].max(axis=1),
                "velocity error [mrad/s]": 1e3 * result[f"{family}/velocity_error"].max(axis=1),
                "peak torque [N m]": result[f"{family}/peak_torque"],
                "peak torque / alpha^2": result[f"{family}/peak_torque"] / alphas**2,
                "peak joint speed / alpha [rad/s]": result[f"{family}/peak_speed"].max(axis=1)
                / alphas,
                "sum lambda_k (target 1)": result[f"{family}/lambda_sum"][:, 0],
            }
        return tables


register(NFTimescale())
