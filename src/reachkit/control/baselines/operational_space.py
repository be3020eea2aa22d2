"""Torques for a desired end-effector acceleration p''* of a redundant arm, by the
dynamic methods Todorov, Li & Pan (2005) compare in section 4.2 and Fig. 4.

With M(q) the inertia, n(q, qd) the bias forces (`Chain.bias`: Coriolis, centripetal,
gravity; eq. 43), J the hand Jacobian and Jdot qd its velocity product:

- the operational space formulation (Khatib 1987; eqs. 44-45):
  tau = J^T Lambda (p''* - Jdot qd) + n, Lambda = (J M^-1 J^T)^-1;
- the hierarchical controller with y = [p; p'], point-mass high-level dynamics and
  R = I (eq. 53): tau = (J M^-1)^+ (p''* - Jdot qd + J M^-1 n), the form
  `reachkit.control.hierarchical.HierarchicalLowLevel` computes for any plant;
  eq. (54) rewrites both with weighted pseudo-inverses, OS = M J_M^+ (p''* - Jdot qd)
  + n and hierarchical = M J_{M^2}^+ (p''* - Jdot qd) + (J M^-1)^+ (J M^-1) n (the
  seed prints J qd for Jdot qd in the second line).

Both give the arm the hand acceleration p''* exactly (J qdd + Jdot qd = p''*); OS
cancels n entirely, the hierarchical law only its part acting on the hand.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from ..._linalg import spd_solve
from ...plants.chain import Chain
from ..hierarchical.redundancy import weighted_pseudo_inverse


class HandTerms(NamedTuple):
    """The dynamics a hand-acceleration method needs at (q, qd): J (m, n), M (n, n),
    Jdot qd (m,), the bias n(q, qd) (n,) (eq. 43)."""

    J: Array
    M: Array
    jdot_qd: Array
    bias: Array


def hand_terms(chain: Chain, q, qd) -> HandTerms:
    """`HandTerms` of `chain` at q, qd (n,): computed once where several methods (or the
    forward dynamics of their torques, `hand_acceleration`) share them."""
    return HandTerms(
        chain.output_jacobian(q),
        chain.mass_matrix(q),
        chain.output_jdot_qdot(q, qd),
        chain.bias(q, qd),
    )


def hand_acceleration(terms: HandTerms, tau) -> Array:
    """p'' = J M^-1 (tau - n) + Jdot qd (m,) [m/s^2] of the arm under tau (n,) (or a stack
    (k, n) -> (k, m)): the forward dynamics of eq. (43) seen at the hand."""
    qdd = spd_solve(terms.M, (jnp.atleast_2d(tau) - terms.bias).T).T
    return (qdd @ terms.J.T + terms.jdot_qd).reshape(jnp.shape(tau)[:-1] + (-1,))


def operational_space_torque(chain: Chain, q, qd, pdd, terms: HandTerms | None = None) -> Array:
    """Eq. (45): tau (n,) [N m] = J^T Lambda (p''* - Jdot qd) + n for the desired hand
    acceleration pdd (m,) [m/s^2] at q, qd (n,) (terms: `hand_terms` if at hand)."""
    J, M, jdot_qd, bias = hand_terms(chain, q, qd) if terms is None else terms
    m_inv_jt = spd_solve(M, J.T)
    force = spd_solve(J @ m_inv_jt, pdd - jdot_qd)  # Lambda (p''* - Jdot qd)
    return J.T @ force + bias


def hierarchical_torque(chain: Chain, q, qd, pdd, terms: HandTerms | None = None) -> Array:
    """Eq. (53): tau (n,) [N m] = (J M^-1)^+ (p''* - Jdot qd + J M^-1 n) for the desired
    hand acceleration pdd (m,) [m/s^2]: the hierarchical low level of y = [p; p'] with
    point-mass dynamics (eq. 51) and R = I (terms: `hand_terms` if at hand)."""
    J, M, jdot_qd, bias = hand_terms(chain, q, qd) if terms is None else terms
    jm = spd_solve(M, J.T).T  # J M^-1 (M symmetric)
    return jm.T @ spd_solve(jm @ jm.T, pdd - jdot_qd + jm @ bias)  # (J M^-1)^+ (...)


def eq54_forms(chain: Chain, q, qd, pdd) -> tuple[Array, Array]:
    """Eq. (54)'s weighted-pseudo-inverse forms (operational space, hierarchical) of the
    two torques, to check the identities (J M^-1)^+ = M J_{M^2}^+ and J^T Lambda =
    M J_M^+ against eqs. (45) and (53)."""
    J, M, jdot_qd, bias = hand_terms(chain, q, qd)
    jm = spd_solve(M, J.T).T
    accel = pdd - jdot_qd
    os_form = M @ weighted_pseudo_inverse(J, M) @ accel + bias
    hierarchical = M @ weighted_pseudo_inverse(J, M @ M) @ accel
    hierarchical = hierarchical + weighted_pseudo_inverse(jm, jnp.eye(chain.nq)) @ (jm @ bias)
    return os_form, hierarchical
