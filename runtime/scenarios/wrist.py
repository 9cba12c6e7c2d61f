"""Paper 004, Fig. 3(b): the push on an unknown plate by an end effector on a compliant wrist.

``wrist_push_scenario`` is ``push_scenario`` (Fig. 3a) with the robot body B^r of Eq. (1) being
the end effector E on its spring and damper (``WristPlant``, task ``panda_wrist_push``): the
generated ``wrist_control`` evaluates the law (13) with Phi^r = E's inverse rigid-body inertia
and b^r = E's gravity and velocity-product acceleration, and gives the wrench f^r_cmd that the
spring and damper must transmit to E. The arm produces it (the inner loop, the arm's own
control, 1 kHz like the outer one), and the generated ``wrist_tick`` runs the whole tick, law
and inner loop, on one evaluation of the arm's model (``inner_loop`` is the same in numpy on
the generated ``wrist_control`` and ``dynamics``, its reference):

1. the deflection xi_d with -Jlog6(exp xi_d)^T K xi_d = f^r_cmd (E axes; the static spring,
   three fixed-point steps from -K^-1 f^r_cmd), hence the flange pose F_d = E exp(xi_d)^-1;
2. a flange acceleration a_F = a_ff + k_v,i (v_F,d - v_F) + k_p,i e_F, with v_F,d and a_ff E's
   twist and acceleration (the latter one sample old: an accelerometer on E) carried rigidly to
   F_d, e_F = [p_F,d - p_F; log3(R_F,d R_F^T)];
3. tau = J^T Lambda (a_F - Jdot qdot + J M^-1 h) - J^T f_F + (1 - J^T Jbar^T)(-5 qdot) from the
   arm's model at the flange, f_F the wrench the sensor pushes on the flange (so
   that the flange's acceleration is a_F whatever the wrist does).

The end effector then feels the realised f^r (the sensor's reading), not f^r_cmd; the realised
control signals are u_m* = T1^T (Phi^r f^r + b^r) and u_f* = S2^T f^r + (Phi22^r)^-1 T2^T b^r
(the inverse of (13)), and (14), (15) hold with them exactly: a1^r = u_m*,
f2^c + (Phi22^r)^-1 a2^r = u_f*. Logged: those residuals (that of (14) relative to the larger
of the terms that cancel in u_m*, T1^T Phi^r f^r and T1^T b^r, gravity's included), the inner
loop's |f^r - f^r_cmd|, |u_m* - u_m|, |u_f* - u_f|, the controlled quantities and the plant's
state.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedModule
from ..simulation import State, TranslatingEnvironment, WristPlant, rest_state, simulate
from .common import Log, pose_error, reference_configuration, relative
from .contact import PUSH_FORCE_GAIN, vertices_of
from .plots import pyplot, save_figure, suptitle

INNER_KP, INNER_KV = 4.0e4, 4.0e2  # 1/s^2, 1/s: the flange servo (200 rad/s, critically damped)


def right_jacobian(xi: np.ndarray, terms: int = 40) -> np.ndarray:
    """J_r(xi) = sum_k (-ad_xi)^k / (k + 1)! (6 x 6, xi = [v; w] linear first): exp(xi + d) =
    exp(xi) exp(J_r d + o(d)), = pinocchio.Jexp6 = Jlog6(exp xi)^-1, by its power series (exact
    to rounding for |w| < 4 rad; pinocchio's closed form loses digits below 0.01 rad: 3.7e-10
    at 1e-3 rad, |v| = 0.01)."""
    v, w = np.asarray(xi[:3], dtype=float), np.asarray(xi[3:], dtype=float)
    ad = np.block([[pin.skew(w), pin.skew(v)], [np.zeros((3, 3)), pin.skew(w)]])
    J, power, factorial = np.zeros((6, 6)), np.eye(6), 1.0
    for k in range(terms):
        factorial *= k + 1
        J += power / factorial
        power = -power @ ad
    return J


def deflection_for(w: np.ndarray, K: np.ndarray, steps: int = 3) -> np.ndarray:
    """xi with -Jlog6(exp xi)^T K xi = w (6, E axes): the spring's deflection that transmits
    the wrench w to E at rest (fixed point from -K^-1 w, xi = -K^-1 Jlog6(exp xi)^-T w =
    -K^-1 J_r(xi)^T w; Jlog6 = 1 + O(|xi|))."""
    xi = -np.linalg.solve(K, w)
    for _ in range(steps):
        xi = -np.linalg.solve(K, right_jacobian(xi).T @ w)
    return xi


def inner_loop(module: GeneratedModule, K: np.ndarray, q: np.ndarray, q_dot: np.ndarray,
               oMe: pin.SE3, v_r: np.ndarray, f_r_meas: np.ndarray, a_r_prev: np.ndarray,
               S1: np.ndarray, T2: np.ndarray, u_m: np.ndarray, u_f: np.ndarray,
               k_p: float = INNER_KP, k_v: float = INNER_KV, tau_0: np.ndarray | None = None
               ) -> dict[str, np.ndarray]:
    """The arm's inner loop of Fig. 3(b) (module docstring, steps 1-3) in numpy on the generated
    ``wrist_control`` and ``dynamics``: the reference of the generated ``wrist_tick``. E's
    pose ``oMe``, twist ``v_r`` (LWA at E), the sensor's f^r (``f_r_meas``, LWA at E), E's
    previous acceleration ``a_r_prev``; ``tau_0`` default -5 q_dot. Returns tau (nv), f_r
    (f^r_cmd), xi_d, oMF_d (4 x 4), a_F, T1, S2 and Phi_22_r."""
    tau_0 = -5.0 * q_dot if tau_0 is None else tau_0
    R_e = oMe.rotation
    law = module["wrist_control"](R_e=R_e, v_r=v_r, S1=S1, T2=T2, u_m=u_m, u_f=u_f)
    f_cmd, S2 = law["f_r"], law["S2"].reshape(6, -1)
    xi_d = deflection_for(np.concatenate([R_e.T @ f_cmd[:3], R_e.T @ f_cmd[3:]]), K)
    oMF_d = oMe * pin.exp6(xi_d).inverse()
    r = oMF_d.translation - oMe.translation
    omega = v_r[3:]
    v_Fd = np.concatenate([v_r[:3] + np.cross(omega, r), omega])
    # E's acceleration: a1^r = u_m along S1 (14), the last sample's a2^r along S2
    a_e = S1 @ u_m + S2 @ (T2.T @ a_r_prev)
    a_ff = np.concatenate([a_e[:3] + np.cross(a_e[3:], r)
                           + np.cross(omega, np.cross(omega, r)), a_e[3:]])
    arm = module["dynamics"](q=q, q_dot=q_dot)
    M, h, J = arm["M"], arm["h"], arm["J"]
    e_F = pose_error(oMF_d.translation, oMF_d.rotation, arm["oMf"])
    a_F = a_ff + k_v * (v_Fd - J @ q_dot) + k_p * e_F
    M_inv_JT = np.linalg.solve(M, J.T)
    Lambda = np.linalg.inv(J @ M_inv_JT)
    J_bar = M_inv_JT @ Lambda
    arm_to_e = oMe.translation - arm["oMf"][:3, 3]
    f_F = -np.concatenate([f_r_meas[:3], f_r_meas[3:] + np.cross(arm_to_e, f_r_meas[:3])])
    tau = (J.T @ (Lambda @ (a_F - arm["J_dot_q_dot"] + J @ np.linalg.solve(M, h)) - f_F)
           + tau_0 - J.T @ (J_bar.T @ tau_0))
    return {"tau": tau, "f_r": f_cmd, "xi_d": xi_d, "oMF_d": oMF_d.homogeneous, "a_F": a_F,
            "T1": law["T1"], "S2": S2, "Phi_22_r": law["Phi_22_r"], "Phi_r": law["Phi_r"],
            "b_r": law["b_r"]}


def _basis(n: np.ndarray, position: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T2 = [n; p x n] (6 x 1: the vertex's normal force, LWA at E, p = R position) and S1 (6 x
    5), an orthonormal basis of null(T2^T)."""
    p = R @ position
    T2 = np.concatenate([n, np.cross(p, n)])[:, None]
    U = np.linalg.svd(T2)[0]
    return U[:, 1:], T2


