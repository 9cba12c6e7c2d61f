"""``hybridgen sweep SPEC.toml``: Monte-Carlo closed-loop robustness of a generated control law,
run through Dask (a ``LocalCluster`` by default, a scheduler's address for a real cluster).

A sweep draws ``samples`` parameter sets from the spec's distributions (seeded), closes the loop
of one control function on the Pinocchio plant for each (the scenarios of
``runtime.scenarios.contact`` and ``tracking``, which take these parameters), and measures each
run's outcome: the late errors against the spec's tolerances, the contact monitor, and every
generated call's status (degraded ticks counted, a refusal ends the run as ``refused``).

The spec (TOML; docs/sweeps.md, ``examples/sweep/``)::

    task = "tasks/panda_push.toml"      # relative to the working folder
    function = "unknown_env_control"    # a key of SCENARIOS
    samples = 32
    seed = 1
    duration = 1.0                      # s, simulated per run
    dt = 0.001                          # s, the control period (torque held over it)
    bins = 4                            # per swept parameter, in the summary and plot
    [parameters]                        # name = number | {uniform|loguniform|normal = [a, b]}
    plate_stiffness = { loguniform = [500.0, 50000.0] }   # N/m
    k_p = { uniform = [100.0, 800.0] }                      # s^-2
    [criteria]                          # tolerances on the late errors (t > 0.6 duration)
    force_error = 0.5                   # N

Parameters not named keep their defaults (``PARAMETERS``; ``hybridgen sweep --list-parameters``).
Model errors act on the plant only: the controller is the generated C of the nominal task.
Generated C is loaded inside each worker by path, once per worker thread (compiled modules are
not picklable); a real cluster's workers need hybridgen installed and the task and generated
folders at the same absolute paths.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin

from ...derive.task import Task, load_task
from ..core import GeneratedModule, InputError, StatusError, load
from ..simulation import RobotPlant, TranslatingEnvironment
from .common import reference_configuration
from .contact import push_scenario, rod_scenario
from .plots import pyplot, save_figure
from .tracking import computed_torque


class SweepError(ValueError):
    """A malformed sweep spec: the message names the key (and the allowed values)."""


@dataclass(frozen=True)
class Parameter:
    """A swept quantity: its unit, nominal value (the scenario's own default), the least value
    it may take (``minimum``, inclusive unless ``strict``), its kind and what it changes."""

    unit: str
    default: float
    minimum: float
    kind: str  # "initial state" | "gain" | "model error" | "contact"
    meaning: str
    strict: bool = True


# Shared by every scenario: the start state and the plant-only model errors.
_COMMON = {
    "payload_mass": Parameter(
        "kg", 0.0, 0.0, "model error", "an unmodelled sphere (radius 2 cm) at the operational "
        "frame's origin, on the plant only", strict=False),
    "mass_scale": Parameter(
        "-", 1.0, 0.0, "model error", "every link's mass and rotational inertia on the plant, "
        "times this factor (the controller keeps the URDF's)"),
}
_START = Parameter("rad", 0.0, 0.0, "initial state", "the start configuration moved by this "
                   "angle from the reference configuration, along a random unit direction "
                   "of joint space drawn per sample", strict=False)

PARAMETERS: dict[str, dict[str, Parameter]] = {
    "unknown_env_control": {
        "q0_offset": _START,
        "k_p": Parameter("s^-2", 400.0, 0.0, "gain", "PD stiffness on the pose along S1"),
        "k_v": Parameter("s^-1", 40.0, 0.0, "gain", "PD damping on the pose along S1"),
        "force_gain": Parameter("s^-1", 2.0, 0.0, "gain", "integral action on the measured "
                                "contact force in u_f", strict=False),
        **_COMMON,
        "plate_mass": Parameter("kg", 1.0, 0.0, "contact", "the plate's mass (unknown to (13))"),
        "plate_stiffness": Parameter("N/m", 2000.0, 0.0, "contact", "the plate's spring to "
                                     "the ground", strict=False),
        "plate_damping": Parameter("N s/m", 60.0, 0.0, "contact", "the plate's damper to the "
                                   "ground", strict=False),
    },
    "decoupled_control": {
        "q0_offset": _START,
        "k_p": Parameter("s^-2", 400.0, 0.0, "gain", "PD stiffness on the rod's pose"),
        "k_v": Parameter("s^-1", 40.0, 0.0, "gain", "PD damping on the rod's pose"),
        **_COMMON,
        "fixture_mass": Parameter("kg", 2.0, 0.0, "contact", "the faces' fixture, on a slide "
                                  "along (1, 0, 0.3) (Phi_e, b_e: known to the controller)"),
        "fixture_stiffness": Parameter("N/m", 400.0, 0.0, "contact", "the fixture's spring",
                                       strict=False),
        "fixture_damping": Parameter("N s/m", 5.0, 0.0, "contact", "the fixture's damper",
                                     strict=False),
    },
    "inverse_dynamics": {
        "initial_error": Parameter("rad", 0.1, 0.0, "initial state", "q_d(0) (-) q(0), every "
                                   "joint", strict=False),
        "omega": Parameter("rad/s", 10.0, 0.0, "gain", "k_p = omega^2, k_v = 2 omega"),
        **_COMMON,
    },
}

# Per function: the paper and claim (plot titles) and the measured errors: unit, default
# tolerance, meaning. Tracking errors are taken on the late samples (t > LATE * duration), the
# residuals of the closed-loop identities over the whole run.
LATE = 0.6


@dataclass(frozen=True)
class Scenario:
    title: str
    # name -> (unit, default tolerance, meaning); a None tolerance: measured and reported, a
    # criterion only where the spec's [criteria] sets one
    metrics: dict[str, tuple[str, float | None, str]]
    needs: str  # what the task must provide

    @property
    def tolerances(self) -> dict[str, float]:
        return {name: tol for name, (_, tol, _) in self.metrics.items() if tol is not None}

    @property
    def units(self) -> dict[str, str]:
        return {name: unit for name, (unit, _, _) in self.metrics.items()}


_FORCE = ("N", 0.5, "max |alpha - alpha_d| over the late samples")
SCENARIOS = {
    "unknown_env_control": Scenario(
        "004 (Featherstone): control (13) independent of the plate's unknown dynamics",
        {"motion_error": ("m, rad", 1e-3, "max |Pi e| (the controlled motion channel) over "
                          "the late samples"),
         "force_error": _FORCE,
         "identity_residual": ("-", None, "max relative residual of (14) a1 = u_m and (15) "
                               "f2 + Phi22^-1 a2 = u_f on the plant, whole run")},
        "r >= 1 face-vertex contacts ([contact] vertices: a tip, an edge, a face) on one "
        "plate and tick_004 in [codegen] functions, like tasks/panda_push.toml"),
    "decoupled_control": Scenario(
        "000 (Featherstone, Sonck Thiebaut, Khatib) Fig. 1: decoupled rod control (21)-(25) "
        "with the force loop of Fig. 5",
        {"position_error": ("m", 1e-3, "max |p_d - p| over the late samples"),
         "force_error": _FORCE,
         "identity_residual": ("-", None, "max relative residual of (24) and (25) on the "
                               "plant, whole run")},
        "two face-vertex contacts and [robot.payload] (the rod), like tasks/panda_rod.toml"),
    "inverse_dynamics": Scenario(
        "computed torque with the generated inverse_dynamics: e'' + k_v e' + k_p e = 0",
        {"joint_error": ("rad", 1e-3, "max |q_d (-) q| over joints and the late samples")},
        "inverse_dynamics in [codegen] functions, like tasks/panda.toml"),
}
OUTCOMES = ("converged", "not_converged", "refused", "failed")


# ---------------------------------------------------------------------------------------------
# The spec


@dataclass(frozen=True)
class Distribution:
    """``constant`` [a], ``uniform`` [lo, hi], ``loguniform`` [lo, hi] (lo > 0) or ``normal``
    [mean, std] (std >= 0)."""

    kind: str
    args: tuple[float, ...]

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        a = self.args
        if self.kind == "constant":
            return np.full(n, a[0])
        if self.kind == "uniform":
            return rng.uniform(a[0], a[1], n)
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(a[0]), math.log(a[1]), n))
        return rng.normal(a[0], a[1], n)

    def text(self) -> str:
        return (f"{self.args[0]:g}" if self.kind == "constant"
                else f"{self.kind}({', '.join(f'{x:g}' for x in self.args)})")


def _distribution(name: str, value: Any) -> Distribution:
    where = f"parameters.{name}"
    if isinstance(value, bool) or not isinstance(value, int | float | dict):
        raise SweepError(f"{where}: give a number or a table {{uniform|loguniform|normal = "
                         f"[a, b]}}, got {value!r}")
    if not isinstance(value, dict):
        return Distribution("constant", (float(value),))
    if len(value) != 1:
        raise SweepError(f"{where}: one distribution (uniform, loguniform or normal), got "
                         f"{sorted(value)}")
    ((kind, args),) = value.items()
    if kind not in ("uniform", "loguniform", "normal"):
        raise SweepError(f"{where}: unknown distribution '{kind}' (uniform, loguniform, normal)")
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in args)
            or not all(math.isfinite(x) for x in args)):
        raise SweepError(f"{where}.{kind}: two finite numbers, got {args!r}")
    a, b = float(args[0]), float(args[1])
    if kind in ("uniform", "loguniform") and not a < b:
        raise SweepError(f"{where}.{kind}: needs lo < hi, got [{a:g}, {b:g}]")
    if kind == "loguniform" and a <= 0:
        raise SweepError(f"{where}.loguniform: needs lo > 0, got {a:g}")
    if kind == "normal" and b < 0:
        raise SweepError(f"{where}.normal: the standard deviation must be >= 0, got {b:g}")
    return Distribution(kind, (a, b))


@dataclass(frozen=True)
class SweepSpec:
    """A campaign: the task and control function, how many runs, the distributions of the
    swept parameters (the others at their defaults) and the tolerances."""

    task: Path
    function: str
    samples: int = 16
    seed: int = 0
    duration: float = 1.0  # s
    dt: float = 1e-3  # s
    bins: int = 4
    parameters: dict[str, Distribution] = field(default_factory=dict)
    criteria: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.function not in SCENARIOS:
            raise SweepError(f"function: '{self.function}' cannot be swept (one of "
                             f"{', '.join(SCENARIOS)})")
        known = PARAMETERS[self.function]
        for name in self.parameters:
            if name not in known:
                raise SweepError(f"parameters.{name}: unknown parameter '{name}' for "
                                 f"{self.function} (known: {', '.join(known)})")
        for name, value in self.criteria.items():
            if name not in SCENARIOS[self.function].metrics:
                raise SweepError(f"criteria.{name}: unknown criterion '{name}' for "
                                 f"{self.function} (known: "
                                 f"{', '.join(SCENARIOS[self.function].metrics)})")
            if not (math.isfinite(value) and value > 0):
                raise SweepError(f"criteria.{name}: a positive tolerance, got {value}")
        for key in ("samples", "bins"):
            if getattr(self, key) < 1:
                raise SweepError(f"{key}: at least 1, got {getattr(self, key)}")
        for key in ("duration", "dt"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) > 0):
                raise SweepError(f"{key}: a positive time in s, got {getattr(self, key)}")

    @property
    def tolerances(self) -> dict[str, float]:
        return {**SCENARIOS[self.function].tolerances, **self.criteria}

    @property
    def swept(self) -> list[str]:
        """The parameters whose distribution is not a constant."""
        return [n for n, d in self.parameters.items() if d.kind != "constant"]

    def draw(self, nv: int) -> list[dict[str, Any]]:
        """``samples`` parameter sets (every parameter of the function, defaults where not
        given) and, per sample, the unit direction of ``q0_offset`` (nv). Sample i is drawn
        from its own stream ``default_rng([seed, i])``, so it does not depend on ``samples``:
        a longer campaign with the same seed extends a shorter one. A drawn value below a
        parameter's minimum is a SweepError naming it."""
        dists = {name: self.parameters.get(name, Distribution("constant", (spec.default,)))
                 for name, spec in PARAMETERS[self.function].items()}
        samples = []
        for i in range(self.samples):
            rng = np.random.default_rng([self.seed, i])
            values = {name: float(dist.draw(rng, 1)[0]) for name, dist in dists.items()}
            direction = rng.standard_normal(nv)
            samples.append({"sample": i, "parameters": values,
                            "direction": (direction / np.linalg.norm(direction)).tolist()})
        for name, spec in PARAMETERS[self.function].items():
            low = min(s["parameters"][name] for s in samples)
            if low < spec.minimum or (spec.strict and low <= spec.minimum):
                bound = ">" if spec.strict else ">="
                raise SweepError(f"parameters.{name}: {dists[name].text()} gives {low:g} "
                                 f"{spec.unit}; it must be {bound} {spec.minimum:g}")
        return samples


_SPEC_KEYS = {"task", "function", "samples", "seed", "duration", "dt", "bins", "parameters",
              "criteria"}


def load_spec(path: str | Path, **overrides: Any) -> SweepSpec:
    """Read a sweep spec (module docstring); ``overrides`` (samples, seed, ...) that are not
    None replace the file's values. SweepError names the key at fault."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SweepError(f"cannot read sweep spec {path}: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML ({exc})") from exc
    unknown = sorted(set(raw) - _SPEC_KEYS)
    if unknown:
        raise SweepError(f"{path}: unknown key '{unknown[0]}' (keys: "
                         f"{', '.join(sorted(_SPEC_KEYS))})")
    for key in ("task", "function"):
        if not isinstance(raw.get(key), str):
            raise SweepError(f"{path}: '{key}' must be a string, got {raw.get(key)!r}")
    for key, kind in (("samples", int), ("seed", int), ("bins", int), ("duration", float),
                      ("dt", float)):
        value = raw.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, kind | int)):
            raise SweepError(f"{path}: '{key}' must be a {kind.__name__}, got {value!r}")
    for key in ("parameters", "criteria"):
        if not isinstance(raw.get(key, {}), dict):
            raise SweepError(f"{path}: [{key}] must be a table")
    fields: dict[str, Any] = {k: raw[k] for k in ("samples", "seed", "duration", "dt", "bins")
                              if k in raw}
    fields.update({k: v for k, v in overrides.items() if v is not None})
    criteria = raw.get("criteria", {})
    for name, value in criteria.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SweepError(f"criteria.{name}: a positive tolerance, got {value!r}")
    return SweepSpec(Path(raw["task"]), raw["function"],
                     parameters={n: _distribution(n, v)
                                 for n, v in raw.get("parameters", {}).items()},
                     criteria={n: float(v) for n, v in criteria.items()}, **fields)


# ---------------------------------------------------------------------------------------------
# One run, inside a worker


@dataclass(frozen=True)
class Job:
    """What a worker needs for one run (picklable: paths, numbers)."""

    task: str  # absolute path of the task file
    generated: str  # absolute path of generated/<task>
    function: str
    duration: float
    dt: float
    tolerances: dict[str, float]
    sample: int
    parameters: dict[str, float]
    direction: list[float]


_LOADED: dict[tuple[str, str, int], tuple[Task, GeneratedModule]] = {}


def _loaded(task_path: str, folder: str) -> tuple[Task, GeneratedModule]:
    """The task and its generated module, loaded once per worker process and thread (a module's
    call buffers are not shared between threads)."""
    key = (task_path, folder, threading.get_ident())
    if key not in _LOADED:
        _LOADED[key] = (load_task(task_path), load(folder))
    return _LOADED[key]


class _Monitored:
    """The generated module as the scenarios call it (``module[name](**inputs)``), counting the
    calls that returned a degraded (positive) status, per function and label."""

    def __init__(self, module: GeneratedModule):
        self._module = module
        self.degraded: Counter[str] = Counter()

    def __getitem__(self, name: str) -> Callable[..., dict[str, np.ndarray]]:
        fn = self._module[name]

        def call(**inputs: Any) -> dict[str, np.ndarray]:
            out = fn(**inputs)
            if fn.last_status > 0:
                self.degraded[f"{name}:{fn.status_codes.get(fn.last_status, '?')}"] += 1
            return out

        return call

    @property
    def functions(self) -> Any:
        """The module's functions (a scenario picks a fused tick where the task has one)."""
        return self._module.functions


def plant_model(task: Task, payload_mass: float, mass_scale: float) -> pin.Model:
    """The plant's robot: the task's model with its links' inertias scaled by ``mass_scale``
    and a sphere of ``payload_mass`` kg (radius 2 cm) fixed at the operational frame."""
    model = pin.Model(task.robot.model)
    for i in range(1, model.njoints):
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(mass_scale * I.mass, I.lever, mass_scale * I.inertia)
    if payload_mass > 0:
        frame = model.frames[task.robot.frame_id]
        model.appendBodyToJoint(frame.parentJoint, pin.Inertia.FromSphere(payload_mass, 0.02),
                                frame.placement)
    return model


def _plant_task(task: Task, p: Mapping[str, float]) -> Task:
    """The task as the plant sees it (``plant_model``); the controller keeps the nominal C."""
    robot = dataclasses.replace(task.robot, model=plant_model(task, p["payload_mass"],
                                                              p["mass_scale"]))
    return dataclasses.replace(task, robot=robot)


def _start(task: Task, job: Job) -> np.ndarray:
    """q_ref (+) q0_offset d: the reference configuration moved along the sample's unit d."""
    model = task.robot.model
    q_ref = reference_configuration(model, task.robot.frame_id)
    step = job.parameters["q0_offset"] * np.asarray(job.direction)
    return np.asarray(pin.integrate(model, q_ref, step))


def _late(t: np.ndarray, duration: float) -> np.ndarray:
    return np.asarray(t) > LATE * duration


def check_scenario(task: Task, function: str) -> None:
    """SweepError unless ``task`` generates ``function`` and has what its scenario needs."""
    if function not in task.functions:
        raise SweepError(f"function: task '{task.name}' does not generate '{function}' "
                         f"(it has: {', '.join(task.functions)})")
    contact = task.contact
    if function == "unknown_env_control":  # push_scenario: any r vertices on the plate
        kind = "no [contact]" if contact is None else f"a '{contact.kind}' [contact]"
        if contact is None or contact.normals is None:
            raise SweepError(f"function: unknown_env_control sweeps need "
                             f"{SCENARIOS[function].needs}; task '{task.name}' has {kind}")
        if "tick_004" not in task.functions:
            raise SweepError(f"function: unknown_env_control sweeps run 004's fused tick; task "
                             f"'{task.name}' does not generate 'tick_004' (add it to "
                             "[codegen] functions)")
        n0 = np.asarray(contact.normals[0], dtype=float)
        for i, n in enumerate(contact.normals[1:], start=1):  # one plate, moving along -n0
            if not np.allclose(np.asarray(n, dtype=float), n0, rtol=0.0, atol=1e-9):
                raise SweepError(f"contact.normals[{i}]: unknown_env_control sweeps push one "
                                 f"plate along -normals[0] = {n0.tolist()}; task "
                                 f"'{task.name}' has normals[{i}] = {list(n)}, not parallel")
    if function == "decoupled_control" and (
            contact is None or contact.normals is None or len(contact.normals) != 2
            or task.robot.payload is None):
        raise SweepError(f"function: {function} sweeps need {SCENARIOS[function].needs}; task "
                         f"'{task.name}' has not")


def _run_push(task: Task, module: Any, job: Job) -> dict[str, float]:
    """004's push (``push_scenario``) on a plate of the sample's mass, spring and damper, moving
    along the contact normal; errors per ``SCENARIOS['unknown_env_control']``."""
    p = job.parameters
    contact = task.contact
    assert contact is not None and contact.normals is not None
    plate = TranslatingEnvironment(p["plate_mass"], p["plate_stiffness"], p["plate_damping"],
                                   -np.asarray(contact.normals[0]))
    log = push_scenario(module, _plant_task(task, p), plate, duration=job.duration, dt=job.dt,
                        kp=p["k_p"], kd=p["k_v"], force_gain=p["force_gain"],
                        q0=_start(task, job))
    late = _late(log["t"], job.duration)
    return {"motion_error": float(log["motion_channel_error"][late].max()),
            "force_error": float(np.abs(log["alpha"][late] - 15.0).max()),
            "identity_residual": float(max(log["motion_residual"].max(),
                                           log["force_residual"].max())),
            "contact_lost": float(bool((log["alpha"] < 0).any()))}


def _run_rod(task: Task, module: Any, job: Job) -> dict[str, float]:
    """000's rod (``rod_scenario``, Fig. 1) with the faces on a fixture of the sample's mass,
    spring and damper (Eq. (14)'s Phi_e, b_e given to the controller)."""
    p = job.parameters
    fixture = TranslatingEnvironment(p["fixture_mass"], p["fixture_stiffness"],
                                     p["fixture_damping"], [1.0, 0.0, 0.3])
    log = rod_scenario(module, _plant_task(task, p), fixture, duration=job.duration, dt=job.dt,
                       kp=p["k_p"], kd=p["k_v"], q0=_start(task, job))
    late = _late(log["t"], job.duration)
    return {"position_error": float(log["pose_error"][late].max()),
            "force_error": float(np.abs(log["alpha"] - log["alpha_d"])[late].max()),
            "identity_residual": float(max(log["motion_residual"].max(),
                                           log["force_residual"].max())),
            "contact_lost": float(bool(log["contact_lost"].any()))}


def _run_tracking(task: Task, module: Any, job: Job) -> dict[str, float]:
    """Computed torque (``computed_torque``) on the plant model of the sample's errors."""
    p = job.parameters
    plant = RobotPlant(plant_model(task, p["payload_mass"], p["mass_scale"]))
    demo = computed_torque(module, plant, omega=p["omega"], dt=job.dt, duration=job.duration,
                           initial_error=p["initial_error"])
    late = _late(demo.result.t, job.duration)
    return {"joint_error": float(np.abs(demo.error[late]).max()), "contact_lost": 0.0}


RUNS: dict[str, Callable[[Task, Any, Job], dict[str, float]]] = {
    "unknown_env_control": _run_push, "decoupled_control": _run_rod,
    "inverse_dynamics": _run_tracking}


def run_job(job: Job) -> dict[str, Any]:
    """One closed loop (in a worker): the table row of sample ``job.sample``: its parameters,
    ``outcome`` (one of OUTCOMES), the measured errors (NaN where the run did not finish),
    ``contact_lost``, ``degraded`` (ticks with a positive status), ``detail``, ``seconds``
    (wall time of the run) and ``cpu_seconds`` (the worker thread's CPU time: their ratio is
    the share of a core the run got)."""
    start, cpu = time.perf_counter(), time.thread_time()
    task, module = _loaded(job.task, job.generated)
    monitored = _Monitored(module)
    row: dict[str, Any] = {"sample": job.sample, **job.parameters}
    metrics = dict.fromkeys(SCENARIOS[job.function].metrics, math.nan)
    detail, contact_lost = "", False
    try:
        measured = RUNS[job.function](task, cast(Any, monitored), job)
        contact_lost = bool(measured.pop("contact_lost"))
        metrics.update(measured)
        finite = all(math.isfinite(v) for v in metrics.values())
        within = finite and all(metrics[k] <= tol for k, tol in job.tolerances.items())
        outcome = "converged" if within and not contact_lost else "not_converged"
        if not finite:
            detail = "non-finite error"
        elif contact_lost:
            detail = "contact lost"
        else:
            detail = ", ".join(k for k, tol in job.tolerances.items() if metrics[k] > tol)
    except (StatusError, InputError) as exc:  # a generated function refused: the run stops
        outcome, detail = "refused", str(exc).splitlines()[0]
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # the plant failed
        outcome, detail = "failed", f"{type(exc).__name__}: {str(exc).splitlines()[0]}"
    row.update(metrics)
    row.update(outcome=outcome, contact_lost=contact_lost,
               degraded=int(sum(monitored.degraded.values())),
               detail="; ".join(filter(None, [detail, *(
                   f"{k} x{n}" for k, n in sorted(monitored.degraded.items()))])),
               seconds=time.perf_counter() - start, cpu_seconds=time.thread_time() - cpu)
    return row


# ---------------------------------------------------------------------------------------------
# The campaign, on the client


@dataclass
class SweepResult:
    """The table (one row per sample, in sample order) and how it was run."""

    spec: SweepSpec
    task_name: str
    rows: list[dict[str, Any]]
    wall: float  # s, from the first submission to the last result
    workers: int

    @property
    def columns(self) -> list[str]:
        return ["sample", *PARAMETERS[self.spec.function],
                *SCENARIOS[self.spec.function].metrics, "outcome", "contact_lost",
                "degraded", "detail", "seconds", "cpu_seconds"]

    @property
    def throughput(self) -> float:
        """Runs per second of wall time (worker start-up excluded, first loads included)."""
        return len(self.rows) / self.wall

    @property
    def run_seconds(self) -> float:
        """Mean wall time of a run inside its worker (s)."""
        return float(np.mean([r["seconds"] for r in self.rows]))

    @property
    def cpu_seconds(self) -> float:
        """Mean CPU time of a run (s): its cost without the machine's other load."""
        return float(np.mean([r["cpu_seconds"] for r in self.rows]))

    @property
    def busy(self) -> float:
        """Sum of the runs' wall times over wall x workers: 1 when Dask keeps every worker busy
        (its scheduling overhead and the first loads lower it)."""
        return sum(r["seconds"] for r in self.rows) / (self.wall * self.workers)

    def outcomes(self) -> dict[str, int]:
        counts = Counter(r["outcome"] for r in self.rows)
        return {o: counts.get(o, 0) for o in OUTCOMES}

    def bins(self) -> dict[str, list[dict[str, Any]]]:
        """Per swept parameter, ``spec.bins`` equal-width bins over the drawn range (in log for a
        ``loguniform`` one): the range,
        the count, the success rate (converged / runs) and each error's median and maximum."""
        metrics = list(SCENARIOS[self.spec.function].metrics)
        table: dict[str, list[dict[str, Any]]] = {}
        for name in self.spec.swept:
            values = np.array([r[name] for r in self.rows])
            spacing = np.geomspace if self._logarithmic(name) else np.linspace
            edges = spacing(values.min(), values.max(), self.spec.bins + 1)
            index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0,
                            self.spec.bins - 1)
            entries = []
            for b in range(self.spec.bins):
                rows = [r for r, i in zip(self.rows, index, strict=True) if i == b]
                entry: dict[str, Any] = {"low": float(edges[b]), "high": float(edges[b + 1]),
                                         "runs": len(rows),
                                         "success": (sum(r["outcome"] == "converged"
                                                         for r in rows) / len(rows)
                                                     if rows else math.nan)}
                for m in metrics:
                    finite = [r[m] for r in rows if math.isfinite(r[m])]
                    entry[f"{m}_median"] = float(np.median(finite)) if finite else math.nan
                    entry[f"{m}_max"] = float(np.max(finite)) if finite else math.nan
                entries.append(entry)
            table[name] = entries
        return table

    def _logarithmic(self, name: str) -> bool:
        return self.spec.parameters.get(name, Distribution("constant", (0.0,))).kind == \
            "loguniform"

    def summary(self) -> str:
        spec = self.spec
        scenario = SCENARIOS[spec.function]
        counts = ", ".join(f"{o} {n}" for o, n in self.outcomes().items())
        lines = [f"{self.task_name} {spec.function}: {scenario.title}",
                 f"  {len(self.rows)} runs of {spec.duration:g} s (dt {spec.dt:g} s, seed "
                 f"{spec.seed}) in {self.wall:.1f} s on {self.workers} worker(s): "
                 f"{self.throughput:.2f} runs/s",
                 f"  outcomes: {counts}; tolerances (t > {LATE:g} duration): " + ", ".join(
                     f"{m} <= {v:g} {scenario.units[m]}" for m, v in spec.tolerances.items()),
                 f"  per run: {self.run_seconds:.2f} s wall, {self.cpu_seconds:.2f} s CPU "
                 f"(mean); busy {100 * self.busy:.0f}% of wall x workers"]
        metrics = list(scenario.metrics)
        for name, entries in self.bins().items():
            unit = PARAMETERS[spec.function][name].unit
            lines.append(f"  {name} [{unit}] ({spec.parameters[name].text()}): runs, success, "
                         + ", ".join(f"{m} median/max [{scenario.units[m]}]" for m in metrics))
            for e in entries:
                errors = "  ".join(f"{e[f'{m}_median']:9.2e} / {e[f'{m}_max']:9.2e}"
                                   for m in metrics)
                success = "   -" if e["runs"] == 0 else f"{100 * e['success']:4.0f}%"
                lines.append(f"    {e['low']:10.4g} .. {e['high']:<10.4g} {e['runs']:4d} "
                             f"{success}  {errors}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        spec = self.spec
        return {"task": self.task_name, "task_file": str(spec.task), "function": spec.function,
                "title": SCENARIOS[spec.function].title, "samples": spec.samples,
                "seed": spec.seed, "duration": spec.duration, "dt": spec.dt,
                "distributions": {n: d.text() for n, d in spec.parameters.items()},
                "units": {n: p.unit for n, p in PARAMETERS[spec.function].items()}
                | SCENARIOS[spec.function].units,
                "tolerances": spec.tolerances, "workers": self.workers, "wall": self.wall,
                "throughput": self.throughput, "run_seconds": self.run_seconds,
                "cpu_seconds": self.cpu_seconds, "busy": self.busy, "outcomes": self.outcomes(),
                "bins": self.bins(), "rows": self.rows}

    def write(self, out: str | Path) -> dict[str, Path]:
        """``out/<task>_<function>_sweep.csv``, ``.json`` and ``.png``."""
        import csv

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        stem = out / f"{self.task_name}_{self.spec.function}_sweep"
        paths = {"csv": stem.with_suffix(".csv"), "json": stem.with_suffix(".json"),
                 "png": stem.with_suffix(".png")}
        with paths["csv"].open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(self.rows)
        paths["json"].write_text(json.dumps(self.as_dict(), indent=1) + "\n")
        plot_sweep(self, paths["png"])
        return paths


def _distributed() -> Any:
    """The ``distributed`` package, or a SweepError saying which extra installs it."""
    try:
        import distributed
    except ImportError as exc:
        raise SweepError("hybridgen sweep needs dask and distributed: pip install "
                         "'hybridgen[sweep]'") from exc
    return distributed


def _client(workers: int, scheduler: str | None, processes: bool) -> tuple[Any, Any]:
    distributed = _distributed()
    Client, LocalCluster = distributed.Client, distributed.LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_sweep(spec: SweepSpec, generated: str | Path = "generated", workers: int = 1,
              scheduler: str | None = None, progress: bool = False,
              processes: bool = True) -> SweepResult:
    """Draw the samples, run them on a Dask cluster (``scheduler``'s address, else a
    ``LocalCluster`` of ``workers`` single-threaded workers, processes or threads), gather the
    rows in sample order. ``progress``: distributed's text progress bar."""
    progress_bar = _distributed().progress
    if workers < 1:
        raise SweepError(f"workers: at least 1, got {workers}")
    task_path = spec.task.resolve()
    task = load_task(task_path)
    folder = (Path(generated) / task.name).resolve()
    check_scenario(task, spec.function)
    if not (folder / "manifest.json").is_file():
        raise SweepError(f"no generated code in {folder}; run `hybridgen codegen {spec.task}`")
    tolerances = spec.tolerances
    jobs = [Job(str(task_path), str(folder), spec.function, spec.duration, spec.dt, tolerances,
                s["sample"], s["parameters"], s["direction"])
            for s in spec.draw(task.robot.nv)]
    client, cluster = _client(workers, scheduler, processes)
    try:
        n_workers = len(client.scheduler_info()["workers"])
        start = time.perf_counter()
        futures = client.map(run_job, jobs, pure=False)
        if progress:
            progress_bar(futures)
        rows = client.gather(futures)
        wall = time.perf_counter() - start
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepResult(spec, task.name, sorted(rows, key=lambda r: r["sample"]), wall,
                       n_workers)


COLOURS = {"converged": "tab:green", "not_converged": "tab:red", "refused": "black",
           "failed": "tab:purple"}


def plot_sweep(result: SweepResult, path: str | Path) -> Path:
    """Per swept parameter (columns): each error against the parameter (log y, one marker per
    run, coloured by outcome, a cross at the top for a run that measured none, the tolerance
    dashed), and the success rate per bin."""
    plt = pyplot()
    spec = result.spec
    scenario = SCENARIOS[spec.function]
    names = spec.swept or [next(iter(PARAMETERS[spec.function]))]
    metrics = list(scenario.metrics)
    fig, axes = plt.subplots(len(metrics) + 1, len(names), squeeze=False,
                             figsize=(max(4.0 * len(names), 7.0), 2.8 * (len(metrics) + 1)))
    bins = result.bins()
    for j, name in enumerate(names):
        unit = PARAMETERS[spec.function][name].unit
        x = np.array([r[name] for r in result.rows])
        for i, m in enumerate(metrics):
            ax = axes[i, j]
            y = np.array([r[m] for r in result.rows])
            ax.set_yscale("log")
            for outcome, colour in COLOURS.items():
                pick = np.array([r["outcome"] == outcome for r in result.rows])
                measured = pick & np.isfinite(y)
                if measured.any():
                    ax.plot(x[measured], np.maximum(y[measured], 1e-16), "o", ms=4,
                            color=colour, label=f"{outcome} ({int(pick.sum())})")
                if (pick & ~measured).any():  # no error measured: a cross at the top edge
                    ax.plot(x[pick & ~measured], np.full(int((pick & ~measured).sum()), 0.97),
                            "x", ms=6, color=colour, transform=ax.get_xaxis_transform(),
                            label=f"{outcome} ({int(pick.sum())}), x: no error measured")
            if m in spec.tolerances:
                ax.axhline(spec.tolerances[m], ls="--", color="grey", lw=1,
                           label=f"tolerance {spec.tolerances[m]:g} {scenario.units[m]}")
            ax.set_ylabel(f"{m} [{scenario.units[m]}]")
            if result._logarithmic(name):
                ax.set_xscale("log")
            if j == 0:
                ax.legend(fontsize=7, loc="best")
        ax = axes[-1, j]
        if name in bins:
            entries = bins[name]
            ax.bar([e["low"] for e in entries],
                   [100 * e["success"] if e["runs"] else 0 for e in entries],
                   width=[e["high"] - e["low"] or 1.0 for e in entries], align="edge",
                   color="tab:green", alpha=0.6, edgecolor="white", label="converged / runs")
            for e in entries:
                centre = (math.sqrt(e["low"] * e["high"]) if result._logarithmic(name)
                          else (e["low"] + e["high"]) / 2)
                ax.annotate(f"n={e['runs']}", (centre, 2), ha="center", fontsize=7)
            if result._logarithmic(name):
                ax.set_xscale("log")
        ax.set_ylim(0, 105)
        ax.set_ylabel("success per bin [%]")
        ax.set_xlabel(f"{name} [{unit}]")
        if j == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{scenario.title}\n{result.task_name}: {len(result.rows)} runs, seed "
                 f"{spec.seed}, {spec.duration:g} s each; errors over t > {LATE:g} x duration",
                 fontsize=10)
    return save_figure(fig, path)


