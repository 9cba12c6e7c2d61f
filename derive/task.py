"""Task files (``tasks/<name>.toml``): which robot, which operational frame, what to generate.

Every key is checked against the tables below (``TOP_KEYS``, ``ROBOT_KEYS``, ``PAYLOAD_KEYS``,
``SAFETY_KEYS``, ``CODEGEN_KEYS``; the [robot.wrist], [contact], [surface], [grasp],
[environment] and [codegen.structure] tables are their modules' ``KEYS``): an unknown key is
an error, so that a typo cannot pass silently. Each entry is a ``schema.Key`` (type, unit,
default, meaning), from which ``hybridgen schema`` and docs/tasks.md, the reference of every
key, are generated. The smallest task::

    name = "panda"                     # C prefix of every symbol: [a-z][a-z0-9_]*
    [robot]
    example_robot_data = "panda"       # or urdf = "robots/arm.urdf", relative to the task file
    frame = "panda_hand_tcp"           # operational frame
    [codegen]
    functions = ["dynamics"]           # names from hybridgen.derive.schemes.DERIVATIONS

Errors are ``TaskError`` with the file and the dotted field in the message. This module only
parses: it does not know the derivations, so whether the task can have the functions it lists
(known names, each once, the tables each one needs) is checked by the registry,
``hybridgen.derive.schemes.check_task(task)``, which codegen and the CLI call.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybridgen.runtime.core.contract import RESIDUAL_TOLERANCE, UNIT_NORM_TOLERANCE

from .contact import ContactError, ContactSpec, parse_contact
from .dual_arm import WorkcellSpec, parse_workcell
from .environment import EnvironmentSpec, EnvironmentTableError, parse_environment
from .errors import TaskError
from .grasp import GraspError, GraspSpec, parse_grasp
from .models import ModelError, Payload, Robot, example_robot_urdf, load_urdf
from .schema import REQUIRED, Key
from .structure import Structure, StructureError, parse_structure
from .surfaces import SurfaceError, SurfaceSpec, parse_surface
from .wrist import Wrist, WristError, parse_wrist

NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]*\Z")
# The tables of a task file, key -> Key(type, unit, default, meaning): the parser accepts
# exactly these keys, and docs/tasks.md is generated from them (derive/schema.py).
TOP_KEYS = {
    "name": Key("string [a-z][a-z0-9_]*", "", REQUIRED, "C prefix of every generated symbol"),
    "description": Key("string", "", '""', "one line, copied into the manifest"),
    "robot": Key("table", "", "required without [[robots]]",
                 "the robot and its operational frame: [robot]"),
    "robots": Key("array of tables", "", "none", "several arms holding one [object] through "
                  "their grippers, 000 Sec. 6: [[robots]] (instead of [robot])"),
    "object": Key("table", "", "none", "the object the [[robots]] hold: [object]"),
    "contact": Key("table", "", "none", "a contact model of paper 000: [contact]"),
    "surface": Key("table", "", "none", "a constraint surface of paper 001: [surface]"),
    "grasp": Key("table", "", "none", "an object held by a hand, 001 Sec. 5: [grasp]"),
    "environment": Key("table", "", "none", "a dynamic environment of paper 003: [environment]"),
    "safety": Key("table", "", "none", "run-time tolerances: [safety]"),
    "codegen": Key("table", "", "none", "what to generate: [codegen]"),
}
_ONE_ROBOT = "exactly one of example_robot_data, urdf"
ROBOT_KEYS = {
    "example_robot_data": Key("string", "", _ONE_ROBOT,
                              "a robot of example-robot-data: a folder (\"xarm\"), a URDF's "
                              "stem (\"talos_left_arm\") or a path below its robots/"),
    "urdf": Key("string (path)", "", _ONE_ROBOT, "a URDF file, relative to the task file"),
    "frame": Key("string", "", REQUIRED,
                 "the operational frame: pose, J and contact forces refer to it"),
    "lock": Key("list of joint names", "", "[]", "joints removed from the model"),
    "lock_positions": Key("table {joint = [numbers]}", "rad, m", "neutral",
                          "the nq_j values at which a locked joint is held, within its limits "
                          "(a continuous joint: a unit (cos, sin)); required for a locked joint "
                          "whose neutral (0, or (1, 0)) is outside its limits"),
    "payload": Key("table", "", "none",
                   "a rigid body held by the operational frame: [robot.payload]"),
    "wrist": Key("table", "", "none", "an end effector on a spring and damper at the "
                 "operational frame (004 Fig. 3b): [robot.wrist]"),
    "effort_limits": Key("table {joint = number > 0}", "N m, N", "the URDF's",
                         "per joint: overrides the URDF's effort limit (inf: none)"),
    "damping": Key("number >= 0, or table {joint = number}", "N m s/rad, N s/m",
                   "20/s M_ii", "D of tau_safe = g(q) - D q_dot"),
    "torque_rate_limit": Key("number > 0", "N m/s, N/s", "none",
                             "adds the inputs tau_prev and dt to every torque command "
                             "(libfranka: 1000 N m/s)"),
    "gravity_in_torque": Key("bool", "", "true",
                             "false: every torque command omits g(q), which the robot adds "
                             "(libfranka's convention); the functions then output g"),
    "q_reference": Key("nq numbers, within the joint limits, unit (cos, sin) pairs", "rad, m",
                       "none",
                       "a configuration where the task's contact or surface holds: the "
                       "viewer's default q and a start for the scenarios"),
}
PAYLOAD_KEYS = {
    "mass": Key("number", "kg", REQUIRED, "the held body's mass"),
    "com": Key("3 numbers", "m", REQUIRED, "its centre of mass, operational-frame coordinates"),
    "inertia": Key("6 numbers [ixx, iyy, izz, ixy, ixz, iyz]", "kg m^2", REQUIRED,
                   "about the com, operational-frame axes (not the regressor's order)"),
}
CODEGEN_KEYS = {
    "functions": Key("list of function names", "", '["dynamics"]',
                     "what to generate: `hybridgen codegen --list-functions` names them"),
    "structure": Key("table", "", "none", "constant or special inputs of tick_000, folded into "
                     "tick_000_special: [codegen.structure]"),
}
SAFETY_KEYS = {
    "residual_tolerance": Key("number > 0", "m, rad", f"{RESIDUAL_TOLERANCE:g}",
                              "above it a residual output returns STATUS_OFF_MODEL"),
    "force_loop_z_max": Key("number > 0", "N s", "none",
                            "bound of the separate force_loop's integrator, |z_next| <= "
                            "z_max per contact (anti-windup; it has no J to hold against, "
                            "the fused ticks hold at their effort bound)"),
}


@dataclass(frozen=True)
class Task:
    """A validated task: ``name`` (C prefix), the ``robot``, the ``functions`` to generate,
    ``source`` (how the robot was given, for the manifest), ``digest`` (sha256 of the file) and
    ``path`` (the task file as given, for error messages; empty for a command-line task)."""

    name: str
    description: str
    file_name: str
    robot: Robot
    robot_source: str
    functions: tuple[str, ...]
    digest: str
    contact: ContactSpec | None = None
    surface: SurfaceSpec | None = None
    grasp: GraspSpec | None = None
    environment: EnvironmentSpec | None = None
    path: str = ""
    effort_limits: tuple[tuple[str, float], ...] = ()  # (joint, N m|N): overrides the URDF
    damping: float | tuple[tuple[str, float], ...] | None = None  # D of tau_safe; None: default
    torque_rate_limit: float | None = None  # N m/s|N/s; None: no rate limit
    gravity_in_torque: bool = True  # False: every torque omits g(q), the robot adds it (libfranka)
    residual_tolerance: float | None = None  # m, rad; None: contract.RESIDUAL_TOLERANCE
    force_loop_z_max: float | None = None  # N s, |z_next| of force_loop; None: no bound
    wrist: Wrist | None = None  # the end effector on a compliant wrist (004 Fig. 3b)
    q_reference: tuple[float, ...] | None = None  # nq; None: none declared
    structure: Structure | None = None  # [codegen.structure]: tick_000_special's constants
    workcell: WorkcellSpec | None = None  # [[robots]] and [object] (000 Sec. 6); robot: the tree

    @property
    def functions_field(self) -> str:
        """Where ``functions`` came from, as error messages name it: "<file>: field
        'codegen.functions'", or "--functions" for a command-line task."""
        return f"{self.path}: field 'codegen.functions'" if self.path else "--functions"