def wrist_push_scenario(
    module: GeneratedModule,
    task: Task,
    environment: TranslatingEnvironment,
    duration: float = 1.5,
    dt: float = 1e-3,
    kp: float = 400.0,
    kd: float = 40.0,
    force_gain: float = PUSH_FORCE_GAIN,
    u_f_target: Callable[[float], float] = lambda t: 15.0,
    inner_kp: float = INNER_KP,
    inner_kv: float = INNER_KV,
    q0: np.ndarray | None = None,
    generated: bool = True,
    plate_feedforward: bool = True,
) -> Log:
    """Run 004's push with the end effector of ``task``'s [robot.wrist] on the plate
    ``environment`` (unknown to the controller): E slides +-5 cm at 3 rad/s with its
    orientation held, u_m = S1^T (a_d + kd (v_d - v^r) + kp e - S2 a2) (S1 orthonormal: the S1
    coordinates of the command less E's acceleration along the constraint, as
    ``push_scenario``; a2 = T2^T a^r from the accelerometer the inner loop reads, and S2, both
    the previous sample's; none without ``plate_feedforward``), logged motion channel |S1^T e|,
    u_f = u_f_target(t) + force_gain * integral of (u_f_target - alpha) (the previous sample's
    contact force), f^r_cmd and the arm's torque from the generated ``wrist_tick`` (the law and
    the inner loop of the module docstring, gains ``inner_kp``, ``inner_kv``), or with
    ``generated=False`` from ``wrist_control`` and ``inner_loop`` (numpy on ``dynamics``).
    Logged besides: the tick's ``tau``. Starts at rest at q0 (default the
    robot's ``reference_configuration``) with the wrist deflected to transmit the first
    sample's f^r_cmd."""
    robot, wrist, contact = task.robot, task.wrist, task.contact
    if wrist is None:
        raise ValueError(f"task '{task.name}' has no [robot.wrist] table")
    if contact is None or contact.normals is None or contact.positions is None \
            or len(contact.normals) != 1:
        raise ValueError(f"task '{task.name}': the wrist push needs one face-vertex contact "
                         "([contact] vertices with one entry)")
    normal, position = np.asarray(contact.normals[0]), np.asarray(contact.positions[0])
    K, D = wrist.K, wrist.D
    nv = robot.nv
    q_arm = reference_configuration(robot.model, robot.frame_id) if q0 is None else q0
    # the first sample's command at rest, E = F: the deflection that transmits it
    oMf0 = pin.SE3(module["dynamics"](q=q_arm, q_dot=np.zeros(nv))["oMf"])
    S1, T2 = _basis(normal, position, oMf0.rotation)
    f0 = module["wrist_control"](R_e=oMf0.rotation, v_r=np.zeros(6), S1=S1, T2=T2,
                                 u_m=np.zeros(S1.shape[1]), u_f=np.array([u_f_target(0.0)]))["f_r"]
    R0 = oMf0.rotation
    xi0 = deflection_for(np.concatenate([R0.T @ f0[:3], R0.T @ f0[3:]]), K)
    rest = rest_state(robot.model, q_arm, environment.dim)
    state0 = State(np.concatenate([q_arm, pin.SE3ToXYZQUAT(pin.exp6(xi0))]), rest.v, rest.y,
                   rest.y_dot)
    plant = WristPlant(robot.model, robot.frame, wrist.spatial_inertia(), K, D,
                       vertices_of(task), state0, environment)
    oMe0 = plant.end_effector(state0).oMe
    slide = np.cross(normal, [0.0, 1.0, 0.0])
    slide /= np.linalg.norm(slide)
    amp, w = 0.05, 3.0
    log = Log()
    integral = 0.0
    last: dict[str, np.ndarray] = {}
    zeros3 = np.zeros(3)
    feedforward = np.zeros(6)  # S2 a2 of the previous sample (none before the first)

    def controller(t: float, x: State) -> np.ndarray:
        nonlocal integral, feedforward
        q, v = x.q[:robot.nq], x.v[:nv]
        ee = plant.end_effector(x)  # encoders, the wrist's sensor and E's pose
        R_e = ee.oMe.rotation
        S1, T2 = _basis(normal, position, R_e)
        sn, cn = np.sin(w * t), np.cos(w * t)
        p_d = oMe0.translation + slide * amp * sn
        v_d = np.concatenate([slide * amp * w * cn, zeros3])
        a_d = np.concatenate([-slide * amp * w * w * sn, zeros3])
        e = pose_error(p_d, oMe0.rotation, ee.oMe.homogeneous)
        a_cmd = a_d + kd * (v_d - ee.v) + kp * e
        u_m = S1.T @ (a_cmd - feedforward)  # S1 coordinates (S1 orthonormal, as push_scenario)
        f_d = u_f_target(t)
        if "alpha" in last:
            integral += dt * (f_d - float(last["alpha"][0]))
        u_f = np.array([f_d + force_gain * integral])
        a_prev = last.get("a_r", np.zeros(6))
        if generated:  # the whole tick in C: wrist_tick
            out = module["wrist_tick"](q=q, q_dot=v, R_e=R_e, v_r=ee.v, S1=S1, T2=T2, u_m=u_m,
                                       u_f=u_f, p_e=ee.oMe.translation, f_r_meas=ee.f_r,
                                       a_r_prev=a_prev, k_p=np.array([inner_kp]),
                                       k_v=np.array([inner_kv]), tau_0=-5.0 * v)
        else:  # the same inner loop in numpy on wrist_control and dynamics
            out = inner_loop(module, K, q, v, ee.oMe, ee.v, ee.f_r, a_prev, S1, T2, u_m, u_f,
                             inner_kp, inner_kv)
        f_cmd, Phi, b_r, T1 = out["f_r"], out["Phi_r"], out["b_r"], out["T1"].reshape(6, -1)
        S2 = out["S2"].reshape(6, -1)
        Phi22 = np.reshape(out["Phi_22_r"], (1, 1))
        tau = np.concatenate([out["tau"], np.zeros(6)])
        dyn = plant.solve(t, x, tau, stabilize=False)
        last["alpha"], last["a_r"] = dyn.alpha, dyn.frame_acceleration
        # (14), (15) with the realised f^r (the inverse of (13)) and with the commanded one
        a_r, f_r = dyn.frame_acceleration, ee.f_r
        u_m_real = T1.T @ (Phi @ f_r + b_r)
        u_f_real = S2.T @ f_r + np.linalg.solve(Phi22, T2.T @ b_r)
        a1, a2, f2_c = T1.T @ a_r, T2.T @ a_r, S2.T @ dyn.f_c
        combined = f2_c + np.linalg.solve(Phi22, a2)
        ff = feedforward
        if plate_feedforward:  # E's measured a2 along S2, for the next sample
            feedforward = S2 @ a2
        log.add(t=t, alpha=dyn.alpha[0], s=x.y[0], u_f=u_f[0], u_m=u_m, combined=combined[0],
                motion_channel_error=np.linalg.norm(S1.T @ e), t1_error=np.linalg.norm(T1.T @ e),
                pose_error=np.linalg.norm(e[:3]),
                orientation_error=np.linalg.norm(e[3:]),
                motion_residual=float(np.linalg.norm(a1 - u_m_real)) / max(
                    float(np.linalg.norm(T1.T @ Phi @ f_r)), float(np.linalg.norm(T1.T @ b_r))),
                force_residual=relative(combined, u_f_real),
                inner_force_error=np.linalg.norm(f_r - f_cmd),
                inner_motion_error=np.linalg.norm(u_m_real - u_m),
                inner_combined_error=abs(float(u_f_real[0] - u_f[0])),
                deflection=np.linalg.norm(plant.deflection(x)[:3]), f_r=f_r, f_r_cmd=f_cmd,
                q=x.q.copy(), v=x.v.copy(), y=x.y.copy(), y_dot=x.y_dot.copy(), tau=tau,
                integral=integral, R_e=R_e, p_e=ee.oMe.translation.copy(), v_r=ee.v, S1=S1,
                T2=T2, a_r_prev=a_prev, feedforward=ff)
        return tau

    simulate(plant, controller, state0, dt, duration)
    return log


