"""Hersch & Billard 2008, sections 3.7 and 5.3, Fig. 13: robustness to singularities.

The 4-DOF arm (`plants.get("hoap2_arm")`) starts stretched downward (q = (90, 0, 0,
0) deg: the hand at (0, 0, -l1 - l2)) and reaches the arm stretched sideways
horizontally. Both ends are singular for the Moore-Penrose resolved-rate law (J J^T
loses rank when the arm is straight); the multi-referential controller inverts
J_m^# = W_x^-1 + J W_theta^-1 J^T (eq. 31) instead, positive definite everywhere,
whose condition number eq. (32) bounds by 1 + gamma max(base) sigma_1(J)^2.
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
from ...control.baselines.resolved_rate import ResolvedRate
from ...control.multiref import jm_condition_bound, jm_condition_number, lever_lengths
from ..base import Check, Experiment, ExperimentConfig, Result, Table, invariant, register, seed
from ..reach_checks import finite_check
from . import SEED_LENGTH_UNIT
from .hb_table1 import REACHED, HBTable1, reach_path, unit_name

#: The seed's "first order of magnitude" for cond(J_m^#), read as < 10.
FIRST_ORDER = 10.0
#: Relative round-off allowed between cond (from eigvalsh) and eq. (32)'s bound.
ROUND_OFF = 1e-12
START_DEG = (90.0, 0.0, 0.0, 0.0)  # the arm stretched downward
#: Resolved-rate starts [deg]: the seed's (exactly singular) and the elbow bent 1 deg.
BASELINE_STARTS = {"stretched": START_DEG, "elbow bent 1 deg": (90.0, 0.0, 0.0, -1.0)}


@dataclass(frozen=True)
class HBFig13(Experiment):
    """From the arm stretched down to the arm stretched sideways, multi-referential
    controller (eq. 28 weights, gamma = 0.05, as Fig. 14; the seed gives none for
    Fig. 13) and Moore-Penrose resolved rate (`ResolvedRate`), same VITE.

    Target: sideways (-y, the right arm's outside) at shoulder height, `inset` [m]
    inside the reach l1 + l2: the manifold sampler (geometric inverse kinematics,
    section 3.4) needs a point strictly inside the workspace, and 10 um leaves the
    elbow bent by about 1 deg there (cos q4 = 1 - (l1 + l2) inset / (l1 l2)).
    Length units: `units` [m] (the first is Table 1's, centimetres; then metres);
    the seed's claim that cond(J_m^#) stays in the first order of magnitude is
    checked for each, since eq. (32)'s bound grows as 1 / length_unit^2. Steps: the
    same as hb-table1 at each size (one compiled reach serves both experiments).
    """

    id: ClassVar[str] = "hb-fig13"
    title: ClassVar[str] = "Hersch-Billard Fig. 13: no singularity for the multi-referential law"
    seed: ClassVar[str] = (
        "hersch-billard-2008-multireferential-reaching, sections 3.7 and 5.3, Fig. 13, "
        "eqs. (29)-(32)"
    )
    description: ClassVar[str] = (
        "Sections 3.7 and 5.3 (Fig. 13): the arm reaches from stretched downward to "
        "stretched sideways. The multi-referential controller reaches with cond(J_m^#) "
        "(eq. 31) under eq. (32)'s bound at every step, in centimetres and in metres; the "
        "Moore-Penrose resolved-rate controller on the same task fails at the singular "
        "start (non-finite), and from a 1-deg bent elbow once the arm straightens."
    )

    gamma: float = 0.05
    inset: float = 1e-5
    units: tuple[float, ...] = (SEED_LENGTH_UNIT, 1.0)

    def steps(self, size: str) -> int:
        """Steps of each reach at `size` (hb-table1's)."""
        return HBTable1().steps(size)

    def work(self, size: str) -> float:
        return float((len(self.units) + len(BASELINE_STARTS)) * self.steps(size))

    def run(self, config: ExperimentConfig) -> Result:
        """Multi-referential reaches per unit with cond(J_m^#) and eq. (32)'s bound at
        every state; resolved-rate reaches from each of `BASELINE_STARTS`."""
        arm = plants.get("hoap2_arm")
        steps = self.steps(config.size)
        levers = lever_lengths(arm)
        x_target = np.array([0.0, -(levers[0] - self.inset), 0.0])  # levers[0] = l1 + l2
        result: Result = {"target": x_target, "units": np.asarray(self.units), "levers": levers}
        table1 = HBTable1(gamma=self.gamma)
        theta0 = jnp.deg2rad(jnp.asarray(START_DEG))
        for unit in self.units:
            controller = table1.controller(True, unit)
            states, theta, hand = reach_path(controller, theta0, jnp.asarray(x_target), steps)
            cond, bound = conditioning(controller, theta)
            key = f"multiref/{unit_name(unit)}"
            result |= {
                f"{key}/theta": np.asarray(theta),
                f"{key}/hand": np.asarray(hand),
                f"{key}/cond": np.asarray(cond),
                f"{key}/bound": np.asarray(bound),
                f"{key}/found": np.asarray(states.found),
                # eq. (32) over all configurations: sigma_1^2 <= |J|_F^2 <= sum of levers^2
                f"{key}/global_bound": np.asarray(1 + self.gamma * np.sum(levers**2) / unit**2),
            }
        baseline = ResolvedRate(arm)
        for name, start in BASELINE_STARTS.items():
            states, theta, hand = reach_path(
                baseline, jnp.deg2rad(jnp.asarray(start)), jnp.asarray(x_target), steps
            )
            key = f"resolved_rate/{name}"
            result |= {
                f"{key}/theta": np.asarray(theta),
                f"{key}/hand": np.asarray(hand),
                f"{key}/singular": np.asarray(states.singular),
            }
        result["start_hand"] = result[f"multiref/{unit_name(self.units[0])}/hand"][0]
        for key in [k[: -len("/hand")] for k in result if k.endswith("/hand")]:
            result[f"{key}/error"] = np.linalg.norm(result[f"{key}/hand"] - x_target, axis=-1)
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants: the multi-referential reach is finite, reaches, has theta_T on the
        manifold, and cond(J_m^#) <= eq. (32)'s bound at every step (each unit); the
        resolved-rate failure is observed (non-finite or not reaching). Seed: cond < 10
        per unit, and Moore-Penrose not computable at the singular start."""
        checks: list[Check] = []
        for unit in result["units"]:
            name = unit_name(float(unit))
            key = f"multiref/{name}"
            cond, bound = result[f"{key}/cond"], result[f"{key}/bound"]
            checks += [
                invariant(
                    f"{name}: cond(J_m^#) / eq. (32) bound",
                    "largest cond(J_m^#) / (1 + gamma sigma_1(J)^2) over the steps <= 1 "
                    f"(+{ROUND_OFF:g} round-off)",
                    float(np.max(cond / bound)),
                    "<=",
                    1 + ROUND_OFF,
                    note=f"largest cond {cond.max():.4g}, largest bound {bound.max():.4g}, "
                    f"global bound over the workspace {float(result[f'{key}/global_bound']):.4g}",
                ),
                invariant(
                    f"{name}: target reached [m]",
                    f"final |K(theta) - x_T| <= {REACHED} m",
                    float(result[f"{key}/error"][-1]),
                    "<=",
                    REACHED,
                ),
                invariant(
                    f"{name}: theta_T on the manifold",
                    "steps with a valid theta_T (all)",
                    int(result[f"{key}/found"].sum()),
                    ">=",
                    result[f"{key}/found"].size,
                ),
                finite_check(
                    np.isfinite(result[f"{key}/theta"]).all(axis=1),
                    name=f"{name}: finite states",
                    claim="every step of the multi-referential reach is finite",
                ),
                seed(
                    f"{name}: cond(J_m^#) in the first order of magnitude",
                    "section 5.3: the condition number remains in the first order of magnitude "
                    f"(read: < {FIRST_ORDER:g})",
                    float(cond.max()),
                    "<=",
                    FIRST_ORDER,
                    note=_cond_note(name, float(bound.max())),
                ),
            ]
        failed = [self._baseline_failure(result, name) for name in BASELINE_STARTS]
        checks.append(
            invariant(
                "resolved rate fails on this task",
                "resolved-rate reaches that end non-finite or not within the reach "
                "criterion (all of them)",
                sum(f[0] for f in failed),
                ">=",
                len(BASELINE_STARTS),
                note="; ".join(f[1] for f in failed),
            )
        )
        stretched = result["resolved_rate/stretched/theta"]
        checks.append(
            seed(
                "Moore-Penrose not computable at the stretched arm",
                "section 5.3: for those two positions the Moore-Penrose pseudo-inverse of "
                "the Jacobian matrix cannot be computed (first step from the stretched arm "
                "non-finite or singular: 1)",
                int(
                    bool(result["resolved_rate/stretched/singular"][0])
                    or not np.isfinite(stretched[1]).all()
                ),
                ">=",
                1,
                note="the singular flag reports J J^T numerically singular at the step; "
                "ResolvedRate does not regularize on purpose",
            )
        )
        return checks

    @staticmethod
    def _baseline_failure(result: Result, name: str) -> tuple[bool, str]:
        """(failed, what happened) for one resolved-rate reach."""
        key = f"resolved_rate/{name}"
        finite = np.isfinite(result[f"{key}/theta"]).all(axis=1)
        error = result[f"{key}/error"]
        singular = int(result[f"{key}/singular"].sum())
        if not finite.all():
            first = int(np.argmin(finite))
            best = np.nanmin(error) if finite.any() else np.nan
            what = f"non-finite from step {first}, closest approach {best:.3g} m"
            return True, f"{name}: {what}, {singular} singular steps"
        failed = error[-1] > REACHED
        return bool(failed), f"{name}: final error {error[-1]:.3g} m, {singular} singular steps"

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 13: hand paths (y-z and x-y projections), cond(J_m^#) and eq. (32)'s bound
        vs step, and the distance to the target vs step for every controller."""
        figure = Figure(figsize=(18, 5.5), layout="constrained")
        path_yz, path_xy, conditioning, distance = figure.subplots(1, 4)
        runs = [k[: -len("/hand")] for k in result if k.endswith("/hand")]
        for i, key in enumerate(runs):
            hand, style = 100 * result[f"{key}/hand"], "-" if key.startswith("multi") else "--"
            label = key.replace("/", ", ")
            path_yz.plot(hand[:, 1], hand[:, 2], style, color=f"C{i}", label=label)
            path_xy.plot(hand[:, 1], hand[:, 0], style, color=f"C{i}")
            distance.semilogy(np.maximum(result[f"{key}/error"], 1e-16), style, color=f"C{i}")
            steps = np.flatnonzero(~np.isfinite(result[f"{key}/error"]))
            if steps.size:
                distance.axvline(steps[0], color=f"C{i}", ls=":", label=f"{label}: non-finite")
            if key.startswith("multi"):
                conditioning.semilogy(result[f"{key}/cond"], color=f"C{i}", label=f"cond, {label}")
                conditioning.semilogy(result[f"{key}/bound"], ":", color=f"C{i}", label="eq. (32)")
        for ax in (path_yz, path_xy):
            start, target = 100 * result["start_hand"], 100 * result["target"]
            ax.plot(start[1], start[2] if ax is path_yz else start[0], "o", color="0.3")
            ax.plot(target[1], target[2] if ax is path_yz else target[0], "*", ms=12, color="C3")
            ax.set(aspect="equal", xlabel="y [cm]")
        path_yz.set(ylabel="z [cm]", title="hand path, y-z (shoulder at 0)")
        path_xy.set(ylabel="x [cm]", title="hand path, y-x")
        path_yz.legend(fontsize="x-small")
        conditioning.axhline(FIRST_ORDER, color="0.5", ls="--", label="10")
        conditioning.set(xlabel="step", title="cond(J_m^#), eq. (31), and its bound")
        conditioning.legend(fontsize="x-small")
        distance.set(xlabel="step", ylabel="|K(theta) - x_T| [m]", title="distance to the target")
        distance.legend(fontsize="x-small")
        figure.suptitle(self.title)
        path = Path(folder) / "fig13.png"
        figure.savefig(path, dpi=80)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per run: final distance, first non-finite step, largest cond and bound."""
        runs = [k[: -len("/hand")] for k in result if k.endswith("/hand")]

        def column(suffix: str) -> np.ndarray:
            return np.array([float(np.max(result.get(f"{k}/{suffix}", np.nan))) for k in runs])

        return {
            "Fig. 13 reaches": {
                "run": np.array(runs),
                "final distance [m]": np.array([result[f"{k}/error"][-1] for k in runs]),
                "first non-finite step": np.array(
                    [_first_nonfinite(result[f"{k}/theta"]) for k in runs], dtype=float
                ),
                "max cond(J_m^#)": column("cond"),
                "max eq. (32) bound": column("bound"),
            }
        }


@eqx.filter_jit
def conditioning(controller, theta):
    """(cond(J_m^#) (steps,), eq. (32)'s bound (steps,)) along theta (steps, n) [rad],
    in the controller's length unit (J / length_unit, W_x^-1 = I)."""

    def one(t):
        jacobian = controller.scaled_jacobian(t)
        w_theta_inv, _ = controller.weights(t, controller.gamma)
        cond = jm_condition_number(jacobian, w_theta_inv, jnp.ones(jacobian.shape[0]))
        return cond, jm_condition_bound(jacobian, controller.gamma, controller.base)

    return jax.vmap(one)(theta)


def _first_nonfinite(theta: np.ndarray) -> float:
    finite = np.isfinite(theta).all(axis=1)
    return float(np.argmin(finite)) if not finite.all() else np.nan


def _cond_note(name: str, bound: float) -> str:
    return (
        f"eq. (32) gives at most {bound:.4g} along this path. gamma is a weight ratio in "
        f"rad^2 / length^2, so the bound 1 + gamma sigma_1^2 and cond grow as 1 / unit^2: in "
        "metres (|J| ~ 0.2 m) the controller is nearly pure joint control and cond ~ 1; in "
        "centimetres (|J| ~ 20 cm) it is Cartesian-led and cond reaches ~ 1 + 0.05 * 20^2. "
        "The seed's unit is not stated."
    )


register(HBFig13())
