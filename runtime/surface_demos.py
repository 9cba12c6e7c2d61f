"""Closed-loop scenarios of paper 001 on the generated C, against ``SurfacePlant``.

``cole_scenario`` runs Theorem 3's control law (24) (``cole_control``) on one of the paper's
examples: a desired trajectory (u_d, lambda_d) on the task's surface, an initial position error
on the surface and an initial force-integrator state, so that the decays of Theorems 1-2 can be
compared with e'' + k_v e' + k_p e = 0 (19) and e_f + k_f int e_f = 0 (23).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..derive.task import Task
from .contact_demos import Log, save_figure
from .core import GeneratedModule
from .surface_plant import SurfacePlant, SurfaceState, simulate

Sample = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # u_d, u_d', u_d'', lambda_d
Trajectory = Callable[[float], Sample]


def peg_trajectory(t: float) -> Sample:
    """001 Example 1: u_d = z0 cos t + offset (z0 = 5 cm, offset 0.2 m), lambda_d = [1, 0]."""
    return (np.array([0.05 * np.cos(t) + 0.2]), np.array([-0.05 * np.sin(t)]),
            np.array([-0.05 * np.cos(t)]), np.array([1.0, 0.0]))


def sphere_trajectory(t: float, c: float = 0.3) -> Sample:
    """001 Example 2: u_d = [c t, 0, 0], lambda_d = [0, 0, 2] (2 N along the inward normal)."""
    return (np.array([c * t, 0.0, 0.0]), np.array([c, 0.0, 0.0]), np.zeros(3),
            np.array([0.0, 0.0, 2.0]))


def figure8_trajectory(u_ref: np.ndarray, size: float = 0.1, omega: float = 1.0
                       ) -> Trajectory:
    """001 Example 3 with the erratum fixed: (x, z) = (x0 + size sin(2 w t) / 2,
    z0 + size sin(w t)) traces a figure 8 (the printed cos(w t)/2, sin(w t) is an ellipse);
    orientation fixed at the reference angles; lambda_d = 1."""
    def trajectory(t: float) -> Sample:
        s1, c1 = np.sin(omega * t), np.cos(omega * t)
        s2, c2 = np.sin(2 * omega * t), np.cos(2 * omega * t)
        u = u_ref.copy()
        ud, udd = np.zeros(5), np.zeros(5)
        u[0] += size * s2 / 2
        ud[0], udd[0] = size * omega * c2, -2 * size * omega**2 * s2
        u[1] += size * s1
        ud[1], udd[1] = size * omega * c1, -size * omega**2 * s1
        return u, ud, udd, np.array([1.0])
    return trajectory


def cole_scenario(module: GeneratedModule, task: Task, trajectory: Trajectory,
                  q_ref: np.ndarray, u_offset: np.ndarray, z0: np.ndarray,
                  k_p: float = 100.0, k_v: float = 20.0, k_f: float = 5.0,
                  duration: float = 2.0, dt: float = 1e-3) -> Log:
    """Start on the surface at u_d(0) + ``u_offset`` at rest, with the integrator at ``z0``;
    track (u_d, lambda_d) with ``cole_control``. Logged per sample: e_r, e_f (the controller's
    values from the measured state and wrench), the plant's lambda, the surface error
    |X - phi(u)| of the plant and the instantaneous identities of Theorems 1-2 on the plant's
    exact dynamics: |u'' - (u_d'' + k_v e_r' + k_p e_r)| and |lambda - (lambda_d + k_f z+)|."""
    assert task.surface is not None
    plant = SurfacePlant(task.robot.model, task.robot.frame, task.surface)
    u0 = trajectory(0.0)[0] + u_offset
    q0 = plant.place(u0, q_ref)
    state0 = SurfaceState(q0, np.zeros(task.robot.nv), u0, np.zeros(task.surface.r))
    fn = module["cole_control"]
    gauss_newton = "u_guess" in [p.name for p in fn.inputs]
    log = Log()
    z = np.asarray(z0, dtype=float).copy()
    last: dict[str, Any] = {}
    u_prev = u0.copy()

    def controller(t: float, x: SurfaceState) -> np.ndarray:
        nonlocal z, u_prev
        u_d, u_dot_d, u_ddot_d, lambda_d = trajectory(t)
        if "wrench" in last:  # the sensor reads the previous sample's wrench
            f_meas = last["wrench"]
        else:  # at rest before t = 0, holding lambda_d + k_f z0
            _, _, _, P_T = plant.kinematics(x.q, x.v)
            f_meas = np.linalg.solve(P_T, plant.B(x.u) @ (lambda_d + k_f * z))
        extra = {"u_guess": u_prev} if gauss_newton else {}
        out = fn(q=x.q, q_dot=x.v, **extra, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                 lambda_d=lambda_d,
                 f_meas=f_meas, z=z, k_p=np.array([k_p]), k_v=np.array([k_v]),
                 k_f=np.array([k_f]), dt=np.array([dt]))
        z, u_prev = out["z_next"], out["u"]
        dyn = plant.solve(x, out["tau"], stabilize=False)
        last["wrench"] = dyn.wrench
        e_rd = u_dot_d - out["u_dot"]
        commanded = u_ddot_d + k_v * e_rd + k_p * out["e_r"]
        log.add(t=t, e_r=out["e_r"], e_rd=e_rd, e_f=out["e_f"], lam=dyn.lam, lambda_d=lambda_d,
                surface_error=float(np.linalg.norm(plant.error(x))),
                u_true=x.u, u_meas=out["u"], residual=out["residual"].item(),
                motion_identity=float(np.linalg.norm(dyn.udd - commanded)
                                      / max(1.0, float(np.linalg.norm(commanded)))),
                force_identity=float(np.linalg.norm(dyn.lam - (lambda_d + k_f * z))
                                     / max(1.0, float(np.linalg.norm(lambda_d)))))
        return out["tau"]

    simulate(plant, controller, state0, dt, duration)
    return log


def second_order_decay(t: np.ndarray, e0: float, de0: float, k_p: float, k_v: float
                       ) -> np.ndarray:
    """Solution of e'' + k_v e' + k_p e = 0 from (e0, de0): the prediction of Theorem 1."""
    roots = np.roots([1.0, k_v, k_p])
    if np.isclose(roots[0], roots[1]):
        s = roots[0].real
        return (e0 + (de0 - s * e0) * t) * np.exp(s * t)
    s1, s2 = roots
    c2 = (de0 - s1 * e0) / (s2 - s1)
    c1 = e0 - c2
    return np.real(c1 * np.exp(s1 * t) + c2 * np.exp(s2 * t))


def plot_cole(logs: dict[str, tuple[Log, float, float, float]], path: str | Path) -> Path:
    """Position error (with the predicted decay) and force error per example."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(logs), figsize=(5 * len(logs), 7), squeeze=False)
    for col, (label, (log, k_p, k_v, k_f)) in enumerate(logs.items()):
        t, e_r, e_f = log["t"], log["e_r"], log["e_f"]
        k = int(np.argmax(np.abs(e_r[0])))
        ax = axes[0, col]
        ax.plot(t, e_r, lw=1.2)
        ax.plot(t, second_order_decay(t, e_r[0, k], log["e_rd"][0][k], k_p, k_v), "k--", lw=1,
                label=f"s² + {k_v:g}s + {k_p:g}")
        ax.set_title(f"001 {label}")
        ax.set_ylabel("e_r = u_d − u")
        ax.legend(loc="upper right")
        ax = axes[1, col]
        ax.plot(t, e_f, lw=1.2)
        j = int(np.argmax(np.abs(e_f[1])))
        ax.plot(t, e_f[1, j] * np.exp(-k_f * (t - t[1])), "k--", lw=1,
                label=f"e_f(0) e^(−{k_f:g} t)")
        ax.set_ylabel("e_f = λ_d − λ")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right")
    return save_figure(fig, path)




HAND_REFERENCE_Q = np.array([0.067937, 0.310082, -0.620164] * 3)


def pen_figure8(size: float = 0.02, omega: float = 2.0, force: float = 0.5) -> Trajectory:
    """The pen tip's figure 8 on the plane: (x, y) = (size sin(2 w t) / 2, size sin(w t)),
    the pen's angles held at 0, lambda_d = ``force`` N."""
    base = figure8_trajectory(np.zeros(5), size, omega)

    def trajectory(t: float) -> Sample:
        u, ud, udd, _ = base(t)
        return u, ud, udd, np.array([force])
    return trajectory


def hand_scenario(module: GeneratedModule, task: Task, trajectory: Trajectory,
                  u_offset: np.ndarray, z0: np.ndarray, k_p: float = 100.0, k_v: float = 20.0,
                  k_f: float = 5.0, mu: float = 0.8, margin: float = 0.2, s_max: float = 20.0,
                  duration: float = 1.5, dt: float = 1e-3,
                  plant_task: Task | None = None) -> Log:
    """Theorem 4 on ``HandPlant``: the hand of ``task`` moves the grasped object so that its tool
    point follows (u_d, lambda_d) on the plane. ``plant_task`` (default ``task``) gives the
    plant's object, e.g. the real pen while the controller was derived for a massless one.
    Logged: e_r, e_f, the plant's lambda, commanded and actual friction margins, the squeeze,
    the identities (19), (23) on the plant's exact dynamics, and the surface error."""
    from .hand_plant import HandPlant, HandState
    from .hand_plant import simulate as simulate_hand

    assert task.surface is not None and task.grasp is not None
    real = plant_task or task
    assert real.grasp is not None
    spec = task.surface
    shape = SurfacePlant(real.robot.model, real.robot.frame, spec)  # phi, J_r, B in numpy
    u_zero = np.zeros(spec.r)
    normal = shape.B(u_zero)[:3, 0]
    plant = HandPlant(real.robot.model, real.grasp, normal, shape.phi(u_zero)[:3])
    tool = SurfacePlant(plant.obj, "tool", spec)  # the tool frame's X, J_A from Pinocchio
    u0 = trajectory(0.0)[0] + u_offset
    q0, qo0 = plant.place(shape.phi(u0), HAND_REFERENCE_Q)
    state0 = HandState(q0, np.zeros(real.robot.nv), qo0, np.zeros(6))
    fn = module["hand_control"]
    gauss_newton = "u_guess" in [p.name for p in fn.inputs]
    last_u = [u0.copy()]
    log = Log()
    z = np.asarray(z0, dtype=float).copy()
    last: dict[str, float] = {}

    def controller(t: float, x: HandState) -> np.ndarray:
        nonlocal z
        u_d, u_dot_d, u_ddot_d, lambda_d = trajectory(t)
        f_s = last.get("f_s", float((lambda_d + k_f * z)[0]))
        f_meas = np.concatenate([plant.n * f_s, np.zeros(3)])
        extra = {"u_guess": last_u[0]} if gauss_newton else {}
        out = fn(q=x.q, q_dot=x.v, **extra, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                 lambda_d=lambda_d,
                 f_meas=f_meas, z=z, k_p=np.array([k_p]), k_v=np.array([k_v]),
                 k_f=np.array([k_f]), dt=np.array([dt]), mu=np.array([mu]),
                 margin=np.array([margin]), s_max=np.array([s_max]))
        z, last_u[0] = out["z_next"], out["u"]
        dyn = plant.solve(x, out["tau"], stabilize=False)
        last["f_s"] = dyn.f_s
        X, J_A, JAdot_vo, _ = tool.kinematics(x.qo, x.vo)
        u_exact = tool.coordinates(X)
        u_true = out["u"] if u_exact is None else u_exact
        J_r = tool.J_r(u_true)
        ud_true = np.linalg.lstsq(J_r, J_A @ x.vo, rcond=None)[0]
        J_r_dot_u_dot = tool.J_r_dot_u_dot(u_true, ud_true)
        udd_true = np.linalg.lstsq(J_r, J_A @ dyn.vdo + JAdot_vo - J_r_dot_u_dot, rcond=None)[0]
        commanded = u_ddot_d + k_v * (u_dot_d - out["u_dot"]) + k_p * out["e_r"]
        p_h, J_h, _ = plant.points(plant.hand, plant.hd, x.q, x.v, plant.tips)
        p_c, J_oc, _ = plant.points(plant.obj, plant.od, x.qo, x.vo, plant.contacts)
        log.add(t=t, e_r=out["e_r"], e_rd=u_dot_d - out["u_dot"], e_f=out["e_f"], lam=dyn.f_s,
                grasp_drift=float(np.abs(J_h @ x.v - J_oc @ x.vo).max()),
                lambda_d=lambda_d[0], u_true=u_true, u_meas=out["u"],
                margins=plant.friction_margins(x, dyn.f_c, mu), margins_commanded=out["margins"],
                squeeze=out["squeeze"].item(), grasp_residual=out["grasp_residual"].item(),
                f_c_gap=float(np.linalg.norm(dyn.f_c - out["f_c"])),
                motion_identity=float(np.linalg.norm(udd_true - commanded)
                                      / max(1.0, float(np.linalg.norm(commanded)))),
                force_identity=abs(dyn.f_s - float((lambda_d + k_f * z)[0]))
                / max(1.0, float(abs(lambda_d[0]))))
        return out["tau"]

    simulate_hand(plant, controller, state0, dt, duration)
    return log


def plot_hand(log: Log, trajectory: Trajectory, path: str | Path) -> Path:
    """The pen tip's path on the plane against the figure 8, the errors, the contact force and
    the friction margins."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["t"]
    u, desired = log["u_true"], np.array([trajectory(tk)[0] for tk in t])
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    ax.plot(1e3 * desired[:, 0], 1e3 * desired[:, 1], "k--", lw=1, label="u_d")
    ax.plot(1e3 * u[:, 0], 1e3 * u[:, 1], lw=1.2, label="pen tip")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal")
    ax.legend(loc="upper right")
    ax.set_title("001 Theorem 4: pen tip on the tilted plane")
    ax = axes[0, 1]
    ax.semilogy(t, np.abs(log["e_r"]) + 1e-12, lw=1)
    ax.set_ylabel("|e_r| (x, y [m]; angles [rad])")
    ax = axes[1, 0]
    ax.plot(t, log["lam"], lw=1.2, label="λ (plane)")
    ax.plot(t, log["lambda_d"], "k--", lw=1, label="λ_d")
    ax.plot(t, log["squeeze"], lw=1.2, label="internal squeeze s")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right")
    ax = axes[1, 1]
    ax.plot(t, log["margins"], lw=1.2)
    ax.set_ylabel("μ f_n − |f_t| per finger [N]")
    ax.set_xlabel("t [s]")
    return save_figure(fig, path)


__all__ = ["HAND_REFERENCE_Q", "cole_scenario", "figure8_trajectory", "hand_scenario",
           "peg_trajectory", "pen_figure8", "plot_cole", "plot_hand", "second_order_decay",
           "sphere_trajectory"]
