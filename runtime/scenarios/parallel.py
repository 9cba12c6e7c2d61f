"""Closed-loop scenarios of paper 002 (Siciliano): parallel force/position control of an arm
pressing a frictionless compliant plane (``PlanePlant``), at 1 kHz (torque held over the tick,
the plant integrated by RK4 on ``substeps`` sub-steps).

A controller is any object with ``tick(t, q, q_dot, f_meas) -> tau`` that keeps its state
(optionally ``start(q, q_dot, f_meas)`` to set z(0) from the first measurement): the
generated C (``parallel_generated``: generated/ur5_parallel, generated/panda_parallel) by
default, or the numpy reference laws of ``parallel_laws`` (the test oracle; the gain-region
runs, whose outside gains the generated laws refuse). ``f_meas`` is
the force the environment exerts on the robot at the task point, world frame, read at the tick.

Robots: the UR5 with its wrist locked (m = n = 3, frame tool0) and the Panda with its fingers
locked (n = 7, redundant, frame panda_hand_tcp). The plane passes through the task point at the
start configuration (touching, unloaded); n points into it, f_d = 10 N along n. What is
measured: the force error along n, the position along n against the equilibrium (44), the
in-plane error, V (58)-(59), W (60)-(61), V' (79)-(80) along the trajectories with their
conditions checked at the equilibrium, the gain regions (``gain_region_*``) and the runs on
them, and what each law does when x_d is pulled off the plane.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ...derive.models import Payload, Robot, example_robot_urdf, load_urdf
from ..simulation import CompliantPlane, PlanePlant, State, rk4_step
from . import parallel_generated as generated
from . import parallel_laws as laws

DT = 1e-3
F_D = 10.0  # N, along n
STIFFNESSES = (1e3, 1e4, 1e5)  # N/m
UR5_LOCK = ["wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
UR5_Q0 = np.array([0.3, -1.2, 1.6])
PANDA_Q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
PAYLOAD = Payload(0.5, (0.0, 0.0, 0.05), ((2e-4, 0.0, 0.0), (0.0, 2e-4, 0.0), (0.0, 0.0, 2e-4)))

# The gains (SI). Inverse dynamics: tangent m_d s^2 + k_D s + k_P (double root -20), normal
# (27) Hurwitz for every k since k_D k_F >= m_d k_I. Passivity: (38) s^2 + lambda_1 s +
# lambda_2 k Hurwitz for every k. PID / output feedback: k_D k_F' > lambda_M k_I (every k).
ID_GAINS = {"m_d": 1.0, "k_P": 400.0, "k_D": 40.0, "k_F": 0.05, "k_I": 1.0}
PASSIVITY_GAINS = {"k_D": 50.0, "lambda_1": 10.0, "lambda_2": 0.01}
PID_GAINS = {"k_P": 1000.0, "k_D": 100.0, "k_F": 1.0, "k_I": 5.0}
OF_GAINS = {**PID_GAINS, "alpha": 50.0, "beta": 100.0}
K_N = 5.0  # N m s/rad, the Panda's null-space damping


def rotated_normal(angle_deg: float, axis: str) -> np.ndarray:
    """(0, 0, -1) (pressing down) turned by ``angle_deg`` about the world ``axis`` (x or y)."""
    a = np.radians(angle_deg)
    R = pin.exp3(a * (np.eye(3)[0] if axis == "x" else np.eye(3)[1]))
    return np.asarray(R @ np.array([0.0, 0.0, -1.0]))


TILTED = rotated_normal(20.0, "x")
NORMALS = {"vertical": rotated_normal(0.0, "x"), "20° about x": TILTED,
           "35° about y": rotated_normal(35.0, "y"), "50° about x": rotated_normal(50.0, "x")}


@dataclass(frozen=True)
class Arm:
    """The controller's ``robot`` (nominal), the plant's (``plant_robot``: with the payload
    when there is one), the start configuration q0 and the null-space damping k_N."""

    name: str
    robot: Robot
    plant_robot: Robot
    q0: np.ndarray
    k_N: float
    generated_folder: Path = generated.ROOT / "generated"  # the parent of <name>_parallel/

    @property
    def frame(self) -> str:
        return self.robot.frame

    @property
    def redundant(self) -> bool:
        return self.robot.nv > 3


def arm(name: str, payload: bool = False, generated_folder: Path | None = None) -> Arm:
    """``ur5`` (wrist locked) or ``panda`` (fingers locked); ``payload``: the plant carries
    PAYLOAD (0.5 kg, 5 cm along the frame's z) that the controllers do not know;
    ``generated_folder``: the parent of its generated task (default: the checkout's
    generated/)."""
    if name == "ur5":
        urdf, frame, lock, q0, k_N = example_robot_urdf("ur5"), "tool0", UR5_LOCK, UR5_Q0, 0.0
    elif name == "panda":
        urdf, frame, q0, k_N = example_robot_urdf("panda"), "panda_hand_tcp", PANDA_Q0, K_N
        lock = ["panda_finger_joint1", "panda_finger_joint2"]
    else:
        raise ValueError(f"unknown arm '{name}' (ur5, panda)")
    nominal = load_urdf(urdf, frame, lock)
    plant = load_urdf(urdf, frame, lock, payload=PAYLOAD) if payload else nominal
    return Arm(name, nominal, plant, q0.copy(), k_N,
               generated.ROOT / "generated" if generated_folder is None else generated_folder)


def plane_at(a: Arm, normal: np.ndarray, k: float, bilateral: bool = False) -> CompliantPlane:
    """The plane through the task point at q0 (touching, unloaded) with normal n, stiffness k."""
    return CompliantPlane(laws.Kinematics(a.plant_robot.model, a.frame).position(a.q0),
                          normal, k, bilateral)


def equilibrium(plane: CompliantPlane, x_d: np.ndarray, f_d: float = F_D) -> np.ndarray:
    """(44): x_e = (I - n n^T) x_d + n n^T (k^-1 f_d + x0) (3, m)."""
    n = plane.n
    return x_d - n * (n @ x_d) + n * (f_d / plane.stiffness + n @ plane.x0)


@dataclass
class Run:
    """Samples k = 0..N at t (s): q, v, the task point x, x_dot (world, m, m/s), f_meas (N,
    on the robot), tau (N m), the controller state z; ``x_d`` (N+1 x 3) the reference;
    ``diverged_at``: the time a run was stopped (|f| or |x - x0| past the limits)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    f_meas: np.ndarray
    tau: np.ndarray
    z: np.ndarray
    x_d: np.ndarray
    plane: CompliantPlane
    diverged_at: float | None = None

    @property
    def penetration(self) -> np.ndarray:
        return (self.x - self.plane.x0) @ self.plane.n

    @property
    def force_n(self) -> np.ndarray:
        """The robot's force on the plane along n, n^T f = -n^T f_meas (N)."""
        return -self.f_meas @ self.plane.n

    @property
    def delta_f_n(self) -> np.ndarray:
        return F_D - self.force_n

    def normal_error(self) -> np.ndarray:
        """n^T (x - x_e) (m), x_e of (44) for the sampled x_d."""
        n, k = self.plane.n, self.plane.stiffness
        return (self.x - self.plane.x0) @ n - F_D / k

    def tangent_error(self) -> np.ndarray:
        """|(I - n n^T)(x_d - x)| (m)."""
        n = self.plane.n
        d = self.x_d - self.x
        return np.linalg.norm(d - np.outer(d @ n, n), axis=1)


def run(a: Arm, plane: CompliantPlane, controller: laws.ParallelController,
        reference: laws.Reference, duration: float, dt: float = DT, substeps: int = 4,
        force_limit: float = 1e3, travel_limit: float = 0.3) -> Run:
    """Close the loop for ``duration`` s from rest at q0; stops (``diverged_at``) when |f_meas|
    passes ``force_limit`` N or the task point leaves x0 by ``travel_limit`` m."""
    plant = PlanePlant(a.plant_robot.model, a.frame, plane)
    state = State(a.q0.copy(), np.zeros(a.plant_robot.nv))
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "v", "x", "xd", "f", "tau", "z",
                                                         "x_d")}
    f = plant.measured_force(state)
    start = getattr(controller, "start", None)
    if start is not None:
        start(state.q, state.v, f)
    diverged_at = None
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        x, x_dot = plant.task_point(state.q, state.v)
        f = plant.plane.force_on_robot(x)
        rows["z"].append(controller.z.copy())
        tau = np.asarray(controller.tick(t, state.q, state.v, f), dtype=float)
        for key, value in (("q", state.q), ("v", state.v), ("x", x), ("xd", x_dot), ("f", f),
                           ("tau", tau), ("x_d", reference(t)[0])):
            rows[key].append(np.array(value, dtype=float))
        if (not np.all(np.isfinite(tau)) or np.linalg.norm(f) > force_limit
                or np.linalg.norm(x - plane.x0) > travel_limit):
            diverged_at = t
            break
        for j in range(substeps):
            state = rk4_step(plant, t + j * dt / substeps, state, tau, dt / substeps)
    arrays = {key: np.array(value) for key, value in rows.items()}
    return Run(np.arange(len(arrays["q"])) * dt, arrays["q"], arrays["v"], arrays["x"],
               arrays["xd"], arrays["f"], arrays["tau"], arrays["z"], arrays["x_d"], plane,
               diverged_at)


