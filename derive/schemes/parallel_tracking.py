"""Paper 002 (Siciliano): parallel force/position control with position tracking, Secs. 3–4.

The task-space model (1) comes from derive/task_space.py (B, C, g, μ_N at (q, q̇)). Sign
conventions (one for all three laws, the one defined after (21)):

- ``f_meas`` is the paper's f: the force the end effector exerts on the environment at the
  task point, world axes (the project's convention for every measured contact force,
  docs/conventions.md: a sensor reading the environment's force on the tool is negated).
  ``f_d`` is the desired f (e.g. f_d n to press along n).
- Δx = x_d − x, Δf = f_d − f = f_d − f_meas; the state z holds ∫ Δf dt, advanced by
  z_next = z + Δt Δf (forward Euler).

Laws (τ = J_Aᵀ u (4), then effort saturation and τ_safe: robot.torque_command):

- ``parallel_inverse_dynamics``: (17) with (19)–(21),
  u = B a + C ẋ + μ_N + g + f, a = ẍ_d + (k_D Δẋ + k_P Δx + k_F Δf + k_I z) / m_d, so that
  ẍ = a (18) and the error obeys (22). Along n the closed loop (27) is
  m_d s³ + k_D s² + (k_P + k_F k) s + k_I k; Routh–Hurwitz for every stiffness k > 0 (unknown
  to the law) holds iff k_D k_F ≥ m_d k_I (with all gains positive): k_D k_P + k (k_D k_F −
  m_d k_I) > 0 for all k > 0. Output ``gain_margin`` = k_D k_F / (m_d k_I) − 1, checked
  ``condition`` (≤ 0: STATUS_INVALID_INPUT, τ_safe kept), > 0 inside the region (on its
  boundary (27) is still Hurwitz for every k, but the oscillatory pair tends to the imaginary
  axis, Re → (k_I / k_F − k_D / m_d) / 2 = 0, as k → ∞: excluded); outside it
  the loop diverges for every k > k_D k_P / (m_d k_I − k_D k_F).
- ``parallel_passivity``: (28) with (42)–(43) in the convention above,
  r = ẋ_d + λ₁ Δx + λ₂ z,  ṙ = ẍ_d + λ₁ Δẋ + λ₂ Δf,
  u = B ṙ + C r + μ_N + g − k_D (ẋ − r) + f, so that e = ẋ − r obeys B ė + C e + k_D e = 0 (32)
  and V = eᵀ B e / 2 has V̇ = −k_D |e|². The printed (42) r = ẋ_d − λ₁Δx − λ₂∫Δf is right only
  with Δ = actual − desired (the convention of (33)); read with Δ = desired − actual it gives,
  at e = 0, s² − λ₁ s − λ₂ k along n: unstable (docs/errata.md, tests). λ₁, λ₂, k_D > 0 make
  (38)–(40) stable for every k, so positivity is the whole gain condition.
- ``parallel_passivity_adaptive`` (m = n): u = Y(q, q̇, r, ṙ) π̂ − k_D (ẋ − r) + f (29, with π̂
  for the printed π̃) and the adaptive law (41) π̂̇ = −Γ⁻¹ Yᵀ e; with π̃ = π̂ − π (32) and
  V = eᵀ B e / 2 + π̃ᵀ Γ π̃ / 2, V̇ = −k_D |e|². z = (∫Δf, π̂), z_next = z + Δt ż.

For a redundant arm (m < n) μ_N (the self-motion's velocity terms) makes (18) and (32) exact,
and the torque adds τ_N = (1 − J_Aᵀ J̄ᵀ)(g_q − k_N q̇): the null-space part of the joint
gravity torque and a null-space damping. τ_N leaves ẍ unchanged (J_A M⁻¹ (1 − J_Aᵀ J̄ᵀ) = 0), so
every task-space claim above holds as for m = n; the self-motion (n − 3 coordinates) is damped,
not controlled (no claim on its posture). Without the gravity part the task-space g = J̄ᵀ g_q
leaves (1 − J_Aᵀ J̄ᵀ) g_q acting on the self-motion: the Panda's elbow then sags at 2.5 rad/s
within 0.4 s under k_N = 2 N m s/rad on the plane scenario of tests/test_parallel_tracking.py.

Δt is range-checked to [DT_RANGE[0], DT_MAX] (DT_MAX = 0.01 s, shared with the regulation
laws): the laws and their conditions are derived in continuous time, the scenarios run at
1 kHz. The adaptive law's Lyapunov argument is continuous-time too: at 1 kHz on the UR5 a fast
adaptation (Γ = 0.01 · 1) makes V grow (tests/test_parallel_tracking.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import casadi as cs

from hybridgen.runtime.core.contract import DT_RANGE, near_singular_threshold

from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    PORT_Q,
    PORT_Q_DOT,
    TWICE_INVERTED,
    SymbolicRobot,
    adaptation_gate,
    integral_hold,
    saturation_hold,
    torque_command,
)
from ..task_space import DERIVATIONS as TASK_SPACE_DERIVATIONS
from ..task_space import (
    PARAMETERS_PER_BODY,
    PORT_PIVOT,
    PORT_R,
    PORT_R_DOT,
    TASK_SIZE,
    TaskSpaceModel,
    requires_square,
    requires_task_dofs,
    task_space_model,
    task_space_regressor,
)

if TYPE_CHECKING:
    from ..task import Task

WORLD = "world"
PARAMETER_FRAME = "parameters in each body's joint frame"

DT_MAX = 0.01
"""s: the largest sample time accepted (100 Hz), below the contract's DT_RANGE[1]: the laws of
both sections are continuous-time designs, and the forward-Euler integrals lag the loop by one
sample."""

PORT_X_D = Port("m", "x_d", "Δx = x_d − x, (20), 002", "desired position", frame=WORLD)
PORT_X_D_DOT = Port("m/s", "ẋ_d", "(20), (42), 002", "desired velocity", frame=WORLD)
PORT_X_D_DDOT = Port("m/s^2", "ẍ_d", "(20), (43), 002", "desired acceleration", frame=WORLD)
PORT_F_D = Port("N", "f_d", "Δf = f_d − f, (21), 002", "desired force exerted BY the robot ON "
                "the environment (f_d n presses along the plane's normal n)", frame=WORLD)
PORT_F_MEAS = Port("N", "f", "f = K (x − x_0), (14), 002", "measured contact force exerted BY "
                   "the robot ON the environment at the task point (the paper's f; negate a "
                   "sensor that reads the environment's force on the tool)", frame=WORLD)
PORT_Z = Port("N s", "∫Δf", "z = ∫ Δf dt, (21), 002", "integral of the force error "
              "Delta f = f_d - f_meas (the state)", frame=WORLD)
PORT_Z_NEXT = Port("N s", "∫Δf", "z_next = z + Δt Δf", "the state at the next sample",
                   frame=WORLD)
PORT_DT = Port("s", "Δt", "z_next = z + Δt ż", f"sample time, {DT_RANGE[0]!r} <= dt <= "
               f"{DT_MAX!r}", checks=("range",), bounds=(DT_RANGE[0], DT_MAX))
PORT_U = Port("N", "u", "τ = J_Aᵀ u, (4), 002", "task-space driving force", frame=WORLD)
PORT_TAU = Port("N m|N", "τ", "τ = J_Aᵀ u (4), + (1 − J_Aᵀ J̄ᵀ)(g_q − k_N q̇) for m < n",
                "joint torque command")
PORT_DELTA_X = Port("m", "Δx", "Δx = x_d − x", "position error", frame=WORLD)
PORT_DELTA_F = Port("N", "Δf", "Δf = f_d − f = f_d − f_meas", "force error", frame=WORLD)
PORT_K_N = Port("N m s/rad|N s/m", "k_N", "τ_N = (1 − J_Aᵀ J̄ᵀ)(g_q − k_N q̇)", "null-space "
                "joint damping of the self-motion (> 0; redundant arm only)",
                checks=("positive",))


def _scalar_gain(symbol: str, unit: str, equation: str, what: str) -> Port:
    return Port(unit, symbol, equation, f"{what} (> 0)", checks=("positive",))


@dataclass(frozen=True)
class _Common:
    """Inputs and terms shared by the three laws."""

    q: cs.SX
    q_dot: cs.SX
    x_d: cs.SX
    x_d_dot: cs.SX
    x_d_ddot: cs.SX
    f_d: cs.SX
    f_meas: cs.SX
    z: cs.SX
    dt: cs.SX
    ts: TaskSpaceModel
    sym: SymbolicRobot

    @property
    def delta_x(self) -> cs.SX:
        return self.x_d - self.ts.x

    @property
    def delta_x_dot(self) -> cs.SX:
        return self.x_d_dot - self.ts.x_dot

    @property
    def delta_f(self) -> cs.SX:
        return self.f_d - self.f_meas

    @property
    def f(self) -> cs.SX:
        """The paper's f (by the robot on the environment)."""
        return self.f_meas


