"""iLQG for a batch of independent problems (targets, initial states), for throughput.

`jax.vmap(ilqg)` solves a batch in lock-step: under vmap the solver's loops (outer
iterations, line-search trials, the box QPs' projected-Newton passes at every knot)
run until their slowest lane stops, and on a CPU the lanes' small products are no
cheaper batched than alone, so a vmapped batch of bounded reaches costs more per
problem than solving them one by one. `ilqg_batch` instead solves the problems one by
one, each by its own call of the jitted `ilqg` (compiled once), every problem stopping
at its own iteration, on one thread per core that takes the next problem when its
last is solved. (A `lax.map` over the problems in one jitted call runs slower than
these calls: XLA compiles the solver's loops worse inside the map's scan.)
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from ..._threads import available_cores, check_workers, thread_map
from ...plants._plant import AbstractPlant
from .ilqg import AbstractCost, ILQGOptions, ILQGSolution, ilqg


def batch_size(costs: AbstractCost) -> int:
    """The leading size B shared by every array field of a batched cost (as built by
    `jax.vmap` of a function returning a cost); ValueError where they disagree."""
    if not isinstance(costs, AbstractCost):
        raise TypeError(f"costs must be an AbstractCost, got {type(costs).__name__}")
    leaves = jax.tree.leaves(eqx.filter(costs, eqx.is_array))
    sizes = {leaf.shape[0] if leaf.ndim else None for leaf in leaves}
    if len(sizes) != 1 or None in sizes:
        found = sorted(str(leaf.shape) for leaf in leaves)
        raise ValueError(
            "every array field of costs must lead with the batch axis (build the batch "
            f"with jax.vmap), got field shapes {found}"
        )
    (size,) = sizes
    if size < 1:
        raise ValueError("costs must hold at least one problem, got a batch of 0")
    return int(size)


def _per_problem(name: str, value, shape: tuple[int, ...], batch: int) -> Array:
    """value shared (shape) or per problem (batch, *shape), as (batch, *shape)."""
    value = jnp.asarray(value, jnp.float64)
    if value.shape == shape:
        return jnp.broadcast_to(value, (batch, *shape))
    if value.shape == (batch, *shape):
        return value
    raise ValueError(
        f"{name} must have shape {shape} (shared) or {(batch, *shape)} (one per problem), "
        f"got {value.shape}"
    )


#: `ilqg` compiled once per plant structure, horizon and static argument.
_solve = eqx.filter_jit(ilqg)


def ilqg_batch(
    plant: AbstractPlant,
    costs: AbstractCost,
    x0: Array,
    u_init: Array,
    dt: float,
    *,
    integrator: str = "rk4",
    noise: float | Array = 0.0,
    options: ILQGOptions | None = None,
    workers: int | None = None,
) -> ILQGSolution:
    """`ilqg` for B independent problems of one plant: the solution of each (every leaf
    of the returned `ILQGSolution` leads with B), as `jax.vmap(ilqg)` would return.

    costs: a cost whose array fields all lead with B (e.g. `jax.vmap` over targets of
    a function that builds the cost); x0 (nx,) or (B, nx); u_init (N, nu) or
    (B, N, nu), shared or one per problem; dt, integrator, noise, options as in
    `ilqg`, shared. The problems are solved on `workers` threads (default: the
    processors this process may run on; at most B), each problem by one call of the
    jitted `ilqg` (module docstring), compiled on the first call for this plant,
    horizon and static arguments and reused afterwards. Not itself jittable
    (it dispatches the threads): inside a traced function use `jax.vmap(ilqg)`. Raises
    TypeError/ValueError for wrong arguments (`ilqg`'s checks, on each problem).
    """
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    batch = batch_size(costs)
    x0 = _per_problem("x0", x0, (plant.nx,), batch)
    u_init = jnp.asarray(u_init, jnp.float64)
    if u_init.ndim not in (2, 3):
        raise ValueError(
            f"u_init must have shape (N, {plant.nu}) or ({batch}, N, {plant.nu}), "
            f"got {u_init.shape}"
        )
    u_init = _per_problem("u_init", u_init, u_init.shape[-2:], batch)
    workers = min(check_workers(workers, available_cores()), batch)
    arrays, static = eqx.partition(costs, eqx.is_array)

    def solve(i: int) -> ILQGSolution:
        cost = eqx.combine(jax.tree.map(lambda leaf: leaf[i], arrays), static)
        solution = _solve(
            plant, cost, x0[i], u_init[i], dt, integrator=integrator, noise=noise, options=options
        )
        return jax.block_until_ready(solution)

    solutions = thread_map(solve, list(range(batch)), workers)
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *solutions)
