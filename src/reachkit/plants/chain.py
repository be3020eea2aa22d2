"""Serial kinematic chains of revolute and prismatic joints in 3-D, in JAX.

Conventions follow Pinocchio, so that a chain and a Pinocchio model of the same
robot agree term by term:

* joint i's frame is its parent's frame (joint i-1 after its motion; the base for
  i = 0) times the fixed *placement* (R_i, p_i) times the joint motion: a rotation
  of q_i about the unit `axis` (revolute) or a translation q_i along it
  (prismatic);
* link i is rigidly attached to joint i's frame; its inertia is given there by
  its mass, its centre of mass and its inertia tensor about the centre of mass;
* the end effector is a fixed frame (the *tip*) placed in the last joint's frame;
* the 6-D Jacobian is ordered [linear; angular] in world-aligned axes at the tip
  (Pinocchio's LOCAL_WORLD_ALIGNED).

The algorithms work with spatial vectors [angular; linear] expressed in world
coordinates at the world origin. In that frame the joint motion subspaces S_i
are columns of the Jacobian, link velocities are cumulative sums of S_k qd_k,
and composite inertias are reverse cumulative sums: RNEA is O(n) and CRBA is
O(n^2), with a single `lax.scan` (forward kinematics) and otherwise vectorised
array operations (Featherstone, *Rigid Body Dynamics Algorithms*, 2008,
ch. 5-6).

All quantities are SI: metres, radians, kilograms, newtons, newton metres.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array, lax

from .._validate import (
    check_finite,
    check_limits,
    check_positive,
    check_shape,
    check_symmetric_positive_definite,
    is_concrete,
)
from ._mechanical import AbstractMechanicalPlant
from ._plant import control_bounds, join_state, split_state

JOINT_TYPES = ("revolute", "prismatic")
N_LINK_PARAMETERS = 10  # m, m c (3), rotational inertia at the joint frame origin (6)


def skew(v: Array) -> Array:
    """The matrix [v]x with [v]x w = v x w."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = jnp.zeros_like(x)
    return jnp.stack(
        [
            jnp.stack([zero, -z, y], -1),
            jnp.stack([z, zero, -x], -1),
            jnp.stack([-y, x, zero], -1),
        ],
        -2,
    )


def axis_rotation(axis: Array, angle: Array) -> Array:
    """Rotation by `angle` about the unit `axis` (Rodrigues' formula)."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


def _cross_motion(v: Array, m: Array) -> Array:
    """Spatial cross product v x m of motion vectors [angular; linear]."""
    w, vl = v[..., :3], v[..., 3:]
    mw, ml = m[..., :3], m[..., 3:]
    return jnp.concatenate([jnp.cross(w, mw), jnp.cross(w, ml) + jnp.cross(vl, mw)], -1)


def _cross_force(v: Array, f: Array) -> Array:
    """Spatial cross product v x* f of a motion and a force [angular; linear]."""
    w, vl = v[..., :3], v[..., 3:]
    n, fl = f[..., :3], f[..., 3:]
    return jnp.concatenate([jnp.cross(w, n) + jnp.cross(vl, fl), jnp.cross(w, fl)], -1)


def _inertia_vector(matrix: Array) -> Array:
    """(xx, xy, yy, xz, yz, zz) of symmetric 3x3 matrices, Pinocchio's ordering."""
    return jnp.stack(
        [
            matrix[..., 0, 0],
            matrix[..., 0, 1],
            matrix[..., 1, 1],
            matrix[..., 0, 2],
            matrix[..., 1, 2],
            matrix[..., 2, 2],
        ],
        -1,
    )


def _inertia_matrix(vector: Array) -> Array:
    """Inverse of `_inertia_vector`."""
    xx, xy, yy, xz, yz, zz = (vector[..., k] for k in range(6))
    return jnp.stack(
        [jnp.stack([xx, xy, xz], -1), jnp.stack([xy, yy, yz], -1), jnp.stack([xz, yz, zz], -1)],
        -2,
    )


