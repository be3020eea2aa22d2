"""The coherence constraint of Hersch-Billard section 3.3 (eqs. 6-14, Appendix).

Each step, the joint VITE proposes a joint velocity theta_dot_d (n,) [rad/s] and the
Cartesian VITE an end-effector velocity x_dot_d (m,) [m/s]; they are not coherent
(x_dot_d != J theta_dot_d). The coherent pair closest to them in the weighted norm of
eq. 6,

    min 1/2 (|theta_dot - theta_dot_d|^2_{W_theta} + |x_dot - x_dot_d|^2_{W_x})
    u.c. x_dot = J theta_dot                                              (eq. 7)

has the closed forms eq. 13 (an n x n solve) and eq. 14 (an m x m solve). The map is
linear in (theta_dot_d, x_dot_d), so displacements per step (tau theta_dot_d,
tau x_dot_d, eq. 25) project the same way as velocities.

The weights are diagonal (section 3.3) and given by their inverses, the diagonals
`w_theta_inv` (n,) and `w_x_inv` (m,), all >= 0. Only their ratio matters, and a zero
inverse weight is an infinite weight: `w_theta_inv = 0` is the pure joint controller
(theta_dot = theta_dot_d), `w_x_inv = 0` the pure Cartesian one
(J theta_dot = x_dot_d), the two limits section 3.3 reaches through eq. 14.

Also here: eq. (6)'s weighted norm (`weighted_norm`), in which `coherence` is the
W-orthogonal projection onto the coherent pairs, and eq. (29)'s damped least-squares
inverse (`damped_least_squares`), the special case theta_dot_d = 0, W_theta = I,
W_x^-1 = damping I.
"""

from __future__ import annotations

import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ..._linalg import spd_solve
from ..._validate import check_finite, check_positive, check_shape, is_concrete


def jm_sharp(jacobian: ArrayLike, w_theta_inv: ArrayLike, w_x_inv: ArrayLike) -> Array:
    """J_m^# = W_x^-1 + J W_theta^-1 J^T, Hersch-Billard eq. (31), shape (m, m).

    jacobian: (m, n) [m/rad]; w_theta_inv: (n,) [rad^2 per unit cost]; w_x_inv: (m,)
    [m^2 per unit cost]. Symmetric positive semidefinite; positive definite when
    every entry of w_x_inv is > 0, or when J diag(w_theta_inv) J^T has rank m.
    """
    J = jnp.asarray(jacobian, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"jacobian must be a matrix (m, n), got shape {J.shape}")
    check_shape("w_theta_inv", w_theta_inv, (J.shape[1],))
    check_shape("w_x_inv", w_x_inv, (J.shape[0],))
    return jnp.diag(jnp.asarray(w_x_inv)) + (J * jnp.asarray(w_theta_inv)) @ J.T


def coherence(
    jacobian: ArrayLike,
    theta_dot_d: ArrayLike,
    x_dot_d: ArrayLike,
    w_theta_inv: ArrayLike,
    w_x_inv: ArrayLike,
    *,
    form: str = "eq14",
) -> tuple[Array, Array]:
    """Coherent velocities, Hersch-Billard eq. (14) (eqs. 23-24) or eq. (13).

    form="eq14" (the seed's choice, eqs. 40, 37, 24; Appendix eq. 41):

        lambda    = J_m^#^-1 (x_dot_d - J theta_dot_d),   J_m^# of eq. (31)
        theta_dot = theta_dot_d + W_theta^-1 J^T lambda
        x_dot     = J theta_dot

    defined where J_m^# is positive definite: every w_x_inv > 0 (any J, the
    singularity robustness of section 3.7), or w_x_inv >= 0 with
    J diag(w_theta_inv) J^T of rank m (pure Cartesian control away from
    singularities).

    form="eq13": theta_dot = J_n^#^-1 (W_theta theta_dot_d + J^T W_x x_dot_d), with
    J_n^# = W_theta + J^T W_x J (eq. 30), defined only for finite weights (every
    entry of w_theta_inv and w_x_inv > 0; J_n^# is then positive definite for any J).
    The two agree wherever both are defined. Both solve by Cholesky (eq. 14's
    m x m system unrolled, `reachkit._linalg.spd_solve`).

    Args:
        jacobian: J (m, n) of the kinematic function at the current configuration
            [m/rad].
        theta_dot_d: (n,) the joint VITE's desired velocity [rad/s] (or displacement
            per step [rad]).
        x_dot_d: (m,) the Cartesian VITE's desired velocity [m/s] (or displacement [m]).
        w_theta_inv: (n,) diagonal of W_theta^-1, >= 0.
        w_x_inv: (m,) diagonal of W_x^-1, >= 0.
        form: "eq14" or "eq13".

    Returns:
        (theta_dot (n,), x_dot (m,)), coherent: x_dot = J theta_dot.

    Raises ValueError for bad shapes, non-finite or negative inverse weights, an
    unknown form, and concrete inputs outside the chosen form's domain; under `jit`
    the result is NaN there.
    """
    if form not in _SOLVERS:
        raise ValueError(f"form must be one of {sorted(_SOLVERS)}, got {form!r}")
    J, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv = _check_inputs(
        jacobian, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv
    )
    theta_dot = _SOLVERS[form](J, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv)
    return theta_dot, J @ theta_dot


