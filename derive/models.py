"""Numeric robot models: Pinocchio ``Model`` from a URDF or an example-robot-data robot.

This is where a robot enters hybridgen. The model is built with Pinocchio's URDF parser (fixed
joints are merged into their parent body and become frames), joints may be locked at given
positions (``pinocchio.buildReducedModel``), and the joint types are checked against what the
symbolic algorithms of ``hybridgen.derive.robot`` support.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hybridgen.runtime.core.contract import UNIT_NORM_TOLERANCE


class ModelError(ValueError):
    """A robot description that hybridgen cannot use; the message names the offending item."""


# Joint short names -> (kind, axis); kind: "revolute", "prismatic" or "continuous" (nq = 2:
# cos, sin).
_ALIGNED = {
    "JointModelRX": ("revolute", (1.0, 0.0, 0.0)),
    "JointModelRY": ("revolute", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("revolute", (0.0, 0.0, 1.0)),
    "JointModelPX": ("prismatic", (1.0, 0.0, 0.0)),
    "JointModelPY": ("prismatic", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("prismatic", (0.0, 0.0, 1.0)),
    "JointModelRUBX": ("continuous", (1.0, 0.0, 0.0)),
    "JointModelRUBY": ("continuous", (0.0, 1.0, 0.0)),
    "JointModelRUBZ": ("continuous", (0.0, 0.0, 1.0)),
}
_UNALIGNED = {
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelPrismaticUnaligned": "prismatic",
    "JointModelRevoluteUnboundedUnaligned": "continuous",
}

# example-robot-data robots by the short names the tasks use (example_robot_names adds every
# folder and URDF): path below its robots/ folder.
EXAMPLE_ROBOTS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous":
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",  # Jaco2 j2s6s200: nq 9, nv 6
}


@dataclass(frozen=True)
class JointInfo:
    """One actuated joint of a supported model.

    ``kind`` is "revolute", "prismatic" or "continuous"; ``axis`` the unit axis in the joint frame;
    ``idx_q``/``idx_v`` its first index in q (nq) and v (nv).
    """

    name: str
    kind: str
    axis: tuple[float, float, float]
    idx_q: int
    idx_v: int

    @property
    def nq(self) -> int:
        return 2 if self.kind == "continuous" else 1

    @property
    def unit(self) -> str:
        """Unit of the joint's velocity coordinate (and of its position, but for continuous
        joints whose two position coordinates are cos and sin, unitless)."""
        return "m" if self.kind == "prismatic" else "rad"


def joint_infos(model: pin.Model) -> list[JointInfo]:
    """The model's joints (universe excluded) as ``JointInfo``; raises ``ModelError`` naming the
    first joint whose type is not supported (floating base, spherical, planar, mimic, ...)."""
    infos = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        short = joint.shortname()
        if short in _ALIGNED:
            kind, axis = _ALIGNED[short]
        elif short in _UNALIGNED:
            # The axis is read off the motion subspace S = [a; 0] or [0; a] (not every joint
            # type exposes ``axis`` in Python).
            kind = _UNALIGNED[short]
            jdata = joint.createData()
            joint.calc(jdata, pin.neutral(model))
            S = np.asarray(jdata.S, dtype=float).reshape(6)
            a = S[:3] if kind == "prismatic" else S[3:]
            axis = (float(a[0]), float(a[1]), float(a[2]))
        else:
            raise ModelError(
                f"joint '{model.names[jid]}' has type {short}, which hybridgen does not support "
                "(supported: revolute and prismatic about any axis, continuous, fixed); "
                "lock it or replace it in the URDF"
            )
        infos.append(JointInfo(model.names[jid], kind, axis, joint.idx_q, joint.idx_v))
    return infos


def _example_robot_root() -> Path:
    """example-robot-data's robots/ folder (inside its cmeel prefix)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def _folder_short_name(folder: str) -> str:
    """``xarm_description`` -> ``xarm``, ``talos_data`` -> ``talos``."""
    return folder.removesuffix("_description").removesuffix("_data")


