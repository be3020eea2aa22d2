"""Chains from URDF files, through Pinocchio's parser, and chains back to Pinocchio.

`load_urdf(path, tip=...)` parses the file with Pinocchio, keeps the joints on
the path from the root to the `tip` frame, and copies Pinocchio's joint
placements, axes and (already lumped) link inertias into a `Chain`. Joints that
branch off that path (fingers of a gripper, say) are refused unless
`lock_branches=True`, which fixes them at their neutral position and lumps their
links into the chain (Pinocchio's `buildReducedModel`).

`to_pinocchio(chain)` builds the equivalent Pinocchio model; the tests use it
as the independent reference for the chain dynamics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .chain import Chain

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_REVOLUTE_UNBOUNDED = {"JointModelRUBX": 0, "JointModelRUBY": 1, "JointModelRUBZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}
_UNALIGNED = {
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelRevoluteUnboundedUnaligned": "revolute",
    "JointModelPrismaticUnaligned": "prismatic",
}


def _pinocchio():
    import pinocchio

    return pinocchio


def _single_joint_model(joint):
    """A Pinocchio model holding only `joint`, to get its neutral configuration."""
    pin = _pinocchio()
    model = pin.Model()
    model.addJoint(0, joint, pin.SE3.Identity(), "joint")
    return model


def _joint_axis(joint) -> tuple[str, np.ndarray]:
    """Joint type and unit axis of a one-DOF Pinocchio joint model."""
    short = joint.shortname()
    unit = np.eye(3)
    if short in _REVOLUTE:
        return "revolute", unit[_REVOLUTE[short]]
    if short in _REVOLUTE_UNBOUNDED:
        return "revolute", unit[_REVOLUTE_UNBOUNDED[short]]
    if short in _PRISMATIC:
        return "prismatic", unit[_PRISMATIC[short]]
    if short in _UNALIGNED:
        # The axis is the motion subspace S = [linear; angular] at the neutral position.
        data = joint.createData()
        joint.calc(data, _pinocchio().neutral(_single_joint_model(joint)))
        subspace = np.asarray(data.S).reshape(6)
        kind = _UNALIGNED[short]
        return kind, (subspace[3:] if kind == "revolute" else subspace[:3]).copy()
    raise ValueError(
        f"joint type {short} is not supported: a chain has revolute and prismatic joints only"
    )


def _serial_path(model, frame_id: int) -> list[int]:
    """Joint ids from the root to the frame's parent joint."""
    path = []
    joint = model.frames[frame_id].parentJoint
    while joint != 0:
        path.append(joint)
        joint = model.parents[joint]
    return path[::-1]


def _lock_off_path(model, path: list[int], lock_branches: bool, tip: str):
    off_path = [j for j in range(1, model.njoints) if j not in path]
    if not off_path:
        return model
    names = [model.names[j] for j in off_path]
    if not lock_branches:
        raise ValueError(
            f"the model is not a serial chain to tip {tip!r}: joints {names} branch off the "
            "path from the root to the tip; pass lock_branches=True to fix them at their "
            "neutral position, or choose another tip"
        )
    pin = _pinocchio()
    return pin.buildReducedModel(model, off_path, pin.neutral(model))


