"""Nori & Frezza 2005, section 5.3 and Note 8: one set of primitives for a growing arm.

The Table 1 arm grows: each link's length and mass scale over [0.6, 1.2] (a
geometrically similar link, inertia ~ mass x length^2). The parameter-invariant
primitives Phi^{k,h} of Prop. 7 (eq. (32)) are synthesized once, for H vertex arms of
that growth box; every grown arm is then driven with the same primitives, only its
combinators mu(p) recomputed, and follows the same joint trajectories (Note 8).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ...control.primitives.chain_primitives import ChainPrimitives
from ...control.primitives.parameter_invariant import (
    ParameterInvariantPrimitives,
    design_states,
    dynamics_coordinates,
    spanning_vertices,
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
    invariant,
    register,
    seed,
)
from ..chunks import run_chunks
from ..reach_checks import finite_check

PROP7_CLAIM = (
    "Prop. 7 and Note 8: parametric changes are accommodated by simply modifying the "
    "time-invariant combinators with no need of recomputing the motion primitives; the "
    "paradigm compensates parametric changes so as to maintain the resulting system "
    "trajectories unchanged."
)
COUNT_CLAIM = (
    "Appendix E: even if the number of the primitives was noticeably increased (from "
    "O(n) to O(n^4)), ... many different kinematic structures can be controlled."
)
#: Largest joint-trajectory difference between two adapted arms [rad]: the error of
#: holding each control over a 1 ms step, which differs between arms (the check "one
#: joint trajectory for every member" measures it).
TRAJECTORY_TOLERANCE = 2e-3
#: Eq. (32) against the section 5.1 primitives synthesized for each arm [rad].
EQUALITY_TOLERANCE = 1e-9
#: Members per resumable chunk of a full run (three rollout batches per member).
MEMBER_CHUNK = 10


def grown_arm(scales) -> Chain:
    """The Table 1 arm with growth scales (upper-arm length, forearm length,
    upper-arm mass, forearm mass) (section 5.3)."""
    scales = np.asarray(scales, dtype=float)
    return plants.get("nori_frezza_arm", length_scale=scales[:2], mass_scale=scales[2:])


def growth_path(stages: int, low: float, high: float) -> np.ndarray:
    """Growth scales (stages, 4) from child to adult: lengths grow linearly from `low`
    to `high`, the forearm's length and both masses later (quadratically in the
    stage), so that the proportions change as well as the size."""
    s = np.linspace(0.0, 1.0, stages)
    early, late = low + (high - low) * s, low + (high - low) * s**2
    return np.stack([early, late, late, late], axis=-1)


@dataclass(frozen=True)
class NFGrowth(Experiment):
    """The same 20 primitives drive a growing Table 1 arm along the same joint
    trajectories (Nori & Frezza 2005, section 5.3, Prop. 7, Note 8).

    Family: `nori_frezza_arm(length_scale, mass_scale)` with the four scales in
    [`low`, `high`] = [0.6, 1.2] (the seed gives no range). Vertices: the corners of
    that box picked by `spanning_vertices` (H = 4: the dynamics of a planar 2-link arm
    have 3 base parameters, eq. (64)). Primitives: minimum energy (Q = 0, R = I) on
    the double integrator (29), the 2m + 1 = 5 basis convergence points, movement
    time T = 0.5 s, feedback G = [-400 I, -40 I] on the nominal trajectory (eq. (26));
    K H = 20 primitives Phi^{k,h}. Members: a growth path of `stages` arms plus
    `random_members` arms drawn uniformly in the box (seeded). Each member reaches
    the `targets` (joint angles, rest at the end) from rest at `q0`, dt = 1 ms, RK4,
    three times: with its own mu(p) (adapted), with the reference arm's mu (not
    adapted: the primitives and combinators of the fully grown arm, scales 1), and
    with its own section 5.1 primitives synthesized for it (`ChainPrimitives`).

    Sizes: 3 path stages and 2 random members with --quick; full: the `stages` path
    and `full_random_members` = 100 random members (the default's 10 first), because
    the seed gives no family of arms and the checks are maxima over the members: ten
    times the random members sample the growth box ten times more densely. The full
    run simulates the members in resumable chunks of `MEMBER_CHUNK` (`run_chunks`).
    """

    id: ClassVar[str] = "nf-growth"
    title: ClassVar[str] = "Nori-Frezza 5.3: parameter-invariant primitives for a growing arm"
    seed: ClassVar[str] = "nori-frezza-2005-motion-primitives, section 5.3, Prop. 7, Note 8"
    description: ClassVar[str] = (
        "Section 5.3 (Prop. 7, eq. (32)) and Note 8: the parameter-invariant primitives "
        "are synthesized once for the vertex arms of a growth box of link lengths and "
        "masses, and every grown arm is driven by the same primitives with only its "
        "combinators mu recomputed. It checks that every member follows the same joint "
        "trajectories, and that keeping the reference arm's mu does not."
    )

    q0: tuple[float, float] = (0.3, 1.2)
    targets: tuple[tuple[float, float], ...] = ((1.0, 0.6), (0.0, 1.8), (-0.4, 0.9))
    low: float = 0.6
    high: float = 1.2
    stages: int = 6
    random_members: int = 10
    full_random_members: int = 100
    movement_time: float = 0.5
    dt: float = 1e-3
    gain: tuple[float, float] = (400.0, 40.0)

    def counts(self, size: str) -> dict[str, int]:
        """Growth-path stages and random members at `size` (one of `SIZES`)."""
        return {
            "stages": by_size(size, quick=3, default=self.stages, full=self.stages),
            "random_members": by_size(
                size, quick=2, default=self.random_members, full=self.full_random_members
            ),
        }

    def work(self, size: str) -> float:
        """Rollout steps: members x targets x steps (three rollouts and one primitive
        synthesis per member)."""
        counts = self.counts(size)
        members = counts["stages"] + counts["random_members"]
        return float(members * len(self.targets) * round(self.movement_time / self.dt))

    def run(self, config: ExperimentConfig) -> Result:
        """Synthesize the primitives once, then simulate every member (in resumable
        chunks when full)."""
        counts = self.counts(config.size)
        stages, extra = counts["stages"], counts["random_members"]
        rng = np.random.default_rng(0)
        members = np.vstack(
            [
                growth_path(stages, self.low, self.high),
                rng.uniform(self.low, self.high, (extra, 4)),
            ]
        )
        corners = np.array(list(itertools.product((self.low, self.high), repeat=4)))
        design = design_states(2)
        theta = np.stack([np.asarray(dynamics_coordinates(grown_arm(c), design)) for c in corners])
        chosen = spanning_vertices(theta)
        kp, kd = self.gain
        feedback = jnp.hstack([-kp * jnp.eye(2), -kd * jnp.eye(2)])
        primitives = ParameterInvariantPrimitives(
            [grown_arm(corners[i]) for i in chosen],
            self.movement_time,
            feedback=feedback,
            design=design,
        )
        reference = primitives.for_chain(grown_arm(np.ones(4)))
        x0 = jnp.concatenate([jnp.asarray(self.q0), jnp.zeros(2)])
        x0s = jnp.tile(x0, (len(self.targets), 1))
        task = stack_tasks([Task.reach(q, self.movement_time, space="joint") for q in self.targets])
        steps = round(self.movement_time / self.dt)

        def rollouts(arm, controller):
            return simulate_batch(arm, controller, x0s, task, self.dt, steps)

        def simulate_members(chunk: np.ndarray) -> Result:
            """The members of `chunk` (growth scales (c, 4)), each driven three ways."""
            result: dict[str, list] = {key: [] for key in RUN_KEYS}
            for scales in chunk:
                arm = grown_arm(scales)
                adapted = primitives.for_chain(arm)
                own = ChainPrimitives(arm, self.movement_time, feedback=feedback)
                runs = {
                    "adapted": rollouts(arm, adapted),
                    "unadapted": rollouts(arm, reference),
                    "own": rollouts(arm, own),
                }
                result["mu"].append(np.asarray(adapted.mu))
                result["residual"].append(_span_residual(primitives, arm))
                for name, trajectory in runs.items():
                    result[f"{name}/states"].append(np.asarray(trajectory.states))
                    result[f"{name}/controls"].append(np.asarray(trajectory.controls))
                result["adapted/outputs"].append(np.asarray(runs["adapted"].outputs))
                finite = [np.asarray(t.finite).all() for t in runs.values()]
                result["finite"].append(np.all(finite))
            return {key: np.asarray(value) for key, value in result.items()}

        manifest = {"size": config.size, **asdict(self)}
        out = run_chunks(members, simulate_members, config.chunks, MEMBER_CHUNK, config=manifest)
        out.update(
            {
                "members": members,
                "vertices": corners[chosen],
                "times": np.asarray(self.dt * jnp.arange(steps + 1)),
                "targets": np.asarray(self.targets),
                "mu_sum": out["mu"].sum(axis=-1),
                "n_primitives": np.asarray(
                    primitives.linear.convergence_points.shape[0] * len(chosen)
                ),
            }
        )
        return out

    def checks(self, result: Result) -> list[Check]:
        """Invariants: mu sums to one and reproduces each member's dynamics; eq. (32)
        equals each member's own primitives; adapted members share one joint
        trajectory and reach; finite. Seed: Prop. 7 / Note 8 (the trajectories stay the
        same with mu recomputed, and change without), the primitive count."""
        adapted, own = result["adapted/states"], result["own/states"]
        unadapted = result["unadapted/states"]
        spread = float(np.abs(adapted - adapted[:1]).max())
        unadapted_spread = float(np.abs(unadapted - adapted[:1]).max())
        targets = np.concatenate([result["targets"], np.zeros_like(result["targets"])], -1)
        reach = float(np.abs(adapted[:, :, -1] - targets).max())
        miss = float(np.abs(unadapted[:, :, -1, :2] - result["targets"]).max())
        finite = result["finite"]
        n = 2 * result["targets"].shape[-1]  # the state dimension of the arm
        return [
            invariant(
                "combinators mu sum to one",
                "|sum_h mu_h - 1| for every member (eq. (32) needs it)",
                float(np.abs(result["mu_sum"] - 1).max()),
                "<=",
                1e-12,
            ),
            invariant(
                "mu reproduces each member's dynamics",
                "relative residual of sum_h mu_h theta^h = theta(p) (Appendix E)",
                float(result["residual"].max()),
                "<=",
                1e-9,
            ),
            invariant(
                "eq. (32) = each arm's own primitives [rad]",
                "largest state difference between sum lambda_k mu_h Phi^{k,h} and the "
                "section 5.1 primitives synthesized for the member",
                float(np.abs(adapted - own).max()),
                "<=",
                EQUALITY_TOLERANCE,
            ),
            invariant(
                "one joint trajectory for every member [rad]",
                "largest joint-state difference between any adapted member and the first",
                spread,
                "<=",
                TRAJECTORY_TOLERANCE,
                note="the continuous closed loops are identical; holding each control over a "
                "1 ms step leaves differences that shrink with dt",
            ),
            invariant(
                "adapted members reach [rad]",
                "largest final joint-state error of the adapted members",
                reach,
                "<=",
                TRAJECTORY_TOLERANCE,
            ),
            finite_check(finite, "every rollout of every member is finite"),
            seed(
                "same trajectories, only mu recomputed",
                PROP7_CLAIM,
                spread,
                "<=",
                TRAJECTORY_TOLERANCE,
                note="largest joint-state difference [rad] between the adapted members (as "
                "the invariant 'one joint trajectory for every member'); the check "
                "'recomputing mu is needed' shows that without adaptation they differ",
            ),
            seed(
                "recomputing mu is needed",
                PROP7_CLAIM + " [without recomputing the combinators the trajectories change]",
                unadapted_spread,
                ">=",
                TRAJECTORY_TOLERANCE,
                note="largest joint-state difference [rad] between the members driven with the "
                "fully grown arm's mu and the first adapted member; their final miss is up to "
                f"{miss:.2g} rad. With the reference mu the same primitives mis-drive the "
                "smaller arms (the feedback G pulls them back towards the nominal trajectory, "
                "so the final miss is smaller than the spread).",
            ),
            seed(
                "number of primitives",
                COUNT_CLAIM,
                int(result["n_primitives"]),
                "<=",
                n**4,
                note=f"K H = {int(result['n_primitives'])} (K = 2m + 1 = 5, H = "
                f"{len(result['vertices'])}), against the seed's O(n^4) read as at most n^4 = "
                f"{n**4} (n = {n}, the arm's state dimension). The planar 2-link arm's dynamics "
                "have 3 base parameters (a1, a2, a3), so H = 4 vertices suffice, far below the "
                "general bound of the seed's Psi, psi products.",
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Joint angles of every member (adapted vs reference mu), hand paths, torques
        and the combinators mu along the growth path."""
        figure = Figure(figsize=(16, 8), layout="constrained")
        axes = figure.subplots(2, 3)
        times = result["times"]
        n_members = len(result["members"])
        colors = [f"C{i % 10}" for i in range(n_members)]
        for ax, key, title in (
            (axes[0, 0], "adapted/states", "adapted mu(p): joint angles"),
            (axes[0, 1], "unadapted/states", "reference arm's mu: joint angles"),
        ):
            for i in range(n_members):
                for j, style in enumerate(("-", "--")):
                    ax.plot(times, result[key][i, :, :, j].T, style, color=colors[i], lw=0.8)
            ax.set(xlabel="time [s]", ylabel="joint angle [rad] (— shoulder, -- elbow)")
            ax.set_title(title)
        for i in range(n_members):
            paths = result["adapted/outputs"][i]
            for path in paths:
                axes[0, 2].plot(path[:, 0], path[:, 1], color=colors[i], lw=0.8)
            axes[1, 0].plot(times[:-1], result["adapted/controls"][i, :, :, 0].T, color=colors[i])
        axes[0, 2].set(xlabel="x [m]", ylabel="y [m]", aspect="equal")
        axes[0, 2].set_title("hand paths (the arms differ, the joint paths do not)")
        axes[1, 0].set(xlabel="time [s]", ylabel="shoulder torque [N m]")
        axes[1, 0].set_title("adapted torques")
        stages = np.arange(n_members)
        for h in range(result["mu"].shape[1]):
            axes[1, 1].plot(stages, result["mu"][:, h], "o-", label=f"mu_{h + 1}")
        axes[1, 1].set(xlabel="member", ylabel="mu_h(p)")
        axes[1, 1].legend()
        axes[1, 1].set_title("combinators mu(p) (sum 1)")
        for i, scales in enumerate(result["members"]):
            axes[1, 2].plot(np.arange(4), scales, "o-", color=colors[i])
        axes[1, 2].set_xticks(range(4), ["l upper", "l fore", "m upper", "m fore"])
        axes[1, 2].set(ylabel="growth scale")
        axes[1, 2].set_title("members (path first, then random)")
        figure.suptitle(self.title)
        path = Path(folder) / "growth.png"
        figure.savefig(path, dpi=100)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per member: scales, mu, and the largest deviation from the first member."""
        adapted, unadapted = result["adapted/states"], result["unadapted/states"]
        members = result["members"]
        table: Table = {
            name: members[:, i] for i, name in enumerate(("l upper", "l fore", "m upper", "m fore"))
        }
        table.update({f"mu_{h + 1}": result["mu"][:, h] for h in range(result["mu"].shape[1])})
        table["adapted dev [rad]"] = np.abs(adapted - adapted[:1]).max(axis=(1, 2, 3))
        table["reference-mu dev [rad]"] = np.abs(unadapted - adapted[:1]).max(axis=(1, 2, 3))
        return {"members": table}


RUN_KEYS = (
    "mu",
    "residual",
    "adapted/states",
    "adapted/controls",
    "adapted/outputs",
    "unadapted/states",
    "unadapted/controls",
    "own/states",
    "own/controls",
    "finite",
)


def _span_residual(primitives: ParameterInvariantPrimitives, arm: Chain) -> float:
    """Relative residual of sum_h mu_h theta^h = theta(p) for the arm's mu."""
    mu = primitives.parameter_combinators(arm)
    theta = np.asarray(dynamics_coordinates(arm, primitives.design))
    combined = mu @ np.asarray(primitives.vertex_coordinates)
    return float(np.linalg.norm(combined - theta) / np.linalg.norm(theta))


register(NFGrowth())
