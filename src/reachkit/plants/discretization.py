"""The one-step discretizations of x' = f(x, u) that the simulator applies (explicit
Euler, semi-implicit Euler, classical RK4), shared by the rollouts (`reachkit.sim`) and
the solvers that optimize over the same discrete dynamics (iLQG): a plant-level
module, so that both import it without importing each other."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import Array

from ._plant import AbstractPlant

INTEGRATORS = ("euler", "semi_implicit", "rk4")


def integrate_step(
    integrator: str, plant: AbstractPlant, f: Callable, u: Array, x: Array, t: Array, dt: Array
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


def plant_step(
    plant: AbstractPlant, x: Array, u: Array, dt: float | Array, integrator: str = "rk4"
) -> Array:
    """The state after one step of dt [s] of x' = plant.dynamics(x, u) from x (nx,), the
    control u (nu,) held over the step: the discretization `simulate` applies at every
    step (without its noise, clipping and force pulses), for solvers that need the
    discrete dynamics x_{k+1} = F(x_k, u_k) (iLQG). integrator as in `simulate`
    (static). Pure: jit, vmap and differentiate. Raises ValueError for an unknown
    integrator."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    return integrate_step(integrator, plant, lambda x, t: plant.dynamics(x, u), u, x, 0.0, dt)


def rk4_step(f: Callable, x: Array, t: Array, dt) -> Array:
    """One classical Runge-Kutta step of x' = f(x, t) from (x, t) over dt."""
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    # A true division: XLA replaces a traced dt / 6.0 by dt * (1 / 6), which rounds
    # differently; behind the barrier the step is the same whether dt is traced or not.
    return x + dt / jax.lax.optimization_barrier(6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