def example_robot_names() -> dict[str, str]:
    """Every name ``example_robot_urdf`` takes, with the URDF it means (path below robots/):
    ``EXAMPLE_ROBOTS``, every URDF's file stem that no other URDF shares (``talos_left_arm``,
    ``xarm7``), and every robot folder, as named (``xarm_description``) and short (``xarm``),
    that holds one URDF or one named after the folder (``tiago`` -> tiago.urdf)."""
    root = _example_robot_root()
    urdfs = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.urdf"))
    by_stem: dict[str, list[str]] = {}
    by_folder: dict[str, list[str]] = {}
    for rel in urdfs:
        by_stem.setdefault(Path(rel).stem, []).append(rel)
        by_folder.setdefault(rel.split("/")[0], []).append(rel)
    names = {stem: rels[0] for stem, rels in by_stem.items() if len(rels) == 1}
    for folder, rels in by_folder.items():
        short = _folder_short_name(folder)
        own = rels if len(rels) == 1 else [r for r in rels if Path(r).stem == short]
        if len(own) == 1:
            names.setdefault(folder, own[0])
            names.setdefault(short, own[0])
    names.update(EXAMPLE_ROBOTS)
    return dict(sorted(names.items()))


def example_robot_urdf(name_or_path: str) -> Path:
    """Path of an example-robot-data URDF: by name (``example_robot_names``: a robot folder, a
    URDF's stem or a short name of ``EXAMPLE_ROBOTS``) or by its path below the package's
    robots/ folder. A folder of several robots (``talos``) is refused with their names."""
    root = _example_robot_root()
    names = example_robot_names()
    path = root / names.get(name_or_path, name_or_path)
    if path.is_file():
        return path
    urdfs = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.urdf"))
    folders = sorted({rel.split("/")[0] for rel in urdfs})
    folder = next((f for f in folders if name_or_path in (f, _folder_short_name(f))), None)
    if folder is not None:
        choices = [Path(rel).stem if names.get(Path(rel).stem) == rel else rel
                   for rel in urdfs if rel.startswith(f"{folder}/")]
        raise ModelError(f"example-robot-data's folder {folder} holds several robots: name one "
                         f"of {', '.join(choices)}")
    raise ModelError(
        f"example-robot-data has no robot '{name_or_path}' (robot folders: "
        f"{', '.join(_folder_short_name(f) for f in folders)}; or a URDF's name, or a path "
        f"below {root})"
    )


@dataclass(frozen=True)
class Robot:
    """A numeric robot ready for derivation: Pinocchio model (locked joints removed), the
    operational frame, and a digest of everything that defines it (``model_hash``);
    ``payload``: the held body already added to ``model`` (None if there is none)."""

    model: pin.Model
    frame: str
    frame_id: int
    joints: tuple[JointInfo, ...]
    model_hash: str
    payload: Payload | None = None

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)


