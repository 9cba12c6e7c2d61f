"""Closed-loop scenarios of papers 000 and 004 on the generated C, against ``ContactPlant``.

``rod_scenario`` is 000's Fig. 1 task: the robot holds a rod whose ends touch two faces along
skew normals; the rod translates along n1 x n2 and turns about its own axis (both motions keep
the vertices on their planes) while the contact forces follow alpha_d through the Fig. 5 loop.
``push_scenario`` is 004's task: the tool tip presses on a plate whose dynamics the controller
does not know, while the tip slides along it. Both start at the task's
``start_configuration`` (its robot.q_reference, else ``reference_configuration``; or a given
q0) and log, every sample, the quantities the papers make claims about; the tests assert on
them and ``make demo`` plots them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedModule
from ..simulation import (
    ContactDynamics,
    ContactPlant,
    Environment,
    State,
    Vertex,
    measured_wrench,
    object_inertia,
    simulate,
)
from .common import Log, pose_error, relative, start_configuration


def _plant_record(x: State, tau: np.ndarray) -> dict[str, np.ndarray]:
    """The plant's own state at the sample and the torque held over it, for tests that measure
    on the plant (Pinocchio kinematics of q) instead of on the controller's model."""
    return {"q": x.q.copy(), "v": x.v.copy(), "y": x.y.copy(), "y_dot": x.y_dot.copy(),
            "tau": np.array(tau, dtype=float)}


def vertices_of(task: Task, release_times: dict[int, float] | None = None) -> list[Vertex]:
    """The task's face-vertex contacts (``[contact] vertices``) as plant vertices; vertex i is
    released at ``release_times[i]`` (s, default never)."""
    contact = task.contact
    if contact is None or contact.positions is None or contact.normals is None:
        raise ValueError(f"task '{task.name}' has no face-vertex contacts ([contact] vertices)")
    times = release_times or {}
    return [Vertex(p, n, times.get(i, float("inf")))
            for i, (p, n) in enumerate(zip(contact.positions, contact.normals, strict=True))]


def start_state(task: Task, q0: np.ndarray | None,
                environment: Environment | None) -> State:
    """At rest at q0 (default: the task's ``start_configuration``, its robot.q_reference
    where given), s = 0."""
    robot = task.robot
    q = start_configuration(task) if q0 is None else q0
    ne = environment.dim if environment else 0
    return State(np.asarray(q, dtype=float).copy(), np.zeros(robot.nv), np.zeros(ne),
                 np.zeros(ne))


