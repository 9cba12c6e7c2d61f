"""Paper 000, Sec. 6: several arms hold one object through joints in their grippers (the
dual-arm workcell of Figs. 3-8): the task tables ``[[robots]]`` and ``[object]``, the workcell's
combined model (13) on CasADi SX, the decoupled law (21) with (24)-(25) on the object, the
distribution of f to the arms' torques and the Fig. 5 force loop with the sensors between the
flanges and the grippers (the numeric twin: ``hybridgen.runtime.simulation.dual_arm``).

A task file::

    [[robots]]                       # one entry per arm, at least two
    name = "left"                    # suffix of its ports (B_left, f_sensor_left)
    urdf = "robots/scara_left.urdf"  # relative to the task file
    base = { xyz = [0, 0, 0], rpy = [0, 0, 0] }   # the URDF root in the workcell (world)
    flange = "scara_left_flange"     # the arm's end frame; the 6-axis sensor sits below it
    gripper = "hinge"                # "hinge" (a passive revolute joint) or "rigid"
    axis = [1, 0, 0]                 # hinge axis, flange frame (unit)
    offset = [0, 0, -0.05]           # the hinge's (or rigid grip's) point, flange frame (m)
    effort_limits = { scara_left_shoulder = 40.0 }   # optional, this arm's URDF joint names
    [object]
    mass = 0.5                       # kg
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]   # kg m^2 about the centre of mass, object axes
    grips = [[0, 0.2, 0], [0, -0.2, 0]]        # robot i's grip point, object frame (m)
    contact_points = [[0, 0.3, 0], [0, -0.3, 0]]   # object vertices on the faces (m)
    contact_normals = [[0, 0.3, -1], [1, -0.2, 0.3]]   # world, the way the object pushes

The object frame sits at the centre of mass; each gripper is mounted so that at hinge angle 0
the flange axes are the object's axes (the grip point ``grips[i]`` is robot i's hinge point).
The q (and q_dot) of the workcell: per robot in order, its joints then its hinge angle
(rigid: none); the hinges are passive (tau = 0 there).

Model (Plücker coordinates at the workcell origin, world axes, linear rows first). Arm i reaches
the object through G_i = [J_i  s_i] (6 x n_i + 1; rigid: J_i), J_i its flange's WORLD Jacobian,
s_i = [p_h x h; h] the hinge twist; E_i = [1 0] (n_i x columns), G_i^+ = (G_i^T G_i)^-1 G_i^T
(Cholesky, guarded), B_i = G_i^{+T} E_i^T (6 x n_i):

    Lambda_0 = sum_i B_i M_i B_i^T + Lambda_0o                         (000 Sec. 6, 13)
    mu_0 + p_0 = sum_i (B_i h_i - B_i M_i B_i^T c_i) + theta x* Lambda_0o theta - Lambda_0o a_g
    f = sum_i B_i tau_i,   c_i = J_dot_i q_dot_i + (J_i q_dot_i) x s_i phi_dot_i

with theta = G_1 [q_dot_1; phi_dot_1] the object's twist. Where every G_i is 6 x 5 with one
range (parallel hinges: checked at configuration time), the object moves in 5 DoF and the
workcell has a *structural constraint* N_b = null(G_1^T) (6 x 1, Householder), with
N_b^T theta_dot = N_b^T c_1, handled in the law as a contact with Phi_e = 0. The contacts:
N_c = [n_k; p_k x n_k] (6 x r) at the vertices p_k, N = [N_c N_b].

Law (21) with Phi_e = 0 (``workcell_control``), theta_dot_0 = N (N^T N)^-1 d the particular
acceleration of N^T theta_dot = d = [-N_dot_c^T theta; N_b^T c_1]:

    f = Lambda_0 Omega_m(Lambda_0^-1) theta'_u + N_c alpha_cmd + mu_0 + p_0 + Lambda_0 theta_dot_0
    Omega_m(Lambda_0^-1) = 1 - Lambda_0^-1 N (N^T Lambda_0^-1 N)^-1 N^T   ((7) of 000, T-free)
    theta'_u = theta_dot_ref + k_v (theta_ref - theta)

(N_c alpha_cmd = Omega_f(Lambda_0) N_c alpha_cmd: N_c lies in range N.) The Fig. 5 loop:
alpha_cmd = alpha_d + k_f (alpha_d - alpha_meas); the sensors read f_sensor_i, the wrench arm i
applies through its gripper (flange frame, at the flange); their sum at the origin minus the
object's own terms, f'_meas = sum_i X_i^* f_sensor_i - (mu_0o + p_0o) - Lambda_0o theta_dot_0,
is filtered through Omega_f(Lambda_0o): [alpha_meas; alpha_b] = (N^T Lambda_0o^-1 N)^-1
N^T Lambda_0o^-1 f'_meas. The monitor of Figs. 6-7: theta^T Omega_f(Lambda_0o) f'_meas
= theta^T N_c alpha_meas (N_b^T theta = 0 identically).

Distribution (two robots, the documented choice): the minimum-norm [tau_1; tau_2] with
B_1 tau_1 + B_2 tau_2 = f up to N_b (the structure carries that component) and the squeeze
u^T (F_1 - F_2) / 2 = ``squeeze`` (F_i the force part of B_i tau_i, u the unit object axis from
grip 2 to grip 1): with A (7 x 8) these rows and P = 1 - n n^T (n = [N_b; 0]),
tau = A^T P (P A A^T P + n n^T)^-1 P [f; squeeze].
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as cs
import numpy as np
import pinocchio as pin

from .errors import TaskError
from .linalg import Cholesky, householder_complement_with_ratio, min_ratio
from .models import ModelError, Robot, build_robot, load_urdf
from .ports import Derivation, Derived, Port, Signature
from .robot import (
    PORT_Q,
    PORT_Q_DOT,
    PORT_TAU_UNSATURATED,
    SymbolicRobot,
    effort_limits,
    joint_damping,
)
from .schema import REQUIRED, Key
from .spatial import cross, rotation_about_axis, skew, sx

if TYPE_CHECKING:
    from .task import Task

NAME = "string [a-z][a-z0-9_]*"
ROBOT_KEYS = {
    "name": Key(NAME, "", REQUIRED, "the arm's name: its ports are suffixed with it"),
    "urdf": Key("string (path)", "", REQUIRED, "the arm's URDF, relative to the task file"),
    "base": Key("table {xyz = 3 numbers, rpy = 3 numbers}", "m, rad", "identity",
                "pose of the URDF's root in the workcell (world) frame"),
    "flange": Key("string", "", REQUIRED, "the arm's end frame; its 6-axis sensor sits between "
                  "it and the gripper"),
    "gripper": Key('"hinge" or "rigid"', "", REQUIRED,
                   "the joint in the gripper between the flange and the object"),
    "axis": Key("3 numbers", "", "required for a hinge", "hinge axis, flange frame (unit)"),
    "offset": Key("3 numbers", "m", "[0, 0, 0]",
                  "the hinge's point (rigid: the grip point), flange frame"),
    "effort_limits": Key("table {joint = number > 0}", "N m, N", "the URDF's",
                         "this arm's joints, by its URDF's names (an arm from the same URDF "
                         "has its own): overrides the URDF's effort limit (inf: none)"),
    "damping": Key("number >= 0, or table {joint = number}", "N m s/rad, N s/m", "20/s M_ii",
                   "D of tau_safe = g(q) - D q_dot on this arm's joints, by its URDF's names"),
}
OBJECT_KEYS = {
    "mass": Key("number > 0", "kg", REQUIRED, "the held object's mass"),
    "inertia": Key("6 numbers [ixx, iyy, izz, ixy, ixz, iyz]", "kg m^2", REQUIRED,
                   "about the centre of mass, object axes"),
    "grips": Key("list of 3-vectors, one per robot", "m", REQUIRED,
                 "robot i's grip (hinge) point, object frame (origin at the centre of mass)"),
    "contact_points": Key("list of 3-vectors", "m", REQUIRED,
                          "the object's vertices on the environment's faces, object frame"),
    "contact_normals": Key("list of 3-vectors", "", REQUIRED,
                           "world face normals, the way the object pushes (normalised)"),
}
GRIPPERS = ("hinge", "rigid")
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class ArmSpec:
    """One arm of ``[[robots]]``: its ``robot`` (own model, base applied, frame = flange)."""

    name: str
    urdf: str
    robot: Robot
    gripper: str
    axis: np.ndarray | None  # 3, unit, flange frame (None: rigid)
    offset: np.ndarray       # 3, flange frame (m)

    @property
    def columns(self) -> int:
        """Columns of G_i: the arm's joints plus its hinge."""
        return self.robot.nv + (self.gripper == "hinge")