def _check_keys(table: dict[str, Any], allowed: Mapping[str, Key], where: str, path: Path
                ) -> None:
    for key in table:
        if key not in allowed:
            raise TaskError(f"{path}: unknown field '{where}{key}' (allowed: {sorted(allowed)})")


def _get(table: dict[str, Any], key: str, kind: type, where: str, path: Path) -> Any:
    value = table[key]
    if not isinstance(value, kind):
        raise TaskError(
            f"{path}: field '{where}{key}' must be a {kind.__name__}, got {type(value).__name__}"
        )
    return value


def check_name(name: str, what: str) -> str:
    """A task name usable as a C identifier prefix."""
    if not NAME_PATTERN.match(name):
        raise TaskError(f"{what}: '{name}' is not a valid name (lower case letters, digits and "
                        "underscores, starting with a letter)")
    return name


def _function_names(functions: list[Any], what: str) -> tuple[str, ...]:
    """The listed function names, as strings (whether a derivation has each name, and whether
    the task can have it, is the registry's check: schemes.check_task)."""
    for fn in functions:
        if not isinstance(fn, str):
            raise TaskError(f"{what}: function names are strings, got {fn!r}")
    return tuple(functions)


def _payload(table: Any, path: Path) -> Payload:
    where = "robot.payload."
    if not isinstance(table, dict):
        raise TaskError(f"{path}: field 'robot.payload' must be a table")
    _check_keys(table, PAYLOAD_KEYS, where, path)
    missing = PAYLOAD_KEYS.keys() - set(table)
    if missing:
        raise TaskError(f"{path}: missing field '{where}{sorted(missing)[0]}'")
    mass = table["mass"]
    com, inertia = table["com"], table["inertia"]
    if not isinstance(mass, int | float) or isinstance(mass, bool):
        raise TaskError(f"{path}: field '{where}mass' must be a number")
    for key, value, n in (("com", com, 3), ("inertia", inertia, 6)):
        if (not isinstance(value, list) or len(value) != n
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
            raise TaskError(f"{path}: field '{where}{key}' must be a list of {n} numbers")
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in inertia)
    matrix = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    try:
        return Payload(float(mass), (float(com[0]), float(com[1]), float(com[2])), matrix)
    except ModelError as exc:
        raise TaskError(f"{path}: robot.{exc}") from exc