def parameters_text(function: str | None = None) -> str:
    """The sweepable parameters of ``function`` (every function if None): name, unit, default,
    kind, meaning; and the measured errors with their default tolerances."""
    lines = []
    for name in [function] if function else list(SCENARIOS):
        if name not in SCENARIOS:
            raise SweepError(f"function: '{name}' cannot be swept (one of "
                             f"{', '.join(SCENARIOS)})")
        scenario = SCENARIOS[name]
        lines.append(f"{name}: {scenario.title}\n  task: {scenario.needs}")
        for p, spec in PARAMETERS[name].items():
            lines.append(f"  {p:18s} [{spec.unit}] default {spec.default:g} ({spec.kind}): "
                         f"{spec.meaning}")
        for m, (unit, tol, meaning) in scenario.metrics.items():
            default = "none (reported)" if tol is None else f"{tol:g}"
            lines.append(f"  criterion {m:18s} [{unit}] default {default}: {meaning}")
    return "\n".join(lines) + "\n"


def parameters_markdown() -> str:
    """``parameters_text`` as the Markdown tables of docs/sweeps.md (a test keeps them equal)."""
    lines = []
    for name, scenario in SCENARIOS.items():
        lines += [f"**`{name}`**: {scenario.title}; task: {scenario.needs}.", "",
                  "| parameter | unit | default | kind | what it changes |",
                  "|---|---|---|---|---|"]
        lines += [f"| `{p}` | {spec.unit} | {spec.default:g} | {spec.kind} | {spec.meaning} |"
                  for p, spec in PARAMETERS[name].items()]
        lines += ["", "| measured | unit | default tolerance | what |", "|---|---|---|---|"]
        lines += [f"| `{m}` | {unit} | {'none (reported)' if tol is None else f'{tol:g}'} | "
                  f"{meaning} |" for m, (unit, tol, meaning) in scenario.metrics.items()]
        lines.append("")
    return "\n".join(lines)