def _common(sig: Signature, task: Task, state_size: int) -> _Common:
    robot = task.robot
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    x_d = sig.input("x_d", TASK_SIZE, PORT_X_D)
    x_d_dot = sig.input("x_d_dot", TASK_SIZE, PORT_X_D_DOT)
    x_d_ddot = sig.input("x_d_ddot", TASK_SIZE, PORT_X_D_DDOT)
    f_d = sig.input("f_d", TASK_SIZE, PORT_F_D)
    f_meas = sig.input("f_meas", TASK_SIZE, PORT_F_MEAS)
    z_port = PORT_Z if state_size == TASK_SIZE else Port(
        "N s; then per parameter of pi", "(∫Δf, π̂)", "(21), (41), 002", "state: integral of "
        "the force error (3), then the parameter estimate pi_hat (10 per body)",
        frame=WORLD + ", then " + PARAMETER_FRAME)
    z = sig.input("z", state_size, z_port)
    dt = sig.input("dt", 1, PORT_DT)
    sym = SymbolicRobot(robot, q)
    return _Common(q, q_dot, x_d, x_d_dot, x_d_ddot, f_d, f_meas, z, dt,
                   task_space_model(sym, q_dot), sym)


def _torque(sig: Signature, task: Task, c: _Common, u: cs.SX) -> cs.SX:
    """τ = J_Aᵀ u, plus (1 − J_Aᵀ J̄ᵀ)(g_q − k_N q̇) for a redundant arm (input ``k_N``);
    declared as the torque command, and returned (the law's τ, gravity included)."""
    tau = cs.mtimes(c.ts.J_A.T, u)
    if c.ts.redundant:
        k_N = sig.input("k_N", 1, PORT_K_N)
        tau = tau + c.ts.null_space_torque(c.ts.g_q - k_N * c.q_dot)
    torque_command(sig, task, c.q, c.q_dot, tau, PORT_TAU)
    return tau


