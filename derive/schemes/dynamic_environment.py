"""Paper 003 (De Luca–Manes): hybrid force/position control with a dynamic environment.

The operational frame's pose is tied to the environment coordinates s = (s_D, s_K) by
k(q) = Γ(s) (9) (derive/environment.py). The wrench F (6, LWA at the frame, linear first) is
the one the robot applies to the environment: B q̈ + n = u − Jᵀ F (8a),
B_E s̈_D + n_E = T_Dᵀ F (8b), F = Y_A λ_A + Y_R λ_R (6b). Generated functions:

- ``environment``             Γ(s), T (5), Ṫṡ, Y = [Y_A Y_R] (7), B_E, n_E;
- ``coupled_dynamics``        Q, m (10a, A4–A5), Q̂, m̂ (11a, A7–A8) and the motion under a
                              torque u: λ_A, λ_R, s̈_K from (10a), s̈_D from (10b);
- ``filter_measures``         ṡ_m, λ_m by the weighted pseudo-inverses (17) and the two
                              model-adherence residuals;
- ``environment_coordinates`` s_m from the robot's pose by a fixed-iteration Gauss–Newton
                              fit of (18)–(19) with wrapped angles;
- ``force_control``           law (20) with the references (24)–(25): outputs λ_A, λ_R, s_K;
                              an outer integral on λ_A (z_A, K_IA; K_IA = 0: (20) as printed);
- ``motion_control``          law (22) with the references (24), (26): outputs s_D, λ_R, s_K.

Both laws use the right inverse (J B⁻¹)* = Jᵀ Λ_0, Λ_0 = (J B⁻¹ Jᵀ)⁻¹ (dynamically
consistent), and add a null-space torque (1 − Jᵀ J̄ᵀ) τ_0 for a redundant arm, which leaves
J B⁻¹ u, hence (21) and (23), unchanged. Every solve is a Cholesky factorisation whose
smallest relative pivot is the output ``pivot_ratio`` (status SINGULAR below the threshold):
M, J M⁻¹ Jᵀ, Tᵀ T, B_E, the Y_A rule's T_K^T W T_K and T_D'ᵀ W T_D', and
K_Y = Yᵀ (Φ_e + J M⁻¹ Jᵀ) Y, which is singular exactly when Y or Jᵀ Y_R loses rank (A5).

Ports that would have no entries (λ_A and s_D for d = 0, s_K for k = 0, λ_R for e = 6) are
not declared: C has no zero-length arrays.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import casadi as cs
import numpy as np
import sympy as sp

from hybridgen.runtime.core.contract import DT_RANGE

from ..environment import POSE_SIZE, EnvironmentSpec
from ..errors import TaskError
from ..linalg import Cholesky, householder_complement, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    LWA,
    PORT_Q,
    PORT_Q_DOT,
    OperationalSpace,
    SymbolicRobot,
    integral_hold,
    inverted_twice_exponent,
    operational_space,
    requires_operational_space,
    rpy_from_rotation,
    torque_command,
    wrap_angles,
    wrap_margin,
)
from ..surfaces import matrix_to_casadi
from .constraint_surface import checked_residual

if TYPE_CHECKING:
    from ..task import Task

GAUSS_NEWTON_ITERATIONS = 10
GAUSS_NEWTON_TOLERANCE = 1e-10
"""Largest |Δs| entry (m or rad) of the last Gauss–Newton step for ``converged`` = 1."""
FLOAT_EPSILON = 2.0 ** -23
"""FLT_EPSILON: the spacing of floats at 1."""
STEP_ROUNDINGS = 16
"""Roundings of float's epsilon allowed in the last step (``step_tolerance_single``)."""
DOMAIN_SAMPLES = 9
"""Points per coordinate of the domain grid on which the fit's scale is taken."""


def law_pivot_port(port: Port, task: Task) -> Port:
    """``port`` with the exponent of 003's laws (20)-(23): they invert J twice (the measured
    acceleration's J^-1 and Lambda), ``inverted_twice_exponent``."""
    return replace(port, exponent=inverted_twice_exponent(task))


def step_tolerance_single(spec: EnvironmentSpec) -> float:
    """GAUSS_NEWTON_TOLERANCE of the float build (-DHYBRIDGEN_SINGLE_PRECISION; m or rad, as s):
    STEP_ROUNDINGS · FLT_EPSILON · max over the domain grid of (|s|_inf + |Γ(s)|_inf /
    σ_min(Γ_s(s))). A converged float fit still steps by the rounding of its iterate (|s| ·
    eps) and of δ = p_m − Γ(s) (|Γ| · eps) mapped through the least-squares solve (1 / σ_min
    of the pose Jacobian Γ_s, A = I), which float's 1.2e-7 puts far above 1e-10: every float
    003 fit returned NOT_CONVERGED. ur5_crank: |s| ≤ 7 rad, |Γ| ≤ 2.6, σ_min = ρ = 0.12 m."""
    fixed = dict(zip(spec.params, spec.defaults, strict=True))
    Gamma = spec.Gamma.subs(fixed)
    pose = sp.lambdify([spec.s], Gamma, "numpy")
    jacobian = sp.lambdify([spec.s], Gamma.jacobian(sp.Matrix(spec.s)), "numpy")
    axes = [np.linspace(low, high, DOMAIN_SAMPLES) for low, high in spec.domain]
    scale = 0.0
    for point in itertools.product(*axes):
        s = np.array(point, dtype=float)
        sigma = np.linalg.svd(np.asarray(jacobian(s), dtype=float), compute_uv=False)[-1]
        size = np.max(np.abs(np.asarray(pose(s), dtype=float)))
        scale = max(scale, float(np.max(np.abs(s)) + size / sigma))
    return float(f"{STEP_ROUNDINGS * FLOAT_EPSILON * scale:.2g}")


POSE_ANGLES = (False,) * 3 + (True,) * 3
"""The angle rows of a pose [position; roll-pitch-yaw]. The Gauss-Newton fit of (18)-(19)
wraps them in each step's δ = p_m - Γ(s), and its pivot_ratio is 0 where one is within
ROTATION_ERROR_MARGIN of pi (``wrap_margin``, as 000's tick_000_pd and 001's e_r): there the
step turns around (ur5_crank: a guess of the handle's yaw psi = s_K pi -+ 0.05 off converged
to psi or psi + 2 pi, and the laws' e_K = s_K,des - s_K jumped by 2 pi), so the call is
SINGULAR."""


def environment_spec(task: Task) -> EnvironmentSpec:
    if task.environment is None:
        raise ValueError(f"task '{task.name}' has no [environment] table")
    return task.environment


