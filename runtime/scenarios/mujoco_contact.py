"""Issue 14's measurement: paper 000's generated panda_plane controller sliding a pad on a
MuJoCo table (``simulation.mujoco_plant``), against two baselines in the same scene.

The run (``slide``): the pad starts ``GAP`` above the table and descends at 2 cm/s under
motion control; at touchdown (normal force above ``TOUCH`` f_d) the controller under test
takes over with the desired normal force f_d (``F_D`` = 10 N by default) ramped in over
``RAMP`` s and the pose held, then the pad slides a 10 cm line and, after a pause, a
3 cm-diameter circle, both at 5 cm/s along the table (velocity blended in and out over
``BLEND`` s). 1 kHz ticks, torque held over two 0.5 ms
MuJoCo steps. Controllers (``CONTROLLERS``):

- ``generated``: the paper-000 tick on generated/panda_plane, one fused ``tick_000_pd`` call
  (the sequence of examples/embed/rod_loop.c): ``contact`` -> ``force_loop`` (Fig. 5, the
  MuJoCo wrench as f_meas, k_p = 0.2, k_i = 5 s^-1, alpha_d = (f_d, 0, 0): 10 N along the
  tool's z, zero couples about its x and y; the pad's nominal inertia ``PAD_INERTIA`` as
  Lambda_0o) -> (24)'s PD theta_dot'_u = a_d + k_v (v_d - theta) + k_p e - T_dot_beta
  (k_p = 400 s^-2, k_v = 40 s^-1, e = [p_d - p; log(R_d R^T)] from the tick's own pose of
  q) -> ``decoupled_control`` (21) with A = B = 1. The approach is an operational-space
  motion law on the generated ``dynamics`` (M, h, J, J_dot q_dot).
- ``osc``: Khatib's operational-space control from Pinocchio numerics: motion on the five
  directions other than the table normal n (the tilts included), a force PI along n with the
  same gains as ``force_loop`` and damping k_v along n:
  F = Lambda (a_m - J_dot q_dot) + J_bar^T h + n (f_d + k_p e_f + k_i z), tau = J^T F +
  (1 - J^T J_bar^T) tau_0, J_bar = M^-1 J^T Lambda.
- ``impedance``: Cartesian impedance F = K e + D (v_d - v) + n f_d (feed-forward), tau = J^T F
  + h + (1 - J^T J_bar^T) tau_0, K = diag(3000 N/m, 150 N m/rad), D = diag(100 N s/m,
  5 N m s/rad), the set-point on the table at touchdown.

``real`` (tick_000_real, docs/real-contact.md) also has the touchdown mode (R5): a guarded
approach that slows to ``touchdown_speed`` in the last ``GUARD`` above the expected surface.

Figures (``Run.figures``) over the slides: the normal force's 20 ms means against f_d (mean
and max |error|, N; MuJoCo's soft contact chatters per step), the path error along the table
(mean and max, m), the tool's tilt from the table normal (max, rad) and when it first exceeds
1 degree (s into the slide), the share of slide ticks without a pad-table contact, the pad's
mean speed in the table's plane (m/s; the hop's kick grows with it, docs/real-contact.md), the
slide time covered (a run stops early once the pad is 5 cm off the table or tips past 45 degrees)
the largest force above f_d while pressing (the touchdown overshoot, N) and the largest
force in the first 20 ms of contact (the touchdown impact, N). ``spread_markdown``: the
frictional rows' mean, standard deviation and range over starts a few tenths of a millimetre
apart (docs/real-contact.md, "Spread").
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from ...derive.models import example_robot_urdf
from ...derive.robot import effort_limits
from ...derive.task import Task
from ..core import GeneratedModule, StatusError
from ..simulation.mujoco_plant import MujocoPlant, Table
from .common import Log, start_configuration

DT, SUBSTEPS = 1e-3, 2  # control tick and MuJoCo steps per tick (0.5 ms)
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4])  # the Panda's tool pointing down
GAP, DESCENT = 0.01, 0.02  # m above the table at the start, m/s approach speed
RAMP, HOLD, PAUSE = 0.2, 0.5, 0.3  # s
# F_D: the issue's desired normal force, ``slide``'s default f_d; the thresholds and figures
# that depend on a force take the run's f_d (``touch_threshold``, ``compliance``).
F_D, SPEED, BLEND = 10.0, 0.05, 0.1  # N, m/s, s
LINE, CIRCLE = 0.10, 0.03  # m: the line's length, the circle's diameter
K_P, K_V, TAU_0 = 400.0, 40.0, 5.0  # s^-2, s^-1, N m s/rad (joint damping in the null space)
# TAU_0 on the arm's null space (tau_0 = -d q_dot through 1 - J^T J_bar^T): held over a tick,
# the null motion's velocity decays by dt d rho(M^-1 (1 - J^T J_bar^T)) per tick, stable below
# 2 (R1's sampled condition on a free coordinate); ``null_damping_gain`` scales TAU_0 to a
# product of at most REAL_SPAN (the Panda at Q0: 0.116, the xArm7: 0.47; 0 on six joints).
FORCE_KP, FORCE_KI = 0.2, 5.0  # 1, 1/s (000 Fig. 5's loop and the OSC's force PI)
IMPEDANCE_K = np.array([3000.0] * 3 + [150.0] * 3)  # N/m, N m/rad
IMPEDANCE_D = np.array([100.0] * 3 + [5.0] * 3)  # N s/m, N m s/rad
# The paper's law as first measured: the pad's nominal inertia, a 10 g point at the frame's
# origin (kg, kg m^2), as Lambda_0o (zero, no held object, is accepted since; the real tick
# uses it); block-diagonal, so Omega_f(Lambda_0o) takes the force along z and the couples
# about x, y of f_meas as they are.
PAD_INERTIA = np.diag([0.01] * 3 + [1e-6] * 3)
# tick_000_real (docs/real-contact.md): damping on the normal velocity and on the tilt rates,
# stiffness on the tilts about the table's orientation (none along the normal, where the
# force is controlled), ramped in with the desired force (the couple a face resists grows
# with its normal force; full stiffness at touchdown turned a sagging payload's 0.03 degrees
# into a 10.8 N spike), the tilts' damping at the task's f_d (zeta = 1 while it is held,
# 1 / sqrt(ramp) >= 1 during the ramp; damping that followed the ramp left the first tick
# undamped: touchdown overshoot +3.73 N at mu = 1 stiff, was +0.02 N),
# integrator bounds (10 N and 0.5 N m of integral action at k_i = 5), the whole measured
# tangential wrench compensated, no held object (Lambda_0o = 0).
# The normal column's damping is the OSC's, Lambda_nn k_v (R1, "The normal damping"):
# d_n = K_V m_n, m_n = 1 / Phi_11 the effective mass along N's force column (Phi = N^T
# Lambda_0^-1 N from the tick's own Lambda_0), so the normal velocity decays at K_V like the
# motion directions (phi d_n dt = K_V dt = 0.04 < 2); the tilts get REAL_K and its critical
# damping d_i = 2 sqrt(k_i / Phi_ii) (zeta = 1 of a free tilt, x'' = -Phi_ii (k x + d v), like
# K_V = 2 sqrt(K_P) of the motion directions; R1; the Panda's start pose: 20.4 and 21.5 N m s/rad,
# phi d dt = 0.59 and 0.56), the stiffness times c^2 and the damping times c where the wrist is
# too light for the sampled region (``real_gains``: REAL_SPAN), which keeps zeta = 1.
# The largest dt max_i sum_j sqrt(d_i d_j) |Phi_ij| ``real_gains`` allows (tick_000_real's
# damping region ends at 2; the Panda's start pose: 0.66).
REAL_SPAN = 1.5
REAL_K = np.array([0.0, 3000.0, 3000.0])  # N/m, N m/rad, N m/rad
# REAL_Z_MAX (R2): at alpha = alpha_d the integral supplies the model error, k_i z = -eps (the
# 0.5 kg payload's 4.9 N along the normal), whatever the desired force, so the bound is the
# scene's largest eps (twice the payload's), not a share of f_d: scaled to f_d it would cap
# k_i z at 1 N at f_d = 1 N and hold the payload press at 4.25 N. The windup during a loss
# grows as f_d t anyway (e = alpha_d), and the loss rule freezes z (held = 0).
# The tilt entries (k_i z = 0.5 N m) are a constant, not derived from the pad: its f_n pad_half
# (0.2 N m at 10 N) is passed by the measured integral in four of the seven scenes (0.18-0.50
# N m), and a bound s pad_half f_d (s = 0.5-0.9) moves the hop rows by -0.12..+0.03 N, no
# verdict (docs/real-contact.md, R2).
REAL_Z_MAX = np.array([2.0, 0.1, 0.1])  # N s, N m s, N m s
REAL_K_T = 1.0
# Contact-loss rule (R4, docs/real-contact.md): while the normal force is below LOSS_FORCE f_d
# the displacement along the normal n (into the table), integrated from the measured pose, is
# compared with the contact's deflection at the desired force, c f_d; a pad moved further
# into the table than that without force means the surface is gone (held = 0) until the force
# exceeds TOUCH f_d again; moving away from it (a bounce, the friction-driven hop of the stiff
# contact) is a separation, which no loss is needed to explain. c (``compliance``): MuJoCo's
# soft contact measured on the Panda under 10 N (0.094 mm penetration at solref 0.02 s),
# scaled as its static penetration r = R f / k is (docs/real-contact.md, R4): k = 1 /
# (d_max tau_c zeta)^2, R = (1 - d)/d A, A MuJoCo's approximation of the contact row's inverse
# inertia, the pad body's translational body_invweight0 w (1/kg): c = COMPLIANCE (solref[0] /
# 0.02 s)^2 w / COMPLIANCE_INVWEIGHT, within 1.1 % of the penetration pressed at rest on the
# Panda, UR5, UR10, Jaco and xArm7 (1/m_n instead of w: 0.65 to 4.8 times the penetration);
# LOSS_FLOOR is added to c f_d (the pad's travel back through the surface after a hop,
# <= 0.08 mm measured, is not a loss).
# TOUCH, LOSS_FORCE: shares of f_d (1 N and 0.1 N at F_D, the Panda's constants); the
# touchdown threshold is also at most TOUCH_IMPACT of the first contact tick's expected
# reading, the impact Z v (R5; ``touch_threshold``), so that tick crosses it: a fixed 1 N was
# crossed 0.18 s late on the Jaco (2 m_n v / tau_c = 0.74 N at 2 cm/s, 0.37 kg) and never in
# 1.2 s at f_d = 1 N on the stiff contact (the guarded impact 0.5 N, the approach pressing on
# at 0.12 mm/s). On the Panda the impact is 5 N (guarded) to 82 N: TOUCH f_d = 1 N.
TOUCH, LOSS_FORCE, LOSS_FLOOR = 0.1, 0.01, 2e-4  # of f_d, of f_d, m
TOUCH_IMPACT = 0.25  # of the expected impact
COMPLIANCE = 9.4e-6  # m/N at MuJoCo's default solref 0.02 s, w = COMPLIANCE_INVWEIGHT
COMPLIANCE_INVWEIGHT = 0.4262710663046106  # 1/kg: the Panda's pad body's, as measured


def span_scale(W: np.ndarray, d: np.ndarray, scaled: np.ndarray, span: float) -> float:
    """The largest c in (0, 1] with dt max_i sum_j sqrt(d'_i d'_j) |W_ij| <= span, d' = d with
    the ``scaled`` entries times c (W: n x n inverse inertia, 1/kg or 1/(kg m^2); d: n
    dampings): a Gershgorin bound on the explicit sampled damping's dt W d (stable below 2).
    Row i is a polynomial in sqrt(c) with nonnegative coefficients, solved per row."""
    t = scaled.astype(int)
    x = 1.0
    for i in range(d.size):
        a = np.zeros(3)
        for j in range(d.size):
            a[t[i] + t[j]] += DT * np.sqrt(d[i] * d[j]) * abs(W[i, j])
        if a.sum() > span:
            x = min(x, (-a[1] + np.sqrt(a[1] ** 2 - 4 * a[2] * (a[0] - span))) / (2 * a[2])
                    if a[2] > 0 else (span - a[0]) / a[1] if a[1] > 0 else 0.0)
    return max(x, 0.0) ** 2


def real_gains(N: np.ndarray, Lambda_0: np.ndarray, f_d: float = F_D,
               ramp: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(d_f, k_f) of ``real`` for the task's desired normal force f_d (N, >= 0) at the ramp's
    share ``ramp`` of it (in [0, 1]: f_d_t / f_d; 3 each: N s/m, N m s/rad, N m s/rad; N/m,
    N m/rad, N m/rad): K_V m_n on N's force column, m_n = 1 / Phi_11 (kg), Phi = N^T
    Lambda_0^-1 N; on the two tilts d_i = 2 sqrt(k_i / Phi_ii), k_i = REAL_K_i (f_d / F_D) c^2
    (the couple a face resists grows with its normal force; zeta = 1 while f_d is held, R1),
    and the stiffness ramped, k_i ramp (zeta = 1 / sqrt(ramp) >= 1 during the ramp: damped
    from the first tick at touchdown, where ramp = 0), c the ``span_scale`` factor on the
    critical dampings for REAL_SPAN (tick_000_real's stability output,
    derive/proofs/real_contact.py, is the same row sum; c = 1 on the Panda)."""
    if not (np.isfinite(f_d) and f_d >= 0):
        raise ValueError(f"f_d must be finite and >= 0 N, got {f_d}")
    if not (np.isfinite(ramp) and 0 <= ramp <= 1):
        raise ValueError(f"ramp must be finite and in [0, 1], got {ramp}")
    Phi = N.T @ np.linalg.solve(Lambda_0, N)
    k = REAL_K * (f_d / F_D)
    d0 = np.concatenate([[K_V / float(Phi[0, 0])], 2 * np.sqrt(k[1:] / np.diag(Phi)[1:])])
    tilt = np.array([False, True, True])
    c = np.where(tilt, span_scale(Phi, d0, tilt, REAL_SPAN), 1.0)
    return d0 * c, k * c ** 2 * ramp