def load_urdf(path, tip: str, *, lock_branches: bool = False, gravity=None, name=None) -> Chain:
    """Build a `Chain` from a URDF file, from its root to the frame (link) `tip`.

    Parameters
    ----------
    path: the URDF file.
    tip: the name of the end-effector frame (a link or joint name of the file).
    lock_branches: fix joints off the root-to-tip path at their neutral position
        instead of refusing the model.
    gravity: gravity vector (default Pinocchio's (0, 0, -9.81)).
    name: the chain's label (default the robot's name).

    Raises
    ------
    FileNotFoundError: the file does not exist.
    ValueError: the file is not valid URDF, `tip` is not one of its frames, the
        model is not a serial chain to `tip` (see `lock_branches`), or it has a
        joint that is neither revolute nor prismatic.
    """
    pin = _pinocchio()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as error:  # Pinocchio raises plain RuntimeErrors or ValueErrors
        raise ValueError(f"{path} is not a valid URDF file: {error}") from error
    if not model.existFrame(tip):
        frames = sorted({f.name for f in model.frames})
        raise ValueError(f"tip {tip!r} is not a frame of {path.name}; its frames are {frames}")
    model = _lock_off_path(model, _serial_path(model, model.getFrameId(tip)), lock_branches, tip)
    frame = model.frames[model.getFrameId(tip)]
    joints = _serial_path(model, model.getFrameId(tip))
    if not joints:
        raise ValueError(f"tip {tip!r} is attached to the root: the chain has no joint")
    types, axes = zip(*(_joint_axis(model.joints[j]) for j in joints), strict=True)
    placements = [model.jointPlacements[j] for j in joints]
    inertias = [model.inertias[j] for j in joints]
    # Continuous joints have nq = 2 in Pinocchio and infinite limits in the URDF.
    lower = [
        model.lowerPositionLimit[model.idx_qs[j]] if model.nqs[j] == 1 else -np.inf for j in joints
    ]
    upper = [
        model.upperPositionLimit[model.idx_qs[j]] if model.nqs[j] == 1 else np.inf for j in joints
    ]
    return Chain(
        types,
        np.array(axes),
        np.array([p.rotation for p in placements]),
        np.array([p.translation for p in placements]),
        np.array([i.mass for i in inertias]),
        np.array([i.lever for i in inertias]),
        np.array([i.inertia for i in inertias]),
        tip_rotation=frame.placement.rotation,
        tip_translation=frame.placement.translation,
        gravity_vector=np.asarray(model.gravity.linear) if gravity is None else gravity,
        lower=lower,
        upper=upper,
        name=name or model.name,
    )


def example_robot_urdf(relative_path: str) -> Path:
    """Path of a URDF shipped by the `example-robot-data` package (the `robots` extra).

    `relative_path` is relative to its `robots` folder, e.g.
    "ur_description/urdf/ur5_robot.urdf".
    """
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as error:
        raise ModuleNotFoundError(
            "example-robot-data is not installed: pip install 'reachkit[robots]'"
        ) from error
    path = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")) / relative_path
    if not path.is_file():
        raise FileNotFoundError(f"example-robot-data has no {relative_path} (looked at {path})")
    return path


def to_pinocchio(chain: Chain):
    """The Pinocchio model of `chain` and the id of its tip frame.

    Friction is not part of Pinocchio's dynamics (its `rnea` ignores it); add
    `chain.friction * qd` when comparing.
    """
    pin = _pinocchio()
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(chain.gravity_vector), np.zeros(3))
    parent = 0
    for i, joint_type in enumerate(chain.joint_types):
        axis = np.asarray(chain.axes[i])
        joint = (
            pin.JointModelRevoluteUnaligned(axis)
            if joint_type == "revolute"
            else pin.JointModelPrismaticUnaligned(axis)
        )
        placement = pin.SE3(
            np.asarray(chain.placement_rotations[i]), np.asarray(chain.placement_translations[i])
        )
        parent = model.addJoint(
            parent,
            joint,
            placement,
            f"joint{i}",
            np.zeros(1),
            np.zeros(1),
            np.atleast_1d(np.asarray(chain.lower[i])),
            np.atleast_1d(np.asarray(chain.upper[i])),
        )
        inertia = pin.Inertia(
            float(chain.masses[i]), np.asarray(chain.coms[i]), np.asarray(chain.inertias[i])
        )
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
    tip = pin.SE3(np.asarray(chain.tip_rotation), np.asarray(chain.tip_translation))
    frame_id = model.addFrame(pin.Frame("tip", parent, 0, tip, pin.FrameType.OP_FRAME))
    return model, frame_id
