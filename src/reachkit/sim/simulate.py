"""Rollouts: one `lax.scan` per trajectory, a `vmap` per batch."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_finite, check_shape, is_concrete
from ..control._controller import AbstractController
from ..plants._plant import AbstractPlant
from ..task import Task

INTEGRATORS = ("euler", "semi_implicit", "rk4")


class ForcePulse(eqx.Module):
    """A constant force [N] at the end effector during [start, start + duration) s.

    The force has the plant's output dimension (Hersch-Billard 5.5 perturbs the
    hand in Cartesian space).
    """

    force: Array
    start: float
    duration: float

    def __check_init__(self):
        if self.duration <= 0:
            raise ValueError(f"pulse duration must be positive, got {self.duration}")

    def at(self, t: Array) -> Array:
        # Sample times k dt carry rounding errors: an edge within 1 ns counts as reached.
        edge = 1e-9
        active = (t >= self.start - edge) & (t < self.start + self.duration - edge)
        return jnp.where(active, jnp.asarray(self.force, jnp.float64), 0.0)


class Trajectory(eqx.Module):
    """A rollout: `steps` steps of `dt` seconds (batches lead every array).

    times (steps+1,), states (steps+1, nx), controls (steps, nu) (the controls
    applied, noise included), outputs (steps+1, ny), targets (steps+1, d) (the
    task's target schedule), finite (steps+1,) (False from the first state that
    holds NaN or infinity on).
    """

    times: Array
    states: Array
    controls: Array
    outputs: Array
    targets: Array
    finite: Array

    @property
    def all_finite(self) -> Array:
        return jnp.all(self.finite, axis=-1)


def _integrate(
    integrator: str, plant: AbstractPlant, f: Callable, u: Array, x: Array, t: Array, dt: float
) -> Array:
    """One step of x' = f(x, t) with the control u held over the step."""
    if integrator == "euler":
        return x + dt * f(x, t)
    if integrator == "semi_implicit":
        # Velocities (and other states) first, then positions with the new velocities.
        npos = plant.n_position
        x_rest = x[npos:] + dt * f(x, t)[npos:]
        x_mid = jnp.concatenate([x[:npos], x_rest])
        return jnp.concatenate([x[:npos] + dt * plant.position_rate(x_mid, u), x_rest])
    return rk4_step(f, x, t, dt)


