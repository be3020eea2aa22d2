"""Force fields at the hand: the spinal field of a motion primitive and its measures.

Nori & Frezza 2005, section 8 and Appendix A: a primitive Phi^k is represented by
the isometric force at the hand that it elicits when the limb is clamped at rest
at x0 = [q0, 0] (after Khatib 1987),

    F(x_P, y_P; t) = J(q0)^-T Phi^k(x0, x0, t),   [x_P, y_P] = h(q0),        (43)

and a field sampled on a grid of hand positions and times is described by its
direction change over time, its angle to a convergence point and its Jacobian
there. The fields are JAX (they jit and vmap); the measures work on the sampled
field in NumPy.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_shape
from ..control.baselines.feedback_linearization import io_linearization, output_state
from ..control.primitives.primitive_set import PrimitiveSet
from ..plants import AbstractMechanicalPlant, check_mechanical


def _check_field_inputs(plant, primitive_set, k: int) -> None:
    check_mechanical("plant", plant)
    if not isinstance(primitive_set, PrimitiveSet):
        raise TypeError(f"primitive_set must be a PrimitiveSet, got {type(primitive_set).__name__}")
    K = primitive_set.convergence_points.shape[0]
    if not (isinstance(k, int | np.integer) and 0 <= k < K):
        raise ValueError(f"k must be a primitive index in [0, {K}), got {k!r}")


def primitive_field(
    plant: AbstractMechanicalPlant, primitive_set: PrimitiveSet, k: int, q0: Array, t: Array
) -> tuple[Array, Array]:
    """The force field of the k-th task primitive at the clamped limb, eq. (43).

    F = J(q0)^-T Phi^k(x0, x0, t), x0 = [q0, 0], Phi^k = alpha(x0) phi^k(z0, z0, t)
    + beta(x0) (eq. (36), Table 3), z0 = [h(q0), 0] (`output_state`): the limb
    held at its initial state, so z = z0. q0 (nq,) [rad], t [s], nq = ny (a square
    J). Returns (F (ny,) [N], phi^k (ny,) [m/s^2]).

    Raises TypeError for a plant that is not mechanical or a set that is not a
    `PrimitiveSet`, ValueError for an index k outside the set or a wrong q0.
    """
    _check_field_inputs(plant, primitive_set, k)
    check_shape("q0", q0, (plant.nq,))
    x0 = jnp.concatenate([q0, jnp.zeros_like(q0)])
    z0 = output_state(plant, x0)
    phi = primitive_set.primitives(z0, z0, t)[k]
    alpha, beta = io_linearization(plant, x0)
    torque = alpha @ phi + beta
    return jnp.linalg.solve(plant.output_jacobian(q0).T, torque), phi


def operational_space_field(plant: AbstractMechanicalPlant, q0: Array, phi: Array) -> Array:
    """F = Lambda(q0) phi (ny,) [N], Lambda = (J M^-1 J^T)^-1 (Khatib 1987): the hand
    force that gives the hand acceleration phi (ny,) [m/s^2] from rest, without
    gravity (beta = 0). An independent form of eq. (43).

    Solves with `plant.hand_mobility(q0)` rather than forming its inverse.
    Raises TypeError for a plant that is not mechanical, ValueError for wrong shapes.
    """
    check_mechanical("plant", plant)
    check_shape("q0", q0, (plant.nq,))
    check_shape("phi", phi, (plant.ny,))
    return jnp.linalg.solve(plant.hand_mobility(q0), phi)


def field_over_grid(
    plant: AbstractMechanicalPlant, primitive_set: PrimitiveSet, k: int, q0s: Array, times: Array
) -> tuple[Array, Array, Array]:
    """Eq. (43) at every grid configuration q0s (P, nq) [rad] and time times (N,) [s]:
    F and its operational-space form (`operational_space_field`), (N, P, ny) [N]
    each, and phi^k (N, P, ny) [m/s^2]. One compiled call.

    Raises as `primitive_field`, and ValueError for q0s not (P, nq) or times not (N,).
    """
    _check_field_inputs(plant, primitive_set, k)
    check_shape("q0s", q0s, (None, plant.nq))
    check_shape("times", times, (None,))
    return _field_over_grid(plant, primitive_set, k, q0s, times)


@eqx.filter_jit
def _field_over_grid(plant, primitive_set, k, q0s, times):
    def one(q0, t):
        force, phi = primitive_field(plant, primitive_set, k, q0, t)
        return force, operational_space_field(plant, q0, phi), phi

    over_points = jax.vmap(one, in_axes=(0, None))
    return jax.vmap(over_points, in_axes=(None, 0))(q0s, times)


# ----------------------------------------------------------------- measures


def pairwise_direction_change(forces: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Largest angle [deg] between the field's directions at any two valid times, per
    grid point: forces (N, P, d), valid (N, P) -> (P,) (0 at a point with one valid
    time, nan with none).

    Raises ValueError for wrong shapes.
    """
    forces, valid = np.asarray(forces), np.asarray(valid, dtype=bool)
    check_shape("forces", forces, (None, None, None))
    check_shape("valid", valid, forces.shape[:2])
    units = forces / np.where(valid[..., None], np.linalg.norm(forces, axis=-1)[..., None], 1.0)
    cosines = np.einsum("ipc,jpc->pij", units, units)
    both = valid.T[:, :, None] & valid.T[:, None, :]
    angles = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
    largest = np.where(both, angles, -np.inf).max(axis=(1, 2))
    return np.where(np.isfinite(largest), largest, np.nan)