def link_parameters(masses: Array, coms: Array, inertias: Array) -> Array:
    """Inertial parameters of each link, shape (n, 10).

    [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz], with I the
    rotational inertia about the joint frame's origin,
    I = I_c + m [c]x^T [c]x. This is Pinocchio's `Inertia.toDynamicParameters`
    and the vector in which inverse dynamics is linear (Nori-Frezza eq. 64).
    """
    sc = skew(coms)
    origin_inertia = inertias + masses[:, None, None] * jnp.swapaxes(sc, -1, -2) @ sc
    return jnp.concatenate(
        [masses[:, None], masses[:, None] * coms, _inertia_vector(origin_inertia)], -1
    )


class SpatialInertia(eqx.Module):
    """Rigid-body inertias at the world origin in world axes, one per link: mass m,
    first moment h = m c and rotational inertia I about the origin. This is
    Featherstone's 6x6 [[I, [h]x], [[h]x^T, m 1]] without forming it (half the
    work under vmap).
    """

    mass: Array
    moment: Array
    rotational: Array

    def apply(self, motion: Array) -> Array:
        """The momentum (a force [angular; linear]) of motions [angular; linear], (n, 6)."""
        w, v = motion[..., :3], motion[..., 3:]
        angular = jnp.einsum("nij,nj->ni", self.rotational, w) + jnp.cross(self.moment, v)
        return jnp.concatenate([angular, self.mass[:, None] * v - jnp.cross(self.moment, w)], -1)

    def subtree_sums(self) -> SpatialInertia:
        """Composite inertias: entry i is the sum over links i..n-1."""
        return jax.tree.map(lambda x: jnp.cumsum(x[::-1], 0)[::-1], self)


def _world_inertias(rotations: Array, positions: Array, params: Array) -> SpatialInertia:
    """Link inertias at the world origin from their parameters, linear in `params`
    (so the dynamics regressor is exact)."""
    m = params[:, 0]
    h = jnp.einsum("nij,nj->ni", rotations, params[:, 1:4])
    i_joint = rotations @ _inertia_matrix(params[:, 4:]) @ jnp.swapaxes(rotations, -1, -2)
    # From the joint origin p to the world origin (parallel axes, written with h):
    # I_O = I_p + (m |p|^2 + 2 p.h) 1 - m p p^T - h p^T - p h^T.
    p = positions
    scalar = m * jnp.sum(p * p, -1) + 2 * jnp.sum(p * h, -1)
    outer = (m[:, None] * p)[:, :, None] * p[:, None, :]
    outer = outer + h[:, :, None] * p[:, None, :] + p[:, :, None] * h[:, None, :]
    rotational = i_joint + scalar[:, None, None] * jnp.eye(3) - outer
    return SpatialInertia(m, m[:, None] * p + h, rotational)


def _newton_euler(
    s: Array, inertia: SpatialInertia, qd: Array, qdd: Array, gravity: Array
) -> Array:
    """RNEA in world coordinates: link velocities and accelerations are cumulative sums
    over the joints, the joint torques projections of the subtrees' forces."""
    joint_velocity = s * qd[:, None]
    v = jnp.cumsum(joint_velocity, 0)
    a0 = jnp.concatenate([jnp.zeros(3), -gravity])
    a = a0 + jnp.cumsum(s * qdd[:, None] + _cross_motion(v, joint_velocity), 0)
    f = inertia.apply(a) + _cross_force(v, inertia.apply(v))
    subtree_force = jnp.cumsum(f[::-1], 0)[::-1]
    return jnp.sum(s * subtree_force, -1)


def _composite_rigid_body(s: Array, inertia: SpatialInertia) -> Array:
    """CRBA: M_ij = S_i . Ic_max(i,j) S_j, Ic_j the composite inertia of links j..n."""
    forces = inertia.subtree_sums().apply(s)
    upper = jnp.triu(s @ forces.T)
    return upper + jnp.triu(upper, 1).T


UNROLLED_CHOLESKY_MAX = 12  # above this size, LAPACK's factorization is used