@dataclass(frozen=True)
class Payload:
    """A rigid body held by the operational frame (a tool, the rod of 000 Fig. 1): ``mass``
    (kg), ``com`` (3, m, operational-frame coordinates) and ``inertia`` (3 x 3, kg m^2, about
    the centre of mass, operational-frame axes)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ModelError(f"payload.mass must be positive, got {self.mass}")
        if len(self.com) != 3 or not np.all(np.isfinite(self.com)):
            raise ModelError(f"payload.com must be 3 finite numbers, got {self.com}")
        I = np.asarray(self.inertia, dtype=float)
        if I.shape != (3, 3) or not np.all(np.isfinite(I)) or not np.allclose(I, I.T):
            raise ModelError("payload.inertia must be a finite symmetric 3 x 3 matrix")
        ev = np.linalg.eigvalsh(I)
        if ev[0] < 0 or ev[2] > ev[0] + ev[1] + 1e-12 * max(ev[2], 1e-300):
            raise ModelError(f"payload.inertia is not physical (principal moments {ev}: they "
                             "must be non-negative and satisfy the triangle inequality)")

    def spatial_inertia(self) -> pin.Inertia:
        """The payload as a Pinocchio inertia in operational-frame coordinates."""
        return pin.Inertia(self.mass, np.asarray(self.com, dtype=float),
                           np.asarray(self.inertia, dtype=float))


def check_joint_position(model: pin.Model, joint: object, position: np.ndarray, where: str
                         ) -> None:
    """A joint's nq position values (``joint``: a Pinocchio JointModel of ``model``) within
    the model's position limits (1e-9 slack) and, for a continuous joint, a (cos, sin) pair of
    unit norm: (2, 0) is no angle, and a locked joint there bakes a scaled rotation into the
    model (det R = 16 at the Jaco's first joint); |c^2 + s^2 - 1| <= UNIT_NORM_TOLERANCE, the
    generated code's ``unit_pairs`` check. ``ModelError`` naming ``where``."""
    i, n = int(joint.idx_q), int(joint.nq)  # type: ignore[attr-defined]
    lower = model.lowerPositionLimit[i : i + n]
    upper = model.upperPositionLimit[i : i + n]
    for k in range(n):
        if not lower[k] - 1e-9 <= position[k] <= upper[k] + 1e-9:
            raise ModelError(f"{where}: {position[k]:g} is outside the joint limits "
                             f"[{lower[k]:g}, {upper[k]:g}]")
    if n == 2 and abs(position[0] ** 2 + position[1] ** 2 - 1.0) > UNIT_NORM_TOLERANCE:
        raise ModelError(f"{where}: a continuous joint's (cos, sin) = ({position[0]:g}, "
                         f"{position[1]:g}) must have unit norm")


def _check_neutral_lock(model: pin.Model, name: str, q_neutral: np.ndarray) -> None:
    """A joint locked without a lock_positions entry is held at Pinocchio's neutral: refuse it
    (``ModelError`` naming ``lock_positions.<name>``, with the limits' midpoint as a value to
    give) where that neutral is outside the joint's position limits."""
    joint = model.joints[model.getJointId(name)]
    i, n = int(joint.idx_q), int(joint.nq)
    lower, upper = model.lowerPositionLimit[i:i + n], model.upperPositionLimit[i:i + n]
    neutral = q_neutral[i:i + n]
    if np.all((lower - 1e-9 <= neutral) & (neutral <= upper + 1e-9)):
        return
    k = int(np.flatnonzero((neutral < lower - 1e-9) | (neutral > upper + 1e-9))[0])
    middle = ", ".join(f"{(lo + hi) / 2:.4g}" for lo, hi in zip(lower, upper, strict=True))
    raise ModelError(
        f"lock_positions.{name}: the joint is locked without a position, and its neutral "
        f"{neutral[k]:g} is outside the joint limits [{lower[k]:g}, {upper[k]:g}]; give the "
        f"position it is held at in the task's [robot] table, e.g. "
        f"lock_positions = {{ {name} = [{middle}] }}")


def unique_frame_names(model: pin.Model) -> pin.Model:
    """``model``, or a copy in which every frame name is unique. A URDF may give a link and a
    joint one name (so100's link 'gripper' and the joint 'gripper' that moves its jaw; z1's
    link 'gripperStator' and the fixed joint to it), and Pinocchio's ``getFrameId(name)``
    then refuses the name ("Several frames match"), in the derivation and in every plant that
    looks a frame up by name. The link's frame (BODY: the operational frame is a link, or a
    fixed joint's child) keeps the name, else the first frame; each other frame of that name
    is renamed ``<name>#<type>`` (``gripper#joint``), with a UserWarning naming them."""
    by_name: dict[str, list[int]] = {}
    for i, f in enumerate(model.frames):
        by_name.setdefault(f.name, []).append(i)
    shared = {name: ids for name, ids in by_name.items() if len(ids) > 1}
    if not shared:
        return model
    model = model.copy()
    renamed = []
    for name, ids in shared.items():
        keep = next((i for i in ids if model.frames[i].type == pin.FrameType.BODY), ids[0])
        for i in ids:
            if i != keep:
                frame = model.frames[i]
                frame.name = f"{name}#{str(frame.type.name).lower()}"
                model.frames[i] = frame
                renamed.append(f"'{frame.name}'")
    warnings.warn("frames sharing a name: the link keeps it, the others are renamed "
                  f"{', '.join(renamed)}", UserWarning, stacklevel=3)
    return model


def build_robot(
    model: pin.Model,
    frame: str,
    lock: Sequence[str] = (),
    lock_positions: Mapping[str, Sequence[float]] | None = None,
    source_digest: str = "",
    payload: Payload | None = None,
) -> Robot:
    """Lock joints, check the frame and the joint types, and wrap ``model`` as a ``Robot``.

    ``lock_positions`` maps a locked joint to its configuration (nq_j values); locked joints not
    listed stay at the model's neutral configuration, which must lie within their limits (the
    Jaco's joint 2: neutral 0, limits [0.82, 5.46], is refused naming lock_positions). A
    ``payload`` is rigidly attached to the operational frame (added to its parent joint's body
    inertia).
    """
    lock_positions = dict(lock_positions or {})
    for name in list(lock) + list(lock_positions):
        if not isinstance(name, str):
            raise ModelError(f"lock: joints are named by strings, got {name!r}")
        if not model.existJointName(name):
            raise ModelError(
                f"cannot lock joint '{name}': no such joint "
                f"(joints: {', '.join(model.names[1:])})"
            )
    twice = sorted({name for name in lock if list(lock).count(name) > 1})
    if twice:  # Pinocchio's buildReducedModel raised a ValueError naming no field
        raise ModelError(f"lock: joint(s) {twice} listed more than once")
    unknown = set(lock_positions) - set(lock)
    if unknown:
        raise ModelError(f"lock_positions names joints that are not locked: {sorted(unknown)}")
    if lock:
        q_ref = pin.neutral(model)
        for name, value in lock_positions.items():
            joint = model.joints[model.getJointId(name)]
            try:
                position = np.atleast_1d(np.asarray(value, dtype=np.float64))
            except (TypeError, ValueError):
                raise ModelError(f"lock_positions.{name}: expected {joint.nq} number(s), got "
                                 f"{value!r}") from None
            if position.shape != (joint.nq,):
                raise ModelError(
                    f"lock_positions.{name}: expected {joint.nq} value(s), got {position.size}"
                )
            if not np.all(np.isfinite(position)):
                raise ModelError(f"lock_positions.{name}: must be finite, got {value!r}")
            check_joint_position(model, joint, position, f"lock_positions.{name}")
            q_ref[joint.idx_q : joint.idx_q + joint.nq] = position
        for name in lock:
            if name not in lock_positions:  # held at the neutral: only if that is in limits
                _check_neutral_lock(model, name, q_ref)
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in lock], q_ref)
    model = unique_frame_names(model)
    if not model.existFrame(frame):
        names = sorted({f.name for f in model.frames})
        raise ModelError(f"no frame named '{frame}' in the model (frames: {', '.join(names)})")
    infos = tuple(joint_infos(model))
    if not infos:
        raise ModelError("the model has no movable joint left")
    if payload is not None:
        model = model.copy()
        fr = model.frames[model.getFrameId(frame)]
        model.inertias[fr.parentJoint] = (model.inertias[fr.parentJoint]
                                          + fr.placement.act(payload.spatial_inertia()))
    h = hashlib.sha256()
    h.update(source_digest.encode())
    h.update(repr((frame, sorted(lock), sorted((k, list(v)) for k, v in lock_positions.items())))
             .encode())
    if payload is not None:
        h.update(repr(payload).encode())
    return Robot(model, frame, int(model.getFrameId(frame)), infos, h.hexdigest(), payload)