def rod_scenario(
    module: GeneratedModule,
    task: Task,
    environment: Environment | None = None,
    duration: float = 2.0,
    dt: float = 1e-3,
    release_time: float = float("inf"),
    filtered: bool = True,
    controller_module: GeneratedModule | None = None,
    kp: float = 400.0,
    kd: float = 40.0,
    target_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    unit_metrics: bool = False,
    monitor_threshold: float = 1e-3,
    q0: np.ndarray | None = None,
) -> Log:
    """Run 000's Fig. 1 task; returns the log.

    The filters use A = Lambda_0 and B = Lambda_0^-1 (N' = Lambda_0 T, T' = Lambda_0^-1 N), or
    A = B = 1 with ``unit_metrics`` (any SPD pair gives (24), (25)). The reciprocity monitor
    (Figs. 6-7) supervises the contacts: once |theta^T Omega_f(Lambda_0o) f_meas| exceeds
    ``monitor_threshold`` (W) a contact is taken as lost and the force commands are dropped
    (f_c_u = 0, the integrator z held), which keeps the arm from pushing into empty space.
    ``target_offset`` (m, world) shifts the desired position, e.g. into a face, as a wrong
    estimate of the environment's geometry would: the motion command then has components
    along N, which the filter Omega_m(B) must remove.
    ``release_time``: the second face is withdrawn then (contact breaks); ``filtered=False``
    applies Eq. (21) to the unfiltered commands (no Omega_m(B), Omega_f(A)); a different
    ``controller_module`` (e.g. derived without the rod) gives the controller a wrong Lambda.
    Logged: pose error, plant contact forces alpha vs alpha_d and alpha_meas, the residuals
    |thetadot' - Omega_m(B) thetadot'_u| / |.| and |f_c - Omega_f(A) f_c_u| / |.| at every
    sample (exact instantaneous plant dynamics), the powers of Figs. 6-7, the gaps, the plant's
    state (q, v, y, y_dot) and held torque, the desired pose, velocity and acceleration
    (p_d, R_d, v_d, a_d), the sensor reading f_meas and the force loop's z after the update.
    Each sample is one ``tick_000_pd_lambda`` call (``tick_000_pd`` with ``unit_metrics``):
    the pose PD on this sample's theta, Lambda_0 the tick's own; ``filtered=False`` and a
    controller module without that tick run contact -> contact_dynamics -> force_loop ->
    decoupled_control with the law between them (equal to the tick to 1e-12,
    tests/test_ticks_lambda.py), and ``dynamics`` gives the held rod's Lambda_0o at R(q).
    """
    ctrl = controller_module or module
    vertices = vertices_of(task, {1: release_time})
    contact = task.contact
    assert contact is not None and contact.normals is not None
    assert contact.positions is not None
    if task.robot.payload is None:
        raise ValueError(f"task '{task.name}': the rod scenario needs [robot.payload] (the rod)")
    payload = task.robot.payload.spatial_inertia()
    state0 = start_state(task, q0, environment)
    plant = ContactPlant(task.robot.model, task.robot.frame, vertices, state0, environment)
    oMf0 = module["dynamics"](q=state0.q, q_dot=state0.v)["oMf"]
    n1, n2 = contact.normals[0], contact.normals[1]
    slide = np.cross(n1, n2) / np.linalg.norm(np.cross(n1, n2))
    axis = contact.positions[0] - contact.positions[1]
    rod_axis = oMf0[:3, :3] @ (axis / np.linalg.norm(axis))
    amp, turn, w = 0.05, 0.3, 2.0

    def desired(t: float, s: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        sn, cn = np.sin(w * t), np.cos(w * t)
        p = oMf0[:3, 3] + slide * amp * sn + np.asarray(target_offset)
        if environment is not None:
            p = p + environment.translation() @ s
        R = pin.exp3(rod_axis * turn * sn) @ oMf0[:3, :3]
        v = np.concatenate([slide * amp * w * cn, rod_axis * turn * w * cn])
        a = -w * w * np.concatenate([slide * amp * sn, rod_axis * turn * sn])
        return p, R, v, a

    log = Log()
    z = np.zeros(contact.rank)
    last: dict[str, ContactDynamics] = {}
    tripped = False
    zeros6, zeros66 = np.zeros(6), np.zeros((6, 6))
    tick = "tick_000_pd" if unit_metrics else "tick_000_pd_lambda"
    fused = filtered and tick in ctrl.functions
    r = contact.rank
    gains = {"k_p": np.full(r, 0.2), "k_i": np.full(r, 5.0), "dt": np.array([dt])}
    dropped = {"k_p": np.zeros(r), "k_i": np.zeros(r), "dt": np.array([dt])}
    pose_gains = {"K_P_pose": np.full(6, kp), "K_V_pose": np.full(6, kd)}

    def one_tick(x: State, env: dict[str, np.ndarray], t: float, f_meas: np.ndarray | None,
                 L0o: np.ndarray, alpha_d: np.ndarray) -> dict[str, np.ndarray]:
        """One ``tick`` call (A = B = 1 passed to tick_000_pd with ``unit_metrics``); once the
        monitor trips, alpha_d = k_p = k_i = 0, so f_c_u = N (alpha_d + k_p e + k_i z+) = 0
        (the tick that trips is called again so)."""
        nonlocal tripped
        if f_meas is None:  # the first sample reads N alpha_d at this sample's N
            f_meas = ctrl["contact"](q=x.q, q_dot=x.v, v_e=env["v_e"])["N"] @ alpha_d
        p_d, R_d, v_d, a_d = desired(t, x.y)
        metrics = {"A": np.eye(6), "B": np.eye(6)} if unit_metrics else {}
        inputs = {"q": x.q, "q_dot": x.v, **env, "f_meas": f_meas, "Lambda_0o": L0o, "z": z,
                  "p_d": p_d, "R_d": R_d, "v_d": v_d, "a_d": a_d, "tau_0": -5.0 * x.v,
                  **metrics, **pose_gains}
        if not tripped:
            out = ctrl[tick](**inputs, alpha_d=alpha_d, **gains)
            tripped = abs(out["power_projected"].item()) > monitor_threshold
        if tripped:
            out = ctrl[tick](**inputs, alpha_d=np.zeros(r), **dropped)
        return {**out, "p_d": p_d, "R_d": R_d, "v_d": v_d, "a_d": a_d, "f_meas": f_meas}

    def four_calls(x: State, env: dict[str, np.ndarray], t: float, f_meas: np.ndarray | None,
                   L0o: np.ndarray, alpha_d: np.ndarray,
                   kinematics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """contact -> contact_dynamics (Lambda_0) -> force_loop -> decoupled_control, for
        ``filtered=False`` (Eq. (21) on the unfiltered commands) and for a controller module
        without ``tick``."""
        nonlocal tripped
        c = ctrl["contact"](q=x.q, q_dot=x.v, v_e=env["v_e"])
        cd = ctrl["contact_dynamics"](q=x.q, q_dot=x.v, f=zeros6, N=c["N"], T=c["T"],
                                      T_dot_beta=c["T_dot_beta"], Phi_e=env["Phi_e"],
                                      b_e=env["b_e"])
        L0 = cd["Lambda_0"]
        p_d, R_d, v_d, a_d = desired(t, x.y)
        e = pose_error(p_d, R_d, kinematics["oMf"])
        theta_dot_prime_u = a_d + kd * (v_d - c["theta"]) + kp * e - c["T_dot_beta"]
        f_meas = c["N"] @ alpha_d if f_meas is None else f_meas
        fl = ctrl["force_loop"](f_meas=f_meas, theta=c["theta"], N=c["N"], Lambda_0o=L0o,
                                alpha_d=alpha_d, z=z, **gains)
        tripped = tripped or abs(fl["power_projected"].item()) > monitor_threshold
        f_c_u = np.zeros(6) if tripped else fl["f_c_u"]
        out = ctrl["decoupled_control"](
            q=x.q, q_dot=x.v, N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"],
            Phi_e=env["Phi_e"], b_e=env["b_e"], A=np.eye(6) if unit_metrics else L0,
            B=np.eye(6) if unit_metrics else np.linalg.inv(L0),
            theta_dot_prime_u=theta_dot_prime_u, f_c_u=f_c_u, tau_0=-5.0 * x.v)
        tau = out["tau"]
        if not filtered:
            f = (L0 @ (theta_dot_prime_u + env["Phi_e"] @ f_c_u + c["T_dot_beta"] + env["b_e"])
                 + f_c_u + cd["mu_p"])
            tau = kinematics["J"].T @ f
        return {**c, **fl, **out, "tau": tau, "e": e, "p_d": p_d, "R_d": R_d, "v_d": v_d,
                "a_d": a_d, "f_meas": f_meas}

    def controller(t: float, x: State) -> np.ndarray:
        nonlocal z
        env = {"v_e": environment.v_e(x.y_dot) if environment else zeros6,
               "Phi_e": environment.Phi_e() if environment else zeros66,
               "b_e": environment.b_e(t, x.y, x.y_dot) if environment else zeros6}
        alpha_d = np.array([10.0 + 3.0 * np.sin(3.0 * t), 8.0])
        kinematics = module["dynamics"](q=x.q, q_dot=x.v)  # the true model's, for Lambda_0o
        L0o = object_inertia(payload, kinematics["oMf"][:3, :3])
        # the wrist sensor reads the previous sample's wrench
        f_meas = measured_wrench(last["dyn"], L0o) if "dyn" in last else None
        out = (one_tick(x, env, t, f_meas, L0o, alpha_d) if fused
               else four_calls(x, env, t, f_meas, L0o, alpha_d, kinematics))
        z = z if tripped else out["z_next"]  # the integrator holds once the monitor trips
        tau, e = out["tau"], out["e"]
        dyn = plant.solve(t, x, tau, stabilize=False)
        a_e = environment.a_e(dyn.s_ddot) if environment else zeros6
        theta_dot_prime = dyn.frame_acceleration - a_e - out["T_dot_beta"]
        last["dyn"] = dyn
        log.add(t=t, pose_error=np.linalg.norm(e[:3]), orientation_error=np.linalg.norm(e[3:]),
                alpha=dyn.alpha, alpha_d=alpha_d, alpha_meas=out["alpha_meas"],
                motion_residual=relative(theta_dot_prime, out["theta_dot_prime_cmd"]),
                force_residual=relative(dyn.f_c, out["f_c_cmd"]),
                power=out["power"].item(), power_projected=out["power_projected"].item(),
                power_end_effector=float((out["theta"] + env["v_e"])
                                         @ (out["N"] @ out["alpha_meas"])),
                gap=np.abs(plant.gaps(t, x)).max() if plant.active(t) else 0.0,
                separation=plant.separation(x, 1), s=x.y[0] if x.y.size else 0.0,
                contact_lost=tripped, **_plant_record(x, tau), p_d=out["p_d"], R_d=out["R_d"],
                v_d=out["v_d"], a_d=out["a_d"], f_meas=out["f_meas"], z=z)
        return tau

    simulate(plant, controller, state0, dt, duration)
    return log


def plate_acceleration(out: dict[str, np.ndarray], u_f: np.ndarray,
                       f_c: np.ndarray) -> np.ndarray:
    """S2 a2 (6) for the next sample's motion command, a2 = Phi22^r (u_f - f2^c) by 004's
    (15) with f2^c = S2^T f_c from the force sensor's contact wrench f_c (6, N and N m, LWA at
    the operational frame, friction included): ``out`` a sample's ``unknown_env_control``
    outputs (S2 6 x r2, Phi_22_r r2 x r2), ``u_f`` (r2, N) its force command (docs/004
    "Closed loop" and "Friction"). Frictionless f_c = T2 alpha and S2^T T2 = 1 give
    f2^c = alpha; with friction f_t the wrench's S2^T f_t is friction's push along n through
    Phi^r's coupling, which f_c = T2 alpha (the normal reading only) misses."""
    S2 = np.reshape(out["S2"], (6, -1))
    Phi_22 = np.reshape(out["Phi_22_r"], (S2.shape[1], S2.shape[1]))
    return S2 @ (Phi_22 @ (np.asarray(u_f) - S2.T @ np.asarray(f_c)))


def contact_acceleration(out: dict[str, np.ndarray], T2: np.ndarray, u_f: np.ndarray,
                         f_c: np.ndarray) -> np.ndarray:
    """Phi^r (T2 u_f - f_c) (6, m/s^2 and rad/s^2): the part of a^r = Phi^r (f^r - f_c) + b^r
    (004 (1) under (13)) that u_m does not set, S2 Phi22^r (u_f - S2^T f_c) - S1 Phi11^r
    S1^T f_c in the special basis (Phi^r = S1 Phi11 S1^T + S2 Phi22 S2^T): the plate's a2
    along S2 and the friction's f1^c = S1^T f_c along S1. ``out`` a sample's
    ``unknown_env_control`` outputs (Phi_r 6 x 6), T2 (6 x r2), u_f (r2, N), f_c the
    sensor's contact wrench (6, N and N m, LWA at the frame)."""
    Phi_r = np.reshape(out["Phi_r"], (6, 6))
    return Phi_r @ (np.reshape(T2, (6, -1)) @ np.asarray(u_f) - np.asarray(f_c))


PLATE_SENSORS = ("wrench", "normal", "full")  # plate_acceleration on f_c or T2 alpha, or
# contact_acceleration on f_c (the MuJoCo push)
PUSH_FORCE_GAIN = 2.0  # 1/s: the push loops' integral gain on the contact force error (u_f)
TICK_SENSORS = ("full", "normal")  # tick_004's f_meas: f_c or T2 alpha (S2 a2 alone from f_c,
# "wrench", is no Phi^r (T2 u_f - f_meas))


def push_scenario(
    module: GeneratedModule,
    task: Task,
    environment: Environment,
    duration: float = 1.5,
    dt: float = 1e-3,
    kp: float = 400.0,
    kd: float = 40.0,
    force_gain: float = PUSH_FORCE_GAIN,
    u_f_target: Callable[[float], float] = lambda t: 15.0,
    q0: np.ndarray | None = None,
    plate_feedforward: bool = True,
    plate_sensor: str = "full",
    friction: tuple[float, float] = (0.0, 0.0),
) -> Log:
    """Run 004's task: the task's r vertices (panda_push: one, the tool tip; an edge: two) on a
    plate with unknown mass-spring-damper dynamics; the tip slides on the plate and turns, the
    controller (13) knows nothing of the plate. Each sample is one call of the generated
    ``tick_004`` (derive/schemes/tick_004.py), which does all of the following but the force
    integral. u_m commands the tangential acceleration a1^r: the S1 coordinates of the pose PD
    a_cmd = a_d + kd (v_d - v) + kp e less the part of a^r that u_m does not set,
    S1 u_m = a_cmd - ff by least squares (S1 u_m is the orthogonal projection on the freedoms,
    so the plate's deflection along the normal, which the force channel must allow, never
    enters; ff = Phi^r (T2 u_f - f_meas) the previous sample's, by (1) under (13), with that
    sample's Phi^r, u_f and the sensor's wrench f_meas: ``plate_sensor`` "full" the plant's
    contact wrench f_c (the plate's S2 a2 and the friction's -S1 Phi11 f1^c), "normal" T2
    alpha, its normal reading only (S2 a2 with a2 = Phi22^r (u_f - alpha) by (15), which misses
    the friction's share), the same frictionless; docs/004 "Closed loop", "Friction at the
    tip"; without ``plate_feedforward`` the tick's state stays zero, S1 u_m = a_cmd and the
    plate's acceleration reaches the path through S1^T S2 a2); ``friction`` (Coulomb mu,
    viscous N s/m) at every vertex of the plant (``Vertex``; the controller does not know it);
    u_f the environment-independent force f2^c + (Phi22^r)^-1 a2^r (feed-forward target plus
    integral action on the measured contact force, per vertex: u_f has r entries, each
    ``u_f_target``). Logged: the motion channel's error |Pi e| (Pi the orthogonal projection on
    span S1), |T1^T e| (``t1_error``, what u_m = T1^T a_cmd would drive to zero), tangential
    tracking error, contact force, plate motion, the residuals of (14) and (15), the controlled
    force f2^c + (Phi22^r)^-1 a2^r (``combined``), the frame's acceleration a^r, the fed-forward
    ff (``feedforward``), the tip's a2 = T2^T a^r (``a2``) and its estimates from the wrench and
    from alpha (``a2_wrench``, ``a2_normal``: Phi22^r (u_f - f2^c) with f2^c = S2^T f_c or
    alpha), the plant's state (q, v, y, y_dot) and held torque, the desired pose, velocity and
    acceleration and the force
    integral."""
    if plate_sensor not in TICK_SENSORS:
        raise ValueError(f"plate_sensor must be one of {TICK_SENSORS} (tick_004's f_meas), got "
                         f"{plate_sensor!r}")
    vertices = [Vertex(v.position, v.normal, v.release_time, *friction)
                for v in vertices_of(task)]
    contact = task.contact
    assert contact is not None and contact.normals is not None
    state0 = start_state(task, q0, environment)
    plant = ContactPlant(task.robot.model, task.robot.frame, vertices, state0, environment)
    oMf0 = module["dynamics"](q=state0.q, q_dot=state0.v)["oMf"]
    normal = contact.normals[0]
    slide = np.cross(normal, [0.0, 1.0, 0.0])
    slide /= np.linalg.norm(slide)
    amp, w = 0.05, 3.0
    log = Log()
    zeros6 = np.zeros(6)
    r = contact.rank
    integral = np.zeros(r)
    last: dict[str, np.ndarray] = {}
    # tick_004's explicit state: the previous sample's Phi^r, Phi^r T2 u_f and measured wrench
    # (zeros before the first, and throughout without plate_feedforward: no feed-forward)
    previous = {"Phi_r_prev": np.zeros((6, 6)), "Phi_r_T2_u_f_prev": zeros6, "f_meas": zeros6}
    keep = 1.0 if plate_feedforward else 0.0
    tick = module["tick_004"]
    gains = {"K_P_pose": np.full(6, kp), "K_V_pose": np.full(6, kd)}

    def controller(t: float, x: State) -> np.ndarray:
        nonlocal integral, previous
        sn, cn = np.sin(w * t), np.cos(w * t)
        p_d = oMf0[:3, 3] + slide * amp * sn
        v_d = np.concatenate([slide * amp * w * cn, zeros6[:3]])
        a_d = np.concatenate([-slide * amp * w * w * sn, zeros6[:3]])
        f_d = u_f_target(t)
        if "alpha" in last:  # integral action on the measured contact force (previous sample)
            integral = integral + dt * (f_d - last["alpha"])  # a new array: the log keeps each
        u_f = f_d + force_gain * integral
        # the plate's motion is unknown: v_e = 0
        out = tick(q=x.q, q_dot=x.v, v_e=zeros6, p_d=p_d, R_d=oMf0[:3, :3], v_d=v_d, a_d=a_d,
                   **gains, u_f=u_f, **previous, tau_0=-5.0 * x.v)
        S1, T2, e, u_m = out["S1"], out["T2"].reshape(6, -1), out["e"], out["u_m"]
        dyn = plant.solve(t, x, out["tau"], stabilize=False)
        last["alpha"] = np.array(dyn.alpha, dtype=float)
        a_r = dyn.frame_acceleration  # a^r of Eq. (1): the frame's acceleration
        a1 = out["T1"].T @ a_r
        a2 = T2.T @ a_r
        S2 = out["S2"].reshape(6, -1)
        f2_c = S2.T @ dyn.f_c
        Phi_22 = np.reshape(out["Phi_22_r"], (a2.size, a2.size))
        combined = f2_c + np.linalg.solve(Phi_22, a2)
        sensed = {"full": dyn.f_c, "normal": T2 @ last["alpha"]}
        a2_hat = {k: Phi_22 @ (u_f - S2.T @ f) for k, f in sensed.items()}
        # the next sample's ff = Phi^r (T2 u_f - f_meas): this sample's Phi^r, T2 u_f, wrench
        previous = {"Phi_r_prev": out["Phi_r"].reshape(6, 6) * keep,
                    "Phi_r_T2_u_f_prev": out["Phi_r_T2_u_f"] * keep,
                    "f_meas": sensed[plate_sensor]}
        e_t = e[:3] - normal * (normal @ e[:3])
        # r = 1 (one vertex) logs scalars, r > 1 one entry per vertex
        alpha, u_f_log, combined_log = ((dyn.alpha[0], u_f[0], combined[0]) if r == 1 else
                                        (np.array(dyn.alpha, dtype=float), u_f, combined))
        log.add(t=t, tangential_error=np.linalg.norm(e_t), pose_error=np.linalg.norm(e[:3]),
                motion_channel_error=np.linalg.norm(S1 @ np.linalg.lstsq(S1, e, rcond=None)[0]),
                t1_error=np.linalg.norm(out["T1"].T @ e), a_r=a_r,
                feedforward=out["feedforward"],
                orientation_error=np.linalg.norm(e[3:]), alpha=alpha, u_f=u_f_log, s=x.y[0],
                combined=combined_log, a2=a2, a2_wrench=a2_hat["full"],
                a2_normal=a2_hat["normal"],
                motion_residual=relative(a1, u_m),
                force_residual=relative(combined, u_f), **_plant_record(x, out["tau"]),
                p_d=p_d, R_d=oMf0[:3, :3], v_d=v_d, a_d=a_d, integral=integral)
        return out["tau"]

    simulate(plant, controller, state0, dt, duration)
    return log
