"""Convergence of the multi-referential controller, Hersch-Billard sections 3.8 and 5.1.

Batched reaches of `MultiReferential` from random rest configurations to random
reachable targets, classified as reached or failed, and the fixed points where the
failed ones stop (spurious attractors, eqs. 33-36).

Convergence criterion (the seed states none): a reach succeeds when the distance
|K(theta_t) - x_T| [m] falls below `tol` at some step t <= `max_steps`. The defaults,
`TOL` = 1 mm and `MAX_STEPS` = 2000 steps, follow from the VITE's time constants: the
discrete VITE's error decays per step by the spectral radius rho of
`Vite.transition_matrix` (`decay_rate`; sqrt(1 - alpha tau) for the seed's underdamped
alpha = 0.08, beta = 0.03), so a lone VITE from rest covers the workspace diameter
(0.4 m for hoap2_arm) to 1 mm in about log(1 mm / 0.4 m) / log(rho) steps (`settling_steps`,
about 150); `MAX_STEPS` allows an order of magnitude more, for the slower coupled
system near the workspace boundary.

Spurious fixed points (section 3.8). At rest (theta_dot_t = 0, x_dot_t = 0, eqs. 34-35)
the VITE velocities (19)-(22) are theta_dot^d = tau alpha beta (theta_T - theta) and
x_dot^d = tau alpha beta (x_T - K(theta)); eq. (13) gives theta_dot = 0 iff
W_theta theta_dot^d + J^T W_x x_dot^d = 0 (eq. 33), i.e.

    theta_T - theta = -W_theta^-1 J^T W_x (K(theta_T) - K(theta)),              (36)

with J^T (n x m): the seed prints J, which is not defined for n != m.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array, lax

from .. import _threads
from .._threads import available_cores, check_workers
from .._validate import check_finite, check_positive, check_shape
from ..control.multiref import batch_last
from ..control.multiref.controller import MultiReferential, MultirefState
from ..control.multiref.vite import Vite
from ..plants.chain import Chain
from ..plants.kinematic_entries import EntryKinematics

#: The default convergence distance [m].
TOL = 1e-3
#: The default number of steps a reach may take.
MAX_STEPS = 2000
#: Steps per jitted call of the sweep (the live set is compacted between calls).
BLOCK = 25
#: Trajectories per chunk of a sweep (the largest batch compiled).
CHUNK = 4096
#: Targets per jitted call of `initial_states`: the manifold sampling's (rows,
#: candidates) arrays, a few hundred kB each, then stay in the processor's cache (from
#: several thousand rows on, each of its kernels streams them through memory).
INIT_CHUNK = 256
#: Ratio of consecutive batch sizes of a sweep (chunk, chunk / 4, ...).
LADDER = 4
#: Floating operations' round-off allowance of `rest_residual_bound`, in units of eps
#: (a few dozen operations, each within one eps of its operands' scale).
ROUND_OFF = 64
#: Smallest batch of a sweep.
MIN_BATCH = 16
#: Rows per call of the sweep's projection (at least this many, or a sixteenth of the
#: batch) and manifold re-sampling (`_block`): a few percent of the rows drift at most
#: steps, and re-sampling one costs hundreds of inverse kinematics.
PROJECTION_ROWS = 64
RESAMPLE_ROWS = 4


#: Streams of a sweep (`_stream`): the trajectories are split into this many, each run
#: as its own sequence of jitted blocks. Fixed, so that the results (which depend on a
#: trajectory's row in its batches, to round-off) do not depend on the machine.
STREAMS = 2


def default_workers() -> int:
    """Threads that run a sweep's streams and chunks: the processors this process may
    run on (`available_cores`), at most STREAMS. XLA's CPU kernels on batches of a few
    thousand rows keep about one core busy, so one stream per core is what fills the
    machine."""
    return min(available_cores(), STREAMS)


class ConvergenceResult(NamedTuple):
    """The outcome of N reaches (NumPy arrays), n joints.

    reached (N,) bool: |K(theta) - x_T| < tol within max_steps; steps (N,) int: the step
    at which the criterion first held (max_steps if never); error (N,) [m]: the final
    |K(theta) - x_T|; theta (N, n) [rad]: the final configuration (the one of the first
    step within tol for a reached target); theta_target (N, n) [rad]: the final theta_T;
    state: the final `MultirefState`s (leaves lead with N; velocities, gamma, found).
    """

    reached: np.ndarray
    steps: np.ndarray
    error: np.ndarray
    theta: np.ndarray
    theta_target: np.ndarray
    state: MultirefState


def decay_rate(vite: Vite) -> float:
    """The discrete VITE's error decay per step: the spectral radius of
    `Vite.transition_matrix` (dimensionless, < 1 for a stable VITE)."""
    if not isinstance(vite, Vite):
        raise TypeError(f"vite must be a Vite, got {type(vite).__name__}")
    return float(np.abs(np.linalg.eigvals(np.asarray(vite.transition_matrix()))).max())


def settling_steps(vite: Vite, distance: float, tol: float) -> int:
    """Steps for the envelope distance rho^t of a lone discrete VITE to fall below tol:
    ceil(log(tol / distance) / log(rho)), rho = `decay_rate` (distance, tol [m] > 0).
    An estimate of the time scale, not a bound (the transient's constant is left out)."""
    check_positive("distance", distance)
    check_positive("tol", tol)
    rate = decay_rate(vite)
    if not rate < 1:
        raise ValueError(f"the VITE must be stable (decay rate < 1), got {rate}")
    return max(int(np.ceil(np.log(tol / distance) / np.log(rate))), 0)


def random_problems(chain: Chain, n: int, key: Array) -> tuple[np.ndarray, np.ndarray]:
    """n random reaching problems: starts (n, nq) [rad] uniform in the joint box, and
    reachable targets (n, ny) [m], K of configurations drawn uniformly in the box (the
    seed samples "starting configurations and target locations" uniformly, section 5.1;
    uniform in the box makes every target reachable within the limits)."""
    if not isinstance(chain, Chain):
        raise TypeError(f"chain must be a reachkit Chain, got {type(chain).__name__}")
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    lower, upper = np.asarray(chain.lower), np.asarray(chain.upper)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError(f"{chain.name} needs finite joint limits to sample its joint box")
    start_key, target_key = jax.random.split(key)
    starts = jax.random.uniform(start_key, (n, chain.nq), minval=lower, maxval=upper)
    configurations = jax.random.uniform(target_key, (n, chain.nq), minval=lower, maxval=upper)
    return np.asarray(starts), np.asarray(_outputs(chain, configurations))


@eqx.filter_jit
def _outputs(chain: Chain, q: Array) -> Array:
    return jax.vmap(lambda row: chain.fk(row)[jnp.asarray(chain.task_axes)])(q)


def spurious_fixed_point_residual(
    controller: MultiReferential, theta, theta_target, gamma
) -> Array:
    """The residual of eq. (36) (with J^T), (n,) [rad]:

        r = theta_T - theta + W_theta^-1 J^T W_x (K(theta_T) - K(theta)),

    J = J(theta) (m, n), the weights of `controller.weights(theta, gamma)` (eq. 28,
    W_x^-1 = length_unit^2 I). r = 0 at a fixed point of the controller at rest (eqs.
    33-35) and at the target itself; theta, theta_target (n,) [rad], gamma () the weight
    ratio in the state (it decays with `gamma_decay`). Pure JAX; vmap for a batch.
    """
    theta = jnp.asarray(theta, jnp.float64)
    theta_target = jnp.asarray(theta_target, jnp.float64)
    w_theta_inv, w_x_inv = controller.weights(theta, gamma)
    jacobian = controller.chain.output_jacobian(theta)
    gap = controller.output(theta_target) - controller.output(theta)
    return theta_target - theta + w_theta_inv * (jacobian.T @ (gap / w_x_inv))


def rest_residual_bound(controller: MultiReferential, state: MultirefState, theta_dot_next):
    """A bound [rad] on |eq. (36)'s residual| at `state` from its velocities.

    Eqs. (19)-(23) in the form of eq. (13), with A = I + W_theta^-1 J^T W_x J and
    theta_T, x_T held over the step, give the identity

        tau alpha beta r' = A theta_dot_{t+1} - (1 - tau alpha)(theta_dot_t
                           + W_theta^-1 J^T W_x x_dot_t),

    r' the residual of eq. (36) with x_T in place of K(theta_T); with
    r = `spurious_fixed_point_residual(controller, theta_t, theta_T, gamma_t)`,
    |r - r'| <= |W_theta^-1 J^T W_x|_2 |K(theta_T) - x_T|, so
    |r| <= (|A|_2 |theta_dot_{t+1}| + |1 - tau alpha| |theta_dot_t + W_theta^-1 J^T W_x
    x_dot_t|) / (tau alpha beta) + |W_theta^-1 J^T W_x|_2 |K(theta_T) - x_T| in exact
    arithmetic: a trajectory at rest lies near an eq. (36) point. Added: the round-off of
    r and of the projection, `ROUND_OFF` eps |A|_2 (|theta_T - theta| + |W_theta^-1 J^T
    W_x|_2 |K(theta_T) - K(theta)|) (its terms cancel to r; A's conditioning amplifies
    their errors). Holds when the step's joint stops did not act. state: one state (not a batch);
    theta_dot_next (n,) [rad/step] the velocity of the next `advance`. Pure JAX.
    """
    vite = controller.vite
    w_theta_inv, w_x_inv = controller.weights(state.theta, state.gamma)
    jacobian = controller.chain.output_jacobian(state.theta)
    coupling = w_theta_inv[:, None] * jacobian.T / w_x_inv  # W_theta^-1 J^T W_x (n, m)
    a = jnp.eye(controller.chain.nq) + coupling @ jacobian
    previous = state.theta_dot + coupling @ state.x_dot
    scale = vite.tau * vite.alpha * vite.beta
    x_final = controller.output(state.theta_target)
    coupling_norm, a_norm = jnp.linalg.norm(coupling, 2), jnp.linalg.norm(a, 2)
    terms = jnp.linalg.norm(state.theta_target - state.theta) + coupling_norm * jnp.linalg.norm(
        x_final - controller.output(state.theta)
    )
    velocities = a_norm * jnp.linalg.norm(theta_dot_next) + jnp.abs(
        1 - vite.tau * vite.alpha
    ) * jnp.linalg.norm(previous)
    drift = coupling_norm * jnp.linalg.norm(x_final - state.x_target)
    return velocities / scale + drift + ROUND_OFF * jnp.finfo(jnp.float64).eps * a_norm * terms


@eqx.filter_jit
def _rest_residuals(controller, states):
    def one(state):
        state = controller.retarget(state, state.x_target)
        new = controller.advance(state, state.x_target, jnp.zeros_like(state.x_target))
        residual = spurious_fixed_point_residual(
            controller, state.theta, state.theta_target, state.gamma
        )
        bound = rest_residual_bound(controller, state, new.theta_dot)
        return jnp.linalg.norm(residual), bound, new.clipped

    return jax.vmap(one)(states)


def rest_residuals(
    controller: MultiReferential, states: MultirefState
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For final states (K leading, e.g. `ConvergenceResult.state` of the failures), after
    the next step's `retarget` (the theta_T that its `advance` sees): |eq. (36)'s
    residual| [rad], its `rest_residual_bound` [rad] from that `advance`, and whether
    its joint stops acted (the bound does not hold then), (K,) each.
    Computed in batches of MIN_BATCH (one compilation)."""
    k = len(np.asarray(states.steps))
    parts = []
    for begin in range(0, k, MIN_BATCH):
        index = np.arange(begin, min(begin + MIN_BATCH, k))
        out = _rest_residuals(controller, _take(states, _padded(index, MIN_BATCH)))
        parts.append([np.asarray(a)[: len(index)] for a in out])
    if not parts:
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    return tuple(np.concatenate(a) for a in zip(*parts, strict=True))


# ----------------------------------------------------------------- the sweep


@eqx.filter_jit
def _initial(controller: MultiReferential, starts: Array, targets: Array) -> MultirefState:
    return jax.vmap(controller.init)(starts, targets)


def _select(rows, new, old):
    """The batch `new` on the rows flagged (batch,) and `old` elsewhere."""
    return jax.tree.map(
        lambda a, b: jnp.where(rows.reshape(rows.shape + (1,) * (a.ndim - 1)), a, b), new, old
    )


def _apply_where_needed(fn, rows, need, size: int):
    """`fn(rows)` -> (rows, flags) on every row of the batch (a pytree whose leaves lead
    with the batch) flagged by `need`, `size` rows at a time: a while loop gathers the
    next `size` flagged rows, applies fn and scatters the result back, as many times as
    the flagged rows need (none: no call). Returns (rows, flags), flags (batch,) the
    rows' flag (False where not flagged).

    One compiled fn of `size` rows serves every count of flagged rows, where a choice
    among several gathered sizes (`lax.switch`) compiles fn once per size."""
    n = need.shape[0]
    order = jnp.nonzero(need, size=n + size, fill_value=n)[0]  # flagged rows first
    count = jnp.sum(need)

    def serve(carry):
        start, rows, flags = carry
        index = lax.dynamic_slice(order, (start,), (size,))
        new, flag = fn(jax.tree.map(lambda leaf: leaf[jnp.minimum(index, n - 1)], rows))
        rows = jax.tree.map(lambda leaf, row: leaf.at[index].set(row, mode="drop"), rows, new)
        return start + size, rows, flags.at[index].set(flag, mode="drop")

    carry = (jnp.zeros((), order.dtype), rows, jnp.zeros(n, bool))
    _, rows, flags = lax.while_loop(lambda c: c[0] < count, serve, carry)
    return rows, flags


def _per_row(fn):
    """fn(state, (K, J) at theta_T) -> ((state, (K, J)), flag) on one row of a batch in
    entry form (`batch_last`): the row's entries stacked into vectors, fn, and back."""

    def row(entries):
        state, (output, jacobian) = entries
        vector = batch_last.from_entries(state)
        (state, (output, jacobian)), flag = fn(
            vector, (jnp.stack(output), jnp.stack([jnp.stack(r) for r in jacobian]))
        )
        rows = (list(output), [list(r) for r in jacobian])
        return (batch_last.to_entries(state), rows), flag

    return row


@eqx.filter_jit
def _block(controller, kinematics: EntryKinematics, states, tol, max_steps, block: int):
    """`block` guarded steps (`MultiReferential.step`: `retarget`, then `advance`) of a
    batch of states (leaves lead with the batch). A trajectory stops at the first state
    within tol (done) or at max_steps. Returns (states, done, |K(theta) - x_T| [m] of the
    states).

    The steps run in entry form (`batch_last`: `advance` and `project` written entry by
    entry, kinematics: `EntryKinematics.of(controller.chain)`). Each step computes (K,
    J) at theta and at theta_T once for its tests (error, drift) and for `advance`;
    `project` (entry form) and `resample` (vmapped, batch-first) run on the rows they
    move, gathered, and recompute them there."""
    n = states.steps.shape[0]
    projections = min(n, max(PROJECTION_ROWS, n // 16))
    samplings = min(n, RESAMPLE_ROWS)

    def distance(output, x_target):
        return jnp.sqrt(sum((y - x) ** 2 for y, x in zip(output, x_target, strict=True)))

    def target_kinematics(theta_target):
        # Rows are gathered and replaced: constant (folded) entries become arrays.
        target = kinematics.output_and_jacobian(theta_target)
        return jax.tree.map(lambda entry: jnp.broadcast_to(entry, theta_target[0].shape), target)

    def project(rows):
        state = batch_last.project(controller, kinematics, rows[0], rows[0].x_target)
        target = target_kinematics(state.theta_target)
        return (state, target), distance(target[0], state.x_target) > controller.drift_tol

    @jax.vmap
    @_per_row
    def resample(state, _):
        state = controller.resample(state, state.x_target)
        return (state, controller.chain.output_and_jacobian(state.theta_target)), jnp.ones((), bool)

    def one(carry, _):
        states, done = carry
        running = ~done & (states.steps < max_steps)
        fresh = eqx.tree_at(lambda s: s.reinitialized, states, jnp.zeros(n, bool))
        own = kinematics.output_and_jacobian(states.theta)
        target = target_kinematics(states.theta_target)
        drift = distance(target[0], states.x_target)
        off = running & (drift > controller.drift_tol)
        # `need` marks the projected rows still off the manifold.
        projected, need = _apply_where_needed(project, (fresh, target), off, projections)
        (retargeted, target), _ = _apply_where_needed(resample, projected, need, samplings)
        # retarget moves theta_T only: the error is the one of the states' theta.
        done = done | (distance(own[0], states.x_target) < tol)
        move = ~done & running
        zeros = [jnp.zeros_like(x) for x in states.x_target]
        new = batch_last.advance(
            controller, kinematics, retargeted, retargeted.x_target, zeros, own, target
        )
        return (_select(move, new, states), done), None

    states = batch_last.to_entries(states)
    states, done = lax.scan(one, (states, jnp.zeros(n, bool)), None, length=block)[0]
    errors = distance(kinematics.output_and_jacobian(states.theta)[0], states.x_target)
    return batch_last.from_entries(states), done | (errors < tol), errors


def _batch_size(n: int, chunk: int) -> int:
    """The smallest of chunk, chunk / LADDER, ... (>= MIN_BATCH) that holds n."""
    size = chunk
    while size // LADDER >= max(n, MIN_BATCH):
        size //= LADDER
    return size


def _take(tree, index):
    return jax.tree.map(lambda leaf: jnp.asarray(np.asarray(leaf)[index]), tree)


def _put(tree, index, values, n: int) -> None:
    """Writes the first n rows of values at index into tree's NumPy leaves, in place."""

    def put(leaf, value):
        leaf[index] = np.asarray(value)[:n]

    jax.tree.map(put, tree, values)


def _padded(index: np.ndarray, size: int) -> np.ndarray:
    return np.concatenate([index, np.full(size - len(index), index[0])])


def initial_states(
    controller: MultiReferential,
    starts,
    targets,
    *,
    chunk: int = INIT_CHUNK,
    workers: int | None = None,
) -> MultirefState:
    """The rest states of `controller.init` for starts (N, n) [rad] and targets (N, m)
    [m], batched (leaves lead with N, NumPy), `chunk` rows per jitted call on `workers`
    threads (default `default_workers`). theta_T does not depend on the weights, so
    one batch serves every controller of the same manifold in `converge`."""
    starts, targets = _problems(controller, starts, targets)
    _check_chunk(chunk)

    def part(index: np.ndarray) -> MultirefState:
        padded = _padded(index, _batch_size(len(index), chunk))
        states = _initial(controller, jnp.asarray(starts[padded]), jnp.asarray(targets[padded]))
        return _take(states, np.arange(len(index)))

    pieces = [np.arange(b, min(b + chunk, len(starts))) for b in range(0, len(starts), chunk)]
    return _concatenate(thread_map(part, pieces, workers))


def thread_map(fn, parts: list, workers: int | None = None) -> list:
    """[fn(part) for part in parts], on `workers` threads (default `default_workers`):
    jitted JAX calls release the GIL, so each thread keeps its own core busy. Raises
    ValueError for workers < 1."""
    return _threads.thread_map(fn, parts, check_workers(workers, default_workers()))


def _concatenate(parts: list):
    return jax.tree.map(lambda *leaves: np.concatenate(leaves), *parts)


def converge(
    controller: MultiReferential,
    states: MultirefState,
    *,
    max_steps: int = MAX_STEPS,
    tol: float = TOL,
    block: int = BLOCK,
    chunk: int = CHUNK,
    workers: int | None = None,
) -> ConvergenceResult:
    """Reaches of `controller` from the rest states of `initial_states` (step 0; their
    gamma is set to controller.gamma), classified by the criterion of the module
    docstring. See `convergence_sweep` for the arguments."""
    max_steps, tol, block = _criterion(max_steps, tol, block)
    _check_chunk(chunk)
    if np.any(np.asarray(states.steps) != 0):
        raise ValueError("converge starts from initial states (steps == 0)")
    n = len(np.asarray(states.steps))
    states = eqx.tree_at(lambda s: s.gamma, states, np.full(n, float(controller.gamma)))
    streams = [part for part in np.array_split(np.arange(n), STREAMS) if part.size]

    def stream(index: np.ndarray) -> ConvergenceResult:
        return _stream(controller, _take(states, index), tol, max_steps, block, chunk)

    return ConvergenceResult(*_concatenate(thread_map(stream, streams, workers)))


def _stream(controller, states, tol, max_steps, block, chunk) -> ConvergenceResult:
    """Trajectories in blocks of steps on a batch of at most `chunk` live ones: between
    blocks the finished trajectories leave the batch and the next ones of the queue take
    their rows; once the queue is empty the batch shrinks (padded to chunk / 4, chunk /
    16, ... rows), so a converged trajectory stops costing time and the batch stays full
    until the last chunk's worth.

    `MultiReferential.step` is `retarget` (`project`, then `resample` where still
    drifted) then `advance`. Under vmap, `retarget`'s `lax.cond` runs both branches, so
    vmapping `step` would sample the target manifold for every trajectory at every step
    (hundreds of inverse kinematics, by far the dearest part of a step). A block
    (`_block`, `advance` in entry form) instead tests the drift of every trajectory
    (with the K(theta_T) that its `advance` uses), calls `project` on the rows that
    drifted and `resample` on those still drifted, each on the gathered rows
    (`_apply_where_needed`: PROJECTION_ROWS and RESAMPLE_ROWS at a time). Each
    trajectory thus goes through `step`'s sequence, whatever rows share its batch. (Re-sampling
    only once per block of steps instead lets theta_T stay off the manifold for up to
    a block, and turns some reaches that `step` completes into failures.)
    """
    states = jax.tree.map(np.array, states)  # a copy, written in place by the blocks
    kinematics = EntryKinematics.of(controller.chain)
    n = len(states.steps)
    done, error = np.zeros(n, bool), np.zeros(n)
    live, queued = np.arange(min(chunk, n)), min(chunk, n)
    while live.size:
        padded = _padded(live, _batch_size(live.size, chunk))
        new, new_done, new_error = _block(
            controller,
            kinematics,
            _take(states, padded),
            jnp.asarray(tol),
            jnp.asarray(max_steps),
            block,
        )
        _put(states, live, new, live.size)
        done[live] = np.asarray(new_done)[: live.size]
        error[live] = np.asarray(new_error)[: live.size]
        live = live[~done[live] & (states.steps[live] < max_steps)]
        joining = np.arange(queued, min(queued + chunk - live.size, n))
        live, queued = np.concatenate([live, joining]), queued + joining.size
    return ConvergenceResult(
        done,
        np.where(done, states.steps, max_steps).astype(int),
        error,
        states.theta,
        states.theta_target,
        states,
    )


def convergence_sweep(
    controller: MultiReferential,
    starts,
    targets,
    *,
    max_steps: int,
    tol: float,
    block: int = BLOCK,
    chunk: int = CHUNK,
    workers: int | None = None,
) -> ConvergenceResult:
    """Reaches of `controller` from rest at starts (N, n) [rad] to targets (N, m) [m]:
    reached when |K(theta) - x_T| < tol [m] within max_steps steps (module docstring).

    The trajectories are split into STREAMS streams, run on `workers` threads (default
    `default_workers`); each stream is a batch of up to `chunk` live trajectories that
    runs `block` steps of `MultiReferential.step` (`advance` in entry form over the batch,
    `batch_last`; `retarget` only on the rows whose theta_T drifted) per jitted
    `lax.scan` call; between calls the
    trajectories that met the criterion or ran out of steps leave the batch and queued
    ones take their rows, and at the end the live ones are padded to one of the batch
    sizes chunk, chunk / 4, ... (>= 16), so a sweep compiles a few functions and a
    converged trajectory stops costing time (`_stream`). The same inputs and chunk give
    the same numbers for any workers; another chunk puts a trajectory in other rows of
    other batches, which XLA's vectorized kernels may round differently (in the last
    bit). Raises ValueError/TypeError for wrong shapes, non-finite inputs or
    non-positive sizes.
    """
    states = initial_states(controller, starts, targets, workers=workers)
    return converge(
        controller,
        states,
        max_steps=max_steps,
        tol=tol,
        block=block,
        chunk=chunk,
        workers=workers,
    )


def _problems(controller, starts, targets) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(controller, MultiReferential):
        raise TypeError(f"controller must be a MultiReferential, got {type(controller).__name__}")
    chain = controller.chain
    starts, targets = np.asarray(starts, float), np.asarray(targets, float)
    check_shape("starts", starts, (None, chain.nq))
    check_shape("targets", targets, (starts.shape[0], chain.ny))
    if starts.shape[0] == 0:
        raise ValueError("starts must hold at least one configuration, got none")
    check_finite("starts", starts)
    check_finite("targets", targets)
    return starts, targets


def _criterion(max_steps, tol, block) -> tuple[int, float, int]:
    for name, value in (("max_steps", max_steps), ("block", block)):
        if not (isinstance(value, int | np.integer) and value >= 1):
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if not (np.ndim(tol) == 0 and np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive finite distance [m], got {tol!r}")
    return int(max_steps), float(tol), int(block)


def _check_chunk(chunk) -> None:
    if not (isinstance(chunk, int | np.integer) and chunk >= MIN_BATCH):
        raise ValueError(f"chunk must be an integer >= {MIN_BATCH}, got {chunk!r}")
