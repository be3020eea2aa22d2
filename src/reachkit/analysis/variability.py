"""Structured variability over repeated movements: uncontrolled manifold, path variance.

Two analyses of a set of trials of the same movement, as in Todorov-Li-Pan
section 2 (the minimal intervention principle and its empirical signature):

- `ucm_variance`: the uncontrolled-manifold analysis (Scholz & Schoener 1999, the
  seed's ref. 34). Configuration deviations from the mean configuration, per time
  step, projected onto the null space of the task Jacobian (task-irrelevant,
  "UCM" variance) and onto its orthogonal complement (task-relevant variance).
- `path_variance`: the analysis of the seed's Fig. 3 (section 2.2). Each trial's
  path is resampled in space at equal fractions of its own path length (2 %
  steps by default), then the mean path, the covariance per sample point and
  the positional variance, the trace of that covariance. A second point of the
  same body (the pointer's free TIP 2) is resampled at the times at which the
  first (TIP 1) reaches those fractions.

Trials lead, then time: joint trajectories are ``(trials, steps, n)``, point paths
``(trials, steps, d)``. Covariances are sample covariances over trials (divided by
``trials - 1``, as ``numpy.cov``), so at least two trials are needed. Each public
function checks its arguments and calls a jitted core; everything vmaps.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from reachkit._validate import check_finite, is_concrete

__all__ = [
    "PathVariance",
    "UCMVariance",
    "arc_length_times",
    "path_variance",
    "resample_path",
    "sample_at",
    "ucm_variance",
]

#: Fig. 3's resampling: equal intervals of 2 % of the path length, 51 points.
FIG3_POINTS = 51

#: Relative size of the smallest singular value of the task Jacobian below which
#: `ucm_variance` flags a step as singular (its null space then has more than
#: n - m dimensions and the split is ill-defined).
SINGULAR_TOLERANCE = 1e-8


class UCMVariance(NamedTuple):
    """Result of `ucm_variance`; every field is ``(steps,)``.

    ucm: variance in the null space of the task Jacobian (task-irrelevant),
        [rad^2] for revolute joints, divided by n - m when per DOF.
    orthogonal: variance in the orthogonal complement, the row space of the
        Jacobian (task-relevant), divided by m when per DOF.
    total: trace of the configuration covariance, divided by n when per DOF.
    singular: True where the Jacobian at the mean configuration is rank deficient
        (smallest singular value below `SINGULAR_TOLERANCE` times the largest);
        ucm and orthogonal are then not meaningful at that step.
    """

    ucm: Array
    orthogonal: Array
    total: Array
    singular: Array


def ucm_variance(
    q: ArrayLike, task: Callable[[Array], Array], *, per_dof: bool = True
) -> UCMVariance:
    """Uncontrolled-manifold variance per time step (Scholz & Schoener 1999).

    At each step k, with ``qbar_k`` the mean over trials and ``J_k = dh/dq`` at
    ``qbar_k`` (by ``jax.jacfwd``; m x n, m < n), the deviations
    ``d_ik = q_ik - qbar_k`` are split into their projection onto the null space
    of ``J_k`` (the linearized uncontrolled manifold, along which the task output
    does not change) and onto its orthogonal complement, the row space of ``J_k``:

        V_UCM = sum_i |P_null d_ik|^2 / ((trials - 1) (n - m)),
        V_ORT = sum_i |P_row d_ik|^2 / ((trials - 1) m).

    Without the per-DOF normalization (``per_dof=False``) the two sum to the trace
    of the sample covariance of q_k. Both are unchanged by any invertible change of
    coordinates of the task output (y -> A y), which leaves the null space alone.
    Todorov-Li-Pan section 2.1: an optimal feedback controller leaves the null
    space uncorrected, which raises V_UCM against V_ORT. The split is measured in
    the joint coordinates, so compare the ratio between controllers on one plant,
    not against 1: a joint-trajectory tracker of a planar arm can show
    V_UCM > V_ORT too, its light distal joints taking most of the noise.

    Args:
        q: ``(trials, steps, n)`` configurations [rad or m], at least 2 trials.
        task: the task map ``y = h(q)``, ``(n,) -> (m,)`` with ``1 <= m < n``, pure
            JAX (e.g. ``lambda q: chain.fk(q)[:2]``). A new function object
            recompiles, so reuse one across calls.
        per_dof: divide by n - m, m and n (the standard UCM normalization).

    Returns:
        `UCMVariance`, each field ``(steps,)``.
    """
    q = _check_trials("q", q)
    if not callable(task):
        raise TypeError(f"task must be a callable y = h(q), got {type(task).__name__}")
    n = q.shape[2]
    y_shape = jax.eval_shape(task, jax.ShapeDtypeStruct((n,), q.dtype)).shape
    if len(y_shape) != 1 or not 1 <= y_shape[0] < n:
        raise ValueError(
            f"task must map q (n,) = ({n},) to y (m,) with 1 <= m < n (a redundant task), "
            f"got an output of shape {y_shape}"
        )
    return _ucm_variance(q, task, per_dof)


@eqx.filter_jit
def _ucm_variance(q: Array, task: Callable[[Array], Array], per_dof: bool) -> UCMVariance:
    trials, _, n = q.shape
    mean = jnp.mean(q, axis=0)
    jacobians = jax.vmap(jax.jacfwd(task))(mean)
    m = jacobians.shape[1]
    _, singular_values, vt = jnp.linalg.svd(jacobians, full_matrices=True)
    deviations = jnp.swapaxes(q - mean, 0, 1)  # (steps, trials, n)
    # Coordinates of the deviations in the right singular basis: the first m
    # vectors span the row space of J, the remaining n - m its null space.
    coordinates = jnp.einsum("kjn,kin->kij", vt, deviations)
    squared = jnp.sum(coordinates**2, axis=1) / (trials - 1)  # (steps, n)
    orthogonal = jnp.sum(squared[:, :m], axis=1)
    ucm = jnp.sum(squared[:, m:], axis=1)
    total = jnp.sum(squared, axis=1)
    if per_dof:
        ucm, orthogonal, total = ucm / (n - m), orthogonal / m, total / n
    singular = singular_values[:, -1] <= SINGULAR_TOLERANCE * singular_values[:, 0]
    return UCMVariance(ucm=ucm, orthogonal=orthogonal, total=total, singular=singular)


class PathVariance(NamedTuple):
    """Result of `path_variance`.

    fractions: ``(points,)`` the leader's path-length fractions, 0 to 1.
    samples: ``(trials, points, d)`` the resampled paths [m].
    mean: ``(points, d)`` mean path [m].
    covariance: ``(points, d, d)`` sample covariance over trials [m^2].
    variance: ``(points,)`` positional variance, the trace of the covariance [m^2].
    path_lengths: ``(trials,)`` the leader's path length per trial [m]; a trial with
        zero length has no arc-length parameter and is sampled at its start.
    """

    fractions: Array
    samples: Array
    mean: Array
    covariance: Array
    variance: Array
    path_lengths: Array


def arc_length_times(path: ArrayLike, *, points: int = FIG3_POINTS) -> Array:
    """Fractional sample indices at which a path reaches equal fractions of its length.

    With ``s_k`` the length of the polygonal path through samples 0..k and L its
    total, the time ``t_j`` (in units of the sampling step) is the first at which
    ``s(t) = j L / (points - 1)``, ``s`` interpolated linearly between samples. A
    path at rest over some samples gets the first sample of the rest. Todorov-Li-Pan
    section 2.2: "resampled in space, at equal intervals with length 2 % of the total
    path length" (``points = 51``).

    Args:
        path: ``(steps, d)`` positions [m], time leading.
        points: number of sample points, >= 2 (fractions 0, 1/(points-1), ..., 1).

    Returns:
        ``(points,)`` times in [0, steps - 1] (sample index units), non-decreasing.
    """
    path = _check_path("path", path)
    return _arc_length_times(path, _check_points(points))


def sample_at(path: ArrayLike, times: ArrayLike) -> Array:
    """Positions of a sampled path at fractional sample indices, by linear interpolation.

    Args:
        path: ``(steps, d)`` positions, time leading.
        times: ``(points,)`` fractional indices in [0, steps - 1] (e.g. from
            `arc_length_times` of the same or of another point of the same body).

    Returns:
        ``(points, d)`` positions.
    """
    path = _check_path("path", path)
    times = jnp.asarray(times, dtype=float)
    if times.ndim != 1:
        raise ValueError(f"times must have shape (points,), got {times.shape}")
    check_finite("times", times)
    last = path.shape[0] - 1
    if is_concrete(times) and not np.all((np.asarray(times) >= 0) & (np.asarray(times) <= last)):
        raise ValueError(f"times must lie in [0, {last}] (sample indices of path), got {times}")
    return _sample_at(path, times)


def resample_path(
    path: ArrayLike, *, leader: ArrayLike | None = None, points: int = FIG3_POINTS
) -> Array:
    """A path resampled at equal fractions of the leader's path length (default: its own).

    ``sample_at(path, arc_length_times(leader, points=points))``: with no leader, the
    path resampled in space (Todorov-Li-Pan section 2.2); with a leader (TIP 1's
    path, same number of steps), the path of another point (TIP 2) at the instants
    the leader reaches those fractions, so that the two are compared at the same
    moments of the movement.

    Args:
        path: ``(steps, d)`` positions [m].
        leader: ``(steps, d')`` positions of the point whose path length defines the
            samples, or None for ``path`` itself.
        points: number of sample points, >= 2.

    Returns:
        ``(points, d)`` positions [m].
    """
    path = _check_path("path", path)
    leader = path if leader is None else _check_path("leader", leader)
    if leader.shape[0] != path.shape[0]:
        raise ValueError(
            f"leader must have as many steps as path ({path.shape[0]}), got {leader.shape[0]}"
        )
    return _sample_at(path, _arc_length_times(leader, _check_points(points)))


def path_variance(
    paths: ArrayLike, *, leader: ArrayLike | None = None, points: int = FIG3_POINTS
) -> PathVariance:
    """Mean path, covariance and positional variance per path-length sample point.

    Todorov-Li-Pan section 2.2 and Fig. 3(c): each trial is resampled with
    `resample_path` (at equal fractions of its own length, or of the leader's:
    TIP 2 at TIP 1's samples), then at every sample point the mean over trials, the
    sample covariance and its trace, the positional variance.

    Args:
        paths: ``(trials, steps, d)`` positions [m], at least 2 trials.
        leader: ``(trials, steps, d')`` positions of the leading point, or None.
        points: number of sample points, >= 2 (51: the seed's 2 % intervals).

    Returns:
        `PathVariance`.
    """
    paths = _check_trials("paths", paths, min_steps=2)
    leader = paths if leader is None else _check_trials("leader", leader, min_steps=2)
    if leader.shape[:2] != paths.shape[:2]:
        raise ValueError(
            f"leader must have the trials and steps of paths {paths.shape[:2]}, "
            f"got {leader.shape[:2]}"
        )
    return _path_variance(paths, leader, _check_points(points))


@jax.jit
def _cumulative_length(path: Array) -> Array:
    steps = jnp.sum(jnp.diff(path, axis=0) ** 2, axis=-1)
    # sqrt with a zero (not NaN) gradient where the path rests.
    moved = steps > 0
    lengths = jnp.where(moved, jnp.sqrt(jnp.where(moved, steps, 1.0)), 0.0)
    return jnp.concatenate([jnp.zeros(1), jnp.cumsum(lengths)])


@functools.partial(jax.jit, static_argnums=1)
def _arc_length_times(path: Array, points: int) -> Array:
    s = _cumulative_length(path)
    total = s[-1]
    targets = jnp.linspace(0.0, 1.0, points) * total
    # s[i - 1] < target <= s[i]: the segment where the path first reaches the target.
    upper = jnp.clip(jnp.searchsorted(s, targets, side="left"), 1, s.shape[0] - 1)
    lower = upper - 1
    run = s[upper] - s[lower]
    fraction = jnp.where(run > 0, (targets - s[lower]) / jnp.where(run > 0, run, 1.0), 0.0)
    return lower + jnp.clip(fraction, 0.0, 1.0)


@jax.jit
def _sample_at(path: Array, times: Array) -> Array:
    times = jnp.clip(times, 0.0, path.shape[0] - 1)
    lower = jnp.clip(jnp.floor(times).astype(int), 0, path.shape[0] - 2)
    weight = (times - lower)[:, None]
    return (1.0 - weight) * path[lower] + weight * path[lower + 1]


@functools.partial(jax.jit, static_argnums=2)
def _path_variance(paths: Array, leader: Array, points: int) -> PathVariance:
    times = jax.vmap(_arc_length_times, in_axes=(0, None))(leader, points)
    samples = jax.vmap(_sample_at)(paths, times)
    mean = jnp.mean(samples, axis=0)
    deviations = samples - mean
    covariance = jnp.einsum("ipa,ipb->pab", deviations, deviations) / (paths.shape[0] - 1)
    return PathVariance(
        fractions=jnp.linspace(0.0, 1.0, points),
        samples=samples,
        mean=mean,
        covariance=covariance,
        variance=jnp.trace(covariance, axis1=1, axis2=2),
        path_lengths=jax.vmap(lambda p: _cumulative_length(p)[-1])(leader),
    )


def _check_points(points: int) -> int:
    if not (isinstance(points, int | np.integer) and points >= 2):
        raise ValueError(f"points must be an integer >= 2 (sample points), got {points!r}")
    return int(points)


def _check_path(name: str, path: ArrayLike) -> Array:
    shape = np.shape(path)
    if len(shape) != 2 or shape[0] < 2:
        raise ValueError(f"{name} must have shape (steps, d) with steps >= 2, got {shape}")
    check_finite(name, path)
    return jnp.asarray(path, dtype=float)


def _check_trials(name: str, value: ArrayLike, *, min_steps: int = 1) -> Array:
    shape = np.shape(value)
    if len(shape) != 3 or shape[0] < 2 or shape[1] < min_steps:
        raise ValueError(
            f"{name} must have shape (trials, steps, n) with at least 2 trials and "
            f"{min_steps} steps, got {shape}"
        )
    check_finite(name, value)
    return jnp.asarray(value, dtype=float)