def _eq14(J, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv) -> Array:
    """Eq. (14): the m x m solve with J_m^#."""
    # W_theta^-1 enters only through J W_theta^-1 (an input of two products): XLA then
    # computes eq. (28)'s cosines once instead of once per fused consumer.
    scaled = J * w_theta_inv
    gram = jnp.diag(w_x_inv) + scaled @ J.T  # J_m^# (eq. 31, `jm_sharp`)
    if is_concrete(gram) and not np.all(np.linalg.eigvalsh(np.asarray(gram)) > 0):
        raise ValueError(
            "eq. 14 needs J_m^# = W_x^-1 + J W_theta^-1 J^T positive definite (w_x_inv > 0, "
            f"or J diag(w_theta_inv) J^T of full rank); got eigenvalues "
            f"{np.linalg.eigvalsh(np.asarray(gram)).tolist()}"
        )
    multiplier = spd_solve(gram, x_dot_d - J @ theta_dot_d)
    return theta_dot_d + scaled.T @ multiplier


def _eq13(J, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv) -> Array:
    """Eq. (13): the n x n solve with J_n^# (eq. 30), finite weights only."""
    check_positive("w_theta_inv (eq. 13 needs finite weights W_theta)", w_theta_inv)
    check_positive("w_x_inv (eq. 13 needs finite weights W_x)", w_x_inv)
    w_theta, w_x = 1.0 / w_theta_inv, 1.0 / w_x_inv
    gram = jnp.diag(w_theta) + (J.T * w_x) @ J
    rhs = w_theta * theta_dot_d + J.T @ (w_x * x_dot_d)
    return jsl.cho_solve(jsl.cho_factor(gram), rhs)


_SOLVERS = {"eq14": _eq14, "eq13": _eq13}


def damped_least_squares(jacobian: ArrayLike, x_dot: ArrayLike, damping: float) -> Array:
    """theta_dot = J^T (damping I_m + J J^T)^-1 x_dot, Hersch-Billard eq. (29) corrected.

    The seed prints J^* = (eps I_n + J^T J)^-1 J, an n x n matrix times the m x n J,
    undefined for n != m; the damped least-squares inverse is
    (eps I_n + J^T J)^-1 J^T = J^T (eps I_m + J J^T)^-1 (n x m), computed here by the
    m x m form (Cholesky, `reachkit._linalg.spd_solve`). It minimizes
    |J theta_dot - x_dot|^2 + damping |theta_dot|^2, and equals
    `coherence(J, 0, x_dot, ones(n), full(m, damping))` (section 3.7).

    Args:
        jacobian: J (m, n) [m/rad].
        x_dot: (m,) desired end-effector velocity [m/s] (or displacement per step [m]).
        damping: eps > 0 [m^2/rad^2]; the Gram matrix is positive definite for any J.

    Returns:
        theta_dot (n,) [rad/s] (or [rad] per step).

    Raises ValueError for a jacobian that is not a finite matrix, an x_dot not finite of
    shape (m,), or a damping that is not a finite scalar > 0.
    """
    J = jnp.asarray(jacobian, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"jacobian must be a matrix (m, n), got shape {J.shape}")
    check_finite("jacobian", J)
    check_shape("x_dot", x_dot, (J.shape[0],))
    check_finite("x_dot", x_dot)
    if np.ndim(damping) != 0:
        raise ValueError(f"damping must be a scalar, got shape {np.shape(damping)}")
    check_finite("damping", damping)
    check_positive("damping", damping)
    gram = damping * jnp.eye(J.shape[0]) + J @ J.T
    return J.T @ spd_solve(gram, jnp.asarray(x_dot, dtype=float))