# --- references ------------------------------------------------------------------------------


def in_plane_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """t1, t2 of (15): t1 the world x axis made orthogonal to n, t2 = n x t1."""
    t1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def circle(plane: CompliantPlane, radius: float = 0.03, period: float = 2.0,
           behind: float = 0.005) -> laws.Reference:
    """x_d(t) = x0 + behind n + radius ((cos wt - 1) t1 + sin wt t2): a circle in the plane
    through x0, ``behind`` m behind it (x_dn constant, as Sec. 4 asks)."""
    n = plane.n
    t1, t2 = in_plane_axes(n)
    w = 2 * np.pi / period
    centre = plane.x0 + behind * n - radius * t1

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(w * t), np.sin(w * t)
        return (centre + radius * (c * t1 + s * t2), radius * w * (-s * t1 + c * t2),
                -radius * w**2 * (c * t1 + s * t2))
    return reference


def set_point(plane: CompliantPlane, along: float = 0.02, behind: float = 0.02) -> np.ndarray:
    """x_d = x0 + along t1 + behind n: a point 2 cm behind the plane (Sec. 5)."""
    t1, _ = in_plane_axes(plane.n)
    return plane.x0 + along * t1 + behind * plane.n


# --- the six laws with the scenarios' gains ---------------------------------------------------

LAWS = ("inverse_dynamics", "passivity", "passivity_adaptive", "pid", "pid_adaptive_gravity",
        "output_feedback")
TITLES = {"inverse_dynamics": "inverse dynamics (17)-(21)",
          "passivity": "passivity-based (28), (42)-(43)",
          "passivity_adaptive": "passivity-based, adaptive (41)",
          "pid": "PID regulator (48)",
          "pid_adaptive_gravity": "PID, adaptive gravity (66)",
          "output_feedback": "output feedback (68)-(70), (83)"}
GAMMA = np.diag([0.2, *[2.0] * 3, *[200.0] * 6])  # (41), for (kg, kg m, kg m^2)
NU, DELTA = 0.05, 2.0  # (66)