def requires_environment(fn: str, dynamic: bool = False, robot: bool = True
                         ) -> Callable[[Task], None]:
    """The precondition of ``fn``: an [environment] table (with d >= 1 where ``dynamic``), and
    for the functions with the robot's dynamics an arm with nv >= 6, so that J M⁻¹ Jᵀ can be
    positive definite (J of full row rank 6)."""
    def requires(task: Task) -> None:
        if task.environment is None:
            raise TaskError(f"{task.functions_field}: '{fn}' needs an [environment] table")
        if dynamic and task.environment.d == 0:
            raise TaskError(f"{task.functions_field}: '{fn}' controls s_D and needs dynamic "
                            "coordinates (environment.dynamic); with d = 0 use force_control")
        if robot:
            requires_operational_space(task, fn)
    return requires


# --- ports ----------------------------------------------------------------------------------------

_ENV = "environment coordinates s = (s_D, s_K)"
_PER_S = "per coordinate: m{0} for a length, rad{0} for an angle"
_PER_LAMBDA = ("per column of Y: N for a force, N m for a moment (lambda_A: N per m of s_D, "
               "N m per rad)")
_ON_Y = "coordinates on the columns of Y = [Y_A Y_R]"
_F = "N, N m"


def _s_port(symbol: str, equation: str, description: str, rate: str = "", frame: str = _ENV
            ) -> Port:
    return Port(_PER_S.format(rate), symbol, equation, description, frame=frame)


PORT_S = _s_port("s", "p = Γ(s), (4), 003", "environment coordinates (e): s_D, then s_K")
PORT_S_DOT = _s_port("ṡ", "v = T ṡ, (5), 003", "environment coordinate rates (e)", "/s")
PORT_S_GUESS = _s_port("s₀", "(18)-(19), 003", "initial guess of the Gauss-Newton fit (e.g. "
                       "the previous tick's s)")
PORT_U = Port("N m|N", "u", "B q̈ + n = u − Jᵀ F, (8a), 003", "joint torque applied")
PORT_F_M = Port(_F, "F_m", "F = Y λ, (6b), 003", "measured wrench applied by the robot to the "
                "environment", frame=LWA)
PORT_V_M = Port("m/s, rad/s", "v_m", "v = T ṡ, (5), 003", "measured frame twist [v; w]",
                frame=LWA)
PORT_W = Port("1, m^2", "W", "(16), 003", "velocity metric (SPD; forces are weighted by "
              "W^-1), e.g. W_alpha = diag(1, 1, 1, a^2, a^2, a^2) (15)", frame=LWA,
              checks=("spd",))
PORT_LAMBDA = Port(_PER_LAMBDA, "λ", "F = Y λ, (6b), 003", "contact force parameters "
                   "(6 - k): lambda_A, then lambda_R", frame=_ON_Y)
PORT_LAMBDA_M = Port(_PER_LAMBDA, "λ_m", "(17), 003", "filtered measured force parameters "
                     "(6 - k), from filter_measures", frame=_ON_Y)
PORT_ENV_PARAMS = Port("per parameter (the task's environment.runtime)", "", "B_E, n_E, (8b), "
                       "003", "environment parameters given at run time, in the order of "
                       "environment.runtime; each > 0 (inertias, dampings, stiffnesses of a "
                       "passive environment)", checks=("positive",))
PORT_TAU_0 = Port("N m|N", "τ_0", "u = Jᵀ f + (1 − Jᵀ J̄ᵀ) τ_0", "null-space torque (acts only "
                  "for nv > 6)")
PORT_TAU = Port("N m|N", "u", "(20)/(22), 003", "joint torque command")
PORT_PIVOT_RATIO = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots d_k = L_kk^2 "
                        "of the factorized matrices", "smallest relative Cholesky pivot (M, "
                        "J M^-1 J^T, T^T T, B_E, Y_A rule, K_Y); below the threshold the call "
                        "returns STATUS_SINGULAR", checks=("pivot",))


PORT_A_K_REF = _s_port("a_K,ref", "(24), 003", "commanded s_K acceleration", "/s^2",
                       frame="s_K")
PORT_LAMBDA_R_REF = Port("per column of Y_R: N or N m", "λ_R,ref", "(24), 003",
                         "commanded lambda_R", frame="columns of Y_R")
PORT_E_K = _s_port("e_K", "(24), 003", "s_K_des - s_K", frame="s_K")


def _gain(symbol: str, equation: str, what: str, force: bool = False) -> Port:
    if force:
        return Port("1", symbol, equation, f"{what} force gain: symmetric, 1 + K positive "
                    "definite ((1 + K) e = 0 forces e = 0); |eig| < 1 if the measurement is "
                    "one sample late", checks=("identity_plus_spd",))
    unit = "1/s^2" if "P" in symbol else "1/s"
    return Port(unit, symbol, equation, f"{what} gain, symmetric positive definite",
                checks=("spd",))


# --- environment terms ----------------------------------------------------------------------------


@dataclass(frozen=True)
class EnvironmentTerms:
    """Γ (6), T (6 x e), Ṫṡ (6), Y_A (6 x d), Y_R (6 x (6 - e)), B_E (d x d), n_E (d) at the
    (possibly numeric) s, ṡ; ``pivot_ratio``: of Tᵀ T and the Y_A rule (the geometry; B_E's
    own is taken where B_E is factorised: ``environment``, ``CoupledModel.B_E_chol``)."""

    spec: EnvironmentSpec
    Gamma: cs.SX
    T: cs.SX
    T_dot_s_dot: cs.SX
    Y_A: cs.SX
    Y_R: cs.SX
    B_E: cs.SX
    n_E: cs.SX
    pivot_ratio: cs.SX

    @property
    def T_D(self) -> cs.SX:
        return self.T[:, :self.spec.d]

    @property
    def T_K(self) -> cs.SX:
        return self.T[:, self.spec.d:]

    @property
    def Y(self) -> cs.SX:
        return cs.horzcat(self.Y_A, self.Y_R)

    def TdYA_inverse_times(self, x: cs.SX) -> tuple[cs.SX, cs.SX]:
        """((T_Dᵀ Y_A)⁻¹ x, pivot): 1 x for the default rule (T_Dᵀ Y_A = 1), a normal-equation
        Cholesky solve for a given Y_A."""
        if self.spec.Y_A is None:
            return x, cs.SX(1)
        X = cs.mtimes(self.T_D.T, self.Y_A)
        K = Cholesky(cs.mtimes(X.T, X))
        return K.solve(cs.mtimes(X.T, x)), K.pivot_ratio


