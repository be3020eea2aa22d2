"""Task-oriented motion primitives (Nori & Frezza 2005, section 6.1.2, eqs. (33)-(36), (41)).

The input to output linearization u = alpha(x) v + beta(x) (eq. (34), Table 3) makes
the task output y = h(q) a double integrator y'' = v with state z = [y; y'] (eq. (35)).
Primitives phi^k(z0, z, t) of that linear system (a `PrimitiveSet`, section 4.2)
become task-oriented primitives of the chain,

    Phi^k(x0, x, t) = alpha(x) phi^k(z0, z, t) + beta(x),            (36)

and u = sum_k lambda_k(z_f) Phi^k drives the output to z_f whatever x0 is, because
the combinators sum to one.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..plants.chain import Chain
from ..task import Task
from ._controller import AbstractController
from .feedback_linearization import io_linearization, output_state
from .lq import integrator_chain, minimum_energy
from .primitives import TABLE4_CONVERGENCE_POINTS, TABLE4_GAIN, PrimitiveSet


class TaskPrimitiveState(eqx.Module):
    """The output state z0 at t = 0 and the target y_f the combinators reach."""

    z0: Array
    target: Array


class TaskPrimitiveController(AbstractController):
    """Task-oriented motion primitives, Nori-Frezza eqs. (36) and (41).

    z = output_state(model, x) = [y, J qd] and v = sum_k lambda_k(y_f) phi^k(z0, z, t)
    from `primitives` (a `PrimitiveSet` on the linearized output system y'' = v,
    whose combinators target the task output y_f), then u = alpha(x) v + beta(x)
    (eq. (34)) from the controller's `model`. The target is the task's first
    segment (target jumps are not followed: the primitives are planned once from
    z0 at t = 0).
    """

    model: Chain
    primitives: PrimitiveSet

    def init(self, x0: Array, task: Task) -> TaskPrimitiveState:
        if task.space != "output" or task.dim != self.model.ny:
            raise ValueError(
                f"TaskPrimitiveController needs an output-space task of dimension "
                f"{self.model.ny} for {self.model.name}, got a {task.space} task of "
                f"dimension {task.dim}"
            )
        return TaskPrimitiveState(output_state(self.model, x0), task.targets[0])

    def step(
        self, state: TaskPrimitiveState, x: Array, t: Array
    ) -> tuple[Array, TaskPrimitiveState]:
        z = output_state(self.model, x)
        v = self.primitives.control(state.z0, z, t, state.target)
        alpha, beta = io_linearization(self.model, x)
        return alpha @ v + beta, state


def minimum_energy_primitives(T) -> PrimitiveSet:
    """Section 8's minimum-energy primitives: Q = 0, R = I on the planar double
    integrator y'' = v (n = 4), with Table 4's three convergence points (1, 0),
    (0, 1), (1, 1) at rest, combinators of eq. (42) on the position and Table 4's
    gain G: the same construction as `table4_primitives`, with the minimum-energy
    problem in place of minimum jerk."""
    problem = minimum_energy(*integrator_chain(2, 2), T)
    return PrimitiveSet(
        problem, TABLE4_CONVERGENCE_POINTS, output_matrix=jnp.eye(2, 4), feedback=TABLE4_GAIN
    )