def impedance_gains(Lambda: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, D) of ``impedance`` (6 each, N/m and N m/rad, N s/m and N m s/rad): IMPEDANCE_K,
    IMPEDANCE_D with the rotational entries times ``span_scale``'s c on Lambda^-1 for
    REAL_SPAN (the Panda's: 0.82, unscaled; the fixed 5 N m s/rad on a UR10, Kinova or xArm
    wrist: 7.8 to 37, diverging in the approach)."""
    rot = np.arange(6) >= 3
    c = np.where(rot, span_scale(np.linalg.inv(Lambda), IMPEDANCE_D, rot, REAL_SPAN), 1.0)
    return IMPEDANCE_K * c, IMPEDANCE_D * c


# Touchdown mode (docs/real-contact.md, "Touchdown"): the impact force of a pad arriving at speed v
# on MuJoCo's soft contact is about Z v, Z = 2 m_n / tau_c (m_n = (n^T Lambda_0^-1 n)^-1 the arm's
# effective mass along the normal, tau_c = solref[0]; Z read as 2970-5600 N s/m on the stiff
# contact, with where in the tick contact starts, against 2 m_n / tau_c = 4120): the first contact
# tick already reads the peak, so no gain acting after contact can lower it, only the speed at
# contact. The guarded approach keeps DESCENT until GUARD above the expected surface (the surface's
# uncertainty) and then slows, v = v_touch + (DESCENT - v_touch) d / GUARD (d the reference's
# distance to the expected surface), to v_touch = min(DESCENT, TOUCH_SHARE f_d tau_c / (2 m_n)): an
# impact of TOUCH_SHARE of the desired force.
GUARD, TOUCH_SHARE = 1e-3, 0.5  # m, 1


def _positive(name: str, value: float, unit: str) -> float:
    """value as a float, or a ValueError naming ``name`` unless finite and > 0."""
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0 {unit}, got {value}")
    return float(value)


def touch_threshold(f_d: float, impact: float) -> float:
    """The touchdown (and re-touch) threshold on the normal force (N): min(TOUCH f_d,
    TOUCH_IMPACT impact), f_d the desired normal force (N), impact the first contact tick's
    expected reading Z v = 2 m_n v / tau_c at the arrival speed v (N; R5)."""
    return min(TOUCH * _positive("f_d", f_d, "N"),
               TOUCH_IMPACT * _positive("impact", impact, "N"))


def touchdown_speed(m_n: float, table: Table, f_d: float = F_D) -> float:
    """v_touch (m/s) for an arm of effective mass m_n (kg) along the normal on ``table`` at
    the desired force f_d (N): min(DESCENT, TOUCH_SHARE f_d tau_c / (2 m_n)), tau_c =
    solref[0] (s)."""
    return min(DESCENT, TOUCH_SHARE * _positive("f_d", f_d, "N") * table.solref[0]
               / (2 * _positive("m_n", m_n, "kg")))


def null_damping_gain(M: np.ndarray, J: np.ndarray) -> float:
    """The joint damping d (N m s/rad) of tau_0 = -d q_dot: TAU_0, times
    min(1, REAL_SPAN / (dt TAU_0 rho)) where rho = rho(M^-1 (1 - J^T J_bar^T)) (1/(kg m^2)),
    the null space's inverse inertia (M: nv x nv, J: 6 x nv); TAU_0 wherever it fits
    (every arm measured: the Panda, UR5, UR10, Jaco, xArm7)."""
    _, J_bar = _operational(M, J)
    rho = float(np.abs(np.linalg.eigvals(
        np.linalg.solve(M, np.eye(M.shape[0]) - J.T @ J_bar.T))).max())
    return TAU_0 * min(1.0, REAL_SPAN / (DT * TAU_0 * rho)) if rho > 0 else TAU_0


def guarded_approach(s: float, v_touch: float, surface: float = GAP) -> tuple[float, float]:
    """The guarded approach's reference speed (m/s) and its rate (m/s^2) after s m of the
    descent towards an expected surface ``surface`` m from its start (GAP: the first
    touchdown; 0: the re-approach from where a contact was lost, R5): DESCENT until GUARD
    above it, then v_touch + (DESCENT - v_touch) d / GUARD, d = surface - s, and v_touch
    beyond it."""
    d = surface - s
    if d >= GUARD:
        return DESCENT, 0.0
    if d <= 0:
        return v_touch, 0.0
    v = v_touch + (DESCENT - v_touch) * d / GUARD
    return v, -(DESCENT - v_touch) / GUARD * v


def compliance(table: Table, invweight: float) -> float:
    """The pad-table contact's normal compliance c (m/N) on ``table`` for a pad whose body has
    MuJoCo's translational body_invweight0 ``invweight`` (1/kg): COMPLIANCE (solref[0] /
    0.02 s)^2 invweight / COMPLIANCE_INVWEIGHT (R4)."""
    return COMPLIANCE * (table.solref[0] / 0.02) ** 2 * (
        _positive("invweight", invweight, "1/kg") / COMPLIANCE_INVWEIGHT)
WINDOW = 20  # ticks: the 20 ms mean of the normal force
CONTROLLERS = ("generated", "real", "osc", "impedance")
SCENES = {
    "mu=0": Table(mu=0.0),
    "mu=0, +0.5 kg payload": Table(mu=0.0, payload=0.5),
    "mu=0.3": Table(mu=0.3),
    "mu=0.3, stiff contact": Table(mu=0.3, stiff=True),
    "mu=1 (MuJoCo's default)": Table(mu=1.0),
    "mu=1, stiff contact": Table(mu=1.0, stiff=True),
    "mu=0.3, menagerie Panda parameters": Table(mu=0.3),
}
SCENE_PLANT = {"mu=0.3, menagerie Panda parameters": "menagerie"}  # slide's plant_params


def locked_joints(task: Task) -> dict[str, list[float]]:
    """The task's locked joints and their lock positions (the task file's ``robot.lock`` and
    ``robot.lock_positions``; 0 where none is given, Pinocchio's neutral for a revolute or
    prismatic joint)."""
    if not task.path:
        raise ValueError(f"task '{task.name}': the MuJoCo plant reads robot.lock and "
                         "robot.lock_positions from the task file; load the task from one")
    robot = tomllib.loads(Path(task.path).read_text())["robot"]
    positions = robot.get("lock_positions", {})
    return {name: list(np.atleast_1d(positions.get(name, [0.0])).astype(float))
            for name in robot.get("lock", [])}


def task_urdf(task: Task) -> Path:
    """The URDF the task's robot was read from."""
    kind, _, where = task.robot_source.partition(":")
    return example_robot_urdf(where) if kind == "example-robot-data" else \
        Path(task.path).parent / where