def load_urdf(
    urdf: str | Path,
    frame: str,
    lock: Sequence[str] = (),
    lock_positions: Mapping[str, Sequence[float]] | None = None,
    payload: Payload | None = None,
) -> Robot:
    """Build a ``Robot`` from a URDF file (no geometry is loaded, meshes need not exist)."""
    path = Path(urdf)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    text = path.read_bytes()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse URDF {path}: {exc}") from exc
    fixed_mimics = []
    for joint in root.iter("joint"):
        if joint.find("mimic") is None:
            continue
        if joint.get("type") == "fixed":
            fixed_mimics.append(str(joint.get("name")))
        elif joint.get("name") not in lock:
            raise ModelError(
                f"joint '{joint.get('name')}' in {path.name} has type mimic, which hybridgen "
                "does not support; lock it or remove the <mimic> tag"
            )
    if fixed_mimics:
        # A fixed joint never moves, so there is nothing to mimic (stock example-robot-data
        # talos_left_arm.urdf has such tags on its gripper): ignored, as Pinocchio does.
        warnings.warn(f"{path.name}: <mimic> ignored on fixed joint(s) "
                      f"{', '.join(fixed_mimics)} (a fixed joint does not move)", UserWarning,
                      stacklevel=2)
    check_urdf_physics(root, path.name)
    try:
        model = pin.buildModelFromXML(text.decode())
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"cannot parse URDF {path}: {exc}") from exc
    robot = build_robot(model, frame, lock, lock_positions, hashlib.sha256(text).hexdigest(),
                        payload)
    check_mass_matrix(robot, path.name)
    return robot