def plot_wrist_push(rigid: dict[str, Log], wrist: dict[str, Log], path: str | Path) -> Path:
    """004 Fig. 3(a) against Fig. 3(b) on the same plates: contact force, the controlled force
    f2^c + (Phi22^r)^-1 a2^r of (15), the motion channel |S1^T e| (u_m its PD's S1
    coordinates, (14)), and the compliant
    wrist's inner-loop error |f^r - f^r_cmd|."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    for robot, logs, style in (("rigid, Fig. 3a", rigid, "-"), ("wrist, Fig. 3b", wrist, "--")):
        for i, (plate, log) in enumerate(logs.items()):
            t, kw = log["t"], {"color": f"C{i}", "ls": style, "lw": 1.1,
                               "label": f"{robot}: {plate}"}
            axes[0].plot(t, log["alpha"], **kw)
            axes[1].semilogy(t, np.abs(log["combined"] - log["u_f"]) + 1e-16, **kw)
            axes[2].semilogy(t, log["motion_channel_error"] + 1e-12, **kw)
            if "inner_force_error" in log.rows:
                axes[3].semilogy(t, log["inner_force_error"] + 1e-12, **kw)
    axes[0].set_ylabel("contact force α [N]")
    axes[0].set_title("contact force on both plates, rigid and compliant wrist", fontsize=10)
    axes[1].set_ylabel("|f₂ᶜ + (Φ₂₂ʳ)⁻¹a₂ʳ − u_f| [N]")
    axes[1].set_title("(15): the controlled force is u_f whatever the plate", fontsize=10)
    axes[2].set_ylabel("motion-channel error |S1ᵀ e| [m, rad]")
    axes[2].set_title("(14): the motion channel, independent of the plate", fontsize=10)
    axes[3].set_ylabel("wrist |fʳ − fʳ_cmd| [N, N m]")
    axes[3].set_title("the arm's inner loop: the spring's force against the commanded fʳ",
                      fontsize=10)
    axes[3].set_xlabel("t [s]")
    suptitle(fig, "004", "Fig. 3(a) against Fig. 3(b), law (13) with the end effector on a "
             "compliant wrist: claims (14)-(15) on plates the controller does not model")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7)
    return save_figure(fig, path)


PLATES = {
    "light soft plate": TranslatingEnvironment(1.0, 2000.0, 60.0, [0.0, 0.0, -1.0]),
    "heavy stiff shaken plate": TranslatingEnvironment(
        5.0, 20000.0, 300.0, [0.0, 0.0, -1.0], force=lambda t: 20.0 * np.sin(8.0 * t)),
}
"""The two plates of 004's push (docs/004-dynamic-contact-model.md)."""