# Plant parameters other than the URDF's (a model mismatch: the controllers keep the URDF's
# model). "menagerie": MuJoCo Menagerie's Panda (google-deepmind/mujoco_menagerie,
# franka_emika_panda/panda_nohand.xml, commit 9f1b308): its class "panda" gives every arm joint
# armature 0.1 kg m^2 and damping 1 N m s/rad (no frictionloss); its links' masses, centres
# of mass and full inertias are the URDF's to the digits given, so they need no override.
PLANT_PARAMS: dict[str, dict[str, tuple[float, float]]] = {
    "menagerie": {f"panda_joint{i}": (0.1, 1.0) for i in range(1, 8)},  # kg m^2, N m s/rad
}


def default_start(task: Task) -> np.ndarray:
    """Where ``plant_for`` and ``slide`` start without a q0 (nq): Q0 on the Panda (its arm's
    seven joints, the tool pointing down), else the task's ``start_configuration`` (its
    robot.q_reference, else a regular configuration)."""
    if task.robot_source == "example-robot-data:panda" and task.robot.model.nq == Q0.size:
        return Q0.copy()
    return start_configuration(task)


def plant_for(task: Task, table: Table | None, q0: np.ndarray | None = None,
              plant_params: str | None = None) -> MujocoPlant:
    """The task's robot in MuJoCo, ``table`` (or none) laid under the pad at q0 (default:
    ``default_start``); with ``plant_params`` (a key of PLANT_PARAMS) the named joints'
    armature and damping overridden in the compiled model (and mj_forward run again)."""
    plant = MujocoPlant(task_urdf(task), task.robot.model, task.robot.frame, locked_joints(task),
                        table, default_start(task) if q0 is None else q0, dt=DT,
                        substeps=SUBSTEPS)
    if plant_params is not None:
        if plant_params not in PLANT_PARAMS:
            raise ValueError(f"plant_params must be one of {tuple(PLANT_PARAMS)} or None, got "
                             f"{plant_params!r}")
        for name, (armature, damping) in PLANT_PARAMS[plant_params].items():
            dof = plant.mj.joint(name).dofadr[0]
            plant.mj.dof_armature[dof], plant.mj.dof_damping[dof] = armature, damping
        mujoco.mj_forward(plant.mj, plant.data)  # M and the passive forces at q0 with them
    return plant


def _blend(t: float, length: float) -> tuple[float, float, float]:
    """Arc length s (m), speed (m/s) and its rate (m/s^2) of a SPEED cruise over ``length``
    with the speed blended in and out over BLEND s (1 - cos); duration length / SPEED + BLEND."""
    total = length / SPEED + BLEND
    w = np.pi / BLEND

    def rise(u: float) -> tuple[float, float, float]:  # 0 <= u <= BLEND
        return (SPEED / 2 * (u - np.sin(w * u) / w), SPEED / 2 * (1 - np.cos(w * u)),
                SPEED / 2 * w * np.sin(w * u))

    if t <= 0:
        return 0.0, 0.0, 0.0
    if t >= total:
        return length, 0.0, 0.0
    if t < BLEND:
        return rise(t)
    if t <= total - BLEND:
        return SPEED * (t - BLEND / 2), SPEED, 0.0
    s, v, a = rise(total - t)
    return length - s, v, -a