# Tolerance of the inertia checks: URDF inertias are printed decimals (CAD exports round to
# ~6 significant digits), so a principal moment or a triangle inequality may miss by rounding;
# 1e-6 of the largest moment, plus 1e-15 kg m^2 for the round-off of tensors that are zero,
# admits that and nothing physical.
INERTIA_RTOL = 1e-6
INERTIA_ATOL = 1e-15
# M counts as singular when its smallest eigenvalue is below this fraction of its largest.
MASS_MATRIX_RCOND = 1e-12


def _numbers(element: ET.Element, attribute: str, count: int, where: str,
             default: str | None = None) -> list[float]:
    """``count`` finite floats from ``element``'s ``attribute`` (space-separated), or a
    ``ModelError`` naming ``where`` (the link or joint, the tag and the attribute)."""
    raw = element.get(attribute, default)
    if raw is None:
        raise ModelError(f"{where}: missing attribute '{attribute}'")
    try:
        values = [float(v) for v in raw.split()]
    except ValueError:
        values = []
    if len(values) != count:
        raise ModelError(f"{where}: '{attribute}' must be {count} number(s), got '{raw}'")
    if not all(math.isfinite(v) for v in values):
        raise ModelError(f"{where}: '{attribute}' must be finite, got '{raw}'")
    return values


def check_urdf_physics(root: ET.Element, source: str = "URDF") -> None:
    """Refuse a URDF whose numbers no rigid body can have, before Pinocchio reads it: every
    ``<inertial>``'s mass finite and >= 0, its inertia tensor finite and positive
    semi-definite, finite origins; every moving joint's axis finite and non-zero, and a
    revolute or prismatic joint's limit lower <= upper (Pinocchio reads lower > upper, and
    hybridgen's manifest read it as no limit: a swapped pair lost its limits silently). Principal
    moments that violate the triangle inequality (I1 + I2 >= I3) and rotational inertia
    without mass are warned about (UserWarning), not refused: physically inconsistent, they
    leave M positive semi-definite, and stock models (allegro, romeo, pr2, bolt) have them.

    Numbers that are not numbers (missing, NaN, Inf) and negative masses are refused on every
    link; the physical consistency of the inertia (semi-definite, triangle inequality, no
    inertia without mass) on every link that moves, i.e. that a non-fixed joint carries: a
    link welded to the fixed base never enters M, and stock models have unphysical ones there
    (example-robot-data's anymal, go1, hyq bases, tiago's antennas).
    A massless link without inertia is legitimate (a frame: Pinocchio merges it into its
    parent); whether the bodies a joint carries make M singular is ``check_mass_matrix``'s
    question. Zero principal moments (a point mass, a thin rod) are physical limits, allowed.
    Each error is a ``ModelError`` naming the link or the joint and the field.
    """
    parent: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint type)
    for joint in root.iter("joint"):
        p, c = joint.find("parent"), joint.find("child")
        if p is not None and c is not None:
            parent[str(c.get("link"))] = (str(p.get("link")), str(joint.get("type")))

    def moves(link: str) -> bool:
        seen = set()
        while link in parent and link not in seen:
            seen.add(link)
            link, kind = parent[link]
            if kind != "fixed":
                return True
        return False

    for link in root.iter("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"{source}: link '{name}'"
        origin = inertial.find("origin")
        if origin is not None:
            _numbers(origin, "xyz", 3, f"{where} inertial/origin", "0 0 0")
            _numbers(origin, "rpy", 3, f"{where} inertial/origin", "0 0 0")
        mass_tag = inertial.find("mass")
        mass = 0.0 if mass_tag is None else _numbers(mass_tag, "value", 1,
                                                     f"{where} inertial/mass")[0]
        if mass < 0:
            raise ModelError(f"{where} inertial/mass: must be >= 0, got {mass}")
        tag = inertial.find("inertia")
        if tag is None:
            I = np.zeros((3, 3))
        else:
            v = {k: _numbers(tag, k, 1, f"{where} inertial/inertia", "0")[0]
                 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            I = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                          [v["ixz"], v["iyz"], v["izz"]]])
        if not moves(str(name)):
            continue
        ev = np.linalg.eigvalsh(I)
        tol = INERTIA_RTOL * max(abs(ev[-1]), abs(ev[0])) + INERTIA_ATOL
        if ev[0] < -tol:
            raise ModelError(f"{where} inertial/inertia: not positive semi-definite "
                             f"(principal moments {ev.tolist()})")
        # Physically inconsistent but harmless to M (still positive semi-definite): stock
        # models have them (allegro, romeo, pr2, bolt's feet), so a warning, not a refusal.
        if ev[2] > ev[0] + ev[1] + tol:
            warnings.warn(f"{where} inertial/inertia: principal moments {ev.tolist()} violate "
                          "the triangle inequality I1 + I2 >= I3 (no mass distribution has "
                          "them); the dynamics use them as given", UserWarning, stacklevel=2)
        if mass == 0 and ev[2] > 0:
            warnings.warn(f"{where} inertial: rotational inertia {ev.tolist()} without mass "
                          "(mass is 0); the dynamics use it as given", UserWarning,
                          stacklevel=2)
    for joint in root.iter("joint"):
        name, kind = joint.get("name"), joint.get("type")
        where = f"{source}: joint '{name}'"
        origin = joint.find("origin")
        if origin is not None:
            _numbers(origin, "xyz", 3, f"{where} origin", "0 0 0")
            _numbers(origin, "rpy", 3, f"{where} origin", "0 0 0")
        if kind not in ("revolute", "continuous", "prismatic"):
            continue
        limit = joint.find("limit")
        if limit is not None:  # urdfdom's error names no joint (NaN, inf, text: "not a valid
            for key in ("effort", "velocity"):  # URDF model"; negative: min > max)
                value = _numbers(limit, key, 1, f"{where} limit", "0")[0]
                if value < 0:
                    raise ModelError(f"{where} limit: '{key}' must be >= 0, got {value:g}")
        if kind != "continuous" and limit is not None:
            lower = _numbers(limit, "lower", 1, f"{where} limit", "0")[0]
            upper = _numbers(limit, "upper", 1, f"{where} limit", "0")[0]
            if lower > upper:  # equal (0, 0: URDFs written without limits) means none
                raise ModelError(f"{where} limit: lower {lower:g} > upper {upper:g} (swapped?); "
                                 "equal values mean no position limit")
        axis_tag = joint.find("axis")
        if axis_tag is None:
            continue  # URDF default: (1, 0, 0)
        axis = _numbers(axis_tag, "xyz", 3, f"{where} axis")
        if not any(axis):
            raise ModelError(f"{where} axis: xyz is the zero vector; a {kind} joint needs a "
                             "direction")


