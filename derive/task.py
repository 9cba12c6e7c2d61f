"""Task files (``tasks/<name>.toml``): which robot, which operational frame, what to generate.

Schema (every key is checked; an unknown key is an error, so that a typo cannot pass silently)::

    name = "panda"                     # C prefix of every symbol: [a-z][a-z0-9_]*
    description = "..."                # optional, one line

    [robot]
    example_robot_data = "panda"       # an example-robot-data robot (name or path below robots/)
    # urdf = "robots/arm.urdf"         # ... or a URDF, relative to the task file
    frame = "panda_hand_tcp"           # operational frame
    lock = ["panda_finger_joint1"]     # optional: joints removed from the model ...
    lock_positions = { panda_finger_joint1 = [0.02] }   # ... at these positions (default neutral)

    effort_limits = { panda_joint1 = 50.0 }   # optional: N m|N per joint, overriding the URDF's
    damping = 2.0                      # optional: D of tau_safe = g(q) - D q_dot, N m s/rad|N s/m,
                                       #   one number or { joint = value } (default: 20/s M_ii)
    torque_rate_limit = 1000.0         # optional: N m/s|N/s; adds the inputs tau_prev and dt to
                                       #   every torque command (libfranka: 1000 N m/s)
    gravity_in_torque = false          # optional: bool, default true; false: every torque omits
                                       #   g(q), which the robot adds (libfranka), output g

    [robot.payload]                    # optional: rigid body held by the operational frame
    mass = 0.4                         # kg
    com = [0.0, 0.0, 0.1]              # m, operational-frame coordinates
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]   # kg m^2 about the com, operational-frame axes

    [contact]                          # optional: contact model of paper 000 (derive/contact.py)
    vertices = [{ position = [0, 0, 0.3], normal = [0, 0, 1] }]   # or normals / tangents / rank
    # frame = "world"                  # for normals/tangents: "world" or the operational frame

    [surface]                          # optional: constraint surface of paper 001 (surfaces.py)
    space = "pose"                     # X = [x; gamma] (6) or "position" (3); nv must equal it
    parameters = ["x", "z", "roll", "pitch", "yaw"]
    constants = { a = 0.3 }
    phi = ["x", "a*x + 0.5", "z", "roll", "pitch", "yaw"]
    domain = { x = [-0.2, 0.2] }       # optional, per parameter (default [-1, 1])

    [grasp]                            # optional: an object held by a hand (grasp.py), 001 Sec. 5
    fingertips = ["f0_tip", "f1_tip", "f2_tip"]
    contacts = [[...], ...]            # object frame, origin at the centre of mass
    normals = [[...], ...]             # inward unit normals at the contacts
    tool = [0, 0, -0.08]               # the point that follows [surface]
    mass = 0.02
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]

    [environment]                      # optional: a dynamic environment of paper 003
    dynamic = ["theta"]                # s_D; kinematic = [...] for s_K (environment.py)
    pose = ["cx + rho*cos(theta)", ...]   # Gamma(s): position and roll-pitch-yaw
    inertia = [["I_c"]]                # B_E(s_D); bias = ["b_c*theta_dot"] for n_E
    parameters = { I_c = 0.02, b_c = 0.1 }

    [safety]                           # optional
    residual_tolerance = 1e-3          # m, rad: above it a residual output returns OFF_MODEL
                                       #   (default: contract.RESIDUAL_TOLERANCE)

    [codegen]
    functions = ["dynamics"]           # names from hybridgen.derive.schemes.DERIVATIONS

Errors are ``TaskError`` with the file and the dotted field in the message. This module only
parses: it does not know the derivations, so whether the task can have the functions it lists
(known names, each once, the tables each one needs) is checked by the registry,
``hybridgen.derive.schemes.check_task(task)``, which codegen and the CLI call.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .contact import ContactError, ContactSpec, parse_contact
from .environment import EnvironmentSpec, EnvironmentTableError, parse_environment
from .errors import TaskError
from .grasp import GraspError, GraspSpec, parse_grasp
from .models import ModelError, Payload, Robot, example_robot_urdf, load_urdf
from .surfaces import SurfaceError, SurfaceSpec, parse_surface

NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]*\Z")
_TOP_KEYS = {"name", "description", "robot", "contact", "surface", "grasp", "environment",
             "safety", "codegen"}
_ROBOT_KEYS = {"example_robot_data", "urdf", "frame", "lock", "lock_positions", "payload",
               "effort_limits", "damping", "torque_rate_limit",
               "gravity_in_torque"}  # bool, default true: false, torques without g(q) (libfranka)
_PAYLOAD_KEYS = {"mass", "com", "inertia"}
_CODEGEN_KEYS = {"functions"}
_SAFETY_KEYS = {"residual_tolerance"}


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

    @property
    def functions_field(self) -> str:
        """Where ``functions`` came from, as error messages name it: "<file>: field
        'codegen.functions'", or "--functions" for a command-line task."""
        return f"{self.path}: field 'codegen.functions'" if self.path else "--functions"