def build_parallel_inverse_dynamics(task: Task) -> Derived:
    """parallel_inverse_dynamics(q, q_dot, x_d, x_d_dot, x_d_ddot, f_d, f_meas, z, dt, m_d, k_P,
    k_D, k_F, k_I[, k_N]) -> (tau, tau_unsaturated, tau_safe, u, a, delta_x, delta_f, z_next,
    gain_margin, pivot_ratio): (17), (19)–(21), module docstring."""
    sig = Signature("parallel_inverse_dynamics")
    c = _common(sig, task, TASK_SIZE)
    m_d = sig.input("m_d", 1, _scalar_gain("m_d", "kg", "(20)-(21), 002", "desired mass"))
    k_P = sig.input("k_P", 1, _scalar_gain("k_P", "N/m", "(20), 002", "position gain"))
    k_D = sig.input("k_D", 1, _scalar_gain("k_D", "N s/m", "(20), 002", "velocity gain"))
    k_F = sig.input("k_F", 1, _scalar_gain("k_F", "1", "(21), 002", "proportional force gain"))
    k_I = sig.input("k_I", 1, _scalar_gain("k_I", "1/s", "(21), 002", "integral force gain"))
    a_x = c.x_d_ddot + (k_D * c.delta_x_dot + k_P * c.delta_x) / m_d
    a_f = (k_F * c.delta_f + k_I * c.z) / m_d
    a = a_x + a_f
    ts = c.ts
    u = cs.mtimes(ts.B, a) + cs.mtimes(ts.C, ts.x_dot) + ts.mu_N + ts.g + c.f
    _torque(sig, task, c, u)
    sig.output("u", u, PORT_U)
    sig.output("a", a, Port("m/s^2", "a = a_x + a_f", "ẍ = a, (18)-(21), 002",
                            "commanded resolved acceleration", frame=WORLD))
    sig.output("delta_x", c.delta_x, PORT_DELTA_X)
    sig.output("delta_f", c.delta_f, PORT_DELTA_F)
    # anti-windup: the integral's own torque J_Aᵀ B k_I z / m_d within the effort limits
    sig.output("z_next", integral_hold(task, c.z, c.z + c.dt * c.delta_f,
                                       cs.mtimes(ts.J_A.T, ts.B) * (k_I / m_d)), PORT_Z_NEXT)
    sig.output("gain_margin", k_D * k_F / (m_d * k_I) - 1,
               Port("1", "k_D k_F / (m_d k_I) − 1", "Routh-Hurwitz of (27) for every k > 0",
                    "k_D k_F/(m_d k_I) - 1, > 0 inside: (27) Hurwitz for every stiffness k "
                    "(necessary and sufficient for all k > 0); <= 0 -> STATUS_INVALID_INPUT",
                    checks=("condition",)))
    sig.output("pivot_ratio", ts.pivot_ratio, PORT_PIVOT)
    return sig.function()


