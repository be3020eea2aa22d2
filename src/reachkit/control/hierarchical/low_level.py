"""The low-level controller u(v, x) of Todorov, Li & Pan (2005), section 3.1.

For a control-affine plant x' = a(x) + B(x) u and task parameters y = h(x) (eq. 3),
with H = dh/dx by autodiff, y' = H (a + B u) (eq. 5). The low level makes y follow
prescribed high-level dynamics y' = f(y) + G(y) v (eq. 6) at least control cost:

    minimize r(u, x)  s.t.  H B u = f(y) + G(y) v - H a                        (7)

with r = 1/2 u^T R u (eq. 8: eq. 11), plus the potential term (a + B u)^T grad g
(eq. 12: eq. 14), both by `least_cost_control` (the range-space solve, which also
takes the rows of eq. 7 that hold identically, as for y = [p; p']) or by the stacked
system of eq. (13) the seed recommends (`potential_control`, for H B of full row
rank), or as the mixed cost of eq. (15) (`mixed_cost_control`). Where u does not
move y instantaneously (H B = 0), a and B are replaced by the predictive a~, B~ of
eq. (27) for a step `prediction` [s]. The implicit method (eq. 37) drops f(y) - H a
from the constraint: the high level is then responsible for the passive dynamics.
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import (
    check_finite,
    check_shape,
    check_symmetric_positive_definite,
    is_concrete,
)
from ...plants._plant import AbstractPlant
from ..compose.hierarchy import AbstractLowLevel
from .compatibility import METHODS, predictive_dynamics
from .qp import QPSolution, box_qp_with_equality
from .redundancy import least_cost_control, mixed_cost_control, mixed_cost_qp, potential_control

#: The low level's ways of solving eq. (7) (`HierarchicalLowLevel.solver`).
SOLVERS = ("constrained", "stacked", "mixed", "qp", "mixed_qp")


class AbstractHighLevelDynamics(eqx.Module):
    """Prescribed high-level dynamics y' = f(y) + G(y) v (eq. 6), y (ny,), v (nv,)."""

    @property
    @abc.abstractmethod
    def ny(self) -> int: ...

    @property
    @abc.abstractmethod
    def nv(self) -> int: ...

    @abc.abstractmethod
    def f(self, y: Array) -> Array:
        """The passive high-level dynamics f(y) (ny,)."""

    @abc.abstractmethod
    def G(self, y: Array) -> Array:
        """The command matrix G(y) (ny, nv)."""


class LinearHighLevelDynamics(AbstractHighLevelDynamics):
    """y' = F y + f0 + G v with constant F (ny, ny), f0 (ny,), G (ny, nv): the trivial
    point mass (eq. 51, `point_mass_dynamics`), the velocity command of section 4.3
    (`velocity_command_dynamics`) and the fitted linear models of eq. (58)."""

    F: Array
    f0: Array
    G_matrix: Array

    def __init__(self, F, G, f0=None):
        F, G = np.asarray(F, float), np.asarray(G, float)
        if F.ndim != 2 or F.shape[0] != F.shape[1]:
            raise ValueError(f"F must be a square matrix (ny, ny), got shape {F.shape}")
        check_shape("G", G, (F.shape[0], None))
        f0 = np.zeros(F.shape[0]) if f0 is None else np.asarray(f0, float)
        check_shape("f0", f0, (F.shape[0],))
        for name, value in (("F", F), ("G", G), ("f0", f0)):
            check_finite(name, value)
        self.F, self.f0, self.G_matrix = jnp.asarray(F), jnp.asarray(f0), jnp.asarray(G)

    @property
    def ny(self) -> int:
        return self.F.shape[0]

    @property
    def nv(self) -> int:
        return self.G_matrix.shape[1]

    def f(self, y: Array) -> Array:
        return self.F @ y + self.f0

    def G(self, y: Array) -> Array:
        return self.G_matrix


def point_mass_dynamics(dim: int) -> LinearHighLevelDynamics:
    """Eq. (51): y = [p; p'] (2 dim), f(y) = [p'; 0], G = [0; I]: p'' = v."""
    _check_dim(dim)
    eye, zero = np.eye(dim), np.zeros((dim, dim))
    return LinearHighLevelDynamics(np.block([[zero, eye], [zero, zero]]), np.vstack([zero, eye]))


