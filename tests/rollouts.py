"""Continuous-time rollouts for tests: the control law evaluated at every RK4 stage
(no zero-order hold), so that a reach's error is the integrator's, O(dt^4)."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def stage_rk4(plant, control: Callable, x0, dt, steps: int, *, record: bool = False):
    """RK4 of x' = plant.dynamics(x, control(x, t)) over `steps` steps of `dt`.

    Returns x(steps dt), or every state (steps + 1, nx) when `record`. Pure and
    jittable (dt may be traced)."""

    def f(x, t):
        return plant.dynamics(x, control(x, t))

    def step(x, k):
        t = k * dt
        k1 = f(x, t)
        k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = f(x + dt * k3, t + dt)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, x if record else None

    final, states = jax.lax.scan(step, x0, jnp.arange(steps))
    return jnp.concatenate([x0[None], states]) if record else final