def _number(value: Any, what: str, path: Path) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise TaskError(f"{path}: field '{what}' must be a number, got {value!r}")
    return float(value)


def _per_joint(value: Any, what: str, robot: Robot, path: Path, positive: bool
               ) -> tuple[tuple[str, float], ...]:
    """{joint = number} of actuated joints of the model (locked ones are gone), each > 0
    (``positive``, inf allowed: no limit) or >= 0."""
    if not isinstance(value, dict):
        raise TaskError(f"{path}: field '{what}' must be a table {{joint = value}}")
    names = [j.name for j in robot.joints]
    result = []
    for joint, x in value.items():
        if joint not in names:
            raise TaskError(f"{path}: field '{what}.{joint}': no actuated joint '{joint}' "
                            f"(joints: {names})")
        number = _number(x, f"{what}.{joint}", path)
        if not (number > 0 if positive else number >= 0) or number != number:
            raise TaskError(f"{path}: field '{what}.{joint}' must be "
                            f"{'> 0' if positive else '>= 0'}, got {x!r}")
        result.append((joint, number))
    return tuple(result)


def _saturation(table: dict[str, Any], robot: Robot, path: Path, where: str = "robot"
                ) -> dict[str, Any]:
    """The [robot] keys of the torque commands: effort_limits, damping, torque_rate_limit,
    gravity_in_torque (``where``: the table the errors name, "robots[i]" for a workcell arm)."""
    result: dict[str, Any] = {}
    if "effort_limits" in table:
        result["effort_limits"] = _per_joint(table["effort_limits"], f"{where}.effort_limits",
                                             robot, path, positive=True)
    if "damping" in table:
        value = table["damping"]
        if isinstance(value, dict):
            result["damping"] = _per_joint(value, f"{where}.damping", robot, path,
                                           positive=False)
        else:
            number = _number(value, f"{where}.damping", path)
            if not 0 <= number < float("inf"):
                raise TaskError(f"{path}: field '{where}.damping' must be >= 0 and finite, "
                                f"got {value!r}")
            result["damping"] = number
    if "torque_rate_limit" in table:
        number = _number(table["torque_rate_limit"], "robot.torque_rate_limit", path)
        if not 0 < number < float("inf"):
            raise TaskError(f"{path}: field 'robot.torque_rate_limit' must be > 0 and finite, "
                            f"got {table['torque_rate_limit']!r}")
        result["torque_rate_limit"] = number
    if "gravity_in_torque" in table:
        result["gravity_in_torque"] = _get(table, "gravity_in_torque", bool, "robot.", path)
    return result