@dataclass(frozen=True)
class WorkcellSpec:
    """The arms, the object (``mass``, ``inertia`` 3 x 3 about the COM, ``grips`` k x 3) and
    its contacts (``points`` r x 3 object frame, ``normals`` r x 3 world, unit); ``robot`` is
    the whole workcell as one Pinocchio tree (arms, hinges, the object on robot 1's gripper,
    frame "object"), whose q and joints the generated functions use."""

    arms: tuple[ArmSpec, ...]
    mass: float
    inertia: np.ndarray
    grips: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    robot: Robot

    @property
    def rank(self) -> int:
        return int(self.points.shape[0])

    def offsets(self) -> list[int]:
        """Robot i's first index in the workcell's q (and q_dot)."""
        out, k = [], 0
        for arm in self.arms:
            out.append(k)
            k += arm.columns
        return out

    def describe(self) -> dict[str, Any]:
        """The manifest's "workcell" entry."""
        return {
            "robots": [{"name": a.name, "urdf": a.urdf, "flange": a.robot.frame,
                        "gripper": a.gripper,
                        "axis": None if a.axis is None else a.axis.tolist(),
                        "offset": a.offset.tolist(), "q_offset": k}
                       for a, k in zip(self.arms, self.offsets(), strict=True)],
            "object": {"mass": self.mass, "inertia": self.inertia.tolist(),
                       "grips": self.grips.tolist(), "contact_points": self.points.tolist(),
                       "contact_normals": self.normals.tolist(),
                       "frame": "object frame at the centre of mass"},
            "coordinates": "Pluecker at the workcell origin, world axes, linear first",
        }


def _vector(value: Any, where: str, path: Path) -> np.ndarray:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
        raise TaskError(f"{path}: field '{where}' must be a list of 3 numbers, got {value!r}")
    v = np.array(value, dtype=float)
    if not np.all(np.isfinite(v)):
        raise TaskError(f"{path}: field '{where}' must be finite, got {value!r}")
    return v


def _vectors(value: Any, where: str, path: Path) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise TaskError(f"{path}: field '{where}' must be a non-empty list of 3-vectors")
    return np.array([_vector(v, f"{where}[{i}]", path) for i, v in enumerate(value)])


