"""Dynamic compatibility between the levels (Todorov, Li & Pan 2005, section 3.2).

Where the controls do not move y = h(x) instantaneously (H B = 0, e.g. y the hand
position and u joint torques), the low level uses predictive dynamics: one step of
Delta of the plant linearized at x_0, a(x_t) ~ a(x_0) + A (x_t - x_0) with the control
term b = B u held, is exactly

    x_Delta = x_0 + Delta T(Delta A, inf) (a(x_0) + b),                      (22), (25)

so Euler integration of

    a~(x) = T(Delta A, inf) a(x),     B~(x) = T(Delta A, inf) B(x)              (27)

reproduces it. T(X, n) (eq. 23) is the same step taken as n Euler sub-steps, and
T-bar(X) = (I - X)^-1 (eq. 31) the linearized implicit Euler step.

The seed computes T(X, inf) = (exp(X) - I) X^-1 (eq. 25) and, for a singular X,
suggests X + eps I or T(X, n) at a large n. Neither is needed: T(X, inf) is
phi_1(X) = int_0^1 exp(X s) ds = sum_k X^k / (k + 1)!, and the block exponential

    exp([[X, I], [0, 0]]) = [[exp(X), phi_1(X)], [0, I]]               (Van Loan 1978)

gives it exactly for any X, singular or not; likewise T(X, n) is 1/n times the
upper-right block of [[I + X/n, I], [0, I]]^n, the geometric sum of eq. (23) by
repeated squaring, for any X.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.linalg import expm

from ..._validate import check_finite, check_positive, check_shape, is_concrete
from ...plants._plant import AbstractPlant

#: The predictive step's matrix functions by name (`predictive_dynamics`).
METHODS = ("exact", "implicit")


def _square(name: str, X) -> Array:
    X = jnp.asarray(X, jnp.float64)
    if X.ndim != 2 or X.shape[0] != X.shape[1]:
        raise ValueError(f"{name} must be a square matrix (k, k), got shape {X.shape}")
    if is_concrete(X):
        check_finite(name, X)
    return X


def _upper_right(block: Array, k: int) -> Array:
    return block[:k, k:]


def step_matrix(X) -> Array:
    """T(X, inf) = (exp(X) - I) X^-1 = phi_1(X) (eq. 25), for any square X (k, k),
    singular included: the upper-right block of exp([[X, I], [0, 0]])."""
    X = _square("X", X)
    k = X.shape[0]
    block = jnp.block([[X, jnp.eye(k)], [jnp.zeros((k, k)), jnp.zeros((k, k))]])
    return _upper_right(expm(block), k)


def euler_step_matrix(X, n: int) -> Array:
    """T(X, n) = (1/n) (I + (I + X/n) + ... + (I + X/n)^(n-1)) (eq. 23): the step of
    n Euler sub-steps, for any square X (k, k) and integer n >= 1; the upper-right
    block of [[I + X/n, I], [0, I]]^n (repeated squaring), divided by n."""
    X = _square("X", X)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"n must be a positive integer (static), got {n!r}")
    k = X.shape[0]
    eye = jnp.eye(k)
    block = jnp.block([[eye + X / n, eye], [jnp.zeros((k, k)), eye]])
    return _upper_right(jnp.linalg.matrix_power(block, n), k) / n


def implicit_step_matrix(X) -> Array:
    """T-bar(X) = (I - X)^-1 (eq. 31): the linearized implicit Euler step; X (k, k)
    with no eigenvalue 1 (I - X singular gives non-finite entries)."""
    X = _square("X", X)
    eye = jnp.eye(X.shape[0])
    return jnp.linalg.solve(eye - X, eye)


def drift_jacobian(plant: AbstractPlant, x: Array) -> Array:
    """A = da/dx at x (nx, nx) (eq. 17), by forward-mode autodiff of the plant's drift."""
    return jax.jacfwd(plant.drift)(x)


def predictive_dynamics(
    plant: AbstractPlant, x, dt, method: str | int = "exact"
) -> tuple[Array, Array]:
    """The predictive dynamics (a~(x) (nx,), B~(x) (nx, nu)) of eq. (27) for a step of
    dt [s] at state x (nx,): T a(x) and T B(x) with T = T(dt A, inf) (method
    "exact", eq. 25), T-bar(dt A) ("implicit", eq. 31) or T(dt A, n) for an integer
    method n (eq. 23), A = `drift_jacobian(plant, x)`. Euler integration of (a~, B~)
    is the exact step of the plant linearized at x with the control held (module
    docstring). Pure and jittable for a fixed method; raises TypeError/ValueError for
    a wrong plant, x, dt or method."""
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    x = jnp.asarray(x, jnp.float64)
    check_shape("x", x, (plant.nx,))
    if is_concrete(dt):
        check_positive("dt", dt)
    if not (method in METHODS or (isinstance(method, int) and not isinstance(method, bool))):
        raise ValueError(
            f"method must be one of {METHODS} or a number of Euler sub-steps, got {method!r}"
        )
    X = dt * drift_jacobian(plant, x)
    if method == "exact":
        T = step_matrix(X)
    elif method == "implicit":
        T = implicit_step_matrix(X)
    else:
        T = euler_step_matrix(X, method)
    return T @ plant.drift(x), T @ plant.control_matrix(x)