@dataclass(frozen=True)
class _Reference:
    r: cs.SX
    r_dot: cs.SX
    e: cs.SX
    k_D: cs.SX


def _passivity_reference(sig: Signature, c: _Common) -> _Reference:
    """(42)–(43) in the convention Δ = desired − actual: r = ẋ_d + λ₁ Δx + λ₂ ∫Δf,
    ṙ = ẍ_d + λ₁ Δẋ + λ₂ Δf; e = ẋ − r (30)."""
    k_D = sig.input("k_D", 1, _scalar_gain("k_D", "N s/m", "(28), 002", "damping gain"))
    lambda_1 = sig.input("lambda_1", 1, _scalar_gain("λ₁", "1/s", "k_x(s) = λ₁, (42), 002",
                                                     "position compensator gain"))
    lambda_2 = sig.input("lambda_2", 1, _scalar_gain("λ₂", "m/(N s)", "k_f(s) = λ₂, (42), 002",
                                                     "force compensator gain"))
    z_f = c.z[:TASK_SIZE]
    r = c.x_d_dot + lambda_1 * c.delta_x + lambda_2 * z_f
    r_dot = c.x_d_ddot + lambda_1 * c.delta_x_dot + lambda_2 * c.delta_f
    return _Reference(r, r_dot, c.ts.x_dot - r, k_D)


PORT_PIVOT_PASSIVITY = replace(PORT_PIVOT, exponent=TWICE_INVERTED)
"""The passivity laws' pivot ratio: their torque grows like 1/ratio on the 3-joint UR5 and the
7-joint Panda alike (r's J_A^-1 and its derivative, (42)), NEAR_SINGULAR below 1e-3."""


def _passivity_outputs(sig: Signature, c: _Common, u: cs.SX, ref: _Reference,
                       z_next: cs.SX, pivot: cs.SX) -> None:
    sig.output("u", u, PORT_U)
    sig.output("r", ref.r, PORT_R)
    sig.output("r_dot", ref.r_dot, PORT_R_DOT)
    sig.output("e", ref.e, Port("m/s", "e = ẋ − r", "(30), (33), 002", "passivity error",
                                frame=WORLD))
    sig.output("delta_x", c.delta_x, PORT_DELTA_X)
    sig.output("delta_f", c.delta_f, PORT_DELTA_F)
    sig.output("z_next", z_next, PORT_Z_NEXT if z_next.numel() == TASK_SIZE else Port(
        "N s; then per parameter of pi", "(∫Δf, π̂)", "z_next = z + Δt ż, (41), 002",
        "the state at the next sample", frame=WORLD + ", then " + PARAMETER_FRAME))
    sig.output("pivot_ratio", pivot, PORT_PIVOT_PASSIVITY)