def _keys(table: Any, allowed: Mapping[str, Key], where: str, path: Path,
          required: tuple[str, ...]) -> dict[str, Any]:
    """``table`` with only ``allowed`` keys and every ``required`` one; an unknown key is named
    by its table ("robots.typo", then which entry)."""
    if not isinstance(table, dict):
        raise TaskError(f"{path}: field '{where}' must be a table")
    for key in table:
        if key not in allowed:
            entry = where.split("[")[0] + where[where.find("]") + 1:] if "[" in where else where
            raise TaskError(f"{path}: unknown field '{entry}.{key}' (allowed: {sorted(allowed)})"
                            + (f" in {where}" if entry != where else ""))
    for key in required:
        if key not in table:
            raise TaskError(f"{path}: missing field '{where}.{key}'")
    return table


def _with_base(robot: Robot, xyz: np.ndarray, rpy: np.ndarray) -> Robot:
    """``robot`` with its root placed at pose (xyz, rpy) in the workcell frame."""
    if not np.any(xyz) and not np.any(rpy):
        return robot
    base = pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)
    model = robot.model.copy()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = base * frame.placement
    digest = hashlib.sha256((robot.model_hash + repr((xyz.tolist(), rpy.tolist()))).encode())
    return dataclasses.replace(robot, model=model, model_hash=digest.hexdigest())


def _arm(entry: Any, i: int, path: Path) -> ArmSpec:
    where = f"robots[{i}]"
    table = _keys(entry, ROBOT_KEYS, where, path, ("name", "urdf", "flange", "gripper"))
    for key in ("name", "urdf", "flange", "gripper"):
        if not isinstance(table[key], str):
            raise TaskError(f"{path}: field '{where}.{key}' must be a string")
    name = table["name"]
    if not name.isidentifier() or not name.islower() or not name[0].isalpha():
        raise TaskError(f"{path}: field '{where}.name': '{name}' is not a valid name (lower "
                        "case letters, digits and underscores, starting with a letter)")
    gripper = table["gripper"]
    if gripper not in GRIPPERS:
        raise TaskError(f"{path}: field '{where}.gripper' must be one of {GRIPPERS}, "
                        f"got {gripper!r}")
    axis = None
    if gripper == "hinge":
        if "axis" not in table:
            raise TaskError(f"{path}: missing field '{where}.axis' (a hinge needs its axis)")
        axis = _vector(table["axis"], f"{where}.axis", path)
        if abs(np.linalg.norm(axis) - 1.0) > 1e-9:
            raise TaskError(f"{path}: field '{where}.axis' must be a unit vector, "
                            f"got norm {np.linalg.norm(axis):.6g}")
    elif "axis" in table:
        raise TaskError(f"{path}: field '{where}.axis': a rigid gripper has no axis")
    offset = _vector(table.get("offset", [0.0, 0.0, 0.0]), f"{where}.offset", path)
    base = table.get("base", {})
    base = _keys(base, {"xyz": ROBOT_KEYS["base"], "rpy": ROBOT_KEYS["base"]},
                 f"{where}.base", path, ())
    xyz = _vector(base.get("xyz", [0.0, 0.0, 0.0]), f"{where}.base.xyz", path)
    rpy = _vector(base.get("rpy", [0.0, 0.0, 0.0]), f"{where}.base.rpy", path)
    try:
        robot = load_urdf(path.parent / table["urdf"], table["flange"])
    except ModelError as exc:
        raise TaskError(f"{path}: field '{where}': {exc}") from exc
    return ArmSpec(name, table["urdf"], _with_base(robot, xyz, rpy), gripper, axis, offset)


def _inertia(value: Any, path: Path) -> np.ndarray:
    where = "object.inertia"
    if (not isinstance(value, list) or len(value) != 6
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
        raise TaskError(f"{path}: field '{where}' must be a list of 6 numbers")
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in value)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    ev = np.linalg.eigvalsh(inertia)
    if not np.all(np.isfinite(inertia)) or ev[0] <= 0 or ev[2] > ev[0] + ev[1] + 1e-12 * ev[2]:
        raise TaskError(f"{path}: field '{where}' is not physical (principal moments {ev}: "
                        "positive, with the triangle inequality)")
    return inertia


def _distinct(arm: ArmSpec, taken: pin.Model) -> tuple[pin.Model, str]:
    """``arm``'s model with each joint and frame name that ``taken`` already has prefixed by the
    arm's name (two arms from one URDF: ``right_shoulder_pan_joint``), and its flange frame's
    name in that model; Pinocchio's ``appendModel`` refuses conflicting names."""
    model = arm.robot.model.copy()
    joints, frames = set(taken.names), {f.name for f in taken.frames}
    flange = arm.robot.frame
    for j in range(1, model.njoints):
        if model.names[j] in joints:
            model.names[j] = f"{arm.name}_{model.names[j]}"
    for i, frame in enumerate(model.frames):
        if frame.name != "universe" and frame.name in frames:
            if i == arm.robot.frame_id:
                flange = f"{arm.name}_{frame.name}"
            frame.name = f"{arm.name}_{frame.name}"
            model.frames[i] = frame
    return model, flange


