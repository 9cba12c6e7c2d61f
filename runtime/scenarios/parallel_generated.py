"""Paper 002's generated controllers (generated/ur5_parallel, generated/panda_parallel) as the
scenarios' controllers: ``GeneratedLaw`` wraps one generated function with its gains and keeps
its state as a control loop on a robot would.

Each tick calls ``<task>_<law>_eval`` with (q, q_dot, the reference, f_d, f_meas, z, dt, the
gains; the generated laws take f_meas as the force the robot exerts on the plane, the
scenarios' plant reports the plane's force on the robot: the wrapper negates it), applies
``tau`` on a status >= 0 and takes ``z_next``; on a refusal it applies the documented
``tau_safe`` (g(q) - D q_dot) and keeps z (docs/safety.md), and counts the tick in ``refused``.
``make_generated(name, arm, reference, ...)`` builds the law of ``parallel.LAWS`` with the
gains of ``parallel`` (runtime/scenarios/parallel.py), so a scenario runs the generated C or
the numpy reference laws (``parallel_laws``) with the same numbers.

Differences from the reference laws, by design of the generated functions (their docstrings):
the adaptive laws estimate every body's parameters (pi_hat: 10 per body for (41), theta_hat: 4
per body for (66)), initialised at the model's, with the scenarios' adaptation gains on the
body that carries the task frame (the payload's) and 1e-3 of them on the others; the output
feedback's filters (68), (70) are stepped exactly (zero-order hold) rather than by Euler; the
Panda's null-space torque of (48)-(69) is -k_N N^T N q_dot with the joint gravity (the
reference: N_T (g_q - k_N q_dot), as the tracking laws).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from pathlib import Path

import numpy as np

from ..core import GeneratedFunction, GeneratedModule, InputError, StatusError, load
from . import parallel_laws as laws

ROOT = Path(__file__).resolve().parents[2]
TASKS = {"ur5": "ur5_parallel", "panda": "panda_parallel"}
"""The generated task of each scenario arm (tasks/<task>.toml: the same robot, lock and frame
as ``parallel.arm``)."""
FUNCTIONS = {"inverse_dynamics": "parallel_inverse_dynamics",
             "passivity": "parallel_passivity",
             "passivity_adaptive": "parallel_passivity_adaptive",
             "pid": "parallel_pid",
             "pid_adaptive_gravity": "parallel_pid_adaptive_gravity",
             "output_feedback": "parallel_output_feedback"}


@cache
def module(arm_name: str, generated: Path = ROOT / "generated") -> GeneratedModule:
    return load(generated / TASKS[arm_name])


class GeneratedLaw:
    """A generated paper-002 function as a ``parallel_laws.ParallelController``.

    ``fixed``: the inputs that do not change (gains, dt, theta_hat, Gamma, ...); ``reference``:
    t -> (x_d, x_d_dot, x_d_ddot), of which the function takes the inputs it has; ``z0``: the
    initial state (zeros where None), or ``init`` (a generated ``_init`` function of (q, f_d,
    f_meas, its fixed inputs)) to compute it from the first measurement."""

    def __init__(self, fn: GeneratedFunction, fixed: Mapping[str, object],
                 reference: laws.Reference, f_d: np.ndarray, z0: np.ndarray | None = None,
                 init: GeneratedFunction | None = None):
        self.fn = fn
        self.fixed = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in fixed.items()}
        self.reference = reference
        self.f_d = np.asarray(f_d, dtype=float)
        size = next(p.size for p in fn.inputs if p.name == "z")
        self.z = np.zeros(size) if z0 is None else np.array(z0, dtype=float)
        self.init = init
        self.refused = 0
        self.statuses: list[int] = []

    def start(self, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray) -> None:
        if self.init is None:
            return
        names = {p.name for p in self.init.inputs}
        given = {"q": q, "f_d": self.f_d, "f_meas": -np.asarray(f_meas), **self.fixed}
        self.z = np.array(self.init(**{k: v for k, v in given.items() if k in names})["z0"])

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray
             ) -> np.ndarray:
        x_d, x_d_dot, x_d_ddot = self.reference(t)
        given = {"q": q, "q_dot": q_dot, "x_d": x_d, "x_d_dot": x_d_dot,
                 "x_d_ddot": x_d_ddot, "f_d": self.f_d, "f_meas": -np.asarray(f_meas),
                 "z": self.z,
                 **self.fixed}
        inputs = {p.name: given[p.name] for p in self.fn.inputs}
        try:
            out = self.fn(**inputs)
        except (StatusError, InputError) as err:
            self.refused += 1
            self.statuses.append(self.fn.last_status)
            return np.asarray(err.kept["tau_safe"])
        self.statuses.append(self.fn.last_status)
        self.z = np.array(out["z_next"])
        return np.asarray(out["tau"])


def model_parameters(arm_robot: object, per_body: int) -> np.ndarray:
    """The model's parameters per body (Pinocchio's order, first ``per_body`` of each): the
    initial pi_hat (10) or theta_hat (4)."""
    model = arm_robot.model  # type: ignore[attr-defined]
    return np.concatenate([model.inertias[j].toDynamicParameters()[:per_body]
                           for j in range(1, model.njoints)])


def make_generated(name: str, a: object, reference: laws.Reference, f_d: np.ndarray,
                   gains: Mapping[str, float], dt: float, gamma: np.ndarray | None = None,
                   nu_delta: tuple[float, float] | None = None,
                   generated: Path = ROOT / "generated") -> GeneratedLaw:
    """The generated law ``name`` (parallel.LAWS) for the scenario arm ``a`` (parallel.Arm)
    with ``gains`` (the paper's names), the sample time ``dt`` and, for the redundant Panda,
    the arm's null-space gain k_N; ``gamma`` (10 x 10, (41), the task-frame body's) and
    ``nu_delta`` ((66)) for the adaptive laws."""
    arm_name = a.name  # type: ignore[attr-defined]
    mod = module(arm_name, generated)
    fn = mod[FUNCTIONS[name]]
    names = {p.name for p in fn.inputs}
    fixed: dict[str, object] = {"dt": dt, **{k: v for k, v in gains.items() if k in names}}
    if "k_N" in names:
        fixed["k_N"] = a.k_N  # type: ignore[attr-defined]
    robot = a.robot  # type: ignore[attr-defined]
    z0 = None
    if name == "passivity_adaptive":
        assert gamma is not None
        nb = robot.model.njoints - 1
        blocks = [1e3 * gamma] * (nb - 1) + [gamma]  # the task frame's body adapts
        Gamma = np.zeros((10 * nb, 10 * nb))
        for i, block in enumerate(blocks):
            Gamma[10 * i:10 * i + 10, 10 * i:10 * i + 10] = block
        fixed["Gamma"] = Gamma
        z0 = np.concatenate([np.zeros(3), model_parameters(robot, 10)])
    if name == "pid":
        fixed["theta_hat"] = model_parameters(robot, 4)
    if name == "pid_adaptive_gravity":
        assert nu_delta is not None
        fixed["nu"], fixed["delta"] = nu_delta
        z0 = np.concatenate([np.zeros(3), model_parameters(robot, 4)])
    init = mod["parallel_output_feedback_init"] if name == "output_feedback" else None
    return GeneratedLaw(fn, fixed, reference, f_d, z0, init)
