"""``hybridgen simulate TASK.toml``: close the loop of a task's generated control function on
the Pinocchio plant and measure the error decay against the one the scheme predicts.

Gains and reference are generic: k_p = 100 s^-2, k_v = 20 s^-1 (s^2 + k_v s + k_p has a double
root at -w, w = 10 rad/s), a small constant offset from the start pose (the task's
``start_configuration``: its robot.q_reference, else ``reference_configuration``), start at
rest. The predicted error is then
e(t) = e0 (1 + w t) e^{-w t} (e'' + k_v e' + k_p e = 0 from (e0, 0)):

- ``inverse_dynamics``: computed torque, joint error q_d (-) q (nv), 0.05 rad per joint.
- ``decoupled_control`` (000, (21)-(25)): the contact from the task's geometry (its vertices on
  ``ContactPlant``, or its normals, in the tool or the world, on ``FrameContactPlant``),
  N, T, T_dot_beta from the generated ``contact``, a PD on the pose along the allowed motions
  (2 cm in the plane and 0.1 rad about its normal), f_c_u = N alpha_d (10 N along each force
  normal; through ``force_loop`` when the task has it and a payload, whose inertia the wrist
  sensor compensates), A = B = 1; and the residuals of the identities (24), (25) at every
  sample. Where the task generates ``tick_000_pd`` the tick is that one call (the PD on the
  pose inside it, on this tick's theta and T_dot_beta; without a payload its force loop runs
  with k_p = k_i = 0, f_c_u = N alpha_d); else the three calls.
- ``unknown_env_control`` (004): ``push_scenario`` on a light plate; residuals of (14), (15).
- ``wrist_control`` (004 Fig. 3(b)): ``wrist_push_scenario`` on the same plate, one
  ``wrist_tick`` call a sample (law (13) and the inner loop); residuals of (14), (15) with the
  realised f^r, and the inner loop's |f^r - f^r_cmd|.
- ``cole_control`` (001 Theorem 3): ``cole_scenario`` holding u_d constant; e_r against the
  same decay, e_f against e^{-k_f t} (k_f = 5 s^-1); identities (19), (23).
- ``hand_control`` (001 Theorem 4): ``hand_scenario`` likewise; identities (48), (51).
- ``parallel_pid`` (002 Sec. 5): one ``parallel_pid`` call a sample on a compliant plane
  (k = 1e4 N/m, n = -z, touching at the start), f_d = 10 N along n, x_d 2 cm along the plane
  and 2 cm behind it (``parallel.set_point``); epsilon = x_e - x against the linearisation
  (57) at the equilibrium x_e of (44), z(t) = exp(F t) z(0), z = (x_dot, epsilon, w).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedFunction, GeneratedModule, StatusError
from ..simulation import (
    ContactPlant,
    FrameContactPlant,
    RobotPlant,
    State,
    SurfacePlant,
    TranslatingEnvironment,
    measured_wrench,
    object_inertia,
    simulate,
)
from .common import (
    Log,
    pose_error,
    reference_configuration,
    relative,
    second_order_decay,
    start_configuration,
)
from .contact import PUSH_FORCE_GAIN, push_scenario, start_state, vertices_of
from .plots import pyplot, save_figure
from .surfaces import cole_scenario, hand_scenario, numeric_surface

K_P, K_V, K_F = 100.0, 20.0, 5.0
SCHEMES = {  # control function -> the title of its plot and summary
    "inverse_dynamics": "computed torque with the generated inverse_dynamics",
    "decoupled_control": "000: decoupled motion/force control (21)-(25)",
    "unknown_env_control": "004: control independent of the environment (13)",
    "wrist_control": "004 Fig. 3(b): law (13) through a compliant wrist and its inner loop",
    "cole_control": "001: constraint-surface control, Theorem 3",
    "hand_control": "001: multifinger hand control, Theorem 4",
    "force_control": "003: force along the dynamic directions, law (20)",
    "motion_control": "003: position along the dynamic directions, law (22)",
    "parallel_pid": "002: parallel force/position regulation, PID (48)",
}


class NotSimulable(ValueError):
    """The task has no control function, or lacks what its scheme needs in closed loop."""


@dataclass
class Summary:
    """What a closed loop measured at the samples t (s): per error, ``measured`` and
    ``predicted`` |e|/|e0| and ``difference`` |e - e_pred|/|e0| (max over components), ``gap``
    the difference's maximum;
    ``identities``: per-sample residuals; the gains (s^-2, s^-1) and free-text notes."""

    task: str
    function: str
    dt: float
    duration: float
    gains: dict[str, float]
    t: np.ndarray
    measured: dict[str, np.ndarray] = field(default_factory=dict)
    predicted: dict[str, np.ndarray] = field(default_factory=dict)
    difference: dict[str, np.ndarray] = field(default_factory=dict)
    gap: dict[str, float] = field(default_factory=dict)
    identities: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def title(self) -> str:
        return SCHEMES[self.function]

    def record(self, name: str, error: np.ndarray, predicted: np.ndarray) -> None:
        """Error samples (N+1 x k) against the prediction (N+1 x k)."""
        scale = float(np.abs(error[0]).max())
        self.measured[name] = np.abs(error).max(axis=1) / scale
        self.predicted[name] = np.abs(predicted).max(axis=1) / scale
        self.difference[name] = np.abs(error - predicted).max(axis=1) / scale
        self.gap[name] = float(self.difference[name].max())

    def as_dict(self) -> dict[str, Any]:
        checkpoints = [k for k in (int(round(s / self.dt)) for s in (0.1, 0.2, 0.3, 0.5))
                       if k < len(self.t)]
        return {
            "task": self.task, "function": self.function, "title": self.title, "dt": self.dt,
            "duration": self.duration, "gains": self.gains, "gap": self.gap,
            "decay": {name: [{"t": float(self.t[k]), "measured": float(m[k]),
                              "predicted": float(self.predicted[name][k])} for k in checkpoints]
                      for name, m in self.measured.items()},
            "identities": {name: float(np.max(r)) for name, r in self.identities.items()},
            "notes": self.notes,
        }

    def text(self) -> str:
        lines = [f"{self.task} {self.function}: {self.title}"]
        for name, entries in self.as_dict()["decay"].items():
            marks = ", ".join(f"{e['t']:.1f} s {e['measured']:.3e} (predicted "
                              f"{e['predicted']:.3e})" for e in entries)
            lines.append(f"  {name} |e|/|e0|: {marks}; max gap {self.gap[name]:.1e}")
        for name, r in self.identities.items():
            lines.append(f"  identity {name}: max residual {float(np.max(r)):.1e}")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def controls_of(task: Task) -> list[str]:
    """The task's control functions, in the order of ``SCHEMES``; NotSimulable if none (the
    message lists the functions that would make the task simulable)."""
    functions = [f for f in SCHEMES if f in task.functions]
    if not functions:
        raise NotSimulable(f"task '{task.name}' has no control function; add one of "
                           f"{', '.join(SCHEMES)} to its [codegen] functions to simulate it")
    return functions


def _decay(t: np.ndarray, e0: np.ndarray) -> np.ndarray:
    """e0 (1 + w t) e^{-w t} per component (N+1 x k): e'' + k_v e' + k_p e = 0 from rest."""
    return np.column_stack([second_order_decay(t, float(e), 0.0, K_P, K_V) for e in e0])


