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
from .cascade import AbstractOuterController, reference_shape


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