def solve_positive_definite(matrix: Array, rhs: Array) -> Array:
    """x = matrix^-1 rhs for a symmetric positive definite (n, n) matrix, by Cholesky.

    Up to n = 12 the factorization is written out entry by entry: under `vmap`
    XLA fuses it across the batch, about four times faster than batched LAPACK
    calls on small matrices. A matrix that is not positive definite gives NaN.
    """
    n = matrix.shape[-1]
    if n > UNROLLED_CHOLESKY_MAX:
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(matrix), rhs)
    factor = [[None] * n for _ in range(n)]
    for j in range(n):
        diagonal = matrix[j, j] - sum(factor[j][k] ** 2 for k in range(j))
        factor[j][j] = jnp.sqrt(diagonal)
        for i in range(j + 1, n):
            off = matrix[i, j] - sum(factor[i][k] * factor[j][k] for k in range(j))
            factor[i][j] = off / factor[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (rhs[i] - sum(factor[i][k] * y[k] for k in range(i))) / factor[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(factor[k][i] * x[k] for k in range(i + 1, n))) / factor[i][i]
    return jnp.stack(x)


class Chain(AbstractMechanicalPlant):
    """A serial chain of n revolute or prismatic joints, x = [q, qd], u = tau.

    Dynamics: M(q) qdd + C(q, qd) qd + g(q) + F qd = tau, with F the diagonal
    viscous joint friction.

    Parameters (main)
    -----------------
    joint_types: "revolute" or "prismatic" for each joint.
    axes: (n, 3) unit joint axes, each in its joint's frame.
    placement_rotations, placement_translations: (n, 3, 3) and (n, 3), the fixed
        placement of joint i's frame in its parent's frame [m].
    masses: (n,) link masses [kg]. A link may be massless (mass 0 and zero
        inertia), as the intermediate links of a spherical shoulder are.
    coms: (n, 3) centres of mass in the joint frames [m].
    inertias: (n, 3, 3) inertia tensors about the centres of mass [kg m^2],
        positive definite for every link with mass.

    Parameters (other)
    ------------------
    tip_rotation, tip_translation: placement of the end effector in the last
        joint's frame (identity, zero).
    gravity_vector: (3,) gravitational acceleration in the base frame [m/s^2]
        (default (0, 0, -9.81), as in Pinocchio).
    friction: (n,) viscous joint friction [N m s / rad or N s / m] (zero).
    lower, upper: (n,) joint limits (unbounded).
    u_min, u_max: torque bounds [N m or N], scalars or (n,) (unbounded).
    task_axes: which end-effector coordinates form the task output y (all three;
        planar chains use (0, 1)).
    name: a label.
    """

    axes: Array
    placement_rotations: Array
    placement_translations: Array
    masses: Array
    coms: Array
    inertias: Array
    tip_rotation: Array
    tip_translation: Array
    gravity_vector: Array
    friction: Array
    lower: Array
    upper: Array
    u_min: Array
    u_max: Array
    joint_types: tuple[str, ...] = eqx.field(static=True)
    task_axes: tuple[int, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True)

    def __init__(
        self,
        joint_types,
        axes,
        placement_rotations,
        placement_translations,
        masses,
        coms,
        inertias,
        *,
        tip_rotation=None,
        tip_translation=None,
        gravity_vector=(0.0, 0.0, -9.81),
        friction=None,
        lower=None,
        upper=None,
        u_min=None,
        u_max=None,
        task_axes=(0, 1, 2),
        name="chain",
    ):
        joint_types = tuple(str(t) for t in joint_types)
        unknown = [t for t in joint_types if t not in JOINT_TYPES]
        if unknown:
            raise ValueError(f"joint types must be one of {JOINT_TYPES}, got {unknown}")
        n = len(joint_types)
        if n == 0:
            raise ValueError("a chain needs at least one joint")
        task_axes = tuple(int(a) for a in task_axes)
        if not task_axes or any(a not in (0, 1, 2) for a in task_axes):
            raise ValueError(f"task_axes must be a non-empty subset of (0, 1, 2), got {task_axes}")
        f64 = jnp.float64
        self.joint_types = joint_types
        self.task_axes = task_axes
        self.name = str(name)
        self.axes = jnp.asarray(axes, f64)
        self.placement_rotations = jnp.asarray(placement_rotations, f64)
        self.placement_translations = jnp.asarray(placement_translations, f64)
        self.masses = jnp.asarray(masses, f64)
        self.coms = jnp.asarray(coms, f64)
        self.inertias = jnp.asarray(inertias, f64)
        self.tip_rotation = jnp.eye(3) if tip_rotation is None else jnp.asarray(tip_rotation, f64)
        self.tip_translation = (
            jnp.zeros(3) if tip_translation is None else jnp.asarray(tip_translation, f64)
        )
        self.gravity_vector = jnp.asarray(gravity_vector, f64)
        self.friction = jnp.zeros(n) if friction is None else jnp.asarray(friction, f64)
        self.lower = jnp.full(n, -jnp.inf) if lower is None else jnp.asarray(lower, f64)
        self.upper = jnp.full(n, jnp.inf) if upper is None else jnp.asarray(upper, f64)
        self.u_min, self.u_max = control_bounds(n, u_min, u_max)
        self._validate()

    def _validate(self) -> None:
        n = self.nq
        shapes = {
            "axes": (n, 3),
            "placement_rotations": (n, 3, 3),
            "placement_translations": (n, 3),
            "masses": (n,),
            "coms": (n, 3),
            "inertias": (n, 3, 3),
            "tip_rotation": (3, 3),
            "tip_translation": (3,),
            "gravity_vector": (3,),
            "friction": (n,),
            "lower": (n,),
            "upper": (n,),
        }
        for field_name, shape in shapes.items():
            check_shape(field_name, getattr(self, field_name), shape)
            if field_name not in ("lower", "upper"):
                check_finite(field_name, getattr(self, field_name))
        if not is_concrete(self.axes, self.masses, self.inertias, self.placement_rotations):
            return
        norms = np.linalg.norm(np.asarray(self.axes), axis=-1)
        if not np.allclose(norms, 1.0, atol=1e-9):
            raise ValueError(f"joint axes must be unit vectors; their norms are {norms.tolist()}")
        for field_name in ("placement_rotations", "tip_rotation"):
            r = np.asarray(getattr(self, field_name)).reshape(-1, 3, 3)
            err = np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max()
            if err > 1e-9 or np.any(np.linalg.det(r) < 0):
                raise ValueError(f"{field_name} must be rotation matrices (error {err:.2e})")
        masses = np.asarray(self.masses)
        inertias = np.asarray(self.inertias)
        if np.any(masses < 0) or masses.sum() <= 0:
            raise ValueError(f"link masses must be non-negative with a positive sum, got {masses}")
        massless = masses == 0
        if np.any(np.abs(inertias[massless]) > 0):
            raise ValueError(
                f"links {np.flatnonzero(massless).tolist()} have zero mass but non-zero inertia; "
                "a link is either massless (mass 0, inertia 0) or has positive mass"
            )
        check_symmetric_positive_definite("inertias", inertias[~massless])
        carried = np.cumsum(masses[::-1])[::-1]
        if np.any(carried <= 0):
            raise ValueError(
                f"joints {np.flatnonzero(carried <= 0).tolist()} move no mass (every link "
                "from them to the tip is massless): the mass matrix would be singular"
            )
        if np.any(np.isnan(np.asarray(self.lower))) or np.any(np.isnan(np.asarray(self.upper))):
            raise ValueError("joint limits must not be NaN")
        check_limits(self.lower, self.upper)
        if np.any(np.asarray(self.friction) < 0):
            raise ValueError(f"friction must be non-negative, got {np.asarray(self.friction)}")

    # ----------------------------------------------------------- dimensions
    @property
    def nq(self) -> int:
        return len(self.joint_types)

    @property
    def ny(self) -> int:
        return len(self.task_axes)

    @property
    def _revolute(self) -> np.ndarray:
        return np.array([t == "revolute" for t in self.joint_types], dtype=float)

    def output_reach(self) -> float:
        """Upper bound of the end effector's distance from the base origin [m].

        The sum of the joint and tip offsets, plus the largest extension of each
        prismatic joint (infinite when unbounded). Necessary, not sufficient: a
        target beyond it is out of the workspace.
        """
        offsets = np.linalg.norm(np.asarray(self.placement_translations), axis=-1).sum()
        prismatic = np.asarray(self._revolute) == 0
        extension = np.maximum(np.abs(np.asarray(self.lower)), np.abs(np.asarray(self.upper)))
        tip = np.linalg.norm(np.asarray(self.tip_translation))
        return float(offsets + tip + extension[prismatic].sum())

    def _check_q(self, name: str, value: Array) -> Array:
        value = jnp.asarray(value)
        check_shape(name, value, (self.nq,))
        check_finite(name, value)
        return value

    # ----------------------------------------------------------- kinematics
    def link_poses(self, q: Array) -> tuple[Array, Array]:
        """World rotations (n, 3, 3) and origins (n, 3) of all joint frames."""
        q = self._check_q("q", q)
        revolute = jnp.asarray(self._revolute)

        def step(carry, joint):
            r_parent, p_parent = carry
            r_place, p_place, axis, rev, qi = joint
            r_joint = axis_rotation(axis, rev * qi)
            p_joint = (1.0 - rev) * qi * axis
            r = r_parent @ r_place @ r_joint
            p = p_parent + r_parent @ (p_place + r_place @ p_joint)
            return (r, p), (r, p)

        joints = (self.placement_rotations, self.placement_translations, self.axes, revolute, q)
        # Unrolled: XLA then fuses the joints' small products (about 2x faster batched).
        _, (rotations, positions) = lax.scan(step, (jnp.eye(3), jnp.zeros(3)), joints, unroll=True)
        return rotations, positions

    def _tip_from_last(self, rotations: Array, positions: Array) -> tuple[Array, Array]:
        r_last, p_last = rotations[-1], positions[-1]
        return r_last @ self.tip_rotation, p_last + r_last @ self.tip_translation

    def frame_pose(self, q: Array, i: int) -> tuple[Array, Array]:
        """World rotation (3, 3) and origin (3,) of joint frame i; i = n is the tip."""
        if not (isinstance(i, int | np.integer) and 0 <= i <= self.nq):
            raise ValueError(f"frame index must be an integer in [0, {self.nq}], got {i!r}")
        rotations, positions = self.link_poses(q)
        if i == self.nq:
            return self._tip_from_last(rotations, positions)
        return rotations[i], positions[i]

    def tip_pose(self, q: Array) -> tuple[Array, Array]:
        """World rotation and position of the end effector."""
        return self._tip_from_last(*self.link_poses(q))

    def fk(self, q: Array) -> Array:
        """End-effector position in the base frame, shape (3,) [m]."""
        return self.tip_pose(q)[1]

    def _motion_subspaces(self, rotations: Array, positions: Array) -> Array:
        """Joint motion subspaces in world coordinates at the world origin, (n, 6)."""
        rev = jnp.asarray(self._revolute)[:, None]
        a = jnp.einsum("nij,nj->ni", rotations, self.axes)
        return jnp.concatenate([rev * a, rev * jnp.cross(positions, a) + (1.0 - rev) * a], -1)

    def _tip_and_columns(self, q: Array) -> tuple[Array, Array, Array]:
        """The tip position (3,) and the Jacobian's linear and angular columns (n, 3)."""
        rotations, positions = self.link_poses(q)
        s = self._motion_subspaces(rotations, positions)
        tip = self._tip_from_last(rotations, positions)[1]
        return tip, s[:, 3:] + jnp.cross(s[:, :3], tip), s[:, :3]

    def jacobian6(self, q: Array) -> Array:
        """6-D end-effector Jacobian [linear; angular], world-aligned axes, shape (6, n)."""
        _, linear, angular = self._tip_and_columns(q)
        return jnp.concatenate([linear, angular], -1).T

    def output_and_jacobian(self, q: Array) -> tuple[Array, Array]:
        """The task output y = fk(q)[task_axes] (ny,) [m] and `output_jacobian` (ny, n)
        from one pass over the joints (where both are needed, as in a controller's
        step: `fk` and `output_jacobian` each make their own)."""
        tip, linear, _ = self._tip_and_columns(q)
        axes = jnp.asarray(self.task_axes)
        return tip[axes], linear.T[axes]

    def jacobian(self, q: Array) -> Array:
        """Positional end-effector Jacobian d fk / dq, shape (3, n)."""
        return self.jacobian6(q)[:3]

    def output_jacobian(self, q: Array) -> Array:
        """Jacobian of the task output y = fk(q)[task_axes], shape (ny, n)."""
        return self.jacobian(q)[jnp.asarray(self.task_axes)]

    def output_force_jacobian(self, q: Array, force: Array) -> Array:
        """d/dq (J(q)^T f) (n, n) of the task output's Jacobian J for a hand force f (ny,)
        held fixed: the joint stiffness a constant hand force adds (impedance control,
        Todorov-Li-Pan eq. 56). It is the Hessian of f . y(q), so symmetric.

        In closed form from the joint axes, not by forward-mode autodiff through J (n
        tangents, several times slower batched): the linear column of joint i, J_i =
        w_i x (p - o_i) + (1 - r_i) a_i with w_i = r_i a_i its angular column (r_i = 1
        for a revolute joint), has dJ_i/dq_j = w_m x J_M with m = min(i, j), M = max(i,
        j) (a revolute joint m rotates J_M's column rigidly; a prismatic joint rotates
        nothing), so entry (i, j) is f . (w_m x J_M) = (f x w_m) . J_M."""
        _, linear, angular = self._tip_and_columns(q)
        f = jnp.zeros(3).at[jnp.asarray(self.task_axes)].set(force)
        pairs = jnp.cross(f, angular) @ linear.T  # (m, M) -> (f x w_m) . J_M
        return jnp.triu(pairs) + jnp.triu(pairs, 1).T

    def jdot_qdot(self, q: Array, qd: Array) -> Array:
        """The velocity-product acceleration Jdot(q, qd) qd of the end effector, (3,) [m/s^2].

        The end-effector acceleration is J qdd + Jdot qd; this is computed as the
        directional derivative of J(q) qd along qd (forward-mode autodiff).
        """
        qd = self._check_q("qd", qd)
        return jax.jvp(lambda qq: self.jacobian(qq) @ qd, (q,), (qd,))[1]

    def output_jdot_qdot(self, q: Array, qd: Array) -> Array:
        """Jdot qd of the task output y = fk(q)[task_axes], (ny,) [m/s^2]."""
        return self.jdot_qdot(q, qd)[jnp.asarray(self.task_axes)]

    # ----------------------------------------------------------- dynamics
    def link_parameters(self) -> Array:
        """Inertial parameters of each link, (n, 10); see `link_parameters`."""
        return link_parameters(self.masses, self.coms, self.inertias)

    def inertial_parameters(self) -> Array:
        """The vector p with inverse_dynamics = regressor @ p, shape (11 n,).

        The 10 parameters of each link in turn (Pinocchio's ordering), then the n
        viscous friction coefficients.
        """
        return jnp.concatenate([self.link_parameters().reshape(-1), self.friction])

    def _subspaces_and_inertias(self, params: Array, q: Array) -> tuple[Array, SpatialInertia]:
        """Motion subspaces (n, 6) and link inertias, world frame at the origin."""
        rotations, positions = self.link_poses(q)
        s = self._motion_subspaces(rotations, positions)
        return s, _world_inertias(rotations, positions, params)

    def _rnea(self, params: Array, q: Array, qd: Array, qdd: Array, gravity: Array) -> Array:
        """Recursive Newton-Euler inverse dynamics without friction, shape (n,)."""
        return _newton_euler(*self._subspaces_and_inertias(params, q), qd, qdd, gravity)

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array) -> Array:
        """tau = M(q) qdd + C(q, qd) qd + g(q) + F qd (RNEA), shape (n,) [N m]."""
        qd, qdd = self._check_q("qd", qd), self._check_q("qdd", qdd)
        return (
            self._rnea(self.link_parameters(), q, qd, qdd, self.gravity_vector) + self.friction * qd
        )

    def bias(self, q: Array, qd: Array) -> Array:
        """C(q, qd) qd + g(q) + F qd, the torque needed for zero acceleration, (n,)."""
        return self.inverse_dynamics(q, qd, jnp.zeros(self.nq))

    def gravity(self, q: Array) -> Array:
        """Generalized gravity torque g(q), shape (n,) [N m]."""
        zero = jnp.zeros(self.nq)
        return self._rnea(self.link_parameters(), q, zero, zero, self.gravity_vector)

    def mass_matrix(self, q: Array) -> Array:
        """Joint-space inertia matrix M(q) by the composite rigid body algorithm, (n, n).

        M_ij = S_i . Ic_max(i,j) S_j with Ic_j the composite inertia of links j..n.
        """
        return _composite_rigid_body(*self._subspaces_and_inertias(self.link_parameters(), q))

    def coriolis_matrix(self, q: Array, qd: Array) -> Array:
        """C(q, qd) from the Christoffel symbols of M, shape (n, n).

        C_ij = sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k / 2, so that
        C qd is the velocity-product torque and Mdot - 2 C is skew-symmetric.
        """
        qd = self._check_q("qd", qd)
        dm = jax.jacfwd(self.mass_matrix)(q)  # dm[i, j, k] = dM_ij / dq_k
        return 0.5 * (dm @ qd + jnp.einsum("ikj,k->ij", dm, qd) - jnp.einsum("jki,k->ij", dm, qd))

    def forward_dynamics(self, q: Array, qd: Array, tau: Array) -> Array:
        """qdd = M(q)^-1 (tau - bias(q, qd)), shape (n,) [rad/s^2].

        Its derivatives (jvp, so jacfwd and grad too) come from the implicit function
        theorem on inverse dynamics, as Pinocchio's ABA derivatives (Carpentier &
        Mansard 2018): RNEA(q, qd, qdd) = tau gives
        dqdd = M^-1 (dtau - d RNEA(q, qd, qdd)|_qdd fixed), which differentiates the
        RNEA only, not the CRBA and the Cholesky factorization. The RNEA's Jacobians in
        q and qd (2n forward tangents) are formed once per point and shared by all the
        tangents of a `jax.jacfwd` (the chain's inertial parameters may carry tangents
        too, by their own jvp).
        """
        qd, tau = self._check_q("qd", qd), self._check_q("tau", tau)
        return _forward_dynamics(self, q, qd, tau)

    def regressor(self, q: Array, qd: Array, qdd: Array) -> Array:
        """Y(q, qd, qdd) with inverse_dynamics = Y @ inertial_parameters(), shape (n, 11 n).

        Nori-Frezza eqs. (31), (64): inverse dynamics is linear in the link
        parameters (mass, first moment, rotational inertia) and in the friction.
        Exact: the columns are derivatives of a function linear in the parameters.
        """
        q, qd, qdd = self._check_q("q", q), self._check_q("qd", qd), self._check_q("qdd", qdd)
        params = self.link_parameters()
        rnea = lambda p: self._rnea(p, q, qd, qdd, self.gravity_vector)  # noqa: E731
        links = jax.jacfwd(rnea)(params).reshape(self.nq, -1)
        return jnp.concatenate([links, jnp.diag(qd)], -1)

    def kinetic_energy(self, q: Array, qd: Array) -> Array:
        """qd^T M(q) qd / 2 [J]."""
        return 0.5 * qd @ self.mass_matrix(q) @ qd

    def potential_energy(self, q: Array) -> Array:
        """Gravitational potential energy -sum_i m_i g . c_i [J]."""
        rotations, positions = self.link_poses(q)
        com_world = positions + jnp.einsum("nij,nj->ni", rotations, self.coms)
        return -jnp.sum(self.masses * (com_world @ self.gravity_vector))

    # ----------------------------------------------------------- plant
    def output(self, x: Array) -> Array:
        return self.fk(x[: self.nq])[jnp.asarray(self.task_axes)]

    def external_force_effect(self, x: Array, force: Array) -> Array:
        """[0; M^-1 J_y^T f] for a force f (ny,) [N] applied at the end effector."""
        check_shape("force", force, (self.ny,))
        q, _ = split_state(x, self.nq)
        tau = self.output_jacobian(q).T @ force
        qdd = solve_positive_definite(self.mass_matrix(q), tau)
        return join_state(jnp.zeros(self.nq), qdd)


