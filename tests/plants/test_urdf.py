"""`load_urdf`: what it copies from a URDF file, and the files and tips it refuses.

Agreement of the loaded chains' dynamics with Pinocchio is tested in
tests/reference/test_chain_vs_pinocchio.py.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from reachkit.plants.urdf import example_robot_urdf, load_urdf, to_pinocchio

UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"
Z1 = "z1_description/urdf/z1.urdf"


def robot_urdf(relative_path):
    try:
        return example_robot_urdf(relative_path)
    except ModuleNotFoundError as error:
        pytest.skip(str(error))


def link(name, mass=1.0):
    return (
        f'<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>'
    )


def joint(name, kind, parent, child, axis="0 0 1", limits=True):
    limit = '<limit lower="-1" upper="1.5" effort="10" velocity="5"/>' if limits else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 0.5"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def write_urdf(folder, body, name="tiny"):
    path = folder / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="{name}">{body}</robot>')
    return path


# ------------------------------------------------------------------ errors
def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="URDF file not found"):
        load_urdf(tmp_path / "missing.urdf", tip="tool0")


@pytest.mark.parametrize(
    "text",
    [
        "this is not XML at all",
        '<robot name="broken"><link name="a"></robot',
        '<?xml version="1.0"?><robot name="r"><joint name="j" type="revolute"></robot>',
    ],
)
def test_malformed_file(tmp_path, text):
    path = tmp_path / "malformed.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match="is not a valid URDF file"):
        load_urdf(path, tip="a")


def test_unknown_tip_lists_the_frames():
    with pytest.raises(ValueError, match="'gripper' is not a frame of ur5_robot.urdf") as info:
        load_urdf(robot_urdf(UR5), tip="gripper")
    for frame in ("tool0", "wrist_3_link", "shoulder_pan_joint"):
        assert frame in str(info.value)


def test_branching_model_is_refused_naming_the_branches():
    with pytest.raises(ValueError, match="not a serial chain to tip 'panda_hand'") as info:
        load_urdf(robot_urdf(PANDA), tip="panda_hand")
    message = str(info.value)
    assert "panda_finger_joint1" in message and "panda_finger_joint2" in message
    assert "lock_branches=True" in message


def test_joint_beyond_the_tip_is_refused_unless_locked(close):
    """The z1's gripper joint lies beyond link06: not a serial chain to that tip."""
    with pytest.raises(ValueError, match=r"not a serial chain.*\['jointGripper'\]"):
        load_urdf(robot_urdf(Z1), tip="link06")
    chain = load_urdf(robot_urdf(Z1), tip="link06", lock_branches=True)
    full = load_urdf(robot_urdf(Z1), tip="gripperMover")
    assert chain.nq == 6 and full.nq == 7
    close("z1 total mass, gripper locked", chain.masses.sum(), full.masses.sum())


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_unsupported_joint_is_refused(tmp_path, kind):
    body = (
        link("base")
        + link("l1")
        + link("l2")
        + joint("j1", "revolute", "base", "l1")
        + joint("j2", kind, "l1", "l2", limits=False)
    )
    path = write_urdf(tmp_path, body)
    with pytest.raises(ValueError, match=r"joint type JointModel\w+ is not supported"):
        load_urdf(path, tip="l2")


def test_tip_at_the_root_is_refused():
    with pytest.raises(ValueError, match="not a serial chain to tip 'base_link'"):
        load_urdf(robot_urdf(UR5), tip="base_link")
    with pytest.raises(ValueError, match="attached to the root: the chain has no joint"):
        load_urdf(robot_urdf(UR5), tip="base_link", lock_branches=True)


def test_missing_example_robot():
    with pytest.raises(FileNotFoundError, match="example-robot-data has no"):
        example_robot_urdf("no_description/urdf/none.urdf")


