"""hybridgen.derive.models: loading, locking, and clear errors for what is not supported."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.models import ModelError, build_robot, example_robot_urdf, load_urdf

from reference import PANDA_FINGERS, URDF_CHAIN


def test_panda_with_fingers_locked():
    robot = load_urdf(example_robot_urdf("panda"), "panda_hand_tcp", PANDA_FINGERS)
    assert (robot.nq, robot.nv) == (7, 7)
    assert [j.kind for j in robot.joints] == ["revolute"] * 7


def test_locked_positions_match_pinocchio_reduced_model():
    urdf = example_robot_urdf("ur5")
    robot = load_urdf(urdf, "tool0", ["wrist_3_joint"], {"wrist_3_joint": [0.7]})
    full = pin.buildModelFromUrdf(str(urdf))
    q_ref = pin.neutral(full)
    q_ref[5] = 0.7
    reduced = pin.buildReducedModel(full, [full.getJointId("wrist_3_joint")], q_ref)
    q = np.linspace(-1, 1, 5)
    a, b = robot.model.createData(), reduced.createData()
    pin.framesForwardKinematics(robot.model, a, q)
    pin.framesForwardKinematics(reduced, b, q)
    fid = reduced.getFrameId("tool0")
    assert np.allclose(a.oMf[robot.frame_id].homogeneous, b.oMf[fid].homogeneous)


def test_continuous_and_unaligned_joint_kinds():
    robot = build_robot(pin.buildModelFromXML(URDF_CHAIN), "tip")
    assert [(j.kind, j.nq) for j in robot.joints] == [
        ("continuous", 2), ("revolute", 1), ("prismatic", 1)]
    assert np.allclose(robot.joints[0].axis, [0.6, 0, 0.8])
    assert np.allclose(robot.joints[2].axis, [0.48, 0.6, 0.64])


@pytest.mark.parametrize(
    ("joint", "type_name"),
    [
        (pin.JointModelFreeFlyer(), "JointModelFreeFlyer"),
        (pin.JointModelSpherical(), "JointModelSpherical"),
        (pin.JointModelPlanar(), "JointModelPlanar"),
        (pin.JointModelSphericalZYX(), "JointModelSphericalZYX"),
        (pin.JointModelHX(0.1), "JointModelHX"),
    ],
)
def test_unsupported_joint_is_named(joint, type_name):
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "fine")
    jid = model.addJoint(jid, joint, pin.SE3.Identity(), "the_bad_one")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tool", jid, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ModelError, match=f"joint 'the_bad_one' has type {type_name}"):
        build_robot(model, "tool")


def test_floating_base_urdf_is_refused():
    model = pin.buildModelFromUrdf(str(example_robot_urdf("ur5")), pin.JointModelFreeFlyer())
    with pytest.raises(ModelError, match="joint 'root_joint' has type JointModelFreeFlyer"):
        build_robot(model, "tool0")


def test_unlocked_mimic_joint_is_refused():
    with pytest.raises(ModelError, match="joint 'panda_finger_joint2' .* has type mimic"):
        load_urdf(example_robot_urdf("panda"), "panda_hand_tcp", ["panda_finger_joint1"])


def test_bad_frame_lock_and_paths(tmp_path):
    urdf = example_robot_urdf("ur5")
    with pytest.raises(ModelError, match="no frame named 'hand'.*tool0"):
        load_urdf(urdf, "hand")
    with pytest.raises(ModelError, match="cannot lock joint 'elbow': no such joint"):
        load_urdf(urdf, "tool0", ["elbow"])
    with pytest.raises(ModelError, match="lock_positions.elbow_joint: expected 1 value"):
        load_urdf(urdf, "tool0", ["elbow_joint"], {"elbow_joint": [0.1, 0.2]})
    with pytest.raises(ModelError, match="lock_positions names joints that are not locked"):
        load_urdf(urdf, "tool0", [], {"elbow_joint": [0.1]})
    with pytest.raises(ModelError, match="URDF file not found"):
        load_urdf(tmp_path / "none.urdf", "tool0")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="cannot parse URDF"):
        load_urdf(broken, "a")
    with pytest.raises(ModelError, match="example-robot-data has no robot 'nao_typo'"):
        example_robot_urdf("nao_typo")


def test_model_hash_depends_on_what_defines_the_robot():
    urdf = example_robot_urdf("ur5")
    a = load_urdf(urdf, "tool0").model_hash
    assert a == load_urdf(urdf, "tool0").model_hash
    assert a != load_urdf(urdf, "ee_link").model_hash
    assert a != load_urdf(urdf, "tool0", ["wrist_3_joint"]).model_hash