def workcell_model(arms: tuple[ArmSpec, ...], mass: float, inertia: np.ndarray,
                   grips: np.ndarray) -> pin.Model:
    """The workcell as one Pinocchio tree: arm 1 -> its gripper joint -> the object (frame
    "object"); every other arm -> its gripper joint (frame "<name>_grip", to be welded to
    the object's grip point): q = [q_1, phi_1, q_2, phi_2, ...]. A joint or frame name an
    earlier arm has already is prefixed by the arm's name (``_distinct``)."""

    def gripper(model: pin.Model, arm: ArmSpec, flange_name: str) -> tuple[int, pin.SE3]:
        flange = model.frames[model.getFrameId(flange_name)]
        at = flange.placement * pin.SE3(np.eye(3), arm.offset)
        if arm.axis is None:
            return flange.parentJoint, at
        axis = arm.axis
        joint = (pin.JointModelRX() if np.allclose(axis, [1, 0, 0]) else
                 pin.JointModelRY() if np.allclose(axis, [0, 1, 0]) else
                 pin.JointModelRZ() if np.allclose(axis, [0, 0, 1]) else
                 pin.JointModelRevoluteUnaligned(axis))
        big = np.full(1, 4 * np.pi)
        jid = model.addJoint(flange.parentJoint, joint, at, f"{arm.name}_hinge", np.zeros(1),
                             np.full(1, 1e3), -big, big)
        return jid, pin.SE3.Identity()

    model = arms[0].robot.model.copy()
    jid, at = gripper(model, arms[0], arms[0].robot.frame)
    centre = at * pin.SE3(np.eye(3), -grips[0])
    model.appendBodyToJoint(jid, pin.Inertia(mass, np.zeros(3), inertia), centre)
    model.addFrame(pin.Frame("object", jid, centre, pin.FrameType.OP_FRAME))
    for arm in arms[1:]:
        arm_model, flange = _distinct(arm, model)
        model = pin.appendModel(model, arm_model, 0, pin.SE3.Identity())
        jid, at = gripper(model, arm, flange)
        model.addFrame(pin.Frame(f"{arm.name}_grip", jid, at, pin.FrameType.OP_FRAME))
    return model


def parse_workcell(robots: Any, table: Any, path: Path) -> WorkcellSpec:
    """``[[robots]]`` and ``[object]`` of a task file; ``TaskError`` naming the field."""
    if not isinstance(robots, list) or len(robots) < 2:
        raise TaskError(f"{path}: field 'robots' must list at least two [[robots]] entries")
    arms = tuple(_arm(entry, i, path) for i, entry in enumerate(robots))
    names = [a.name for a in arms]
    if len(set(names)) != len(names):
        raise TaskError(f"{path}: field 'robots.name': names must differ, got {names}")
    table = _keys(table, OBJECT_KEYS, "object", path, tuple(OBJECT_KEYS))
    mass = table["mass"]
    if not isinstance(mass, int | float) or isinstance(mass, bool) or not 0 < mass < np.inf:
        raise TaskError(f"{path}: field 'object.mass' must be a positive number, got {mass!r}")
    inertia = _inertia(table["inertia"], path)
    grips = _vectors(table["grips"], "object.grips", path)
    if grips.shape[0] != len(arms):
        raise TaskError(f"{path}: field 'object.grips' needs one point per robot "
                        f"({len(arms)}), got {grips.shape[0]}")
    if np.linalg.norm(grips[0] - grips[1]) < 1e-6:
        raise TaskError(f"{path}: field 'object.grips': the first two grips coincide")
    points = _vectors(table["contact_points"], "object.contact_points", path)
    normals = _vectors(table["contact_normals"], "object.contact_normals", path)
    if normals.shape != points.shape:
        raise TaskError(f"{path}: field 'object.contact_normals' needs one normal per contact "
                        f"point ({points.shape[0]}), got {normals.shape[0]}")
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths < 1e-9):
        raise TaskError(f"{path}: field 'object.contact_normals[{int(np.argmin(lengths))}]' "
                        "is zero")
    normals = normals / lengths[:, None]
    hinges = [a.axis for a in arms if a.axis is not None]
    for i, arm in enumerate(arms):
        if arm.axis is not None and np.linalg.norm(np.cross(arm.axis, hinges[0])) > 1e-9:
            raise TaskError(f"{path}: field 'robots[{i}].axis': the hinge axes must be parallel "
                            "in the object (else the closed chain has rank 6 and the object "
                            "fewer than 5 DoF, which the structural constraint N_b assumes)")
    model = workcell_model(arms, float(mass), inertia, grips)
    digest = hashlib.sha256(repr(([a.robot.model_hash for a in arms], names, float(mass),
                                  inertia.tolist(), grips.tolist(), points.tolist(),
                                  normals.tolist(), [a.offset.tolist() for a in arms])).encode())
    try:
        robot = build_robot(model, "object", source_digest=digest.hexdigest())
    except ModelError as exc:
        raise TaskError(f"{path}: field 'robots': {exc}") from exc
    return WorkcellSpec(arms, float(mass), inertia, grips, points, normals, robot)


# --- the combined model on SX -----------------------------------------------------------------


def _world(sym: SymbolicRobot, q_dot: cs.SX) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """The flange's WORLD Jacobian (6 x nv), J_dot q_dot (6), rotation R and origin p."""
    J = sym.frame_jacobian()
    a = sym.frame_jdot_qd(q_dot)
    oMf = sym.frame_placement()
    p = oMf.p
    v_p, w = cs.mtimes(J[:3, :], q_dot), cs.mtimes(J[3:, :], q_dot)
    J_w = cs.vertcat(J[:3, :] + cs.mtimes(skew(p), J[3:, :]), J[3:, :])
    a_w = cs.vertcat(a[:3] + cross(v_p, w) + cross(p, a[3:]), a[3:])
    return J_w, a_w, oMf.R, p


def _motion_cross(v: cs.SX, s: cs.SX) -> cs.SX:
    return cs.vertcat(cross(v[3:], s[:3]) + cross(v[:3], s[3:]), cross(v[3:], s[3:]))


def _force_cross(v: cs.SX, f: cs.SX) -> cs.SX:
    return cs.vertcat(cross(v[3:], f[:3]), cross(v[3:], f[3:]) + cross(v[:3], f[:3]))