def second_order_dynamics(F, G, f0=None) -> LinearHighLevelDynamics:
    """Eq. (58)'s model as high-level dynamics: y = [p; p'] (2 m), p'' = F y + f0 + G v
    with F (m, 2 m), G (m, nv), f0 (m,) (zero by default), i.e. y' = [p'; F y + f0 + G v].
    F = [0, 0] and G = I is the point mass of eq. (51)."""
    F, G = np.asarray(F, float), np.asarray(G, float)
    if F.ndim != 2 or F.shape[1] != 2 * F.shape[0]:
        raise ValueError(f"F must have shape (m, 2 m), got {F.shape}")
    m = F.shape[0]
    check_shape("G", G, (m, None))
    f0 = np.zeros(m) if f0 is None else np.asarray(f0, float)
    upper = np.concatenate([np.zeros((m, m)), np.eye(m)], 1)
    return LinearHighLevelDynamics(
        np.concatenate([upper, F]),
        np.concatenate([np.zeros_like(G), G]),
        np.concatenate([np.zeros(m), f0]),
    )


def velocity_command_dynamics(dim: int) -> LinearHighLevelDynamics:
    """Section 4.3: y = p (dim), f = 0, G = I: p' = v."""
    _check_dim(dim)
    return LinearHighLevelDynamics(np.zeros((dim, dim)), np.eye(dim))


def _check_dim(dim) -> None:
    if not (isinstance(dim, int) and not isinstance(dim, bool) and dim >= 1):
        raise ValueError(f"dim must be a positive integer, got {dim!r}")


