"""Parameter-invariant motion primitives (Nori & Frezza 2005, section 5.3, Prop. 7,
Note 8; proof in Appendix E, eqs. (64)-(65)).

The dynamics of a chain are linear in its inertial parameters: M, C and N of eq. (1)
are sums sum_i Psi_i M^i(q), sum_i Psi_i C^i(q, qd), sum_j psi_j N^j(q, qd) (+ N^0)
of parameter-free terms (eq. (64)); reachkit's `Chain.regressor` is that structure,
inverse_dynamics(q, qd, qdd) = Y(q, qd, qdd) p. When the geometry changes too (a
growing arm: link lengths and centres of mass), Psi and psi collect the products of
masses with lengths (Appendix E), and the dynamics of a family of chains still lie in
a finite-dimensional affine space. Take H chains p^h ("vertices") whose dynamics span
that space. If the dynamics of a chain p are the affine combination

    M_p = sum_h mu_h M_h,  C_p qd = sum_h mu_h C_h qd,  N_p = sum_h mu_h N_h,
    sum_h mu_h = 1,

then the linearizing torque (28) of chain p, M_p v + C_p qd + N_p with
v = sum_k lambda_k phi^k, is

    u = sum_{k,h} lambda_k(x_f) mu_h(p) Phi^{k,h}(x0, x, t),                    (32)
    Phi^{k,h} = M_h(q) phi^k(x0, x, t) + C_h(q, qd) qd + N_h(q, qd)
              = Y_h(q, qd, phi^k) p^h,

using that the lambda_k and the mu_h each sum to one. Each Phi^{k,h} is a motion
primitive of vertex h (it drives chain p^h to x_f^k, section 5.1); the K H primitives
never change, and a chain of the family is driven along the same joint trajectories
as every other by recomputing only its combinators mu(p) (Note 8).

The coordinates in which the family's dynamics are affine are computed here, for any
family, as the chain's inverse dynamics Y(q_s, qd_s, qdd_s) p at a fixed set of random
design states s (`dynamics_coordinates`): two chains whose coordinates agree at enough
generic states have the same dynamics, because the dynamics of the chains at hand span
a space of finite dimension (3 for the planar 2-link arm, eq. (64)). mu(p) is then the
solution of [theta^1 ... theta^H; 1 ... 1] mu = [theta(p); 1], eq. (19) in these
coordinates (`affine_combinators`), and a chain outside the vertices' affine span is
refused.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ...plants import AbstractMechanicalPlant, plant_name
from ...task import Task
from ..optimal.lq import AbstractFixedFinalState
from .chain_primitives import AbstractPrimitiveController, ChainPrimitives, ChainPrimitivesState
from .combinators import affine_combinators, affine_dimension
from .primitive_set import ConstantGain, TerminalGain


class DesignStates(eqx.Module):
    """The states (q, qd, qdd), each (S, m), at which `dynamics_coordinates` samples
    the inverse dynamics."""

    q: Array
    qd: Array
    qdd: Array


def design_states(nq: int, samples: int = 24, seed: int = 0) -> DesignStates:
    """`samples` random states of an nq-joint chain: q uniform in [-pi, pi], qd and
    qdd standard normal (rad, rad/s, rad/s^2). S nq must exceed the dimension of the
    family's dynamics (3 for the planar 2-link arm, O(m^3) in general, Appendix E)."""
    if samples * nq < 2:
        raise ValueError(f"need samples * nq >= 2 design values, got {samples} x {nq}")
    rng = np.random.default_rng(seed)
    return DesignStates(
        jnp.asarray(rng.uniform(-np.pi, np.pi, (samples, nq))),
        jnp.asarray(rng.normal(size=(samples, nq))),
        jnp.asarray(rng.normal(size=(samples, nq))),
    )


@eqx.filter_jit
def dynamics_coordinates(chain: AbstractMechanicalPlant, design: DesignStates) -> Array:
    """theta = [Y(q_s, qd_s, qdd_s) p]_s, the inverse dynamics at the design states,
    (S m,) [N m]: coordinates in which M, C qd and N are linear (eq. (64))."""
    p = chain.inertial_parameters()
    return jax.vmap(lambda q, qd, qdd: chain.regressor(q, qd, qdd) @ p)(
        design.q, design.qd, design.qdd
    ).ravel()