def make_law(name: str, a: Arm, reference: laws.Reference, dt: float = DT,
             **overrides: float) -> laws.ParallelController:
    """The law ``name`` of LAWS with the module's gains (``overrides`` replace some)."""
    model, frame, f_d = a.robot.model, a.frame, np.zeros(3)
    x_d0 = reference(0.0)[0]
    common: dict[str, Any] = {"dt": dt, "k_N": a.k_N}
    if name == "inverse_dynamics":
        return laws.InverseDynamics(model, frame, reference, f_d, **{**ID_GAINS, **overrides},
                                    **common)
    if name in ("passivity", "passivity_adaptive"):
        gamma = GAMMA if name == "passivity_adaptive" else None
        return laws.Passivity(model, frame, reference, f_d, Gamma=gamma,
                              **{**PASSIVITY_GAINS, **overrides}, **common)
    if name in ("pid", "pid_adaptive_gravity"):
        adaptive = {"nu": NU, "delta": DELTA} if name == "pid_adaptive_gravity" else {}
        return laws.PID(model, frame, x_d0, f_d, **{**PID_GAINS, **overrides}, **adaptive,
                        **common)
    if name == "output_feedback":
        return laws.OutputFeedback(model, frame, x_d0, f_d, **{**OF_GAINS, **overrides},
                                   **common)
    raise ValueError(f"unknown law '{name}' ({', '.join(LAWS)})")


def with_force(controller: laws.ParallelController, n: np.ndarray
               ) -> laws.ParallelController:
    """The controller with f_d = F_D n (the laws are built with f_d = 0 by ``make_law``)."""
    controller.f_d = F_D * np.asarray(n, dtype=float)  # type: ignore[attr-defined]
    return controller


GAINS = {"inverse_dynamics": ID_GAINS, "passivity": PASSIVITY_GAINS,
         "passivity_adaptive": PASSIVITY_GAINS, "pid": PID_GAINS,
         "pid_adaptive_gravity": PID_GAINS, "output_feedback": OF_GAINS}


def generated_law(law: str, a: Arm, reference: laws.Reference, n: np.ndarray,
                  **overrides: float) -> generated.GeneratedLaw:
    """The generated C of ``law`` (generated/<arm>_parallel) with the module's gains
    (``overrides`` replace some) and f_d = F_D n."""
    return generated.make_generated(law, a, reference, F_D * np.asarray(n, dtype=float),
                                    {**GAINS[law], **overrides}, DT, gamma=GAMMA,
                                    nu_delta=(NU, DELTA), generated=a.generated_folder)


def has_generated(law: str, a: Arm) -> bool:
    """Whether the arm's generated task has ``law`` (the adaptive (41) needs m = n: not the
    Panda)."""
    return generated.FUNCTIONS[law] in generated.module(a.name, a.generated_folder)


def scenario(law: str, a: Arm, plane: CompliantPlane, reference: laws.Reference,
             duration: float, source: str = "generated", **overrides: float) -> Run:
    """``law`` with f_d = 10 N along the plane's n (the planner's normal), closed on ``plane``:
    the generated C (``source="generated"``, where the arm's task has it) or the numpy
    reference law (``"reference"``)."""
    if source == "generated" and has_generated(law, a):
        controller: laws.ParallelController = generated_law(law, a, reference, plane.n,
                                                            **overrides)
    elif source in ("generated", "reference"):
        controller = with_force(make_law(law, a, reference, **overrides), plane.n)
    else:
        raise ValueError(f"source must be 'generated' or 'reference', got {source!r}")
    return run(a, plane, controller, reference, duration)


def payload_mass_estimate(r: Run, law: str, a: Arm) -> np.ndarray:
    """The estimated mass of the body carrying the task frame along an adaptive run (kg): the
    generated laws hold every body's parameters in z (10 per body for (41), 4 for (66)), the
    reference laws that body's only."""
    per_body = 10 if law == "passivity_adaptive" else 4
    bodies = a.robot.model.njoints - 1
    full = 3 + per_body * bodies
    return r.z[:, 3 + per_body * (bodies - 1)] if r.z.shape[1] == full else r.z[:, 3]


# --- what the runs show -----------------------------------------------------------------------


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float:
    """The first time after which |error| stays within ``band`` (inf if it never does)."""
    outside = np.nonzero(np.abs(error) > band)[0]
    if outside.size == 0:
        return 0.0
    return float(t[outside[-1] + 1]) if outside[-1] + 1 < t.size else float("inf")


def figures(r: Run, tail: float = 0.5) -> dict[str, float]:
    """Final |Delta f_n| (N), the normal position error against (44) (m), the in-plane error
    (m), all as max over the last ``tail`` s; settling times of Delta f_n to 0.1 N and of
    the normal error to 0.1 mm."""
    last = r.t >= r.t[-1] - tail
    return {"delta_f": float(np.abs(r.delta_f_n[last]).max()),
            "normal_error": float(np.abs(r.normal_error()[last]).max()),
            "tangent_error": float(r.tangent_error()[last].max()),
            "t_force": settling_time(r.t, r.delta_f_n, 0.1),
            "t_normal": settling_time(r.t, r.normal_error(), 1e-4),
            "min_force": float(r.force_n.min())}


# --- Lyapunov functions (58)-(61), (79)-(80) along a run ------------------------------------


def _task_inertia(a: Arm, q: np.ndarray) -> np.ndarray:
    """B(x) of the plant's arm at q (3 x 3)."""
    return laws.Kinematics(a.plant_robot.model, a.frame).at(q, np.zeros(len(q))).Lambda


def pid_state(r: Run, x_d: np.ndarray, gains: dict[str, float]) -> np.ndarray:
    """z = (x_dot, epsilon, w) of (49)-(52) per sample (N+1 x 7)."""
    n, k = r.plane.n, r.plane.stiffness
    d = F_D / k + n @ r.plane.x0 - n @ x_d
    x_e = equilibrium(r.plane, x_d)
    eps = x_e - r.x
    w = (r.z[:, :3] @ n - gains["k_P"] / gains["k_I"] * d) / k
    return np.column_stack([r.x_dot, eps, w])


