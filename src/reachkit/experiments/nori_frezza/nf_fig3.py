"""Nori & Frezza 2005, Fig. 3: the spinal force fields of a task-oriented primitive.

Section 8 ("Simulation of Spinal Fields") represents a minimum-jerk primitive
Phi^k of Table 4 by the isometric force at the hand that it elicits when the limb
is clamped at rest at x0 = [q0, 0] (Appendix A, eq. (46), after Khatib 1987):

    F(x_P, y_P; t) = J(q0)^-T Phi^k(x0, x0, t),   [x_P, y_P] = h(q0),        (43)

with Phi^k(x0, x, t) = alpha(x) phi^k(z0, z, t) + beta(x) (eq. (36), Table 3) and
phi^k = zeta^k + G (z - z_d^k) (eq. (26)). It claims that the field, like the
frog's, (a) has a single convergence point, (b) keeps its orientation almost
constant in time while its magnitude grows monotonically with a constant gain G
(section 4.2), or grows, peaks and smoothly decreases with a time-varying gain
(Note 7).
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
from ...analysis.fields import (
    angle_to_convergence_point,
    centre_jacobian,
    field_over_grid,
    pairwise_direction_change,
)
from ...control.primitives.primitive_set import spinal_primitive_sets
from ...plants import Chain
from ...plants.inverse_kinematics import elbow_inverse_kinematics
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

GAINS = ("constant", "terminal")
GAIN_LABELS = {"constant": "constant G (Table 4)", "terminal": "time-varying G(t) (Note 7)"}
ZERO_TOLERANCE = 1e-9  # N, the field at its convergence point and at t = 0
AGREEMENT_TOLERANCE = 1e-9  # eq. (43) vs Lambda phi, relative to the largest |F| at that time
IK_TOLERANCE = 1e-9  # m, |h(q0) - grid point|
CONDITION_LIMIT = 10.0  # largest cond J(q0) over the grid: away from singularities
ALMOST_CONSTANT_DEG = 15.0  # our reading of "almost constant" orientation
WINDOWS = {"whole": "(0, T]", "first_half": "(0, T/2]", "second_half": "[T/2, T]"}
MAGNITUDE_FLOOR = 1e-9  # relative: |F| below this fraction of the largest |F| has no direction
PEAK_FALL = 0.05  # our reading of "reaches a peak and then smoothly decreases": 5 % of the peak
CLAIM = (
    "Simulated and measured fields share many features: (a) they present a single "
    "convergence point (black dot in the picture); (b) the orientation of the field is "
    "almost constant (as time goes by) while the magnitude varies: choosing a "
    "time-invariant gain G (see section 4.2) the field magnitude increases monotonically; "
    "instead, with a time-variant gain (see note 7) the magnitude increases, reaches a "
    "peak and then smoothly decreases."
)


@eqx.filter_jit
def _output_jacobians(chain: Chain, q0s: Array) -> Array:
    return jax.vmap(chain.output_jacobian)(q0s)


# ----------------------------------------------------------------- experiment


@dataclass(frozen=True)
class NFFig3(Experiment):
    """The force field of one minimum-jerk task primitive of the Table 1 arm at the
    clamped limb (Nori & Frezza 2005, section 8, eq. (43), Fig. 3 bottom row).

    Arm: `plants.get("nori_frezza_arm")` (horizontal plane, no gravity; angles from
    the x axis, so the seed's Table 3 h has x and y exchanged). Primitive: Table 4's
    construction (minimum jerk on y'' = v, output matrix eye(2, 4)) with T = 0.5 s
    (as nf-fig2; the seed gives none) and the convergence point z_f = [y_c, 0],
    y_c = (0, 0.45) m: Table 4's points (1, 0), (0, 1), (1, 1) m lie outside this
    arm's 0.67 m reach, where no clamped limb exists. Gains: Table 4's constant G
    and Note 7's time-varying G(t) (`spinal_primitive_sets`).

    Grid: `n_grid` x `n_grid` hand positions (13 x 13; 9 x 9 with --quick) on a
    square of half-width `half_width` = 0.12 m centred on y_c (y_c is a grid
    point), 0.33-0.58 m from the shoulder, q0 by `elbow_inverse_kinematics`.
    Times: `n_times` = 101 (41 with --quick) on [0, T]. Figures at t1 = T/4 and
    t2 = 3T/4 (the seed gives no times). Full: the default's grid and times, because
    the seed states neither and the field is deterministic: no statistic grows with
    a finer grid.
    """

    id: ClassVar[str] = "nf-fig3"
    title: ClassVar[str] = "Nori-Frezza Fig. 3: spinal force fields of a minimum-jerk primitive"
    seed: ClassVar[str] = "nori-frezza-2005-motion-primitives, section 8, eq. (43), Fig. 3"
    description: ClassVar[str] = (
        "Section 8, eq. (43), Fig. 3: the isometric force at the clamped hand that one "
        "minimum-jerk primitive of Table 4 elicits, over a grid of hand positions and "
        "over time. It tests the seed's claims that the field has a single convergence "
        "point and keeps its orientation while its magnitude grows (constant G, section "
        "4.2) or grows, peaks and decreases (time-varying G, Note 7)."
    )

    convergence_point: tuple[float, float] = (0.0, 0.45)
    half_width: float = 0.12
    n_grid: int = 13
    n_times: int = 101
    movement_time: float = 0.5
    snapshot_fractions: tuple[float, float] = (0.25, 0.75)

    def counts(self, size: str) -> dict[str, int]:
        """Grid points per side and sample times at `size` (one of `SIZES`)."""
        default = {"grid": self.n_grid, "times": self.n_times}
        return by_size(size, quick={"grid": 9, "times": 41}, default=default, full=default)

    def work(self, size: str) -> float:
        """Field evaluations: grid points times sample times."""
        counts = self.counts(size)
        return float(counts["grid"] ** 2 * counts["times"])

    def run(self, config: ExperimentConfig) -> Result:
        """Both gains' fields on the grid at every time (seconds)."""
        counts = self.counts(config.size)
        n_grid, n_times = counts["grid"], counts["times"]
        if n_grid % 2 == 0 or n_grid < 3:
            raise ValueError(f"n_grid must be odd and >= 3 (y_c on the grid), got {n_grid}")
        arm = plants.get("nori_frezza_arm")
        y_c = np.asarray(self.convergence_point, dtype=float)
        offsets = np.linspace(-self.half_width, self.half_width, n_grid)
        gx, gy = np.meshgrid(y_c[0] + offsets, y_c[1] + offsets, indexing="xy")
        positions = np.stack([gx.ravel(), gy.ravel()], -1)
        q0s = jnp.asarray(elbow_inverse_kinematics(arm, positions))
        hands = np.asarray(jax.vmap(lambda q: arm.fk(q)[:2])(q0s))
        conditions = np.linalg.cond(np.asarray(_output_jacobians(arm, q0s)))
        times = np.linspace(0.0, self.movement_time, n_times)
        centre = int(np.argmin(np.linalg.norm(positions - y_c, axis=-1)))
        result: Result = {
            "positions": positions,
            "q0": np.asarray(q0s),
            "ik_residual": np.linalg.norm(hands - positions, axis=-1),
            "jacobian_condition": conditions,
            "times": times,
            "convergence_point": y_c,
            "centre_index": np.asarray(centre),
            "movement_time": np.asarray(self.movement_time),
            "snapshot_fractions": np.asarray(self.snapshot_fractions),
        }
        sets = spinal_primitive_sets(y_c, self.movement_time)
        for gain, primitive_set in sets.items():
            fields = field_over_grid(arm, primitive_set, 0, q0s, jnp.asarray(times))
            forces, operational, phi = (np.asarray(a) for a in fields)
            result[f"{gain}/field"] = forces
            result[f"{gain}/operational_field"] = operational
            result[f"{gain}/phi"] = phi
            measures = _field_measures(forces, positions, y_c, centre)
            result.update({f"{gain}/{k}": v for k, v in measures.items()})
        hold = sets["terminal"].feedback.min_horizon / self.movement_time
        result["terminal/hold_start"] = np.asarray(1.0 - float(hold))
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants: the zero at y_c, eq. (43) against Lambda phi, F(., 0) = 0 and
        the gains' agreement at t = 0, the grid's inverse kinematics and conditioning,
        finite fields. Seed: section 8's claims on Fig. 3, (a) a single convergence
        point, (b) an almost constant orientation, (c) a monotonically growing
        magnitude with constant G, (d) a peak then a smooth decrease with G(t)."""
        return _invariants(result) + _seed_checks(result)

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 3 bottom row (quiver plots at t1 < t2, both gains) and the time courses
        of the field's magnitude and orientation across the grid."""
        return [_plot_fields(result, folder, self.title), _plot_time_courses(result, folder)]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per gain: peak time and size of |F|, monotonicity, direction change, convergence."""
        fractions = result["times"] / result["movement_time"]
        off = np.arange(result["positions"].shape[0]) != int(result["centre_index"])
        later = fractions > 0

        def column(fn):
            return np.array([fn(gain) for gain in GAINS])

        return {
            "spinal field summary (medians over the grid unless noted)": {
                "gain": np.array([_label(g) for g in GAINS]),
                "peak |F| time / T": column(
                    lambda g: np.median(fractions[result[f"{g}/peak_index"][off]])
                ),
                "peak |F| [N]": column(
                    lambda g: np.median(result[f"{g}/magnitude"][:, off].max(axis=0))
                ),
                "|F(T)| / peak": column(lambda g: np.median(result[f"{g}/final_to_peak"][off])),
                "monotonic fraction": column(
                    lambda g: np.mean(result[f"{g}/nondecreasing_until"][off] == len(fractions) - 1)
                ),
                "nondecreasing up to t / T (min)": column(
                    lambda g: fractions[result[f"{g}/nondecreasing_until"][off]].min()
                ),
                "direction change (0, T] [deg] (max)": column(
                    lambda g: np.nanmax(result[f"{g}/direction_change/whole"])
                ),
                "(0, T/2] [deg] (max)": column(
                    lambda g: np.nanmax(result[f"{g}/direction_change/first_half"])
                ),
                "[T/2, T] [deg] (max)": column(
                    lambda g: np.nanmax(result[f"{g}/direction_change/second_half"])
                ),
                "least fraction towards y_c": column(
                    lambda g: result[f"{g}/towards_fraction"][later].min()
                ),
                "y_c attracting (share of t)": column(
                    lambda g: result[f"{g}/attracting"][later].mean()
                ),
            }
        }


def _field_measures(forces: np.ndarray, positions: np.ndarray, y_c: np.ndarray, centre: int):
    """Magnitude, direction, convergence and monotonicity of a field (N, P, 2) [N]."""
    n, n_points = forces.shape[:2]
    magnitude = np.linalg.norm(forces, axis=-1)
    off = np.arange(n_points) != centre
    valid = magnitude > MAGNITUDE_FLOOR * magnitude.max()
    valid[:, ~off] = False
    half = (n - 1) // 2
    windows = {
        "whole": slice(0, n),
        "first_half": slice(0, half + 1),
        "second_half": slice(half, n),
    }
    measures = {"magnitude": magnitude, "valid": valid}
    for name, window in windows.items():
        measures[f"direction_change/{name}"] = pairwise_direction_change(
            forces[window], valid[window]
        )
    angle = angle_to_convergence_point(forces, positions, y_c)
    measures["angle_to_centre"] = angle
    measures["towards_fraction"] = (angle[:, off] < 90.0).mean(axis=1)
    jac = centre_jacobian(forces, positions, centre)
    measures["centre_jacobian"] = jac
    measures["attracting"] = np.linalg.eigvals(jac).real.max(axis=-1) < 0
    decrease = np.diff(magnitude, axis=0) < -1e-12 * magnitude.max()
    first = np.where(decrease.any(axis=0), decrease.argmax(axis=0), n - 1)
    measures["nondecreasing_until"] = first  # time index up to which |F| does not decrease
    measures["peak_index"] = magnitude.argmax(axis=0)
    peak = magnitude.max(axis=0)
    measures["final_to_peak"] = magnitude[-1] / np.where(peak > 0, peak, 1.0)
    return measures


def intervals(mask: np.ndarray, fractions: np.ndarray) -> str:
    """The runs of True in `mask` (N,) as "[a, b] ..." in units of T (`fractions` (N,))."""
    runs, start = [], None
    for i, flag in enumerate(mask):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(mask) - 1):
            stop = i if flag else i - 1
            runs.append(f"[{fractions[start]:.2f}, {fractions[stop]:.2f}]")
            start = None
    return " and ".join(runs) + " T" if runs else "never"


def _label(gain: str) -> str:
    return GAIN_LABELS[gain]


def _invariants(result: Result) -> list[Check]:
    centre = int(result["centre_index"])
    at_centre = max(np.abs(result[f"{g}/field"][:, centre]).max() for g in GAINS)
    agreement = 0.0
    for gain in GAINS:
        forces, operational = result[f"{gain}/field"], result[f"{gain}/operational_field"]
        scale = np.linalg.norm(forces, axis=-1).max(axis=1)
        error = np.linalg.norm(forces - operational, axis=-1).max(axis=1)
        relative = np.where(scale > 0, error / np.where(scale > 0, scale, 1.0), error)
        agreement = max(agreement, float(relative.max()))
    at_start = max(np.abs(result[f"{g}/field"][0]).max() for g in GAINS)
    gains_at_start = np.abs(result["constant/field"][0] - result["terminal/field"][0]).max()
    finite = [np.isfinite(result[f"{g}/{k}"]).all() for g in GAINS for k in ("field", "phi")]
    return [
        invariant(
            "field vanishes at the convergence point [N]",
            "|F(y_c, t)| for every t in [0, T], both gains (y_c is a zero of eq. (43))",
            at_centre,
            "<=",
            ZERO_TOLERANCE,
        ),
        invariant(
            "eq. (43) equals the operational-space force",
            "J^-T (alpha phi + beta) = Lambda phi, Lambda = (J M^-1 J^T)^-1 (beta = 0 at rest "
            "without gravity): largest difference / largest |F| at that time",
            agreement,
            "<=",
            AGREEMENT_TOLERANCE,
        ),
        invariant(
            "no force at t = 0 [N]",
            "|F(y, 0)| on the grid, both gains: zeta^k(z0, 0) = 0 (the quintic's acceleration "
            "starts at 0) and z0 = z_d^k(z0, 0)",
            at_start,
            "<=",
            ZERO_TOLERANCE,
        ),
        invariant(
            "the gains agree at t = 0 [N]",
            "|F_G(y, 0) - F_G(t)(y, 0)| on the grid (the feedback acts on z0 - z_d^k(z0, 0) = 0)",
            gains_at_start,
            "<=",
            ZERO_TOLERANCE,
        ),
        invariant(
            "grid inverse kinematics [m]",
            "|h(q0) - y| at every grid point (elbow branch q2 > 0)",
            result["ik_residual"].max(),
            "<=",
            IK_TOLERANCE,
        ),
        invariant(
            "grid away from singularities",
            f"cond J(q0) <= {CONDITION_LIMIT:g} at every grid point",
            result["jacobian_condition"].max(),
            "<=",
            CONDITION_LIMIT,
        ),
        finite_check(
            finite, "F and phi^k finite at every grid point and time, both gains", "finite fields"
        ),
    ]


def _seed_checks(result: Result) -> list[Check]:
    fractions = result["times"] / result["movement_time"]
    later = fractions > 0
    checks = []
    # (a) a single convergence point
    parts, converging = [], []
    for gain in GAINS:
        towards = result[f"{gain}/towards_fraction"]
        attracting = result[f"{gain}/attracting"]
        converging.append((towards[later] == 1.0) & attracting[later])
        least = fractions[later][towards[later].argmin()]
        parts.append(
            f"{_label(gain)}: all grid vectors point towards y_c for t in "
            f"{intervals((towards == 1.0) & later, fractions)} (least fraction "
            f"{towards[later].min():.2f} at t = {least:.2f} T); "
            f"y_c attracts (dF/dy stable) for t in {intervals(attracting & later, fractions)}"
        )
    converging = np.concatenate(converging)
    checks.append(
        count_check(
            "seed",
            "single convergence point (a)",
            CLAIM + " [(a)]",
            converging,
            note="sample times t in (0, T] of both gains at which every grid vector points "
            f"towards y_c and y_c attracts, out of {converging.size}: "
            + "; ".join(parts)
            + ". y_c is a zero at every t for both gains (invariant above). With the limb "
            "clamped, phi^k = [a(t) I - G_p s(t) - G_v s'(t)] (y_c - y0), a the quintic's "
            "acceleration (negative after T/2), s its position profile: with Table 4's G "
            "that matrix turns indefinite late in the movement, so y_c becomes a saddle and "
            "part of the field points away; Note 7's G(t) keeps it a positive multiple of I.",
        )
    )
    # (b) orientation almost constant
    parts = []
    for gain in GAINS:
        text = []
        for window, label in WINDOWS.items():
            change = result[f"{gain}/direction_change/{window}"]
            change = change[~np.isnan(change)]
            share = np.mean(change <= ALMOST_CONSTANT_DEG)
            text.append(
                f"over {label} {change.max():.3g} deg (median {np.median(change):.3g}; "
                f"{100 * share:.0f} % of points <= {ALMOST_CONSTANT_DEG:g})"
            )
        parts.append(f"{_label(gain)}: largest direction change per grid point " + ", ".join(text))
    checks.append(
        seed(
            "orientation almost constant (b)",
            CLAIM + " [(b): orientation]",
            max(float(np.nanmax(result[f"{g}/direction_change/whole"])) for g in GAINS),
            "<=",
            ALMOST_CONSTANT_DEG,
            note="largest direction change [deg] over (0, T] at any grid point, both gains "
            f"(<= {ALMOST_CONSTANT_DEG:g} deg is our reading of 'almost constant'): "
            + "; ".join(parts)
            + ". Note 7's G(t) (Q = 0, R = I) is -[6/(T-t)^2 I, 4/(T-t) I]: the clamped field "
            "is a positive scalar times Lambda(q0)(y_c - y0), its direction exactly constant. "
            "Table 4's G is anisotropic and the feedforward acceleration changes sign at "
            "T/2, so the direction reverses in the second half.",
        )
    )
    # (c) constant G: magnitude increases monotonically
    T_frac = fractions
    off = np.arange(result["positions"].shape[0]) != int(result["centre_index"])
    until = result["constant/nondecreasing_until"][off]
    monotonic = until == len(fractions) - 1
    peak = T_frac[result["constant/peak_index"][off]]
    checks.append(
        count_check(
            "seed",
            "constant G: magnitude increases monotonically (c)",
            CLAIM + " [(b): time-invariant G]",
            monotonic,
            note=f"grid points (y_c excluded) out of {monotonic.size} where |F| is "
            f"nondecreasing over [0, T]: it increases up to t = {T_frac[until].min():.2f}-"
            f"{T_frac[until].max():.2f} T, peaks at t = {np.median(peak):.2f} T (median; "
            f"{peak.min():.2f}-{peak.max():.2f}), and ends at |F(T)| / peak = "
            f"{np.median(result['constant/final_to_peak'][off]):.2f} (median). The "
            "feedforward acceleration a(t) rises to its peak at (3 - sqrt(3)) / 6 T and falls, "
            "negative after T/2, while the stiffness term -G_p s(t) (y_c - y0) builds up "
            "only to Table 4's G_p (15-16 1/s^2 on its diagonal): the early field is the "
            "feedforward's, so |F| follows a(t) first, dips where the two cancel, and rises "
            "again to the stiffness field -Lambda G_p (y_c - y0) at T.",
        )
    )
    # (d) time-varying gain: increases, peaks, smoothly decreases
    peak = T_frac[result["terminal/peak_index"]]
    magnitude = result["terminal/magnitude"]
    off = np.arange(magnitude.shape[1]) != int(result["centre_index"])
    falls = 1 - result["terminal/final_to_peak"][off]
    half = (len(T_frac) - 1) // 2
    growth = np.median(magnitude[result["terminal/peak_index"][off], off] / magnitude[half, off])
    until = T_frac[result["terminal/nondecreasing_until"][off]]
    checks.append(
        seed(
            "time-varying G: magnitude peaks then decreases (d)",
            CLAIM + " [(b): time-variant gain]",
            float(falls.min()),
            ">=",
            PEAK_FALL,
            note="least fall of |F| from its peak to T, as a fraction of the peak, over the "
            "grid points (y_c excluded): a fall of at least 5 % at every point means an "
            f"interior peak and a decrease. |F| is nondecreasing up to t = {until.min():.2f} T "
            f"at every grid point; peak at t = {np.median(peak[off]):.2f} T (median; "
            f"{peak[off].min():.2f}-{peak[off].max():.2f}), {growth:.3g} times |F(T/2)|; from "
            f"the peak to T it falls by {np.median(falls):.2g} of the peak (median). "
            "TerminalGain holds the exact gain at its value at T - 0.01 T over the last 1 % "
            "(its docstring): the field is flat over that hold (a peak at 0.99 T when it is "
            "a sample time), not a smooth decrease. With the limb clamped the error "
            "z0 - z_d^k(z0, t) grows to -(y_c - y0, 0) while the exact gain grows as "
            "6/(T-t)^2: the exact field diverges at T, as section 2.2.2 says of feedback on "
            "the current state; the seed's peak is not reproduced.",
        )
    )
    return checks


def _snapshot_indices(result: Result) -> list[int]:
    fractions = result["times"] / result["movement_time"]
    return [int(np.argmin(np.abs(fractions - f))) for f in result["snapshot_fractions"]]


def _plot_fields(result: Result, folder: Path, title: str) -> Path:
    """Fig. 3 bottom row for both gains: quiver plots at t1 and t2, one arrow scale per
    row (so the two times compare), the convergence point as a black dot."""
    figure = Figure(figsize=(11, 10), layout="constrained")
    axes = figure.subplots(2, 2, sharex=True, sharey=True)
    positions, y_c = result["positions"], result["convergence_point"]
    spacing = np.min(np.abs(np.diff(np.unique(positions[:, 0]))))
    snapshots = _snapshot_indices(result)
    for row, gain in zip(axes, GAINS, strict=True):
        forces = result[f"{gain}/field"][snapshots]
        largest = np.linalg.norm(forces, axis=-1).max()
        for ax, index, field in zip(row, snapshots, forces, strict=True):
            ax.quiver(
                positions[:, 0],
                positions[:, 1],
                field[:, 0],
                field[:, 1],
                angles="xy",
                scale_units="xy",
                scale=largest / (0.9 * spacing),
                width=0.004,
            )
            ax.plot(*y_c, "o", color="black", markersize=8)
            t = result["times"][index]
            ax.set_title(
                f"{_label(gain)}: t = {t:.3f} s = {t / result['movement_time']:.2f} T\n"
                f"max |F| = {np.linalg.norm(field, axis=-1).max():.3g} N "
                f"(arrows: {largest:.3g} N = 0.9 grid step)"
            )
            ax.set(xlabel="x_P [m]", ylabel="y_P [m]", aspect="equal")
    figure.suptitle(title)
    path = Path(folder) / "fig3.png"
    figure.savefig(path, dpi=100)
    return path


def _plot_time_courses(result: Result, folder: Path) -> Path:
    """Magnitude |F| and angle between F and y_c - y over t in (0, T]: median and
    10-90 % band across the grid (the convergence point excluded), both gains; the
    dotted line marks where TerminalGain starts holding its gain."""
    figure = Figure(figsize=(12, 8), layout="constrained")
    axes = figure.subplots(2, 2, sharex=True)
    fractions = result["times"] / result["movement_time"]
    off = np.arange(result["positions"].shape[0]) != int(result["centre_index"])
    for row, gain in zip(axes, GAINS, strict=True):
        series = {
            "|F| [N]": result[f"{gain}/magnitude"][:, off],
            "angle between F and y_c - y [deg]": result[f"{gain}/angle_to_centre"][:, off],
        }
        for ax, (name, values) in zip(row, series.items(), strict=True):
            low, median, high = np.percentile(values[1:], [10, 50, 90], axis=1)  # F(0) = 0
            ax.fill_between(fractions[1:], low, high, alpha=0.3, label="10-90 % of grid")
            ax.plot(fractions[1:], median, label="median")
            ax.set(xlabel="t / T", ylabel=name, title=f"{_label(gain)}: {name.split(' [')[0]}")
            ax.legend()
        if gain == "terminal":
            row[0].set_yscale("log")
            for ax in row:
                ax.axvline(float(result["terminal/hold_start"]), color="gray", linestyle=":")
        row[1].axhline(90.0, color="gray", linewidth=0.8)
    path = Path(folder) / "fig3_time.png"
    figure.savefig(path, dpi=100)
    return path


register(NFFig3())
