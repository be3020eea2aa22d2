"""Nori & Frezza 2005, section 4.2: feedback on the nominal trajectory makes primitives robust.

Section 4.2 opens with "The solution proposed in section 4.1 is not robust. The
presence of disturbances and errors in the system dynamics may preclude the
achievement of the goal. Robustness can be obtained adding a feedback on the error
between the nominal trajectory z_d and the actual trajectory" (eqs. (24)-(26)), and
Note 7 adds that for point-to-point movements "a time-varying gain is preferable",
obtained from a fixed-final-state LQ problem. This experiment drives the arm of
Table 1 with Table 4's minimum-jerk task primitives (eqs. (36), (41)) in three
variants (feedforward only, Table 4's constant G, Note 7's time-varying gain) under
four conditions (nominal, control-multiplicative noise, a force pulse at the hand,
a 20 % mass mismatch of the controller's model) and measures the endpoint error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from matplotlib.figure import Figure

from ... import plants
from ...control.primitives.error_dynamics import force_terminal_error, zoh_spectral_radius
from ...control.primitives.primitive_set import (
    PrimitiveSet,
    feedforward_primitives,
    table4_primitives,
    terminal_gain,
)
from ...control.primitives.task_primitives import TaskPrimitiveController
from ...plants import Chain
from ...plants.mismatch import scaled_inertia
from ...sim import ForcePulse, Trajectory, simulate_batch
from ...tasks import CentreOut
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
from ..chunks import run_chunks
from ..reach_checks import ENDPOINT_TOLERANCE, finite_check

VARIANTS = ("feedforward", "constant_gain", "terminal_gain")
VARIANT_LABELS = {
    "feedforward": "feedforward only",
    "constant_gain": "Table 4 constant G",
    "terminal_gain": "Note 7 time-varying G(t)",
}
CONDITIONS = ("nominal", "noise", "pulse", "mismatch")
CONDITION_LABELS = {
    "nominal": "nominal",
    "noise": "control noise",
    "pulse": "force pulse",
    "mismatch": "mass mismatch",
}
PERTURBATIONS = CONDITIONS[1:]
#: Endpoint tolerance of the time-varying-gain variant under a perturbation [m]: the
#: same 1 mm as a nominal reach (reach_checks.ENDPOINT_TOLERANCE), a tenth of a
#: fingertip; the gain annihilates the error at T, so a perturbed reach must end as
#: close as an unperturbed one.
PERTURBED_TOLERANCE = ENDPOINT_TOLERANCE
#: Largest relative difference between the simulated endpoint deviation under the
#: pulse and its prediction by the error dynamics (27): the prediction holds the
#: hand's acceleration d = Lambda^-1 F at each step's start, an error first-order in
#: dt (about 1e-3 of d per 1 ms step along these paths), so a few 1e-3; 0.5 %.
ERROR_DYNAMICS_RTOL = 0.005

SECTION42_CLAIM = (
    "The solution proposed in section 4.1 is not robust. The presence of disturbances "
    "and errors in the system dynamics may preclude the achievement of the goal. "
    "Robustness can be obtained adding a feedback on the error between the nominal "
    "trajectory z_d and the actual trajectory (section 4.2, eq. (24))"
)
SECTION8_CLAIM = (
    "we used results in Section 4.1.1 and Section 4.2 to construct a set of robust and "
    "LQ-optimal motion primitives (section 8; Table 4: 'The gain matrix G is chosen as "
    "in (Shadmehr & Mussa-Ivaldi, 1994)')"
)
NOTE7_CLAIM = (
    "while performing point to point movements, one is mainly interested in annihilating "
    "the error at the end of the movement duration (Todorov and Jordan 2002). In these "
    "situations a time-varying gain is preferable (Note 7)"
)


def primitive_sets(T) -> dict[str, PrimitiveSet]:
    """The three variants of Table 4's primitives, keyed as `VARIANTS`."""
    return {
        "feedforward": feedforward_primitives(T),
        "constant_gain": table4_primitives(T),
        "terminal_gain": table4_primitives(T, feedback=terminal_gain(T)),
    }


