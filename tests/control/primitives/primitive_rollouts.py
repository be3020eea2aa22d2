"""Continuous-time rollouts of the primitive controllers through a target schedule.

The controller follows the task's schedule at the start of each step (`follow`: it
re-plans when the target has jumped) and its plan is evaluated at every RK4 stage
(`planned_control`, no sample-and-hold and no re-planning inside a step). With the
jump times on the step grid, each movement is then integrated as the continuous-time
law it is, and a reach's error is RK4's, O(dt^4) (zero for a feedforward plan on the
exact model: q is then cubic in t, which RK4 integrates exactly).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from reachkit.sim import rk4_step


def planned_rollout(controller, plant, x0, task, dt, steps: int):
    """States (steps + 1, nx) of `plant` under `controller` from x0 at t = 0 for the
    task, by `steps` RK4 steps of dt (pure and jittable; dt may be traced)."""

    def step(carry, k):
        x, state = carry
        t = k * dt
        state = controller.follow(state, x, t)

        def field(y, s):
            return plant.dynamics(y, controller.planned_control(state, y, s))

        x = rk4_step(field, x, t, dt)
        return (x, state), x

    carry = (x0, controller.init(x0, task))
    _, states = jax.lax.scan(step, carry, jnp.arange(steps))
    return jnp.concatenate([x0[None], states])
