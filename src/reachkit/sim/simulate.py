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
from ..plants.discretization import INTEGRATORS, integrate_step
from ..task import Task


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
    applied: noise included, then clipped to the plant's bounds), outputs
    (steps+1, ny), targets (steps+1, d) (the task's target schedule), finite
    (steps+1,) (False from the first state that holds NaN or infinity on).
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


def _real_scalar(name: str, value, expected: str, valid: Callable[[float], bool]) -> Array:
    """`value` as a float64 JAX scalar (traced by the rollout's jit).

    Raises ValueError unless `value` is a real number or a 0-d real array (NumPy or JAX)
    and, when it is concrete (not a tracer), `valid(value)` holds.
    """
    dtype = getattr(value, "dtype", type(value))
    real = (
        isinstance(value, int | float | np.number | np.ndarray | jax.Array)
        and not isinstance(value, bool | np.bool_)
        and np.ndim(value) == 0
        and (jnp.issubdtype(dtype, jnp.floating) or jnp.issubdtype(dtype, jnp.integer))
    )
    if not real or (is_concrete(value) and not valid(float(value))):
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    return jnp.asarray(value, jnp.float64)


def _validate(plant, controller, x0, dt, steps, integrator, noise, key, force_pulse):
    """Raise TypeError/ValueError for a wrong argument; return dt and noise as float64
    JAX scalars."""
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(controller, AbstractController):
        raise TypeError(
            f"controller must be an AbstractController, got {type(controller).__name__}"
        )
    check_shape("x0", x0, (plant.nx,))
    check_finite("x0", x0)
    dt = _real_scalar("dt", dt, "a positive number of seconds", lambda v: 0 < v < np.inf)
    if not (isinstance(steps, int | np.integer) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if integrator == "semi_implicit" and plant.n_position == 0:
        raise ValueError(
            f"semi-implicit Euler needs position states; {type(plant).__name__} has none"
        )
    level = _real_scalar(
        "noise", noise, "a non-negative, finite standard deviation", lambda v: 0 <= v < np.inf
    )
    if key is None and not (is_concrete(noise) and float(noise) == 0):
        raise ValueError("control noise needs a PRNG key: pass key=jax.random.key(seed)")
    if key is not None and not (
        isinstance(key, jax.Array)
        and jnp.issubdtype(key.dtype, jax.dtypes.prng_key)
        and key.shape == ()
    ):
        raise TypeError(f"key must be one PRNG key from jax.random.key(seed), got {key!r}")
    if force_pulse is not None:
        check_shape("force_pulse.force", force_pulse.force, (plant.ny,))
    return dt, level


def _is_bounded(plant: AbstractPlant) -> bool:
    """Whether the rollout clips the controls: some bound is finite, or the bounds are
    traced. Decided statically, so that an unbounded plant's rollout holds no clip at
    all: a clip to (-inf, inf) changes no value, but it changes XLA's fusion of the
    step and so its rounding, and unbounded rollouts keep their numbers bit for bit."""
    lower, upper = plant.u_min, plant.u_max
    if not is_concrete(lower, upper):
        return True
    return bool(np.isfinite(np.asarray(lower)).any() or np.isfinite(np.asarray(upper)).any())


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
    dt: float | Array,
    steps: int,
    *,
    integrator: str = "rk4",
    noise: float | Array = 0.0,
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
    dt, steps: step length [s] (a number or a JAX scalar: traced, so a new dt does
        not recompile) and number of steps (static); the control is computed at the
        start of each step and held over it.

    Other arguments
    ---------------
    integrator: "euler", "semi_implicit" (symplectic Euler on the plant's
        position states) or "rk4" (static).
    noise: control-multiplicative noise, u (1 + noise * eps) with eps standard
        normal, independent per component and step (Todorov-Li-Pan); traced like dt.
    key: PRNG key for the noise, required when noise > 0. Without a key the control
        is applied exactly; with one, step k draws eps from `fold_in(key, k)`
        (noise = 0 then applies the control exactly too).
    force_pulse: an external force at the end effector (Hersch-Billard 5.5).

    Every control, noise included, is clipped to the plant's bounds
    (`plant.clip_control`) before it is applied and recorded.

    Returns a `Trajectory`. Non-finite states are flagged in `finite`, not
    raised, so that a batch under `vmap` reports each rollout's status.
    """
    x0 = jnp.asarray(x0, jnp.float64)
    dt, noise = _validate(plant, controller, x0, dt, steps, integrator, noise, key, force_pulse)
    _validate_task(plant, task)
    clip = _is_bounded(plant)
    return _rollout(
        plant, controller, x0, task, dt, int(steps), integrator, noise, key, force_pulse, clip
    )


def _rollout_trajectory(
    plant, controller, x0, task, dt, steps, integrator, noise, key, force_pulse, clip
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
        if key is not None:  # static: a key means noise (which may be 0)
            eps = jax.random.normal(jax.random.fold_in(key, k), u.shape)
            u = u * (1.0 + noise * eps)
        if clip:
            u = plant.clip_control(u)
        x_next = integrate_step(integrator, plant, vector_field(u, t), u, x, t, dt)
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
    dt: float | Array,
    steps: int,
    *,
    integrator: str = "rk4",
    noise: float | Array = 0.0,
    key: Array | None = None,
    force_pulse: ForcePulse | None = None,
) -> Trajectory:
    """A batch of rollouts: a `vmap` of `simulate` over initial states, tasks and keys.

    x0 is (batch, nx). `task` is either one task, shared by the batch, or a
    batch of tasks (`stack_tasks`: every array with a leading batch axis).
    `key` (required when noise > 0) is split into one key per rollout. The other
    arguments are those of `simulate`. Returns a `Trajectory` whose arrays lead
    with the batch axis.
    """
    x0 = jnp.asarray(x0, jnp.float64)
    if x0.ndim != 2:
        raise ValueError(f"x0 must be a batch of states (batch, nx), got shape {x0.shape}")
    batch = x0.shape[0]
    task_batched = task.targets.ndim == 3
    if task_batched and task.targets.shape[0] != batch:
        raise ValueError(f"a batch of {task.targets.shape[0]} tasks for {batch} initial states")
    dt, noise = _validate(plant, controller, x0[0], dt, steps, integrator, noise, key, force_pulse)
    check_finite("x0", x0)
    _validate_task(plant, task)
    keys = None if key is None else jax.random.split(key, batch)
    return _batch_rollout(
        plant,
        controller,
        x0,
        task,
        dt,
        int(steps),
        integrator,
        noise,
        keys,
        force_pulse,
        _is_bounded(plant),
        task_batched,
    )


@eqx.filter_jit
def _batch_rollout(
    plant, controller, x0, task, dt, steps, integrator, noise, keys, force_pulse, clip, batched
):
    def one(x, one_task, key):
        return _rollout_trajectory(
            plant, controller, x, one_task, dt, steps, integrator, noise, key, force_pulse, clip
        )

    return jax.vmap(one, in_axes=(0, 0 if batched else None, 0))(x0, task, keys)