def P_matrix(B: np.ndarray, n: np.ndarray, k: float, gains: dict[str, float], rho: float,
             gamma: float = 0.0) -> np.ndarray:
    """Q of (61) (7 x 7) with delta = rho; gamma = 0 gives P of (59)."""
    k_P, k_D, k_I = gains["k_P"], gains["k_D"], gains["k_I"]
    k_F1 = 1.0 + gains["k_F"]
    P = np.zeros((7, 7))
    P[:3, :3], P[:3, 3:6], P[3:6, :3] = B, -rho * B, -rho * B
    P[3:6, 3:6] = (k_P + rho * k_D) * np.eye(3) + k_F1 * k * np.outer(n, n)
    P[:3, 6] = P[6, :3] = -gamma * B @ n
    P[3:6, 6] = P[6, 3:6] = (k_I * k + gamma * k_D) * n
    P[6, 6] = rho * k_I * k + gamma * (k_P + k_F1 * k)
    return P


def F_matrix(B: np.ndarray, n: np.ndarray, k: float, gains: dict[str, float]) -> np.ndarray:
    """(57) at x_dot = 0 (C = 0): z_dot = F z, z = (x_dot, epsilon, w) (7 x 7)."""
    Bi = np.linalg.inv(B)
    k_F1 = 1.0 + gains["k_F"]
    F = np.zeros((7, 7))
    F[:3, :3] = -gains["k_D"] * Bi
    F[:3, 3:6] = Bi @ (gains["k_P"] * np.eye(3) + k_F1 * k * np.outer(n, n))
    F[:3, 6] = gains["k_I"] * k * Bi @ n
    F[3:6, :3] = -np.eye(3)
    F[6, 3:6] = n
    return F


def rho_interval(B: np.ndarray, k: float, gains: dict[str, float]) -> tuple[float, float]:
    """The conditions of V_dot <= 0 from (59) (module docs/002: V_dot = -x_dot^T (k_D I -
    rho B) x_dot - rho k_P |eps|^2 - (rho k_F' - k_I) k (n^T eps)^2 - rho x_dot^T C eps):
    k_I k / (k_P + k_F' k) < rho < k_D / lambda_M(B)."""
    return (gains["k_I"] * k / (gains["k_P"] + (1 + gains["k_F"]) * k),
            gains["k_D"] / float(np.linalg.eigvalsh(B)[-1]))


def lyapunov(r: Run, a: Arm, x_d: np.ndarray, gains: dict[str, float], rho: float,
             gamma: float = 0.0) -> np.ndarray:
    """1/2 z^T P z (V, gamma = 0) or 1/2 z^T Q z (W, delta = rho) per sample (J)."""
    z = pid_state(r, x_d, gains)
    n, k = r.plane.n, r.plane.stiffness
    return np.array([0.5 * zk @ P_matrix(_task_inertia(a, q), n, k, gains, rho, gamma) @ zk
                     for zk, q in zip(z, r.q, strict=True)])


def of_state(r: Run, x_d: np.ndarray, gains: dict[str, float]) -> np.ndarray:
    """z' = (e_dot, e, v, y) of (76), e = epsilon (50), y of (73) with -k_P d (N+1 x 10)."""
    n, k = r.plane.n, r.plane.stiffness
    d = F_D / k + n @ r.plane.x0 - n @ x_d
    eps = equilibrium(r.plane, x_d) - r.x
    v = gains["beta"] * (r.x - r.z[:, 3:6])
    k_phi = gains["k_D"] * gains["k_I"] / gains["k_P"]
    df = F_D * n + r.f_meas
    y = ((1 + gains["k_F"]) * df + gains["k_I"] * r.z[:, :3] - k_phi * r.z[:, 6:9]) @ n \
        - gains["k_P"] * d
    return np.column_stack([-r.x_dot, eps, v, y])


def S_matrix(B: np.ndarray, k: float, gains: dict[str, float]) -> np.ndarray:
    """S of (80) (10 x 10), rho_1 = k_I / k_F' (81), rho_2 = k_D / k_P (82)."""
    k_F1 = 1.0 + gains["k_F"]
    r1, r2 = gains["k_I"] / k_F1, gains["k_D"] / gains["k_P"]
    S = np.zeros((10, 10))
    S[:3, :3] = B
    S[:3, 3:6] = S[3:6, :3] = r1 * B
    S[:3, 6:9] = S[6:9, :3] = r1 * r2 * B
    S[3:6, 3:6] = gains["k_P"] * np.eye(3)
    S[6:9, 6:9] = gains["k_D"] / gains["beta"] * np.eye(3)
    S[9, 9] = 1.0 / (k_F1 * k)
    return S


def H_matrix(B: np.ndarray, n: np.ndarray, k: float, gains: dict[str, float]) -> np.ndarray:
    """(78) at e_dot = 0 (C = 0), z' = (e_dot, e, v, y) (10 x 10)."""
    Bi = np.linalg.inv(B)
    k_F1 = 1.0 + gains["k_F"]
    k_phi = gains["k_D"] * gains["k_I"] / gains["k_P"]
    H = np.zeros((10, 10))
    H[:3, 3:6], H[:3, 6:9], H[:3, 9] = -gains["k_P"] * Bi, gains["k_D"] * Bi, -Bi @ n
    H[3:6, :3] = np.eye(3)
    H[6:9, :3], H[6:9, 6:9] = -gains["beta"] * np.eye(3), -gains["alpha"] * np.eye(3)
    H[9, :3], H[9, 3:6], H[9, 6:9] = k * k_F1 * n, k * gains["k_I"] * n, k * k_phi * n
    return H


