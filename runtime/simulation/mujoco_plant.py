"""MuJoCo as an independent plant: the task's URDF through MuJoCo's own importer, a table
under the tool, soft contact with friction (issue 14).

The robot is the same URDF the task's Pinocchio model comes from, read by MuJoCo's URDF
importer (``mujoco.MjSpec.from_string``) after three edits of the text only: visual and
collision meshes dropped (the one contact is the tool's pad), ``<dynamics>`` (joint damping and
friction, which the Pinocchio model has not) dropped, and each locked joint turned into a fixed
joint at its lock position (its origin composed with the joint's motion). Joints are mapped by
name to the Pinocchio model's (``idx_q``, ``idx_v``; a continuous joint's (cos, sin) to one
hinge angle). Joint torques go to ``qfrc_applied``, held over the control tick while MuJoCo
steps ``substeps`` times (1 kHz tick, 0.5 ms steps by default).

The scene (``Table``): a 4 x 4 cm box pad (``pad_half``) fixed to the operational frame, its
contact face through the frame's origin, normal along the frame's axis ``normal_axis`` (the
tool's z), and a box table whose top face is that plane moved ``gap`` along the normal at the
start configuration; Coulomb friction ``mu`` (condim 3, condim 1 at mu = 0), MuJoCo's default
soft contact (solref 0.02 s, damping ratio 1) or ``stiff`` (solref 0.002 s).

Measured wrench (``MujocoPlant.wrench``), the convention of ``contact.py``'s f_c: the wrench
the robot (the pad) applies to the table, the sum over the pad-table contacts of
mj_contactForce's force (MuJoCo: the force on geom2 from geom1, along the contact frame's
rows), LOCAL_WORLD_ALIGNED at the operational frame's origin, linear first (N, N m).

Which instant each quantity is of (mj_step runs the forward pass, then integrates): after
``step`` the poses (``placement``, ``data.xpos``/``xmat`` of every body), ``jacobian``,
``mass_matrix`` and ``bias`` are of the current (q, v) (mj_kinematics + mj_comPos after the
last substep; M by mj_crb, h by mj_comVel + mj_rne, on demand); the contacts, their forces
(``wrench``, ``data.efc_*``) and ``sensed_jacobian`` are the last forward's, at the start of the
last substep (0.5 ms earlier): what a sensor sampled then reads, taken about the frame's origin
of that instant.

Other scenes (``Scene``, e.g. 004's plate on a spring in runtime/scenarios/mujoco_scenes.py):
a callback adds bodies, joints and geoms to the MjSpec and names the tool's geoms and the
environment's geoms whose contacts (one with the other) make the wrench; the scene's joints
are MuJoCo's own (after the robot's dofs), not in the Pinocchio model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from .integrator import State

# A scene other than the table: called with the spec, the operational frame's body and its
# placement at q0, it adds bodies and geoms and returns the names of the tool's geoms and of
# the environment's geoms whose contacts (tool with environment) ``MujocoPlant.wrench`` sums.
Scene = Callable[[mujoco.MjSpec, mujoco.MjsBody, pin.SE3],
                 tuple[Sequence[str], Sequence[str]]]
DEFAULT_SOLREF = (0.02, 1.0)  # MuJoCo's default: time constant (s), damping ratio
STIFF_SOLREF = (0.002, 1.0)  # >= 2 steps of 0.5 ms
_DOFS = {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3,
         mujoco.mjtJoint.mjJNT_SLIDE: 1, mujoco.mjtJoint.mjJNT_HINGE: 1}


@dataclass(frozen=True)
class Table:
    """A box table under a box pad on the tool: friction coefficient ``mu`` (-), ``stiff``
    contact (solref 2 ms instead of MuJoCo's 20 ms), pad half sizes ``pad_half`` (m, in the
    face's plane) and ``pad_thickness`` (m), the table's top ``gap`` (m) from the pad's face
    along the normal at the start; ``payload`` (kg) an extra point mass at the operational
    frame that the controller does not model."""

    mu: float = 1.0
    stiff: bool = False
    pad_half: float = 0.02
    pad_thickness: float = 0.005
    gap: float = 0.0
    payload: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mu", "pad_half", "pad_thickness", "payload"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= (0.0 if name in ("mu", "payload") else 1e-4)):
                raise ValueError(f"Table.{name} must be finite and "
                                 f"{'>= 0' if name in ('mu', 'payload') else '>= 1e-4 m'}, "
                                 f"got {value}")
        if not np.isfinite(self.gap):
            raise ValueError(f"Table.gap must be finite, got {self.gap}")

    @property
    def solref(self) -> tuple[float, float]:
        return STIFF_SOLREF if self.stiff else DEFAULT_SOLREF


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors, the products and differences of ``np.cross`` in its order (the
    same bits), without its per-call axis handling (~20 us a call: 30 % of the rod scene's tick,
    15 % over the demo's scenes, in a profile)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def set_contact(geom: mujoco.MjsGeom, mu: float, solref: tuple[float, float]) -> None:
    """Coulomb friction ``mu`` (condim 3, condim 1 at mu = 0) and ``solref`` (s, -) on a geom."""
    geom.friction = [mu, 0.0, 0.0]
    geom.condim = 3 if mu > 0 else 1
    geom.solref = list(solref)


def _origin(element: ET.Element) -> pin.SE3:
    o = element.find("origin")
    xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None
                                       else "0 0 0").split()])
    rpy = np.array([float(v) for v in (o.get("rpy", "0 0 0") if o is not None
                                       else "0 0 0").split()])
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def _lock(joint: ET.Element, position: np.ndarray) -> None:
    """Turn a revolute, continuous or prismatic URDF joint into a fixed one at ``position``."""
    kind = joint.get("type")
    axis_el = joint.find("axis")
    axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None
                                        else "1 0 0").split()])
    axis /= np.linalg.norm(axis)
    value = float(position[0]) if position.size == 1 else float(np.arctan2(position[1],
                                                                           position[0]))
    if kind == "prismatic":
        motion = pin.SE3(np.eye(3), axis * value)
    elif kind in ("revolute", "continuous"):
        motion = pin.SE3(pin.exp3(axis * value), np.zeros(3))
    else:
        raise ValueError(f"cannot lock URDF joint '{joint.get('name')}' of type {kind}")
    placement = _origin(joint) * motion
    for tag in ("origin", "axis", "limit", "mimic", "dynamics", "safety_controller",
                "calibration"):
        for child in joint.findall(tag):
            joint.remove(child)
    ET.SubElement(joint, "origin", {
        "xyz": " ".join(repr(float(v)) for v in placement.translation),
        "rpy": " ".join(repr(float(v)) for v in pin.rpy.matrixToRpy(placement.rotation))})
    joint.set("type", "fixed")


def robot_urdf(urdf: str | Path, locked: Mapping[str, Sequence[float] | np.ndarray]) -> str:
    """The URDF text MuJoCo reads: no meshes, no joint damping or friction, continuous joints
    without bounds (the importer made them limited hinges), locked joints fixed at their
    positions (``locked``: joint name -> its Pinocchio configuration, nq_j values), and a
    <mujoco> compiler block that keeps fixed-joint links as bodies (the operational frame)."""
    root = ET.fromstring(Path(urdf).read_text())
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for child in link.findall(tag):
                link.remove(child)
    for tag in ("transmission", "gazebo", "mujoco"):
        for child in root.findall(tag):
            root.remove(child)
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, position in locked.items():
        if name not in joints:
            raise ValueError(f"locked joint '{name}' is not in {Path(urdf).name}")
        _lock(joints[name], np.atleast_1d(np.asarray(position, dtype=float)))
    for joint in joints.values():
        for child in joint.findall("dynamics") + joint.findall("mimic"):
            joint.remove(child)
        if joint.get("type") == "continuous":  # URDF ignores its bounds; MuJoCo enforced them
            for limit in joint.findall("limit"):
                limit.attrib.pop("lower", None)
                limit.attrib.pop("upper", None)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"fusestatic": "false", "discardvisual": "true",
                                          "inertiafromgeom": "false", "angle": "radian"})
    return ET.tostring(root, encoding="unicode")


def _principal_inertias(spec: mujoco.MjSpec) -> None:
    """Each body's full inertia tensor (body axes, as the importer read it from the URDF) as
    principal moments and axes from numpy's eigh instead of MuJoCo's compile-time iteration,
    which leaves up to 5e-7 kg m^2 on the Panda's link 1 (M then differs from Pinocchio's by
    3e-8; with eigh by 1e-15)."""
    for body in spec.bodies:
        full = np.asarray(body.fullinertia, dtype=float)
        if not np.all(np.isfinite(full)):
            continue
        xx, yy, zz, xy, xz, yz = full
        moments, axes = np.linalg.eigh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        quat = pin.Quaternion(axes)
        body.inertia = list(np.maximum(moments, 0.0))
        body.iquat = [quat.w, quat.x, quat.y, quat.z]
        body.fullinertia = [np.nan] * 6


class MujocoPlant:
    """The robot of the Pinocchio ``model`` (its joints, by name) from ``urdf`` in MuJoCo, a
    ``Table`` under its operational ``frame`` (pad normal: the frame's axis ``normal_axis``)
    laid at the start configuration ``q0``, or instead a ``scene`` (``Scene``: other bodies,
    e.g. a plate on a spring); ``dt`` (s) the control tick, ``substeps`` MuJoCo steps per tick
    (torque held)."""

    def __init__(self, urdf: str | Path, model: pin.Model, frame: str,
                 locked: Mapping[str, Sequence[float] | np.ndarray], table: Table | None,
                 q0: np.ndarray, normal_axis: int = 2, dt: float = 1e-3, substeps: int = 2,
                 scene: Scene | None = None):
        if dt <= 0 or substeps < 1:
            raise ValueError(f"dt must be > 0 and substeps >= 1, got {dt}, {substeps}")
        if table is not None and scene is not None:
            raise ValueError("give a table or a scene, not both")
        self.model, self.dt, self.substeps, self.table = model, dt, substeps, table
        spec = mujoco.MjSpec.from_string(robot_urdf(urdf, locked))
        spec.option.timestep = dt / substeps
        _principal_inertias(spec)
        body = spec.body(frame)
        if body is None:
            raise ValueError(f"frame '{frame}' is not a link of {Path(urdf).name}")
        if table is not None and table.payload > 0:  # welded to the frame's body, no joint
            held = body.add_body()
            held.name = "hybridgen_payload"
            held.mass = table.payload
            held.inertia = [1e-6, 1e-6, 1e-6]
            held.explicitinertial = True
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        oMf = data.oMf[model.getFrameId(frame)]
        self.frame = frame
        names: tuple[Sequence[str], Sequence[str]] = (("hybridgen_pad",), ("hybridgen_table",))
        robot_nv = sum(_DOFS[j.type] for j in spec.joints)  # the scene's joints come after
        if table is not None:
            self._add_table(spec, body, table, oMf, normal_axis)
        elif scene is not None:
            names = scene(spec, body, oMf)
        self.mj = spec.compile()
        self.data = mujoco.MjData(self.mj)
        self.body_id = self.mj.body(frame).id
        self.joints = []  # (idx_q, nq, qposadr, idx_v, dofadr) per Pinocchio joint
        for jid in range(1, model.njoints):
            name = model.names[jid]
            j = model.joints[jid]
            mj_joint = self.mj.joint(name)
            self.joints.append((j.idx_q, j.nq, int(mj_joint.qposadr[0]), j.idx_v,
                                int(mj_joint.dofadr[0])))
        if robot_nv != model.nv:
            raise ValueError(f"MuJoCo's robot has {robot_nv} degrees of freedom, the model "
                             f"{model.nv}: lock the same joints")
        with_contact = table is not None or scene is not None
        self.tool_geoms = {self.mj.geom(g).id for g in names[0]} if with_contact else set()
        self.env_geoms = {self.mj.geom(g).id for g in names[1]} if with_contact else set()
        self.pad = self.mj.geom(names[0][0]).id if with_contact else -1
        self.table_geom = self.mj.geom(names[1][0]).id if with_contact else -1
        self.set_state(State(q0, np.zeros(model.nv)))

    @staticmethod
    def _add_table(spec: mujoco.MjSpec, body: mujoco.MjsBody, table: Table, oMf: pin.SE3,
                   normal_axis: int) -> None:
        """The pad on the frame's body and the table in the world (module docstring)."""
        n_local = np.eye(3)[normal_axis]
        # the pad spans -thickness..0 along n: its contact face is the plane through the
        # frame's origin normal to n
        R_pad = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n_local)
        pad = body.add_geom()
        pad.name = "hybridgen_pad"
        pad.type = mujoco.mjtGeom.mjGEOM_BOX
        pad.size = [table.pad_half, table.pad_half, table.pad_thickness / 2]
        pad.pos = list(-n_local * table.pad_thickness / 2)
        pad.quat = [R_pad.w, R_pad.x, R_pad.y, R_pad.z]
        half_depth = 0.05
        n_world = oMf.rotation @ n_local
        top = oMf.translation + n_world * table.gap
        R_table = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n_world)
        geom = spec.worldbody.add_geom()
        geom.name = "hybridgen_table"
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = [0.4, 0.4, half_depth]
        geom.pos = list(top + n_world * half_depth)
        geom.quat = [R_table.w, R_table.x, R_table.y, R_table.z]
        for g in (pad, geom):
            set_contact(g, table.mu, table.solref)

    def set_state(self, x: State) -> None:
        """qpos, qvel from the Pinocchio layout (continuous joints: atan2 of (cos, sin))."""
        for idx_q, nq, qadr, idx_v, dadr in self.joints:
            self.data.qpos[qadr] = (x.q[idx_q] if nq == 1
                                    else np.arctan2(x.q[idx_q + 1], x.q[idx_q]))
            self.data.qvel[dadr] = x.v[idx_v]
        mujoco.mj_forward(self.mj, self.data)
        self._sense()

    def _sense(self) -> None:
        """Keep the frame's origin and J (6 x nv, MuJoCo's dof order) of the last forward pass,
        the instant the contacts and their forces are of."""
        self._sensed_origin = self.data.xpos[self.body_id].copy()
        jacp, jacr = np.zeros((3, self.mj.nv)), np.zeros((3, self.mj.nv))
        mujoco.mj_jac(self.mj, self.data, jacp, jacr, self._sensed_origin, self.body_id)
        self._sensed_jac = np.vstack([jacp, jacr])

    def state(self) -> State:
        """(q, v) in the Pinocchio layout."""
        q, v = np.zeros(self.model.nq), np.zeros(self.model.nv)
        for idx_q, nq, qadr, idx_v, dadr in self.joints:
            angle = self.data.qpos[qadr]
            q[idx_q:idx_q + nq] = angle if nq == 1 else (np.cos(angle), np.sin(angle))
            v[idx_v] = self.data.qvel[dadr]
        return State(q, v)

    def step(self, tau: np.ndarray) -> None:
        """One control tick: tau (nv, Pinocchio order) held over ``substeps`` MuJoCo steps."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.model.nv,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"invalid torque at t = {self.data.time:.4f}: {tau}")
        for _, _, _, idx_v, dadr in self.joints:
            self.data.qfrc_applied[dadr] = tau[idx_v]
        for _ in range(self.substeps):
            mujoco.mj_step(self.mj, self.data)
        # mj_step's poses are those of the forward pass before its integration, one substep
        # behind qpos: keep that instant's for the sensor, then the poses of the current q
        self._sense()
        mujoco.mj_kinematics(self.mj, self.data)
        mujoco.mj_comPos(self.mj, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def _to_model(self, a: np.ndarray) -> np.ndarray:
        """Reorder MuJoCo dof-indexed columns or entries into the model's v order."""
        out = np.zeros(a.shape[:-1] + (self.model.nv,))
        for _, _, _, idx_v, dadr in self.joints:
            out[..., idx_v] = a[..., dadr]
        return out

    def mass_matrix(self) -> np.ndarray:
        """M (nv x nv) at the current q (mj_crb, mj_fullM), in the model's order."""
        mujoco.mj_crb(self.mj, self.data)
        M = np.zeros((self.mj.nv, self.mj.nv))
        mujoco.mj_fullM(self.mj, M, self.data.qM)
        return self._to_model(self._to_model(M).T).T

    def bias(self) -> np.ndarray:
        """h = C q_dot + g (nv) at the current (q, v): MuJoCo's RNE at zero acceleration
        (mj_comVel, mj_rne), in the model's order."""
        mujoco.mj_comVel(self.mj, self.data)
        h = np.zeros(self.mj.nv)
        mujoco.mj_rne(self.mj, self.data, 0, h)
        return self._to_model(h)

    def jacobian(self) -> np.ndarray:
        """J (6 x nv): the frame origin's velocity and the body's angular velocity, world
        axes (LOCAL_WORLD_ALIGNED), from mj_jac at the body's origin, at the current q."""
        jacp, jacr = np.zeros((3, self.mj.nv)), np.zeros((3, self.mj.nv))
        mujoco.mj_jac(self.mj, self.data, jacp, jacr, self.data.xpos[self.body_id],
                      self.body_id)
        return self._to_model(np.vstack([jacp, jacr]))

    def sensed_jacobian(self) -> np.ndarray:
        """J (6 x nv, as ``jacobian``) at the instant of the contacts' and constraints' forces
        (the last forward pass; module docstring): maps their generalized forces to a wrench."""
        return self._to_model(self._sensed_jac)

    def placement(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of the operational frame (its body) in the world, at the current q."""
        return (self.data.xmat[self.body_id].reshape(3, 3).copy(),
                self.data.xpos[self.body_id].copy())

    def wrench(self) -> tuple[np.ndarray, int]:
        """(f_c, contacts): the wrench the pad (or the scene's tool geoms) applies to the table
        (or the scene's environment geoms), LWA at the frame's origin, linear first (6, N and
        N m), and the number of contact points between the two sides; the contacts of the last
        forward pass, about the frame's origin of that instant (module docstring)."""
        o = self._sensed_origin
        f_c = np.zeros(6)
        local = np.zeros(6)
        count = 0
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if not ((g1 in self.tool_geoms and g2 in self.env_geoms)
                    or (g2 in self.tool_geoms and g1 in self.env_geoms)):
                continue
            mujoco.mj_contactForce(self.mj, self.data, i, local)
            on_geom2 = c.frame.reshape(3, 3).T @ local[:3]
            force = on_geom2 if g1 in self.tool_geoms else -on_geom2
            f_c += np.concatenate([force, cross3(c.pos - o, force)])
            count += 1
        return f_c, count
