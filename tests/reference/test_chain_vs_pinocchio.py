"""Chain kinematics and dynamics against Pinocchio, to 1e-9 relative.

Random chains are compared with the Pinocchio model that `to_pinocchio` builds;
robots loaded by `load_urdf` with the model that Pinocchio itself parses from
the same URDF file (an independent path through Pinocchio's parser).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit import plants
from reachkit.plants.chain import Chain, planar_chain
from reachkit.plants.urdf import example_robot_urdf, load_urdf, to_pinocchio

SEEDS = st.integers(0, 2**32 - 1)
EXAMPLES = settings(max_examples=25, deadline=None)
R, P = "revolute", "prismatic"
# A few fixed joint-type patterns: each one compiles once, the numbers are random.
STRUCTURES = {
    "P": (P,),
    "RRRPRPR": (R, R, R, P, R, P, R),
}
ROBOTS = {
    # name: (path in example-robot-data, tip frame, lock_branches)
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", False),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand", True),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef", False),
    "z1": ("z1_description/urdf/z1.urdf", "gripperMover", False),
}


def _quantities(chain, q, qd, qdd, tau):
    """Everything the chain computes at one state."""
    frames = [chain.frame_pose(q, i) for i in range(chain.nq + 1)]
    regressor = chain.regressor(q, qd, qdd)
    return {
        "frame rotations": jnp.stack([r for r, _ in frames]),
        "frame origins": jnp.stack([p for _, p in frames]),
        "fk": chain.fk(q),
        "jacobian6": chain.jacobian6(q),
        "jdot_qdot": chain.jdot_qdot(q, qd),
        "mass_matrix": chain.mass_matrix(q),
        "bias": chain.bias(q, qd),
        "gravity": chain.gravity(q),
        "inverse_dynamics": chain.inverse_dynamics(q, qd, qdd),
        "forward_dynamics": chain.forward_dynamics(q, qd, tau),
        **dict(
            zip(
                (
                    "d forward_dynamics / dq",
                    "d forward_dynamics / dqd",
                    "d forward_dynamics / dtau",
                ),
                jax.jacfwd(chain.forward_dynamics, argnums=(0, 1, 2))(q, qd, tau),
                strict=True,
            )
        ),
        "coriolis_matrix": chain.coriolis_matrix(q, qd),
        "regressor": regressor,
        "regressor @ inertial_parameters": regressor @ chain.inertial_parameters(),
        "link_parameters": chain.link_parameters(),
        "inertial_parameters": chain.inertial_parameters(),
    }


def ours(fast_jit, chain, q, qd, qdd, tau):
    """`_quantities` of `chain`, as NumPy arrays."""
    # Static fields that `_quantities` does not read are normalised, so that chains
    # of the same joint types share a compilation (a planar 6-link chain and the UR5;
    # the three 7-joint robots; a random 7-joint chain and the continuous-joint URDF).
    chain = dataclasses.replace(chain, name="", task_axes=(0, 1, 2))
    return {k: np.asarray(v) for k, v in fast_jit(_quantities)(chain, q, qd, qdd, tau).items()}


def pinocchio_quantities(model, frame_id, q_pin, qd, qdd, tau, friction):
    """The same quantities from Pinocchio; friction (not in Pinocchio) is added."""
    data = model.createData()
    n = model.nv
    pin.forwardKinematics(model, data, q_pin, qd, np.zeros(n))
    pin.updateFramePlacements(model, data)
    joint_rotations = [data.oMi[j].rotation.copy() for j in range(1, n + 1)]
    joint_origins = [data.oMi[j].translation.copy() for j in range(1, n + 1)]
    tip = data.oMf[frame_id]
    jdot_qdot = pin.getFrameClassicalAcceleration(
        model, data, frame_id, pin.LOCAL_WORLD_ALIGNED
    ).linear.copy()
    jacobian6 = pin.computeFrameJacobian(model, data, q_pin, frame_id, pin.LOCAL_WORLD_ALIGNED)
    upper = np.triu(pin.crba(model, data, q_pin).reshape(n, n))
    inverse_dynamics = pin.rnea(model, data, q_pin, qd, qdd) + friction * qd
    return {
        "frame rotations": np.stack(joint_rotations + [tip.rotation]),
        "frame origins": np.stack(joint_origins + [tip.translation]),
        "fk": tip.translation.copy(),
        "jacobian6": jacobian6.reshape(6, n),  # eigenpy returns (6,) for n = 1
        "jdot_qdot": jdot_qdot,
        "mass_matrix": upper + np.triu(upper, 1).T,
        "bias": pin.nonLinearEffects(model, data, q_pin, qd) + friction * qd,
        "gravity": pin.computeGeneralizedGravity(model, data, q_pin).copy(),
        "inverse_dynamics": inverse_dynamics,
        "forward_dynamics": pin.aba(model, data, q_pin, qd, tau - friction * qd).copy(),
        # Pinocchio's analytic ABA derivatives (Carpentier & Mansard 2018), with the
        # friction's -M^-1 F added to d/dqd
        **forward_dynamics_derivatives(model, q_pin, qd, tau - friction * qd, friction),
        "coriolis_matrix": pin.computeCoriolisMatrix(model, data, q_pin, qd).reshape(n, n),
        "regressor": pin.computeJointTorqueRegressor(model, data, q_pin, qd, qdd).reshape(n, -1),
        "regressor @ inertial_parameters": inverse_dynamics,
        "link_parameters": np.stack(
            [model.inertias[j].toDynamicParameters() for j in range(1, n + 1)]
        ),
    }


def forward_dynamics_derivatives(model, q_pin, qd, tau, friction):
    """d qdd / d(q, qd, tau) of Pinocchio's ABA with the viscous friction tau - F qd;
    d/dtau = M^-1 from `computeMinverse` (its upper triangle: the tuple's third entry
    is not filled for every model). Copied while `data`, which owns them, lives."""
    data = model.createData()
    n = model.nv
    dq, dqd = (
        np.array(d, copy=True) for d in pin.computeABADerivatives(model, data, q_pin, qd, tau)[:2]
    )
    upper = np.triu(pin.computeMinverse(model, model.createData(), q_pin).reshape(n, n))
    dtau = upper + np.triu(upper, 1).T
    return {
        "d forward_dynamics / dq": dq.reshape(n, n),
        "d forward_dynamics / dqd": dqd.reshape(n, n) - dtau * friction[None, :],
        "d forward_dynamics / dtau": dtau,
    }


def pinocchio_configuration(model, q):
    """Pinocchio's q from ours: continuous joints (nq = 2) take (cos q_i, sin q_i)."""
    parts = []
    for j in range(1, model.njoints):
        qi = q[model.idx_vs[j]]
        parts.append([np.cos(qi), np.sin(qi)] if model.nqs[j] == 2 else [qi])
    return np.concatenate(parts)


