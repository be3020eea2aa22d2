"""Multi-rate loops: an outer controller stepped every k plant steps, its output
held in between (Hersch-Billard section 4: the kinematic controller at 20 Hz, the
robot's position loop at 1 kHz, k = 50)."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ...task import Task
from .cascade import AbstractInnerController, AbstractOuterController, reference_shape
from .reference import MotionReference


def _is_shape(leaf: Any) -> bool:
    return isinstance(leaf, jax.ShapeDtypeStruct)


def _zeros(shape: Any) -> Any:
    """Zeros of `shape`'s shape and dtype where it is a `jax.ShapeDtypeStruct`."""
    return jnp.zeros(shape.shape, shape.dtype) if _is_shape(shape) else shape


def _cast(value: Any, shape: Any) -> Any:
    """`value` with `shape`'s dtype where that is a `jax.ShapeDtypeStruct`."""
    return jnp.asarray(value, shape.dtype) if _is_shape(shape) else value


class MultiRateState(eqx.Module):
    phase: Array  # int32 (): plant steps since the last update, in [0, every)
    held: Any  # the reference computed at the last update
    outer: Any  # the wrapped controller's state


class MultiRate(AbstractOuterController):
    """`outer` stepped on every `every`-th call (plant step), its reference held otherwise.

    The calls are counted in the state (no comparison of float times): the
    wrapped controller runs at the calls 0, k, 2k, ... (times 0, k dt, 2 k dt, ...
    for a plant step dt), under `lax.cond`, so that it computes only then; in
    between, the reference of its last update is returned unchanged (a zero-order
    hold). Its own time step is therefore k dt: a wrapped controller that
    integrates a dynamical system (a VITE, Hersch-Billard eq. (3)) must be built
    with that step, or take it from the times it is called at.

    Fields: `outer` (an `AbstractOuterController`), `every` = k >= 1 (1: the outer
    controller itself).
    """

    outer: AbstractOuterController
    every: int = eqx.field(static=True)

    def __check_init__(self):
        if not isinstance(self.outer, AbstractOuterController):
            raise TypeError(
                f"MultiRate wraps an AbstractOuterController, got {type(self.outer).__name__}"
            )
        if isinstance(self.every, bool) or not isinstance(self.every, int | np.integer):
            raise TypeError(f"every must be an integer number of plant steps, got {self.every!r}")
        if self.every < 1:
            raise ValueError(f"every must be >= 1 plant step, got {self.every}")

    def init(self, y0: Array, task: Task) -> MultiRateState:
        state = self.outer.init(y0, task)
        reference, next_state = reference_shape(self.outer, state, y0)
        # The held branch must give the update's types: zeros of the reference's, and
        # the initial state cast to those of the state after an update (an index
        # created as int64 may come back as int32, say).
        held = jax.tree.map(_zeros, reference)
        state = jax.tree.map(_cast, state, next_state)
        return MultiRateState(jnp.zeros((), jnp.int32), held, state)

    def reference(self, state: MultiRateState, y: Array, t: Array) -> tuple[Any, MultiRateState]:
        reference, outer_state = jax.lax.cond(
            state.phase == 0,
            lambda: self.outer.reference(state.outer, y, t),
            lambda: (state.held, state.outer),
        )
        phase = (state.phase + 1) % self.every
        return reference, MultiRateState(phase, reference, outer_state)


class CommandSegment(eqx.Module):
    """A joint position command held over one command period: the position moves
    linearly from `start` to `end` (n,) [rad] between t0 and t0 + period [s]
    (Hersch-Billard section 4: the interface computer interpolates the 20 Hz
    commands linearly to the robot's 1 kHz position stream)."""

    start: Array
    end: Array
    t0: Array
    period: Array


class LinearInterpolation(AbstractInnerController):
    """A position tracker fed by the linear interpolation of held `CommandSegment`s.

    At time t the wrapped `inner` (a joint tracker such as `JointPDTracker`) tracks
    the `MotionReference` with position start + (end - start) s, s = (t - t0) /
    period clipped to [0, 1], and velocity (end - start) / period while s < 1
    (0 after), acceleration 0. Put under a `MultiRate` outer level whose commands
    come every `period`, this is a first-order hold with one period of delay, as on
    the robot.
    """

    inner: AbstractInnerController

    def task_parameters(self, x: Array) -> Array:
        return self.inner.task_parameters(x)

    def init(self, x0: Array, task: Task) -> Any:
        return self.inner.init(x0, task)

    def check_reference(self, reference) -> None:
        if not isinstance(reference, CommandSegment):
            raise TypeError(
                f"LinearInterpolation tracks CommandSegment references, got "
                f"{type(reference).__name__}"
            )
        shape = reference.start.shape
        self.inner.check_reference(
            MotionReference(*(jax.ShapeDtypeStruct(shape, reference.start.dtype),) * 3)
        )

    def track(self, state: Any, x: Array, t: Array, reference: CommandSegment):
        return self.inner.track(state, x, t, interpolate(reference, t))


def interpolate(segment: CommandSegment, t: Array) -> MotionReference:
    """The `MotionReference` of `segment` at time t [s] (see `LinearInterpolation`)."""
    s = (t - segment.t0) / segment.period
    slope = (segment.end - segment.start) / segment.period
    position = segment.start + (segment.end - segment.start) * jnp.clip(s, 0.0, 1.0)
    velocity = jnp.where(s < 1.0, slope, 0.0)
    return MotionReference(position, velocity, jnp.zeros_like(position))
