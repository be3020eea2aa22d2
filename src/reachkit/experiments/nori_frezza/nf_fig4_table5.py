"""Nori & Frezza 2005, Fig. 4 and Table 5: optimal positioning of the convergence points.

Section 7 (Prop. 9): with K = n + 1 primitives whose convergence points z_f^k are
realized with i.i.d. zero-mean errors Delta_k (covariance Sigma_Delta), the final
error e = sum_k lambda_k(z_f) Delta_k (eq. 37) has E[e e^T] = Sigma_Delta
E[lambda^T lambda] (eq. 38), and under |det Lambda^{-1}| = 1 the regular simplex of
eq. (39) minimizes it. Section 8 applies it to the planar arm with l1 = l2 = 0.5,
whose reachable set is the unit disk: Fig. 4 and Table 5 give the three points.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from matplotlib.figure import Figure

from ...control.primitives.convergence_points import (
    combinator_matrix,
    combinators,
    convergence_error,
    error_covariance,
    expected_combinator_energy,
    minimum_combinator_energy,
    optimal_convergence_points,
    placement_invariants,
    random_placement,
    sample_targets,
    table5_points,
)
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

N = 2  # dimension of y_f (the planar hand position)
MC_SIGMAS = 5.0  # MC tolerance: standard errors of the sample covariance
DET_TOLERANCE = 1e-9
INVARIANT_TOLERANCE = 1e-9
ENERGY_ROUND_OFF = 1e-12  # E[lambda^T lambda] of the optimum vs its closed form
TABLE5_CLAIM = (
    "Table 5: z_f^1 = 3^(-1/4) [0, -sqrt(2/3), 0, 0], z_f^2 = 3^(-1/4) [-1/sqrt(2), "
    "1/sqrt(6), 0, 0], z_f^3 = 3^(-1/4) [1/sqrt(2), 1/sqrt(6), 0, 0]; any other geometry "
    "obtained with an orthogonal transformation would have the same minimum cost"
)
SPACING_CLAIM = (
    "Interestingly, all these solutions are characterized by equally spaced convergence points"
)


@dataclass(frozen=True)
class NFFig4Table5(Experiment):
    """Optimal convergence points for targets uniform on the unit disk (n = 2).

    Targets y_f uniform on the unit disk (the reachable set of the l1 = l2 = 0.5 arm;
    section 8), z_f^k = [y_f^k, 0] compared in the plane. Optimal points: eq. (39)
    with L the upper Cholesky factor of M, Q = I (`optimal_convergence_points(2)`).

    Monte Carlo of eq. (38): `n_targets` targets (100,000; `quick_targets` = 20,000
    with --quick; full: `full_targets` = 1,000,000, because the seed states no sample
    size and ten times the targets shrink the Monte Carlo's standard errors by
    sqrt(10): the check resolves a sqrt(10) times smaller error of eq. (38)) and, per
    target, three Gaussian errors Delta_k ~ N(0, Sigma_Delta) with `sigma_delta` (the
    seed gives none; our choice: 1 cm and 2 cm standard deviations, correlation
    0.3, in m^2). The sample E[e e^T] must match Sigma_Delta E[lambda^T lambda] (the
    closed form, scaled by `prediction_scale`, 1 for the true prediction) within
    `MC_SIGMAS` standard errors per entry. Baseline: `n_random` = 200 random
    placements with |det Lambda^{-1}| = 1 (`random_placement`, centroid ~ N(0, 0.5^2 I));
    their expected error variance E[e^T e] = tr(Sigma_Delta) E[lambda^T lambda]
    (closed form) against the optimum's. Seeded by `rng_seed`.
    """

    id: ClassVar[str] = "nf-fig4-table5"
    title: ClassVar[str] = "Nori-Frezza Fig. 4 / Table 5: optimal positioning of convergence points"
    seed: ClassVar[str] = (
        "nori-frezza-2005-motion-primitives: section 7, section 8, Fig. 4, Table 5"
    )
    description: ClassVar[str] = (
        "Section 7 (Prop. 9, eqs. (37)-(39)) and section 8 (Fig. 4, Table 5): where to "
        "place the K = n + 1 convergence points so that errors in realizing them spread "
        "least to the final state. A Monte Carlo of eq. (38) confirms the closed-form "
        "expected error, and the regular simplex of eq. (39) is compared with random "
        "placements and with the points Table 5 prints."
    )

    n_targets: int = 100_000
    quick_targets: int = 20_000
    full_targets: int = 1_000_000
    n_random: int = 200
    sigma_delta: tuple[tuple[float, float], tuple[float, float]] = (
        (1e-4, 0.3 * 1e-2 * 2e-2),
        (0.3 * 1e-2 * 2e-2, 4e-4),
    )
    prediction_scale: float = 1.0
    rng_seed: int = 0

    def counts(self, size: str) -> dict[str, int]:
        """The Monte Carlo's number of targets at `size` (one of `SIZES`)."""
        targets = by_size(
            size, quick=self.quick_targets, default=self.n_targets, full=self.full_targets
        )
        return {"targets": targets}

    def work(self, size: str) -> float:
        """The Monte Carlo's targets: its cost is linear in them (the n_random
        placements are a fixed cost of milliseconds)."""
        return float(self.counts(size)["targets"])

    def run(self, config: ExperimentConfig) -> Result:
        """Optimal points, Monte Carlo of eq. (38), random placements."""
        rng = np.random.default_rng(self.rng_seed)
        sigma = np.asarray(self.sigma_delta, dtype=float)
        optimal = optimal_convergence_points(N)
        size = self.counts(config.size)["targets"]
        targets = sample_targets(rng, N, size)
        weights = combinators(optimal, targets)
        errors = rng.multivariate_normal(np.zeros(N), sigma, size=(size, N + 1))
        e = convergence_error(weights, errors)
        products = e[:, :, None] * e[:, None, :]
        mc_cov = products.mean(axis=0)
        mc_se = products.std(axis=0, ddof=1) / np.sqrt(size)
        predicted = self.prediction_scale * error_covariance(optimal, sigma)
        random = np.stack([random_placement(rng, N) for _ in range(self.n_random)])
        random_energy = np.array([expected_combinator_energy(p) for p in random])
        random_det = np.array([abs(np.linalg.det(combinator_matrix(p))) for p in random])
        return {
            "optimal_points": optimal,
            "table5_points": table5_points(),
            "sigma_delta": sigma,
            "n_targets": np.asarray(size),
            "mc_error_mean": e.mean(axis=0),
            "mc_error_covariance": mc_cov,
            "mc_standard_error": mc_se,
            "mc_combinator_energy": np.mean(np.sum(weights**2, axis=1)),
            "predicted_error_covariance": predicted,
            "optimal_energy": np.asarray(expected_combinator_energy(optimal)),
            "minimum_energy": np.asarray(minimum_combinator_energy(N)),
            "optimal_det": np.asarray(abs(np.linalg.det(combinator_matrix(optimal)))),
            "random_points": random,
            "random_energy": random_energy,
            "random_det": random_det,
            "random_variance": np.trace(sigma) * random_energy,
            "optimal_variance": np.asarray(np.trace(sigma) * expected_combinator_energy(optimal)),
        }

    def checks(self, result: Result) -> list[Check]:
        """Invariants: eq. (38) by Monte Carlo, no random placement beats the optimum,
        the random placements satisfy |det Lambda^-1| = 1, the optimum attains Appendix
        F's minimum, |det Lambda| = 1. Seed: Table 5 up to an orthogonal map; equal
        spacing."""
        z = np.abs(result["mc_error_covariance"] - result["predicted_error_covariance"])
        sigmas = float(np.max(z / result["mc_standard_error"]))
        margin = float(np.min(result["random_energy"]) - result["optimal_energy"])
        det_err = abs(float(result["optimal_det"]) - 1.0)
        ours = placement_invariants(result["optimal_points"])
        printed = placement_invariants(result["table5_points"])
        gaps = [
            np.max(np.abs(ours.distances - printed.distances)),
            np.max(np.abs(ours.norms - printed.norms)),
            abs(ours.centroid_norm - printed.centroid_norm),
            abs(ours.volume - printed.volume),
        ]
        gap = float(max(gaps))
        spread = float(ours.distances.max() - ours.distances.min())
        return [
            invariant(
                "eq. 38 by Monte Carlo [standard errors]",
                f"largest |MC E[e e^T] - Sigma_Delta E[lambda^T lambda]| <= {MC_SIGMAS:g} "
                f"standard errors per entry ({int(result['n_targets'])} targets)",
                sigmas,
                "<=",
                MC_SIGMAS,
            ),
            invariant(
                "optimum beats random placements",
                f"min over {len(result['random_energy'])} random placements of "
                "E[lambda^T lambda] - optimum's >= 0 (up to round-off)",
                margin,
                ">=",
                -ENERGY_ROUND_OFF,
                note=f"optimum E[lambda^T lambda] = {float(result['optimal_energy']):.6f}; "
                f"best random {float(np.min(result['random_energy'])):.6f}",
            ),
            invariant(
                "random placements |det Lambda^-1| = 1",
                "largest | |det Lambda^-1| - 1 | of the random placements (the constraint "
                "of Prop. 9 that the optimum is compared under)",
                float(np.max(np.abs(result["random_det"] - 1.0))),
                "<=",
                DET_TOLERANCE,
            ),
            invariant(
                "optimum attains Appendix F's minimum",
                "E[lambda^T lambda] of eq. (39)'s points = the closed-form minimum of Appendix F",
                float(result["optimal_energy"]),
                "==",
                ENERGY_ROUND_OFF,
                expected=float(result["minimum_energy"]),
            ),
            invariant(
                "optimum |det Lambda| = 1",
                "| |det Lambda| - 1 | of eq. (39)'s points (Note 11)",
                det_err,
                "<=",
                DET_TOLERANCE,
            ),
            seed(
                "Table 5 up to an orthogonal map",
                TABLE5_CLAIM,
                gap,
                "<=",
                INVARIANT_TOLERANCE,
                note="largest gap between the orthogonal invariants (sorted pairwise "
                "distances, norms, centroid, |det Lambda|) of ours and Table 5's: edges "
                f"{np.round(ours.distances, 6).tolist()} vs "
                f"{np.round(printed.distances, 6).tolist()}, centroid "
                f"{ours.centroid_norm:.2g} vs {printed.centroid_norm:.2g}, |det Lambda| "
                f"{ours.volume:.6f} vs {printed.volume:.6f}. Table 5's z_f^k = [y_f^k, 0] "
                "in R^4 are compared as embedded, velocity components zero.",
            ),
            seed(
                "equally spaced convergence points",
                SPACING_CLAIM,
                spread,
                "<=",
                INVARIANT_TOLERANCE,
                note=f"spread (largest - smallest) of the edges "
                f"{np.round(ours.distances, 9).tolist()}; regular simplex: all edges "
                "sqrt(2) 3^(-1/4).",
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 4: the unit disk, the optimal points, Table 5's, the 4 most compact of
        the random placements (dotted triangles)."""
        figure = Figure(figsize=(6, 6), layout="constrained")
        ax = figure.subplots()
        circle = np.linspace(0, 2 * np.pi, 361)
        ax.plot(np.cos(circle), np.sin(circle), "k-", lw=1, label="reachable set (unit disk)")
        random = result["random_points"]
        compact = np.argsort(np.abs(random).max(axis=(1, 2)))[:4]  # the 4 that fit the view
        for k, points in enumerate(random[compact]):
            closed = np.vstack([points, points[:1]])
            ax.plot(*closed.T, ":", marker=".", color="0.6", label="random" if k == 0 else None)
        opt = np.vstack([result["optimal_points"], result["optimal_points"][:1]])
        ax.plot(*opt.T, "C0-o", label="optimal (eq. 39)")
        t5 = result["table5_points"][:, :N]
        ax.plot(*t5.T, "C3x", markersize=10, label="Table 5 (as printed)")
        ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", xlim=(-1.6, 1.6), ylim=(-1.6, 1.6))
        ax.set_title("Fig. 4: optimal convergence points, unit disk (n = 2)", fontsize="medium")
        ax.legend(fontsize="small", loc="lower right")
        path = Path(folder) / "fig4.png"
        figure.savefig(path, dpi=110)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """The convergence points: ours (eq. 39) and Table 5's (position part)."""
        opt, t5 = result["optimal_points"], result["table5_points"]
        return {
            "convergence points": {
                "k": np.arange(1, N + 2),
                "ours x": opt[:, 0],
                "ours y": opt[:, 1],
                "Table 5 x": t5[:, 0],
                "Table 5 y": t5[:, 1],
                "|z_f^k|": np.linalg.norm(opt, axis=1),
            },
            "error variance E[e^T e] [m^2]": {
                "placement": np.array(["optimal", "best random", "median random"]),
                "value": np.array(
                    [
                        float(result["optimal_variance"]),
                        float(np.min(result["random_variance"])),
                        float(np.median(result["random_variance"])),
                    ]
                ),
            },
        }


register(NFFig4Table5())
