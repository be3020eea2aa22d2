"""References that an outer controller hands to an inner one: desired motions in
joint or output space, and the measured motion they are compared with."""

from __future__ import annotations

import equinox as eqx
import jax
from jax import Array

from ..._validate import check_shape
from ...plants import AbstractMechanicalPlant, plant_name
from ...task import SPACES, Task


class MotionReference(eqx.Module):
    """A desired motion at one instant: position, velocity and acceleration, (d,) each.

    `space` says which coordinates, as for a `Task`: "joint" (q [rad], qd [rad/s],
    qdd [rad/s^2], d = nq) or "output" (the task output y [m], y' [m/s], y''
    [m/s^2], d = ny). Hersch-Billard's kinematic controller hands joint references
    to the robot's position controller (section 4); a Cartesian planner hands
    output references to an operational-space tracker.
    """

    position: Array
    velocity: Array
    acceleration: Array
    space: str = eqx.field(static=True, default="joint")

    def __check_init__(self):
        if self.space not in SPACES:
            raise ValueError(f"reference space must be one of {SPACES}, got {self.space!r}")
        shape = self.position.shape
        if len(shape) != 1:
            raise ValueError(f"the reference position must be a vector (d,), got shape {shape}")
        check_shape("the reference velocity", self.velocity, shape)
        check_shape("the reference acceleration", self.acceleration, shape)


def space_dimension(model: AbstractMechanicalPlant, space: str) -> int:
    """The number of coordinates of `space` for `model`: nq (joint) or ny (output)."""
    return model.nq if space == "joint" else model.ny


def check_task_dimension(model: AbstractMechanicalPlant, task: Task) -> None:
    """Raise ValueError unless the task's targets have the dimension of its space."""
    expected = space_dimension(model, task.space)
    if task.dim != expected:
        raise ValueError(
            f"the {task.space}-space task for {plant_name(model)} needs targets of "
            f"dimension {expected}, got {task.dim}"
        )


def task_space_state(model: AbstractMechanicalPlant, space: str, x: Array) -> tuple[Array, Array]:
    """The measured position and velocity of plant state x = [q, qd] in `space`:
    (q, qd) in joint space, (y, J_y qd) in output space, (d,) each."""
    q, qd = x[: model.nq], x[model.nq :]
    if space == "joint":
        return q, qd
    return model.output(x), model.output_jacobian(q) @ qd


def check_motion_reference(who: str, reference, dimensions: dict[str, int]) -> None:
    """Raise TypeError unless `reference` (or its shape, from `jax.eval_shape`) is a
    `MotionReference` in one of the spaces of `dimensions` (space -> d), and
    ValueError unless its vectors have that space's dimension d."""
    if not isinstance(reference, MotionReference):
        kind = "an array" if isinstance(reference, jax.ShapeDtypeStruct | Array) else None
        raise TypeError(
            f"{who} tracks a MotionReference (position, velocity, acceleration), got "
            f"{kind or type(reference).__name__}"
        )
    if reference.space not in dimensions:
        raise TypeError(
            f"{who} tracks references in {' or '.join(dimensions)} space, got one in "
            f"{reference.space} space"
        )
    d = dimensions[reference.space]
    if reference.position.shape != (d,):
        raise ValueError(
            f"{who} tracks {reference.space}-space references of dimension {d}, got one of "
            f"shape {reference.position.shape}"
        )
