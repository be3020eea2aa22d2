"""Continuous-time rollouts for tests: RK4 of a vector field, the control law
evaluated at every stage (no zero-order hold), so that a reach's error is the
integrator's, O(dt^4)."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from reachkit.sim import rk4_step


def rk4(field: Callable, x0, dt, steps: int, *, record: bool = False):
    """`steps` RK4 steps of x' = field(x, t) from x0 at t = 0.

    Returns x(steps dt), or every state (steps + 1, nx) when `record`. Pure and
    jittable (dt may be traced)."""

    def step(x, k):
        x = rk4_step(field, x, k * dt, dt)
        return x, x if record else None

    final, states = jax.lax.scan(step, x0, jnp.arange(steps))
    return jnp.concatenate([x0[None], states]) if record else final


def stage_rk4(plant, control: Callable, x0, dt, steps: int, *, record: bool = False):
    """`rk4` of x' = plant.dynamics(x, control(x, t))."""
    return rk4(lambda x, t: plant.dynamics(x, control(x, t)), x0, dt, steps, record=record)