@pytest.fixture(scope="module")
def compare(close, fast_jit):
    """`compare(chain, model, frame_id, q, qd, qdd, tau, label)`: every quantity of
    `_quantities` against Pinocchio at one state."""

    def run(chain, model, frame_id, q, qd, qdd, tau, label):
        n = chain.nq
        assert model.nv == n and model.njoints == n + 1, f"{label}: model is not serial"
        a = ours(fast_jit, chain, q, qd, qdd, tau)
        friction = np.asarray(chain.friction)
        q_pin = pinocchio_configuration(model, q)
        b = pinocchio_quantities(model, frame_id, q_pin, qd, qdd, tau, friction)
        assert a["regressor"].shape == (n, 11 * n)
        a["regressor"] = a["regressor"][:, : 10 * n]  # the friction columns are ours alone
        for name in b:
            close(f"{label}: {name}", a[name], b[name])
        return a

    return run


def random_state(rng, n):
    q = rng.uniform(-np.pi, np.pi, n)
    qd, qdd, tau = rng.normal(0.0, 2.0, (3, n))
    return q, qd, qdd, tau


# ------------------------------------------------------------------ random chains
@pytest.mark.slow
@pytest.mark.parametrize("structure", list(STRUCTURES))
@EXAMPLES
@given(seed=SEEDS)
def test_random_chain_matches_pinocchio(random_chain, compare, structure, seed):
    rng = np.random.default_rng(seed)
    chain = random_chain(rng, STRUCTURES[structure])
    model, frame_id = to_pinocchio(chain)
    q, qd, qdd, tau = random_state(rng, chain.nq)
    compare(chain, model, frame_id, q, qd, qdd, tau, structure)