def lyapunov_of(r: Run, a: Arm, x_d: np.ndarray, gains: dict[str, float]) -> np.ndarray:
    """V' = 1/2 z'^T S z' (79) per sample (J)."""
    z = of_state(r, x_d, gains)
    return np.array([0.5 * zk @ S_matrix(_task_inertia(a, q), r.plane.stiffness, gains) @ zk
                     for zk, q in zip(z, r.q, strict=True)])


def lyapunov_margins(L: np.ndarray, A: np.ndarray) -> tuple[float, float]:
    """(lambda_min(L), lambda_max((L A + A^T L) / 2)): L > 0 and a negative (semi)definite
    derivative z^T L A z for the linearisation z_dot = A z."""
    return (float(np.linalg.eigvalsh(L)[0]),
            float(np.linalg.eigvalsh(0.5 * (L @ A + A.T @ L))[-1]))


def monotone(values: np.ndarray) -> float:
    """The largest rise between consecutive samples relative to the first value (0 when
    non-increasing)."""
    return float(max(np.diff(values).max(), 0.0) / max(abs(values[0]), 1e-300))


# --- gain regions ----------------------------------------------------------------------------


def id_boundary(k_F: float | np.ndarray, k: float, gains: dict[str, float] = ID_GAINS
                ) -> np.ndarray:
    """Routh-Hurwitz of (27), m_d s^3 + k_D s^2 + (k_P + k_F k) s + k_I k (all gains > 0):
    stable iff k_I < k_D (k_P + k_F k) / (m_d k), necessary and sufficient."""
    return gains["k_D"] * (gains["k_P"] + np.asarray(k_F) * k) / (gains["m_d"] * k)


def hurwitz(A: np.ndarray) -> float:
    """The largest real part of A's eigenvalues (1/s), structural zeros (|lambda| < 1e-9 of
    the largest: a gravity parameter the regressor does not see) left out."""
    ev = np.linalg.eigvals(A)
    ev = ev[np.abs(ev) > 1e-9 * np.abs(ev).max()]
    return float(ev.real.max())


def boundary_k_I(matrix: Callable[[dict[str, float]], np.ndarray], gains: dict[str, float],
                 hi: float = 1e4) -> float:
    """The k_I at which ``matrix(gains with k_I)`` stops being Hurwitz (bisection; the
    linearisation's eigenvalues: necessary and sufficient for local stability)."""
    lo = 1e-6
    if hurwitz(matrix({**gains, "k_I": lo})) >= 0:
        return 0.0
    while hurwitz(matrix({**gains, "k_I": hi})) < 0:
        hi *= 2
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if hurwitz(matrix({**gains, "k_I": mid})) < 0 else (lo, mid)
    return float(lo)


@dataclass
class RegionRun:
    """One simulated run on a gain slice: its gains, the predicted verdict and the measured
    growth (max |Delta f_n| over the last second / over [0.5, 1] s; inf if stopped)."""

    law: str
    gains: dict[str, float]
    predicted_stable: bool
    growth: float
    diverged_at: float | None
    run: Run = field(repr=False)
    generated_accepted: bool = True  # the generated law's verdict on these gains

    @property
    def measured_stable(self) -> bool:
        return self.diverged_at is None and self.growth < 0.5


def growth(r: Run) -> float:
    if r.diverged_at is not None:
        return float("inf")
    early = (r.t >= 0.5) & (r.t <= 1.0)
    late = r.t >= r.t[-1] - 1.0
    return float(np.abs(r.delta_f_n[late]).max() / max(np.abs(r.delta_f_n[early]).max(),
                                                          1e-12))


def region_run(law: str, a: Arm, plane: CompliantPlane, overrides: dict[str, float],
               predicted_stable: bool, duration: float = 3.0) -> RegionRun:
    """Regulation to ``set_point`` on ``plane`` (bilateral, as the analysis assumes) with the
    gains of ``law`` changed by ``overrides``, by the reference law (the generated one refuses
    gains outside its checked region: ``generated_accepts``)."""
    reference = laws.constant(set_point(plane))
    r = scenario(law, a, plane, reference, duration, source="reference", **overrides)
    return RegionRun(law, overrides, predicted_stable, growth(r), r.diverged_at, r,
                     generated_accepts(law, a, plane, overrides) if has_generated(law, a)
                     else True)


def generated_accepts(law: str, a: Arm, plane: CompliantPlane,
                      overrides: dict[str, float]) -> bool:
    """Whether the generated ``law`` accepts these gains (one call at rest at q0: status >= 0;
    INVALID_INPUT where a gain is outside the region it checks)."""
    reference = laws.constant(set_point(plane))
    controller = generated_law(law, a, reference, plane.n, **overrides)
    controller.start(a.q0, np.zeros(a.robot.nv), np.zeros(3))
    controller.tick(0.0, a.q0, np.zeros(a.robot.nv), np.zeros(3))
    return controller.refused == 0


def pid_matrix(a: Arm, plane: CompliantPlane) -> Callable[[dict[str, float]], np.ndarray]:
    """gains -> F (57) at the equilibrium (44) of ``set_point`` (B there, C = 0)."""
    B = _task_inertia(a, equilibrium_configuration(a, plane))
    return lambda g: F_matrix(B, plane.n, plane.stiffness, g)


def of_matrix(a: Arm, plane: CompliantPlane) -> Callable[[dict[str, float]], np.ndarray]:
    """gains -> H (78) at the equilibrium (44) of ``set_point``."""
    B = _task_inertia(a, equilibrium_configuration(a, plane))
    return lambda g: H_matrix(B, plane.n, plane.stiffness, g)