def rod_spatial_inertia(mass: float, inertia: np.ndarray, c: cs.SX, R: cs.SX) -> cs.SX:
    """Lambda_0o (6 x 6): the object's spatial inertia at the origin, centre c (3), axes R."""
    C = skew(c)
    I_c = cs.mtimes(cs.mtimes(R, sx(inertia)), R.T)
    return cs.vertcat(cs.horzcat(mass * cs.SX.eye(3), -mass * C),
                      cs.horzcat(mass * C, I_c - mass * cs.mtimes(C, C)))


@dataclass
class _Arm:
    """Arm i at the measured state: G, B, M, h, c, flange pose (R, p), grip point, object axes
    seen through this arm, the workcell's q_dot slice and the sensor transform."""

    G: cs.SX
    B: cs.SX
    Lam: cs.SX
    bias: cs.SX
    c: cs.SX
    R: cs.SX
    p: cs.SX
    grip: cs.SX
    R_o: cs.SX
    J: cs.SX
    q_dot: cs.SX
    pivot: cs.SX
    g: cs.SX


class Workcell:
    """The combined model (13) of the module docstring at the workcell's (q, q_dot)."""

    def __init__(self, spec: WorkcellSpec, q: cs.SX, q_dot: cs.SX):
        self.spec = spec
        self.arms: list[_Arm] = []
        for arm, k in zip(spec.arms, spec.offsets(), strict=True):
            n = arm.robot.nv
            qi, vi = q[k:k + n], q_dot[k:k + n]
            sym = SymbolicRobot(arm.robot, qi)
            M = sym.crba()
            h = sym.rnea(vi, None, gravity=True)
            g = sym.rnea(cs.SX.zeros(n), None, gravity=True)
            J, a, R, p = _world(sym, vi)
            grip = p + cs.mtimes(R, sx(arm.offset))
            if arm.axis is None:
                G, c, R_o, v_all = J, a, R, vi
            else:
                axis = cs.mtimes(R, sx(arm.axis))
                s = cs.vertcat(cross(grip, axis), axis)
                G = cs.horzcat(J, s)
                phi, phi_dot = q[k + n], q_dot[k + n]
                c = a + _motion_cross(cs.mtimes(J, vi), s) * phi_dot
                R_o = cs.mtimes(R, rotation_about_axis(arm.axis, cs.cos(phi), cs.sin(phi)))
                v_all = cs.vertcat(vi, phi_dot)
            chol = Cholesky(cs.mtimes(G.T, G))
            B = chol.solve(G.T).T[:, :n]
            Lam = cs.mtimes(cs.mtimes(B, M), B.T)
            self.arms.append(_Arm(G, B, Lam, cs.mtimes(B, h) - cs.mtimes(Lam, c), c, R, p,
                                  grip, R_o, J, v_all, chol.pivot_ratio, g))
        first = self.arms[0]
        self.R_o = first.R_o
        self.centre = first.grip - cs.mtimes(self.R_o, sx(spec.grips[0]))
        self.theta = cs.mtimes(first.G, first.q_dot)
        self.Lambda_0o = rod_spatial_inertia(spec.mass, spec.inertia, self.centre, self.R_o)
        h_o = cs.mtimes(self.Lambda_0o, self.theta)
        a_g = sx(np.concatenate([GRAVITY, np.zeros(3)]))
        self.bias_o = _force_cross(self.theta, h_o) - cs.mtimes(self.Lambda_0o, a_g)
        self.Lambda_0 = sum((a.Lam for a in self.arms[1:]), first.Lam) + self.Lambda_0o
        self.mu_p = sum((a.bias for a in self.arms[1:]), first.bias) + self.bias_o
        if any(a.G.shape[1] != 5 for a in self.arms):
            raise ValueError("Workcell: every G_i must be 6 x 5 (requires_workcell)")
        self.N_b, ratio = householder_complement_with_ratio(first.G)
        self.b_rate = cs.mtimes(self.N_b.T, first.c)
        ratios = [a.pivot for a in self.arms] + [ratio]
        pts = [self.centre + cs.mtimes(self.R_o, sx(c)) for c in spec.points]
        self.N_c = cs.horzcat(*[cs.vertcat(sx(n), cross(p, sx(n)))
                                for p, n in zip(pts, spec.normals, strict=True)])
        v, w = self.theta[:3], self.theta[3:]
        self.rates = cs.vertcat(*[cs.dot(cross(v + cross(w, p), sx(n)), w)
                                  for p, n in zip(pts, spec.normals, strict=True)])
        residuals = []
        for other, grip in zip(self.arms[1:], spec.grips[1:], strict=True):
            target = self.centre + cs.mtimes(self.R_o, sx(grip))
            residuals += [cs.norm_2(other.grip - target),
                          cs.mmax(cs.fabs(other.R_o - self.R_o))]
        self.loop_residual: cs.SX = cs.mmax(cs.vertcat(*residuals))
        self.pivot_ratio: cs.SX = min_ratio(*ratios)

    @property
    def N(self) -> cs.SX:
        """[N_c N_b] (6 x r + 1)."""
        return cs.horzcat(self.N_c, self.N_b)

    @property
    def d(self) -> cs.SX:
        """N^T theta_dot = d: [-N_dot_c^T theta; N_b^T c_1]."""
        return cs.vertcat(-self.rates, self.b_rate)

    def tau(self, arm_torques: list[cs.SX]) -> cs.SX:
        """The workcell's tau (nv): each arm's torques, 0 on the hinges."""
        parts = []
        for arm, t in zip(self.spec.arms, arm_torques, strict=True):
            parts += [t] + ([cs.SX.zeros(1)] if arm.axis is not None else [])
        return cs.vertcat(*parts)

    def distribute(self, f: cs.SX, squeeze: cs.SX) -> tuple[cs.SX, cs.SX]:
        """The workcell's tau realising f up to N_b with the squeeze (module docstring), and
        the pivot ratio of the 7 x 7 Cholesky."""
        first, second = self.arms
        u = cs.mtimes(self.R_o, sx(self.spec.grips[0] - self.spec.grips[1]))
        u = u / cs.norm_2(u)
        A = cs.vertcat(cs.horzcat(first.B, second.B),
                       cs.horzcat(cs.mtimes(u.T, first.B[:3, :]) / 2,
                                  -cs.mtimes(u.T, second.B[:3, :]) / 2))
        n = cs.vertcat(self.N_b, 0)
        P = cs.SX.eye(7) - cs.mtimes(n, n.T)
        PA = cs.mtimes(P, A)
        chol = Cholesky(cs.mtimes(PA, PA.T) + cs.mtimes(n, n.T))
        tau = cs.mtimes(PA.T, chol.solve(cs.mtimes(P, cs.vertcat(f, squeeze))))
        n1 = self.spec.arms[0].robot.nv
        return self.tau([tau[:n1], tau[n1:]]), chol.pivot_ratio

    def sensor_sum(self, sensors: list[cs.SX]) -> cs.SX:
        """sum_i X_i^* f_sensor_i: each reading (flange frame, at the flange, force first) as
        a wrench at the origin in world axes."""
        total = cs.SX.zeros(6)
        for arm, f in zip(self.arms, sensors, strict=True):
            F = cs.mtimes(arm.R, f[:3])
            total += cs.vertcat(F, cs.mtimes(arm.R, f[3:]) + cross(arm.p, F))
        return total

    def safe(self, q_dot: cs.SX, damping: tuple[float, ...]) -> cs.SX:
        """tau_safe = g_i(q_i) + J_i^T w_i - D q_dot: each arm's gravity, its lever-rule share
        of the object's weight as a vertical force at its grip, joint damping; hinges 0 (their
        damping too: a passive hinge takes no torque, and its effort limit is none, so - D q_dot
        there reached -7e299 N m at q_dot = 1e300 rad/s, unclipped)."""
        g0, g1 = self.spec.grips[0], self.spec.grips[1]
        e = g0 - g1
        share0 = float(-g1 @ e / (e @ e))
        weight = -self.spec.mass * GRAVITY
        parts = []
        for arm, share in zip(self.arms, (share0, 1.0 - share0), strict=True):
            F = sx(share * weight)
            parts.append(arm.g + cs.mtimes(arm.J.T, cs.vertcat(F, cross(arm.grip, F))))
        actuated = self.tau([cs.SX.ones(arm.robot.nv) for arm in self.spec.arms])
        return self.tau(parts) - actuated * sx(np.array(damping)) * q_dot