@dataclass(frozen=True)
class NFRobustness(Experiment):
    """Feedforward-only against feedback motion primitives on the Table 1 arm, under
    control noise, a force pulse and a mass mismatch (Nori & Frezza 2005, sections 4.2,
    6.1.2, 8; Note 7).

    Reaches as in nf-fig2: the arm (`plants.get("nori_frezza_arm")`) starts at rest at
    q0 = (pi/4, pi/2) rad and reaches `n_targets` = 8 targets every 45 degrees on a
    circle of `radius` = 0.12 m around the start in T = 0.5 s; dt = 1 ms, RK4, the
    rollout lasts exactly T. Controller: `TaskPrimitiveController` (eq. (36): the
    input-output linearization of eq. (34) from the controller's model, which uses
    the measured state in every variant) with Table 4's minimum-jerk primitives in
    three variants (`primitive_sets`): feedforward only (G = 0), Table 4's constant
    G, and Note 7's time-varying gain (`terminal_gain`).

    Conditions (the seed gives no perturbation; our choices):
    - nominal: exact model, no perturbation;
    - noise: control-multiplicative noise u (1 + `noise` eps) with `noise` = 0.1,
      eps standard normal per joint and step (simulate's `noise=`), `noise_keys` = 16
      rollouts per target from one PRNG key (`key_seed`): the same noise samples for
      every variant;
    - pulse: a force of `pulse_force` = (3, 0) N at the hand (a fixed direction,
      +x) for `pulse_duration` = 50 ms centred on T/3, its start rounded to the step
      grid (`reachkit.sim.ForcePulse`);
    - mismatch: the plant is Table 1's arm, the controller's model has every link's
      mass, first moment and inertia scaled by `mass_scale` = 1.2 (`scaled_inertia`):
      the model overestimates the arm by 20 %, which acts on the hand as the
      disturbance y'' = v + (1 - 1/1.2) J M^-1 u.
    One `simulate_batch` per (variant, condition); the nominal and mismatch runs carry
    a zero-force pulse so that a variant's three noise-free runs share one compiled
    rollout (the zero force adds exactly nothing). `config.quick` cuts the run to
    `quick_targets` = 4 targets and `quick_keys` = 4 noise keys per target; the full
    run draws `full_keys` = 160 noise keys per target, because the seed gives no noise
    sample and ten times the samples shrink the standard errors of the noise
    condition's mean endpoint errors by sqrt(10) (the targets stay `n_targets`: the
    noise is the sampled quantity). The full run simulates the variants in resumable
    chunks of one variant each (`run_chunks`).

    The endpoint errors of every variant and condition are in the table "endpoint
    error at T" and the checks. Nominally the feedback variants do not coincide with
    the feedforward one (eq. (27)'s eta = 0 is a continuous-time fact): the
    zero-order hold of v leaves z - z_d of order dt, which G feeds back (the checks
    "nominal: ... reaches [mm]" measure each variant's nominal error).

    dt = 1 ms suffices for the time-varying gain, so every variant runs at the same dt
    (the noise is white per step, so its effect depends on dt): `TerminalGain` holds its
    gain over the last 0.01 T = 5 ms, G = -[6 / tau^2, 4 / tau] = -[240000, 800] per axis,
    and asks for steps well below 2.5 ms. Under the zero-order hold the error map of
    that gain (`zoh_error_map`) has spectral radius exactly 1 at dt = 2.5 ms and above
    1 for longer steps; the check "time-varying gain stable at dt" measures it at every
    step of the reach and at the held gain.
    """

    id: ClassVar[str] = "nf-robustness"
    title: ClassVar[str] = (
        "Nori-Frezza 4.2 / Note 7: feedforward vs feedback task primitives under "
        "noise, a force pulse and a 20 % mass mismatch"
    )
    seed: ClassVar[str] = (
        "nori-frezza-2005-motion-primitives, section 4.2 (eqs. (24)-(27), Note 7), "
        "section 6.1.2 (eq. (36)), section 8 (Table 4, eq. (41))"
    )
    description: ClassVar[str] = (
        "Section 4.2 (eqs. (24)-(27)) and Note 7: feedforward primitives are not robust, "
        "feedback on the nominal trajectory makes them so. Table 4's minimum-jerk task "
        "primitives drive the arm of Table 1 feedforward, with Table 4's constant gain G "
        "and with Note 7's time-varying LQ gain, under control noise, a force pulse at "
        "the hand and a 20 % mass mismatch, and the endpoint errors are compared."
    )

    q0: tuple[float, float] = (np.pi / 4, np.pi / 2)
    radius: float = 0.12
    n_targets: int = 8
    movement_time: float = 0.5
    dt: float = 1e-3
    noise: float = 0.1
    noise_keys: int = 16
    key_seed: int = 0
    pulse_force: tuple[float, float] = (3.0, 0.0)
    pulse_duration: float = 0.05
    pulse_center: float = 1 / 3  # fraction of T
    mass_scale: float = 1.2
    quick_targets: int = 4
    quick_keys: int = 4
    full_keys: int = 160

    def __post_init__(self):
        for name in ("radius", "movement_time", "dt", "pulse_duration", "mass_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("n_targets", "noise_keys", "quick_targets", "quick_keys", "full_keys"):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (np.isfinite(self.noise) and self.noise > 0):
            raise ValueError(f"noise must be a positive standard deviation, got {self.noise!r}")
        force = np.asarray(self.pulse_force, dtype=float)
        if force.shape != (2,) or not np.all(np.isfinite(force)) or not np.any(force != 0):
            raise ValueError(
                f"pulse_force must be a finite non-zero hand force (fx, fy) [N], got "
                f"{self.pulse_force!r}"
            )
        if not 0 < self.pulse_center < 1:
            raise ValueError(
                f"pulse_center is a fraction of the movement time in (0, 1), got "
                f"{self.pulse_center!r}"
            )
        half = 0.5 * self.pulse_duration / self.movement_time
        if not (self.pulse_center - half >= 0 and self.pulse_center + half <= 1):
            raise ValueError(
                f"the {self.pulse_duration} s pulse centred on {self.pulse_center:.3g} T "
                f"does not fit in [0, T] with T = {self.movement_time} s"
            )

    def pulse(self) -> ForcePulse:
        """The force pulse: `pulse_force` for `pulse_duration` around `pulse_center` T, its
        start on the step grid (the force, like the control, is sampled at step starts)."""
        start = self.pulse_center * self.movement_time - 0.5 * self.pulse_duration
        start = round(start / self.dt) * self.dt
        return ForcePulse(jnp.asarray(self.pulse_force, jnp.float64), start, self.pulse_duration)

    def counts(self, size: str) -> dict[str, int]:
        """Targets and noise keys per target at `size` (one of `SIZES`)."""
        return {
            "targets": by_size(
                size, quick=self.quick_targets, default=self.n_targets, full=self.n_targets
            ),
            "noise_keys": by_size(
                size, quick=self.quick_keys, default=self.noise_keys, full=self.full_keys
            ),
        }

    def work(self, size: str) -> float:
        """Rollout steps: per variant, three noise-free batches of the targets and the
        noise batch of targets x keys, each `movement_time / dt` steps."""
        counts = self.counts(size)
        rollouts = counts["targets"] * (len(CONDITIONS) - 1 + counts["noise_keys"])
        return float(len(VARIANTS) * rollouts * round(self.movement_time / self.dt))

    def run(self, config: ExperimentConfig) -> Result:
        """Simulate every (variant, condition) in one `simulate_batch` each (the
        variants in resumable chunks when full)."""
        counts = self.counts(config.size)
        n_targets, keys = counts["targets"], counts["noise_keys"]
        arm = plants.get("nori_frezza_arm")
        heavy = scaled_inertia(arm, self.mass_scale)
        T = self.movement_time
        reaches = CentreOut.circle(arm, self.q0, n_targets, self.radius, T)
        noisy = reaches.repeat(keys)  # each target once per noise sample
        steps = round(T / self.dt)
        pulse = self.pulse()
        result: Result = {
            "angles": reaches.angles,
            "start": reaches.start,
            "targets": reaches.targets,
            "noise_targets": noisy.targets,
            "movement_time": np.asarray(T),
            "dt": np.asarray(self.dt),
            "noise_sigma": np.asarray(self.noise),
            "pulse_force": np.asarray(self.pulse_force),
            "pulse_start": np.asarray(pulse.start),
            "pulse_duration": np.asarray(pulse.duration),
            "pulse_active": np.any(
                np.asarray(jax.vmap(pulse.at)(self.dt * jnp.arange(steps))) != 0, axis=-1
            ),
            "mass_scale": np.asarray(self.mass_scale),
        }
        sets = primitive_sets(T)

        def simulate_variant(variant: str) -> Result:
            """Every condition of one variant."""
            primitives = sets[variant]
            exact = TaskPrimitiveController(arm, primitives)
            # A zero force adds exactly nothing; with it the three noise-free conditions
            # of a variant share one compiled rollout (compiling dominates the run time).
            no_pulse = {"force_pulse": eqx.tree_at(lambda p: p.force, pulse, 0 * pulse.force)}
            runs = {
                "nominal": (exact, reaches, no_pulse),
                "noise": (
                    exact,
                    noisy,
                    {"noise": self.noise, "key": jax.random.key(self.key_seed)},
                ),
                "pulse": (exact, reaches, {"force_pulse": pulse}),
                "mismatch": (TaskPrimitiveController(heavy, primitives), reaches, no_pulse),
            }
            arrays: Result = {}
            for condition, (controller, batch, options) in runs.items():
                x0s, task, goal = batch.initial_states(), batch.tasks(), batch.targets
                trajectory = simulate_batch(arm, controller, x0s, task, self.dt, steps, **options)
                arrays.update(_arrays(condition, trajectory, goal, condition))
            return arrays

        def simulate_variants(indices: np.ndarray) -> Result:
            """The variants `indices` (into `VARIANTS`), their arrays stacked."""
            runs = [simulate_variant(VARIANTS[i]) for i in indices]
            return {k: np.stack([run[k] for run in runs]) for k in runs[0]}

        manifest = {"size": config.size, **asdict(self)}
        indices = np.arange(len(VARIANTS))
        stacked = run_chunks(indices, simulate_variants, config.chunks, 1, config=manifest)
        for i, variant in enumerate(VARIANTS):
            result.update({f"{variant}/{k}": v[i] for k, v in stacked.items()})
        gain = terminal_gain(T)
        result["terminal_gain/spectral_radius"] = np.asarray(
            zoh_spectral_radius(gain, self.dt, steps)
        )
        result["terminal_gain/held_spectral_radius"] = np.asarray(
            zoh_spectral_radius(gain, self.dt, 1, start=T)
        )
        result.update(self._error_dynamics(arm, result))
        return result

    def _error_dynamics(self, arm: Chain, result: Result) -> Result:
        """Eq. (27)'s prediction of each variant's endpoint deviation under the pulse:
        d_k = Lambda^-1(q_k) F_k from the pulse run's states, G_k of the variant."""
        T, dt = self.movement_time, self.dt
        steps = round(T / dt)
        times = dt * jnp.arange(steps)
        force = result["pulse_active"][:, None] * np.asarray(self.pulse_force)
        gains = {
            "feedforward": jnp.zeros((steps, 2, 4)),
            "constant_gain": jnp.broadcast_to(table4_primitives(T).feedback(0.0), (steps, 2, 4)),
            "terminal_gain": jax.vmap(terminal_gain(T))(times),
        }
        out: Result = {}
        for variant in VARIANTS:
            q = jnp.asarray(result[f"{variant}/pulse/states"][:, :-1, : arm.nq])
            predicted = _predict_pulse(arm, q, jnp.asarray(force), gains[variant], dt)
            out[f"{variant}/pulse/predicted_deviation"] = np.asarray(predicted)
        return out

    def checks(self, result: Result) -> list[Check]:
        """Invariants: nominal reaches (< 1 mm, all variants), feedback beats feedforward
        under each perturbation, the time-varying gain reaches under each perturbation,
        eq. (27) predicts the pulse deviation, the held gain is stable, finite states.
        Seed: section 4.2's, section 8's and Note 7's robustness claims (section 7's
        errors on the convergence points are nf-fig4-table5's)."""
        mean = {
            (v, c): float(result[f"{v}/{c}/endpoint_error"].mean())
            for v in VARIANTS
            for c in CONDITIONS
        }
        worst = {
            (v, c): float(result[f"{v}/{c}/endpoint_error"].max())
            for v in VARIANTS
            for c in CONDITIONS
        }
        mm = 1e3
        tol_mm = mm * ENDPOINT_TOLERANCE
        checks = [
            invariant(
                f"nominal: {VARIANT_LABELS[v]} reaches [mm]",
                "largest |y(T) - target| <= 1 mm with the exact model",
                mm * worst[v, "nominal"],
                "<=",
                tol_mm,
            )
            for v in VARIANTS
        ]
        for c in PERTURBATIONS:
            ff = mm * mean["feedforward", c]
            for v in VARIANTS[1:]:
                fb = mm * mean[v, c]
                checks.append(
                    invariant(
                        f"{CONDITION_LABELS[c]}: {VARIANT_LABELS[v]} beats feedforward",
                        "mean endpoint error with feedback / without < 1",
                        fb / ff,
                        "<=",
                        1.0,
                        note=f"mean endpoint error {fb:.4g} mm with feedback, {ff:.4g} mm without",
                    )
                )
        ptol_mm = mm * PERTURBED_TOLERANCE
        for c in PERTURBATIONS:
            value = mm * worst["terminal_gain", c]
            checks.append(
                invariant(
                    f"{CONDITION_LABELS[c]}: time-varying gain reaches [mm]",
                    f"largest |y(T) - target| <= {ptol_mm:g} mm under the perturbation "
                    "(the nominal reach tolerance)",
                    value,
                    "<=",
                    ptol_mm,
                )
            )
        for v in VARIANTS[:2]:
            measured = result[f"{v}/pulse/outputs"][:, -1] - result[f"{v}/nominal/outputs"][:, -1]
            predicted = result[f"{v}/pulse/predicted_deviation"][:, :2]
            rel = float(
                np.max(np.linalg.norm(measured - predicted, axis=-1))
                / np.max(np.linalg.norm(measured, axis=-1))
            )
            checks.append(
                invariant(
                    f"pulse: eq. (27) predicts the {VARIANT_LABELS[v]} deviation",
                    "eta(T) of eta' = (A + B G) eta + B Lambda^-1 F (Note 7, with the "
                    "pulse's hand acceleration) = y_pulse(T) - y_nominal(T)",
                    rel,
                    "<=",
                    ERROR_DYNAMICS_RTOL,
                    note="largest |measured - predicted| / largest |measured| over the reaches",
                )
            )
        radius = float(result["terminal_gain/spectral_radius"])
        held = float(result["terminal_gain/held_spectral_radius"])
        finite = np.concatenate(
            [result[f"{v}/{c}/finite"].all(axis=-1) for v in VARIANTS for c in CONDITIONS]
        )
        checks += [
            invariant(
                "time-varying gain stable at dt",
                "largest spectral radius of the zero-order-hold error map Phi + Gamma G(t_k) "
                "< 1 at every step and at the held (largest) gain",
                max(radius, held),
                "<=",
                1.0,
                note=f"largest over the steps {radius:.4g}, at the held gain {held:.3g}; "
                f"dt = {1e3 * float(result['dt']):g} ms; the largest radius is at t = 0, "
                "where G(t) is weakest (the double integrator's poles at 1); TerminalGain "
                "holds its largest G over the last 0.01 T, stable for dt < 0.005 T",
            ),
            finite_check(finite),
        ]
        checks += self._seed_checks(mean, worst, result)
        return checks

    def _seed_checks(self, mean, worst, result: Result) -> list[Check]:
        mm = 1e3
        tol_mm = mm * ENDPOINT_TOLERANCE
        ff = {c: mm * mean["feedforward", c] for c in CONDITIONS}
        ff_missed = [c for c in PERTURBATIONS if ff[c] >= tol_mm]
        g = {c: mm * mean["constant_gain", c] for c in CONDITIONS}
        g_worst = {c: mm * worst["constant_gain", c] for c in CONDITIONS}
        g_reached = [c for c in PERTURBATIONS if g_worst[c] <= tol_mm]
        tv = {c: mm * worst["terminal_gain", c] for c in CONDITIONS}
        ratio = {c: ff[c] / g[c] for c in PERTURBATIONS}
        describe = "; ".join
        G = np.asarray(table4_primitives(self.movement_time).feedback(0.0))
        stiffness = np.linalg.eigvalsh(-G[:, :2])
        omega = np.sqrt(stiffness)
        return [
            seed(
                "4.2: feedforward primitives are not robust",
                SECTION42_CLAIM,
                min(ff[c] for c in PERTURBATIONS),
                ">=",
                tol_mm,
                note="smallest mean endpoint error [mm] of the feedforward reaches over the "
                "perturbations, which miss when it exceeds 1 mm: "
                + describe(f"{CONDITION_LABELS[c]} {ff[c]:.3g} mm" for c in CONDITIONS)
                + f". The feedforward reach ends {ff['nominal']:.2g} mm off nominally (the "
                "zero-order hold) and misses under "
                + (", ".join(CONDITION_LABELS[c] for c in ff_missed) or "no perturbation")
                + f"; the mismatch makes it travel about {self.mass_scale - 1:.0%} too far "
                f"(y'' = v + (1 - 1/s) J M^-1 u, s = {self.mass_scale:g}); the noise is white "
                "per 1 ms step and averages out over the reach, so its effect is the smallest.",
            ),
            seed(
                "section 8: Table 4's constant G makes the primitives robust",
                SECTION8_CLAIM,
                max(g_worst[c] for c in PERTURBATIONS),
                "<=",
                tol_mm,
                note="largest endpoint error [mm] with Table 4's G over the perturbations: "
                + describe(
                    f"{CONDITION_LABELS[c]} mean {g[c]:.3g} / max {g_worst[c]:.3g} mm "
                    f"({ratio[c]:.2g}x less than feedforward)"
                    for c in PERTURBATIONS
                )
                + ". G reduces every perturbation's error but reaches under "
                + (", ".join(CONDITION_LABELS[c] for c in g_reached) or "none of them")
                + ". It is weak: a stiffness of "
                f"{stiffness[0]:.3g}-{stiffness[1]:.3g} N/m per kg of hand mass (Shadmehr & "
                "Mussa-Ivaldi's arm stiffness in N/m used as an acceleration gain), natural "
                f"frequencies {omega[0]:.2g}-{omega[1]:.2g} rad/s, so omega T = "
                f"{omega[0] * self.movement_time:.2g}-{omega[1] * self.movement_time:.2g} "
                "rad: the error has no time to decay within the reach. Nominally G adds "
                f"error ({g['nominal']:.2g} against {ff['nominal']:.2g} mm): it feeds back "
                "the zero-order-hold deviation from z_d.",
            ),
            seed(
                "Note 7: a time-varying gain annihilates the error at T",
                NOTE7_CLAIM,
                max(tv[c] for c in PERTURBATIONS),
                "<=",
                tol_mm,
                note="largest endpoint error [mm] with the time-varying gain over the "
                "perturbations: "
                + describe(f"{CONDITION_LABELS[c]} max {tv[c]:.2g} mm" for c in CONDITIONS)
                + ". The fixed-final-state LQ feedback (Q = 0, R = I on y'' = v; the seed names "
                "no weights) held over the last 0.01 T; it needs large hand accelerations "
                "near T (6 / tau^2 per metre of error), which the unbounded torques of the "
                "model supply.",
            ),
            seed(
                "Note 7: a time-varying gain is preferable to Table 4's constant G",
                NOTE7_CLAIM,
                max(tv[c] / g_worst[c] for c in PERTURBATIONS),
                "<=",
                1.0,
                note="largest ratio over the perturbations of the largest endpoint error with "
                "the time-varying gain to that with Table 4's constant G: "
                + describe(
                    f"{CONDITION_LABELS[c]} {tv[c]:.2g} / {g_worst[c]:.3g} mm"
                    for c in PERTURBATIONS
                ),
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Hand paths (rows: conditions, columns: variants) and a bar chart of the mean and
        largest endpoint errors per variant and condition."""
        figure = Figure(figsize=(13, 15), layout="constrained")
        grid = figure.subfigures(2, 1, height_ratios=[4, 1.2])
        axes = grid[0].subplots(len(CONDITIONS), len(VARIANTS), sharex=True, sharey=True)
        start = result["start"]
        n_targets = len(result["angles"])
        for i, condition in enumerate(CONDITIONS):
            for j, variant in enumerate(VARIANTS):
                ax = axes[i, j]
                outputs = result[f"{variant}/{condition}/outputs"]
                goals = result["noise_targets" if condition == "noise" else "targets"]
                per_target = len(outputs) // n_targets
                for k in range(len(outputs)):
                    color = f"C{(k // per_target) % 10}"
                    path = 100 * (outputs[k] - start)
                    ax.plot(path[:, 0], path[:, 1], color=color, lw=0.8 if per_target > 1 else 1.2)
                for k, target in enumerate(goals[::per_target]):
                    ax.plot(*(100 * (target - start)), "o", color=f"C{k % 10}", fillstyle="none")
                if condition == "pulse":
                    active = np.flatnonzero(result["pulse_active"])
                    for path in outputs:
                        segment = 100 * (path[active[0] : active[-1] + 2] - start)
                        ax.plot(segment[:, 0], segment[:, 1], "k", lw=2.5, alpha=0.5)
                error = 1e3 * result[f"{variant}/{condition}/endpoint_error"]
                ax.set_title(
                    f"{CONDITION_LABELS[condition]}, {VARIANT_LABELS[variant]}\n"
                    f"endpoint error mean {error.mean():.3g} / max {error.max():.3g} mm",
                    fontsize="medium",
                )
                ax.set_aspect("equal")
                if i == len(CONDITIONS) - 1:
                    ax.set_xlabel("x - x0 [cm]")
                if j == 0:
                    ax.set_ylabel("y - y0 [cm]")
        force = result["pulse_force"]
        grid[0].suptitle(
            f"hand paths (circles: targets; pulse {np.linalg.norm(force):g} N along "
            f"({force[0]:g}, {force[1]:g}) during the black segments; mismatch: model "
            f"inertia x {float(result['mass_scale']):g})"
        )
        bars = grid[1].subplots(1, 1)
        width = 0.8 / len(VARIANTS)
        positions = np.arange(len(CONDITIONS))
        for j, variant in enumerate(VARIANTS):
            means = [1e3 * result[f"{variant}/{c}/endpoint_error"].mean() for c in CONDITIONS]
            maxima = [1e3 * result[f"{variant}/{c}/endpoint_error"].max() for c in CONDITIONS]
            x = positions + (j - 1) * width
            bars.bar(x, means, width, color=f"C{j}", label=f"{VARIANT_LABELS[variant]} (mean)")
            bars.plot(x, maxima, "_", color="k", markersize=14)
        bars.axhline(1e3 * ENDPOINT_TOLERANCE, color="gray", ls="--", lw=1, label="1 mm")
        bars.set_yscale("log")
        bars.set_xticks(positions, [CONDITION_LABELS[c] for c in CONDITIONS])
        bars.set(ylabel="endpoint error at T [mm]", title="endpoint errors (bars: mean, -: max)")
        bars.legend(fontsize="small")
        figure.suptitle(self.title)
        path = Path(folder) / "robustness.png"
        figure.savefig(path, dpi=90)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Endpoint error [mm] at T, mean and max over reaches (and noise keys): variant x
        condition."""
        table: Table = {"variant": np.array([VARIANT_LABELS[v] for v in VARIANTS])}
        for c in CONDITIONS:
            errors = [1e3 * result[f"{v}/{c}/endpoint_error"] for v in VARIANTS]
            table[f"{CONDITION_LABELS[c]} mean [mm]"] = np.array([e.mean() for e in errors])
            table[f"{CONDITION_LABELS[c]} max [mm]"] = np.array([e.max() for e in errors])
        return {"endpoint error at T": table}


def _arrays(prefix: str, trajectory: Trajectory, goals: np.ndarray, condition: str) -> Result:
    """A batch's hand paths, endpoint errors [m] and finite flags (states and controls
    too, except for the large noise batch)."""
    outputs = np.asarray(trajectory.outputs)
    arrays = {
        "outputs": outputs,
        "endpoint_error": np.linalg.norm(outputs[:, -1] - goals, axis=-1),
        "finite": np.asarray(trajectory.finite),
    }
    if condition != "noise":
        arrays["states"] = np.asarray(trajectory.states)
        arrays["controls"] = np.asarray(trajectory.controls)
    return {f"{prefix}/{k}": v for k, v in arrays.items()}


@eqx.filter_jit
def _predict_pulse(arm: Chain, q: Array, force: Array, gains: Array, dt: float) -> Array:
    """`force_terminal_error` per reach: q (batch, steps, nq), force (steps, p), gains
    (steps, p, 2 p), one compiled call."""
    return jax.vmap(lambda qk: force_terminal_error(arm, qk, force, gains, dt))(q)


register(NFRobustness())