def angle_to_convergence_point(forces: np.ndarray, positions: np.ndarray, y_c) -> np.ndarray:
    """Angle [deg] between F (N, P, d) and the direction y_c - y of each grid point
    y = positions (P, d) [m] towards y_c (d,) [m]: 0 points at the convergence point,
    180 away from it; (N, P). A zero F or a point at y_c gives 90.

    Raises ValueError for wrong shapes.
    """
    forces, positions, y_c = np.asarray(forces), np.asarray(positions), np.asarray(y_c)
    check_shape("positions", positions, (None, None))
    check_shape("forces", forces, (None, *positions.shape))
    check_shape("y_c", y_c, positions.shape[1:])
    towards = y_c - positions
    dot = np.einsum("npc,pc->np", forces, towards)
    norms = np.linalg.norm(forces, axis=-1) * np.linalg.norm(towards, axis=-1)
    return np.degrees(np.arccos(np.clip(dot / np.where(norms > 0, norms, 1.0), -1.0, 1.0)))


def centre_jacobian(forces: np.ndarray, positions: np.ndarray, centre: int) -> np.ndarray:
    """dF/dy at the convergence point (N, d, d) [N/m], central differences over the
    nearest grid neighbours of `centre` along each axis (forces (N, P, d) [N] on a
    regular grid of positions (P, d) [m]). y_c attracts the hand at time t when
    every eigenvalue has a negative real part. Exact for a field linear in y.

    Raises ValueError for wrong shapes, an index outside the grid, or a centre
    without a neighbour on both sides along some axis.
    """
    forces, positions = np.asarray(forces), np.asarray(positions)
    check_shape("positions", positions, (None, None))
    check_shape("forces", forces, (None, *positions.shape))
    if not (isinstance(centre, int | np.integer) and 0 <= centre < len(positions)):
        raise ValueError(f"centre must be a grid index in [0, {len(positions)}), got {centre!r}")
    deltas = positions - positions[centre]
    columns = []
    for axis in range(positions.shape[1]):
        same = np.all(np.isclose(np.delete(deltas, axis, axis=1), 0.0), axis=1)
        line = deltas[same & (np.abs(deltas[:, axis]) > 0), axis]
        step = np.min(np.abs(line)) if line.size else np.nan
        plus = np.flatnonzero(same & np.isclose(deltas[:, axis], step))
        minus = np.flatnonzero(same & np.isclose(deltas[:, axis], -step))
        if not (plus.size and minus.size):
            raise ValueError(
                f"grid point {centre} at {positions[centre].tolist()} needs a neighbour on "
                f"both sides along axis {axis} for a central difference"
            )
        columns.append((forces[:, plus[0]] - forces[:, minus[0]]) / (2 * step))
    return np.stack(columns, -1)