def spanning_vertices(coordinates) -> list[int]:
    """Indices of H rows of `coordinates` (N, D) that affinely span all of them, H the
    family's affine dimension + 1 (H of Prop. 7; the dimension is rank [theta; 1] - 1
    by reachkit's one rank test, `affine_dimension`): the farthest pair first, then
    repeatedly the row farthest from the affine hull of those chosen."""
    theta = np.asarray(coordinates, dtype=float)
    if theta.ndim != 2 or theta.shape[0] < 2:
        raise ValueError(f"need coordinates of at least 2 chains (N, D), got {theta.shape}")
    dimension = affine_dimension(theta)
    if dimension == 0:
        raise ValueError("all the chains have the same dynamics: one vertex, no family")
    distances = np.linalg.norm(theta[:, None] - theta[None], axis=-1)
    chosen = [int(i) for i in np.unravel_index(np.argmax(distances), distances.shape)]
    while len(chosen) <= dimension:
        basis = theta[chosen[1:]] - theta[chosen[0]]
        offsets = theta - theta[chosen[0]]
        projection = np.linalg.lstsq(basis.T, offsets.T, rcond=None)[0].T @ basis
        chosen.append(int(np.argmax(np.linalg.norm(offsets - projection, axis=-1))))
    return chosen


class ParameterInvariantPrimitives(AbstractPrimitiveController):
    """The K H primitives Phi^{k,h} of Prop. 7 and the combinators lambda_k(x_f),
    mu_h(p) of eq. (32), as a controller of the chain whose combinators mu it holds.

    Parameters
    ----------
    vertices: the H chains p^h (same joints), whose dynamics affinely span those of
        the family; `spanning_vertices` picks them from candidates.
    T, convergence_points, problem, feedback: the linear primitives phi^k on the
        double integrator (29), as for `ChainPrimitives` (default: minimum energy,
        the 2 m + 1 basis points, no feedback beyond the linearization).
    design: the states of `dynamics_coordinates` (default `design_states(m)`).

    The controller starts with the combinators mu of vertex 1 (mu = e_1); use
    `for_chain(chain)` for the combinators of another chain of the family: only mu
    changes, the primitives do not (Note 8). Tasks as for `ChainPrimitives`, target
    jumps included (re-planned from the current state at each switch).

    Raises
    ------
    ValueError: fewer than 2 vertices, vertices with different joints, vertices
        whose dynamics are affinely dependent, and the errors of `ChainPrimitives`.
    """

    linear: ChainPrimitives
    vertices: tuple[AbstractMechanicalPlant, ...]
    design: DesignStates
    vertex_coordinates: Array
    mu: Array

    def __init__(
        self,
        vertices: Sequence[AbstractMechanicalPlant],
        T=None,
        *,
        convergence_points=None,
        problem: AbstractFixedFinalState | None = None,
        feedback: Array | ConstantGain | TerminalGain | None = None,
        design: DesignStates | None = None,
    ):
        vertices = tuple(vertices)
        if len(vertices) < 2 or not all(isinstance(v, AbstractMechanicalPlant) for v in vertices):
            raise ValueError(
                f"need at least 2 vertex mechanical plants, got {len(vertices)} vertices"
            )
        joints = {(getattr(v, "joint_types", type(v).__name__), v.nq) for v in vertices}
        if len(joints) != 1:
            raise ValueError(f"the vertices must have the same joints, got {sorted(joints)}")
        self.linear = ChainPrimitives(
            vertices[0],
            T,
            convergence_points=convergence_points,
            problem=problem,
            feedback=feedback,
        )
        self.vertices = vertices
        self.design = design_states(vertices[0].nq) if design is None else design
        theta = jnp.stack([dynamics_coordinates(v, self.design) for v in vertices])
        if affine_dimension(theta) != len(vertices) - 1:
            raise ValueError(
                "the vertices' dynamics are affinely dependent: some vertex is an affine "
                "combination of the others, so the combinators mu are not unique; pick "
                "affinely independent vertices (spanning_vertices)"
            )
        self.vertex_coordinates = theta
        self.mu = jnp.eye(len(vertices))[0]

    def parameter_combinators(self, chain: AbstractMechanicalPlant) -> np.ndarray:
        """mu(p) (H,), sum 1, with sum_h mu_h theta^h = theta(p) (Prop. 7, eq. (65)).

        mu is the least-squares solution of eq. (19) in the coordinates theta
        (`affine_combinators`, exact for a chain of the family). Raises ValueError
        when the chain's dynamics are not an affine combination of the vertices'
        (theta(p) raises the rank of [theta^1 ... theta^H; 1 ... 1] by reachkit's one
        rank test): its parameters lie outside the family the vertices span.
        """
        theta = np.asarray(dynamics_coordinates(chain, self.design))
        vertices = np.asarray(self.vertex_coordinates)
        H = len(self.vertices)
        mu = np.asarray(affine_combinators(vertices, theta))
        if affine_dimension(np.vstack([vertices, theta])) > H - 1:
            residual = np.linalg.norm(mu @ vertices - theta) / np.linalg.norm(theta)
            raise ValueError(
                f"the dynamics of {plant_name(chain)} are not an affine combination of the "
                f"{H} vertices' dynamics (relative residual {residual:.2e}; with them the "
                f"vertices span {H} dimensions, not {H - 1}): its parameters lie outside "
                "the family the vertices span"
            )
        return mu

    def for_chain(self, chain: AbstractMechanicalPlant) -> ParameterInvariantPrimitives:
        """The same primitives with the combinators mu(p) of `chain` (Note 8)."""
        mu = jnp.asarray(self.parameter_combinators(chain))
        return eqx.tree_at(lambda c: c.mu, self, mu)

    @property
    def T(self) -> Array:
        """The movement time of the primitives (s)."""
        return self.linear.T

    def combinators(self, target: Array) -> Array:
        """lambda (K,) of x_f (2 m,) or q_f (m,), eqs. (15), (19)."""
        return self.linear.combinators(target)

    def primitives(self, x0: Array, x: Array, t: Array) -> Array:
        """Phi^{k,h}(x0, x, t) = M_h(q) phi^k + C_h qd + N_h, (K, H, m) [N m]."""
        m = self.linear.model.nq
        q, qd = x[:m], x[m:]
        phi = self.linear.linear_primitives(x0, x, t)

        def vertex(chain):
            return jax.vmap(lambda v: chain.inverse_dynamics(q, qd, v))(phi)

        return jnp.stack([vertex(chain) for chain in self.vertices], axis=1)

    def control(self, x0: Array, x: Array, t: Array, target: Array) -> Array:
        """u = sum_{k,h} lambda_k(x_f) mu_h Phi^{k,h}(x0, x, t) (m,), eq. (32)."""
        return self.combinators(target) @ self._weighted(x0, x, t)

    def _weighted(self, x0: Array, x: Array, t: Array) -> Array:
        """sum_h mu_h Phi^{k,h} (K, m)."""
        return jnp.einsum("h,khm->km", self.mu, self.primitives(x0, x, t))

    def validate(self, x0: Array, task: Task) -> None:
        self.linear.validate(x0, task)

    def plan(self, task: Task, segment: Array, t0: Array, x: Array) -> ChainPrimitivesState:
        """The plan of `ChainPrimitives.plan`: the combinators lambda do not depend on the
        chain, so target jumps re-plan as for section 5.1's primitives."""
        return self.linear.plan(task, segment, t0, x)

    def planned_control(self, state: ChainPrimitivesState, x: Array, t: Array) -> Array:
        """u = sum_{k,h} lambda_k mu_h Phi^{k,h}(x0, x, t - t0) (m,) [N m], eq. (32)."""
        return state.combinators @ self._weighted(state.x0, x, t - state.t0)