class HierarchicalLowLevel(AbstractLowLevel):
    """u(v, x) of eq. (7) for `plant`, task parameters y = task_map(x) and prescribed
    `dynamics` (module docstring).

    Fields: plant (control-affine); task_map: h, a pure function x (nx,) -> y (ny,)
    (a bound method of a plant, e.g. `chain.output`, is a pytree); dynamics: an
    `AbstractHighLevelDynamics` of the same ny; R (nu, nu) the control cost of eq.
    (8), symmetric positive definite; potential: g(x) -> () of eq. (12) or None;
    prediction: None (instantaneous a, B) or the step [s] of the predictive a~, B~
    (eq. 27) with `method` ("exact", "implicit" or a number of Euler sub-steps);
    implicit: the implicit method's constraint H B u = G v (eq. 37); solver:
    "constrained" (eqs. 11/14 by the range-space solve; c in the range of H B),
    "stacked" (eqs. 11/14 by eq. 13's stacked system [X; N^T R] u = [c; -N^T d]; X = H B
    of full row rank, so not for y = [p; p'], whose p rows vanish), "mixed" (eq. 15
    with `weights`
    (lambda_1, lambda_2), the plant's control bounds as c(u)) or "qp" (eq. 7 with the
    plant's bounds as inequality constraints, `box_qp_with_equality`; in a cascade the
    low level then keeps the last active set and warm-starts the next step's QP from
    it, as section 3.1 suggests) or "mixed_qp" (eq. 15 with lambda_1 = weights[0], or
    `row_weights` (ny,) one per row of eq. 7, and the plant's bounds as constraints,
    `mixed_cost_qp`: a box QP defined for every command, eq. (7)'s QP where the
    bounds can meet it; in a cascade it warm-starts from the last step's u). Row
    weights are data, not static: low levels that differ only in them (and in R, the
    dynamics' arrays) share compiled code.
    """

    plant: AbstractPlant
    task_map: Callable
    dynamics: AbstractHighLevelDynamics
    R: Array = eqx.field(converter=lambda r: jnp.asarray(r, jnp.float64))
    potential: Callable | None = None
    prediction: float | None = eqx.field(static=True, default=None)
    method: str | int = eqx.field(static=True, default="exact")
    implicit: bool = eqx.field(static=True, default=False)
    solver: str = eqx.field(static=True, default="constrained")
    weights: tuple[float, float] = eqx.field(static=True, default=(1e6, 1e6))
    row_weights: Array | None = None

    def __check_init__(self):
        if not isinstance(self.plant, AbstractPlant):
            raise TypeError(f"plant must be an AbstractPlant, got {type(self.plant).__name__}")
        if not callable(self.task_map):
            raise TypeError(f"task_map must be a function x -> y, got {self.task_map!r}")
        if not isinstance(self.dynamics, AbstractHighLevelDynamics):
            raise TypeError(
                f"dynamics must be an AbstractHighLevelDynamics, got {type(self.dynamics).__name__}"
            )
        ny = jax.eval_shape(self.task_map, jnp.zeros(self.plant.nx)).shape
        if ny != (self.dynamics.ny,):
            raise ValueError(
                f"task_map gives y of shape {ny}, the dynamics expect ({self.dynamics.ny},)"
            )
        check_shape("R", self.R, (self.plant.nu, self.plant.nu))
        check_symmetric_positive_definite("R", self.R)
        if self.potential is not None and not callable(self.potential):
            raise TypeError(
                f"potential must be a function x -> g(x) or None, got {self.potential!r}"
            )
        if self.prediction is not None and not (
            isinstance(self.prediction, float | int) and self.prediction > 0
        ):
            raise ValueError(f"prediction must be None or a step > 0 [s], got {self.prediction!r}")
        if not (self.method in METHODS or isinstance(self.method, int)):
            raise ValueError(f"method must be one of {METHODS} or an integer, got {self.method!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if not (len(self.weights) == 2 and self.weights[0] > 0 and self.weights[1] >= 0):
            raise ValueError(f"weights must be (lambda_1 > 0, lambda_2 >= 0), got {self.weights!r}")
        if self.row_weights is not None:
            check_shape("row_weights", self.row_weights, (self.dynamics.ny,))
            if is_concrete(self.row_weights) and not np.all(np.asarray(self.row_weights) >= 0):
                raise ValueError(f"row_weights must be >= 0, got {self.row_weights!r}")

    @property
    def nv(self) -> int:
        return self.dynamics.nv

    def task_parameters(self, x: Array) -> Array:
        """y = h(x) (eq. 3)."""
        check_shape("x", x, (self.plant.nx,))
        return self.task_map(x)

    def plant_dynamics(self, x: Array) -> tuple[Array, Array]:
        """(a(x), B(x)), or the predictive (a~, B~) of eq. (27) with `prediction`."""
        if self.prediction is None:
            return self.plant.drift(x), self.plant.control_matrix(x)
        return predictive_dynamics(self.plant, x, self.prediction, self.method)

    def constraint(self, v: Array, x: Array) -> tuple[Array, Array]:
        """(X, c) of eq. (7): X = H B (ny, nu) and c = f(y) + G(y) v - H a (ny,), or
        c = G(y) v for the implicit method (eq. 37)."""
        y = self.task_map(x)
        H = jax.jacfwd(self.task_map)(x)
        a, B = self.plant_dynamics(x)
        command = self.dynamics.G(y) @ v
        c = command if self.implicit else self.dynamics.f(y) + command - H @ a
        return H @ B, c

    def _linear_term(self, x: Array) -> Array | None:
        """d = B^T grad g(x), the u-dependent part of eq. (12), or None."""
        if self.potential is None:
            return None
        _, B = self.plant_dynamics(x)
        return B.T @ jax.grad(self.potential)(x)

    def qp(self, v: Array, x: Array, active: tuple[Array, Array] | None = None) -> QPSolution:
        """Eq. (7) with the plant's bounds lower <= u <= upper, as a QP; active: the
        (at_lower, at_upper) masks (nu,) of a previous solution to warm-start from."""
        X, c = self.constraint(v, x)
        d = self._linear_term(x)
        d = jnp.zeros(self.plant.nu) if d is None else d
        at_lower, at_upper = (None, None) if active is None else active
        return box_qp_with_equality(
            self.R,
            d,
            X,
            c,
            self.plant.u_min,
            self.plant.u_max,
            at_lower=at_lower,
            at_upper=at_upper,
        )

    def mixed_qp(self, v: Array, x: Array, warm: Array | None = None) -> Array:
        """u of the "mixed_qp" solver (`mixed_cost_qp`) from the warm start `warm`."""
        X, c = self.constraint(v, x)
        plant = self.plant
        d = self._linear_term(x)
        weight = self.weights[0] if self.row_weights is None else self.row_weights
        return mixed_cost_qp(X, c, self.R, weight, d, plant.u_min, plant.u_max, warm)[0]

    def control(self, v: Array, x: Array) -> Array:
        """u(v, x) (nu,) for the command v (nv,) at the plant state x (nx,)."""
        if self.solver == "qp":
            return self.qp(v, x).u
        if self.solver == "mixed_qp":
            return self.mixed_qp(v, x)
        X, c = self.constraint(v, x)
        d = self._linear_term(x)
        if self.solver == "mixed":
            return mixed_cost_control(
                X, c, self.R, self.weights, d, self.plant.u_min, self.plant.u_max
            )
        if self.solver == "stacked":
            return potential_control(X, self.R, c, jnp.zeros(self.plant.nu) if d is None else d)
        return least_cost_control(X, self.R, c, d)

    def init(self, x0: Array, task):
        """None; for the "qp" solver the empty active set (at_lower, at_upper), for
        "mixed_qp" the warm start u = 0."""
        if self.solver == "mixed_qp":
            return jnp.zeros(self.plant.nu)
        if self.solver != "qp":
            return None
        empty = jnp.zeros(self.plant.nu, bool)
        return empty, empty

    def track(self, state, x: Array, t: Array, reference: Array):
        """u(reference, x); the "qp" solver warm-starts from the last step's active set,
        "mixed_qp" from the last step's u."""
        if self.solver == "mixed_qp":
            u = self.mixed_qp(reference, x, state)
            return u, u
        if self.solver != "qp":
            return self.control(reference, x), state
        solution = self.qp(reference, x, state)
        return solution.u, (solution.at_lower, solution.at_upper)
