"""Hersch & Billard 2008, sections 3.8 and 5.1, Figs. 7-9: spurious attractors of the
multi-referential controller, the failure ratio against gamma in several length units,
and the slowly decaying gamma that removes the failures."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import jax
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ...analysis.convergence import (
    CHUNK,
    MAX_STEPS,
    MIN_BATCH,
    TOL,
    converge,
    initial_states,
    random_problems,
    rest_residuals,
    settling_steps,
)
from ...control.multiref import analytic_manifold, lever_lengths
from ...control.multiref.controller import MultiReferential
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
from ..chunks import run_chunks
from ..reach_checks import finite_check
from . import SEED_LENGTH_UNIT

#: The length units [m] in which W_x^-1 = I and gamma are expressed, with the authors'
#: link-length joint weights (shared/reference/hoap2_arm.md) as a third variant.
VARIANTS = ("m", "cm", "authors")
LENGTH_UNITS = {"m": 1.0, "cm": SEED_LENGTH_UNIT, "authors": 1.0}
VARIANT_LABELS = {
    "m": "metres",
    "cm": "centimetres",
    "authors": "metres, base 0.1 / lever lengths",
}
SEED_ONSET = 0.035  # Fig. 7's caption
JOINTS = ("SFE", "SAA", "SHR", "EB")
ONSET_CLAIM = (
    "Fig. 7: for a very small gamma all reaching tasks succeed; at gamma = 0.035 "
    "spurious attractors appear"
)
FIG8_CLAIM = (
    "Figure 8 shows the location of the targets that could not be reached. They almost all "
    "lie in the vicinity of lower boundary of the workspace. The region of unreachable "
    "targets is centered around a fully downward stretched vertical arm position. As "
    "illustrated in Fig. 8, this region grows with gamma. (section 5.1, Fig. 8)"
)
FIG8_NAME = "Fig. 8: unreached targets around the downward stretched arm"
#: Our reading of Fig. 8's "almost all" (the seed gives no number): this fraction of
#: the unreached targets lies nearer the downward stretched hand than half the targets.
ALMOST_ALL = 0.9


@dataclass(frozen=True)
class HBFig7(Experiment):
    """Random reaches of hoap2_arm (section 5.1) for a grid of gamma in three weight
    variants, and a decaying gamma (section 3.8).

    Problems: `random_problems` (starts uniform in the joint box, targets K of
    configurations uniform in the box, so reachable). Criterion: |K(theta) - x_T| <
    `tol` = 1 mm within `max_steps` = 2000 steps (`reachkit.analysis.convergence`; the
    seed states none). Controller: `MultiReferential` with the seed's VITE (alpha 0.08,
    beta 0.03, tau 1), joint-limit avoidance (eq. 28) and W_x^-1 = I in the variant's
    length unit. gamma = 0 (pure joint control) is the same controller in every variant
    and runs once. Decay: `decay` = 0.995 per step (a time constant of 200 steps,
    longer than a reach's settling of about 150 steps, so the reach starts with the
    nominal weights, while gamma falls by 4e-5 within max_steps, far below any onset),
    at `decay_gamma` in `attractor_variant`. `attractor_variant` ("cm") is the variant
    whose failures the decay, Fig. 8 and Fig. 9 show (the checks report each variant's
    onset: in metres W_x is 10^4 times smaller relative to W_theta than in centimetres at
    the same gamma, so failures need a far larger gamma); Fig. 9 shows its attractors at
    gamma = `fig9_gamma` (the seed's 0.05), Fig. 8 its and the metres' unreached targets.
    """

    id: ClassVar[str] = "hb-fig7"
    title: ClassVar[str] = "Hersch-Billard Figs. 7-9: spurious attractors against gamma"
    seed: ClassVar[str] = (
        "hersch-billard-2008-multireferential-reaching, sections 3.8 and 5.1, Figs. 7-9"
    )
    description: ClassVar[str] = (
        "Section 5.1 (Figs. 7-9): random reaches of the 4-DOF arm from start "
        "configurations uniform in the joint box to reachable targets, for a grid of "
        "gamma (eq. 28) with W_x^-1 = I in metres, in centimetres and with the authors' "
        "link-length joint weights; the failure ratio, the unreached targets and the "
        "spurious attractors (eq. 36), and the slowly decaying gamma of section 3.8."
    )

    gammas: tuple[float, ...] = tuple(np.round(np.linspace(0.0, 0.1, 11), 3))
    decay: float = 0.995
    decay_gamma: float = 0.1
    attractor_variant: str = "cm"
    fig9_gamma: float = 0.05
    fig8_gammas: tuple[float, ...] = (0.05, 0.07, 0.1)
    tol: float = TOL
    max_steps: int = MAX_STEPS
    key: int = 0
    full_problems: int = 2_000_000
    full_chunk: int = 65536

    def sizes(self, size: str) -> dict[str, object]:
        """Problems per run, problems per saved chunk, the batch of `converge` (each of
        its STREAMS streams keeps up to that many trajectories live), the gamma grid of
        `attractor_variant` and that of the other variants at `size` (coarser below
        full: they fail far less)."""
        coarse = (self.fig9_gamma, self.decay_gamma)
        return {
            "problems": by_size(size, quick=48, default=256, full=self.full_problems),
            "chunk": by_size(size, quick=16, default=256, full=self.full_chunk),
            "batch": by_size(size, quick=MIN_BATCH, default=64, full=CHUNK),
            "gammas": by_size(size, quick=(0.0,) + coarse, default=self.gammas, full=self.gammas),
            "other_gammas": by_size(
                size, quick=(self.decay_gamma,), default=coarse, full=self.gammas
            ),
        }

    def runs(self, size: str) -> list[tuple[str, float, float]]:
        """(variant, gamma, decay) of every run at `size`: gamma = 0 once ("joint"), each
        variant's positive gammas, and the decaying run."""
        sizes = self.sizes(size)
        runs = [("joint", 0.0, 1.0)]
        for variant in VARIANTS:
            grid = sizes["gammas" if variant == self.attractor_variant else "other_gammas"]
            runs += [(variant, float(g), 1.0) for g in grid if g > 0]
        return runs + [(self.attractor_variant, self.decay_gamma, self.decay)]

    def work(self, size: str) -> float:
        """Trajectories: problems x runs."""
        return float(self.sizes(size)["problems"] * len(self.runs(size)))

    def controller(self, manifold, variant: str, gamma: float, decay: float):
        """The run's `MultiReferential`."""
        base = 0.1 / lever_lengths(manifold.chain) if variant == "authors" else None
        unit = LENGTH_UNITS.get(variant, 1.0)
        return MultiReferential(
            manifold, gamma=gamma, length_unit=unit, base=base, gamma_decay=decay
        )

    def run(self, config: ExperimentConfig) -> Result:
        """All runs on the same problems, chunk by chunk (resumable at full size)."""
        if not ({self.decay_gamma, self.fig9_gamma} <= set(self.gammas) and 0.0 in self.gammas):
            raise ValueError(f"gammas {self.gammas} must hold 0, decay_gamma and fig9_gamma")
        arm = plants.get("hoap2_arm")
        manifold = analytic_manifold(arm)
        sizes = self.sizes(config.size)
        runs = self.runs(config.size)
        controllers = [self.controller(manifold, *run) for run in runs]
        fig9 = runs.index((self.attractor_variant, self.fig9_gamma, 1.0))
        chunk, batch = sizes["chunk"], sizes["batch"]
        key = jax.random.PRNGKey(self.key)

        def simulate(index: np.ndarray) -> dict[str, np.ndarray]:
            starts, targets = random_problems(arm, len(index), jax.random.fold_in(key, index[0]))
            states = initial_states(controllers[0], starts, targets)
            out = {"starts": starts, "targets": targets, "reached": [], "steps": []}
            rest_ok = np.ones(len(index), bool)
            speed = np.zeros(len(index))
            finite = np.ones(len(index), bool)
            for i, controller in enumerate(controllers):
                result = converge(
                    controller, states, max_steps=self.max_steps, tol=self.tol, chunk=batch
                )
                out["reached"].append(result.reached)
                out["steps"].append(result.steps.astype(np.int16))
                finite &= np.isfinite(result.theta).all(axis=1)
                failed = np.flatnonzero(~result.reached)
                final = jax.tree.map(lambda leaf, f=failed: leaf[f], result.state)
                residual, bound, clipped = rest_residuals(controller, final)
                rest_ok[failed] &= (residual <= bound) & ~clipped
                speed[failed] = np.maximum(
                    speed[failed], np.abs(final.theta_dot).max(axis=1, initial=0.0)
                )
                if i == fig9:
                    out["fig9_theta"] = result.theta
                    out["fig9_theta_target"] = result.theta_target
            out["reached"] = np.stack(out["reached"], axis=1)
            out["steps"] = np.stack(out["steps"], axis=1)
            return {**out, "rest_ok": rest_ok, "rest_speed": speed, "finite": finite}

        manifest = {"size": config.size, **asdict(self)}
        indices = np.arange(sizes["problems"])
        out = run_chunks(indices, simulate, config.chunks, chunk, config=manifest)
        failures = (~out["reached"]).sum(axis=0)
        reach = float(lever_lengths(arm)[0])  # shoulder to hand, arm stretched
        out.update(
            {
                "run_variant": np.array([r[0] for r in runs]),
                "run_gamma": np.array([r[1] for r in runs]),
                "run_decay": np.array([r[2] for r in runs]),
                "failures": failures,
                "failure_ratio": failures / sizes["problems"],
                "fig9_run": np.asarray(fig9),
                "lower": np.asarray(arm.lower),
                "upper": np.asarray(arm.upper),
                "settling_steps": np.asarray(
                    settling_steps(controllers[0].vite, 2 * reach, self.tol)
                ),
                "tol": np.asarray(self.tol),
                "max_steps": np.asarray(self.max_steps),
            }
        )
        return out

    # ------------------------------------------------------------------ checks

    def _curve(self, result: Result, variant: str) -> tuple[np.ndarray, np.ndarray]:
        """(gammas, failure ratios) of a variant at constant gamma (gamma = 0 shared)."""
        variants, gammas = result["run_variant"], result["run_gamma"]
        decays, ratio = result["run_decay"], result["failure_ratio"]
        rows = ((variants == variant) | (variants == "joint")) & (decays == 1.0)
        order = np.argsort(gammas[rows])
        return gammas[rows][order], ratio[rows][order]

    def _onset(self, result: Result, variant: str) -> float:
        """The smallest gamma of the grid with a failure (inf if none)."""
        gammas, ratio = self._curve(result, variant)
        return float(gammas[ratio > 0].min()) if np.any(ratio > 0) else np.inf

    def _fig8_rows(self, result: Result, variant: str) -> list[tuple[float, int]]:
        """(gamma, run index) of the constant-gamma runs of `variant` at `fig8_gammas`
        that the run holds."""
        variants, gammas, decays = result["run_variant"], result["run_gamma"], result["run_decay"]
        rows = []
        for gamma in self.fig8_gammas:
            found = np.flatnonzero((variants == variant) & (gammas == gamma) & (decays == 1.0))
            rows += [(gamma, int(found[0]))] if found.size else []
        return rows

    def _fig8_check(self, result: Result) -> Check:
        """Fig. 8's claim beside where the unreached targets of `attractor_variant` (its
        `fig8_gammas`, pooled) lie relative to the hand of the arm stretched straight
        down (along gravity, -z), p_down = (0, 0, -(l1 + l2)) from the shoulder."""
        reach = float(lever_lengths(plants.get("hoap2_arm"))[0])
        targets = result["targets"]
        distance = np.linalg.norm(targets - np.array([0.0, 0.0, -reach]), axis=1)
        median = float(np.median(distance))
        per_gamma, unreached = [], []
        for gamma, row in self._fig8_rows(result, self.attractor_variant):
            failed = ~result["reached"][:, row]
            unreached.append(failed)
            spread = f"{1e3 * np.median(distance[failed]):.0f} mm" if failed.any() else "-"
            per_gamma.append(f"gamma {gamma:g}: {int(failed.sum())} ({spread})")
        failed = np.any(unreached, axis=0) if unreached else np.zeros(len(targets), bool)
        if not failed.any():
            note = "no target unreached in these runs"
            return seed(FIG8_NAME, FIG8_CLAIM, np.nan, ">=", ALMOST_ALL, note=note)
        near = float(np.mean(distance[failed] < median))
        lower = float(np.mean(targets[failed, 2] < 0))
        radius = float(np.median(np.linalg.norm(targets[failed], axis=1))) / reach
        return seed(
            FIG8_NAME,
            FIG8_CLAIM,
            near,
            ">=",
            ALMOST_ALL,
            note=f"fraction of the {int(failed.sum())} targets unreached from some start "
            f"({VARIANT_LABELS[self.attractor_variant]}, gamma in {self.fig8_gammas} where "
            f"run) nearer p_down = (0, 0, -{reach:g}) m than the median target "
            f"({1e3 * median:.0f} mm; 0.5 if they lay like all targets); 'almost all' read "
            f"as >= {ALMOST_ALL}. Unreached per gamma (median distance to p_down): "
            + "; ".join(per_gamma)
            + f". Below the shoulder (z < 0): {lower:.2f} of them; median |x_T| / (l1 + l2) "
            f"= {radius:.2f} (1 on the workspace boundary).",
        )

    def _decay_rows(self, result: Result) -> tuple[int, int]:
        variants, gammas, decays = result["run_variant"], result["run_gamma"], result["run_decay"]
        same = (variants == self.attractor_variant) & (gammas == self.decay_gamma)
        return int(np.flatnonzero(same & (decays == 1.0))[0]), int(
            np.flatnonzero(same & (decays < 1.0))[0]
        )

    def checks(self, result: Result) -> list[Check]:
        """Invariants: no failure at gamma = 0, finite, failures at rest on an eq. (36)
        point, decay no worse than constant gamma. Seed: Fig. 7's onset per variant, the
        decay removing the failures, eq. (36)'s transpose (an erratum)."""
        failures = result["failures"]
        variants = result["run_variant"]
        n = result["reached"].shape[0]
        constant, decaying = self._decay_rows(result)
        joint = failures[variants == "joint"]
        n_failed = int((~result["reached"]).sum())
        checks = [
            invariant(
                "failures at gamma = 0 (pure joint control)",
                "0: the joint VITE alone converges in the convex joint box (section 3.6)",
                float(joint.sum()),
                "==",
                0,
                expected=0,
                note=f"{n} trajectories",
            ),
            finite_check(result["finite"], "every trajectory's final configuration is finite"),
            count_check(
                "invariant",
                "failed trajectories end on an eq. (36) fixed point",
                "|eq. (36) residual (J^T)| <= its bound from the residual velocities "
                "(rest_residual_bound) at every failed final state, joint stops inactive",
                result["rest_ok"],
                note=f"{n_failed} failed trajectories in all runs; largest final |theta_dot| "
                f"{result['rest_speed'].max():.2e} rad/step",
            ),
            invariant(
                "failures with decaying gamma <= with constant gamma",
                f"gamma_decay = {self.decay} at gamma = {self.decay_gamma} "
                f"({VARIANT_LABELS[self.attractor_variant]})",
                float(failures[decaying] - failures[constant]),
                "<=",
                0,
                note=f"{int(failures[constant])} failures constant, {int(failures[decaying])} "
                "decaying",
            ),
        ]
        for variant in VARIANTS:
            onset = self._onset(result, variant)
            checks.append(
                seed(
                    f"Fig. 7 onset of failures, {VARIANT_LABELS[variant]}",
                    ONSET_CLAIM,
                    onset if np.isfinite(onset) else 1e9,
                    "==",
                    0.01,
                    expected=SEED_ONSET,
                    note=f"seed onset {SEED_ONSET}, measured {onset:g} (the smallest gamma of "
                    f"the grid with a failure among {n} problems; 1e9 when none fails). gamma "
                    "has units of rad^2 / length^2: the variants are different controllers.",
                )
            )
        checks.append(
            seed(
                "decaying gamma removes the failures",
                "section 3.8: making gamma decay slowly avoids spurious attractors and cycles",
                float(failures[decaying]),
                "==",
                0,
                expected=0,
                note=f"{int(failures[constant])} failures at constant gamma = "
                f"{self.decay_gamma} ({VARIANT_LABELS[self.attractor_variant]}), "
                f"{int(failures[decaying])} with gamma_decay = {self.decay}",
            )
        )
        checks.append(
            seed(
                "eq. (36) holds with J^T at the failures",
                "eq. (36): theta_T - theta = -W_theta^-1 J W_x (K(theta_T) - K(theta))",
                float(np.sum(~result["rest_ok"])),
                "==",
                0,
                expected=0,
                note=f"counted: failed trajectories off eq. (36) with J^T, of {n_failed}. "
                "Eq. (33) at rest (eqs. 34-35, theta_dot^d = tau alpha beta (theta_T - "
                "theta), x_dot^d = tau alpha beta (x_T - K(theta))) gives W_theta (theta_T "
                "- theta) + J^T W_x (x_T - K(theta)) = 0.",
                erratum="eq. (36) prints W_theta^-1 J W_x, undefined for n != m (J is m x n); "
                "eq. (33) gives W_theta^-1 J^T W_x",
            )
        )
        checks.append(self._fig8_check(result))
        return checks

    # ------------------------------------------------------------------ output

    def tables(self, result: Result) -> dict[str, Table]:
        """Failure ratio per gamma and variant (Fig. 7); NaN where a variant's grid (coarser
        below full size, `sizes`) has no run at that gamma."""
        curves = {variant: self._curve(result, variant) for variant in VARIANTS}
        grid = np.unique(np.concatenate([gammas for gammas, _ in curves.values()]))
        table: Table = {"gamma": grid}
        for variant, (gammas, ratio) in curves.items():
            column = np.full(grid.shape, np.nan)
            column[np.searchsorted(grid, gammas)] = ratio
            table[f"failure ratio, {VARIANT_LABELS[variant]}"] = column
        return {"failure ratio (Fig. 7)": table}

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """fig7.png (ratio vs gamma), fig8.png (unreached targets), fig9.png (attractors)."""
        folder = Path(folder)
        figure = Figure(figsize=(7, 4.5), layout="constrained")
        axis = figure.subplots()
        for variant, style in zip(VARIANTS, ("o-", "s--", "^:"), strict=True):
            gammas, ratio = self._curve(result, variant)
            axis.plot(gammas, ratio, style, mfc="none", label=VARIANT_LABELS[variant])
        constant, decaying = self._decay_rows(result)
        axis.plot(
            [self.decay_gamma],
            [result["failure_ratio"][decaying]],
            "k*",
            ms=12,
            label=f"decaying gamma ({self.decay}/step)",
        )
        axis.axvline(SEED_ONSET, color="0.6", ls="--", label="seed's onset 0.035")
        axis.set(xlabel="gamma", ylabel="failure ratio", title="Fig. 7: reaching failures")
        axis.legend(fontsize="small")
        paths = [folder / "fig7.png"]
        figure.savefig(paths[-1], dpi=90)

        figure = Figure(figsize=(12, 4), layout="constrained")
        axes = figure.subplots(1, 3)
        targets = result["targets"]
        for variant, marker in zip(("m", self.attractor_variant), ("s", "o"), strict=True):
            for gamma, row in self._fig8_rows(result, variant):
                k = self.fig8_gammas.index(gamma)
                failed = targets[~result["reached"][:, row]]
                label = f"gamma {gamma} ({VARIANT_LABELS[variant]})"
                for axis, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
                    axis.plot(failed[:, i], failed[:, j], marker, color=f"C{k}", label=label)
        for axis, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
            axis.set(xlabel="xyz"[i] + " [m]", ylabel="xyz"[j] + " [m]", aspect="equal")
        axes[0].legend(fontsize="x-small")
        figure.suptitle("Fig. 8: unreached targets (origin at the shoulder)")
        paths.append(folder / "fig8.png")
        figure.savefig(paths[-1], dpi=90)

        figure = Figure(figsize=(12, 3.5), layout="constrained")
        axes = figure.subplots(1, 4)
        fig9 = int(result["fig9_run"])
        failed = ~result["reached"][:, fig9]
        for j, axis in enumerate(axes):
            theta_t = np.rad2deg(result["fig9_theta_target"][failed, j])
            theta = np.rad2deg(result["fig9_theta"][failed, j])
            axis.plot(theta_t, theta, "o", ms=3)
            lo, hi = np.rad2deg(result["lower"][j]), np.rad2deg(result["upper"][j])
            axis.set(xlim=(lo, hi), ylim=(lo, hi), xlabel=f"{JOINTS[j]} target [deg]")
            axis.set_ylabel(f"{JOINTS[j]} attractor [deg]")
        figure.suptitle(
            f"Fig. 9: spurious attractors, gamma = {result['run_gamma'][fig9]} "
            f"({VARIANT_LABELS[str(result['run_variant'][fig9])]})"
        )
        paths.append(folder / "fig9.png")
        figure.savefig(paths[-1], dpi=90)
        return paths


register(HBFig7())
