"""The implicit method of Todorov, Li & Pan (2005), section 3.4 (eq. 37): the high level
optimized on the augmented plant, which keeps the passive dynamics.

The low level of the implicit method (`HierarchicalLowLevel(..., implicit=True)`) solves
H B u = G(y) v, so u(v, x) = (H B)^+_R G(y) v (eq. 37): the passive term H a is no
longer compensated, and the high level must deal with it. It can, when it knows the
plant state x: a trajectory method that rolls the plant out from x(0) under its own
commands does. Here

- `AugmentedPlant(plant, low_level)` is the system the high level drives: state x,
  control v, x' = a(x) + B(x) u(v, x);
- `LowLevelCost(cost, low_level)` charges a plant cost l(x, u, k) to v through u(v, x),
  so that the high-level problem is the plant's problem, not an approximation of it
  (eq. 34 is then exact);
- iLQG (`reachkit.control.optimal.ilqg`) on the two gives the locally optimal commands
  v_k with the feedback v = v_k + K_k (x - x_k): a high-level feedback controller;
- `ImplicitHierarchy` runs that feedback over the low level on the plant.

When u(v, x) is a bijection (H B square and invertible, as for y = [p; p'] on a
non-redundant arm), the implicit method's optimum is the plant's own optimum; with
redundancy it is the best the hierarchy can do for the given low level. Any low level
works: the explicit one of eq. (11) gives the standard scheme, optimized exactly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ..._linalg import semidefinite_solve
from ..._validate import check_shape
from ...plants._plant import AbstractPlant, control_bounds
from ...task import Task
from .._controller import AbstractController
from ..compose.hierarchy import AbstractLowLevel
from ..optimal.ilqg import AbstractCost, ILQGSolution
from .low_level import HierarchicalLowLevel


def _check_low_level(low_level) -> None:
    if not isinstance(low_level, AbstractLowLevel):
        raise TypeError(f"low_level must be an AbstractLowLevel, got {type(low_level).__name__}")


def _check_pair(plant, low_level) -> None:
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    _check_low_level(low_level)


class AugmentedPlant(AbstractPlant):
    """The plant seen through the low level: x' = a(x) + B(x) u(v, x), control v (nv,).

    `dynamics(x, v)` is exact for any low level (a QP's too); `drift` and
    `control_matrix` are its value and v-Jacobian at v = 0, the exact control-affine form
    when u(v, x) is linear in v (eqs. 11 and 37 without a potential). The command is
    unbounded: the plant's bounds act inside the low level (its QP) and in the simulator.
    The output and the force pulses are the plant's."""

    plant: AbstractPlant
    low_level: AbstractLowLevel
    u_min: Array
    u_max: Array

    def __init__(self, plant: AbstractPlant, low_level: AbstractLowLevel):
        _check_pair(plant, low_level)
        self.plant, self.low_level = plant, low_level
        self.u_min, self.u_max = control_bounds(low_level.nv, None, None)

    @property
    def nx(self) -> int:
        return self.plant.nx

    @property
    def nu(self) -> int:
        return self.low_level.nv

    @property
    def ny(self) -> int:
        return self.plant.ny

    @property
    def n_position(self) -> int:
        return self.plant.n_position

    def dynamics(self, x: Array, u: Array) -> Array:
        """x' for the command v = u (nv,): the plant under the low level's u(v, x)."""
        return self.plant.dynamics(x, self.low_level.control(u, x))

    def drift(self, x: Array) -> Array:
        return self.dynamics(x, jnp.zeros(self.nu))

    def control_matrix(self, x: Array) -> Array:
        return jax.jacfwd(lambda v: self.dynamics(x, v))(jnp.zeros(self.nu))

    def output(self, x: Array) -> Array:
        return self.plant.output(x)

    def external_force_effect(self, x: Array, force: Array) -> Array:
        return self.plant.external_force_effect(x, force)


class LowLevelCost(AbstractCost):
    """A plant cost l(x, u, k), l_f(x) charged to the high-level command v through the low
    level: l(x, u(v, x), k) and l_f(x), the cost of the implicit method's problem."""

    cost: AbstractCost
    low_level: AbstractLowLevel

    def __check_init__(self):
        if not isinstance(self.cost, AbstractCost):
            raise TypeError(f"cost must be an AbstractCost, got {type(self.cost).__name__}")
        _check_low_level(self.low_level)

    def running(self, x: Array, u: Array, k: Array) -> Array:
        return self.cost.running(x, self.low_level.control(u, x), k)

    def derivatives(self, x: Array, u: Array, k: Array) -> tuple[Array, ...]:
        """The derivatives in (x, v) of l(x, u(v, x), k) by the chain rule through the
        first derivatives of u(v, x), Gauss-Newton: the term l_u d^2u is dropped, as the
        backward pass drops the dynamics' second derivatives (iLQG); the gradient is
        exact, so iLQG's fixed points are the same. For a QP low level with predictive
        dynamics it avoids differentiating the prediction and the QP twice."""
        v = u
        control = self.low_level.control
        u = control(v, x)
        u_x, u_v = jax.jacfwd(control, argnums=(1, 0))(v, x)
        g_x, g_u = jax.grad(self.cost.running, argnums=(0, 1))(x, u, k)
        (h_xx, h_xu), (_, h_uu) = jax.hessian(self.cost.running, argnums=(0, 1))(x, u, k)
        l_xx = h_xx + h_xu @ u_x + u_x.T @ h_xu.T + u_x.T @ h_uu @ u_x
        l_xv = h_xu @ u_v + u_x.T @ h_uu @ u_v
        return g_x + u_x.T @ g_u, u_v.T @ g_u, l_xx, l_xv, u_v.T @ h_uu @ u_v

    def final(self, x: Array) -> Array:
        return self.cost.final(x)


class ImplicitHierarchy(AbstractController):
    """The implicit method's two-level controller: at the k-th step the high level commands
    v = v_k + K_k (x - x_k) (an iLQG solution on the `AugmentedPlant`, the last knot held
    after the horizon) and the low level applies u(v, x) (`track`, so a QP low level
    warm-starts). state: (k, the low level's state)."""

    low_level: AbstractLowLevel
    x: Array
    v: Array
    K: Array

    def __init__(self, low_level: AbstractLowLevel, solution: ILQGSolution):
        if not isinstance(low_level, AbstractLowLevel):
            raise TypeError(
                f"low_level must be an AbstractLowLevel, got {type(low_level).__name__}"
            )
        if not isinstance(solution, ILQGSolution):
            raise TypeError(f"solution must be an ILQGSolution, got {type(solution).__name__}")
        check_shape("the solution's commands", solution.u, (None, low_level.nv))
        self.low_level, self.x, self.v, self.K = low_level, solution.x, solution.u, solution.K

    def init(self, x0: Array, task: Task):
        check_shape("x0", x0, (self.x.shape[1],))
        return jnp.asarray(0), self.low_level.init(x0, task)

    def step(self, state, x: Array, t: Array):
        k, inner = state
        knot = jnp.minimum(k, self.v.shape[0] - 1)
        v = self.v[knot] + self.K[knot] @ (x - self.x[knot])
        u, inner = self.low_level.track(inner, x, t, v)
        return u, (k + 1, inner)


def implicit_commands(low_level, states, controls) -> Array:
    """The commands v_k (N, nv) of the implicit method that ask for what the controls
    u_k did at the states x_k: G(y)^+ H B u_k, the least-squares solution of
    G(y) v = H(x) B(x) u (eq. 37's constraint), exact where G has full column rank and
    H B u lies in its range (y = [p; p'], G = [0; I]: v = p'' less the passive part).
    A warm start for iLQG on the `AugmentedPlant` from a known trajectory (e.g. an
    explicit hierarchical controller's): from v = 0 the arm would fall under gravity,
    which the implicit low level no longer compensates. low_level: a
    `HierarchicalLowLevel`; states (N, nx) the x_k (the trajectory without its last
    state), controls (N, nu)."""
    if not isinstance(low_level, HierarchicalLowLevel):
        raise TypeError(f"low_level must be a HierarchicalLowLevel, got {type(low_level).__name__}")
    states, controls = jnp.asarray(states, jnp.float64), jnp.asarray(controls, jnp.float64)
    check_shape("states", states, (None, low_level.plant.nx))
    check_shape("controls", controls, (states.shape[0], low_level.plant.nu))

    def command(x, u):
        X, _ = low_level.constraint(jnp.zeros(low_level.nv), x)
        G = low_level.dynamics.G(low_level.task_map(x))
        return semidefinite_solve(G.T @ G, G.T @ (X @ u))

    return jax.vmap(command)(states, controls)