# --- ports ------------------------------------------------------------------------------------

_WORLD = "Pluecker at the workcell origin, world axes, linear first"
PORT_LAMBDA_0 = Port("kg, kg m, kg m^2", "Λ_0", "Λ_0 = Λ_0l + Λ_0r + Λ_0o, (13), 000 Sec. 6",
                     "combined operational-space inertia of the arms and the object",
                     frame=_WORLD)
PORT_LAMBDA_0O = Port("kg, kg m, kg m^2", "Λ_0o", "Fig. 5, 000", "the object's spatial inertia",
                      frame=_WORLD)
PORT_MU_P = Port("N, N m", "μ_0 + p_0", "(13), 000 Sec. 6", "combined velocity-product and "
                 "gravity terms of the arms and the object", frame=_WORLD)
PORT_N_C = Port("1, m", "N_c", "f_c = N_c α, (1), 000", "the contacts' wrench directions "
                "[n_k; p_k x n_k] (6 x r)", frame=_WORLD, matrix=True)
PORT_N_B = Port("1", "N_b", "N_bᵀ G_i = 0, 000 Sec. 6", "the structural constraint: the wrench "
                "direction no arm can move the object along (unit)", frame=_WORLD)
PORT_B_RATE = Port("rad/s^2", "N_bᵀ c", "N_bᵀ ϑ̇ = N_bᵀ c_1", "the structural row's rate term")
PORT_D = Port("m/s^2, rad/s^2", "d", "Nᵀ ϑ̇ = d, d = [−Ṅ_cᵀ ϑ; N_bᵀ c_1]",
              "right-hand side of the constraints on theta_dot (r + 1)",
              frame="rows: the columns of N = [N_c N_b]")
PORT_THETA = Port("m/s, rad/s", "ϑ", "ϑ = G_1 [q̇_1; φ̇_1]", "the object's twist", frame=_WORLD)
PORT_B = Port("1, 1/m", "B_i", "f_i = G_i^{+T} E_iᵀ τ_i", "arm i's torque-to-object-wrench map "
              "(6 x n_i)", frame=_WORLD)
PORT_LOOP_RESIDUAL = Port("m, 1", "", "p_h,i = c + R_o grip_i, R_o,i = R_o (i > 1)",
                          "largest grip-point distance (m) and object-axes mismatch of the "
                          "other arms against arm 1's object; above the tolerance the call "
                          "returns STATUS_OFF_MODEL (the loop is not closed)", frame="world")
PORT_PIVOT = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots",
                  "smallest relative pivot (G_i^T G_i, the complement of G_1, and where "
                  "factorized N^T N, Lambda_0, N^T Lambda_0^-1 N, Lambda_0o, the distribution's "
                  "7 x 7 matrix); below the threshold the call returns STATUS_SINGULAR",
                  checks=("pivot",))
PORT_F = Port("N, N m", "f", "f = Σ_i f_i, (13), (21), 000", "total wrench of the arms on the "
              "object", frame=_WORLD)