def build_parallel_passivity(task: Task) -> Derived:
    """parallel_passivity(q, q_dot, x_d, x_d_dot, x_d_ddot, f_d, f_meas, z, dt, k_D, lambda_1,
    lambda_2[, k_N]) -> (tau, tau_unsaturated, tau_safe, u, r, r_dot, e, delta_x, delta_f,
    z_next, pivot_ratio): (28) with (42)–(43), module docstring; z_next holds ∫Δf on a tick
    whose torque exceeds an effort limit (``saturation_hold``, anti-windup)."""
    sig = Signature("parallel_passivity")
    c = _common(sig, task, TASK_SIZE)
    ref = _passivity_reference(sig, c)
    ts = c.ts
    u = (cs.mtimes(ts.B, ref.r_dot) + cs.mtimes(ts.C, ref.r) + ts.mu_N + ts.g
         - ref.k_D * ref.e + c.f)
    tau = _torque(sig, task, c, u)
    # anti-windup: int(Delta f) held on a clipped tick (docs/safety.md)
    _passivity_outputs(sig, c, u, ref, saturation_hold(task, tau, c.z, c.z + c.dt * c.delta_f),
                       ts.pivot_ratio)
    return sig.function()


def build_parallel_passivity_adaptive(task: Task) -> Derived:
    """parallel_passivity_adaptive(q, q_dot, x_d, x_d_dot, x_d_ddot, f_d, f_meas, z, dt, k_D,
    lambda_1, lambda_2, Gamma) -> (tau, tau_unsaturated, tau_safe, u, r, r_dot, e, delta_x,
    delta_f, z_next, pi_hat_dot, pivot_ratio): (29) with (41)–(43), m = n; z = (∫Δf, π̂).
    pi_hat_dot is the law's rate; z_next holds π̂ on a tick whose pivot ratio is below
    NEAR_SINGULAR_THRESHOLD or whose torque exceeds an effort limit (``adaptation_gate``), and
    ∫Δf on the latter (``saturation_hold``, anti-windup)."""
    p = PARAMETERS_PER_BODY * task.robot.nv
    sig = Signature("parallel_passivity_adaptive")
    c = _common(sig, task, TASK_SIZE + p)
    ref = _passivity_reference(sig, c)
    Gamma = sig.input("Gamma", p, p, Port("entry (i, j): s / (unit of pi_i unit of pi_j) "
                                          "times N m/s", "Γ", "(41), 002", "adaptation "
                                          "metric, symmetric positive definite (p x p)",
                                          frame=PARAMETER_FRAME, checks=("spd",)))
    Y, pivot = task_space_regressor(c.sym, c.q_dot, ref.r, ref.r_dot)
    pi_hat = c.z[TASK_SIZE:]
    u = cs.mtimes(Y, pi_hat) - ref.k_D * ref.e + c.f
    pi_hat_dot = -Cholesky(Gamma).solve(cs.mtimes(Y.T, ref.e))
    tau = _torque(sig, task, c, u)
    pivot = min_ratio(c.ts.pivot_ratio, pivot)
    # π̂ held near a singularity and on saturation (Y ∝ 1/ratio there; docs/safety.md)
    z_dot = cs.vertcat(c.delta_f, adaptation_gate(
        task, tau, pivot, near_singular_threshold(PORT_PIVOT_PASSIVITY.exponent)) * pi_hat_dot)
    z_f = c.z[:TASK_SIZE]  # int(Delta f) held on a clipped tick (anti-windup, docs/safety.md)
    z_next = cs.vertcat(saturation_hold(task, tau, z_f, z_f + c.dt * c.delta_f),
                        c.z[TASK_SIZE:] + c.dt * z_dot[TASK_SIZE:])
    _passivity_outputs(sig, c, u, ref, z_next, pivot)
    sig.output("pi_hat_dot", pi_hat_dot, Port("per parameter of pi, per s", "π̂̇",
                                              "π̂̇ = −Γ⁻¹ Yᵀ e, (41), 002",
                                              "adaptation rate of the parameter estimate",
                                              frame=PARAMETER_FRAME))
    return sig.function()


DERIVATIONS = TASK_SPACE_DERIVATIONS + (
    Derivation("parallel_inverse_dynamics", build_parallel_inverse_dynamics, __name__,
               requires_task_dofs("parallel_inverse_dynamics")),
    Derivation("parallel_passivity", build_parallel_passivity, __name__,
               requires_task_dofs("parallel_passivity")),
    Derivation("parallel_passivity_adaptive", build_parallel_passivity_adaptive, __name__,
               requires_square("parallel_passivity_adaptive")),
)