def equilibrium_configuration(a: Arm, plane: CompliantPlane,
                              target: np.ndarray | None = None) -> np.ndarray:
    """q with x(q) = ``target`` (default x_e of (44) for ``set_point``; Gauss-Newton from
    q0)."""
    kin = laws.Kinematics(a.plant_robot.model, a.frame)
    target = equilibrium(plane, set_point(plane)) if target is None else target
    q = a.q0.copy()
    for _ in range(50):
        error = target - kin.position(q)
        if np.linalg.norm(error) < 1e-12:
            break
        q = q + np.linalg.pinv(kin.jacobian(q)) @ error
    return q


def pid_adaptive_matrix(a: Arm, plane: CompliantPlane
                        ) -> Callable[[dict[str, float]], np.ndarray]:
    """gains -> the linearisation of (1), (48), (66) at (44) in (x_dot, epsilon, w, eta),
    eta = G theta_tilde (3; theta_tilde in null(G) is a structural zero eigenvalue, left out):
    B x_ddot = -k_D x_dot + K epsilon + k_I k n w - eta,
    eta_dot = nu^-1 G G^T (x_dot - delta (epsilon + k_I k k_P^-1 n w)) (10 x 10)."""
    q_e = equilibrium_configuration(a, plane)
    B = _task_inertia(a, q_e)
    law = make_law("pid_adaptive_gravity", a, laws.constant(set_point(plane)))
    assert isinstance(law, laws.PID)
    ts = law.kin.at(q_e, np.zeros(len(q_e)))
    _, Y_g = law.gravity(q_e, ts)
    assert Y_g is not None
    G = ts.J_bar.T @ Y_g
    GG = G @ G.T
    n, k = plane.n, plane.stiffness

    def matrix(g: dict[str, float]) -> np.ndarray:
        A = np.zeros((10, 10))
        A[:7, :7] = F_matrix(B, n, k, g)
        A[:3, 7:] = -np.linalg.inv(B)
        A[7:, :3] = GG / NU
        A[7:, 3:6] = -DELTA * GG / NU
        A[7:, 6] = -DELTA * g["k_I"] * k / g["k_P"] * GG @ n / NU
        return A
    return matrix


def imperfect_gravity_equilibrium(a: Arm, plane: CompliantPlane, x_d: np.ndarray,
                                  k_P: float = PID_GAINS["k_P"]) -> np.ndarray:
    """(64) for m = n: x_hat_e = n (n^T x0 + f_d/k) + (I - n n^T)(x_d - k_P^-1 (g - g_hat)
    (x_hat_e)), g = J^-T g_q of the plant (payload included), g_hat of the controller's model;
    solved by fixed-point iteration (a contraction: |dg/dx| / k_P << 1)."""
    plant = laws.Kinematics(a.plant_robot.model, a.frame)
    nominal = laws.Kinematics(a.robot.model, a.frame)
    x = equilibrium(plane, x_d)
    for _ in range(100):
        q = equilibrium_configuration(a, plane, x)
        zero = np.zeros(len(q))
        error = plant.at(q, zero).g - nominal.at(q, zero).g
        shifted = x_d - error / k_P
        x_next = equilibrium(plane, shifted)
        if np.linalg.norm(x_next - x) < 1e-13:
            return x_next
        x = x_next
    return x


def contact_loss(r: Run) -> dict[str, float]:
    """Loss of contact measured: time with n^T (x - x0) <= 0 (s), the largest gap (m), the
    time contact was made again (s; inf if never), the peak force after it (N)."""
    off = r.penetration <= 0
    back = np.nonzero(off[:-1] & ~off[1:])[0]
    t_back = float(r.t[back[-1] + 1]) if back.size else float("inf")
    after = r.t >= t_back
    return {"time_off": float(off.sum() * (r.t[1] - r.t[0])),
            "gap": float(max(-r.penetration.min(), 0.0)),
            "t_back": t_back,
            "peak_force": float(r.force_n[after].max()) if after.any() else 0.0}


# --- the demonstration (``make demo``) ---------------------------------------------------------


def _region_panel(title: str, xlabel: str, ylabel: str, extent: tuple, boundary: tuple,
                  stable: Callable[[np.ndarray, np.ndarray], np.ndarray],
                  runs: list[RegionRun], xy: Callable[[dict[str, float]], tuple[float, float]],
                  nominal: tuple[float, float], boundary_label: str) -> dict[str, Any]:
    return {"title": title, "xlabel": xlabel, "ylabel": ylabel, "extent": extent,
            "boundary": boundary, "stable": stable, "nominal": nominal,
            "boundary_label": boundary_label,
            "runs": [(*xy(rr.gains), rr.measured_stable) for rr in runs]}


