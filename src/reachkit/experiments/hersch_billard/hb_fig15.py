"""Hersch & Billard 2008, section 5.5 and Fig. 15: sudden target displacements.

The kinematic multi-referential controller (eqs. 19-28, `MultiReferential`) reaches
on the 4-DOF arm while the target jumps several times mid-movement. At each jump
theta_T is re-sampled from the new target manifold (section 3.4) and the two VITE
attractors move; theta and theta_dot are states of a second-order system, so the
joint velocity stays continuous.

The bound at a jump. From the same state (theta_t, theta_dot_t, x_dot_t), the steps
toward the old and the new target differ only in the targets of eqs. (19) and (21):
the desired velocities of eqs. (20), (22) differ by exactly

    delta theta_dot_d = tau alpha beta Delta theta_T,   delta x_dot_d = tau alpha beta Delta x_T.

Eq. (14) maps (theta_dot_d, x_dot_d) linearly to the coherent pair (theta_dot, J theta_dot)
closest in the norm of eq. (6), |(a, b)|_W^2 = a^T W_theta a + b^T W_x b: it is the
W-orthogonal projection onto the subspace {(a, J a)}, so its norm is at most 1 and

    |delta theta_dot|_{W_theta}^2 + |J delta theta_dot|_{W_x}^2
        <= (tau alpha beta)^2 (|Delta theta_T|_{W_theta}^2 + |Delta x_T|_{W_x}^2),

with the weights of eq. (28) at theta_t (valid while no joint stop acts). A
first-order system (theta_dot = beta (theta_T - theta)) would instead jump by
beta |Delta theta_T|, 1 / (tau alpha) times more.

The counterfactual step comes free: the experiment rolls out one sequence per target
k, equal to Fig. 15's up to jump k + 1 and holding target k after it (one vmapped
`rollout`); sequence k - 1 at jump k is the step without the jump, and each sequence
shows that its last target is reached.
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
from ...control.multiref.coherence import weighted_norm
from ...control.multiref.controller import MultiReferential
from ...control.multiref.target_manifold import analytic_manifold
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
from ..reach_checks import ENDPOINT_TOLERANCE, finite_check
from . import SEED_LENGTH_UNIT

JOINTS = ("SFE", "SAA", "SHR", "EB")
ROUND_OFF = 1e-9  # relative slack of the projection bound (double round-off of eq. 14)
SEED_CLAIM = (
    "by moving the target, one simply moves the attractor of the dynamical system. Hence, "
    "the system reaches the target while retaining a continuous velocity, because it is a "
    "second-order system. (section 5.5, Fig. 15)"
)


def target_sequences(targets: np.ndarray, jumps: np.ndarray, steps: int) -> np.ndarray:
    """(K, steps, m): sequence k follows the schedule (target i from step jumps[i]) up to
    target k and holds it after; sequence K - 1 is the full schedule."""
    sequences = np.empty((len(targets), steps, targets.shape[1]))
    for k in range(len(targets)):
        for i in range(k + 1):
            sequences[k, jumps[i] :] = targets[i]
    return sequences


@jax.jit
def _rollouts(controller: MultiReferential, theta0, sequences):
    """The vmapped rollouts of every sequence from rest at theta0, and their hand paths."""
    state = controller.init(theta0, sequences[0, 0])
    states = jax.vmap(controller.rollout, in_axes=(None, 0))(state, sequences)
    hands = jax.vmap(jax.vmap(controller.output))(states.theta)
    return states, hands


@jax.jit
def _jump_terms(controller: MultiReferential, state, x_old, x_new):
    """At a jump from state (the state before the jump step): the retargeted theta_T for
    the old and new target, and the diagonals W_theta (n,), W_x (m,) of eq. (6) and J."""
    old = controller.retarget(state, x_old).theta_target
    new = controller.retarget(state, x_new).theta_target
    w_theta_inv, w_x_inv = controller.weights(state.theta, state.gamma)
    jacobian = controller.chain.output_jacobian(state.theta)
    return old, new, 1.0 / w_theta_inv, 1.0 / w_x_inv, jacobian


@dataclass(frozen=True)
class HBFig15(Experiment):
    """A reach of `hoap2_arm` whose target jumps at `jumps` (steps) to each of `targets`
    [m] (Fig. 15; the seed gives no positions: ours lie in front of the shoulder, 0.1 to
    0.17 m from it, and each jump comes while the hand is still moving), from rest at
    `theta0` [deg]. Controller: `MultiReferential(analytic_manifold(arm))` with the seed's
    alpha = 0.08, beta = 0.03, tau = 1 step, gamma = 0.05 (Fig. 14's), W_x^-1 = I in
    `length_unit` (centimetres, `SEED_LENGTH_UNIT`). `steps` steps in all (one step ~ 7
    ms on the robot, `planner.py`); the same for every size (deterministic, the seed
    states none).

    Reach criterion: |K(theta) - x_T| <= 1 mm at the end of each sequence; the linear
    VITE's error envelope decays as sqrt(1 - alpha tau) = 0.959 per step, so the
    `steps - jumps[-1]` steps after the last jump shrink a 0.1 m error far below it.
    """

    id: ClassVar[str] = "hb-fig15"
    title: ClassVar[str] = "Hersch-Billard Fig. 15: sudden target displacements"
    seed: ClassVar[str] = "hersch-billard-2008-multireferential-reaching, section 5.5, Fig. 15"
    description: ClassVar[str] = (
        "Section 5.5, Fig. 15: the kinematic multi-referential controller (eqs. 19-28) on "
        "the 4-DOF arm while the target jumps three times mid-reach; theta_T is re-sampled "
        "from the new target manifold at each jump (section 3.4). It checks that the joint "
        "velocity change caused by each jump obeys the bound tau alpha beta |jump| in the "
        "weighted norm of eq. (6) (eqs. 19-22 and the projection of eq. 14), and that "
        "every target is an attractor the hand reaches."
    )

    theta0: tuple[float, ...] = (20.0, -60.0, 0.0, -60.0)
    targets: tuple[tuple[float, float, float], ...] = (
        (0.10, -0.10, -0.05),
        (0.12, 0.0, 0.0),
        (0.05, -0.12, 0.05),
        (0.14, -0.05, -0.08),
    )
    jumps: tuple[int, ...] = (0, 50, 110, 170)
    steps: int = 450
    gamma: float = 0.05
    length_unit: float = SEED_LENGTH_UNIT  # m

    def controller(self) -> MultiReferential:
        """The kinematic controller of the experiment (seed defaults, gamma of Fig. 14)."""
        return MultiReferential(
            analytic_manifold(plants.get("hoap2_arm")),
            gamma=self.gamma,
            length_unit=self.length_unit,
        )

    def run(self, config: ExperimentConfig) -> Result:
        """Roll out every target sequence; evaluate the bound's terms at each jump."""
        jumps = np.asarray(self.jumps)
        if jumps[0] != 0 or np.any(np.diff(jumps) <= 0) or jumps[-1] >= self.steps:
            raise ValueError(f"jumps must start at 0, increase and end before {self.steps}")
        controller = self.controller()
        targets = np.asarray(self.targets, dtype=float)
        theta0 = np.deg2rad(np.asarray(self.theta0, dtype=float))
        sequences = target_sequences(targets, jumps, self.steps)
        states, hands = _rollouts(controller, jnp.asarray(theta0), jnp.asarray(sequences))
        # (K, steps, n); row t is the state after step t + 1, which steps toward sequences[:, t].
        theta_dot = np.asarray(states.theta_dot)
        full = len(targets) - 1
        terms = {"theta_target_old": [], "theta_target_new": [], "w_theta": [], "w_x": []}
        terms["jacobian"] = []
        for k in range(1, len(targets)):
            before = jax.tree.map(lambda leaf, j=jumps[k]: leaf[full, j - 1], states)
            values = _jump_terms(controller, before, targets[k - 1], targets[k])
            for name, value in zip(terms, values, strict=True):
                terms[name].append(np.asarray(value))
        index = jumps[1:]
        return {
            "theta0": theta0,
            "targets": targets,
            "jumps": jumps,
            "alpha": np.asarray(controller.vite.alpha),
            "beta": np.asarray(controller.vite.beta),
            "tau": np.asarray(controller.vite.tau),
            "theta": np.asarray(states.theta[full]),
            "theta_dot": theta_dot[full],
            "theta_target": np.asarray(states.theta_target[full]),
            "hand": np.asarray(hands[full]),
            "final_errors": np.linalg.norm(np.asarray(hands[:, -1]) - targets, axis=-1),
            "finite": np.isfinite(np.asarray(states.theta)).all(axis=(1, 2)),
            "reinitialized": np.asarray(states.reinitialized[full]),
            "clipped": np.asarray(states.clipped).any(axis=1),
            # The jump step with and without the jump (sequence k vs k - 1), (K - 1, n).
            "jump_velocity": theta_dot[np.arange(1, full + 1), index],
            "no_jump_velocity": theta_dot[np.arange(full), index],
            "velocity_before": theta_dot[full, index - 1],
            **{name: np.stack(value) for name, value in terms.items()},
        }

    def bound_ratios(self, result: Result) -> np.ndarray:
        """Per jump: the W-norm of the jump-induced velocity change (lhs of the bound)
        over tau alpha beta times the W-norm of the sub-systems' target jumps (K - 1,)."""
        delta = result["jump_velocity"] - result["no_jump_velocity"]
        w_theta, w_x = result["w_theta"], result["w_x"]
        x_delta = np.einsum("kmn,kn->km", result["jacobian"], delta)
        target_jump = result["theta_target_new"] - result["theta_target_old"]
        hand_jump = np.diff(result["targets"], axis=0)
        gain = float(result["tau"] * result["alpha"] * result["beta"])
        velocity_change = weighted_norm(delta, x_delta, w_theta, w_x)
        return np.asarray(
            velocity_change / (gain * weighted_norm(target_jump, hand_jump, w_theta, w_x))
        )

    def checks(self, result: Result) -> list[Check]:
        """Invariants: finite, no joint stop, theta_T re-initialized at each jump, the
        jump bound, every target reached. Seed: continuous velocity across the jumps."""
        jumps = result["jumps"]
        ratios = self.bound_ratios(result)
        errors_mm = 1e3 * result["final_errors"]
        change = np.linalg.norm(result["jump_velocity"] - result["velocity_before"], axis=1)
        first_order = float(result["beta"]) * np.linalg.norm(
            result["theta_target_new"] - result["theta_target_old"], axis=1
        )
        speed = float(np.linalg.norm(result["theta_dot"], axis=1).max())
        return [
            finite_check(result["finite"], "every rollout's joint angles are finite"),
            count_check(
                "invariant",
                "no joint stop acts",
                "the joint box clip of eq. (25) never acts in any sequence (the bound needs "
                "it off)",
                ~result["clipped"],
            ),
            count_check(
                "invariant",
                "theta_T re-initialized at each jump",
                "state.reinitialized at the step of each target jump (section 3.4)",
                result["reinitialized"][jumps[1:]],
            ),
            invariant(
                "jump-induced velocity change / bound",
                "max over jumps of |delta theta_dot|_W / (tau alpha beta |(Delta theta_T, "
                "Delta x_T)|_W) <= 1 (eq. 14 is a W-orthogonal projection)",
                float(ratios.max()),
                "<=",
                1.0 + ROUND_OFF,
                note="ratios per jump: " + ", ".join(f"{r:.3f}" for r in ratios),
            ),
            invariant(
                "every target reached [mm]",
                "largest |K(theta) - x_T| at the end of each sequence (target k held after "
                "jump k) <= 1 mm",
                float(errors_mm.max()),
                "<=",
                1e3 * ENDPOINT_TOLERANCE,
                note="per target: " + ", ".join(f"{e:.2g}" for e in errors_mm),
            ),
            seed(
                "continuous velocity across the jumps",
                SEED_CLAIM,
                float((change / first_order).max()),
                "<=",
                2 * float(result["tau"] * result["alpha"]),
                note="largest |theta_dot after the jump step - theta_dot before| over the "
                "velocity jump a first-order system would make, beta |Delta theta_T| (ratio "
                "1: a discontinuity that does not shrink with the step). Continuous here "
                "means at most 2 tau alpha: tau alpha for the jump's own part (the bound "
                "above) plus the step's regular VITE acceleration, of the same order. "
                f"Largest change at a jump: {change.max():.3g} rad/step; peak joint speed "
                f"{speed:.3g} rad/step.",
            ),
        ]

    def tables(self, result: Result) -> dict[str, Table]:
        """Per jump: step, target jump, theta_T jump, velocity change and bound ratio."""
        change = np.linalg.norm(result["jump_velocity"] - result["velocity_before"], axis=1)
        return {
            "target jumps": {
                "jump": np.arange(1, len(result["jumps"])),
                "step": result["jumps"][1:],
                "|Delta x_T| [mm]": 1e3
                * np.linalg.norm(np.diff(result["targets"], axis=0), axis=1),
                "|Delta theta_T| [deg]": np.rad2deg(
                    np.linalg.norm(result["theta_target_new"] - result["theta_target_old"], axis=1)
                ),
                "|theta_dot change| [deg/step]": np.rad2deg(change),
                "bound ratio": self.bound_ratios(result),
                "error of target k-1 held [mm]": 1e3 * result["final_errors"][:-1],
            }
        }

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Left: hand path (two projections) with the jump points and the targets;
        right: joint velocities with vertical bars at the jumps."""
        hand, targets, jumps = 1e3 * result["hand"], 1e3 * result["targets"], result["jumps"]
        start = 1e3 * np.asarray(self.controller().output(result["theta0"]))
        path = np.vstack([start, hand])
        figure = Figure(figsize=(15, 4.8), layout="constrained")
        axes = figure.subplots(1, 3, width_ratios=[1, 1, 1.6])
        for ax, (i, j) in zip(axes[:2], ((0, 1), (0, 2)), strict=True):
            ax.plot(path[:, i], path[:, j], "k-", lw=1.5)
            ax.plot(path[jumps, i], path[jumps, j], "o", mfc="none", mec="C0", ms=9)
            ax.plot(targets[:, i], targets[:, j], "s", mfc="none", mec="C3", ms=9)
            for k in range(len(targets)):
                ax.annotate(str(k), targets[k, [i, j]], xytext=(6, 6), textcoords="offset points")
                ax.annotate(str(k), path[jumps[k], [i, j]], xytext=(-12, 6), color="C0",
                            textcoords="offset points")  # fmt: skip
            ax.set(xlabel="xyz"[i] + " [mm]", ylabel="xyz"[j] + " [mm]", aspect="equal")
            ax.set_title("hand path: at o the target jumps to s")
        steps = np.arange(1, len(hand) + 1)
        for n, name in enumerate(JOINTS):
            axes[2].plot(steps, np.rad2deg(result["theta_dot"][:, n]), label=name)
        for jump in jumps[1:]:
            axes[2].axvline(jump, color="0.5", lw=1)
        axes[2].set(xlabel="step", ylabel="joint velocity [deg/step]", title="joint velocities")
        axes[2].legend()
        figure.suptitle(self.title)
        out = Path(folder) / "fig15.png"
        figure.savefig(out, dpi=90)
        return [out]


register(HBFig15())