def environment_terms(spec: EnvironmentSpec, s: cs.SX, s_dot: cs.SX, params: cs.SX | None
                      ) -> EnvironmentTerms:
    """The terms of (5)–(8b) at s, ṡ (and the runtime parameters), from one casadi.Function so
    that common subexpressions are shared."""
    d, e = spec.d, spec.e
    ss, sds = cs.SX.sym("s", e), cs.SX.sym("s_dot", e)
    ps = cs.SX.sym("p", len(spec.params))
    symbols = (*spec.s, *spec.s_D_dot, *spec.params)
    values = cs.vertcat(ss, sds[:d], ps)
    Gamma = matrix_to_casadi(spec.Gamma, symbols, values)
    T = matrix_to_casadi(spec.T, symbols, values)
    T_dot_s_dot = cs.jtimes(cs.mtimes(T, sds), ss, sds)
    pivots = [Cholesky(cs.mtimes(T.T, T)).pivot_ratio]
    if spec.Y_R is not None:
        Y_R = matrix_to_casadi(spec.Y_R, symbols, values)
    else:
        Y_R = householder_complement(T)
    T_D, T_K = T[:, :d], T[:, d:]
    if spec.Y_A is not None:
        Y_A = matrix_to_casadi(spec.Y_A, symbols, values)
    elif d:
        W = cs.diag(cs.DM(spec.W.diagonal()))
        T_Dp = T_D
        if spec.k:
            KK = Cholesky(cs.mtimes(T_K.T, cs.mtimes(W, T_K)))
            T_Dp = T_D - cs.mtimes(T_K, KK.solve(cs.mtimes(T_K.T, cs.mtimes(W, T_D))))
            pivots.append(KK.pivot_ratio)
        KD = Cholesky(cs.mtimes(T_Dp.T, cs.mtimes(W, T_Dp)))
        Y_A = KD.solve(cs.mtimes(W, T_Dp).T).T
        pivots.append(KD.pivot_ratio)
    else:
        Y_A = cs.SX.zeros(POSE_SIZE, 0)
    B_E = matrix_to_casadi(spec.B_E, symbols, values)
    n_E = matrix_to_casadi(spec.n_E, symbols, values)
    f = cs.Function("environment_terms", [ss, sds, ps],
                    [Gamma, T, T_dot_s_dot, Y_A, Y_R, B_E, n_E, min_ratio(*pivots)])
    out = f(s, s_dot, params if params is not None else cs.SX.zeros(0))
    return EnvironmentTerms(spec, *out)


def declare_params(sig: Signature, spec: EnvironmentSpec) -> cs.SX | None:
    if not spec.params:
        return None
    return sig.input("env_params", len(spec.params), PORT_ENV_PARAMS)


# --- the coupled model (8)-(11) -------------------------------------------------------------------


@dataclass(frozen=True)
class CoupledModel:
    """Q, m (10a) and Q̂, m̂ (11a) with the pieces the laws reuse: Λ⁻¹ = J B⁻¹ Jᵀ (``osp``),
    Φ_e = T_D B_E⁻¹ T_Dᵀ, and the Cholesky factor of K_Y = Yᵀ (Φ_e + Λ⁻¹) Y."""

    env: EnvironmentTerms
    osp: OperationalSpace
    Phi_e: cs.SX
    m: cs.SX
    Q: cs.SX
    m_hat: cs.SX
    Q_hat: cs.SX
    K_Y: Cholesky
    B_E_chol: Cholesky | None  # None for d = 0
    pivot_ratio: cs.SX

    def environment_acceleration(self, lambda_A: cs.SX) -> cs.SX:
        """s̈_D = B_E⁻¹ (T_Dᵀ Y_A λ_A − n_E), (10b)."""
        env = self.env
        assert self.B_E_chol is not None
        return self.B_E_chol.solve(cs.mtimes(cs.mtimes(env.T_D.T, env.Y_A), lambda_A) - env.n_E)

    def Q_times(self, lambda_A: cs.SX, lambda_R: cs.SX, s_ddot_K: cs.SX) -> cs.SX:
        """Q [λ_A; λ_R; s̈_K] without forming Q's columns twice."""
        env = self.env
        return (cs.mtimes(self.Phi_e + self.osp.Lambda_inv, cs.mtimes(env.Y_A, lambda_A))
                + cs.mtimes(self.osp.Lambda_inv, cs.mtimes(env.Y_R, lambda_R))
                + cs.mtimes(env.T_K, s_ddot_K))


def coupled_model(task: Task, q: cs.SX, q_dot: cs.SX, env: EnvironmentTerms,
                  sym: SymbolicRobot | None = None) -> CoupledModel:
    """(A4), (A5), (A7), (A8) as re-derived from (8)–(9) (docs/errata.md):

        m = J̇q̇ − Ṫṡ − J B⁻¹ n + T_D B_E⁻¹ n_E,   Q = [(Φ_e + Λ⁻¹) Y_A, Λ⁻¹ Y_R, T_K],
        m̂ = J̇q̇ − Ṫṡ − J B⁻¹ n − Λ⁻¹ Y_A (T_Dᵀ Y_A)⁻¹ n_E,
        Q̂ = [T_D + Λ⁻¹ Y_A (T_Dᵀ Y_A)⁻¹ B_E, Λ⁻¹ Y_R, T_K],

    with J B⁻¹ n − J̇q̇ = ``osp.bias`` and Λ⁻¹ = J B⁻¹ Jᵀ; ``sym``: the robot model at q when a
    fused tick shares it (default: a new one)."""
    osp = operational_space(sym or SymbolicRobot(task.robot, q), q_dot)
    Linv = osp.Lambda_inv
    d = env.spec.d
    pivots = [osp.pivot_ratio, env.pivot_ratio]
    BE = None
    if d:
        BE = Cholesky(env.B_E)
        pivots.append(BE.pivot_ratio)
        Phi_e = cs.mtimes(env.T_D, BE.solve(env.T_D.T))
        m = cs.mtimes(env.T_D, BE.solve(env.n_E)) - env.T_dot_s_dot - osp.bias
        G, p = env.TdYA_inverse_times(cs.horzcat(env.B_E, env.n_E))
        pivots.append(p)
        LYA = cs.mtimes(Linv, env.Y_A)
        m_hat = -env.T_dot_s_dot - osp.bias - cs.mtimes(LYA, G[:, d])
        Q_hat_D = env.T_D + cs.mtimes(LYA, G[:, :d])
    else:
        Phi_e = cs.SX.zeros(POSE_SIZE, POSE_SIZE)
        m = m_hat = -env.T_dot_s_dot - osp.bias
        Q_hat_D = cs.SX.zeros(POSE_SIZE, 0)
    LYR = cs.mtimes(Linv, env.Y_R)
    Q = cs.horzcat(cs.mtimes(Phi_e + Linv, env.Y_A), LYR, env.T_K)
    Q_hat = cs.horzcat(Q_hat_D, LYR, env.T_K)
    K_Y = Cholesky(cs.mtimes(env.Y.T, cs.mtimes(Phi_e + Linv, env.Y)))
    pivots.append(K_Y.pivot_ratio)
    return CoupledModel(env, osp, Phi_e, m, Q, m_hat, Q_hat, K_Y, BE, min_ratio(*pivots))