@EXAMPLES
@given(seed=SEEDS)
def test_chain_with_massless_links_matches_pinocchio(random_chain, compare, seed):
    """A spherical shoulder (two massless intermediate links), then a mixed arm."""
    rng = np.random.default_rng(seed)
    chain = random_chain(rng, STRUCTURES["RRRPRPR"], massless=(0, 1))
    model, frame_id = to_pinocchio(chain)
    q, qd, qdd, tau = random_state(rng, chain.nq)
    compare(chain, model, frame_id, q, qd, qdd, tau, "shoulder")


@pytest.mark.slow
@EXAMPLES
@given(seed=SEEDS)
def test_planar_chain_matches_pinocchio(compare, seed):
    rng = np.random.default_rng(seed)
    n = 6
    lengths = rng.uniform(0.1, 1.0, n)
    chain = planar_chain(
        lengths,
        rng.uniform(0.1, 3.0, n),
        rng.uniform(0.0, 1.0, n) * lengths,
        rng.uniform(0.01, 0.5, n),
        friction=rng.uniform(0.0, 1.0, n),
    )
    model, frame_id = to_pinocchio(chain)
    q, qd, qdd, tau = random_state(rng, n)
    compare(chain, model, frame_id, q, qd, qdd, tau, "planar")


NAMED_CHAINS = [name for name in plants.names() if isinstance(plants.get(name), Chain)]


@pytest.mark.parametrize("name", NAMED_CHAINS)
@settings(max_examples=10, deadline=None)
@given(seed=SEEDS)
def test_named_model_matches_pinocchio(compare, name, seed):
    chain = plants.get(name)
    model, frame_id = to_pinocchio(chain)
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi))
    qd, qdd, tau = rng.normal(0.0, 2.0, (3, chain.nq))
    compare(chain, model, frame_id, q, qd, qdd, tau, name)


# ------------------------------------------------------------------ robots from URDF
def robot_urdf(relative_path):
    try:
        return example_robot_urdf(relative_path)
    except ModuleNotFoundError as error:
        pytest.skip(str(error))


def reference_model(path, tip, lock_branches):
    """Pinocchio's own model of the URDF, with the joints off the path to `tip` locked."""
    model = pin.buildModelFromUrdf(str(path))
    path_joints, joint = set(), model.frames[model.getFrameId(tip)].parentJoint
    while joint != 0:
        path_joints.add(joint)
        joint = model.parents[joint]
    off_path = [j for j in range(1, model.njoints) if j not in path_joints]
    assert bool(off_path) == lock_branches
    if off_path:
        model = pin.buildReducedModel(model, off_path, pin.neutral(model))
    return model, model.getFrameId(tip)


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request):
    relative_path, tip, lock_branches = ROBOTS[request.param]
    path = robot_urdf(relative_path)
    chain = load_urdf(path, tip, lock_branches=lock_branches)
    model, frame_id = reference_model(path, tip, lock_branches)
    return request.param, chain, model, frame_id


