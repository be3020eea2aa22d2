"""Kinematic redundancy resolution turned into torques (Todorov, Li & Pan 2005,
sections 4.3 and 5.1): the three weighted pseudo-inverses of eqs. (55)-(56) and damped
least squares, driven by a desired hand acceleration p''*.

A kinematic method maps a desired hand velocity to joint velocities,
qd* = J_W^+ p'* (eq. 55), minimizing qd^T W qd / 2 s.t. J qd = p'*:

- "moore_penrose": W = I;
- "dynamically_consistent": W = M(q) (the kinetic energy);
- "impedance": W = I - d/dq (J(q)^T f) with f = (J^T)^+ (q0 - q), the hand force of a
  unit joint stiffness displaced from the rest posture q0 (eq. 56; Mussa-Ivaldi &
  Hogan 1991). f is held constant in the derivative: W is the joint stiffness
  I - (dJ^T/dq) f of impedance control, the force being the external quantity;
- "damped_least_squares": qd* = J^T (J J^T + lambda^2 I)^-1 p'* (not of the form 55;
  the damping lambda [m] bounds the joint velocity near singularities).

Section 5.1's recipe: p'*(dt) = J qd + dt p''*, qd*(dt) by the method, qdd* = (qd*(dt) -
qd) / dt, and tau = M qdd* + n (inverse dynamics, eq. 43). Taken literally the recipe
leaves Jdot qd uncorrected: the arm's hand acceleration is J qdd* + Jdot qd = p''* +
Jdot qd (J J_W^+ = I). The compensated recipe, p'*(dt) = J qd + dt (p''* - Jdot qd),
gives p''* exactly. Both are provided (`compensated`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ..._linalg import lu_solve, spd_solve
from ...plants.chain import Chain
from .operational_space import HandTerms, hand_terms

#: The kinematic methods by name.
METHODS = ("moore_penrose", "dynamically_consistent", "impedance", "damped_least_squares")
#: Section 5.1's look-ahead step [s].
LOOKAHEAD = 0.01
#: Damped least squares' default damping lambda [m].
DAMPING = 0.01


def impedance_weight(chain: Chain, q, rest) -> Array:
    """W(q) = I - d/dq (J(q)^T f) of eq. (56), f = (J^T)^+ (q0 - q) held fixed (module
    docstring); q, rest (n,) [rad]."""
    J = chain.output_jacobian(q)
    force = spd_solve(J @ J.T, J @ (rest - q))  # (J^T)^+ (q0 - q), J of full rank
    return jnp.eye(chain.nq) - chain.output_force_jacobian(q, force)


def kinematic_weight(chain: Chain, q, method: str, rest=None) -> Array:
    """W(q) (n, n) of eq. (55) for a weighted method of METHODS (rest: q0 of
    "impedance", zeros by default)."""
    if method == "moore_penrose":
        return jnp.eye(chain.nq)
    if method == "dynamically_consistent":
        return chain.mass_matrix(q)
    if method == "impedance":
        return impedance_weight(chain, q, jnp.zeros(chain.nq) if rest is None else rest)
    raise ValueError(f"{method!r} is not a weighted method of eq. (55); one of {METHODS[:3]}")


def joint_velocity(
    chain: Chain, q, hand_velocity, method: str, *, rest=None, damping=DAMPING, terms=None
):
    """qd* (n,) [rad/s] for the desired hand velocity (m,) [m/s]: J_W^+ p'* (eq. 55) by
    solves (Cholesky for the positive definite weights; pivoted LU for the impedance
    weight, symmetric but indefinite in general), or damped least squares (terms: `hand_terms`
    if at hand). Pure JAX solves (`reachkit._linalg`), so it vmaps without LAPACK."""
    J = chain.output_jacobian(q) if terms is None else terms.J
    if method == "damped_least_squares":
        gram = J @ J.T + damping**2 * jnp.eye(J.shape[0])
        return J.T @ spd_solve(gram, hand_velocity)
    if method == "moore_penrose":
        return J.T @ spd_solve(J @ J.T, hand_velocity)
    if method == "dynamically_consistent":
        w_inv_jt = spd_solve(chain.mass_matrix(q) if terms is None else terms.M, J.T)
        return w_inv_jt @ spd_solve(J @ w_inv_jt, hand_velocity)
    w_inv_jt = lu_solve(kinematic_weight(chain, q, method, rest), J.T)
    return w_inv_jt @ lu_solve(J @ w_inv_jt, hand_velocity)


def kinematic_torque(
    chain: Chain,
    q,
    qd,
    pdd,
    method: str,
    *,
    dt: float = LOOKAHEAD,
    compensated: bool = True,
    rest=None,
    damping: float = DAMPING,
    terms: HandTerms | None = None,
) -> Array:
    """Section 5.1's torque tau (n,) [N m] for the desired hand acceleration pdd (m,)
    [m/s^2] by a kinematic method (module docstring), looking dt [s] ahead; literal
    (compensated False) or with Jdot qd corrected. The inverse dynamics of eq. (43),
    M qdd* + n (terms: `hand_terms` if at hand)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    terms = hand_terms(chain, q, qd) if terms is None else terms
    correction = terms.jdot_qd if compensated else 0.0
    ahead = terms.J @ qd + dt * (pdd - correction)
    velocity = joint_velocity(chain, q, ahead, method, rest=rest, damping=damping, terms=terms)
    return terms.M @ ((velocity - qd) / dt) + terms.bias