def weighted_norm(
    theta_dot: ArrayLike, x_dot: ArrayLike, w_theta: ArrayLike, w_x: ArrayLike
) -> Array:
    """|(theta_dot, x_dot)|_W = sqrt(theta_dot^T W_theta theta_dot + x_dot^T W_x x_dot),
    the norm of Hersch-Billard eq. (6) (its cost is half its square).

    The weights are the diagonals W_theta (n,) and W_x (m,) themselves (not their
    inverses, unlike `coherence`), finite and >= 0. `coherence` is the W-orthogonal
    projection onto the coherent pairs (a, J a), so it does not increase this norm:
    |(theta_dot, J theta_dot)|_W <= |(theta_dot_d, x_dot_d)|_W.

    Args:
        theta_dot: (..., n) joint velocities [rad/s] (or displacements [rad]).
        x_dot: (..., m) end-effector velocities [m/s] (or displacements [m]).
        w_theta: (..., n) diagonal of W_theta [cost per rad^2].
        w_x: (..., m) diagonal of W_x [cost per m^2].

    Returns:
        The norm (...,) over the broadcast leading axes [sqrt(cost)].

    Raises ValueError for non-finite inputs, negative weights, or a weight whose last
    axis does not match its velocity's.
    """
    pairs = (("theta_dot", theta_dot, "w_theta", w_theta), ("x_dot", x_dot, "w_x", w_x))
    for name, velocity, weight_name, weight in pairs:
        check_finite(name, velocity)
        check_finite(weight_name, weight)
        if np.ndim(velocity) < 1 or np.shape(weight)[-1:] != np.shape(velocity)[-1:]:
            raise ValueError(
                f"{name} (..., k) and {weight_name} (..., k) need the same last axis, got "
                f"shapes {np.shape(velocity)} and {np.shape(weight)}"
            )
        if is_concrete(weight) and not np.all(np.asarray(weight) >= 0):
            raise ValueError(f"{weight_name} must be >= 0 (weights), got {np.asarray(weight)}")
    joint = jnp.sum(jnp.asarray(w_theta, float) * jnp.asarray(theta_dot, float) ** 2, axis=-1)
    task = jnp.sum(jnp.asarray(w_x, float) * jnp.asarray(x_dot, float) ** 2, axis=-1)
    return jnp.sqrt(joint + task)


def _check_inputs(jacobian, theta_dot_d, x_dot_d, w_theta_inv, w_x_inv) -> tuple[Array, ...]:
    """Shapes, finiteness and signs of the coherence inputs; returns them as arrays."""
    J = jnp.asarray(jacobian, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"jacobian must be a matrix (m, n), got shape {J.shape}")
    m, n = J.shape
    named = {
        "jacobian": (J, (m, n)),
        "theta_dot_d": (theta_dot_d, (n,)),
        "x_dot_d": (x_dot_d, (m,)),
        "w_theta_inv": (w_theta_inv, (n,)),
        "w_x_inv": (w_x_inv, (m,)),
    }
    for name, (value, shape) in named.items():
        check_shape(name, value, shape)
        check_finite(name, value)
    for name in ("w_theta_inv", "w_x_inv"):
        value = named[name][0]
        if is_concrete(value) and not np.all(np.asarray(value) >= 0):
            raise ValueError(f"{name} must be >= 0 (inverse weights), got {np.asarray(value)}")
    return tuple(jnp.asarray(value, dtype=float) for value, _ in named.values())