def gain_regions(a: Arm, plane: CompliantPlane) -> tuple[list[dict[str, Any]], list[RegionRun]]:
    """The six slices (k = plane's, bilateral plane) with runs at 0.8 and 1.25 times the
    boundary (passivity: lambda_1 = +-2)."""
    k = plane.stiffness
    runs: list[RegionRun] = []
    panels = []

    def pair(law: str, name: str, boundary: float) -> list[RegionRun]:
        out = [region_run(law, a, plane, {name: f * boundary}, f < 1) for f in (0.8, 1.25)]
        runs.extend(out)
        return out

    k_F = np.linspace(0.0, 0.2, 50)
    b = float(id_boundary(ID_GAINS["k_F"], k))
    panels.append(_region_panel(
        f"inverse dynamics, (27) Routh-Hurwitz (k = {k:g} N/m)", "k_F [-]", "k_I [1/s]",
        ((0.0, 0.2), (0.0, 12.0)), (k_F, id_boundary(k_F, k)),
        lambda X, Y: Y < id_boundary(X, k), pair("inverse_dynamics", "k_I", b),
        lambda g: (ID_GAINS["k_F"], g["k_I"]), (ID_GAINS["k_F"], ID_GAINS["k_I"]),
        "k_I = k_D (k_P + k_F k) / (m_d k)"))
    for law in ("passivity", "passivity_adaptive"):
        out = [region_run(law, a, plane, {"lambda_1": s}, s > 0) for s in (2.0, -2.0)]
        runs.extend(out)
        panels.append(_region_panel(
            f"{TITLES[law]}: (38) Hurwitz iff λ1, λ2 > 0", "λ1 [1/s]", "λ2 [m/(N s²)]",
            ((-5.0, 15.0), (-0.005, 0.02)), (np.array([15.0, 0.0, 0.0]),
                                             np.array([0.0, 0.0, 0.02])),
            lambda X, Y: (X > 0) & (Y > 0), out,
            lambda g: (g["lambda_1"], PASSIVITY_GAINS["lambda_2"]),
            (PASSIVITY_GAINS["lambda_1"], PASSIVITY_GAINS["lambda_2"]), "λ1 = 0, λ2 = 0"))
    for law, matrix, gains in (("pid", pid_matrix(a, plane), PID_GAINS),
                               ("pid_adaptive_gravity", pid_adaptive_matrix(a, plane),
                                PID_GAINS),
                               ("output_feedback", of_matrix(a, plane), OF_GAINS)):
        k_D = np.linspace(10.0, 300.0, 30)
        curve = np.array([boundary_k_I(matrix, {**gains, "k_D": kd}) for kd in k_D])
        b = boundary_k_I(matrix, gains)
        top = 1.5 * float(curve.max())

        def inside(X: np.ndarray, Y: np.ndarray, kd: np.ndarray = k_D,
                   c: np.ndarray = curve) -> np.ndarray:
            return np.asarray(Y < np.interp(X, kd, c))

        def at(g: dict[str, float], k_D0: float = gains["k_D"]) -> tuple[float, float]:
            return k_D0, g["k_I"]

        panels.append(_region_panel(
            f"{TITLES[law]}: eigenvalues at (44)", "k_D [N s/m]", "k_I [1/s]",
            ((10.0, 300.0), (0.0, top)), (k_D, curve), inside, pair(law, "k_I", b), at,
            (gains["k_D"], gains["k_I"]), "k_I where Re λ_max = 0"))
    return panels, runs


