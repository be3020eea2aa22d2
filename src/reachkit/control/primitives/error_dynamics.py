"""The error dynamics of feedback primitives (Nori & Frezza 2005, section 4.2, Note 7).

With v = v_ff + G(t) (z - z_d) on the linearized hand y'' = v (eq. (35)), the error
eta = z - z_d obeys eq. (27), eta' = (A + B G) eta, and an unmodelled hand
acceleration d adds B d. The controller holds v over each step (zero-order hold),
so the exact discrete form is eta_{k+1} = (Phi + Gamma G_k) eta_k + Gamma d_k with
Phi = [[I, dt I], [0, I]] and Gamma = [dt^2/2 I; dt I].
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape
from ...plants import AbstractMechanicalPlant, check_mechanical


def _hold_input_map(p: int, dt: float) -> Array:
    """Gamma = [dt^2/2 I; dt I] (2 p, p): the state change of y'' = d held over dt."""
    return jnp.vstack([0.5 * dt**2 * jnp.eye(p), dt * jnp.eye(p)])


def zoh_error_map(gain, dt: float) -> Array:
    """Phi + Gamma G (n, n): one step of the error eta = z - z_d of the double integrator
    y'' = v (eq. (35)) under v = G eta held over the step (zero-order hold), the
    discrete form of Note 7's eq. (27), eta' = (A + B G) eta.

    gain: G (p, 2 p) acting on [y, y']; dt: step [s], > 0.
    Phi = [[I, dt I], [0, I]] and Gamma = [dt^2/2 I; dt I] are exact for the held input.

    Raises ValueError for a gain that is not (p, 2 p) or a step that is not positive.
    """
    G = jnp.asarray(gain, jnp.float64)
    if G.ndim != 2 or G.shape[1] != 2 * G.shape[0]:
        raise ValueError(f"the gain must be (p, 2 p) on z = [y, y'], got shape {G.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    p = G.shape[0]
    eye = jnp.eye(p)
    Phi = jnp.block([[eye, dt * eye], [jnp.zeros((p, p)), eye]])
    return Phi + _hold_input_map(p, dt) @ G


def terminal_error(gains, disturbances, dt: float) -> Array:
    """eta(T) (n,) from eta(0) = 0 under eta_{k+1} = (Phi + Gamma G_k) eta_k + Gamma d_k.

    The error dynamics (27) of Note 7 driven by an unmodelled hand acceleration
    d_k (p,) [m/s^2] held over step k (e.g. Lambda^-1 F of a force pulse F, with
    Lambda^-1 = J M^-1 J^T): z'' = v + d with v = v_ff + G eta, so the deviation
    from the undisturbed run obeys eta' = (A + B G) eta + B d.

    gains: (steps, p, 2 p) G_k, or one (p, 2 p) gain for every step; disturbances:
    (steps, p) d_k; dt: step [s].

    Raises ValueError for disturbances that are not (steps, p) or gains of another shape.
    """
    d = jnp.asarray(disturbances, jnp.float64)
    if d.ndim != 2:
        raise ValueError(f"disturbances must be (steps, p), got shape {d.shape}")
    G = jnp.asarray(gains, jnp.float64)
    if G.ndim == 2:
        G = jnp.broadcast_to(G, (d.shape[0], *G.shape))
    if G.shape != (d.shape[0], d.shape[1], 2 * d.shape[1]):
        raise ValueError(
            f"gains must be (steps, p, 2 p) = {(d.shape[0], d.shape[1], 2 * d.shape[1])} "
            f"or (p, 2 p), got shape {G.shape}"
        )
    Gamma = _hold_input_map(d.shape[1], dt)
    maps = jax.vmap(lambda g: zoh_error_map(g, dt))(G)

    def step(eta, inputs):
        step_map, dk = inputs
        return step_map @ eta + Gamma @ dk, None

    eta, _ = jax.lax.scan(step, jnp.zeros(2 * d.shape[1]), (maps, d))
    return eta


def force_terminal_error(
    plant: AbstractMechanicalPlant, q: Array, forces: Array, gains, dt: float
) -> Array:
    """eta(T) (2 ny,) of eq. (27) driven by a force F_k (ny,) [N] at the hand.

    The force adds the hand acceleration d_k = Lambda^-1(q_k) F_k, Lambda^-1 = J M^-1 J^T
    (`plant.hand_mobility`), at the joint angles q_k of step k; `terminal_error` then
    propagates it. Jittable (the disturbed run's path q is an input, so the
    prediction is first-order in dt: d is held at each step's start).

    q: (steps, nq) [rad] the joint path; forces: (steps, ny) [N]; gains: as
    `terminal_error`; dt: step [s].

    Raises TypeError for a plant that is not mechanical, ValueError for a wrong shape.
    """
    check_mechanical("plant", plant)
    check_shape("q", q, (None, plant.nq))
    check_shape("forces", forces, (q.shape[0], plant.ny))
    d = jax.vmap(lambda qk, fk: plant.hand_mobility(qk) @ fk)(q, forces)
    return terminal_error(gains, d, dt)


def zoh_spectral_radius(gain, dt: float, steps: int, start: float = 0.0) -> Array:
    """Largest spectral radius of `zoh_error_map(G(t_k), dt)` over t_k = start + k dt,
    k = 0 .. steps - 1: below 1 where the held feedback G(t) (a `ConstantGain` or
    `TerminalGain`, any t -> (p, 2 p)) keeps the discrete error dynamics (27) stable.

    Raises ValueError unless `steps` is a positive integer.
    """
    if not (isinstance(steps, int | np.integer) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    maps = jax.vmap(lambda t: zoh_error_map(gain(t), dt))(start + dt * jnp.arange(steps))
    return jnp.max(jnp.abs(jnp.linalg.eigvals(maps)))
