"""Hersch & Billard 2008, section 5.4, Table 1 and Fig. 14: joint-limit avoidance by
weight modulation (eq. 28) on a reach from behind the neck to the front.

The 4-DOF arm (`plants.get("hoap2_arm")`) reaches the same target from the same
start with eq. (28)'s modulation (`MultiReferential(..., joint_limit_avoidance=True)`)
and without it (W_theta^-1 = gamma I everywhere), gamma = 0.05 (Fig. 14's caption);
the closest approach of each joint to its lower limit is printed beside Table 1.
Angles are reported in Table 1's convention (`reachkit.plants.hoap2_conventions`),
in which the corner of the seed's lower limits is the arm raised with the hand
behind the head.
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
from ...control.multiref import analytic_manifold
from ...control.multiref.controller import TARGET_MARGIN, MultiReferential
from ...plants.hoap2_conventions import from_table1, table1_limits, to_table1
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
from ..reach_checks import finite_check
from . import SEED_LENGTH_UNIT

JOINTS = ("SFE", "SAA", "SHR", "EB")
#: Table 1 of the seed [deg]: lower boundary, closest approach without and with avoidance.
TABLE1_LOWER = np.array([-90.0, -180.0, -90.0, -115.0])
TABLE1_WITHOUT = np.array([-90.0, -180.0, -90.0, -115.0])
TABLE1_WITH = np.array([-83.5, -164.1, -89.9, -107.2])
PRINTED = 0.05  # deg: half the last printed digit of Table 1
REACHED = 1e-4  # m: the reach criterion |K(theta_T_steps) - x_T|
INSIDE = 0.01  # deg: "strictly inside" (round-off of the angles is ~1e-12 deg)
MODES = ("with", "without")  # eq. (28)'s modulation on / off


@eqx.filter_jit
def reach_path(controller, theta0, x_target, steps: int):
    """`controller.reach(theta0, x_target, steps)` and the path it makes: (states,
    theta (steps + 1, n) [rad] from theta0, hand K(theta) (steps + 1, m) [m]).
    Compiled once per controller structure (array fields such as gamma and
    length_unit do not recompile); any controller with `reach` and `output`."""
    states = controller.reach(theta0, x_target, steps)
    theta = jnp.concatenate([theta0[None], states.theta])
    return states, theta, jax.vmap(controller.output)(theta)


@dataclass(frozen=True)
class HBTable1(Experiment):
    """Reach from behind the neck to the front with and without joint-limit avoidance.

    Convention: Table 1's (`hoap2_conventions`): theta_SAA = -180 deg - q_SAA, the
    other joints as hoap2_arm's; the box keeps the seed's lower limits and
    hoap2_arm's ranges. Start (the seed gives none): `start_deg`, 10 deg inside
    every lower limit: the upper arm raised near vertical, turned and fully flexed
    so that the hand is behind the head near the midline. Target: `target` [m] in
    the shoulder frame, in front of the chest (14 cm ahead of the shoulder, 10 cm
    below it, 6 cm toward the midline); its target configuration theta_T lies
    inside the box, which eq. (28) needs (a joint whose theta_T sits on a limit is
    driven onto it by the joint VITE itself, with or without avoidance).

    Length unit (`units`, the first is the checked one): centimetres (length_unit =
    0.01 m) for the seed's gamma = 0.05:
    there J W_theta^-1 J^T (about gamma |J|^2, |J| ~ 20 cm/rad) dominates W_x^-1 = I
    and the Cartesian VITE drives the hand, which is what can push joints into
    their stops; in metres the same gamma is a nearly pure joint controller: the
    joint VITE moves each joint toward theta_T (past it by a small fraction of the
    displacement at most: the seed's alpha < 4 beta, `Vite.overshoots`), so it stays
    inside the convex box either way (section 3.6), shown by the metre pair (its
    closest approaches are tabulated, not checked).
    Steps: tau = 1 per step, `steps` by size; the VITE error contracts by about
    sqrt(1 - alpha) = 0.96 per step, so 300 steps leave ~1e-6 of the initial distance.
    """

    id: ClassVar[str] = "hb-table1"
    title: ClassVar[str] = "Hersch-Billard Table 1 / Fig. 14: joint-limit avoidance (eq. 28)"
    seed: ClassVar[str] = (
        "hersch-billard-2008-multireferential-reaching, section 5.4, Table 1, Fig. 14, eq. (28)"
    )
    description: ClassVar[str] = (
        "Section 5.4 (Table 1, Fig. 14): the 4-DOF arm reaches from behind the neck to the "
        "front with and without eq. (28)'s weight modulation (gamma = 0.05, lengths in cm). "
        "Without it the joint stops act; with it every joint stays inside its box and the "
        "target is reached; closest approaches to the lower limits are printed beside "
        "Table 1 in its angle convention (SAA mirrored against hoap2_arm's)."
    )

    start_deg: tuple[float, ...] = (-80.0, -170.0, -80.0, -105.0)
    target: tuple[float, float, float] = (0.14, 0.06, -0.10)
    gamma: float = 0.05
    units: tuple[float, ...] = (SEED_LENGTH_UNIT, 1.0)
    target_margin: float = TARGET_MARGIN

    def steps(self, size: str) -> int:
        """Steps of each reach at `size`."""
        return by_size(size, quick=300, default=600, full=600)

    def work(self, size: str) -> float:
        return float(2 * len(self.units) * self.steps(size))

    def controller(self, avoidance: bool, length_unit: float) -> MultiReferential:
        """The controller of one run (hoap2_arm, analytic manifold, seed VITE)."""
        manifold = analytic_manifold(plants.get("hoap2_arm"))
        return MultiReferential(
            manifold,
            gamma=self.gamma,
            length_unit=length_unit,
            joint_limit_avoidance=avoidance,
            target_margin=self.target_margin,
        )

    def run(self, config: ExperimentConfig) -> Result:
        """Both reaches per length unit; angles kept in hoap2_arm's convention and
        mapped to Table 1's."""
        arm = plants.get("hoap2_arm")
        steps = self.steps(config.size)
        theta0 = jnp.asarray(from_table1(np.deg2rad(self.start_deg)))
        x_target = np.asarray(self.target, dtype=float)
        lower, upper = table1_limits(arm.lower, arm.upper)
        result: Result = {
            "start_deg": np.asarray(self.start_deg),
            "target": x_target,
            "units": np.asarray(self.units),
            "lower_deg": np.rad2deg(lower),
            "upper_deg": np.rad2deg(upper),
        }
        for unit in self.units:
            for mode in MODES:
                controller = self.controller(mode == "with", unit)
                states, theta, hand = reach_path(controller, theta0, jnp.asarray(x_target), steps)
                table1 = np.rad2deg(to_table1(np.asarray(theta)))
                hand = np.asarray(hand)
                key = f"{unit_name(unit)}/{mode}"
                result |= {
                    f"{key}/theta_deg": table1,  # (steps + 1, 4), Table 1's convention
                    f"{key}/hand": hand,  # (steps + 1, 3) [m]
                    f"{key}/error": np.linalg.norm(hand - x_target, axis=-1),
                    f"{key}/clipped": np.asarray(states.clipped),
                    f"{key}/found": np.asarray(states.found),
                    f"{key}/theta_target_deg": np.rad2deg(
                        to_table1(np.asarray(states.theta_target))
                    ),
                    f"{key}/closest_deg": table1.min(axis=0),
                    f"{key}/margin_deg": table1.min(axis=0) - np.rad2deg(lower),
                    f"{key}/upper_margin_deg": np.rad2deg(upper) - table1.max(axis=0),
                }
        result["start_hand"] = result[f"{unit_name(self.units[0])}/with/hand"][0]
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants (primary unit): joint stops act without avoidance and a limit is
        reached; with it they never act and every joint stays strictly inside; both
        reach; theta_T on the manifold; finite. Seed: per joint and mode, the closest
        approach beside Table 1."""
        key = unit_name(float(result["units"][0]))
        with_, without = f"{key}/with", f"{key}/without"
        margin_with = np.minimum(result[f"{with_}/margin_deg"], result[f"{with_}/upper_margin_deg"])
        reached = max(result[f"{k}/error"][-1] for k in (with_, without))
        hit = [j for j, m in zip(JOINTS, result[f"{without}/margin_deg"], strict=True) if m <= 0]
        checks = [
            invariant(
                "without avoidance: joint stops act",
                "steps in which a joint stop clipped theta, without eq. (28) (>= 1)",
                int(result[f"{without}/clipped"].sum()),
                ">=",
                1,
                note=f"joints on a lower limit: {', '.join(hit) or 'none'}",
            ),
            invariant(
                "without avoidance: closest approach = limit [deg]",
                "smallest distance of a joint to its lower limit without eq. (28) is 0",
                float(result[f"{without}/margin_deg"].min()),
                "<=",
                0.0,
            ),
            invariant(
                "with avoidance: joint stops never act",
                "steps in which a joint stop clipped theta, with eq. (28) (0)",
                int(result[f"{with_}/clipped"].sum()),
                "<=",
                0,
            ),
            invariant(
                "with avoidance: every joint strictly inside [deg]",
                f"smallest distance of any joint to either limit with eq. (28) >= {INSIDE} deg",
                float(margin_with.min()),
                ">=",
                INSIDE,
            ),
            invariant(
                "target reached in both [m]",
                f"largest final |K(theta) - x_T| of the two reaches <= {REACHED} m",
                float(reached),
                "<=",
                REACHED,
            ),
            invariant(
                "theta_T found on the manifold",
                "steps with a valid theta_T, both reaches (all of them)",
                int(sum(result[f"{k}/found"].sum() for k in (with_, without))),
                ">=",
                2 * result[f"{with_}/found"].size,
            ),
            finite_check(
                np.array([np.isfinite(result[f"{k}/theta_deg"]).all() for k in (with_, without)])
            ),
        ]
        for mode, printed in (("without", TABLE1_WITHOUT), ("with", TABLE1_WITH)):
            closest = result[f"{key}/{mode}/closest_deg"]
            for j, joint in enumerate(JOINTS):
                checks.append(
                    seed(
                        f"{joint} closest approach {mode} avoidance [deg]",
                        f"Table 1: {printed[j]:g} (lower boundary {TABLE1_LOWER[j]:g})",
                        float(closest[j]),
                        "==",
                        PRINTED,
                        expected=float(printed[j]),
                        note=_seed_note(
                            mode,
                            joint,
                            float(closest[j] - result["lower_deg"][j]),
                            float(result["start_deg"][j] - result["lower_deg"][j]),
                        ),
                    )
                )
        return checks

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 14: hand paths (x-z and x-y projections) and the joint angles in Table 1's
        convention with the limits dashed; thin without, thick with avoidance."""
        key = unit_name(float(result["units"][0]))
        figure = Figure(figsize=(16, 7), layout="constrained")
        left, right = figure.subfigures(1, 2, width_ratios=[1, 1.6])
        paths = left.subplots(2, 1)
        joints = right.subplots(2, 2).ravel()
        for mode, width in (("without", 1.0), ("with", 2.8)):
            hand = 100 * result[f"{key}/{mode}/hand"]
            label = f"{mode} avoidance"
            for ax, (a, b) in zip(paths, ((0, 2), (0, 1)), strict=True):
                ax.plot(hand[:, a], hand[:, b], lw=width, label=label)
            theta = result[f"{key}/{mode}/theta_deg"]
            for j, ax in enumerate(joints):
                ax.plot(theta[:, j], "k", lw=width, label=label)
        for ax, (a, b) in zip(paths, ("xz", "xy"), strict=True):
            target, start = 100 * result["target"], 100 * result["start_hand"]
            i, k = "xyz".index(a), "xyz".index(b)
            ax.plot(start[i], start[k], "o", color="0.3", label="start (behind the neck)")
            ax.plot(target[i], target[k], "*", ms=12, color="C3", label="target")
            ax.set(xlabel=f"{a} [cm]", ylabel=f"{b} [cm]", aspect="equal")
            ax.set_title(f"hand path, {a}-{b} (shoulder at 0)")
        paths[0].legend(fontsize="small")
        for j, ax in enumerate(joints):
            for bound in (result["lower_deg"][j], result["upper_deg"][j]):
                ax.axhline(bound, ls="--", color="0.5")
            ax.axhline(TABLE1_WITH[j], ls=":", color="C3", label="Table 1, with")
            ax.set(xlabel="step", ylabel="angle [deg]", title=JOINTS[j])
        joints[0].legend(fontsize="small")
        figure.suptitle(f"{self.title} (gamma = {self.gamma}, length unit {key})")
        path = Path(folder) / "table1_fig14.png"
        figure.savefig(path, dpi=80)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Table 1 beside ours, per length unit; rows: the limit, without, with."""
        tables = {}
        for unit in result["units"]:
            key = unit_name(float(unit))
            rows = {
                "lower boundary": result["lower_deg"],
                "without avoidance (ours)": result[f"{key}/without/closest_deg"],
                "without avoidance (Table 1)": TABLE1_WITHOUT,
                "with avoidance (ours)": result[f"{key}/with/closest_deg"],
                "with avoidance (Table 1)": TABLE1_WITH,
            }
            table: Table = {"row": np.array(list(rows))}
            for j, joint in enumerate(JOINTS):
                table[f"{joint} [deg]"] = np.array([v[j] for v in rows.values()])
            tables[f"Table 1, lengths in {key}"] = table
        return tables


def unit_name(unit: float) -> str:
    """'cm' for 0.01 m, 'm' for 1 m, else the unit in metres."""
    return {0.01: "cm", 1.0: "m", 0.001: "mm"}.get(unit, f"{unit:g} m")


def _seed_note(mode: str, joint: str, margin: float, start_margin: float) -> str:
    """Why our closest approach (`margin` [deg] above the lower limit; the start is
    `start_margin` above it) differs from Table 1's when it does."""
    common = (
        "The seed gives neither the start nor the target of Fig. 14, nor its length unit; "
        "ours start 10 deg inside every lower limit and reach a point in front of the chest."
    )
    if mode == "with":
        return f"{joint} stays {margin:.1f} deg inside its lower limit. {common}"
    if margin <= 0:
        return f"{joint} hits its lower limit, as in Table 1. {common}"
    if margin < start_margin:
        return (
            f"{joint} comes to {margin:.1f} deg from its limit (start {start_margin:.1f} deg) "
            f"but the Cartesian VITE does not drive it onto the stop. {common}"
        )
    return (
        f"{joint} never comes closer than its start ({margin:.1f} deg above the limit): "
        "reaching to the front brings the raised arm forward and down, away from the "
        f"corner of the lower limits. {common}"
    )


register(HBTable1())