PORT_SQUEEZE = Port("N", "", "uᵀ (F_1 − F_2) / 2", "commanded squeeze along the object's axis "
                    "from grip 2 to grip 1 (0: none)")
PORT_TAU = Port("N m|N", "τ", "τ = [τ_1; 0; τ_2; 0], Σ_i B_i τ_i = f up to N_b",
                "workcell joint torques (hinges 0)")
PORT_TAU_SAFE = Port("N m|N", "τ_safe", "τ_safe,i = g_i + J_iᵀ w_i − D q̇_i",
                     "safe torque: each arm's gravity and its lever-rule share of the object's "
                     "weight, joint damping, hinges 0; kept (the only output) when the call is "
                     "refused and q, q_dot are valid", checks=("safe",))
PORT_THETA_REF = Port("m/s, rad/s", "ϑ_ref", "ϑ'_u = ϑ̇_ref + k_v (ϑ_ref − ϑ)",
                      "reference twist of the object", frame=_WORLD)
PORT_THETA_DOT_REF = Port("m/s^2, rad/s^2", "ϑ̇_ref", "ϑ'_u = ϑ̇_ref + k_v (ϑ_ref − ϑ)",
                          "reference acceleration of the object", frame=_WORLD)
PORT_K_V = Port("1/s", "k_v", "ϑ'_u = ϑ̇_ref + k_v (ϑ_ref − ϑ)", "velocity gain",
                checks=("positive",))
PORT_ALPHA_D = Port("N", "α_d", "Fig. 5, 000", "desired contact force magnitudes (r)")
PORT_K_F = Port("1", "k_f", "α_cmd = α_d + k_f (α_d − α_meas), Fig. 5, 000",
                "force-loop gain (0: open loop; the sampled loop needs k_f < 1)",
                checks=("nonnegative",))
PORT_SENSOR = Port("N, N m", "f_sensor,i", "Fig. 5, 000: sensors between flanges and grippers",
                   "the wrench arm i applies through its gripper, as its 6-axis sensor reads it",
                   frame="the arm's flange frame, at the flange, force first")
PORT_ALPHA_CMD = Port("N", "α_cmd", "α_cmd = α_d + k_f (α_d − α_meas), Fig. 5, 000",
                      "commanded contact force magnitudes (r)")
PORT_ALPHA_MEAS = Port("N", "α_meas", "N α = Ω_f(Λ_0o) f'_meas, Fig. 5, 000",
                       "measured contact force magnitudes (r), from the sensors")
PORT_THETA_DOT_0 = Port("m/s^2, rad/s^2", "ϑ̇_0", "ϑ̇_0 = N (Nᵀ N)⁻¹ d, (21), 000",
                        "particular object acceleration of the constraints", frame=_WORLD)
PORT_MOTION = Port("m/s^2, rad/s^2", "ϑ̇'_comm", "ϑ̇'_comm = Ω_m(Λ_0⁻¹) ϑ'_u, (24), 000",
                   "the admissible motion command", frame=_WORLD)
PORT_POWER_P = Port("W", "ϑᵀ Ω_f(Λ_0o) f'_meas", "Figs. 6-7, 000", "power of the measured "
                    "forces projected in the contact space (0 while the contacts hold)")
PORT_POWER_T = Port("W", "ϑᵀ f'_meas", "Figs. 6-7, 000", "total power of the measured wrench")


def _spec(task: Task) -> WorkcellSpec:
    spec = task.workcell
    if spec is None:
        raise TaskError(f"{task.functions_field}: task '{task.name}' has no [[robots]] and "
                        "[object] tables")
    return spec


def requires_workcell(fn: str, two: bool) -> Any:
    """The precondition of ``fn``: [[robots]] and [object]; ``two``: exactly two robots whose
    G_i are 6 x 5 (the object in 5 DoF with one structural direction)."""
    def requires(task: Task) -> None:
        if task.workcell is None:
            raise TaskError(f"{task.functions_field}: '{fn}' needs [[robots]] and [object]")
        if two and (len(task.workcell.arms) != 2
                    or any(a.columns != 5 for a in task.workcell.arms)):
            raise TaskError(f"{task.functions_field}: '{fn}' needs two robots each reaching the "
                            "object in 5 DoF (4 joints and a hinge, or 5 joints, rigid)")
    return requires


def _state(sig: Signature, task: Task) -> tuple[cs.SX, cs.SX, Workcell]:
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    return q, q_dot, Workcell(_spec(task), q, q_dot)


def _residual(task: Task) -> Port:
    from .schemes.constraint_surface import checked_residual

    return checked_residual(PORT_LOOP_RESIDUAL, task)


def _torques(sig: Signature, task: Task, cell: Workcell, q_dot: cs.SX, tau: cs.SX) -> None:
    limited = dataclasses.replace(PORT_TAU, checks=("saturate",), limits=effort_limits(task))
    sig.output("tau", tau, limited)
    sig.output("tau_unsaturated", tau, PORT_TAU_UNSATURATED)
    sig.output("tau_safe", cell.safe(q_dot, joint_damping(task)), PORT_TAU_SAFE)