def computed_torque_loop(task: Task, module: GeneratedModule, dt: float,
                         duration: float) -> Summary:
    """Computed torque to q_d = q_ref (+) 0.05 rad (every joint) from rest at q_ref."""
    robot = task.robot
    model = robot.model
    q_ref = start_configuration(task)
    q_d = np.asarray(pin.integrate(model, q_ref, 0.05 * np.ones(model.nv)))
    inverse_dynamics = module["inverse_dynamics"]

    def controller(t: float, x: State) -> np.ndarray:
        e = np.asarray(pin.difference(model, x.q, q_d))
        return inverse_dynamics(q=x.q, q_dot=x.v, q_ddot=K_P * e - K_V * x.v)["tau"]

    result = simulate(RobotPlant(model), controller, State(q_ref, np.zeros(model.nv)), dt,
                      duration)
    error = np.array([pin.difference(model, q, q_d) for q in result.q])
    summary = Summary(task.name, "inverse_dynamics", dt, duration,
                      {"k_p": K_P, "k_v": K_V}, result.t)
    summary.record("joint error q_d - q [rad]", error, _decay(result.t, error[0]))
    return summary


def force_normal(N: np.ndarray) -> np.ndarray | None:
    """The unit n if the contact basis N (6 x r) is one pure force n plus couples orthogonal to
    it (a face or an edge on a plane), else None."""
    forces = [j for j in range(N.shape[1]) if np.linalg.norm(N[:3, j]) > 0]
    if len(forces) != 1 or np.linalg.norm(N[3:, forces[0]]) > 0:
        return None
    n = N[:3, forces[0]] / np.linalg.norm(N[:3, forces[0]])
    couples = [N[3:, j] for j in range(N.shape[1]) if j != forces[0]]
    return None if any(abs(c @ n) > 1e-12 for c in couples) else n