def _q_reference(table: dict[str, Any], robot: Robot, path: Path) -> dict[str, Any]:
    """robot.q_reference: nq finite numbers within the model's position limits (locked
    joints removed)."""
    if "q_reference" not in table:
        return {}
    where = "robot.q_reference"
    value = table["q_reference"]
    if (not isinstance(value, list)
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
        raise TaskError(f"{path}: field '{where}' must be a list of numbers")
    joints = [j.name for j in robot.joints]
    if len(value) != robot.nq:
        raise TaskError(f"{path}: field '{where}' needs {robot.nq} numbers (nq of the model, "
                        f"joints {joints}), got {len(value)}")
    q = tuple(float(x) for x in value)
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for i, x in enumerate(q):
        if not math.isfinite(x):
            raise TaskError(f"{path}: field '{where}[{i}]' must be finite, got {value[i]!r}")
        if not lower[i] - 1e-9 <= x <= upper[i] + 1e-9:
            raise TaskError(f"{path}: field '{where}[{i}]' = {x:g} is outside the joint "
                            f"limits [{lower[i]:g}, {upper[i]:g}]")
    for joint in robot.joints:
        i = joint.idx_q
        if joint.kind == "continuous" and abs(q[i] ** 2 + q[i + 1] ** 2 - 1) > UNIT_NORM_TOLERANCE:
            raise TaskError(f"{path}: field '{where}[{i}:{i + 2}]': the (cos, sin) of the "
                            f"continuous joint '{joint.name}', ({q[i]:g}, {q[i + 1]:g}), must "
                            "have unit norm")
    return {"q_reference": q}


def _safety(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The [safety] table: residual_tolerance and force_loop_z_max (> 0, finite each)."""
    if "safety" not in data:
        return {}
    table = _get(data, "safety", dict, "", path)
    _check_keys(table, SAFETY_KEYS, "safety.", path)
    result: dict[str, Any] = {}
    for key in ("residual_tolerance", "force_loop_z_max"):
        if key in table:
            number = _number(table[key], f"safety.{key}", path)
            if not 0 < number < float("inf"):
                raise TaskError(f"{path}: field 'safety.{key}' must be > 0 and finite, "
                                f"got {table[key]!r}")
            result[key] = number
    return result


def load_task(path: str | Path) -> Task:
    """Read and validate a task file; builds the robot model (Pinocchio) on the way. The
    function list is checked against the derivations by ``schemes.check_task``."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        data = tomllib.loads(raw.decode())
    except FileNotFoundError as exc:
        raise TaskError(f"task file not found: {path}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TaskError(f"{path}: not valid TOML: {exc}") from exc
    _check_keys(data, TOP_KEYS, "", path)
    if "robots" in data or "object" in data:
        return _workcell_task(data, raw, path)
    for key in ("name", "robot"):
        if key not in data:
            raise TaskError(f"{path}: missing field '{key}'")
    name = check_name(_get(data, "name", str, "", path), f"{path}: field 'name'")
    description = _get(data, "description", str, "", path) if "description" in data else ""

    robot_table = _get(data, "robot", dict, "", path)
    _check_keys(robot_table, ROBOT_KEYS, "robot.", path)
    if "frame" not in robot_table:
        raise TaskError(f"{path}: missing field 'robot.frame'")
    frame = _get(robot_table, "frame", str, "robot.", path)
    lock = _get(robot_table, "lock", list, "robot.", path) if "lock" in robot_table else []
    lock_positions = (
        _get(robot_table, "lock_positions", dict, "robot.", path)
        if "lock_positions" in robot_table
        else {}
    )
    has_erd, has_urdf = "example_robot_data" in robot_table, "urdf" in robot_table
    if has_erd == has_urdf:
        raise TaskError(f"{path}: give exactly one of 'robot.example_robot_data' and 'robot.urdf'")
    try:
        if has_erd:
            erd = _get(robot_table, "example_robot_data", str, "robot.", path)
            urdf_path = example_robot_urdf(erd)
            source = f"example-robot-data:{erd}"
        else:
            rel = _get(robot_table, "urdf", str, "robot.", path)
            urdf_path = path.parent / rel
            source = f"urdf:{rel}"
        payload = _payload(robot_table["payload"], path) if "payload" in robot_table else None
        robot = load_urdf(urdf_path, frame, lock, lock_positions, payload)
    except ModelError as exc:
        raise TaskError(f"{path}: robot: {exc}") from exc
    saturation = _saturation(robot_table, robot, path)
    wrist = None
    if "wrist" in robot_table:
        try:
            wrist = parse_wrist(robot_table["wrist"])
        except WristError as exc:
            raise TaskError(f"{path}: {exc}") from exc
    safety = _safety(data, path)

    contact = None
    if "contact" in data:
        try:
            contact = parse_contact(_get(data, "contact", dict, "", path), frame)
        except ContactError as exc:
            raise TaskError(f"{path}: {exc}") from exc

    surface = None
    if "surface" in data:
        try:
            surface = parse_surface(_get(data, "surface", dict, "", path))
        except SurfaceError as exc:
            raise TaskError(f"{path}: {exc}") from exc

    grasp = None
    if "grasp" in data:
        try:
            grasp = parse_grasp(_get(data, "grasp", dict, "", path), robot)
        except GraspError as exc:
            raise TaskError(f"{path}: {exc}") from exc

    environment = None
    if "environment" in data:
        try:
            environment = parse_environment(_get(data, "environment", dict, "", path))
        except EnvironmentTableError as exc:
            raise TaskError(f"{path}: {exc}") from exc

    codegen = _get(data, "codegen", dict, "", path) if "codegen" in data else {}
    _check_keys(codegen, CODEGEN_KEYS, "codegen.", path)
    functions = (
        _get(codegen, "functions", list, "codegen.", path)
        if "functions" in codegen
        else ["dynamics"]
    )
    function_names = _function_names(functions, f"{path}: field 'codegen.functions'")
    structure = None
    if "structure" in codegen:
        try:
            structure = parse_structure(codegen["structure"],
                                        None if contact is None else contact.rank,
                                        robot.payload is not None)
        except StructureError as exc:
            raise TaskError(f"{path}: {exc}") from exc
    return Task(
        name=name,
        description=description,
        file_name=path.name,
        robot=robot,
        robot_source=source,
        functions=function_names,
        digest=hashlib.sha256(raw).hexdigest(),
        contact=contact,
        surface=surface,
        grasp=grasp,
        environment=environment,
        path=str(path),
        wrist=wrist,
        structure=structure,
        **saturation,
        **safety,
        **_q_reference(robot_table, robot, path),
    )


def _workcell_task(data: dict[str, Any], raw: bytes, path: Path) -> Task:
    """A task of several robots holding one object (``[[robots]]``, ``[object]``, 000 Sec. 6;
    derive/dual_arm.py): its robot is the whole workcell as one tree."""
    for key in ("robots", "object", "name"):
        if key not in data:
            raise TaskError(f"{path}: missing field '{key}' (a task with [[robots]] needs "
                            "[object] and the other way round)")
    for key in ("robot", "contact", "surface", "grasp", "environment"):
        if key in data:
            raise TaskError(f"{path}: field '{key}': not with [[robots]] (the workcell's "
                            "contacts are [object]'s)")
    name = check_name(_get(data, "name", str, "", path), f"{path}: field 'name'")
    spec = parse_workcell(data["robots"], data["object"], path)
    saturation = _workcell_saturation(data["robots"], spec, path)
    codegen = _get(data, "codegen", dict, "", path) if "codegen" in data else {}
    _check_keys(codegen, {"functions": CODEGEN_KEYS["functions"]}, "codegen.", path)
    functions = _get(codegen, "functions", list, "codegen.", path) if "functions" in codegen \
        else ["workcell_control"]
    return Task(
        name=name,
        description=_get(data, "description", str, "", path) if "description" in data else "",
        file_name=path.name, robot=spec.robot,
        robot_source="workcell:" + ",".join(f"urdf:{a.urdf}" for a in spec.arms),
        functions=_function_names(functions, f"{path}: field 'codegen.functions'"),
        digest=hashlib.sha256(raw).hexdigest(), path=str(path), workcell=spec,
        **saturation, **_safety(data, path))


def _workcell_saturation(entries: list[dict[str, Any]], spec: WorkcellSpec, path: Path
                         ) -> dict[str, Any]:
    """Each arm's effort_limits and damping ([[robots]] entries), keyed on that arm's URDF
    joint names, as the workcell tree's joints (whose names an arm from an earlier arm's URDF
    has prefixed: ``_distinct``): arm k's joint at velocity index i is the tree's at
    offsets()[k] + i. A joint no arm's table names keeps the URDF's limit and the default D."""
    by_index = {j.idx_v: j.name for j in spec.robot.joints}
    limits: list[tuple[str, float]] = []
    damping: list[tuple[str, float]] = []
    for i, (entry, arm, offset) in enumerate(zip(entries, spec.arms, spec.offsets(),
                                                 strict=True)):
        own = _saturation(entry, arm.robot, path, f"robots[{i}]")
        tree = {j.name: by_index[offset + j.idx_v] for j in arm.robot.joints}
        limits += [(tree[joint], value) for joint, value in own.get("effort_limits", ())]
        given = own.get("damping")
        if isinstance(given, float):
            given = tuple((j.name, given) for j in arm.robot.joints)
        damping += [(tree[joint], value) for joint, value in given or ()]
    result: dict[str, Any] = {}
    if limits:
        result["effort_limits"] = tuple(limits)
    if damping:
        result["damping"] = tuple(damping)
    return result


def task_from_urdf(
    urdf: str | Path, frame: str, name: str, lock: list[str], functions: list[str],
    source: str | None = None, where: str | None = None,
) -> Task:
    """The task equivalent of ``codegen --urdf PATH --frame FRAME --name NAME [--lock ...]``
    (its functions are checked by ``schemes.check_task``, as a task file's); ``source``: the
    manifest's robot source (default ``urdf:<file name>``), ``where``: what errors name
    (default ``--urdf PATH``)."""
    check_name(name, "--name")
    function_names = _function_names(functions, "--functions")
    try:
        robot = load_urdf(urdf, frame, lock)
    except ModelError as exc:
        raise TaskError(f"{where or f'--urdf {urdf}'}: {exc}") from exc
    spec = repr((Path(urdf).name, frame, name, sorted(lock), functions)).encode()
    return Task(name, "", "", robot, source or f"urdf:{Path(urdf).name}", function_names,
                hashlib.sha256(spec).hexdigest())


__all__ = ["Task", "TaskError", "load_task", "task_from_urdf"]
