"""The controller interface: init(x0, task) -> state; step(state, x, t) -> (u, state)."""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
from jax import Array

from ..task import Task


class AbstractController(eqx.Module):
    """A feedback law with its own state, kept outside the object.

    `init` and `step` are pure and jittable. The controller's plant model is one
    of its fields; it may differ from the plant that is simulated (a model
    mismatch).
    """

    @abc.abstractmethod
    def init(self, x0: Array, task: Task) -> Any:
        """The controller state at t = 0 for initial plant state x0 and the task."""

    @abc.abstractmethod
    def step(self, state: Any, x: Array, t: Array) -> tuple[Array, Any]:
        """The control u (nu,) at time t in plant state x, and the next state."""
