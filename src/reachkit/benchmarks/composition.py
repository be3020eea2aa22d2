"""Composition adds nothing to a rollout's cost: a cascade against the same law
written as one controller.

The cascade `Cascade(MinimumJerkReference(arm), ComputedTorqueTracker(arm))` (a
minimum-jerk reference generator, the outer level, tracked by computed torque,
the inner level) against `ComputedTorque(arm)`, which computes the same reference
and the same torque law in one controller. Both drive batches of reaches of the
Nori-Frezza arm (Table 1) from the nf-fig2 start (q0 = (pi/4, pi/2) rad, at rest),
in joint space (targets q0 + U(-0.5, 0.5) rad per joint) and in output space
(hand targets at random directions, 5-15 cm away), T = 0.5 s, dt = 1 ms, RK4.
Timed: one `simulate_batch` rollout of `steps` steps, jitted as a whole and
returning the final states only (as in reachkit.benchmarks.primitives: the
per-call validation and dispatch are left out), the two controllers alternately
in the same process, best of `rounds`. The ratio is cascade / ComputedTorque per
state and step: 1 means the composition costs nothing (under `jit` both trace to
the same operations). The rows also give the largest difference between the two
controllers' final states: the same trajectories, to round-off.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import plants
from ..control import Cascade, ComputedTorque, ComputedTorqueTracker, MinimumJerkReference
from ..plants import Chain
from ..sim import Task, simulate_batch

MOVEMENT_TIME = 0.5  # s
DT = 1e-3  # s
STEPS = 100  # rollout length per timed call (the first 0.1 s of the reaches)
Q0 = (np.pi / 4, np.pi / 2)  # rad, the nf-fig2 start posture
JOINT_RANGE = 0.5  # rad, joint targets q0 + U(-JOINT_RANGE, JOINT_RANGE)
RADII = (0.05, 0.15)  # m, distances of the hand targets
SPACES = ("joint", "output")


@dataclass(frozen=True)
class Row:
    space: str
    batch: int
    steps: int
    cascade: float  # s per state and step
    direct: float  # s per state and step, ComputedTorque
    gap: float  # largest |x_T(cascade) - x_T(ComputedTorque)| over the batch


def controllers(arm: Chain) -> dict[str, object]:
    """The two controllers compared: the cascade and ComputedTorque, default gains."""
    return {
        "cascade": Cascade(MinimumJerkReference(arm), ComputedTorqueTracker(arm)),
        "direct": ComputedTorque(arm),
    }


def reaches(arm: Chain, space: str, batch: int, seed: int = 0) -> tuple[jnp.ndarray, Task]:
    """Initial states (batch, 4) at the nf-fig2 start and a batch of reach tasks in
    `space` toward random targets (see the module docstring)."""
    if space not in SPACES:
        raise ValueError(f"space must be one of {SPACES}, got {space!r}")
    if not (isinstance(batch, int) and batch >= 1):
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    rng = np.random.default_rng(seed)
    x0 = jnp.concatenate([jnp.asarray(Q0, jnp.float64), jnp.zeros(arm.nq)])
    if space == "joint":
        targets = np.asarray(Q0) + rng.uniform(-JOINT_RANGE, JOINT_RANGE, (batch, arm.nq))
    else:
        angle, radius = rng.uniform(0.0, 2 * np.pi, batch), rng.uniform(*RADII, batch)
        offsets = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        targets = np.asarray(arm.output(x0)) + offsets
    reach = functools.partial(Task.reach, duration=MOVEMENT_TIME, space=space)
    return jnp.tile(x0, (batch, 1)), jax.vmap(reach)(jnp.asarray(targets))


def alternating_best_times(calls: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Best wall time [s] of each call over `rounds` rounds, the calls alternating
    within each round (so that a slow spell of a shared machine hits both); the
    first call of each (compilation) is not timed."""
    for call in calls.values():
        jax.block_until_ready(call())
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.perf_counter()
            jax.block_until_ready(call())
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def final_states(arm: Chain, controller, steps: int) -> Callable:
    """A jitted function (x0 (batch, 4), tasks) -> the final states (batch, 4) of one
    `simulate_batch` rollout of `steps` steps (the trajectories never leave it)."""

    @jax.jit
    def run(x0, tasks):
        return simulate_batch(arm, controller, x0, tasks, DT, steps).states[:, -1]

    return run


def row(arm: Chain, space: str, batch: int, steps: int = STEPS, rounds: int = 3) -> Row:
    """Time both controllers on one batch of reaches (see the module docstring)."""
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    x0, tasks = reaches(arm, space, batch)
    finals, calls = {}, {}
    for name, controller in controllers(arm).items():
        calls[name] = functools.partial(final_states(arm, controller, steps), x0, tasks)
        finals[name] = np.asarray(calls[name]())
    best = alternating_best_times(calls, rounds)
    per_step = batch * steps
    gap = float(np.max(np.abs(finals["cascade"] - finals["direct"])))
    return Row(space, batch, steps, best["cascade"] / per_step, best["direct"] / per_step, gap)


def measure(
    quick: bool = False,
    *,
    batches: tuple[int, ...] | None = None,
    steps: int = STEPS,
    rounds: int = 3,
) -> list[Row]:
    """One row per space and batch size: batches 1 and 4096 (quick: 1 and 1024)."""
    arm = plants.get("nori_frezza_arm")
    batches = batches or ((1, 1024) if quick else (1, 4096))
    return [row(arm, space, batch, steps, rounds) for space in SPACES for batch in batches]