@pytest.mark.slow
@EXAMPLES
@given(seed=SEEDS)
def test_robot_matches_pinocchio(compare, robot, seed):
    name, chain, model, frame_id = robot
    rng = np.random.default_rng(seed)
    n = chain.nq
    lower = np.maximum(np.asarray(chain.lower), -np.pi)
    upper = np.minimum(np.asarray(chain.upper), np.pi)
    q = rng.uniform(lower, upper)
    qd, qdd, tau = rng.normal(0.0, 2.0, (3, n))
    compare(chain, model, frame_id, q, qd, qdd, tau, name)


@pytest.mark.parametrize(
    "continuous_axis",
    [
        "0 0 1",
        "0 0.6 0.8",
    ],
)
def test_urdf_with_continuous_joint_matches_pinocchio(compare, tmp_path, continuous_axis):
    """A continuous joint has nq = 2 in Pinocchio; our chain takes its angle."""

    def link(name, mass, com):
        return (
            f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0.1 0.2 0.3"/>'
            f'<mass value="{mass}"/><inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03"'
            ' iyz="0.003" izz="0.04"/></inertial></link>'
        )

    def joint(name, kind, parent, child, xyz, rpy, axis, limit=True):
        lim = '<limit lower="-1.5" upper="2.0" effort="10" velocity="5"/>' if limit else ""
        return (
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
            f'<axis xyz="{axis}"/>{lim}</joint>'
        )

    # The joint types of STRUCTURES["RRRPRPR"], aligned and unaligned axes.
    kinds = ["revolute", "continuous", "revolute", "prismatic", "revolute", "prismatic"]
    kinds += ["revolute"]
    axes = ["0 0 1", continuous_axis, "0 -1 0", "1 0 0", "0.6 0.8 0", "0 0.6 0.8", "1 0 0"]
    body = link("l0", 1.0, "0 0 0")
    for i, (kind, axis) in enumerate(zip(kinds, axes, strict=True)):
        body += link(f"l{i + 1}", 0.5 + 0.2 * i, f"0.05 {0.01 * i} 0.1")
        xyz, rpy = f"0.1 {0.02 * i} 0.3", f"{0.1 * i} 0.2 {-0.3 * i}"
        body += joint(f"j{i + 1}", kind, f"l{i}", f"l{i + 1}", xyz, rpy, axis, kind != "continuous")
    body += link("hand", 0.3, "0 0 0.05")
    body += joint("j8", "fixed", "l7", "hand", "0 0 0.2", "0 0 0.5", "1 0 0", False)
    urdf = f'<?xml version="1.0"?><robot name="mixed">{body}</robot>'
    path = tmp_path / "mixed.urdf"
    path.write_text(urdf)
    chain = load_urdf(path, "hand")
    model, frame_id = reference_model(path, "hand", False)
    assert model.nq == 8 and model.nv == 7
    assert chain.joint_types == STRUCTURES["RRRPRPR"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, qdd, tau = random_state(rng, chain.nq)
        compare(chain, model, frame_id, q, qd, qdd, tau, "continuous")


def test_regressor_is_linear_in_other_parameters(random_chain, close, compare):
    """Y(q, qd, qdd) depends on kinematics only: it predicts the torques of other inertias."""
    rng = np.random.default_rng(11)
    chain = random_chain(rng, STRUCTURES["RRRPRPR"])
    other = random_chain(rng, STRUCTURES["RRRPRPR"])
    other = dataclasses.replace(  # the kinematics of `chain`, the inertias of `other`
        chain,
        masses=other.masses,
        coms=other.coms,
        inertias=other.inertias,
        friction=other.friction,
    )
    q, qd, qdd, tau = random_state(rng, chain.nq)
    model, frame_id = to_pinocchio(other)
    expected = compare(other, model, frame_id, q, qd, qdd, tau, "other")
    regressor = compare(chain, *to_pinocchio(chain), q, qd, qdd, tau, "chain")["regressor"]
    close(
        "Y(chain) @ p(other)",
        regressor @ expected["link_parameters"].reshape(-1),
        expected["inverse_dynamics"] - np.asarray(other.friction) * qd,
    )
