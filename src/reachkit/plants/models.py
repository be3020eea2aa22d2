"""Named models of the three seeds, each with its values and their source."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array

from .chain import Chain, planar_chain
from .linear import LinearPlant

#: Material density of Todorov-Li-Pan 5.1: a 1 m, 0.1 m diameter cylinder weighs 1 kg.
TLP_DENSITY = 1.0 / (np.pi * 0.05**2)  # 127.32 kg/m^3


def nori_frezza_arm(length_scale=1.0, mass_scale=1.0) -> Chain:
    """The 2-link planar human arm of Nori-Frezza Table 1 (Mussa-Ivaldi & Bizzi 2000).

    Upper arm: 1.93 kg, centre of mass 0.165 m from the shoulder, inertia
    0.0141 kg m^2 about the centre of mass, length 0.33 m. Forearm: 1.52 kg,
    0.19 m from the elbow, 0.0188 kg m^2, 0.34 m. Horizontal plane, no gravity
    (Table 2: "N is identically null"), no friction. At q = 0 the arm lies along
    +x; the hand is y = (x, y) [m].

    Derived from Table 1 (the reference):
        M11 = 0.30584 + 0.19061 cos q2,  M12 = 0.07367 + 0.09530 cos q2,
        M22 = 0.07367 [kg m^2],
        C = 0.09530 sin q2 [[-qd2, -(qd1 + qd2)], [qd1, 0]].
    Table 2 of the seed prints every coefficient of M and C at exactly half these
    values (.1529, .0953, .0368, .0477) and garbles C's first row; the physics of
    Table 1 wins. Table 3 measures the angles from the y axis (h = [l1 sin q1 +
    l2 sin(q1 + q2), l1 cos q1 + l2 cos(q1 + q2)]): the same arm with x and y
    exchanged.

    Growth (section 5.3): `length_scale` and `mass_scale` (a scalar or one value per
    link, default 1) scale each link as a geometrically similar body: its length and
    centre-of-mass distance by the length scale, its mass by the mass scale, and its
    inertia about the centre of mass by mass scale * length scale^2. The joint axes
    do not change, as the seed assumes for a growing individual.
    """
    lengths = _link_scales("length_scale", length_scale)
    masses = _link_scales("mass_scale", mass_scale)
    grown = np.any(lengths != 1) or np.any(masses != 1)
    # One name for every grown arm, so that they share compiled code and stack (vmap).
    name = "nori_frezza_arm (grown)" if grown else "nori_frezza_arm"
    return planar_chain(
        lengths=lengths * np.array([0.33, 0.34]),
        masses=masses * np.array([1.93, 1.52]),
        coms=lengths * np.array([0.165, 0.19]),
        inertias=masses * lengths**2 * np.array([0.0141, 0.0188]),
        name=name,
    )


def _link_scales(name: str, value) -> np.ndarray:
    """A growth scale of `nori_frezza_arm` as one positive value per link, (2,)."""
    scales = np.asarray(value, dtype=float)
    if scales.ndim == 0:
        scales = np.full(2, scales)
    if scales.shape != (2,) or not np.all(np.isfinite(scales)) or not np.all(scales > 0):
        raise ValueError(
            f"{name} must be a positive number or one positive number per link (2,), got {value!r}"
        )
    return scales


def planar_family(n: int, gravity: float = 0.0) -> Chain:
    """The planar n-link manipulator of Todorov-Li-Pan section 5.1, n = 2..10.

    Equal links of length 1/n m (the end effector is 1 m from the base when the
    arm is straight), equal masses 1/n kg (1 kg in all), uniform solid cylinders
    of density 127.32 kg/m^3 (a 1 m long, 0.1 m diameter cylinder weighs 1 kg).
    Then each link's radius is 0.05 m whatever n is, and about its centre
    (halfway along the link) I_xx = m r^2 / 2 (long axis), I_yy = I_zz =
    m (3 r^2 + L^2) / 12. Joints about z, motion in the horizontal plane (no
    gravity acts in it), no friction. The seed used the Robotics Toolbox; its
    figure's configuration is not given, so q = 0 is the straight arm along +x.
    Any n >= 1 is accepted (the benchmarks go to 50).

    gravity [m/s^2] >= 0: the arm moves in a vertical plane instead, with gravity
    along -y ("downward in the figures", the 2-DOF reaches of section 5.1, Fig. 5).
    """
    if not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"planar_family needs a positive integer number of links, got {n!r}")
    if not (np.ndim(gravity) == 0 and 0 <= float(gravity) < np.inf):
        raise ValueError(f"gravity must be a finite number >= 0 [m/s^2], got {gravity!r}")
    length, mass = 1.0 / n, 1.0 / n
    radius = np.sqrt(mass / (TLP_DENSITY * np.pi * length))
    axial = mass * radius**2 / 2
    transverse = mass * (3 * radius**2 + length**2) / 12
    inertia = np.diag([axial, transverse, transverse])
    return planar_chain(
        lengths=np.full(n, length),
        masses=np.full(n, mass),
        coms=np.full(n, length / 2),
        inertias=np.tile(inertia, (n, 1, 1)),
        name=f"planar_family({n})" if gravity == 0 else f"planar_family({n}, gravity)",
        gravity_vector=(0.0, -float(gravity), 0.0),
    )


#: The wooden pointer of Todorov-Li-Pan section 2.2 [m].
POINTER_LENGTH = 0.25

#: Three TIP 1 targets of `pointer_arm` [m], our stand-ins for the seed's targets on
#: the two legs and the left upper arm: an equilateral triangle of side 0.433 m
#: (circumradius 0.25 m) centred 0.55 m in front of the shoulder, inside the reach.
POINTER_TARGETS = 0.55 * np.array([1.0, 0.0]) + 0.25 * np.array(
    [[np.cos(a), np.sin(a)] for a in np.deg2rad([90.0, 210.0, 330.0])]
)


def pointer_arm(angle: float = np.pi / 2) -> Chain:
    """`planar_family(3)` holding the 25 cm pointer of Todorov-Li-Pan section 2.2.

    The seed gives no geometry. Ours: a rigid, massless pointer whose centre is at
    the hand (the end of link 3), lying in the plane at `angle` [rad] from the last
    link's axis, counter-clockwise; the default pi/2 holds it across the hand, as a
    fist holds a stick, so that neither tip lies on the forearm. TIP 1 is at
    hand + 0.125 m (cos angle, sin angle) in the last link's frame, TIP 2 at
    hand - 0.125 m (...). The end-effector frame is at TIP 1 with its x axis along
    the pointer (from TIP 2 to TIP 1): the task output y = fk(q)[:2] is TIP 1,
    the tip that touches the targets. `pointer_tips` gives both tips.
    """
    angle = float(angle)
    if not np.isfinite(angle):
        raise ValueError(f"angle must be a finite angle in rad, got {angle!r}")
    arm = planar_family(3)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Chain(
        arm.joint_types,
        arm.axes,
        arm.placement_rotations,
        arm.placement_translations,
        arm.masses,
        arm.coms,
        arm.inertias,
        tip_rotation=rotation,
        tip_translation=np.asarray(arm.tip_translation) + rotation[:, 0] * POINTER_LENGTH / 2,
        gravity_vector=arm.gravity_vector,
        task_axes=arm.task_axes,
        name="pointer_arm",
    )


def pointer_tips(chain: Chain, q) -> Array:
    """TIP 1 and TIP 2 of `pointer_arm`'s pointer, ``(2, 2)`` [m], rows (TIP 1, TIP 2).

    TIP 1 is the end effector; TIP 2 lies `POINTER_LENGTH` behind it along the
    end-effector frame's x axis. Pure JAX in q ``(3,)`` [rad]: it jits, vmaps and
    differentiates. Raises TypeError/ValueError for a chain not built by `pointer_arm`.
    """
    if not isinstance(chain, Chain):
        raise TypeError(f"chain must be a reachkit Chain, got {type(chain).__name__}")
    if chain.name != "pointer_arm":
        raise ValueError(f"pointer_tips needs a chain built by pointer_arm, got {chain.name!r}")
    rotation, tip1 = chain.tip_pose(q)
    tip2 = tip1 - POINTER_LENGTH * rotation[:, 0]
    return jnp.stack([tip1, tip2])[:, :2]


HOAP2_LOWER_DEG = np.array([-90.0, -180.0, -90.0, -115.0])
HOAP2_UPPER_DEG = np.array([150.0, 0.0, 90.0, 0.0])


def hoap2_arm(armature: float = 0.0) -> Chain:
    """The 4-DOF right arm of the Fujitsu HOAP-2 humanoid (Hersch-Billard section 4).

    Joints in the seed's order: SFE (shoulder flexion-extension, about y), SAA
    (abduction-adduction, about z), SHR (humeral rotation, about x), EB (elbow,
    about y); the output is the 3-D hand position [m] in a base frame at the
    shoulder. Kinematics from a public simulator model of HOAP-2 (see
    shared/reference/hoap2_arm.md):
        p = R_y(q1) R_z(q2) R_x(q3) T(0.101, 0, 0) R_y(q4) T(0.100, 0, 0) 0,
    upper arm 0.101 m, forearm 0.100 m, along +x at q = 0.
    Joint limits [deg]: SFE -90..150, SAA -180..0, SHR -90..90, EB -115..0. The
    lower limits are the seed's Table 1; the seed gives no upper limits, which
    are chosen to cover the simulator's ranges.
    Masses (for dynamic use): upper arm 0.218 kg with its centre 0.068 m along
    the link, forearm 0.168 kg at 0.046 m; the seed and the simulator give no
    inertia tensors, so each link is taken as a uniform solid cylinder of its
    length and 0.02 m radius (our choice). The two shoulder links between the
    intersecting SFE, SAA and SHR axes are massless, so M(q) is singular in the
    gimbal configuration SAA = -90 deg (SFE and SHR axes aligned): use the model
    kinematically there (`KinematicPlant`), as Hersch-Billard do. Gravity
    (0, 0, -9.81) m/s^2.

    `armature` [kg m^2] >= 0, for dynamic use (our addition; the seed and the simulator
    give no rotor data): a rotor at the shoulder, an isotropic inertia armature I on
    the SAA link carried by a 1 g mass at the joint centre (every shoulder axis passes
    through it, so neither gravity nor the hand's motion sees the mass). The SAA
    link turns with SFE and SAA about orthogonal axes, so this adds armature to M's
    SFE and SAA diagonal entries, the reflected inertia of their motors; with
    armature > 0, M(q) is regular at SAA = -90 deg. 0 (default): the kinematic model.
    """
    if not (np.ndim(armature) == 0 and 0 <= float(armature) < np.inf):
        raise ValueError(f"armature must be a finite inertia >= 0 [kg m^2], got {armature!r}")
    unit = np.eye(3)
    radius = 0.02
    rotor_mass = 1e-3 if armature > 0 else 0.0

    def cylinder(mass: float, length: float) -> np.ndarray:
        transverse = mass * (3 * radius**2 + length**2) / 12
        return np.diag([mass * radius**2 / 2, transverse, transverse])

    return Chain(
        ("revolute",) * 4,
        np.stack([unit[1], unit[2], unit[0], unit[1]]),
        np.tile(np.eye(3), (4, 1, 1)),
        [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0.101, 0, 0]],
        [0.0, rotor_mass, 0.218, 0.168],
        [[0, 0, 0], [0, 0, 0], [0.068, 0, 0], [0.046, 0, 0]],
        np.stack(
            [
                np.zeros((3, 3)),
                float(armature) * unit,
                cylinder(0.218, 0.101),
                cylinder(0.168, 0.100),
            ]
        ),
        tip_translation=[0.100, 0.0, 0.0],
        lower=np.deg2rad(HOAP2_LOWER_DEG),
        upper=np.deg2rad(HOAP2_UPPER_DEG),
        name="hoap2_arm",
    )


#: Moment arms of the telescopic arm's actuators (Todorov-Li-Pan 5.3): actuator i
#: (columns: base-E, E-H, base-H) exerts its force on the joints with these weights.
TELESCOPIC_MOMENT_ARMS = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])


def telescopic_skeleton() -> Chain:
    """The skeleton of the telescopic arm (Todorov-Li-Pan 5.3) as a mechanical plant.

    Two prismatic joints along x: q1 is the "elbow" E's position, q2 the distance
    from E to the "hand" H, each carrying a unit point mass at its joint (a tiny
    isotropic inertia keeps the tensor positive definite; it never acts, since
    nothing rotates). M = [[2, 1], [1, 1]] kg, no gravity along the line. The
    actuators act on it through `TELESCOPIC_MOMENT_ARMS`: tau = R f.
    """
    point = 1e-6 * np.eye(3)
    return Chain(
        ("prismatic", "prismatic"),
        np.tile([1.0, 0.0, 0.0], (2, 1)),
        np.tile(np.eye(3), (2, 1, 1)),
        np.zeros((2, 3)),
        [1.0, 1.0],
        np.zeros((2, 3)),
        np.stack([point, point]),
        gravity_vector=(0.0, 0.0, 0.0),
        task_axes=(0,),
        name="telescopic_skeleton",
    )


#: The tracking error y = q1 + q2 - p* = H x of the telescopic arm (Todorov-Li-Pan eq. 61).
TELESCOPIC_TRACKING_ERROR = np.array([1.0, 1.0, 0, 0, 0, 0, 0, 0, -1.0])
#: The activations that exert no net force on E or H (f1 = f2 = -f3): co-contraction, the
#: telescopic arm's redundant direction of the actuators.
TELESCOPIC_CO_CONTRACTION = np.array([1.0, 1.0, -1.0])


def telescopic_equilibrium(rest_length: float = 0.3, target: float | None = None) -> np.ndarray:
    """The telescopic arm's state (9,) at rest with u = a = 0: f1 = f2 and f2 + f3 = 0 give
    q1 = q2 = 2 rest / 3 (actuator 3 spans both segments, so the springs do not all sit
    at their rest length), qd = 0, the constant 1 and p* = `target` (default: the hand's
    position, zero tracking error). Valid for any stiffness > 0, damping and tau."""
    s = 2.0 * float(rest_length) / 3.0
    target = 2 * s if target is None else float(target)
    return np.array([s, s, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, target])


def telescopic_arm(
    damping: float = 10.0, stiffness: float = 10.0, rest_length: float = 0.3, tau: float = 0.04
) -> LinearPlant:
    """The telescopic linear "arm" of Todorov-Li-Pan section 5.3, as a linear plant.

    Two unit point masses on a line, the "elbow" E at q1 and the "hand" H at
    q1 + q2, driven by three actuators that push and pull: 1 from the base to
    E (length q1), 2 from E to H (q2), 3 from the base to H (q3 = q1 + q2).
    Actuator i exerts f_i = a_i - b qd_i - k (q_i - rest) along itself, with
    b = 10, k = 10, rest = 0.3 m; activations follow a_i' = (u_i - a_i) / tau,
    tau = 40 ms. Newton on E and H gives
        qdd1 = f1 - f2,   qdd2 = (f2 + f3) - qdd1 = 2 f2 + f3 - f1.
    State x = [q1, q2, qd1, qd2, a1, a2, a3, 1, p*] (the constant 1 carries the
    springs' rest length; the target p* is constant here, the seed's Brownian
    target being a noise model of the controller's design). Control u = [u1,
    u2, u3]; output y = q1 + q2, the hand position.
    """
    b, k = damping, stiffness
    # Rows: force of each actuator as a linear function of the state.
    forces = np.zeros((3, 9))
    forces[0, [0, 2, 4, 7]] = [-k, -b, 1.0, k * rest_length]
    forces[1, [1, 3, 5, 7]] = [-k, -b, 1.0, k * rest_length]
    forces[2, [0, 1, 2, 3, 6, 7]] = [-k, -k, -b, -b, 1.0, k * rest_length]
    A = np.zeros((9, 9))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = forces[0] - forces[1]
    A[3] = 2 * forces[1] + forces[2] - forces[0]
    A[4:7, 4:7] = -np.eye(3) / tau
    B = np.zeros((9, 3))
    B[4:7] = np.eye(3) / tau
    C = np.zeros((1, 9))
    C[0, :2] = 1.0
    return LinearPlant(A, B, C, n_position=2, name="telescopic_arm")
