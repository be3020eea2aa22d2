"""Minimum-jerk trajectories (Flash & Hogan 1985): quintic polynomials in time."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from ...task import Task


def quintic_coefficients(start: tuple, end: tuple, duration: Array) -> Array:
    """Coefficients c0..c5 (6, d) of the quintic joining two (position, velocity,
    acceleration) states in `duration` seconds: the minimum-jerk path between them.
    """
    (p0, v0, a0), (p1, v1, a1) = start, end
    T = duration
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * dp - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
    return jnp.stack([p0, v0, a0 / 2, c3, c4, c5])


def quintic_state(coefficients: Array, t: Array) -> tuple[Array, Array, Array]:
    """Position, velocity and acceleration of a quintic at time t (clipped to t >= 0)."""
    t = jnp.maximum(t, 0.0)
    c = coefficients
    powers = t ** jnp.arange(6)
    position = powers @ c
    velocity = (jnp.arange(1, 6) * powers[:5]) @ c[1:]
    acceleration = (jnp.array([2.0, 6.0, 12.0, 20.0]) * powers[:4]) @ c[2:]
    return position, velocity, acceleration


def minimum_jerk(start, goal, duration, t) -> tuple[Array, Array, Array]:
    """Rest-to-rest minimum-jerk reference from `start` to `goal` in `duration` s.

    y(t) = start + (goal - start)(10 s^3 - 15 s^4 + 6 s^5), s = t / T, held at
    `goal` after T. Returns position, velocity and acceleration at time t.
    """
    start, goal = jnp.asarray(start), jnp.asarray(goal)
    zero = jnp.zeros_like(start)
    c = quintic_coefficients((start, zero, zero), (goal, zero, zero), duration)
    p, v, a = quintic_state(c, jnp.minimum(t, duration))
    after = t >= duration
    return jnp.where(after, goal, p), jnp.where(after, zero, v), jnp.where(after, zero, a)


class MinimumJerkPlan(eqx.Module):
    """A minimum-jerk reference toward the target of one task segment.

    From `start_time` the reference is the quintic `coefficients` in (t -
    start_time) for the task's movement time T, ending at the (possibly moving)
    target with its velocity; after that it is the target itself.
    """

    segment: Array
    start_time: Array
    coefficients: Array


def plan_toward(task: Task, segment: Array, start_time: Array, start: tuple) -> MinimumJerkPlan:
    """Plan from `start` = (position, velocity, acceleration) at `start_time` to the
    target of `segment`, reached with its velocity and zero acceleration after T.
    """
    arrival = start_time + task.duration
    goal = task.targets[segment] + task.velocities[segment] * (arrival - task.switch_times[segment])
    end = (goal, task.velocities[segment], jnp.zeros_like(goal))
    return MinimumJerkPlan(segment, start_time, quintic_coefficients(start, end, task.duration))


def reference_at(task: Task, plan: MinimumJerkPlan, t: Array) -> tuple[Array, Array, Array]:
    """Reference position, velocity and acceleration at time t."""
    elapsed = t - plan.start_time
    p, v, a = quintic_state(plan.coefficients, jnp.minimum(elapsed, task.duration))
    done = elapsed >= task.duration
    target = task.target_at(t)
    velocity = task.velocities[plan.segment]
    return (
        jnp.where(done, target, p),
        jnp.where(done, velocity, v),
        jnp.where(done, jnp.zeros_like(a), a),
    )


def follow_schedule(task: Task, plan: MinimumJerkPlan, t: Array) -> MinimumJerkPlan:
    """Re-plan from the current reference when the task's schedule switches segment."""
    segment = task.segment_at(t)
    replanned = plan_toward(task, segment, t, reference_at(task, plan, t))
    return jax.tree.map(
        lambda new, old: jnp.where(segment != plan.segment, new, old), replanned, plan
    )
