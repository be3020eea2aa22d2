"""Hersch & Billard 2008, Fig. 1 (section 2.2.1) and eq. (29) (section 3.7): the VITE
system's trajectories and overshoot, and the damped least-squares inverse.

Fig. 1: VITE reaches from rest (r = 0 to r_T = 1) for several (alpha, beta), in the
discrete form of eqs. (19)-(20), (25) (`Vite.rollout`, tau = 1 step) and in the
continuous form of eq. (3) (`Vite.field`, integrated by diffrax's Dopri8). Their
overshoot beside the no-overshoot conditions (continuous alpha >= 4 beta; discrete,
the derived condition of `reachkit.control.multiref.vite`).

Errata: (1) the text says alpha > 4 beta avoids overshoot but uses alpha = 0.08,
beta = 0.03 throughout, which violate it; (2) eq. (29) prints
J^* = (eps I_n + J^T J)^-1 J, a product of an n x n matrix with the m x n J; the
right form is (eps I_n + J^T J)^-1 J^T = J^T (eps I_m + J J^T)^-1
(`damped_least_squares`), which `coherence` gives with theta_dot_d = 0, W_theta = I,
W_x^-1 = eps I.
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
from ...control.multiref import Vite, coherence
from ...control.multiref.coherence import damped_least_squares
from ...sim.reference import reference_solution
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

#: Fig. 1's (alpha, beta) [1/step]: the seed's default, continuous critical damping
#: (alpha = 4 beta), just inside the discrete form's no-overshoot region at alpha = 0.08
#: (NaN here; `pairs` puts CRITICAL_FRACTION of its critical beta, whose margin is 0 up
#: to round-off), over- and underdamped, and the authors' code (0.04, 0.01).
PAIRS = ((0.08, 0.03), (0.08, 0.02), (0.08, np.nan), (0.08, 0.01), (0.08, 0.08), (0.04, 0.01))
DEFAULT = (0.08, 0.03)
CRITICAL_FRACTION = 0.999
#: Dopri8 at rtol = atol = 1e-12 on this stable linear system of size <= 1 has a global
#: error below 1e-9 (`reachkit.sim.reference`), which bounds every continuous value.
ODE_TOL = 1e-9
#: Per unit time of the continuous grid (the discrete steps are its integers).
GRID_PER_STEP = 4
#: Damping values of eq. (29) and the Cholesky forward-error factor: a solve of
#: A y = b has |error| <= c k eps cond(A) |y| (Golub & Van Loan 4.2), c = 20 here.
DAMPINGS = (1e-3, 1e-2, 1e-1, 1.0)
ERROR_FACTOR = 20.0
EPS = float(np.finfo(float).eps)
SEED_VITE = (
    "Moreover, for alpha > 4 beta, there is no trajectory overshoot. [...] Throughout this "
    "document the values alpha = 0.08 and beta = 0.03 were used. (section 2.2.1, Fig. 1)"
)
#: alpha [1/step] of the discrete critical-damping curve in the (alpha, beta) plane.
BOUNDARY_ALPHAS = np.geomspace(0.005, 1.0, 60)
_critical_betas = jax.jit(jax.vmap(lambda alpha: Vite(alpha, 1.0).critical_beta()))
_rollout = eqx.filter_jit(Vite.rollout)  # one compilation per number of steps
SEED_EQ29 = "J^* = (eps I_n + J^T J)^-1 J = J^T (eps I_m + J J^T)^-1 (eq. 29)"


def pairs() -> np.ndarray:
    """`PAIRS` (P, 2) with CRITICAL_FRACTION of the discrete critical beta filled in."""
    table = np.array(PAIRS)
    missing = np.isnan(table[:, 1])
    critical = [float(Vite(a, 1.0).critical_beta()) for a in table[missing, 0]]
    table[missing, 1] = CRITICAL_FRACTION * np.array(critical)
    return table


def _field(vite, target, x, t):
    return vite.field(x, target)


@eqx.filter_jit
def continuous(vite: Vite, times) -> jax.Array:
    """r(t) of eq. (3) from rest at 0 toward r_T = 1 at `times` (S,) [steps], sorted;
    Dopri8 (`reference_solution`). One compilation for every Vite and S."""
    field = eqx.Partial(_field, vite, jnp.ones(1))
    return reference_solution(field, jnp.zeros(2), times[-1], saveat_times=times)[:, 0]


@eqx.filter_jit
def _jacobian(arm, q):
    return arm.output_jacobian(q)


def dls_case(jacobian: np.ndarray, damping: float, x_dot: np.ndarray) -> dict:
    """Eq. (29) at one J (m, n) and eps: whether the printed product is defined, the
    gap between the two corrected forms and those of `coherence` and of
    `damped_least_squares` (the library's eq. 29) to J^T (eps I + J J^T)^-1 x_dot, each
    with its forward-error bound."""
    m, n = jacobian.shape
    gram_n = damping * np.eye(n) + jacobian.T @ jacobian
    gram_m = damping * np.eye(m) + jacobian @ jacobian.T
    try:
        np.linalg.solve(gram_n, jacobian)
        printed = True
    except ValueError:
        printed = False
    via_n = np.linalg.solve(gram_n, jacobian.T)
    via_m = jacobian.T @ np.linalg.inv(gram_m)
    theta_dot, _ = coherence(jacobian, np.zeros(n), x_dot, np.ones(n), np.full(m, damping))
    library = np.asarray(damped_least_squares(jacobian, x_dot, damping))
    expected = via_m @ x_dot
    bound = ERROR_FACTOR * (m + n) * EPS * np.linalg.cond(gram_n)
    return {
        "printed_defined": printed,
        "forms_gap": np.abs(via_n - via_m).max(),
        "forms_bound": bound * np.abs(via_m).max(),
        "coherence_gap": np.abs(np.asarray(theta_dot) - expected).max(),
        "dls_gap": np.abs(library - expected).max(),
        "coherence_bound": bound * np.abs(expected).max(),
    }


@dataclass(frozen=True)
class HBVite(Experiment):
    """Fig. 1 and the errata of section 2.2.1 and eq. (29). Fields: `steps` of each
    discrete reach; `postures_deg`, the hoap2_arm configurations whose Jacobians
    test eq. (29) (a generic one and the stretched arm, q = 0, where J has rank 2)."""

    id: ClassVar[str] = "hb-vite"
    title: ClassVar[str] = "Hersch-Billard Fig. 1: VITE dynamics; eq. 29"
    seed: ClassVar[str] = "hersch-billard-2008, section 2.2.1, Fig. 1; section 3.7, eq. 29"
    description: ClassVar[str] = (
        "VITE reaches (eq. 3 and its discrete form, eqs. 19-20, 25) for several alpha, beta "
        "(Fig. 1), with the measured overshoot beside the no-overshoot conditions: the "
        "seed's defaults alpha = 0.08, beta = 0.03 violate its own alpha > 4 beta and "
        "overshoot. Eq. 29's damped least-squares inverse as printed is dimensionally "
        "undefined; its corrected form is what the coherence projection (eq. 14) gives."
    )

    steps: int = 500
    postures_deg: tuple = ((30.0, -60.0, 20.0, -70.0), (0.0, 0.0, 0.0, 0.0))

    def run(self, config: ExperimentConfig) -> Result:
        table = pairs()
        grid = np.arange(self.steps * GRID_PER_STEP + 1) / GRID_PER_STEP
        discrete, smooth, at_peak = [], [], []
        for alpha, beta in table:
            vite = Vite(alpha, beta)
            positions, _ = _rollout(vite, jnp.zeros(1), jnp.zeros(1), jnp.ones(1), self.steps)
            discrete.append(np.asarray(positions)[:, 0])
            t_peak = float(Vite(alpha, beta).continuous_peak_time())
            seen = t_peak < grid[-1]  # False for NaN
            extra = t_peak if seen else grid[1] / 2  # one solve: the grid and t_peak
            times = np.sort(np.append(grid, extra))
            values = np.asarray(continuous(vite, times))
            index = int(np.searchsorted(times, extra))
            smooth.append(np.delete(values, index))
            at_peak.append(values[index] if seen else np.nan)
        half = Vite(*DEFAULT, tau=0.5)
        fine, _ = _rollout(half, jnp.zeros(1), jnp.zeros(1), jnp.ones(1), 2 * self.steps)
        arm = plants.get("hoap2_arm")
        x_dot = np.array([0.3, -0.2, 0.1])  # m/step, any direction
        cases = [
            dls_case(np.asarray(_jacobian(arm, jnp.deg2rad(jnp.asarray(q)))), eps, x_dot)
            for q in self.postures_deg
            for eps in DAMPINGS
        ]
        return {
            "pairs": table,
            "discrete": np.stack(discrete),
            "continuous": np.stack(smooth),
            "grid": grid,
            "peak_time": np.array([float(Vite(a, b).continuous_peak_time()) for a, b in table]),
            "at_peak": np.array(at_peak),
            "closed_form_overshoot": np.array(
                [float(Vite(a, b).continuous_overshoot()) for a, b in table]
            ),
            "discrete_predicted": np.array([bool(Vite(a, b).overshoots()) for a, b in table]),
            "continuous_predicted": np.array([a < 4 * b for a, b in table]),
            "half_step": np.asarray(fine)[:, 0],
            "boundary_alpha": BOUNDARY_ALPHAS,
            "boundary_beta": np.asarray(_critical_betas(BOUNDARY_ALPHAS)),
            "jacobian_shape": np.array(_jacobian(arm, jnp.zeros(4)).shape),
            **{key: np.array([c[key] for c in cases]) for key in cases[0]},
        }

    def checks(self, result: Result) -> list[Check]:
        table = result["pairs"]
        discrete_over = result["discrete"].max(axis=1) - 1
        continuous_over = np.fmax(result["continuous"].max(axis=1), result["at_peak"]) - 1
        default = int(np.flatnonzero(np.all(table == DEFAULT, axis=1))[0])
        underdamped = np.isfinite(result["at_peak"])
        m, n = (int(s) for s in result["jacobian_shape"])
        # First order: the tau = 1 and tau = 1/2 gaps to eq. (3) at the integer times.
        coarse_gap = np.abs(
            result["discrete"][default] - result["continuous"][default, ::GRID_PER_STEP]
        )
        fine_gap = np.abs(result["half_step"][::2] - result["continuous"][default, ::GRID_PER_STEP])
        order_ratio = coarse_gap.max() / fine_gap.max()
        return [
            count_check(
                "invariant",
                "discrete overshoot iff the derived condition fails",
                "the discrete reach overshoots (max r > r_T) exactly for the pairs with "
                "alpha + alpha beta < 2 - 2 sqrt(1 - alpha) violated (`Vite.overshoots`)",
                (discrete_over > 0) == result["discrete_predicted"],
                note="overshoot [fraction of the distance] per (alpha, beta): "
                + _by_pair(table, discrete_over),
            ),
            count_check(
                "invariant",
                "continuous overshoot iff alpha < 4 beta",
                f"eq. (3) overshoots by more than the ODE tolerance {ODE_TOL:g} exactly for "
                "alpha < 4 beta",
                (continuous_over > ODE_TOL) == result["continuous_predicted"],
                note="overshoot per (alpha, beta): " + _by_pair(table, continuous_over),
            ),
            invariant(
                "continuous overshoot closed form",
                "r(pi / omega_d) - r_T = exp(-pi zeta / sqrt(1 - zeta^2)) for the underdamped "
                "pairs, within the ODE tolerance",
                float(
                    np.abs(
                        result["at_peak"][underdamped]
                        - 1
                        - result["closed_form_overshoot"][underdamped]
                    ).max()
                ),
                "<=",
                ODE_TOL,
            ),
            invariant(
                "discrete form is first order in tau",
                "max |r_tau - r(t)| at tau = 1 over that at tau = 1/2 (defaults), 2 for a "
                "first-order method",
                float(order_ratio),
                "in range",
                (1.8, 2.2),
                note=f"gaps {coarse_gap.max():.3g} and {fine_gap.max():.3g}",
            ),
            invariant(
                "eq. (29) corrected: both forms agree",
                "max |(eps I_n + J^T J)^-1 J^T - J^T (eps I_m + J J^T)^-1| <= its "
                "forward-error bound 20 (m + n) eps cond |J^*| (margin: gap / bound, worst case)",
                float((result["forms_gap"] / result["forms_bound"]).max()),
                "<=",
                1.0,
                note=f"hoap2_arm J at {len(result['forms_gap'])} (posture, eps) cases, eps in "
                f"{DAMPINGS}; the stretched arm's J has rank 2",
            ),
            invariant(
                "coherence gives the DLS inverse (eq. 14 -> eq. 29)",
                "coherence(J, 0, x_dot_d, W_theta^-1 = I, W_x^-1 = eps I) and "
                "damped_least_squares(J, x_dot_d, eps) = J^T (eps I + J J^T)^-1 x_dot_d within "
                "the forward-error bound (gap / bound, worst case of both)",
                float(
                    (
                        np.fmax(result["coherence_gap"], result["dls_gap"])
                        / result["coherence_bound"]
                    ).max()
                ),
                "<=",
                1.0,
            ),
            seed(
                "Fig. 1's defaults do not overshoot",
                SEED_VITE,
                float(discrete_over[default]),
                "<=",
                0.0,
                note=f"overshoot of alpha = 0.08, beta = 0.03 from rest, as a fraction of the "
                f"distance: discrete (tau = 1 step) {discrete_over[default]:.4g}, continuous "
                f"{continuous_over[default]:.4g} (closed form "
                f"{result['closed_form_overshoot'][default]:.4g}). alpha = 0.08 < 4 beta = "
                "0.12: damping ratio sqrt(2/3); the discrete form needs alpha + alpha beta <= "
                "2 - 2 sqrt(1 - alpha), i.e. beta <= "
                f"{table[2, 1] / CRITICAL_FRACTION:.4g} at alpha = 0.08.",
                erratum="The text states that alpha > 4 beta avoids overshoot and uses alpha = "
                "0.08, beta = 0.03 throughout, which violate it (0.08 < 0.12): those defaults "
                "are underdamped and overshoot the target in both forms; alpha >= 4 beta (or "
                f"beta <= {table[2, 1] / CRITICAL_FRACTION:.4g} at alpha = 0.08 in the discrete "
                "form) would not.",
            ),
            seed(
                "eq. (29) as printed",
                SEED_EQ29,
                m,
                "==",
                0,
                expected=n,
                note=f"rows of J (m = {m}) that the n x n inverse (n = {n}) of (eps I_n + J^T "
                f"J)^-1 J must match: the product is undefined (NumPy raised for "
                f"{int((~result['printed_defined']).sum())} of {result['printed_defined'].size} "
                "cases). The invariants 'eq. (29) corrected' hold.",
                erratum="Eq. (29) prints J^* = (eps I_n + J^T J)^-1 J, an n x n matrix times "
                "the m x n J; the DLS inverse is (eps I_n + J^T J)^-1 J^T = J^T (eps I_m + J "
                "J^T)^-1 (n x m).",
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """fig1.png: r(t) per (alpha, beta), discrete (markers) and continuous (lines);
        the (alpha, beta) plane with both no-overshoot boundaries."""
        figure = Figure(figsize=(12, 4.5), layout="constrained")
        paths, plane = figure.subplots(1, 2)
        steps = np.arange(result["discrete"].shape[1])
        for k, (alpha, beta) in enumerate(result["pairs"]):
            color = f"C{k}"
            paths.plot(
                result["grid"],
                result["continuous"][k],
                color=color,
                label=f"alpha = {alpha:g}, beta = {beta:.4g}",
            )
            paths.plot(steps[::10], result["discrete"][k, ::10], ".", color=color)
        paths.axhline(1.0, color="0.6", lw=0.8)
        paths.set(xlabel="step", ylabel="r", title="VITE from rest (line: eq. 3; dots: discrete)")
        paths.legend(fontsize="small")
        alphas = result["boundary_alpha"]
        plane.plot(alphas, alphas / 4, label="continuous: beta = alpha / 4")
        plane.plot(
            alphas,
            result["boundary_beta"],
            label="discrete (tau = 1): critical beta",
        )
        plane.plot(*result["pairs"].T, "ko")
        plane.set(
            xlabel="alpha [1/step]",
            ylabel="beta [1/step]",
            xscale="log",
            yscale="log",
            title="no overshoot below each curve",
        )
        plane.legend(fontsize="small")
        path = Path(folder) / "fig1.png"
        figure.savefig(path, dpi=90)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per (alpha, beta): the overshoot of both forms and the closed form."""
        return {
            "Fig. 1 overshoot [fraction of the distance]": {
                "alpha": result["pairs"][:, 0],
                "beta": result["pairs"][:, 1],
                "discrete": result["discrete"].max(axis=1) - 1,
                "continuous": result["continuous"].max(axis=1) - 1,
                "closed form": result["closed_form_overshoot"],
            }
        }


def _by_pair(table: np.ndarray, values: np.ndarray) -> str:
    return ", ".join(f"({a:g}, {b:.4g}): {v:.3g}" for (a, b), v in zip(table, values, strict=True))


register(HBVite())