# ------------------------------------------------------------------ behaviour
def test_ur5_parameters_are_copied(close):
    path = robot_urdf(UR5)
    chain = load_urdf(path, tip="tool0")
    model = pin.buildModelFromUrdf(str(path))
    assert chain.joint_types == ("revolute",) * 6
    assert chain.name == model.name
    assert chain.task_axes == (0, 1, 2)
    close("lower limits", chain.lower, model.lowerPositionLimit)
    close("upper limits", chain.upper, model.upperPositionLimit)
    close("elbow limits", [chain.lower[2], chain.upper[2]], [-np.pi, np.pi])
    close("masses", chain.masses, [model.inertias[j].mass for j in range(1, 7)])
    close("gravity", chain.gravity_vector, [0.0, 0.0, -9.81])
    close("friction", chain.friction, np.zeros(6))
    # The joint axes of the UR5's URDF, as Pinocchio parses them.
    close("axes", chain.axes, [[0, 0, 1], [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 1, 0]])


def test_name_and_gravity_options(close):
    chain = load_urdf(robot_urdf(UR5), tip="tool0", name="arm", gravity=(0.0, 0.0, 0.0))
    assert chain.name == "arm"
    close("gravity", chain.gravity_vector, np.zeros(3))


def test_tip_may_be_a_joint_frame(close):
    """The frame of the last joint as tip: the tip is that joint's frame itself."""
    path = robot_urdf(UR5)
    at_joint = load_urdf(path, tip="wrist_3_joint")
    at_tool = load_urdf(path, tip="tool0")
    close("tip rotation", at_joint.tip_rotation, np.eye(3))
    close("tip translation", at_joint.tip_translation, np.zeros(3))
    close("inertias", at_joint.inertias, at_tool.inertias)
    assert not np.allclose(at_tool.tip_translation, 0.0)


def test_panda_with_locked_fingers_keeps_their_mass(close):
    path = robot_urdf(PANDA)
    chain = load_urdf(path, tip="panda_hand", lock_branches=True)
    full = pin.buildModelFromUrdf(str(path))
    assert chain.nq == 7 and full.nv == 9
    # Every link moved by a joint, fingers included, is in the chain's 7 links.
    total = sum(full.inertias[j].mass for j in range(1, full.njoints))
    close("total mass", chain.masses.sum(), total)


def test_limits_of_prismatic_and_continuous_joints(tmp_path, close):
    body = (
        link("base")
        + link("l1")
        + link("l2")
        + link("l3")
        + joint("j1", "prismatic", "base", "l1", axis="1 0 0")
        + joint("j2", "continuous", "l1", "l2", axis="0 1 0", limits=False)
        + joint("j3", "revolute", "l2", "l3", axis="0 0 -1")
    )
    chain = load_urdf(write_urdf(tmp_path, body), tip="l3")
    assert chain.joint_types == ("prismatic", "revolute", "revolute")
    assert chain.name == "tiny"
    close("lower limits", chain.lower, [-1.0, -np.inf, -1.0])
    close("upper limits", chain.upper, [1.5, np.inf, 1.5])
    # A negative URDF axis: the unit vector is kept as given, sign included.
    close("axes", chain.axes, [[1, 0, 0], [0, 1, 0], [0, 0, -1]])


def test_round_trip_through_to_pinocchio(close):
    """load_urdf then to_pinocchio gives back the parsed model's placements and inertias."""
    path = robot_urdf(UR5)
    chain = load_urdf(path, tip="tool0")
    parsed = pin.buildModelFromUrdf(str(path))
    rebuilt, frame_id = to_pinocchio(chain)
    assert rebuilt.nq == parsed.nq == 6
    for j in range(1, 7):
        a, b = rebuilt.jointPlacements[j], parsed.jointPlacements[j]
        close(f"joint {j} placement", a.homogeneous, b.homogeneous)
        close(
            f"joint {j} inertia",
            rebuilt.inertias[j].toDynamicParameters(),
            parsed.inertias[j].toDynamicParameters(),
        )
    tool0 = parsed.frames[parsed.getFrameId("tool0")].placement
    close("tip placement", rebuilt.frames[frame_id].placement.homogeneous, tool0.homogeneous)
