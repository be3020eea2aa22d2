"""High-level controllers on linear high-level models (Todorov, Li & Pan 2005, section
3.4, eq. 59): finite-horizon LQ optimal control of the task parameters.

The model y' = F y + f0 + G v is discretized by Euler over the control step dt, as
the plant is stepped (eq. 16), and the constant term is carried by an augmented state
z = [y; 1]:

    z_{k+1} = [[I + dt F, dt f0], [0, 1]] z_k + [[dt G], [0]] v_k,

with the cost of eq. (59), |C y_N - p*|^2 + sum_k v_k^T R v_k, C the rows of y the
final cost weighs (the hand position p of y = [p; p']). `discrete_lqr` gives the
optimal affine law v_k = -L_k z_k + l_k once the target p* is known (`init`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._validate import check_shape, check_symmetric_positive_definite
from ...task import Task
from ..compose.cascade import AbstractOuterController
from ..optimal.lqr import LQRSolution, discrete_lqr
from .low_level import LinearHighLevelDynamics


class LQHighLevelState(eqx.Module):
    solution: LQRSolution
    k: Array


class LQHighLevel(AbstractOuterController):
    """v(y, t) of eq. (59): the finite-horizon LQ law for `dynamics` over `horizon` steps
    of dt [s], control cost v^T R v per step, final cost |y_N[rows] - p*|^2 with p* the
    task's first target (module docstring). After the horizon the last gain is held.
    dynamics: a `LinearHighLevelDynamics`; R (nv, nv) symmetric positive definite;
    rows: the indices of y that the target gives (static; default the first ones)."""

    dynamics: LinearHighLevelDynamics
    R: Array = eqx.field(converter=lambda r: jnp.asarray(r, jnp.float64))
    dt: float = eqx.field(static=True, default=0.001)
    horizon: int = eqx.field(static=True, default=500)
    rows: tuple[int, ...] | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if not isinstance(self.dynamics, LinearHighLevelDynamics):
            raise TypeError(
                f"dynamics must be a LinearHighLevelDynamics, got {type(self.dynamics).__name__}"
            )
        check_shape("R", self.R, (self.dynamics.nv, self.dynamics.nv))
        check_symmetric_positive_definite("R", self.R)
        if not (isinstance(self.dt, float | int) and self.dt > 0):
            raise ValueError(f"dt must be a step > 0 [s], got {self.dt!r}")
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"horizon must be a positive integer, got {self.horizon!r}")

    def augmented_system(self) -> tuple[Array, Array]:
        """(A (ny + 1, ny + 1), B (ny + 1, nv)) of the Euler-discretized model on z = [y; 1]."""
        dyn, ny = self.dynamics, self.dynamics.ny
        top = jnp.concatenate([jnp.eye(ny) + self.dt * dyn.F, self.dt * dyn.f0[:, None]], 1)
        A = jnp.concatenate([top, jnp.eye(ny + 1)[ny:]], 0)
        B = jnp.concatenate([self.dt * dyn.G_matrix, jnp.zeros((1, dyn.nv))], 0)
        return A, B

    def _rows(self, target_dim: int) -> np.ndarray:
        rows = np.arange(target_dim) if self.rows is None else np.asarray(self.rows)
        if rows.shape != (target_dim,) or rows.max() >= self.dynamics.ny:
            raise ValueError(
                f"rows {self.rows!r} must name {target_dim} entries of y (ny = "
                f"{self.dynamics.ny}) for a target of dimension {target_dim}"
            )
        return rows

    def solve(self, target: Array) -> LQRSolution:
        """The LQ solution of eq. (59) for the target p* (len(rows),)."""
        ny = self.dynamics.ny
        rows = self._rows(target.shape[-1])
        A, B = self.augmented_system()
        select = np.zeros((ny + 1,))
        select[rows] = 1.0
        full_target = jnp.zeros(ny + 1).at[rows].set(target).at[ny].set(1.0)
        return discrete_lqr(
            A,
            B,
            jnp.zeros((ny + 1, ny + 1)),
            self.R,
            jnp.diag(jnp.asarray(select)),
            horizon=self.horizon,
            target=full_target,
        )

    def init(self, y0: Array, task: Task) -> LQHighLevelState:
        check_shape("y0", y0, (self.dynamics.ny,))
        return LQHighLevelState(self.solve(task.targets[0]), jnp.zeros((), jnp.int32))

    def reference(self, state: LQHighLevelState, y: Array, t: Array):
        z = jnp.concatenate([y, jnp.ones(1)])
        k = jnp.minimum(state.k, self.horizon - 1)
        v = state.solution.control(z, k)
        return v, LQHighLevelState(state.solution, state.k + 1)


def integrator_lqr_gain(dt: float, r: float) -> float:
    """g of the high-level law v = g y for the first-order high level y' = v (Todorov,
    Li & Pan section 5.3) stepped by Euler, y_{k+1} = y_k + dt v_k, with cost
    y^2 + r v^2 per step: the stationary LQR gain in closed form. The scalar DARE
    S = 1 + S - S^2 dt^2 / (r + S dt^2) has the positive root S = (1 + sqrt(1 + 4 r /
    dt^2)) / 2, and g = -dt S / (r + S dt^2) = -1 / (S dt) (-> -1 / sqrt(r) as dt -> 0,
    the continuous-time law). dt > 0 [s], r > 0 (e.g. K'RK of the low level)."""
    if not (dt > 0 and r > 0 and np.isfinite(dt) and np.isfinite(r)):
        raise ValueError(f"dt and r must be positive and finite, got dt = {dt!r}, r = {r!r}")
    S = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * r / dt**2))
    return float(-1.0 / (S * dt))


def composed_gain(K, g, H) -> np.ndarray:
    """Eq. (62): the plant's feedback gain L = K g H (nu, nx) of a hierarchy that is
    linear at every level: the low level u = K v (K (nu, nv) from eq. 11), the high
    level v = g y (g (nv, ny), or a scalar) and the task parameters y = H x (H (ny,
    nx)). Raises ValueError for shapes that do not chain."""
    K, H = np.atleast_2d(np.asarray(K, float).T).T, np.atleast_2d(np.asarray(H, float))
    g = np.asarray(g, float) * np.eye(K.shape[1]) if np.ndim(g) == 0 else np.asarray(g, float)
    if g.shape != (K.shape[1], H.shape[0]):
        raise ValueError(
            f"K (nu, nv), g (nv, ny) and H (ny, nx) must chain, got K {K.shape}, g "
            f"{g.shape}, H {H.shape}"
        )
    return K @ g @ H