def decoupled_loop(task: Task, module: GeneratedModule, dt: float, duration: float,
                   fused: bool | None = None) -> Summary:
    """000's decoupled control on the task's contact plant (fixed environment, A = B = 1);
    ``fused``: one ``tick_000_pd`` call per tick (default: where the task generates it), or
    the three calls ``contact``, ``force_loop``, ``decoupled_control``."""
    if fused is None:
        fused = "tick_000_pd" in task.functions
    contact, robot = task.contact, task.robot
    if contact is None or "contact" not in task.functions:
        raise NotSimulable(f"task '{task.name}': decoupled_control needs N, T and T_dot_beta; "
                           "generate 'contact' from the task's [contact] geometry")
    state0 = start_state(task, None, None)
    notes = []
    oMf0 = module["dynamics"](q=state0.q, q_dot=state0.v)["oMf"]
    c0 = module["contact"](q=state0.q, q_dot=state0.v, v_e=np.zeros(6))
    plant: ContactPlant | FrameContactPlant
    normal = None
    if contact.kind == "vertices":
        plant = ContactPlant(robot.model, robot.frame, vertices_of(task), state0)
        assert contact.normals is not None
        if np.ptp(contact.normals, axis=0).max() == 0.0:  # one plane normal: a face or an edge
            normal = contact.normals[0]
    elif contact.kind == "normals":
        assert contact.vectors is not None
        in_frame = contact.frame == "operational"
        plant = FrameContactPlant(robot.model, robot.frame, contact.vectors, in_frame)
        n = force_normal(contact.vectors)
        normal = None if n is None else (oMf0[:3, :3] @ n if in_frame else n)
    else:
        raise NotSimulable(f"task '{task.name}': no plant for a '{contact.kind}' contact; give "
                           "it as [contact] vertices or normals")
    if normal is not None:  # slide 2 cm along two in-plane axes and turn 0.1 rad about n
        a = np.cross(normal, np.eye(3)[int(np.argmin(np.abs(normal)))])
        a /= np.linalg.norm(a)
        offset = np.concatenate([0.02 * (a + np.cross(normal, a)), 0.1 * normal])
    else:  # the allowed motions at the start, least squares
        T0 = c0["T"].reshape(6, -1)
        offset = T0 @ np.linalg.lstsq(T0, np.array([0.02, 0.02, 0.02, 0.1, 0.1, 0.1]),
                                      rcond=None)[0]
        notes.append("the allowed motions turn with q, so the pose error leaves range(T) and "
                     "the decay is predicted only to first order in the offset")
    p_d, R_d = oMf0[:3, 3] + offset[:3], pin.exp3(offset[3:]) @ oMf0[:3, :3]
    r = contact.rank
    alpha_d = np.full(r, 10.0)  # N (vertices, force normals), 0 N m on the couples
    if contact.vectors is not None:
        alpha_d[np.linalg.norm(contact.vectors[:3], axis=0) == 0] = 0.0
    payload = (task.robot.payload.spatial_inertia()
               if task.robot.payload is not None and "force_loop" in task.functions else None)
    zeros6, zeros66, eye6 = np.zeros(6), np.zeros((6, 6)), np.eye(6)
    log = Log()
    z = np.zeros(r)
    last: dict[str, Any] = {}
    gains = {"K_P_pose": np.full(6, K_P), "K_V_pose": np.full(6, K_V)}

    def fused_tick(x: State, oMf: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        nonlocal z
        if payload is not None:  # the force loop of Fig. 5 on the wrist sensor
            L0o = object_inertia(payload, oMf[:3, :3])
            f_meas = measured_wrench(last["dyn"], L0o) if "dyn" in last else None
            loop = {"Lambda_0o": L0o, "k_p": np.full(r, 0.2), "k_i": np.full(r, 5.0)}
        else:  # no sensor: f_c_u = N alpha_d
            f_meas, loop = zeros6, {"Lambda_0o": zeros66, "k_p": np.zeros(r), "k_i": np.zeros(r)}
        if f_meas is None:  # the first tick reads N alpha_d at this tick's N
            f_meas = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)["N"].reshape(6, -1) @ alpha_d
        out = module["tick_000_pd"](
            q=x.q, q_dot=x.v, v_e=zeros6, f_meas=f_meas, alpha_d=alpha_d, z=z,
            dt=np.array([dt]), Phi_e=zeros66, b_e=zeros6, A=eye6, B=eye6, p_d=p_d, R_d=R_d,
            v_d=zeros6, a_d=zeros6, tau_0=-5.0 * x.v, **loop, **gains)
        z = out["z_next"]
        return out, out["e"]

    def three_calls(x: State, oMf: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        nonlocal z
        c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
        e = pose_error(p_d, R_d, oMf)
        theta_dot_prime_u = K_P * e - K_V * c["theta"] - c["T_dot_beta"]
        if payload is not None:  # the force loop of Fig. 5 on the wrist sensor
            L0o = object_inertia(payload, oMf[:3, :3])
            f_meas = (measured_wrench(last["dyn"], L0o) if "dyn" in last
                      else c["N"].reshape(6, -1) @ alpha_d)
            fl = module["force_loop"](f_meas=f_meas, theta=c["theta"], N=c["N"], Lambda_0o=L0o,
                                      alpha_d=alpha_d, z=z, k_p=np.full(r, 0.2),
                                      k_i=np.full(r, 5.0), dt=np.array([dt]))
            z, f_c_u = fl["z_next"], fl["f_c_u"]
        else:
            f_c_u = c["N"].reshape(6, -1) @ alpha_d
        out = module["decoupled_control"](
            q=x.q, q_dot=x.v, N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"], Phi_e=zeros66,
            b_e=zeros6, A=eye6, B=eye6, theta_dot_prime_u=theta_dot_prime_u, f_c_u=f_c_u,
            tau_0=-5.0 * x.v)
        return {**c, **out}, e

    def controller(t: float, x: State) -> np.ndarray:
        oMf = module["dynamics"](q=x.q, q_dot=x.v)["oMf"]
        out, e = (fused_tick if fused else three_calls)(x, oMf)
        dyn = plant.solve(t, x, out["tau"], stabilize=False)
        last["dyn"] = dyn
        log.add(e=e, alpha=dyn.alpha, f_c=dyn.f_c,
                motion_identity=relative(dyn.frame_acceleration - out["T_dot_beta"],
                                         out["theta_dot_prime_cmd"]),
                force_identity=relative(dyn.f_c, out["f_c_cmd"]),
                drift=float(np.abs(plant.gaps(t, x)).max() if isinstance(plant, ContactPlant)
                            else np.abs(plant.constraint_rate(x)).max()))
        return out["tau"]

    result = simulate(plant, controller, state0, dt, duration)
    t = result.t[:-1]  # the log holds the samples at which the controller ran
    notes.append("one tick_000_pd call per tick" if fused else
                 "three calls per tick: contact, force_loop, decoupled_control")
    summary = Summary(task.name, "decoupled_control", dt, duration,
                      {"k_p": K_P, "k_v": K_V}, t, notes=notes)
    e = log["e"]
    summary.record("pose error [m, rad]", e, _decay(t, e[0]))
    summary.identities["(24) |theta_dot' - Omega_m theta_dot'_u| / |.|"] = log["motion_identity"]
    summary.identities["(25) |f_c - Omega_f f_c_u| / |.|"] = log["force_identity"]
    summary.notes.append(f"constraint drift max {log['drift'].max():.1e} (gap, m, or N^T theta, "
                         f"m/s and rad/s); final |alpha - alpha_d| "
                         f"{np.abs(log['alpha'][-1] - alpha_d).max():.2e} N (N m for couples)")
    return summary


LIGHT_PLATE = (1.0, 2000.0, 60.0)  # kg, N/m, N s/m: the plate of 004's push loops


def _light_plate_push(scenario: Callable[..., Log], function: str, task: Task,
                      module: GeneratedModule, normal: Sequence[float], dt: float,
                      duration: float) -> tuple[Log, Summary, np.ndarray]:
    """004's push (``scenario``: push_scenario or wrist_push_scenario) on the LIGHT_PLATE,
    which the controller does not model, sliding along -``normal`` (the contact normal,
    world), with the loops' gains K_P, K_V: its log, the Summary of ``function`` with the
    gains and no results yet, and the mask of the samples after 0.6 ``duration`` (s), where
    the notes read the settled push."""
    plate = TranslatingEnvironment(*LIGHT_PLATE, -np.asarray(normal))
    log = scenario(module, task, plate, duration=duration, dt=dt, kp=K_P, kd=K_V,
                   force_gain=PUSH_FORCE_GAIN)
    summary = Summary(task.name, function, dt, duration,
                      {"k_p": K_P, "k_v": K_V, "force_gain": PUSH_FORCE_GAIN}, log["t"])
    return log, summary, log["t"] > 0.6 * duration


def unknown_env_loop(task: Task, module: GeneratedModule, dt: float,
                     duration: float) -> Summary:
    """004's push on a light plate (1 kg, 2000 N/m, 60 N s/m) the controller does not model,
    one ``tick_004`` call a sample (``push_scenario``)."""
    contact = task.contact
    if contact is None or contact.normals is None:
        raise NotSimulable(f"task '{task.name}': unknown_env_control needs face-vertex "
                           "contacts ([contact] vertices) for its plant")
    if "tick_004" not in module:
        raise NotSimulable(f"task '{task.name}': the push runs 004's fused tick; add "
                           "\"tick_004\" to functions (beside unknown_env_control)")
    log, summary, late = _light_plate_push(push_scenario, "unknown_env_control", task, module,
                                           contact.normals[0], dt, duration)
    summary.identities["(14) |a1 - u_m| / |.|"] = log["motion_residual"]
    summary.identities["(15) |f2 + Phi22^-1 a2 - u_f| / |.|"] = log["force_residual"]
    summary.notes.append(f"motion channel |Pi e| after {0.6 * duration:.2f} s "
                         f"{log['motion_channel_error'][late].max():.1e}; |alpha - 15 N| "
                         f"{np.abs(log['alpha'][late] - 15.0).max():.2f} N")
    return summary


def wrist_loop(task: Task, module: GeneratedModule, dt: float, duration: float) -> Summary:
    """004 Fig. 3(b): the push of ``unknown_env_loop`` (the same light plate, gains and u_f)
    by an end effector on the task's [robot.wrist], one ``wrist_tick`` call a sample
    (``wrist_push_scenario``)."""
    from .wrist import wrist_push_scenario

    contact = task.contact
    if task.wrist is None or contact is None or contact.normals is None \
            or len(contact.normals) != 1:
        raise NotSimulable(f"task '{task.name}': wrist_control's push needs a [robot.wrist] "
                           "and one face-vertex contact ([contact] vertices, one entry)")
    if "wrist_tick" not in module:
        raise NotSimulable(f"task '{task.name}': the wrist push runs 004's fused tick; add "
                           "\"wrist_tick\" to functions (beside wrist_control)")
    log, summary, late = _light_plate_push(wrist_push_scenario, "wrist_control", task, module,
                                           contact.normals[0], dt, duration)
    summary.identities["(14) |a1 - u_m*| / |.| (realised f^r)"] = log["motion_residual"]
    summary.identities["(15) |f2 + Phi22^-1 a2 - u_f*| / |.|"] = log["force_residual"]
    summary.notes.append(
        f"after {0.6 * duration:.2f} s: inner loop |f^r - f^r_cmd| "
        f"{log['inner_force_error'][late].max():.1e} N (N m), |f2 + Phi22^-1 a2 - u_f| "
        f"{np.abs(log['combined'] - log['u_f'])[late].max():.1e} N, motion channel "
        f"|S1^T e| {log['motion_channel_error'][late].max():.1e}; |alpha - 15 N| "
        f"{np.abs(log['alpha'][late] - 15.0).max():.2f} N")
    return summary


PARALLEL_STIFFNESS = 1e4  # N/m, the plane of parallel_loop


def parallel_loop(task: Task, module: GeneratedModule, dt: float, duration: float) -> Summary:
    """002 Sec. 5: ``parallel_pid`` (48) regulating the task point to x_d on a compliant plane
    touching it at the start (module docstring); epsilon = x_e - x (m) against exp(F t) z(0)
    of the linearisation (57) at the equilibrium (44) (B there, C = 0: first order in the
    offset), and the force error and in-plane error at the end."""
    import scipy.linalg

    from . import parallel as par
    from . import parallel_laws as laws
    from .parallel_generated import GeneratedLaw, model_parameters

    robot = task.robot
    fn = module["parallel_pid"]
    names = {p.name for p in fn.inputs}
    k_N = par.K_N if "k_N" in names else 0.0
    a = par.Arm(task.name, robot, robot, start_configuration(task), k_N)
    plane = par.plane_at(a, par.NORMALS["vertical"], PARALLEL_STIFFNESS)
    x_d = par.set_point(plane)
    gains = par.PID_GAINS
    fixed: dict[str, object] = {"dt": dt, **gains, "theta_hat": model_parameters(robot, 4)}
    if "k_N" in names:
        fixed["k_N"] = k_N
    reference = laws.constant(x_d)
    law = GeneratedLaw(fn, fixed, reference, par.F_D * plane.n)
    r = par.run(a, plane, law, reference, duration, dt)
    if r.diverged_at is not None:
        raise NotSimulable(f"task '{task.name}': parallel_pid's run left the plane's range at "
                           f"t = {r.diverged_at:.3f} s")
    z = par.pid_state(r, x_d, gains)
    B = par._task_inertia(a, par.equilibrium_configuration(a, plane))
    F = par.F_matrix(B, plane.n, plane.stiffness, gains)
    predicted = np.array([scipy.linalg.expm(F * t) @ z[0] for t in r.t])[:, 3:6]
    summary = Summary(task.name, "parallel_pid", dt, duration,
                      {**gains, "k_plane": plane.stiffness}, r.t)
    summary.record("epsilon = x_e - x [m]", z[:, 3:6], predicted)
    summary.notes.append(
        f"linearisation (57) at x_e: slowest eigenvalue {par.hurwitz(F):.2f} 1/s; at "
        f"{duration:g} s |Delta f_n| {abs(r.delta_f_n[-1]):.2e} N (from {par.F_D:g} N), "
        f"in-plane |x_d - x| {r.tangent_error()[-1]:.1e} m; {law.refused} refused ticks")
    return summary


def surface_loop(task: Task, module: GeneratedModule, dt: float, duration: float) -> Summary:
    """001 Theorem 3: hold u_d at the surface point nearest the reference configuration, from
    an offset of 0.02 per coordinate and the force integrator at 0.1."""
    assert task.surface is not None
    robot, spec = task.robot, task.surface
    q_ref = start_configuration(task)
    plant = SurfacePlant(robot.model, robot.frame, numeric_surface(spec))
    X, _, _, _ = plant.kinematics(q_ref, np.zeros(robot.nv))
    u_c = plant.coordinates(X)
    u0 = np.zeros(spec.r) if u_c is None else u_c
    lambda_d = np.ones(spec.m - spec.r)

    def hold(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return u0, np.zeros(spec.r), np.zeros(spec.r), lambda_d

    offset = np.full(spec.r, 0.02)
    try:
        q0 = plant.place(u0 + offset, q_ref)
    except ValueError as exc:
        raise NotSimulable(f"task '{task.name}': from the reference configuration: {exc}") from exc
    log = cole_scenario(module, task, hold, q0, offset, np.full(spec.m - spec.r, 0.1), K_P,
                        K_V, K_F, duration, dt)
    return _theorem_summary(task, "cole_control", log, dt, duration,
                            ("(19) motion", "(23) force"))


def _theorem_summary(task: Task, function: str, log: Log, dt: float,
                     duration: float, identities: tuple[str, str]) -> Summary:
    """e_r against e'' + k_v e' + k_p e = 0 from (e_r(0), e_r'(0)), e_f against e^{-k_f t}
    from its first sample after the integrator starts, the motion and force identities."""
    t, e_r, e_f = log["t"], log["e_r"], log["e_f"].reshape(len(log["t"]), -1)
    e_r = e_r.reshape(len(t), -1)
    de0 = log["e_rd"].reshape(len(t), -1)[0]
    summary = Summary(task.name, function, dt, duration,
                      {"k_p": K_P, "k_v": K_V, "k_f": K_F}, t)
    summary.record("e_r = u_d - u", e_r, np.column_stack(
        [second_order_decay(t, e_r[0, j], de0[j], K_P, K_V) for j in range(e_r.shape[1])]))
    summary.record("e_f = lambda_d - lambda", e_f[1:],
                   e_f[1] * np.exp(-K_F * (t[1:] - t[1]))[:, None])
    summary.identities[identities[0]] = log["motion_identity"]
    summary.identities[identities[1]] = log["force_identity"]
    return summary


def hand_loop(task: Task, module: GeneratedModule, dt: float, duration: float) -> Summary:
    """001 Theorem 4: hold the tool at the plane's origin, from an offset, lambda_d = 0.5 N."""
    assert task.surface is not None
    r = task.surface.r

    def hold(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return np.zeros(r), np.zeros(r), np.zeros(r), np.array([0.5])

    log = hand_scenario(module, task, hold, np.full(r, 0.005), np.array([0.04]), K_P, K_V, K_F,
                        duration=duration, dt=dt)
    return _theorem_summary(task, "hand_control", log, dt, duration,
                            ("(48) motion", "(51) force"))


def environment_loop(task: Task, module: GeneratedModule, dt: float, duration: float,
                     law: str) -> Summary:
    """003's law (20) or (22) on the coupled plant: hold the environment coordinates at the
    domain's centre s_c from an offset of 0.01 per controlled coordinate (s_K; and s_D for
    (22)), the forces at zero, the measured wrench one tick late; the position errors against
    the exact ZOH response of e'' + K_V e' + K_P e = 0, and the closed-loop identities (21) /
    (23) on the plant (its λ = Y⁺F against the law's references)."""
    from . import dynamic_environment as de

    assert task.environment is not None
    spec = task.environment
    st = de.setup(module, task)
    d, k, r = st.d, st.k, st.n_reactions
    s_c = np.array([(lo + hi) / 2 for lo, hi in spec.domain])
    offset = np.zeros(spec.e)
    offset[d:] = 0.01
    if law == "motion_control":
        offset[:d] = 0.01
    robot = task.robot
    try:
        state0 = st.state_at(s_c + offset, reference_configuration(robot.model,
                                                                    robot.frame_id))
    except ValueError as exc:
        raise NotSimulable(f"task '{task.name}': {exc}") from exc

    def references(t: float) -> dict[str, np.ndarray]:
        refs: dict[str, np.ndarray] = {}
        if k:
            refs.update(s_K_des=s_c[d:], s_dot_K_des=np.zeros(k), s_ddot_K_des=np.zeros(k))
        if r:
            refs["lambda_R_des"] = np.zeros(r)
        if d and law == "force_control":
            refs["lambda_A_des"] = np.zeros(d)
        if d and law == "motion_control":
            refs.update(s_D_des=s_c[:d], s_dot_D_des=np.zeros(d), s_ddot_D_des=np.zeros(d))
        return refs

    gains = de.Gains(K_P=K_P, K_V=K_V, K_PD=K_P, K_VD=K_V)
    log = de.run(st, law, state0, references, duration, dt, gains)
    t = log["t"]
    steps = len(t)
    summary = Summary(task.name, law, dt, duration,
                      {"K_P": K_P, "K_V": K_V, "K_F": gains.K_FA}, t)
    coords = [("e_K = s_K,des - s_K", slice(d, None))]
    if law == "motion_control":
        coords.insert(0, ("e_D = s_D,des - s_D", slice(0, d)))
    for name, part in coords:
        e = s_c[part] - log["s"].reshape(steps, -1)[:, part]
        de0 = -log["s_dot"].reshape(steps, -1)[0, part]
        summary.record(name, e, np.column_stack([
            de.zoh_prediction(e[0, j], de0[j], K_P, K_V, dt, steps) for j in range(e.shape[1])]))
    lam = log["lambda"].reshape(steps, -1)
    s_ddot = log["s_ddot"].reshape(steps, -1)
    if law == "force_control":
        ref = np.hstack([log[f"out_{n}"].reshape(steps, -1) for n in
                         ("lambda_A_ref", "lambda_R_ref") if f"out_{n}" in log.rows])
        if ref.size:
            summary.identities["(21) lambda = lambda_ref"] = np.abs(lam - ref).max(axis=1)
    else:
        summary.identities["(23) s_ddot_D = a_D,ref"] = np.abs(
            s_ddot[:, :d] - log["out_a_D_ref"].reshape(steps, -1)).max(axis=1)
    if k:
        summary.identities["s_ddot_K = a_K,ref"] = np.abs(
            s_ddot[:, d:] - log["out_a_K_ref"].reshape(steps, -1)).max(axis=1)
    return summary


LOOPS = {"inverse_dynamics": computed_torque_loop, "decoupled_control": decoupled_loop,
         "unknown_env_control": unknown_env_loop, "wrist_control": wrist_loop,
         "cole_control": surface_loop, "hand_control": hand_loop,
         "parallel_pid": parallel_loop,
         "force_control": lambda task, module, dt, duration: environment_loop(
             task, module, dt, duration, "force_control"),
         "motion_control": lambda task, module, dt, duration: environment_loop(
             task, module, dt, duration, "motion_control")}


def plot_summary(summary: Summary, path: str | Path) -> Path:
    """Measured |e|/|e0| against the prediction (log scale) and the identities' residuals."""
    plt = pyplot()
    rows = 1 + bool(summary.identities)
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.5 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for name, m in summary.measured.items():
        t = summary.t[-len(m):]
        (line,) = ax.semilogy(t, m + 1e-16, lw=1.5, label=f"{name}: measured")
        ax.semilogy(t, summary.predicted[name] + 1e-16, "--", color=line.get_color(), lw=1,
                    label=f"{name}: predicted")
        ax.semilogy(t, summary.difference[name] + 1e-16, ":", color=line.get_color(), lw=1,
                    label=f"{name}: |measured - predicted|")
    ax.set_ylabel("|e| / |e(0)| [-]")
    ax.set_ylim(1e-8, 2.0)
    gains = ", ".join(f"{k} = {v:g}" for k, v in summary.gains.items())
    ax.set_title(f"{summary.task}: {summary.title}\n({summary.function}; {gains}; "
                 f"dt = {summary.dt:g} s)")
    if summary.measured:
        ax.legend(loc="upper right", fontsize=8)
    if summary.identities:
        ax = axes[1, 0]
        for name, r in summary.identities.items():
            ax.semilogy(summary.t[:len(r)], np.asarray(r) + 1e-18, lw=1, label=name)
        ax.set_ylabel("identity residual [-]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return save_figure(fig, path)


class _Counted:
    """A ``GeneratedFunction`` that adds each call's status to ``counts`` (its other attributes
    are the function's)."""

    def __init__(self, fn: GeneratedFunction, name: str, counts: Counter[tuple[str, int]]):
        self._fn, self._name, self._counts = fn, name, counts

    def __call__(self, **inputs: object) -> dict[str, np.ndarray]:
        try:
            return self._fn(**inputs)
        finally:
            self._counts[(self._name, self._fn.last_status)] += 1

    def __getattr__(self, attribute: str) -> Any:
        return getattr(self._fn, attribute)


class StatusTally:
    """A ``GeneratedModule`` whose functions count the status of every call: a closed loop
    whose torque was clipped (SATURATED) or ill-conditioned is not the law the prediction and
    the identities assume, and its summary must say so (``notes``)."""

    def __init__(self, module: GeneratedModule):
        self.module = module
        self.counts: Counter[tuple[str, int]] = Counter()

    def __contains__(self, name: object) -> bool:
        return name in self.module

    def __getitem__(self, name: str) -> _Counted:
        return _Counted(self.module[name], name, self.counts)

    def notes(self) -> list[str]:
        """One note per function that returned a status other than OK: how often each code."""
        notes = []
        for name in dict.fromkeys(n for n, _ in self.counts):
            calls = sum(c for (n, _), c in self.counts.items() if n == name)
            codes = self.module[name].status_codes
            other = [f"{codes.get(st, 'UNKNOWN')} ({st:+d}) {c}" for (n, st), c
                     in sorted(self.counts.items()) if n == name and st != 0]
            if other:
                notes.append(f"{name} returned {', '.join(other)} of {calls} calls: the "
                             "prediction and the identities hold for status 0 (a saturated "
                             "tau is not the law's)")
        return notes


def simulate_task(task: Task, module: GeneratedModule, out: str | Path, dt: float = 1e-3,
                  duration: float = 1.0) -> list[Summary]:
    """Every control function of ``task`` in closed loop: ``out/<task>_<function>.png`` and
    ``.json`` each, with a note per generated function that returned a status other than OK
    (``StatusTally``). NotSimulable if the task has none (the message names them), or if a
    generated call refuses mid-loop (StatusError: the function, its status, the calls before)."""
    summaries = []
    for function in controls_of(task):
        tally = StatusTally(module)
        try:
            summary = LOOPS[function](task, cast(GeneratedModule, tally), dt, duration)
        except StatusError as exc:  # the plant reached a state the generated code refuses
            calls = sum(tally.counts.values())
            raise NotSimulable(
                f"task '{task.name}': the {function} loop stopped at generated call {calls}: "
                f"{exc}; start it elsewhere (robot.q_reference) or lower the loop's "
                f"demands ({'; '.join(tally.notes()) or 'every earlier call OK'})") from exc
        summary.notes.extend(tally.notes())
        stem = Path(out) / f"{task.name}_{function}"
        plot_summary(summary, stem.with_suffix(".png"))
        stem.with_suffix(".json").write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
        summaries.append(summary)
    return summaries
