"""Linear plants x' = A x + B u and the kinematic plant q' = u."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._validate import check_finite, check_shape
from ._plant import AbstractPlant, control_bounds
from .chain import Chain


class LinearPlant(AbstractPlant):
    """x' = A x + B u with output y = C x.

    Parameters
    ----------
    A: (nx, nx) state matrix.
    B: (nx, nu) input matrix.
    C: (ny, nx) output matrix (default: the identity, y = x).
    n_position: number of leading states that are positions, for the
        semi-implicit Euler integrator (0: no such structure).
    u_min, u_max: control bounds, scalars or (nu,) (unbounded).
    name: a label.
    """

    A: Array
    B: Array
    C: Array
    u_min: Array
    u_max: Array
    position_states: int = eqx.field(static=True)
    name: str = eqx.field(static=True)

    def __init__(
        self,
        A,
        B,
        C=None,
        *,
        n_position: int = 0,
        u_min=None,
        u_max=None,
        name: str = "linear plant",
    ):
        A = jnp.asarray(A, jnp.float64)
        B = jnp.asarray(B, jnp.float64)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be a square matrix (nx, nx), got shape {A.shape}")
        nx = A.shape[0]
        if B.ndim == 1:
            B = B[:, None]
        check_shape("B", B, (nx, None))
        C = jnp.eye(nx) if C is None else jnp.atleast_2d(jnp.asarray(C, jnp.float64))
        check_shape("C", C, (None, nx))
        for label, value in (("A", A), ("B", B), ("C", C)):
            check_finite(label, value)
        if not 0 <= n_position <= nx // 2:
            raise ValueError(f"n_position must be in [0, {nx // 2}], got {n_position}")
        self.A, self.B, self.C = A, B, C
        self.u_min, self.u_max = control_bounds(B.shape[1], u_min, u_max)
        self.position_states = int(n_position)
        self.name = name

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @property
    def ny(self) -> int:
        return self.C.shape[0]

    @property
    def n_position(self) -> int:
        return self.position_states

    def drift(self, x: Array) -> Array:
        return self.A @ x

    def control_matrix(self, x: Array) -> Array:
        return self.B

    def output(self, x: Array) -> Array:
        return self.C @ x


def double_integrator(dim: int = 1) -> LinearPlant:
    """The double integrator qdd = u in `dim` dimensions, x = [q, qd], y = q.

    This is the feedback-linearized chain of Nori-Frezza eq. (29).
    """
    if not isinstance(dim, int | np.integer) or dim < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}")
    zero, eye = np.zeros((dim, dim)), np.eye(dim)
    A = np.block([[zero, eye], [zero, zero]])
    B = np.vstack([zero, eye])
    C = np.hstack([eye, zero])
    return LinearPlant(A, B, C, n_position=dim, name=f"double integrator ({dim}-D)")


class KinematicPlant(AbstractPlant):
    """q' = u for a chain: the control is the joint velocity [rad/s].

    For controllers that command joint velocities (resolved-rate methods,
    Hersch-Billard); the output is the chain's end-effector position.
    """

    chain: Chain

    @property
    def nx(self) -> int:
        return self.chain.nq

    @property
    def nu(self) -> int:
        return self.chain.nq

    @property
    def ny(self) -> int:
        return self.chain.ny

    @property
    def u_min(self) -> Array:
        """Joint velocities are unbounded, (nq,)."""
        return jnp.full(self.chain.nq, -jnp.inf)

    @property
    def u_max(self) -> Array:
        return jnp.full(self.chain.nq, jnp.inf)

    def output_reach(self) -> float:
        return self.chain.output_reach()

    def drift(self, x: Array) -> Array:
        return jnp.zeros_like(x)

    def control_matrix(self, x: Array) -> Array:
        return jnp.eye(self.chain.nq)

    def dynamics(self, x: Array, u: Array) -> Array:
        return u

    def output(self, x: Array) -> Array:
        return self.chain.fk(x)[jnp.asarray(self.chain.task_axes)]