@dataclass
class Path2D:
    """The slide in the table's plane (axes a, b): a line along a, a pause, a circle tangent
    to it; ``at(t)`` gives the offset, velocity and acceleration (3 each, world) from the
    touchdown point, t from the slide's start; ``phase(t)``: "line", "pause", "circle"."""

    a: np.ndarray
    b: np.ndarray
    line_time: float = LINE / SPEED + BLEND
    circle_time: float = np.pi * CIRCLE / SPEED + BLEND

    @property
    def duration(self) -> float:
        return self.line_time + PAUSE + self.circle_time

    def phase(self, t: float) -> str:
        return ("line" if t < self.line_time else "pause" if t < self.line_time + PAUSE
                else "circle")

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = _blend(t, LINE)
        p, vel, acc = self.a * s, self.a * v, self.a * a
        if t >= self.line_time + PAUSE:
            r = CIRCLE / 2
            s, v, a = _blend(t - self.line_time - PAUSE, np.pi * CIRCLE)
            phi = s / r  # the circle starts at the line's end moving along a, centre at +b r
            centre = LINE * self.a + r * self.b
            radial = -np.sin(phi) * self.a + np.cos(phi) * self.b  # centre -> point is -radial
            tangent = np.cos(phi) * self.a + np.sin(phi) * self.b
            p = centre - r * radial
            vel = v * tangent
            acc = a * tangent + v * v / r * radial
        return p, vel, acc


@dataclass
class Run:
    """One controller in one scene: the log per tick, the figures (module docstring) and the
    settings ``slide`` derived at the start: m_n (kg, the effective mass along the table
    normal from the generated ``dynamics``), v_touch (m/s, the arrival speed), impact (N,
    2 m_n v_touch / tau_c), touch (N, ``touch_threshold``), deflection (m, the loss rule's
    threshold) and d_0 (N m s/rad, ``null_damping_gain``)."""

    controller: str
    scene: str
    log: Log
    figures: dict[str, float] = field(default_factory=dict)
    settings: dict[str, float] = field(default_factory=dict)