def rk4_step(f: Callable, x: Array, t: Array, dt) -> Array:
    """One classical Runge-Kutta step of x' = f(x, t) from (x, t) over dt."""
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _validate(plant, controller, x0, dt, steps, integrator, noise, key, force_pulse):
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(controller, AbstractController):
        raise TypeError(
            f"controller must be an AbstractController, got {type(controller).__name__}"
        )
    check_shape("x0", x0, (plant.nx,))
    check_finite("x0", x0)
    if not (isinstance(dt, float | int) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if not (isinstance(steps, int | np.integer) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if integrator == "semi_implicit" and plant.n_position == 0:
        raise ValueError(
            f"semi-implicit Euler needs position states; {type(plant).__name__} has none"
        )
    if not noise >= 0:
        raise ValueError(f"noise must be a non-negative standard deviation, got {noise!r}")
    if noise > 0 and key is None:
        raise ValueError("control noise needs a PRNG key: pass key=jax.random.key(seed)")
    if force_pulse is not None:
        check_shape("force_pulse.force", force_pulse.force, (plant.ny,))


def _validate_task(plant: AbstractPlant, task: Task) -> None:
    """Refuse output targets of the wrong dimension or outside the plant's reach."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be a Task, got {type(task).__name__}")
    if task.space != "output":
        return
    if task.dim != plant.ny:
        raise ValueError(f"output targets must have the plant's ny = {plant.ny}, got {task.dim}")
    if is_concrete(task.targets):
        distance = np.linalg.norm(np.asarray(task.targets), axis=-1)
        reach = plant.output_reach()
        if np.any(distance > reach):
            far = np.asarray(task.targets)[distance > reach].tolist()
            raise ValueError(
                f"targets {far} lie outside the workspace: farther than {reach:.4g} m from "
                "the base, the most the end effector can reach"
            )


def simulate(
    plant: AbstractPlant,
    controller: AbstractController,
    x0: Array,
    task: Task,
    dt: float,
    steps: int,
    *,
    integrator: str = "rk4",
    noise: float = 0.0,
    key: Array | None = None,
    force_pulse: ForcePulse | None = None,
) -> Trajectory:
    """Roll out `controller` on `plant` from `x0` for `steps` steps of `dt` seconds.

    Main arguments
    --------------
    plant: the simulated plant (the controller may hold a different model).
    controller: an `AbstractController`; its state starts from `init(x0, task)`.
    x0: initial state (nx,).
    task: the target schedule (fixed target, jumps, moving target).
    dt, steps: step length [s] and number of steps; the control is computed at
        the start of each step and held over it.

    Other arguments
    ---------------
    integrator: "euler", "semi_implicit" (symplectic Euler on the plant's
        position states) or "rk4".
    noise: control-multiplicative noise, u (1 + noise * eps) with eps standard
        normal, independent per component and step (Todorov-Li-Pan).
    key: PRNG key for the noise (required when noise > 0).
    force_pulse: an external force at the end effector (Hersch-Billard 5.5).

    Returns a `Trajectory`. Non-finite states are flagged in `finite`, not
    raised, so that a batch under `vmap` reports each rollout's status.
    """
    x0 = jnp.asarray(x0, jnp.float64)
    _validate(plant, controller, x0, dt, steps, integrator, noise, key, force_pulse)
    _validate_task(plant, task)
    key = jax.random.key(0) if key is None else key
    return _rollout(
        plant,
        controller,
        x0,
        task,
        float(dt),
        int(steps),
        integrator,
        float(noise),
        key,
        force_pulse,
    )


def _rollout_trajectory(
    plant, controller, x0, task, dt, steps, integrator, noise, key, force_pulse
):
    def vector_field(u, t_step):
        # The force, like the control, is sampled at the start of the step and held.
        force = None if force_pulse is None else force_pulse.at(t_step)

        def f(x, t):
            xdot = plant.dynamics(x, u)
            if force is not None:
                xdot = xdot + plant.external_force_effect(x, force)
            return xdot

        return f

    def step(carry, k):
        x, state = carry
        t = k * dt
        u, state = controller.step(state, x, t)
        if noise > 0:
            eps = jax.random.normal(jax.random.fold_in(key, k), u.shape)
            u = u * (1.0 + noise * eps)
        x_next = _integrate(integrator, plant, vector_field(u, t), u, x, t, dt)
        return (x_next, state), (x_next, u)

    state0 = controller.init(x0, task)
    _, (states, controls) = jax.lax.scan(step, (x0, state0), jnp.arange(steps))
    states = jnp.concatenate([x0[None], states])
    times = dt * jnp.arange(steps + 1)
    finite = jnp.cumprod(jnp.all(jnp.isfinite(states), axis=-1)).astype(bool)
    return Trajectory(
        times=times,
        states=states,
        controls=controls,
        outputs=jax.vmap(plant.output)(states),
        targets=jax.vmap(task.target_at)(times),
        finite=finite,
    )


_rollout = eqx.filter_jit(_rollout_trajectory)


def simulate_batch(
    plant: AbstractPlant,
    controller: AbstractController,
    x0: Array,
    task: Task,
    dt: float,
    steps: int,
    *,
    integrator: str = "rk4",
    noise: float = 0.0,
    key: Array | None = None,
    force_pulse: ForcePulse | None = None,
) -> Trajectory:
    """A batch of rollouts: a `vmap` of `simulate` over initial states, tasks and keys.

    x0 is (batch, nx). `task` is either one task, shared by the batch, or a
    batch of tasks (`stack_tasks`: every array with a leading batch axis).
    `key` is split into one key per rollout. The other arguments are those of
    `simulate`. Returns a `Trajectory` whose arrays lead with the batch axis.
    """
    x0 = jnp.asarray(x0, jnp.float64)
    if x0.ndim != 2:
        raise ValueError(f"x0 must be a batch of states (batch, nx), got shape {x0.shape}")
    batch = x0.shape[0]
    task_batched = task.targets.ndim == 3
    if task_batched and task.targets.shape[0] != batch:
        raise ValueError(f"a batch of {task.targets.shape[0]} tasks for {batch} initial states")
    _validate(plant, controller, x0[0], dt, steps, integrator, noise, key, force_pulse)
    check_finite("x0", x0)
    _validate_task(plant, task)
    keys = jax.random.split(jax.random.key(0) if key is None else key, batch)
    return _batch_rollout(
        plant,
        controller,
        x0,
        task,
        float(dt),
        int(steps),
        integrator,
        float(noise),
        keys,
        force_pulse,
        task_batched,
    )


@eqx.filter_jit
def _batch_rollout(
    plant, controller, x0, task, dt, steps, integrator, noise, keys, force_pulse, task_batched
):
    def one(x, one_task, key):
        return _rollout_trajectory(
            plant, controller, x, one_task, dt, steps, integrator, noise, key, force_pulse
        )

    return jax.vmap(one, in_axes=(0, 0 if task_batched else None, 0))(x0, task, keys)