def check_mass_matrix(robot: Robot, source: str = "model") -> None:
    """Refuse a robot whose joint-space inertia M is singular at the neutral configuration:
    first by name a joint whose carried bodies (its subtree, fixed links merged in) have no
    inertia about its axis, M_jj = 0 at every configuration; then any remaining singular
    direction, naming the joint that dominates it."""
    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    scale = max(float(np.abs(np.diag(M)).max()), 1e-300)
    for joint in robot.joints:
        if M[joint.idx_v, joint.idx_v] <= MASS_MATRIX_RCOND * scale:
            jid = model.getJointId(joint.name)
            links = [f.name for f in model.frames
                     if f.type == pin.FrameType.BODY and f.parentJoint in model.subtrees[jid]]
            raise ModelError(
                f"{source}: joint '{joint.name}' moves no inertia (links {', '.join(links)} have "
                "zero mass and inertia about its axis), so the joint-space inertia M is "
                "singular; give them mass and inertia, or make the joint fixed or lock it")
    w, V = np.linalg.eigh(M)
    if w[0] <= MASS_MATRIX_RCOND * w[-1]:
        worst = robot.joints[0]
        for joint in robot.joints:
            if abs(V[joint.idx_v, 0]) > abs(V[worst.idx_v, 0]):
                worst = joint
        raise ModelError(f"{source}: the joint-space inertia M is singular at the neutral "
                         f"configuration (eigenvalues {w[0]:.3g} .. {w[-1]:.3g}), mostly along "
                         f"joint '{worst.name}'; check the masses and inertias it carries")
