"""Reaching setups shared by experiments and benchmarks: a plant, its start and targets.

`CentreOut`: a limb (a mechanical plant, or the muscle arm) at rest at q0 reaches, in
one movement time,
targets around its start hand position y0 = h(q0) in the plane of its output,
y0 + r_k (cos a_k, sin a_k): `n` directions on a circle (the reaching experiments'
8 targets every 45 degrees) or random directions and radii from a seed (the
benchmark's batches). It hands `simulate_batch` its initial states and tasks.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._validate import check_finite, check_shape
from .plants import AbstractPlant
from .task import Task, stack_reaches


def _check_count(name: str, value) -> None:
    if not (isinstance(value, int | np.integer) and value >= 1):
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def _check_duration(value) -> None:
    if not (isinstance(value, float | int) and np.isfinite(value) and value > 0):
        raise ValueError(f"movement_time must be a positive number of seconds, got {value!r}")


class CentreOut(eqx.Module):
    """Centre-out reaches of a limb with a planar task output (ny = 2): a plant whose
    state leads with its n_position >= 1 positions q (a mechanical plant's [q, qd], the
    muscle arm's [q, qd, a]).

    The plant starts at rest, x0 = [q0, 0] (`start_state`: every state after q zero,
    the muscle arm's activations included), its hand at
    y0 = h(x0) (`start`) [m]; reach k goes to y0 + radii[k] (cos angles[k],
    sin angles[k]) (`targets`), angles [rad] from the output's first axis, radii
    [m], in `movement_time` T [s]. Build it with `CentreOut.circle` or
    `CentreOut.random`; `tasks()` and `initial_states()` are the batch for
    `simulate_batch`, `repeat` repeats each reach (e.g. once per noise sample).

    Raises TypeError for a plant without position states, ValueError for an output
    that is not planar, a wrong or non-finite q0, angles and radii that are not
    matching non-empty (n,) arrays, radii that are not positive, a movement time
    that is not positive, or a target beyond the plant's reach (`output_reach`).
    """

    plant: AbstractPlant
    q0: np.ndarray
    angles: np.ndarray
    radii: np.ndarray
    movement_time: float

    def __init__(self, plant: AbstractPlant, q0, angles, radii, movement_time: float):
        if not (isinstance(plant, AbstractPlant) and plant.n_position >= 1):
            raise TypeError(
                "plant must be a limb: an AbstractPlant whose state leads with its positions "
                f"(n_position >= 1), got {type(plant).__name__}"
            )
        if plant.ny != 2:
            raise ValueError(
                f"centre-out reaches need a planar task output (ny = 2), got ny = {plant.ny}"
            )
        q0 = np.asarray(q0, dtype=float)
        check_shape("q0", q0, (plant.n_position,))
        check_finite("q0", q0)
        angles, radii = np.asarray(angles, dtype=float), np.asarray(radii, dtype=float)
        check_shape("angles", angles, (None,))
        check_shape("radii", radii, angles.shape)
        check_finite("angles", angles)
        if angles.size == 0 or not np.all(radii > 0) or not np.all(np.isfinite(radii)):
            raise ValueError(
                f"radii must be positive finite distances [m], one per angle (at least one), "
                f"got {radii.tolist()}"
            )
        _check_duration(movement_time)
        self.plant, self.q0, self.angles, self.radii = plant, q0, angles, radii
        self.movement_time = movement_time
        reach = plant.output_reach()
        far = np.linalg.norm(self.targets, axis=-1) >= reach
        if far.any():
            raise ValueError(
                f"{int(far.sum())} targets lie beyond the reach {reach:.3g} m of the plant "
                f"(outside the workspace), e.g. {self.targets[far][0].tolist()}"
            )

    @classmethod
    def circle(
        cls, plant: AbstractPlant, q0, n: int, radius: float, movement_time: float
    ) -> CentreOut:
        """`n` targets every 2 pi / n rad, from angle 0, on a circle of `radius` [m]
        around the start hand position."""
        _check_count("n", n)
        angles = 2 * np.pi * np.arange(n) / n
        return cls(plant, q0, angles, np.full(n, radius, dtype=float), movement_time)

    @classmethod
    def random(
        cls,
        plant: AbstractPlant,
        q0,
        count: int,
        radii: tuple[float, float],
        movement_time: float,
        *,
        seed: int = 0,
    ) -> CentreOut:
        """`count` targets at uniform random directions in [0, 2 pi) and distances in
        `radii` = (smallest, largest) [m] from the start hand position, drawn in that
        order by `numpy.random.default_rng(seed)`: the same seed, the same targets."""
        _check_count("count", count)
        low, high = radii
        if not (0 < low <= high < np.inf):
            raise ValueError(
                f"radii must be (smallest, largest) with 0 < smallest <= largest, got {radii!r}"
            )
        rng = np.random.default_rng(seed)
        angles = rng.uniform(0.0, 2 * np.pi, count)
        return cls(plant, q0, angles, rng.uniform(low, high, count), movement_time)

    def __len__(self) -> int:
        return len(self.angles)

    @property
    def start_state(self) -> Array:
        """x0 = [q0, 0] (nx,): the plant at rest."""
        rest = jnp.zeros(self.plant.nx - self.plant.n_position)
        return jnp.concatenate([jnp.asarray(self.q0, jnp.float64), rest])

    @property
    def start(self) -> np.ndarray:
        """The start hand position y0 = h(x0) (2,) [m]."""
        return np.asarray(self.plant.output(self.start_state))

    @property
    def targets(self) -> np.ndarray:
        """The targets y0 + r_k (cos a_k, sin a_k) (n, 2) [m]."""
        directions = np.stack([np.cos(self.angles), np.sin(self.angles)], -1)
        return self.start + self.radii[:, None] * directions

    def tasks(self) -> Task:
        """The batch of output-space reaches (n tasks, one segment each, duration T)."""
        return stack_reaches(self.targets, self.movement_time)

    def initial_states(self) -> Array:
        """x0 for every reach, (n, nx): the batch of initial states of `simulate_batch`."""
        return jnp.tile(self.start_state, (len(self), 1))

    def repeat(self, count: int) -> CentreOut:
        """Each reach `count` times in a row (n count reaches), e.g. one per noise sample."""
        _check_count("count", count)
        return CentreOut(
            self.plant,
            self.q0,
            np.repeat(self.angles, count),
            np.repeat(self.radii, count),
            self.movement_time,
        )