def _operational(M: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lambda = (J M^-1 J^T)^-1 (6 x 6) and J_bar = M^-1 J^T Lambda (nv x 6)."""
    Minv_JT = np.linalg.solve(M, J.T)
    Lam = np.linalg.inv(J @ Minv_JT)
    return Lam, Minv_JT @ Lam


def _null_damping(J: np.ndarray, J_bar: np.ndarray, q_dot: np.ndarray,
                  d_0: float) -> np.ndarray:
    """(1 - J^T J_bar^T) tau_0, tau_0 = -d_0 q_dot (nv; d_0 N m s/rad)."""
    tau_0 = -d_0 * q_dot
    return tau_0 - J.T @ (J_bar.T @ tau_0)


def _osc(M: np.ndarray, h: np.ndarray, J: np.ndarray, J_dot_q_dot: np.ndarray,
         a: np.ndarray, f: np.ndarray, q_dot: np.ndarray, d_0: float) -> np.ndarray:
    """tau = J^T (Lambda (a - J_dot q_dot) + J_bar^T h + f) + (1 - J^T J_bar^T) tau_0 (nv),
    tau_0 = -d_0 q_dot."""
    Lam, J_bar = _operational(M, J)
    return J.T @ (Lam @ (a - J_dot_q_dot) + J_bar.T @ h + f) + _null_damping(J, J_bar, q_dot,
                                                                             d_0)


def _pinocchio_terms(model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray,
                     v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """M, h, J (LWA) and J_dot q_dot (classical, LWA) from Pinocchio."""
    pin.computeAllTerms(model, data, q, v)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    a0 = pin.getFrameClassicalAcceleration(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    return data.M.copy(), data.nle.copy(), J, a0.vector


def slide(module: GeneratedModule, task: Task, controller: str, table: Table,
          scene: str = "", duration: float | None = None,
          drop: tuple[float, float] | None = None, guard: bool | None = None,
          plant_params: str | None = None, q0: np.ndarray | None = None,
          f_d: float = F_D) -> Run:
    """Run ``controller`` (one of CONTROLLERS) on ``table`` until the slide's end, pressing
    the desired normal force ``f_d`` (N; the thresholds, the touchdown speed and the loss
    rule's deflection follow it, ``touch_threshold``, ``compliance``); ``duration``
    (s) cuts the run short (counted as if the approach took GAP / DESCENT: the time a
    guarded approach takes beyond it is added, so guarded and unguarded runs of one
    ``duration`` cover the same slide); ``drop`` = (t, depth): the table top moves
    ``depth`` m away from the pad t s into the slide (a contact loss); ``q0``: the start
    configuration (the table is laid under the pad there, ``spread``'s perturbation;
    default ``default_start``). Every controller's torque is clipped to the joints' effort
    limits (the task's, as the generated code clips; ``saturated``: the ticks clipped).
    Returns the run with its figures.

    ``real``'s hand-over (R4, docs/real-contact.md): while the contact is lost the tick is not
    called (its integrator stays frozen) and the approach law takes the pad from where the
    contact was lost towards the table, the path and the orientation held, at the guarded
    approach's speed with that point as the expected surface (v_touch; DESCENT without the
    guard); at the force ``touch_threshold(f_d)`` the tick resumes with held = 1, z = 0 and
    the desired force ramped again from 0 over RAMP (the first touchdown's transition, R5).

    ``guard`` (default: for ``real`` only) takes the first approach through the touchdown
    mode (docs/real-contact.md, "Touchdown"): the guarded approach (``guarded_approach``, the
    effective mass from the generated ``dynamics`` at the start); the desired force then
    ramps from 0 (the approach's push at touchdown, 0.1 N measured) with z = 0. The null
    space's joint damping is ``null_damping_gain`` at the start, for every controller."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    f_d = _positive("f_d", f_d, "N")
    plant = plant_for(task, dataclasses.replace(table, gap=GAP), q0, plant_params=plant_params)
    model = task.robot.model
    data = model.createData()
    limit = np.asarray(effort_limits(task))  # N m, N: those the generated code clips to
    saturated = 0
    R0, p0 = plant.placement()
    n = R0[:, 2]  # the table normal, into the table (the tool's z at the start)
    a_axis = np.cross(n, [0.0, 1.0, 0.0])
    a_axis /= np.linalg.norm(a_axis)
    path = Path2D(a_axis, np.cross(n, a_axis))
    approach_end = GAP / DESCENT + 0.5  # s: the latest touchdown before the run is given up
    total = duration if duration is not None else approach_end + RAMP + HOLD + path.duration
    r = 3
    z = np.zeros(r)
    zn = 0.0  # the OSC's normal-force integrator (N s)
    touchdown: dict[str, float | np.ndarray] = {}
    log = Log()
    zeros6, zeros66, eye6 = np.zeros(6), np.zeros((6, 6)), np.eye(6)
    refusals = 0
    held, drift = True, 0.0  # the contact-loss rule's state (R4): held, m moved at low force
    t_ramp = 0.0  # s: the last (re)touchdown, where f_d's ramp starts
    p_prev, s_lost, p_lost = p0, 0.0, p0  # s_lost: m the re-approach moved from p_lost
    dropped = drop is None
    losses = 0
    if guard is None:
        guard = controller == "real"
    dyn0 = module["dynamics"](q=plant.state().q, q_dot=plant.state().v)
    m_n = 1.0 / float(n @ (dyn0["J"] @ np.linalg.solve(dyn0["M"], dyn0["J"].T))[:3, :3] @ n)
    v_touch = touchdown_speed(m_n, table, f_d) if guard else DESCENT
    impact = 2 * m_n * v_touch / table.solref[0]  # N: the impact Z v (R5)
    touch = touch_threshold(f_d, impact)
    deflection = compliance(table, float(plant.mj.body_invweight0[plant.body_id, 0])) * f_d \
        + LOSS_FLOOR  # m: the loss threshold (R4)
    d_0 = null_damping_gain(dyn0["M"], dyn0["J"])  # N m s/rad
    Lambda_0 = np.linalg.inv(dyn0["J"] @ np.linalg.solve(dyn0["M"], dyn0["J"].T))  # the tick's
    s_ref, v_ref, a_ref = 0.0, DESCENT, 0.0  # the approach reference along n: m, m/s, m/s^2
    steps = int(round(total / DT))
    f_meas = zeros6
    late = 0  # ticks the guarded approach took beyond GAP / DESCENT (added to ``duration``)
    for k in range(steps + int(round(1.0 / DT))):
        if k >= steps + late:
            break
        t = k * DT
        x = plant.state()
        f_meas, contacts = plant.wrench()
        f_n = float(n @ f_meas[:3])
        R, p = plant.placement()
        if "t" not in touchdown and f_n > touch:
            touchdown.update(t=t, p=p.copy())
            t_ramp = t
            late = max(0, k - int(round(GAP / DESCENT / DT))) if guard else 0
        if "t" in touchdown:
            t_c = float(touchdown["t"])  # type: ignore[arg-type]
            p_c = np.asarray(touchdown["p"])
            t_s = t - t_c - RAMP - HOLD
            if t_s > path.duration:
                break
            off, v_off, a_off = path.at(max(t_s, 0.0))
            p_d = p_c + off
            v_d = np.concatenate([v_off, np.zeros(3)])
            a_d = np.concatenate([a_off, np.zeros(3)])
            f_d_t = f_d * min((t - t_ramp) / RAMP, 1.0)
            phase = "press" if t_s < 0 else path.phase(t_s)
        else:
            p_d = p0 + n * s_ref
            v_d = np.concatenate([n * v_ref, np.zeros(3)])
            a_d = np.concatenate([n * a_ref, np.zeros(3)])
            s_ref += DT * v_ref
            v_ref, a_ref = guarded_approach(s_ref, v_touch) if guard else (DESCENT, 0.0)
            f_d_t = 0.0
            phase = "approach"
        e = np.concatenate([p_d - p, pin.log3(R0 @ R.T)])
        if phase != "approach":
            if f_n < LOSS_FORCE * f_d:
                drift += float(n @ (p - p_prev))
                if held and drift > deflection:
                    held, losses, s_lost, p_lost = False, losses + 1, 0.0, p.copy()
            else:
                drift = 0.0
                if not held and f_n > touch:  # re-touch: the first touchdown's transition (R5)
                    held, t_ramp, z, f_d_t = True, t, np.zeros(r), 0.0
        if not dropped and phase != "approach" and t_s >= drop[0]:  # type: ignore[index]
            plant.mj.geom_pos[plant.table_geom] += n * drop[1]  # type: ignore[index]
            dropped = True
        if controller == "real" and phase != "approach" and not held:
            dyn = module["dynamics"](q=x.q, q_dot=x.v)
            theta = dyn["J"] @ x.v
            v_n, a_n = guarded_approach(s_lost, v_touch, 0.0) if guard else (DESCENT, 0.0)
            p_m = p_d + n * (n @ (p_lost - p_d) + s_lost)
            s_lost += DT * v_n
            v_m = v_d + np.concatenate([n * v_n, np.zeros(3)])
            tau = _osc(dyn["M"], dyn["h"], dyn["J"], dyn["J_dot_q_dot"],
                       a_d + np.concatenate([n * a_n, np.zeros(3)]) + K_V * (v_m - theta)
                       + K_P * np.concatenate([p_m - p, e[3:]]), zeros6, x.v, d_0)
        elif controller == "real" and phase != "approach":
            c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
            u = a_d + K_V * (v_d - c["theta"]) + K_P * e - c["T_dot_beta"]
            d_f, k_f = real_gains(c["N"], Lambda_0, f_d, f_d_t / f_d)
            try:
                out = module["tick_000_real"](
                    q=x.q, q_dot=x.v, v_e=zeros6, f_meas=f_meas, Lambda_0o=zeros66,
                    alpha_d=np.array([f_d_t, 0.0, 0.0]), z=z,
                    k_p=np.full(r, FORCE_KP), k_i=np.full(r, FORCE_KI), dt=np.array([DT]),
                    Phi_e=zeros66, b_e=zeros6, A=eye6, B=eye6, theta_dot_prime_u=u,
                    tau_0=-d_0 * x.v, e_x=e, d_f=d_f, k_f=k_f, z_max=REAL_Z_MAX,
                    k_t=np.array([REAL_K_T]),
                    held=np.full(r, float(held)))
                z, tau, Lambda_0 = out["z_next"], out["tau"], out["Lambda_0"]
            except StatusError as err:
                tau, refusals = err.kept["tau_safe"], refusals + 1
        elif controller in ("generated", "real"):
            if phase == "approach":
                dyn = module["dynamics"](q=x.q, q_dot=x.v)
                theta = dyn["J"] @ x.v
                tau = _osc(dyn["M"], dyn["h"], dyn["J"], dyn["J_dot_q_dot"],
                           a_d + K_V * (v_d - theta) + K_P * e, zeros6, x.v, d_0)
            else:  # the fused tick: contact -> force_loop -> (24)'s PD -> (21), A = B = 1
                try:
                    out = module["tick_000_pd"](
                        q=x.q, q_dot=x.v, v_e=zeros6, f_meas=f_meas, Lambda_0o=PAD_INERTIA,
                        alpha_d=np.array([f_d_t, 0.0, 0.0]), z=z, k_p=np.full(r, FORCE_KP),
                        k_i=np.full(r, FORCE_KI), dt=np.array([DT]), Phi_e=zeros66,
                        b_e=zeros6, A=eye6, B=eye6, p_d=p_d, R_d=R0, v_d=v_d, a_d=a_d,
                        K_P_pose=np.full(6, K_P), K_V_pose=np.full(6, K_V),
                        tau_0=-d_0 * x.v)
                    z, tau = out["z_next"], out["tau"]
                except StatusError as err:
                    tau, refusals = err.kept["tau_safe"], refusals + 1
        else:
            M, h, J, Jdqd = _pinocchio_terms(model, data, task.robot.frame_id, x.q, x.v)
            twist = J @ x.v
            if controller == "osc":
                a = a_d + K_V * (v_d - twist) + K_P * e
                force = zeros6
                if phase != "approach":
                    zn += DT * (f_d_t - f_n)
                    a[:3] -= n * (n @ a[:3]) + K_V * n * (n @ twist[:3])
                    force = np.concatenate([n * (f_d_t + FORCE_KP * (f_d_t - f_n)
                                                 + FORCE_KI * zn), np.zeros(3)])
                tau = _osc(M, h, J, Jdqd, a, force, x.v, d_0)
            else:
                e_imp = e.copy()
                if phase != "approach":
                    e_imp[:3] -= n * (n @ (p_d - np.asarray(touchdown["p"])))
                Lam, J_bar = _operational(M, J)
                K_imp, D_imp = impedance_gains(Lam)
                F = K_imp * e_imp + D_imp * (v_d - twist) + np.concatenate([n * f_d_t,
                                                                            np.zeros(3)])
                tau = J.T @ F + h + _null_damping(J, J_bar, x.v, d_0)
        if np.any(np.abs(tau) > limit):  # MuJoCo's qfrc_applied has no effort limit
            tau, saturated = np.clip(tau, -limit, limit), saturated + 1
        tilt = float(np.arccos(np.clip(R[:, 2] @ n, -1.0, 1.0)))
        e_t = (p_d - p) - n * (n @ (p_d - p))
        v_o = plant.jacobian()[:3] @ x.v  # the frame origin's velocity (on the pad's face)
        log.add(t=t, phase=phase, f_n=f_n, f_d=f_d_t, f_meas=f_meas, path_error=np.linalg.norm(e_t),
                tilt=tilt, contacts=contacts, height=float(n @ (p0 - p)) + GAP, tau=tau,
                held=float(held), z=z.copy(), drift=drift,
                slip=float(np.linalg.norm(v_o - n * (n @ v_o))))
        if not np.all(np.isfinite(tau)) or tilt > np.pi / 4 or float(n @ (p0 - p)) > 0.05:
            break
        plant.step(tau)
        p_prev = p
    run = Run(controller, scene, log, settings=dict(
        m_n=m_n, v_touch=v_touch, impact=impact, touch=touch, deflection=deflection, d_0=d_0))
    run.figures = figures(log, refusals, touchdown.get("t"), f_d)
    run.figures["losses"] = float(losses)
    run.figures["saturated"] = float(saturated)
    if drop is not None:
        run.figures.update(drop_figures(log, drop[0], f_d, touch))
    return run


def drop_figures(log: Log, t_drop: float, f_d: float, touch: float) -> dict[str, float]:
    """After a table drop ``t_drop`` s into the slide of a run at the desired force f_d (N):
    the largest normal force (N), the time from the drop until the normal force's 20 ms mean,
    once below f_d / 2, is back above it (s; NaN if never), the re-touch peak (the largest
    normal force in the WINDOW ticks from the first one above ``touch`` (N) after that, N)
    and the largest |z| of the normal force's integrator (N s; the OSC's own integrator is
    not logged: 0)."""
    t = log["t"]
    after = np.zeros(t.size, bool)
    start = np.flatnonzero(log["phase"] == "line")
    if start.size:
        after = t >= t[start[0]] + t_drop
    f_n = log["f_n"]
    f_mean = np.convolve(f_n, np.ones(WINDOW) / WINDOW, mode="full")[:f_n.size]
    low = np.flatnonzero(after & (f_mean < f_d / 2))
    back = np.flatnonzero(after & (f_mean > f_d / 2) & (np.arange(t.size) > (
        low[0] if low.size else t.size)))
    t_0 = t[after][0] if after.any() else float("nan")
    retouch = np.flatnonzero(after & (f_n > touch) & (np.arange(t.size) > (
        low[0] if low.size else t.size)))
    return {"drop_peak_force": float(f_n[after].max()) if after.any() else float("nan"),
            "drop_retouch_peak": float(f_n[retouch[0]:retouch[0] + WINDOW].max())
            if retouch.size else float("nan"),
            "drop_recovery": float(t[back[0]] - t_0) if back.size else float("nan"),
            "drop_z_peak": float(np.abs(np.array(log["z"])[after, 0]).max())
            if after.any() else float("nan")}


def figures(log: Log, refusals: int, t_touch: object, f_d: float = F_D) -> dict[str, float]:
    """The figures of a run at the desired force f_d (N) over its slide ticks (module
    docstring; the touchdown overshoot above f_d); NaN where the run never slid."""
    phase = log["phase"]
    sliding = (phase == "line") | (phase == "pause") | (phase == "circle")
    f_n, f_d_t = log["f_n"], log["f_d"]  # N per tick: the normal force, the ramped f_d
    kernel = np.ones(WINDOW) / WINDOW
    f_mean = np.convolve(f_n, kernel, mode="full")[:f_n.size]  # causal 20 ms mean
    f_mean[:WINDOW] = f_n[:WINDOW]
    late = sliding & (np.arange(f_n.size) >= WINDOW)
    nan = float("nan")
    force_error = np.abs(f_mean - f_d_t)[late]
    out = {
        "force_error_mean": float(force_error.mean()) if late.any() else nan,
        "force_error_max": float(force_error.max()) if late.any() else nan,
        "path_error_mean": float(log["path_error"][sliding].mean()) if sliding.any() else nan,
        "path_error_max": float(log["path_error"][sliding].max()) if sliding.any() else nan,
        "tilt_max": float(log["tilt"][sliding].max()) if sliding.any() else nan,
        "contact_loss": float(np.mean(log["contacts"][sliding] == 0)) if sliding.any() else nan,
        "slip_speed_mean": float(log["slip"][sliding].mean()) if sliding.any() else nan,
        "slide_time": float(sliding.sum() * DT),
        "touchdown": float(t_touch) if isinstance(t_touch, float) else nan,
        "refusals": float(refusals),
    }
    tipped = np.flatnonzero(sliding & (log["tilt"] > np.radians(1.0)))
    first = np.flatnonzero(sliding)
    out["tip_1deg_at"] = float((tipped[0] - first[0]) * DT) if tipped.size else nan
    overshoot = (f_n - f_d)[(phase == "press")]
    out["touchdown_overshoot"] = float(overshoot.max()) if overshoot.size else nan
    press = np.flatnonzero(phase == "press")[:WINDOW]
    out["touchdown_impact"] = float(f_n[press].max()) if press.size else nan
    return out


def table(module: GeneratedModule, task: Task, scenes: dict[str, Table] | None = None,
          controllers: tuple[str, ...] = CONTROLLERS,
          progress: Callable[[Run], None] | None = None) -> list[Run]:
    """Every controller in every scene (default ``SCENES``), the full slide."""
    runs = []
    for scene, spec in (scenes or SCENES).items():
        for controller in controllers:
            run = slide(module, task, controller, spec, scene,
                        plant_params=SCENE_PLANT.get(scene))
            runs.append(run)
            if progress is not None:
                progress(run)
    return runs


def scene_table(runs: Sequence[Any], cell: Callable[[dict[str, float]], str]) -> str:
    """Runs (each with ``scene``, ``controller``, ``figures``) as a markdown table: a row per
    scene, a column per controller (both in first-seen order), each cell ``cell(figures)``."""
    scenes = list(dict.fromkeys(r.scene for r in runs))
    controllers = list(dict.fromkeys(r.controller for r in runs))
    lines = ["| scene | " + " | ".join(controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    for scene in scenes:
        cells = [cell(next(r.figures for r in runs if r.scene == scene and r.controller == c))
                 for c in controllers]
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _stopped(f: dict[str, float]) -> bool:
    """Whether a run's figures ``f`` end before the slide's end (a stop: tilt past 45° or
    5 cm off the table)."""
    return f["slide_time"] < Path2D(np.zeros(3), np.zeros(3)).duration - 2 * DT


def _slide_cell(f: dict[str, float]) -> str:
    """One cell of ``markdown``."""
    cell = (f"{f['force_error_mean']:.3f} / {f['force_error_max']:.2f} N, "
            f"{1e3 * f['path_error_mean']:.2f} / {1e3 * f['path_error_max']:.1f} mm, "
            f"tilt {np.degrees(f['tilt_max']):.2f} deg, "
            f"loss {100 * f['contact_loss']:.1f} %, "
            f"touchdown {f['touchdown_overshoot']:+.2f} N")
    if np.isfinite(f["tip_1deg_at"]):
        cell += f", tilt > 1 deg {f['tip_1deg_at']:.2f} s into the slide"
    if _stopped(f):
        cell += f", stopped {f['slide_time']:.2f} s into the slide"
    return cell


def markdown(runs: list[Run]) -> str:
    """The runs as issue 14's table: per cell the 20 ms-mean force error (mean / max, N), the
    path error (mean / max, mm), the largest tilt (degrees), the contact loss (%) and the
    touchdown overshoot (largest force above f_d while pressing, N)."""
    return scene_table(runs, _slide_cell)


def plot_runs(runs: list[Run], path: str | Path, title: str) -> Path:
    """One scene's runs against time from touchdown: the normal force's 20 ms mean against
    f_d (N), the path error along the table (mm) and the tilt from the table normal (degrees,
    log scale), with the press and pause phases shaded, touchdown and each run's impact
    (largest force in the first 20 ms, which the 20 ms mean hides) marked;
    the suptitle cites paper 000 and states ``title``; a PNG at ``path``."""
    from .plots import pyplot, save_figure, suptitle

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for run in runs:
        log = run.log
        t, phase = log["t"], log["phase"]
        contact = np.flatnonzero(phase != "approach")
        if not contact.size:
            continue
        t0 = t[contact[0]]
        f_mean = np.convolve(log["f_n"], np.ones(WINDOW) / WINDOW, mode="full")[:t.size]
        keep = t >= t0 - 0.05
        line, = axes[0].plot(t[keep] - t0, f_mean[keep], lw=1, label=f"{run.controller} "
                             f"(impact {run.figures['touchdown_impact']:.0f} N: marker)")
        axes[0].plot([0.0], [run.figures["touchdown_impact"]], "v", color=line.get_color())
        axes[1].plot(t[keep] - t0, 1e3 * log["path_error"][keep], label=run.controller, lw=1)
        axes[2].semilogy(t[keep] - t0, np.maximum(np.degrees(log["tilt"][keep]), 1e-4),
                         label=run.controller, lw=1)
    first = max(runs, key=lambda r: r.log["t"].size).log  # the longest run's phases
    t0 = first["t"][np.flatnonzero(first["phase"] != "approach")[0]]
    for name, shade in (("press", "0.92"), ("pause", "0.85")):
        where = np.flatnonzero(first["phase"] == name)
        for ax in axes:
            if where.size:
                ax.axvspan(first["t"][where[0]] - t0, first["t"][where[-1]] - t0, color=shade,
                           label=f"{name} (shaded)" if ax is axes[0] else None)
    for ax in axes:
        ax.axvline(0.0, color="k", lw=0.8, label="touchdown" if ax is axes[0] else None)
    f_d = max(float(r.log["f_d"].max()) for r in runs)
    axes[0].axhline(f_d, color="k", ls=":", lw=0.8, label=f"f_d = {f_d:g} N")
    axes[0].set_ylabel("normal force, 20 ms mean [N]")
    axes[0].set_ylim(top=max(1.1 * max(r.figures["touchdown_impact"] for r in runs), 25.0))
    axes[0].set_title(f"normal force: touchdown, ramp to {f_d:g} N, then the slide")
    axes[0].legend(fontsize=8, ncol=3, loc="upper right")
    axes[1].set_ylabel("path error [mm]")
    axes[1].set_title("path error along the table")
    axes[1].legend(fontsize=8, ncol=2, loc="upper left")
    axes[2].axhline(1.0, color="r", ls=":", lw=0.8, label="1 degree")
    axes[2].set_ylabel("tilt from the table normal [deg]")
    axes[2].set_title("tilt of the tool (the run stops past 45 degrees)")
    axes[2].legend(fontsize=8, ncol=3, loc="upper left")
    axes[2].set_xlabel("time from touchdown [s] (press and hold, then the line, pause, circle)")
    suptitle(fig, "000", title)
    return save_figure(fig, path)


DROP = (0.2, 0.003)  # s into the slide, m: the table top drops 3 mm (a contact loss)
DROP_HORIZON = 2.0  # s simulated: touchdown at ~0.5 s, 0.8 s of the line


def drop_markdown(module: GeneratedModule, task: Task, scenes: tuple[str, ...] = (
        "mu=0", "mu=0.3", "mu=1 (MuJoCo's default)"),
                  controllers: tuple[str, ...] = CONTROLLERS) -> str:
    """The contact-loss runs (``DROP`` on the line, ``DROP_HORIZON`` s) as a table: per cell
    the largest normal force after the drop (N), the recovery time (s, ``drop_figures``), the
    largest |z| (N s), the largest tilt (degrees) and the slide time covered (s)."""
    lines = ["| scene | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for scene in scenes:
        cells = []
        for c in controllers:
            f = slide(module, task, c, SCENES[scene], scene, DROP_HORIZON, DROP).figures
            cells.append(f"{f['drop_peak_force']:.1f} N, re-touch {f['drop_retouch_peak']:.1f} N, "
                         f"{f['drop_recovery']:.3f} s, "
                         f"|z| {f['drop_z_peak']:.2f} N s, tilt "
                         f"{np.degrees(f['tilt_max']):.2f} deg, {f['slide_time']:.2f} s")
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TOUCHDOWN_SCENES = ("mu=0", "mu=0.3", "mu=0.3, stiff contact", "mu=1 (MuJoCo's default)",
                    "mu=1, stiff contact")
TOUCHDOWN_HORIZON = 1.2  # s: the approach (0.5-0.6 s), the force ramp and the hold (0.7 s)


def touchdown_markdown(module: GeneratedModule, task: Task,
                       scenes: tuple[str, ...] = TOUCHDOWN_SCENES) -> str:
    """The touchdown runs (``TOUCHDOWN_HORIZON`` s) as a table: per cell the touchdown
    overshoot (largest force above F_D while pressing, N), the impact (largest force in the
    first 20 ms of contact, N) and the touchdown time (s); ``real`` with its touchdown mode,
    the OSC without and with the same guarded approach, the impedance without."""
    runs = (("real", None), ("osc", False), ("osc", True), ("impedance", False))
    names = ["real (touchdown mode)", "Khatib OSC", "OSC, guarded approach", "impedance"]
    lines = ["| scene | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for scene in scenes:
        cells = []
        for c, guard in runs:
            f = slide(module, task, c, SCENES[scene], scene, TOUCHDOWN_HORIZON,
                      guard=guard).figures
            cells.append(f"{f['touchdown_overshoot']:+.2f} N, impact "
                         f"{f['touchdown_impact']:.1f} N, at {f['touchdown']:.3f} s")
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# The spread of the frictional rows (docs/real-contact.md, "Spread"): repetition k starts the
# arm with its base joint turned by (k - (reps - 1) / 2) SPREAD_STEP rad about the vertical
# (the table normal), so the pad starts up to a few tenths of a millimetre away in the table's
# plane, the gap, the normal and the slide's direction unchanged: a workpiece placement no
# user controls to that precision. Repetition (reps - 1) / 2 (reps odd) is the table's run.
SPREAD_SCENES = ("mu=0.3", "mu=0.3, stiff contact", "mu=1 (MuJoCo's default)",
                 "mu=1, stiff contact")
SPREAD_STEP = 5e-4  # rad of panda_joint1 per repetition
SPREAD_FIGURES = ("force_error_mean", "path_error_mean")


def spread_starts(reps: int) -> list[np.ndarray]:
    """The reps start configurations of ``spread`` (Q0 with joint 1 offset, rad)."""
    if reps < 2:
        raise ValueError(f"reps must be at least 2 to give a spread, got {reps}")
    return [Q0 + np.eye(Q0.size)[0] * (k - (reps - 1) / 2) * SPREAD_STEP for k in range(reps)]


def spread(module: GeneratedModule, task: Task, reps: int = 5,
           scenes: Sequence[str] = SPREAD_SCENES, controllers: Sequence[str] = CONTROLLERS,
           duration: float | None = None) -> dict[tuple[str, str], np.ndarray]:
    """Each controller in each scene from ``spread_starts(reps)``: per (scene, controller) a
    reps x 2 array of the 20 ms-mean force error's mean (N) and the path error's mean (m)
    over the slide (``figures``); ``duration`` as in ``slide``."""
    out = {}
    for scene in scenes:
        for controller in controllers:
            out[scene, controller] = np.array([[
                slide(module, task, controller, SCENES[scene], scene, duration,
                      plant_params=SCENE_PLANT.get(scene), q0=q0).figures[f]
                for f in SPREAD_FIGURES] for q0 in spread_starts(reps)])
    return out


def spread_offset(task: Task, reps: int) -> float:
    """The largest start offset of the pad in the table's plane among ``spread_starts`` (m)."""
    p = [plant_for(task, None, q0).placement()[1] for q0 in spread_starts(reps)]
    return max(float(np.linalg.norm(x - p[(reps - 1) // 2])) for x in p)


def spread_markdown(module: GeneratedModule, task: Task, reps: int = 5,
                    scenes: Sequence[str] = SPREAD_SCENES,
                    controllers: Sequence[str] = CONTROLLERS,
                    duration: float | None = None) -> str:
    """``spread`` as a markdown table: per cell the force error (N) and the path error (mm),
    each mean +- standard deviation [min, max] over the repetitions; then per scene whether
    ``real``'s mean beats the better baseline's (``osc``, ``impedance``: the one with the
    smaller mean) and by how many of their pooled standard deviations; ``duration`` as in
    ``slide``."""
    runs = spread(module, task, reps, scenes, controllers, duration)
    lines = [f"{reps} repetitions, pad start offsets up to "
             f"{1e3 * spread_offset(task, reps):.2f} mm in the table's plane", "",
             "| scene | " + " | ".join(controllers) + " | real - better baseline |",
             "|---|" + "---|" * (len(controllers) + 1)]
    for scene in scenes:
        cells = []
        for c in controllers:
            x = runs[scene, c] * np.array([1.0, 1e3])
            cells.append(", ".join(
                f"{x[:, i].mean():.3f} ± {x[:, i].std(ddof=1):.3f} [{x[:, i].min():.3f}, "
                f"{x[:, i].max():.3f}] {unit}" for i, unit in enumerate(("N", "mm"))))
        verdict = []
        if {"real", "osc", "impedance"} <= set(controllers):
            for i, unit in enumerate(("N", "mm")):
                scale = 1e3 if unit == "mm" else 1.0
                base = min(("osc", "impedance"), key=lambda b: runs[scene, b][:, i].mean())
                r, b = runs[scene, "real"][:, i] * scale, runs[scene, base][:, i] * scale
                pooled = np.sqrt((r.var(ddof=1) + b.var(ddof=1)) / 2)
                verdict.append(f"{r.mean() - b.mean():+.3f} {unit} against {base} "
                               f"({(r.mean() - b.mean()) / pooled:+.1f} sd)")
        lines.append(f"| {scene} | " + " | ".join(cells) + " | " + "; ".join(verdict) + " |")
    return "\n".join(lines)


# docs/mujoco.md, "Other robots": arms the harness was not tuned on, each holding
# panda_plane's flat face (r = 3, normals in the tool frame) on a task file from OTHER_TASK,
# started from its start_configuration (the xArm7 from a q_reference with the tool down: its
# reference_configuration runs the line into a singularity). label -> (task name,
# example-robot-data name, frame, q_reference or None).
OTHER_ROBOTS: dict[str, tuple[str, str, str, list[float] | None]] = {
    "UR5": ("ur5_plane", "ur5", "tool0", None),
    "UR10": ("ur10_plane", "ur10_robot", "tool0", None),
    "Kinova Jaco": ("kinova_plane", "kinova", "j2s6s200_end_effector", None),
    "xArm7": ("xarm_plane", "xarm7", "link_eef", [0.0, 0.2, 0.0, 0.7, 0.0, 0.5, 0.0]),
}
OTHER_TASK = """name = "{name}"
[robot]
example_robot_data = "{robot}"
frame = "{frame}"{reference}
[contact]
frame = "{frame}"
normals = [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
           [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]]
[codegen]
functions = {functions}
"""
OTHER_FUNCTIONS = ("dynamics", "contact", "tick_000_real", "tick_000_pd")  # what slide calls


def other_robot_task(label: str, folder: Path,
                     functions: Sequence[str] = OTHER_FUNCTIONS) -> Path:
    """OTHER_ROBOTS[label]'s task file, written into ``folder`` (its path)."""
    if label not in OTHER_ROBOTS:
        raise ValueError(f"robot must be one of {tuple(OTHER_ROBOTS)}, got {label!r}")
    name, robot, frame, reference = OTHER_ROBOTS[label]
    path = Path(folder) / f"{name}.toml"
    path.write_text(OTHER_TASK.format(
        name=name, robot=robot, frame=frame, functions=json.dumps(list(functions)),
        reference="" if reference is None else f"\nq_reference = {reference}"))
    return path


def _other_cell(f: dict[str, float]) -> str:
    """One cell of ``other_robots_markdown`` (the Panda table's figures, in degrees)."""
    cell = (f"{f['force_error_mean']:.3f} / {f['force_error_max']:.2f} N, "
            f"{1e3 * f['path_error_mean']:.2f} / {1e3 * f['path_error_max']:.1f} mm, "
            f"{np.degrees(f['tilt_max']):.2f}°, {100 * f['contact_loss']:.0f} %, "
            f"{f['touchdown_overshoot']:+.2f} N")
    if _stopped(f):
        past = "past 45° " if f["tilt_max"] > np.pi / 4 else ""
        cell += f"; {past}{f['slide_time']:.2f} s into the slide (stopped)"
    return cell


def other_robots_markdown(folder: Path, scenes: Sequence[str] = ("mu=0", "mu=0.3"),
                          controllers: Sequence[str] = CONTROLLERS) -> str:
    """docs/mujoco.md's "Other robots" table: each OTHER_ROBOTS arm's task written and
    generated into ``folder``, every controller's full slide in each scene from the task's
    start_configuration; a row per (robot, scene), ``_other_cell`` per controller."""
    from ...derive.codegen import generate
    from ...derive.task import load_task
    from ..core import load

    lines = ["| robot, scene | " + " | ".join(controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    for label in OTHER_ROBOTS:
        task = load_task(other_robot_task(label, folder))
        module = load(generate(task, Path(folder) / task.name))
        for scene in scenes:
            cells = [_other_cell(slide(module, task, c, SCENES[scene], scene).figures)
                     for c in controllers]
            mu = scene.replace("mu=", "μ = ")
            lines.append(f"| {label}, {mu} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_contact [FOLDER]``: the full table on
    generated/panda_plane and the contact-loss runs, printed as markdown (about three
    minutes); with FOLDER, one figure per scene (``plot_runs``) written there.
    ``... mujoco_contact --spread [REPS]``: ``spread_markdown`` only (REPS default 5; about
    2 s per run, 16 REPS runs). ``... mujoco_contact --other-robots FOLDER``:
    ``other_robots_markdown`` only, the task files and code written into FOLDER (about two
    minutes)."""
    from ...derive.task import load_task
    from ..core import load

    root = Path(__file__).resolve().parents[2]
    task = load_task(root / "tasks" / "panda_plane.toml")
    if sys.argv[1:2] == ["--spread"]:
        reps = int(sys.argv[2]) if len(sys.argv) > 2 else 5
        print(spread_markdown(load(root / "generated" / "panda_plane"), task, reps))
        return
    if sys.argv[1:2] == ["--other-robots"]:
        if len(sys.argv) != 3:
            raise SystemExit("usage: ... mujoco_contact --other-robots FOLDER")
        Path(sys.argv[2]).mkdir(parents=True, exist_ok=True)
        print(other_robots_markdown(Path(sys.argv[2])))
        return
    runs = table(load(root / "generated" / "panda_plane"), task,
                 progress=lambda r: print(r.scene, r.controller, r.figures, flush=True))
    print(markdown(runs))
    if len(sys.argv) > 1:  # a folder: one figure per scene
        for k, scene in enumerate(SCENES):
            print(plot_runs([r for r in runs if r.scene == scene], Path(sys.argv[1]) /
                            f"mujoco_{k}.png", f"panda_plane on MuJoCo, {scene}: the "
                            "paper's law (generated), tick_000_real (real) and two baselines"))
    print(drop_markdown(load(root / "generated" / "panda_plane"), task))
    print(touchdown_markdown(load(root / "generated" / "panda_plane"), task))


if __name__ == "__main__":
    main()