def build_workcell_model(task: Task) -> Derived:
    """workcell_model(q, q_dot) -> (Lambda_0, Lambda_0o, mu_p, B_<robot>..., N_c, N_b, d,
    theta, loop_residual, pivot_ratio): (13) of 000 at the object (module docstring)."""
    sig = Signature("workcell_model")
    _, _, cell = _state(sig, task)
    sig.output("Lambda_0", cell.Lambda_0, PORT_LAMBDA_0)
    sig.output("Lambda_0o", cell.Lambda_0o, PORT_LAMBDA_0O)
    sig.output("mu_p", cell.mu_p, PORT_MU_P)
    for arm, a in zip(_spec(task).arms, cell.arms, strict=True):
        sig.output(f"B_{arm.name}", a.B, PORT_B)
    sig.output("N_c", cell.N_c, PORT_N_C)
    sig.output("N_b", cell.N_b, PORT_N_B)
    sig.output("d", cell.d, PORT_D)
    sig.output("theta", cell.theta, PORT_THETA)
    sig.output("loop_residual", cell.loop_residual, _residual(task))
    sig.output("pivot_ratio", cell.pivot_ratio, PORT_PIVOT)
    return sig.function()


def build_workcell_distribute(task: Task) -> Derived:
    """workcell_distribute(q, q_dot, f, squeeze) -> (tau, tau_unsaturated, tau_safe,
    loop_residual, pivot_ratio): f to both arms' torques (module docstring)."""
    sig = Signature("workcell_distribute")
    _, q_dot, cell = _state(sig, task)
    f = sig.input("f", 6, PORT_F)
    squeeze = sig.input("squeeze", 1, PORT_SQUEEZE)
    tau, ratio = cell.distribute(f, squeeze)
    _torques(sig, task, cell, q_dot, tau)
    sig.output("loop_residual", cell.loop_residual, _residual(task))
    sig.output("pivot_ratio", min_ratio(cell.pivot_ratio, ratio), PORT_PIVOT)
    return sig.function()


def build_workcell_control(task: Task) -> Derived:
    """workcell_control(q, q_dot, theta_ref, theta_dot_ref, k_v, alpha_d, k_f,
    f_sensor_<robot>..., squeeze) -> (tau, tau_unsaturated, tau_safe, f, alpha_cmd, alpha_meas,
    theta, theta_dot_0, theta_dot_comm, power_projected, power_total, loop_residual,
    pivot_ratio): the fused tick, law (21) with (24)-(25), the Fig. 5 loop and the
    distribution (module docstring)."""
    spec = _spec(task)
    sig = Signature("workcell_control")
    _, q_dot, cell = _state(sig, task)
    r = spec.rank
    theta_ref = sig.input("theta_ref", 6, PORT_THETA_REF)
    theta_dot_ref = sig.input("theta_dot_ref", 6, PORT_THETA_DOT_REF)
    k_v = sig.input("k_v", 1, PORT_K_V)
    alpha_d = sig.input("alpha_d", r, PORT_ALPHA_D)
    k_f = sig.input("k_f", 1, PORT_K_F)
    sensors = [sig.input(f"f_sensor_{arm.name}", 6, PORT_SENSOR) for arm in spec.arms]
    squeeze = sig.input("squeeze", 1, PORT_SQUEEZE)
    N, L0, Lo = cell.N, cell.Lambda_0, cell.Lambda_0o
    NtN = Cholesky(cs.mtimes(N.T, N))
    theta_dot_0 = cs.mtimes(N, NtN.solve(cell.d))
    L0_chol = Cholesky(L0)
    L0iN = L0_chol.solve(N)
    S = Cholesky(cs.mtimes(N.T, L0iN))
    u = theta_dot_ref + k_v * (theta_ref - cell.theta)
    motion = u - cs.mtimes(L0iN, S.solve(cs.mtimes(N.T, u)))
    Lo_chol = Cholesky(Lo)
    LoiN = Lo_chol.solve(N)
    So = Cholesky(cs.mtimes(N.T, LoiN))
    f_meas = cell.sensor_sum(sensors) - cell.bias_o - cs.mtimes(Lo, theta_dot_0)
    alpha_all = So.solve(cs.mtimes(LoiN.T, f_meas))
    alpha_meas = alpha_all[:r]
    alpha_cmd = alpha_d + k_f * (alpha_d - alpha_meas)
    f = (cs.mtimes(L0, motion) + cs.mtimes(cell.N_c, alpha_cmd) + cell.mu_p
         + cs.mtimes(L0, theta_dot_0))
    tau, ratio = cell.distribute(f, squeeze)
    _torques(sig, task, cell, q_dot, tau)
    sig.output("f", f, PORT_F)
    sig.output("alpha_cmd", alpha_cmd, PORT_ALPHA_CMD)
    sig.output("alpha_meas", alpha_meas, PORT_ALPHA_MEAS)
    sig.output("theta", cell.theta, PORT_THETA)
    sig.output("theta_dot_0", theta_dot_0, PORT_THETA_DOT_0)
    sig.output("theta_dot_comm", motion, PORT_MOTION)
    sig.output("power_projected", cs.dot(cell.theta, cs.mtimes(cell.N_c, alpha_meas)),
               PORT_POWER_P)
    sig.output("power_total", cs.dot(cell.theta, f_meas), PORT_POWER_T)
    sig.output("loop_residual", cell.loop_residual, _residual(task))
    sig.output("pivot_ratio", min_ratio(cell.pivot_ratio, NtN.pivot_ratio, L0_chol.pivot_ratio,
                                        S.pivot_ratio, Lo_chol.pivot_ratio, So.pivot_ratio,
                                        ratio), PORT_PIVOT)
    return sig.function()


MODULE = "hybridgen.derive.dual_arm"
DERIVATIONS = (
    Derivation("workcell_model", build_workcell_model, MODULE,
               requires_workcell("workcell_model", True)),
    Derivation("workcell_distribute", build_workcell_distribute, MODULE,
               requires_workcell("workcell_distribute", True)),
    Derivation("workcell_control", build_workcell_control, MODULE,
               requires_workcell("workcell_control", True)),
)