def _split(spec: EnvironmentSpec, x: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(x_A, x_R) of a (6 - k)-vector on the columns of Y = [Y_A Y_R]."""
    return x[:spec.d], x[spec.d:]


# --- builders -------------------------------------------------------------------------------------


def build_environment(task: Task) -> Derived:
    """environment(s, s_dot[, env_params]) -> (p, T, T_dot_s_dot, Y[, B_E, n_E], pivot_ratio):
    Eqs. (4)–(7) and the environment's own model (8b)."""
    spec = environment_spec(task)
    sig = Signature("environment")
    s = sig.input("s", spec.e, PORT_S)
    s_dot = sig.input("s_dot", spec.e, PORT_S_DOT)
    params = declare_params(sig, spec)
    env = environment_terms(spec, s, s_dot, params)
    sig.output("p", env.Gamma, Port("m, rad", "p = Γ(s)", "(4), 003", "frame pose: position, "
                                    "roll-pitch-yaw", frame="world position and roll-pitch-yaw "
                                    "angles"))
    sig.output("T", env.T, Port("entry (i, j): m or 1 (rows v, w) per unit of s_j", "T",
                                "v = T ṡ, T = G ∂Γ/∂s, (5), 003", "twist Jacobian [T_D T_K] "
                                "(6 x e)", frame="rows: " + LWA + "; columns: " + _ENV))
    sig.output("T_dot_s_dot", env.T_dot_s_dot, Port("m/s^2, rad/s^2", "Ṫṡ", "v̇ = T s̈ + Ṫṡ, "
                                                    "(A3), 003", "velocity-product term of the "
                                                    "frame acceleration", frame=LWA))
    sig.output("Y", env.Y, Port("1 or m (rows f, n) per unit of lambda_j", "Y = [Y_A Y_R]",
                                "(7), 003", "force parameterisation: T^T Y_R = 0, Y^T T_K = 0, "
                                "T_D^T Y_A nonsingular (6 x (6 - k))",
                                frame="rows: " + LWA + "; columns: " + _ON_Y))
    pivot = env.pivot_ratio
    if spec.d:
        pivot = min_ratio(pivot, Cholesky(env.B_E).pivot_ratio)
        sig.output("B_E", env.B_E, Port("kg|kg m^2 per coordinate pair", "B_E(s_D)", "(8b), 003",
                                        "environment inertia (d x d)", frame="s_D"))
        sig.output("n_E", env.n_E, Port("N|N m per coordinate", "n_E(s_D, ṡ_D)", "(8b), 003",
                                        "environment bias forces (d)", frame="s_D"))
    sig.output("pivot_ratio", pivot, PORT_PIVOT_RATIO)
    return sig.function()


def build_coupled_dynamics(task: Task) -> Derived:
    """coupled_dynamics(q, q_dot, s, s_dot, u[, env_params]) -> (Q, m, Q_hat, m_hat[, lambda_A],
    [lambda_R,] [s_ddot_K,] [s_ddot_D,] pivot_ratio): (10)–(11) and the coupled system's
    response to u.

    λ = K_Y⁻¹ Yᵀ (m + J B⁻¹ u) (Yᵀ annihilates T_K and Yᵀ Q's force columns = K_Y), then
    s̈_K = (T_Kᵀ T_K)⁻¹ T_Kᵀ (m + J B⁻¹ u − (Φ_e + Λ⁻¹) Y λ) (10a) and
    s̈_D = B_E⁻¹ (T_Dᵀ Y_A λ_A − n_E) (10b); (11a) holds for the same solution (tests)."""
    spec = environment_spec(task)
    robot = task.robot
    sig = Signature("coupled_dynamics")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    s = sig.input("s", spec.e, PORT_S)
    s_dot = sig.input("s_dot", spec.e, PORT_S_DOT)
    u = sig.input("u", robot.nv, PORT_U)
    params = declare_params(sig, spec)
    env = environment_terms(spec, s, s_dot, params)
    cm = coupled_model(task, q, q_dot, env)
    rhs = cm.m + cm.osp.J_Minv(u)
    lam = cm.K_Y.solve(cs.mtimes(env.Y.T, rhs))
    lambda_A, lambda_R = _split(spec, lam)
    pivots = [cm.pivot_ratio]
    _mixed = "rows: " + LWA
    sig.output("Q", cm.Q, Port("mixed (per column: lambda_A, lambda_R, s_ddot_K)", "Q",
                               "(10a), (A5), 003", "[(Phi_e + J B^-1 J^T) Y_A, J B^-1 J^T Y_R, "
                               "T_K] (6 x 6)", frame=_mixed))
    sig.output("m", cm.m, Port("m/s^2, rad/s^2", "m", "(10a), (A4), 003", "J_dot q_dot - T_dot "
                               "s_dot - J B^-1 n + T_D B_E^-1 n_E", frame=LWA))
    sig.output("Q_hat", cm.Q_hat, Port("mixed (per column: s_ddot_D, lambda_R, s_ddot_K)", "Q̂",
                                       "(11a), (A8), 003", "[T_D + J B^-1 J^T Y_A (T_D^T Y_A)^-1 "
                                       "B_E, J B^-1 J^T Y_R, T_K] (6 x 6)", frame=_mixed))
    sig.output("m_hat", cm.m_hat, Port("m/s^2, rad/s^2", "m̂", "(11a), (A7), 003", "J_dot q_dot "
                                       "- T_dot s_dot - J B^-1 n - J B^-1 J^T Y_A (T_D^T Y_A)^-1 "
                                       "n_E", frame=LWA))
    if spec.d:
        sig.output("lambda_A", lambda_A, Port("N per m of s_D, N m per rad", "λ_A", "(10a), "
                                              "003", "active force parameters (d)",
                                              frame="columns of Y_A"))
    if spec.n_reactions:
        sig.output("lambda_R", lambda_R, Port("per column of Y_R: N or N m", "λ_R", "(10a), 003",
                                              "reaction force parameters (6 - e)",
                                              frame="columns of Y_R"))
    if spec.k:
        KK = Cholesky(cs.mtimes(env.T_K.T, env.T_K))
        pivots.append(KK.pivot_ratio)
        rest = rhs - cs.mtimes(cm.Phi_e + cm.osp.Lambda_inv, cs.mtimes(env.Y, lam))
        sig.output("s_ddot_K", KK.solve(cs.mtimes(env.T_K.T, rest)),
                   _s_port("s̈_K", "(10a), 003", "kinematic coordinate accelerations (k)",
                           "/s^2", frame="s_K"))
    if spec.d:
        sig.output("s_ddot_D", cm.environment_acceleration(lambda_A),
                   _s_port("s̈_D", "(10b), 003", "dynamic coordinate accelerations (d)",
                           "/s^2", frame="s_D"))
    sig.output("pivot_ratio", min_ratio(*pivots), PORT_PIVOT_RATIO)
    return sig.function()


@dataclass(frozen=True)
class FilterTerms:
    """The outputs of (17): ṡ_m (e), λ_m (6 - k), the two relative residuals, the pivot ratio
    of Tᵀ W T, W, Yᵀ W⁻¹ Y and the environment's geometry."""

    s_dot: cs.SX
    lam: cs.SX
    residual_v: cs.SX
    residual_F: cs.SX
    pivot_ratio: cs.SX


def filter_stage(spec: EnvironmentSpec, s: cs.SX, v_m: cs.SX, F_m: cs.SX, W: cs.SX
                 ) -> FilterTerms:
    """(13)–(17) at s: ṡ_m = (Tᵀ W T)⁻¹ Tᵀ W v_m, λ_m = (Yᵀ W⁻¹ Y)⁻¹ Yᵀ W⁻¹ F_m and the
    relative residuals (``build_filter_measures``)."""
    params = cs.SX.zeros(len(spec.params))  # Y does not depend on B_E, n_E
    env = environment_terms(spec, s, cs.SX.zeros(spec.e), params)
    T, Y = env.T, env.Y
    WT = cs.mtimes(W, T)
    KT = Cholesky(cs.mtimes(T.T, WT))
    s_dot = KT.solve(cs.mtimes(WT.T, v_m))
    Wc = Cholesky(W)
    WiY = Wc.solve(Y)
    KY = Cholesky(cs.mtimes(Y.T, WiY))
    lam = KY.solve(cs.mtimes(WiY.T, F_m))

    def relative(r: cs.SX, x: cs.SX, weighted: Callable[[cs.SX], cs.SX]) -> cs.SX:
        return cs.sqrt(weighted(r)) / cs.fmax(cs.sqrt(weighted(x)), 1e-300)

    rv, rF = v_m - cs.mtimes(T, s_dot), F_m - cs.mtimes(Y, lam)
    return FilterTerms(s_dot, lam, relative(rv, v_m, lambda x: cs.dot(x, cs.mtimes(W, x))),
                       relative(rF, F_m, lambda x: cs.dot(x, Wc.solve(x))),
                       min_ratio(env.pivot_ratio, KT.pivot_ratio, Wc.pivot_ratio,
                                 KY.pivot_ratio))


def filter_outputs(sig: Signature, ft: FilterTerms) -> None:
    """Declare filter_measures' outputs but the pivot ratio: s_dot, lambda, the residuals."""
    sig.output("s_dot", ft.s_dot, _s_port("ṡ_m", "(17), 003", "filtered coordinate rates (e)",
                                          "/s"))
    sig.output("lambda", ft.lam, PORT_LAMBDA_M)
    sig.output("residual_v", ft.residual_v,
               Port("1", "|v_m − T ṡ_m| / |v_m|", "(17), 003", "relative velocity residual "
                    "(W norm): the measured twist outside span T"))
    sig.output("residual_F", ft.residual_F,
               Port("1", "|F_m − Y λ_m| / |F_m|", "(17), 003", "relative force residual "
                    "(W^-1 norm): the measured wrench outside span Y"))


def build_filter_measures(task: Task) -> Derived:
    """filter_measures(s, v_m, F_m, W) -> (s_dot, lambda, residual_v, residual_F, pivot_ratio):
    (13)–(17) with the weighted pseudo-inverses the printed (17) omits,

        ṡ_m = (Tᵀ W T)⁻¹ Tᵀ W v_m,   λ_m = (Yᵀ W⁻¹ Y)⁻¹ Yᵀ W⁻¹ F_m,

    and the relative residuals |v_m − T ṡ_m|_W / |v_m|_W, |F_m − Y λ_m|_W⁻¹ / |F_m|_W⁻¹ (0 for a
    zero measurement). W plays no role when v_m ∈ span T (F_m ∈ span Y)."""
    spec = environment_spec(task)
    sig = Signature("filter_measures")
    s = sig.input("s", spec.e, PORT_S)
    v_m = sig.input("v_m", POSE_SIZE, PORT_V_M)
    F_m = sig.input("F_m", POSE_SIZE, PORT_F_M)
    W = sig.input("W", POSE_SIZE, POSE_SIZE, PORT_W)
    ft = filter_stage(spec, s, v_m, F_m, W)
    filter_outputs(sig, ft)
    sig.output("pivot_ratio", ft.pivot_ratio, PORT_PIVOT_RATIO)
    return sig.function()


PORT_A_FIT = Port("1/m^2, 1/rad^2", "A", "(19), 003", "diagonal weights of the pose error (6, > "
                  "0)", frame="world position and roll-pitch-yaw angles", checks=("positive",))


@dataclass(frozen=True)
class CoordinatesTerms:
    """The outputs of (18)–(19): s_m (e), p_m = k(q) (6), v = J q̇ (6), the residual |δ|₂
    (m, rad: the pose error left at s_m, angle rows wrapped), the count of steps above the
    tolerance, converged (1 or 0), the fit's pivot ratio."""

    s: cs.SX
    p: cs.SX
    v: cs.SX
    residual: cs.SX
    iterations: cs.SX
    converged: cs.SX
    pivot_ratio: cs.SX


def coordinates_inputs(sig: Signature, task: Task, spec: EnvironmentSpec
                       ) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """Declare environment_coordinates' inputs q, q_dot, s_guess, A."""
    robot = task.robot
    return (sig.input("q", robot.nq, PORT_Q), sig.input("q_dot", robot.nv, PORT_Q_DOT),
            sig.input("s_guess", spec.e, PORT_S_GUESS), sig.input("A", POSE_SIZE, PORT_A_FIT))


def coordinates_stage(spec: EnvironmentSpec, sym: SymbolicRobot, q_dot: cs.SX, s_guess: cs.SX,
                      A: cs.SX) -> CoordinatesTerms:
    """(18)–(19) on the robot model ``sym`` at q: GAUSS_NEWTON_ITERATIONS steps from s_guess
    (``build_environment_coordinates``)."""
    oMf = sym.frame_placement()
    p_m = cs.vertcat(oMf.p, rpy_from_rotation(oMf.R))
    v = cs.mtimes(sym.frame_jacobian(), q_dot)
    ss = cs.SX.sym("s", spec.e)
    Gamma = matrix_to_casadi(spec.Gamma, spec.s, ss)
    fit = cs.Function("gamma", [ss], [Gamma, cs.jacobian(Gamma, ss)])

    def error(s: cs.SX) -> tuple[cs.SX, cs.SX]:
        G, G_s = fit(s)
        delta = p_m - G
        return wrap_angles(delta, POSE_ANGLES), G_s

    s, pivots, iterations, step = s_guess, [], cs.SX(0), cs.SX(0)
    for _ in range(GAUSS_NEWTON_ITERATIONS):
        delta, G_s = error(s)
        AG = cs.mtimes(cs.diag(A), G_s)
        K = Cholesky(cs.mtimes(G_s.T, AG))
        ds = K.solve(cs.mtimes(AG.T, delta))
        pivots.append(min_ratio(K.pivot_ratio, wrap_margin(delta, POSE_ANGLES)))  # step at pi
        step = cs.norm_inf(ds)
        iterations += cs.if_else(step > GAUSS_NEWTON_TOLERANCE, 1, 0)
        s = s + ds
    delta, _ = error(s)
    return CoordinatesTerms(s, p_m, v, cs.norm_2(delta), iterations,
                            cs.if_else(step <= GAUSS_NEWTON_TOLERANCE, 1, 0), min_ratio(*pivots))


def coordinates_outputs(sig: Signature, ct: CoordinatesTerms, task: Task) -> None:
    """Declare environment_coordinates' outputs but the pivot ratio; the residual checked
    against the task's residual tolerance (above it OFF_MODEL: the measured pose is off the
    environment's Γ, as 001's surface residual)."""
    sig.output("s", ct.s, _s_port("s_m", "Γ(s_m) = p_m, (18), 003", "fitted environment "
                                  "coordinates (e)"))
    sig.output("p", ct.p, Port("m, rad", "p_m = k(q)", "(1), 003", "measured frame pose: "
                               "position, roll-pitch-yaw", frame="world position and "
                               "roll-pitch-yaw angles"))
    sig.output("v", ct.v, PORT_V_M)
    sig.output("residual", ct.residual, checked_residual(
        Port("m, rad", "|p_m − Γ(s_m)|", "(19), 003", "pose error left at s_m (2-norm over "
             "the rows, angles wrapped): the measured frame's distance from the environment "
             "model; above the tolerance the call returns STATUS_OFF_MODEL",
             frame="norm in world position and roll-pitch-yaw angles"), task))
    sig.output("iterations", ct.iterations,
               Port("1", "", "(19), 003", f"Gauss-Newton steps larger than "
                    f"{GAUSS_NEWTON_TOLERANCE!r} (of {GAUSS_NEWTON_ITERATIONS}; the float "
                    "build's: the manifest's environment.gauss_newton_step_tolerance)"))
    sig.output("converged", ct.converged,
               Port("1", "", "(19), 003", "1 if the last step is within the tolerance, else "
                    "0 (status NOT_CONVERGED)", checks=("converged",)))


def build_environment_coordinates(task: Task) -> Derived:
    """environment_coordinates(q, q_dot, s_guess, A) -> (s, p, v, residual, iterations,
    converged, pivot_ratio): (18)–(19) as GAUSS_NEWTON_ITERATIONS steps

        s <- s + (Γ_sᵀ A Γ_s)⁻¹ Γ_sᵀ A δ,  δ = p_m − Γ(s) with its angles wrapped to (−π, π],

    from s_guess (the previous tick's estimate), Γ_s = ∂Γ/∂s; p_m = k(q) (position and
    roll-pitch-yaw), v = J q̇ (the measured twist for filter_measures); residual = |δ|₂ at
    the result (above the task's residual tolerance: OFF_MODEL, outputs kept); iterations =
    the steps larger than GAUSS_NEWTON_TOLERANCE; converged = 1 when the last step is within
    it (else status NOT_CONVERGED, outputs the last iterate)."""
    spec = environment_spec(task)
    sig = Signature("environment_coordinates")
    q, q_dot, s_guess, A = coordinates_inputs(sig, task, spec)
    ct = coordinates_stage(spec, SymbolicRobot(task.robot, q), q_dot, s_guess, A)
    coordinates_outputs(sig, ct, task)
    sig.output("pivot_ratio", ct.pivot_ratio, PORT_PIVOT_RATIO)
    return sig.function()


@dataclass(frozen=True)
class LawInputs:
    """What laws (20) and (22) measure: q, q̇, s_m (18), ṡ_m and λ_m (17), env_params."""

    q: cs.SX
    q_dot: cs.SX
    s: cs.SX
    s_dot: cs.SX
    lambda_m: cs.SX
    params: cs.SX | None


def _law_inputs(sig: Signature, task: Task, spec: EnvironmentSpec) -> LawInputs:
    robot = task.robot
    return LawInputs(sig.input("q", robot.nq, PORT_Q), sig.input("q_dot", robot.nv, PORT_Q_DOT),
                     sig.input("s", spec.e, _s_port("s_m", "(18), 003", "filtered environment "
                                                    "coordinates (e), from "
                                                    "environment_coordinates")),
                     sig.input("s_dot", spec.e, _s_port("ṡ_m", "(17), 003", "filtered "
                                                        "coordinate rates (e), from "
                                                        "filter_measures", "/s")),
                     sig.input("lambda_m", spec.n_forces, PORT_LAMBDA_M),
                     declare_params(sig, spec))


def _position_reference(sig: Signature, which: str, n: int, s: cs.SX, s_dot: cs.SX,
                        equation: str) -> tuple[cs.SX, cs.SX]:
    """a_ref = s̈_des + K_P (s_des − s) + K_V (ṡ_des − ṡ) on the coordinates ``which`` (K or D),
    (24)/(26); returns (a_ref, e)."""
    gains = "" if which == "K" else "D"
    s_des = sig.input(f"s_{which}_des", n, _s_port(f"s_{which},des", equation, f"desired s_{which}",
                                                   frame=f"s_{which}"))
    s_dot_des = sig.input(f"s_dot_{which}_des", n, _s_port(f"ṡ_{which},des", equation,
                                                           f"desired rate of s_{which}", "/s",
                                                           frame=f"s_{which}"))
    s_ddot_des = sig.input(f"s_ddot_{which}_des", n, _s_port(f"s̈_{which},des", equation,
                                                             f"desired acceleration of s_{which}",
                                                             "/s^2", frame=f"s_{which}"))
    K_P = sig.input(f"K_P{gains}", n, n, _gain(f"K_P{gains}", equation, f"s_{which} position"))
    K_V = sig.input(f"K_V{gains}", n, n, _gain(f"K_V{gains}", equation, f"s_{which} velocity"))
    e = s_des - s
    return s_ddot_des + cs.mtimes(K_P, e) + cs.mtimes(K_V, s_dot_des - s_dot), e


def _force_inputs(sig: Signature, which: str, n: int, equation: str) -> tuple[cs.SX, cs.SX]:
    """Declare λ_``which``,des and K_F``which`` (A or R) of (24)/(25)."""
    unit = "N per m of s_D, N m per rad" if which == "A" else "per column of Y_R: N or N m"
    lambda_des = sig.input(f"lambda_{which}_des", n, Port(unit, f"λ_{which},des", equation,
                                                          f"desired lambda_{which}",
                                                          frame=f"columns of Y_{which}"))
    K_F = sig.input(f"K_F{which}", n, n, _gain(f"K_F{which}", equation, f"lambda_{which}",
                                               force=True))
    return lambda_des, K_F


def _force_reference(sig: Signature, which: str, n: int, lambda_m: cs.SX, equation: str
                     ) -> cs.SX:
    """λ_ref = λ_des + K_F (λ_des − λ_m) on λ_``which`` (A or R), (24)/(25)."""
    lambda_des, K_F = _force_inputs(sig, which, n, equation)
    return lambda_des + cs.mtimes(K_F, lambda_des - lambda_m)


_Z_A_UNIT = "N s for a length s_D, N m s for an angle"
_EXTENSION = "docs/003-dynamic-environments.md, the force integral"
PORT_Z_A_NEXT = Port(_Z_A_UNIT, "z_A⁺", "z_A⁺ = clamp(z_A + Δt (λ_A,des − λ_A,m), -z_A,max, "
                     "z_A,max), " + _EXTENSION, "integral of the active force error after "
                     "this tick (feed it back as z_A), held (z_A, or 0 where the step crosses "
                     "zero) where the integral's own torque would pass an effort limit and "
                     "the step grows |z_A| (status SATURATED); a refused call zeroes it: keep "
                     "z_A then", frame="columns of Y_A")
PORT_K_IA_STABILITY = Port("1", "", "min LDLᵀ pivot of I − Δt K_IA (d = 1: 1 − Δt K_IA), " +
                           _EXTENSION, "K_IA inside the sampled loop's region for a force "
                           "measured one tick late, dt lambda_max(K_IA) < 1 (also the same "
                           "tick's, < 2), > 0; else STATUS_INVALID_INPUT", checks=("condition",))


@dataclass(frozen=True)
class ActiveForceReference:
    """(25) with the outer force integral: λ_A,ref = λ' + K_FA (λ' − λ_A,m), λ' = λ_A,des +
    K_IA clamp(z_A, ±z_A,max), the integrator's step z_plus = clamp(z_A + Δt (λ_A,des −
    λ_A,m), ±z_A,max) (d each; K_IA: d x d), before the saturation hold of ``force_law``,
    and the smallest LDLᵀ pivot of I − Δt K_IA (``stability``: > 0 iff Δt λ_max(K_IA) < 1)."""

    lambda_ref: cs.SX
    z: cs.SX
    K_I: cs.SX
    K_F: cs.SX
    z_plus: cs.SX
    stability: cs.SX


def _active_force_reference(sig: Signature, d: int, lambda_A_m: cs.SX) -> ActiveForceReference:
    """Declare λ_A,des, K_FA, z_A, K_IA, z_A_max, dt; (25) with the force integral
    (``ActiveForceReference``; K_IA = 0 is (25) as printed, bit for bit)."""
    lambda_des, K_F = _force_inputs(sig, "A", d, "(25), 003")
    frame = "columns of Y_A"
    z = sig.input("z_A", d, Port(_Z_A_UNIT, "z_A", "z_A = ∫(λ_A,des − λ_A,m) dt, " + _EXTENSION,
                                 "integral of the active force error up to the previous tick "
                                 "(the previous z_A_next; 0 at the start)", frame=frame))
    K_I = sig.input("K_IA", d, d, Port("1/s", "K_IA", "λ_A,des + K_IA z_A in (25), " + _EXTENSION,
                                       "integral gain of the active force, symmetric positive "
                                       "semi-definite (0: law (20) as printed); with (21) a "
                                       "constant model error decays as exp(-K_IA t); the "
                                       "sampled loop needs dt lambda_max(K_IA) < 1 with the "
                                       "force measured one tick late (< 2 in the same tick): "
                                       "K_IA_stability", frame=frame, checks=("psd",)))
    z_max = sig.input("z_A_max", d, Port(_Z_A_UNIT, "z_A,max", "|z_A⁺| <= z_A,max, " + _EXTENSION,
                                         "bound of the integral per entry (anti-windup), >= 0: "
                                         "K_IA z_A_max is the largest force it adds (e.g. the "
                                         "desired press)", frame=frame, checks=("nonnegative",)))
    dt = sig.input("dt", 1, Port("s", "Δt", "z_A⁺ = z_A + Δt (λ_A,des − λ_A,m), " + _EXTENSION,
                                 "sample time", checks=("range",), bounds=DT_RANGE))
    target = lambda_des + cs.mtimes(K_I, cs.fmin(cs.fmax(z, -z_max), z_max))
    z_plus = cs.fmin(cs.fmax(z + dt * (lambda_des - lambda_A_m), -z_max), z_max)
    stability = Cholesky(cs.SX.eye(d) - dt * K_I).min_pivot
    return ActiveForceReference(target + cs.mtimes(K_F, target - lambda_A_m), z, K_I, K_F, z_plus,
                                stability)


def _torque(cm: CoupledModel, accel: cs.SX, tau_0: cs.SX) -> cs.SX:
    """u = Jᵀ Λ_0 (accel) + (1 − Jᵀ J̄ᵀ) τ_0: the right inverse (J B⁻¹)* = Jᵀ Λ_0 of (20)/(22)."""
    return cm.osp.torque(cm.osp.lambda_times(accel), tau_0)


def build_force_control(task: Task) -> Derived:
    """force_control(q, q_dot, s, s_dot, lambda_m[, env_params][, s_K_des, s_dot_K_des,
    s_ddot_K_des, K_P, K_V][, lambda_A_des, K_FA, z_A, K_IA, z_A_max, dt][, lambda_R_des,
    K_FR], tau_0) -> (tau[, a_K_ref][, lambda_A_ref, s_ddot_D, z_A_next, K_IA_stability]
    [, lambda_R_ref][, e_K], pivot_ratio): law (20)

        u = Jᵀ Λ_0 (Q [λ_A,ref; λ_R,ref; a_K,ref] − m) + (1 − Jᵀ J̄ᵀ) τ_0

    with (24)–(25), (25)'s λ_A,des taken as λ_A,des + K_IA clamp(z_A, ±z_A,max) (the outer
    force integral, z_A⁺ = clamp(z_A + Δt (λ_A,des − λ_A,m), ±z_A,max), held where its own
    torque would pass an effort limit; K_IA = 0: (25) as printed; Δt λ_max(K_IA) >= 1, outside
    the loop's region with the force measured one tick late: INVALID_INPUT). The closed loop
    is (21): λ_A = λ_A,ref, λ_R = λ_R,ref, s̈_K = a_K,ref, and the environment's own dynamics
    s̈_D = B_E⁻¹ (T_Dᵀ Y_A λ_A,ref − n_E) (output ``s_ddot_D``), which the law does not observe
    (it must be stable: passive); with a constant model error Δ of (21) the integral gives
    ė_A = −K_IA e_A (docs/003-dynamic-environments.md)."""
    spec = environment_spec(task)
    sig = Signature("force_control")
    cm = force_law(sig, task, spec, _law_inputs(sig, task, spec))
    sig.output("pivot_ratio", cm.pivot_ratio, law_pivot_port(PORT_PIVOT_RATIO, task))
    return sig.function()


def force_law(sig: Signature, task: Task, spec: EnvironmentSpec, li: LawInputs,
              sym: SymbolicRobot | None = None) -> CoupledModel:
    """Law (20) with (24)–(25) and the force integral on λ_A (``_active_force_reference``) on
    the measurements ``li``: declare its reference and gain inputs and tau_0, its outputs but
    the pivot ratio; the coupled model (on ``sym``, the robot model a fused tick shares). z_A
    is held where the integral's own torque Jᵀ Λ_0 Q_A (1 + K_FA) K_IA z_A⁺ would pass an
    effort limit (``robot.integral_hold``, as 000's and 001's integrals)."""
    d, k, r = spec.d, spec.k, spec.n_reactions
    lambda_A_m, lambda_R_m = _split(spec, li.lambda_m)
    a_K = e_K = cs.SX.zeros(0)
    if k:
        a_K, e_K = _position_reference(sig, "K", k, li.s[d:], li.s_dot[d:], "(24), 003")
    active = _active_force_reference(sig, d, lambda_A_m) if d else None
    lambda_A_ref = active.lambda_ref if active is not None else cs.SX.zeros(0)
    lambda_R_ref = _force_reference(sig, "R", r, lambda_R_m, "(24), 003") if r else cs.SX.zeros(0)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    env = environment_terms(spec, li.s, li.s_dot, li.params)
    cm = coupled_model(task, li.q, li.q_dot, env, sym)
    torque_command(sig, task, li.q, li.q_dot,
                   _torque(cm, cm.Q_times(lambda_A_ref, lambda_R_ref, a_K) - cm.m, tau_0),
                   PORT_TAU)
    if k:
        sig.output("a_K_ref", a_K, PORT_A_K_REF)
    if d:
        sig.output("lambda_A_ref", lambda_A_ref, Port("N per m of s_D, N m per rad", "λ_A,ref",
                                                      "(25), 003", "commanded lambda_A",
                                                      frame="columns of Y_A"))
        sig.output("s_ddot_D", cm.environment_acceleration(lambda_A_ref),
                   _s_port("s̈_D", "(21), 003", "the environment's acceleration under "
                           "lambda_A_ref (the unobserved dynamics of (21))", "/s^2",
                           frame="s_D"))
    if active is not None:  # the integral's torque per unit z_A: J^T Lambda_0 Q_A (1 + K_FA) K_IA
        gain = cs.mtimes(cs.SX.eye(d) + active.K_F, active.K_I)
        per_z = cs.mtimes(cm.osp.J.T, cm.osp.lambda_times(
            cm.Q_times(gain, cs.SX.zeros(r, d), cs.SX.zeros(k, d))))
        sig.output("z_A_next", integral_hold(task, active.z, active.z_plus, per_z),
                   PORT_Z_A_NEXT)
        sig.output("K_IA_stability", active.stability, PORT_K_IA_STABILITY)
    if r:
        sig.output("lambda_R_ref", lambda_R_ref, PORT_LAMBDA_R_REF)
    if k:
        sig.output("e_K", e_K, PORT_E_K)
    return cm


def build_motion_control(task: Task) -> Derived:
    """motion_control(q, q_dot, s, s_dot, lambda_m[, env_params], s_D_des, s_dot_D_des,
    s_ddot_D_des, K_PD, K_VD[, s_K_des, ..., K_P, K_V][, lambda_R_des, K_FR], tau_0)
    -> (tau, a_D_ref[, a_K_ref][, lambda_R_ref], lambda_A, e_D[, e_K], pivot_ratio): law (22)

        u = Jᵀ Λ_0 (Q̂ [a_D,ref; λ_R,ref; a_K,ref] − m̂) + (1 − Jᵀ J̄ᵀ) τ_0

    with (24), (26). The closed loop is (23): s̈_D = a_D,ref, λ_R = λ_R,ref, s̈_K = a_K,ref, and
    the active force it takes, λ_A = (T_Dᵀ Y_A)⁻¹ (n_E + B_E a_D,ref) (output ``lambda_A``)."""
    spec = environment_spec(task)
    sig = Signature("motion_control")
    cm = motion_law(sig, task, spec, _law_inputs(sig, task, spec))
    sig.output("pivot_ratio", cm.pivot_ratio, law_pivot_port(PORT_PIVOT_RATIO, task))
    return sig.function()


def motion_law(sig: Signature, task: Task, spec: EnvironmentSpec, li: LawInputs,
               sym: SymbolicRobot | None = None) -> CoupledModel:
    """Law (22) with (24), (26) on the measurements ``li``, as ``force_law``."""
    d, k, r = spec.d, spec.k, spec.n_reactions
    _, lambda_R_m = _split(spec, li.lambda_m)
    a_D, e_D = _position_reference(sig, "D", d, li.s[:d], li.s_dot[:d], "(26), 003")
    a_K = e_K = cs.SX.zeros(0)
    if k:
        a_K, e_K = _position_reference(sig, "K", k, li.s[d:], li.s_dot[d:], "(24), 003")
    lambda_R_ref = _force_reference(sig, "R", r, lambda_R_m, "(24), 003") if r else cs.SX.zeros(0)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    env = environment_terms(spec, li.s, li.s_dot, li.params)
    cm = coupled_model(task, li.q, li.q_dot, env, sym)
    Q_hat_x = (cs.mtimes(cm.Q_hat[:, :d], a_D) + cs.mtimes(cm.Q_hat[:, d:d + r], lambda_R_ref)
               + cs.mtimes(env.T_K, a_K))
    torque_command(sig, task, li.q, li.q_dot, _torque(cm, Q_hat_x - cm.m_hat, tau_0), PORT_TAU)
    sig.output("a_D_ref", a_D, _s_port("a_D,ref", "(26), 003", "commanded s_D acceleration",
                                       "/s^2", frame="s_D"))
    if k:
        sig.output("a_K_ref", a_K, PORT_A_K_REF)
    if r:
        sig.output("lambda_R_ref", lambda_R_ref, PORT_LAMBDA_R_REF)
    lambda_A, _ = env.TdYA_inverse_times(env.n_E + cs.mtimes(env.B_E, a_D))
    sig.output("lambda_A", lambda_A, Port("N per m of s_D, N m per rad", "λ_A", "(23), 003",
                                          "the active force the commanded motion takes, "
                                          "predicted by the model (not a measurement)",
                                          frame="columns of Y_A"))
    sig.output("e_D", e_D, _s_port("e_D", "(26), 003", "s_D_des - s_D", frame="s_D"))
    if k:
        sig.output("e_K", e_K, PORT_E_K)
    return cm


DERIVATIONS = (
    Derivation("environment", build_environment, __name__,
               requires_environment("environment", robot=False)),
    Derivation("coupled_dynamics", build_coupled_dynamics, __name__,
               requires_environment("coupled_dynamics")),
    Derivation("filter_measures", build_filter_measures, __name__,
               requires_environment("filter_measures", robot=False)),
    Derivation("environment_coordinates", build_environment_coordinates, __name__,
               requires_environment("environment_coordinates", robot=False)),
    Derivation("force_control", build_force_control, __name__,
               requires_environment("force_control")),
    Derivation("motion_control", build_motion_control, __name__,
               requires_environment("motion_control", dynamic=True)),
)