def planar_chain(
    lengths,
    masses,
    coms,
    inertias,
    *,
    friction=None,
    lower=None,
    upper=None,
    u_min=None,
    u_max=None,
    gravity_vector=(0.0, 0.0, 0.0),
    name="planar chain",
) -> Chain:
    """A planar chain of revolute joints about z, moving in the x-y plane.

    Link i has length `lengths[i]` along its x axis, its centre of mass at
    `coms[i]` metres along it, and `inertias[i]`: either a 3x3 tensor about the
    centre of mass or a scalar I_zz, the only moment that enters planar motion;
    a scalar is completed to the isotropic tensor I_zz * identity (the
    out-of-plane moments never act, but the tensor must be positive definite).
    At q = 0 the chain lies along +x. No gravity acts in the plane by default (the
    horizontal plane); a `gravity_vector` in the plane, e.g. (0, -9.81, 0), makes it a
    vertical one. The task output is the end effector's (x, y).
    """
    lengths = np.asarray(lengths, dtype=float)
    n = lengths.shape[0] if lengths.ndim == 1 else 0
    if n == 0:
        raise ValueError(f"lengths must be a non-empty 1-D sequence, got {lengths!r}")
    check_positive("lengths", lengths)
    inertias = np.asarray(inertias, dtype=float)
    if inertias.shape == (n,):
        inertias = inertias[:, None, None] * np.eye(3)
    coms = np.asarray(coms, dtype=float)
    check_shape("coms", coms, (n,))
    placements = np.zeros((n, 3))
    placements[1:, 0] = lengths[:-1]
    return Chain(
        ("revolute",) * n,
        np.tile([0.0, 0.0, 1.0], (n, 1)),
        np.tile(np.eye(3), (n, 1, 1)),
        placements,
        masses,
        np.stack([coms, np.zeros(n), np.zeros(n)], -1),
        inertias,
        tip_translation=[lengths[-1], 0.0, 0.0],
        gravity_vector=gravity_vector,
        friction=friction,
        lower=lower,
        upper=upper,
        u_min=u_min,
        u_max=u_max,
        task_axes=(0, 1),
        name=name,
    )


