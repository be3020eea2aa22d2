"""Cascades: an outer controller's reference, tracked by an inner controller.

The outer level sees what the inner level exposes of the plant state (the task
parameters y = h(x); the whole state x for a tracker) and produces a reference
(a `MotionReference`, or a command v); the inner level turns it into the plant's
control u from the full state x. `Cascade(outer, inner)` is one
`AbstractController`, so `simulate` runs it like any other:

    y = inner.task_parameters(x)
    reference, outer_state = outer.reference(outer_state, y, t)
    u, inner_state = inner.track(inner_state, x, t, reference)

This is Todorov-Li-Pan's two-level hierarchy (Fig. 1) as much as a planner over a
tracker: see `reachkit.control.compose.hierarchy` for its vocabulary.
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ...task import Task
from .._controller import AbstractController


class AbstractOuterController(eqx.Module):
    """The outer level of a cascade: y -> reference, with its own state (kept outside).

    `init(y0, task)` and `reference(state, y, t)` are pure and jittable. y is what
    the inner level exposes (`AbstractInnerController.task_parameters`).
    """

    @abc.abstractmethod
    def init(self, y0: Array, task: Task) -> Any:
        """The outer state at t = 0 for the initial task parameters y0 and the task."""

    @abc.abstractmethod
    def reference(self, state: Any, y: Array, t: Array) -> tuple[Any, Any]:
        """The reference (a pytree) at time t [s] for task parameters y, and the next state."""


class AbstractInnerController(eqx.Module):
    """The inner level of a cascade: (x, reference) -> u, with its own state.

    `task_parameters(x)` is what the outer level sees of the plant state (the
    identity by default: a tracker's outer level sees the whole state).
    `check_reference` refuses, at the cascade's `init`, references of the wrong
    kind or dimension.
    """

    def task_parameters(self, x: Array) -> Array:
        """y = h(x), what the outer level sees: here the plant state x itself."""
        return x

    @abc.abstractmethod
    def init(self, x0: Array, task: Task) -> Any:
        """The inner state at t = 0 for the initial plant state x0 and the task."""

    @abc.abstractmethod
    def track(self, state: Any, x: Array, t: Array, reference: Any) -> tuple[Array, Any]:
        """The control u (nu,) at time t [s] in plant state x for `reference`, and
        the next state."""

    @abc.abstractmethod
    def check_reference(self, reference: Any) -> None:
        """Raise TypeError (wrong kind) or ValueError (wrong dimension) unless this
        controller can track `reference`, given by its shape (`jax.eval_shape`)."""


def reference_shape(outer: AbstractOuterController, state: Any, y: Array) -> tuple[Any, Any]:
    """The structure, shapes and dtypes (`jax.ShapeDtypeStruct` leaves) of `outer`'s
    reference and next state, from `state` and y, without computing them."""
    return eqx.filter_eval_shape(
        lambda outer, state, y: outer.reference(state, y, jnp.zeros(())), outer, state, y
    )


class CascadeState(eqx.Module):
    outer: Any
    inner: Any


class Cascade(AbstractController):
    """An outer controller's reference tracked by an inner controller, as one controller.

    Fields: `outer` (an `AbstractOuterController`) and `inner` (an
    `AbstractInnerController`). At `init` the outer level starts from the inner
    level's task parameters y0 = inner.task_parameters(x0) and the inner level
    checks the kind and dimension of the outer level's reference.

    Raises TypeError at construction when a level has the wrong type, and at
    `init` the outer's or inner's error for a reference, task or state they cannot
    take.
    """

    outer: AbstractOuterController
    inner: AbstractInnerController

    def __check_init__(self):
        for name, value, kind in (
            ("outer", self.outer, AbstractOuterController),
            ("inner", self.inner, AbstractInnerController),
        ):
            if not isinstance(value, kind):
                raise TypeError(
                    f"the {name} level of a Cascade must be an {kind.__name__}, got "
                    f"{type(value).__name__}"
                )

    def init(self, x0: Array, task: Task) -> CascadeState:
        inner_state = self.inner.init(x0, task)
        y0 = self.inner.task_parameters(x0)
        outer_state = self.outer.init(y0, task)
        self.inner.check_reference(reference_shape(self.outer, outer_state, y0)[0])
        return CascadeState(outer_state, inner_state)

    def step(self, state: CascadeState, x: Array, t: Array) -> tuple[Array, CascadeState]:
        reference, outer_state = self.outer.reference(state.outer, self.inner.task_parameters(x), t)
        u, inner_state = self.inner.track(state.inner, x, t, reference)
        return u, CascadeState(outer_state, inner_state)
