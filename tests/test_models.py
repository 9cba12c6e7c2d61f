"""hybridgen.derive.models: loading, locking, and clear errors for what is not supported."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import generate
from hybridgen.derive.models import ModelError, build_robot, example_robot_urdf, load_urdf
from hybridgen.derive.task import load_task
from hybridgen.runtime import load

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
    # Same model, same algorithm: equal to roundoff (entries O(1) m).
    assert np.allclose(a.oMf[robot.frame_id].homogeneous, b.oMf[fid].homogeneous, rtol=0,
                       atol=1e-14)


def test_continuous_and_unaligned_joint_kinds():
    robot = build_robot(pin.buildModelFromXML(URDF_CHAIN), "tip")
    assert [(j.kind, j.nq) for j in robot.joints] == [
        ("continuous", 2), ("revolute", 1), ("prismatic", 1)]
    # Unit axes as written in the URDF: equal to the rounding of the decimals.
    assert np.allclose(robot.joints[0].axis, [0.6, 0, 0.8], rtol=0, atol=1e-15)
    assert np.allclose(robot.joints[2].axis, [0.48, 0.6, 0.64], rtol=0, atol=1e-15)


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


# An anisotropic payload with products of inertia, written in the task file's order
# [ixx, iyy, izz, ixy, ixz, iyz] (derive/task.py), off-centre.
PAYLOAD_MASS = 0.7
PAYLOAD_COM = [0.03, -0.02, 0.05]
PAYLOAD_INERTIA = [0.011, 0.017, 0.023, 0.002, -0.003, 0.001]


def _payload_reference(ordered_as: tuple[int, ...]) -> pin.Model:
    """The UR5 with the payload appended by Pinocchio (appendBodyToJoint at the tool frame's
    placement), its inertia built here from the task-file numbers read in ``ordered_as``."""
    model = pin.buildModelFromUrdf(str(example_robot_urdf("ur5")))
    ixx, iyy, izz, ixy, ixz, iyz = (PAYLOAD_INERTIA[i] for i in ordered_as)
    inertia = pin.Inertia(PAYLOAD_MASS, np.array(PAYLOAD_COM),
                          np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    frame = model.frames[model.getFrameId("tool0")]
    model.appendBodyToJoint(frame.parentJoint, inertia, frame.placement)
    return model


def test_task_payload_matches_pinocchio_append_body(tmp_path):
    """[robot.payload] in a task file -> the derived M and h equal Pinocchio's for the UR5 with
    that body appended, 1e-12 relative (exact algebra, measured 6e-16) on 50 states; the same
    numbers read as [ixx, ixy, iyy, ixz, iyz, izz] (Pinocchio's order) differ by > 1e-3
    (measured 6e-3), so a component-order mistake cannot pass."""
    import casadi as cs

    from hybridgen.derive import robot as R
    from hybridgen.derive.task import load_task

    from reference import random_states, rel_err

    text = (f'name = "ur5_payload"\n[robot]\nexample_robot_data = "ur5"\nframe = "tool0"\n'
            f"[robot.payload]\nmass = {PAYLOAD_MASS}\ncom = {PAYLOAD_COM}\n"
            f"inertia = {PAYLOAD_INERTIA}\n")
    (tmp_path / "ur5_payload.toml").write_text(text)
    robot = load_task(tmp_path / "ur5_payload.toml").robot
    fn = R.build_dynamics(robot).fn
    good = _payload_reference((0, 1, 2, 3, 4, 5))
    wrong = _payload_reference((0, 3, 1, 4, 5, 2))
    Q, V, _ = random_states(robot, 50, seed=8)
    worst, gap = 0.0, np.inf
    for q, v in zip(Q, V, strict=True):
        out = fn(q=cs.DM(q), q_dot=cs.DM(v))
        M, h = np.asarray(out["M"]), np.asarray(out["h"]).ravel()
        for model, ours_vs in ((good, "good"), (wrong, "wrong")):
            data = model.createData()
            M_ref = pin.crba(model, data, q)
            M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
            err = max(rel_err(M, M_ref), rel_err(h, pin.nonLinearEffects(model, data, q, v)))
            if ours_vs == "good":
                worst = max(worst, err)
            else:
                gap = min(gap, err)
    assert worst < 1e-12, worst
    assert gap > 1e-3, gap


# --- physics validated at codegen (load_urdf): each broken number is named by link/joint ---

def _chain_urdf(l1: str = '<mass value="1.0"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>',
                l2: str = '<mass value="0.5"/><inertia ixx="0.004" iyy="0.004" izz="0.002"/>',
                base: str = "", axis1: str = "0 0 1", origin1: str = "0 0 0.1",
                j2: str = 'type="revolute"><axis xyz="0 1 0"/>',
                j2_origin: str = "0.3 0 0", extra: str = "",
                limit2: str = '<limit lower="-2" upper="2" effort="10" velocity="2"/>') -> str:
    """A two-link arm: base -j1 (revolute, axis1)-> l1 -j2-> l2 -fixed-> tip. Each argument
    replaces one field, so each test breaks exactly one thing."""
    limit = '<limit lower="-2" upper="2" effort="10" velocity="2"/>'
    return f"""<?xml version="1.0"?>
<robot name="chain">
  <link name="base">{f"<inertial>{base}</inertial>" if base else ""}</link>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/>{l1}</inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0.02 0"/>{l2}</inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="{origin1}"/><axis xyz="{axis1}"/>{limit}</joint>
  <joint name="j2" {j2}<parent link="l1"/><child link="l2"/>
    <origin xyz="{j2_origin}"/>{limit2}</joint>
  <joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.2 0 0"/></joint>{extra}
</robot>
"""


def _write(tmp_path, text: str):
    path = tmp_path / "chain.urdf"
    path.write_text(text)
    return path


def test_valid_chain_loads(tmp_path):
    robot = load_urdf(_write(tmp_path, _chain_urdf()), "tip")
    assert robot.nv == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"l1": '<mass value="-1"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/mass: must be >= 0, got -1.0"),
        ({"l1": '<mass value="nan"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/mass: 'value' must be finite, got 'nan'"),
        ({"l2": '<mass value="inf"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l2' inertial/mass: 'value' must be finite, got 'inf'"),
        ({"l1": '<mass value="1 kg"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/mass: 'value' must be 1 number"),
        ({"l1": '<mass/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/mass: missing attribute 'value'"),
        ({"l1": '<mass value="1"/><inertia ixx="-0.01" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/inertia: not positive semi-definite"),
        ({"l1": '<mass value="1"/><inertia ixx="0.01" ixy="0.05" iyy="0.02" izz="0.02"/>'},
         "link 'l1' inertial/inertia: not positive semi-definite"),
        ({"l2": '<mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="nan"/>'},
         "link 'l2' inertial/inertia: 'izz' must be finite"),
        ({"axis1": "0 0 0"}, "joint 'j1' axis: xyz is the zero vector"),
        ({"axis1": "0 nan 1"}, "joint 'j1' axis: 'xyz' must be finite"),
        ({"axis1": "0 1"}, "joint 'j1' axis: 'xyz' must be 3 number"),
        ({"origin1": "0 0 inf"}, "joint 'j1' origin: 'xyz' must be finite"),
        ({"limit2": '<limit lower="1.8" upper="-1.8" effort="10" velocity="2"/>'},
         r"joint 'j2' limit: lower 1.8 > upper -1.8 \(swapped\?\)"),
        ({"limit2": '<limit lower="-1" upper="nan" effort="10" velocity="2"/>'},
         "joint 'j2' limit: 'upper' must be finite"),
        # effort and velocity (hold-out pass 3: urdfdom's "not a valid URDF model" named no
        # joint for NaN, inf or text, and "min_effort > max_effort" for a negative value)
        ({"limit2": '<limit lower="-1" upper="1" effort="nan" velocity="2"/>'},
         "joint 'j2' limit: 'effort' must be finite, got 'nan'"),
        ({"limit2": '<limit lower="-1" upper="1" effort="10" velocity="fast"/>'},
         "joint 'j2' limit: 'velocity' must be 1 number"),
        ({"limit2": '<limit lower="-1" upper="1" effort="-10" velocity="2"/>'},
         "joint 'j2' limit: 'effort' must be >= 0, got -10"),
        # l2 massless: j2 carries nothing, M_22 = 0 at every configuration.
        ({"l2": '<mass value="0"/><inertia ixx="0" iyy="0" izz="0"/>'},
         "joint 'j2' moves no inertia .*links l2, tip"),
        # j2 coaxial with j1 and l1 massless: M = [[I, I], [I, I]], singular with a non-zero
        # diagonal.
        ({"l1": '<mass value="0"/><inertia ixx="0" iyy="0" izz="0"/>',
          "j2": 'type="revolute"><axis xyz="0 0 1"/>', "j2_origin": "0 0 0"},
         "the joint-space inertia M is singular at the neutral configuration"),
    ],
    ids=["negative_mass", "nan_mass", "inf_mass", "mass_not_a_number", "mass_missing",
         "negative_moment", "indefinite", "nan_inertia",
         "zero_axis", "nan_axis", "short_axis", "inf_origin", "swapped_limits", "nan_limit",
         "nan_effort", "velocity_not_a_number", "negative_effort",
         "massless_moving_body",
         "singular_M"],
)
def test_unphysical_urdf_is_refused(tmp_path, kwargs, message):
    """Every number a rigid body cannot have is a ModelError naming the link or joint and the
    field, before any code is derived."""
    with pytest.raises(ModelError, match=message):
        load_urdf(_write(tmp_path, _chain_urdf(**kwargs)), "tip")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"l2": '<mass value="1"/><inertia ixx="0.001" iyy="0.001" izz="0.01"/>'},
     "link 'l2' inertial/inertia: principal moments .* violate the triangle inequality"),
    ({"l1": '<mass value="0"/><inertia ixx="0.01" iyy="0.02" izz="0.02"/>'},
     "link 'l1' inertial: rotational inertia .* without mass"),
], ids=["triangle", "inertia_without_mass"])
def test_inconsistent_but_semidefinite_inertia_loads_with_a_warning(tmp_path, kwargs, message):
    """Stock models (allegro, romeo, pr2, bolt) carry these: M stays positive semi-definite, so
    the model loads and the user is told which link."""
    with pytest.warns(UserWarning, match=message):
        load_urdf(_write(tmp_path, _chain_urdf(**kwargs)), "tip")


def test_what_is_physical_or_irrelevant_loads(tmp_path):
    """A point mass (zero inertia about its centre), a massless frame link (tip) and an
    unphysical inertia on a link welded to the fixed base (never in M; stock models have such
    bases) are accepted."""
    point = '<mass value="0.5"/><inertia ixx="0" iyy="0" izz="0"/>'
    welded = '<mass value="1"/><inertia ixx="0" iyy="0" izz="3e-6"/>'
    robot = load_urdf(_write(tmp_path, _chain_urdf(l2=point, base=welded)), "tip")
    assert robot.nv == 2


def test_mimic_on_a_fixed_joint_is_ignored_with_a_warning(tmp_path):
    extra = """
  <link name="finger"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5"/></inertial></link>
  <joint name="finger_joint" type="fixed"><parent link="l2"/><child link="finger"/>
    <mimic joint="j2" multiplier="-1" offset="0"/></joint>"""
    with pytest.warns(UserWarning, match=r"<mimic> ignored on fixed joint\(s\) finger_joint"):
        robot = load_urdf(_write(tmp_path, _chain_urdf(extra=extra)), "tip")
    assert robot.nv == 2


def test_stock_talos_arm_with_fixed_mimics_loads():
    """example-robot-data's talos_left_arm.urdf puts <mimic> on four fixed gripper joints;
    they used to be refused with advice ("lock it") that a fixed joint cannot follow."""
    urdf = example_robot_urdf("talos_data/robots/talos_left_arm.urdf")
    with pytest.warns(UserWarning, match="gripper_left_inner_double_joint"):
        robot = load_urdf(urdf, "arm_left_7_link")
    assert robot.nv >= 7


def test_lock_entries_are_checked():
    urdf = example_robot_urdf("ur5")
    with pytest.raises(ModelError, match="lock: joints are named by strings, got 1"):
        load_urdf(urdf, "tool0", [1])
    with pytest.raises(ModelError, match=r"lock_positions.elbow_joint: expected 1 number\(s\)"):
        load_urdf(urdf, "tool0", ["elbow_joint"], {"elbow_joint": ["a"]})
    with pytest.raises(ModelError, match="lock_positions.elbow_joint: must be finite"):
        load_urdf(urdf, "tool0", ["elbow_joint"], {"elbow_joint": [float("nan")]})
    # a joint listed twice: Pinocchio's ValueError named no field (hold-out pass 3)
    with pytest.raises(ModelError, match=r"lock: joint\(s\) \['elbow_joint'\] listed more "):
        load_urdf(urdf, "tool0", ["elbow_joint", "elbow_joint"])


@pytest.mark.parametrize(("robot", "frame", "renamed", "parent"), [
    ("so100", "gripper", "gripper#joint", "wrist_roll"),
    ("z1", "gripperStator", "gripperStator#fixed_joint", "joint6"),
])
def test_a_name_shared_by_a_link_and_a_joint_means_the_link(robot, frame, renamed, parent):
    """so100's link 'gripper' and the joint 'gripper' that moves its jaw, z1's link
    'gripperStator' and the fixed joint to it: Pinocchio's getFrameId refused the name
    ("Several frames match", a ValueError out of build_robot). The link keeps it (its BODY
    frame, carried by its parent joint), the other frame is renamed with a warning."""
    with pytest.warns(UserWarning, match=f"renamed '{renamed}'"):
        r = load_urdf(example_robot_urdf(robot), frame)
    fr = r.model.frames[r.frame_id]
    assert fr.name == frame and fr.type == pin.FrameType.BODY
    assert r.model.names[fr.parentJoint] == parent
    assert r.model.getFrameId(frame) == r.frame_id  # every plant's lookup by name
    assert [f.name for f in r.model.frames].count(renamed) == 1


def test_a_joint_without_a_limit_tag_generates(tmp_path):
    """A continuous joint with no <limit> tag (URDF allows it): Pinocchio holds infinite
    velocity and effort limits, which the C joint table printed as `inf` (an undeclared
    identifier: codegen died in its stack-usage build, a hold-out URDF); now no limit (None in
    the manifest, INFINITY in C), and the code compiles, loads and runs."""
    (tmp_path / "arm.urdf").write_text(
        _chain_urdf(j2='type="continuous"><axis xyz="0 1 0"/>', limit2=""))
    (tmp_path / "arm.toml").write_text('name = "nolimit"\n[robot]\nurdf = "arm.urdf"\n'
                                       'frame = "tip"\n[codegen]\nfunctions = ["dynamics"]\n')
    generate(load_task(tmp_path / "arm.toml"), tmp_path / "gen" / "nolimit")
    folder = tmp_path / "gen" / "nolimit"
    joints = json.loads((folder / "manifest.json").read_text())["robot"]["joints"]
    assert joints[1]["kind"] == "continuous"
    assert joints[1]["limits"] == {"lower": None, "upper": None, "velocity": None, "effort": None}
    assert "INFINITY, INFINITY, INFINITY, INFINITY}" in (folder / "nolimit.c").read_text()
    out = load(folder)["dynamics"](q=np.array([0.3, 1.0, 0.0]), q_dot=np.zeros(2))
    assert np.isfinite(out["M"]).all()


def test_odd_arm_matches_pinocchio_on_the_raw_urdf():
    """tasks/odd_arm.toml (an off-origin base, a rotated fixed joint mid-chain, axes -z, 0 2 0,
    1 1 0 and -y, a prismatic joint along -x, a continuous joint, a 1e-6 kg link beside one
    of 50-80 kg m^2): every generated function against a Pinocchio model built from the URDF
    directly (buildModelFromUrdf, not hybridgen's loader) on 200 seeded states; and q + 2 pi k
    on every revolute joint leaves the outputs unchanged. Measured (relative, or absolute
    below 1): M 7.5e-16, h 1.9e-15, J_dot q_dot 1.7e-15, Y 6.8e-16, C q_dot 6.0e-15,
    M_dot - 2C skew 1.5e-14, R(X) 9.3e-15, wrapped 7.6e-15."""
    root = Path(__file__).resolve().parents[1]
    model = pin.buildModelFromUrdf(str(root / "tasks" / "robots" / "odd_arm.urdf"))
    data, fid = model.createData(), model.getFrameId("tool")
    module = load(root / "generated" / "odd_arm")
    rng = np.random.default_rng(3)
    worst: dict[str, float] = {}

    def record(key: str, ours: np.ndarray, theirs: np.ndarray) -> None:
        worst[key] = max(worst.get(key, 0.0),
                         float(np.linalg.norm(ours - theirs) / max(np.linalg.norm(theirs), 1.0)))

    for _ in range(200):
        angles = rng.uniform(-np.pi, np.pi, 6)
        q = np.array([*angles[:2], rng.uniform(-0.1, 0.2), angles[3], np.cos(angles[4]),
                      np.sin(angles[4]), angles[5]])
        v, a = rng.standard_normal(6), rng.standard_normal(6)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        oMf = data.oMf[fid].homogeneous.copy()
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        Jdqd = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED) @ v
        dyn = module["dynamics"](q=q, q_dot=v)
        for key, ref in (("M", M), ("h", pin.nonLinearEffects(model, data, q, v)),
                         ("g", pin.computeGeneralizedGravity(model, data, q)), ("oMf", oMf),
                         ("J", J), ("J_dot_q_dot", Jdqd)):
            record(key, dyn[key], ref)
        record("tau", module["inverse_dynamics"](q=q, q_dot=v, q_ddot=a)["tau"],
               pin.rnea(model, data, q, v, a))
        record("Y", module["regressor"](q=q, q_dot=v, q_ddot=a)["Y"],
               pin.computeJointTorqueRegressor(model, data, q, v, a))
        cor = module["coriolis"](q=q, q_dot=v)
        record("C q_dot", cor["C"] @ v, pin.computeCoriolisMatrix(model, data, q, v) @ v)
        record("M_dot - C - C^T", cor["M_dot"] - cor["C"] - cor["C"].T, np.zeros((6, 6)))
        pose = module["euler_pose"](q=q)
        record("R(X)", pin.rpy.rpyToMatrix(pose["X"][3:]), oMf[:3, :3])
        record("P J_A", pose["P"] @ pose["J_A"], J)
        wrapped = q.copy()
        wrapped[[0, 1, 3, 6]] += 2 * np.pi * rng.integers(-3, 4, 4)
        again = module["dynamics"](q=wrapped, q_dot=v)
        for key in ("M", "h", "g", "oMf", "J", "J_dot_q_dot"):
            record("wrapped", again[key], dyn[key])
        assert module["dynamics"].last_status == 0
    assert max(worst.values()) <= 1e-12, worst


BAXTER_LEFT_LOCK = ["head_pan", "l_gripper_l_finger_joint", "l_gripper_r_finger_joint",
                    "r_gripper_l_finger_joint", "r_gripper_r_finger_joint",
                    *(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))]


def test_baxter_left_arm_out_of_its_tree_against_pinocchio(tmp_path):
    """A hold-out robot (pass 3): Baxter's left arm, 7 joints with offset wrists, out of a
    19-joint tree whose <mimic> gripper fingers are locked (unlocked, they are refused: the
    mimic test above), generated and called: M, h, g, the frame pose, J and J̇q̇ of
    ``dynamics`` equal Pinocchio's reduced model's on 50 random states (1e-12 relative;
    measured 1.3e-15)."""
    try:
        urdf = example_robot_urdf("baxter")
    except ModelError as exc:
        pytest.skip(f"example-robot-data without baxter: {exc}")
    path = tmp_path / "baxter_left.toml"
    path.write_text(f'name = "baxter_left"\n[robot]\nurdf = "{urdf}"\nframe = "left_gripper"\n'
                    f"lock = {json.dumps(BAXTER_LEFT_LOCK)}\n")
    task = load_task(path)
    assert task.robot.nv == 7
    fn = load(generate(task, tmp_path / "baxter_left"))["dynamics"]
    full = pin.buildModelFromUrdf(str(urdf))
    model = pin.buildReducedModel(full, [full.getJointId(j) for j in BAXTER_LEFT_LOCK],
                                  pin.neutral(full))
    data, frame = model.createData(), model.getFrameId("left_gripper")
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(50):
        q, v = rng.uniform(-3, 3, 7), rng.uniform(-2, 2, 7)
        out = fn(q=q, q_dot=v)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, data, q, v, np.zeros(7))
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        pose = data.oMf[frame].homogeneous
        pin.forwardKinematics(model, data, q, v, np.zeros(7))
        pin.updateFramePlacements(model, data)
        a = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        for key, ref in (("M", M), ("h", h), ("g", g), ("oMf", pose), ("J", J),
                         ("J_dot_q_dot", a.vector)):
            worst = max(worst, np.abs(out[key] - ref).max() / max(1.0, np.abs(ref).max()))
    assert worst < 1e-12, worst