def demo(root: Path, out: Path, duration: float = 1.2, settled: float = 0.6) -> Path:
    """``make demo``'s Fig. 3(a) against Fig. 3(b): panda_push and panda_wrist_push on both
    plates with u_f = 15 N held (no outer force loop); prints, per robot and plate, the
    residuals of (14), (15) and after ``settled`` s the controlled force's distance from u_f,
    the motion channel, the inner loop's |f^r - f^r_cmd| and the contact force's swing;
    writes panda_wrist_push_004.png."""
    from ...derive.task import load_task
    from ..core import load
    from .contact import push_scenario

    rigid_task = load_task(root / "tasks" / "panda_push.toml")
    rigid_module = load(root / "generated" / "panda_push")
    task = load_task(root / "tasks" / "panda_wrist_push.toml")
    module = load(root / "generated" / "panda_wrist_push")
    rigid = {name: push_scenario(rigid_module, rigid_task, plate, duration=duration,
                                 force_gain=0.0) for name, plate in PLATES.items()}
    wrist = {name: wrist_push_scenario(module, task, plate, duration=duration, force_gain=0.0)
             for name, plate in PLATES.items()}
    for robot, logs in (("004 Fig. 3a, panda_push", rigid),
                        ("004 Fig. 3b, panda_wrist_push", wrist)):
        for name, log in logs.items():
            late = log["t"] >= settled
            inner = (f"; |f^r - f^r_cmd| {log['inner_force_error'][late].max():.1e}"
                     if "inner_force_error" in log.rows else "")
            print(f"{robot} ({name}, u_f = 15 N held): residuals (14) "
                  f"{log['motion_residual'].max():.1e}, (15) {log['force_residual'].max():.1e};"
                  f" after {settled} s |f2c + Phi22^-1 a2 - u_f| "
                  f"{np.abs(log['combined'] - log['u_f'])[late].max():.1e} N, motion channel "
                  f"{log['motion_channel_error'][late].max():.1e}{inner}; swing of alpha "
                  f"{np.ptp(log['alpha'][late]):.2e} N")
        a, b = logs.values()
        late = a["t"] >= settled
        print(f"{robot} (light - shaken, after {settled} s): controlled force "
              f"{np.abs(a['combined'] - b['combined'])[late].max():.1e} N, motion channel "
              f"{np.abs(a['motion_channel_error'] - b['motion_channel_error'])[late].max():.1e}"
              f", plate motion {np.abs(a['s'] - b['s']).max() * 1e3:.1f} mm")
    path = plot_wrist_push(rigid, wrist, out / "panda_wrist_push_004.png")
    print(f"panda_wrist_push -> {path}")
    return path


__all__ = ["INNER_KP", "INNER_KV", "PLATES", "deflection_for", "demo", "inner_loop",
           "plot_wrist_push", "right_jacobian", "wrist_push_scenario"]
