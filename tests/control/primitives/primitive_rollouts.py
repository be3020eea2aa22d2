"""Continuous-time rollouts of the primitive controllers through a target schedule, by
the adaptive reference (`reachkit.sim.closed_loop_reference`: diffrax Dopri8, PID
step-size control, tolerance 1e-12).

A schedule is piecewise constant with jumps at known times. The controller follows it
at each saved time (`follow`: it re-plans from the current state when the target has
jumped, and keeps its plan otherwise), and the plan in force is integrated from there
to the next saved time with the control at every instant (`planned_control`: no
sample-and-hold, no re-planning inside an interval). With the jump times among the
saved times, each movement is the continuous-time law it is, integrated to the
reference's tolerance.

What the tests' error bound needs is enforced here: each interval takes at most
`MAX_STEPS` solver steps (diffrax raises beyond), and every saved state lies in the
ball |x|_inf <= `state_bound` (`eqx.error_if` raises otherwise).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from reachkit.sim import closed_loop_reference


def _planned_control(controller, state, x, t):
    return controller.planned_control(state, x, t)


#: Solver steps allowed per interval between saved times (diffrax raises beyond).
MAX_STEPS = 16


def planned_reference(controller, plant, x0, task, dt, samples: int, *, state_bound: float):
    """States (samples + 1, nx) of `plant` under the primitive `controller` from x0 at
    t = 0 for the task, at the times k dt [s], k = 0, ..., samples.

    `init` plans at t = 0; at each k dt, `follow` re-plans if the task's segment has
    switched, and the plan is integrated to (k + 1) dt by the reference. Every switch
    time in (0, samples dt] must be a multiple of dt, the re-planning being at the saved
    times: another raises (eqx.error_if, inside jit too), as do an interval needing more
    than `MAX_STEPS` solver steps and a saved state with |x|_inf > state_bound. Pure and
    jittable (dt and the task may be traced); the control law is passed as a pytree
    (eqx.Partial), so one compilation of the solver serves every interval.
    """
    times = jnp.arange(samples + 1) * dt
    switches = task.switch_times
    inside = (switches > 0) & (switches <= times[-1])
    on_grid = jnp.any(switches[:, None] == times[None, :], axis=1)
    x0 = eqx.error_if(
        x0, jnp.any(inside & ~on_grid), "a switch time of the task is not a multiple of dt"
    )

    def interval(carry, bounds):
        x, state = carry
        t, t_next = bounds
        state = controller.follow(state, x, t)
        law = eqx.Partial(_planned_control, controller, state)
        x = closed_loop_reference(plant, law, x, t_next, t0=t, max_steps=MAX_STEPS)
        return (x, state), x

    carry = (x0, controller.init(x0, task))
    _, states = jax.lax.scan(interval, carry, (times[:-1], times[1:]))
    states = jnp.concatenate([x0[None], states])
    return eqx.error_if(
        states, jnp.max(jnp.abs(states)) > state_bound, "a state left the stated bound"
    )
