"""Open-loop control: a constant input, whatever the state."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ...task import Task
from .._controller import AbstractController


class ConstantControl(AbstractController):
    """u(t) = u for every state and time (zero torque: a passive plant)."""

    u: Array

    def __init__(self, u):
        self.u = jnp.atleast_1d(jnp.asarray(u, jnp.float64))

    def init(self, x0: Array, task: Task) -> None:
        return None

    def step(self, state: None, x: Array, t: Array) -> tuple[Array, None]:
        return self.u, state