def demo(out: Any, generated_folder: Path | None = None) -> dict[str, float]:
    """Every scenario of the module docstring on the UR5 (and the Panda for tracking and
    regulation), the plots in ``out`` and one printed line per claim, on the generated C under
    ``generated_folder`` (default: the checkout's generated/); returns the figures."""
    from . import plots

    out = Path(out)
    fig: dict[str, float] = {}
    ur5, panda = (arm(name, generated_folder=generated_folder) for name in ("ur5", "panda"))

    tracking = {}
    for law in ("inverse_dynamics", "passivity"):
        for k in STIFFNESSES:
            plane = plane_at(ur5, TILTED, k)
            r = scenario(law, ur5, plane, circle(plane), 4.0)
            f = figures(r)
            tracking[f"UR5 {TITLES[law]}, k = {k:g}"] = r
            print(f"002 tracking ({law}, UR5, k = {k:g} N/m): |Delta f_n| {f['delta_f']:.2e} N, "
                  f"|n^T (x - x_e)| {f['normal_error']:.2e} m, in-plane {f['tangent_error']:.2e}"
                  f" m over the last 0.5 s of 4 s; Delta f_n within 0.1 N after "
                  f"{f['t_force']:.2f} s")
            fig[f"tracking_{law}_{k:g}_delta_f"] = f["delta_f"]
        plane = plane_at(panda, TILTED, 1e4)
        r = scenario(law, panda, plane, circle(plane), 4.0)
        f = figures(r)
        tracking[f"Panda {TITLES[law]}, k = 1e4"] = r
        print(f"002 tracking ({law}, Panda, k = 1e4 N/m): |Delta f_n| {f['delta_f']:.2e} N, "
              f"|n^T (x - x_e)| {f['normal_error']:.2e} m, in-plane {f['tangent_error']:.2e} m")
    print(f"002 tracking -> {plots.plot_tracking_002(tracking, out / 'tracking_002.png')}")

    regulation, lyap = {}, {}
    for k in STIFFNESSES:
        plane = plane_at(ur5, TILTED, k)
        x_d = set_point(plane)
        r = scenario("pid", ur5, plane, laws.constant(x_d), 4.0)
        regulation[f"PID (48), k = {k:g} N/m"] = r
        f = figures(r)
        B = _task_inertia(ur5, equilibrium_configuration(ur5, plane))
        lo, hi = rho_interval(B, k, PID_GAINS)
        rho = float(np.sqrt(lo * hi))
        V = lyapunov(r, ur5, x_d, PID_GAINS, rho)
        W = lyapunov(r, ur5, x_d, PID_GAINS, rho, 0.1)
        lyap[f"V (59), k = {k:g}, ρ = {rho:.2f}"] = (r.t, V)
        lyap[f"W (61), k = {k:g}, δ = ρ, γ = 0.1"] = (r.t, W)
        print(f"002 regulation (pid, UR5, k = {k:g} N/m): |Delta f_n| {f['delta_f']:.2e} N, "
              f"|n^T (x - x_e)| {f['normal_error']:.2e} m, in-plane {f['tangent_error']:.2e} "
              f"m after 4 s; Delta f_n within 0.1 N after {f['t_force']:.2f} s; rho in "
              f"({lo:.2f}, {hi:.2f}); V {V[-1] / V[0]:.1e} of its start (max rise "
              f"{monotone(V):.1e}), W {W[-1] / W[0]:.1e} (max rise {monotone(W):.1e})")
        fig[f"pid_{k:g}_delta_f"] = f["delta_f"]
    plane = plane_at(ur5, TILTED, 1e4)
    x_d = set_point(plane)
    r = scenario("output_feedback", ur5, plane, laws.constant(x_d), 4.0)
    regulation["output feedback (69), k = 1e4"] = r
    Vp = lyapunov_of(r, ur5, x_d, OF_GAINS)
    lyap["V′ (80), k = 1e4"] = (r.t, Vp)
    f = figures(r)
    print(f"002 regulation (output_feedback, UR5, k = 1e4 N/m): |Delta f_n| {f['delta_f']:.2e} "
          f"N, |n^T (x - x_e)| {f['normal_error']:.2e} m after 4 s; V' {Vp[-1] / Vp[0]:.1e} of "
          f"its start (max rise {monotone(Vp):.1e})")
    r = scenario("pid", panda, plane_at(panda, TILTED, 1e4),
                 laws.constant(set_point(plane_at(panda, TILTED, 1e4))), 4.0)
    f = figures(r)
    print(f"002 regulation (pid, Panda, k = 1e4 N/m): |Delta f_n| {f['delta_f']:.2e} N, "
          f"|n^T (x - x_e)| {f['normal_error']:.2e} m, in-plane {f['tangent_error']:.2e} m")
    normals = {}
    for name, n in NORMALS.items():
        plane = plane_at(ur5, n, 1e4)
        normals[name] = r = scenario("pid", ur5, plane, laws.constant(set_point(plane)), 4.0)
        f = figures(r)
        print(f"002 normals (pid, n {name}): |Delta f_n| {f['delta_f']:.2e} N, |n^T (x - x_e)| "
              f"{f['normal_error']:.2e} m after 4 s")
    print(f"002 regulation -> "
          f"{plots.plot_regulation_002(regulation, normals, lyap, out / 'regulation_002.png')}")

    loaded = arm("ur5", payload=True, generated_folder=generated_folder)
    plane = plane_at(loaded, TILTED, 1e4)
    x_d = set_point(plane)
    x44, x64 = equilibrium(plane, x_d), imperfect_gravity_equilibrium(loaded, plane, x_d)
    pid = scenario("pid", loaded, plane, laws.constant(x_d), 5.0)
    adaptive = scenario("pid_adaptive_gravity", loaded, plane, laws.constant(x_d), 5.0)
    plain = scenario("passivity", loaded, plane, circle(plane), 4.0)
    adaptive_p = scenario("passivity_adaptive", loaded, plane, circle(plane), 4.0)
    mass = loaded.plant_robot.model.inertias[laws.Kinematics(loaded.robot.model,
                                                             loaded.frame).body].mass
    print(f"002 payload (pid): |x - (64)| {np.linalg.norm(pid.x[-1] - x64):.1e} m, |(64) - (44)| "
          f"{np.linalg.norm(x64 - x44):.2e} m (normal part {abs((x64 - x44) @ plane.n):.0e}); "
          f"|Delta f_n| {figures(pid)['delta_f']:.1e} N after 5 s")
    print(f"002 payload (pid_adaptive_gravity): |x - (44)| "
          f"{np.linalg.norm(adaptive.x[-1] - x44):.1e} m; mass estimate "
          f"{payload_mass_estimate(adaptive, 'pid_adaptive_gravity', loaded)[-1]:.4f} "
          f"kg (true {mass:.4f}, model "
          f"{payload_mass_estimate(adaptive, 'pid_adaptive_gravity', loaded)[0]:.4f})")
    print(f"002 payload (passivity): in-plane error {figures(plain)['tangent_error']:.2e} m "
          f"without adaptation, {figures(adaptive_p)['tangent_error']:.2e} m with (41); "
          f"|Delta f_n| {figures(plain)['delta_f']:.2f} N, {figures(adaptive_p)['delta_f']:.2f} N;"
          f" mass estimate "
          f"{payload_mass_estimate(adaptive_p, 'passivity_adaptive', loaded)[-1]:.4f} kg")
    print("002 payload -> " + str(plots.plot_adaptive_002(
        pid, adaptive, x64, x44, plain, adaptive_p, mass, out / "adaptive_002.png",
        payload_mass_estimate(adaptive, "pid_adaptive_gravity", loaded),
        payload_mass_estimate(adaptive_p, "passivity_adaptive", loaded))))

    panels, region_runs = gain_regions(ur5, plane_at(ur5, TILTED, 1e4, bilateral=True))
    for rr in region_runs:
        gains = ", ".join(f"{name} = {value:.4g}" for name, value in rr.gains.items())
        print(f"002 gain region ({rr.law}, {gains}): predicted "
              f"{'stable' if rr.predicted_stable else 'unstable'}, measured "
              f"{'converged' if rr.measured_stable else 'diverged'} (growth {rr.growth:.2e}"
              + (f", stopped at {rr.diverged_at:.3f} s)" if rr.diverged_at is not None else ")")
              + f"; the generated law {'accepts' if rr.generated_accepted else 'refuses'} "
                "these gains")
    fig["region_agreement"] = float(all(rr.predicted_stable == rr.measured_stable
                                        for rr in region_runs))
    print(f"002 gain regions -> {plots.plot_gain_regions_002(panels, out / 'gains_002.png')}")

    plane = plane_at(ur5, TILTED, 1e4)
    off = set_point(plane, behind=-0.05)
    losses = {}
    for law in LAWS:
        r = scenario(law, ur5, plane, laws.constant(off), 6.0)
        losses[TITLES[law]] = r
        c, f = contact_loss(r), figures(r)
        print(f"002 contact loss ({law}): off the plane {c['time_off']:.2f} s, largest gap "
              f"{1e3 * c['gap']:.1f} mm, back at {c['t_back']:.2f} s, peak force after "
              f"{c['peak_force']:.1f} N; |Delta f_n| {f['delta_f']:.1e} N at 6 s")
    print(f"002 contact loss -> "
          f"{plots.plot_contact_loss_002(losses, out / 'contact_loss_002.png')}")
    return fig