def _mass_matrix_and_acceleration(chain: Chain, q: Array, qd: Array, tau: Array):
    """M(q) (n, n) and qdd = M^-1 (tau - bias) (n,): one pass of RNEA and CRBA."""
    s, inertia = chain._subspaces_and_inertias(chain.link_parameters(), q)
    velocity_torque = _newton_euler(s, inertia, qd, jnp.zeros(chain.nq), chain.gravity_vector)
    mass = _composite_rigid_body(s, inertia)
    return mass, solve_positive_definite(mass, tau - velocity_torque - chain.friction * qd)


@eqx.filter_custom_jvp
def _forward_dynamics(chain: Chain, q: Array, qd: Array, tau: Array) -> Array:
    return _mass_matrix_and_acceleration(chain, q, qd, tau)[1]


@_forward_dynamics.def_jvp
def _forward_dynamics_jvp(primals, tangents):
    """dqdd = M^-1 (dtau - d RNEA), `Chain.forward_dynamics`'s implicit derivative."""
    chain, q, qd, tau = primals
    t_chain, t_q, t_qd, t_tau = tangents
    mass, qdd = _mass_matrix_and_acceleration(chain, q, qd, tau)

    def inverse_dynamics(chain, q, qd):
        params = chain.link_parameters()
        return chain._rnea(params, q, qd, qdd, chain.gravity_vector) + chain.friction * qd

    # The state Jacobians of the inverse dynamics, once per point: under jacfwd (a vmap
    # of this rule over the basis tangents) they are shared by every tangent.
    d_q, d_qd = jax.jacfwd(lambda q, qd: inverse_dynamics(chain, q, qd), (0, 1))(q, qd)
    d_residual = jnp.zeros_like(qdd)
    d_residual = d_residual if t_q is None else d_residual + d_q @ t_q
    d_residual = d_residual if t_qd is None else d_residual + d_qd @ t_qd
    if t_chain is not None:
        _, d_chain = eqx.filter_jvp(lambda c: inverse_dynamics(c, q, qd), (chain,), (t_chain,))
        d_residual = d_residual if d_chain is None else d_residual + d_chain
    rhs = -d_residual if t_tau is None else t_tau - d_residual
    return qdd, solve_positive_definite(mass, rhs)