def _check_keys(table: dict[str, Any], allowed: set[str], where: str, path: Path) -> None:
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
    _check_keys(table, _PAYLOAD_KEYS, where, path)
    missing = _PAYLOAD_KEYS - set(table)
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


def _saturation(table: dict[str, Any], robot: Robot, path: Path) -> dict[str, Any]:
    """The [robot] keys of the torque commands: effort_limits, damping, torque_rate_limit,
    gravity_in_torque."""
    result: dict[str, Any] = {}
    if "effort_limits" in table:
        result["effort_limits"] = _per_joint(table["effort_limits"], "robot.effort_limits",
                                             robot, path, positive=True)
    if "damping" in table:
        value = table["damping"]
        if isinstance(value, dict):
            result["damping"] = _per_joint(value, "robot.damping", robot, path, positive=False)
        else:
            number = _number(value, "robot.damping", path)
            if not 0 <= number < float("inf"):
                raise TaskError(f"{path}: field 'robot.damping' must be >= 0 and finite, "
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


def _safety(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The [safety] table: residual_tolerance (> 0, finite)."""
    if "safety" not in data:
        return {}
    table = _get(data, "safety", dict, "", path)
    _check_keys(table, _SAFETY_KEYS, "safety.", path)
    result: dict[str, Any] = {}
    if "residual_tolerance" in table:
        number = _number(table["residual_tolerance"], "safety.residual_tolerance", path)
        if not 0 < number < float("inf"):
            raise TaskError(f"{path}: field 'safety.residual_tolerance' must be > 0 and finite, "
                            f"got {table['residual_tolerance']!r}")
        result["residual_tolerance"] = number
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
    _check_keys(data, _TOP_KEYS, "", path)
    for key in ("name", "robot"):
        if key not in data:
            raise TaskError(f"{path}: missing field '{key}'")
    name = check_name(_get(data, "name", str, "", path), f"{path}: field 'name'")
    description = _get(data, "description", str, "", path) if "description" in data else ""

    robot_table = _get(data, "robot", dict, "", path)
    _check_keys(robot_table, _ROBOT_KEYS, "robot.", path)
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
    _check_keys(codegen, _CODEGEN_KEYS, "codegen.", path)
    functions = (
        _get(codegen, "functions", list, "codegen.", path)
        if "functions" in codegen
        else ["dynamics"]
    )
    function_names = _function_names(functions, f"{path}: field 'codegen.functions'")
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
        **saturation,
        **safety,
    )


def task_from_urdf(
    urdf: str | Path, frame: str, name: str, lock: list[str], functions: list[str]
) -> Task:
    """The task equivalent of ``codegen --urdf PATH --frame FRAME --name NAME [--lock ...]``
    (its functions are checked by ``schemes.check_task``, as a task file's)."""
    check_name(name, "--name")
    function_names = _function_names(functions, "--functions")
    try:
        robot = load_urdf(urdf, frame, lock)
    except ModelError as exc:
        raise TaskError(f"--urdf {urdf}: {exc}") from exc
    spec = repr((Path(urdf).name, frame, name, sorted(lock), functions)).encode()
    return Task(name, "", "", robot, f"urdf:{Path(urdf).name}", function_names,
                hashlib.sha256(spec).hexdigest())


__all__ = ["Task", "TaskError", "load_task", "task_from_urdf"]
