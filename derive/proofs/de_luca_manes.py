"""Paper 003 (De Luca, Manes, SYROCO'91) in sympy: the models (10), (11) re-derived from (8),
(9) and checked on plants derived on their own, the decoupling laws (20), (22) closed on those
plants, and the error dynamics of the references (24)-(26).

Conventions (the project's; docs/errata.md): s = (s_D, s_K), dynamic first, as (7) orders
T = [T_D T_K] (m x e, e = d + k); Y = [Y_A Y_R] (m x (m - k)), T^T Y_R = 0, Y^T T_K = 0; m = 6
in space, 3 here (a planar task space (x, y, phi), so m - e reaction columns). Default Y_A:

    T_Dp = T_D - T_K (T_K^T W T_K)^-1 T_K^T W T_D,   Y_A = W T_Dp (T_Dp^T W T_Dp)^-1     (rule)

(T_Dp is the T_D' of docs/errata.md; below a prime is a time derivative)

(T_K^T Y_A = 0, Y_A^T W^-1 Y_R = 0, T_D^T Y_A = I: ``rule_properties``), so lambda_A is the
generalised force on s_D and (8b) reads B_E s_D'' + n_E = lambda_A.

Plant ((8a), (8b), (9) at acceleration level; F the force of the robot on the environment):

    B q'' + n = u - J^T F,   B_E s_D'' + n_E = T_D^T F,   T_K^T F = 0 (s_K massless),
    J q'' + J'q' = T s'' + T's'                                     ((9) differentiated)

The models, derived by ``derive_10`` / ``derive_11`` (elimination of q'', s_D'' and F = Y lambda):

    Q  = [(Phi_e + Lambda^-1) Y_A, Lambda^-1 Y_R, T_K],   Lambda^-1 = J B^-1 J^T,
                                                           Phi_e = T_D B_E^-1 T_D^T     (A5)
    m  = J'q' - T's' - J B^-1 n + T_D B_E^-1 n_E                                      (A4)
    Q^ = [T_D + Lambda^-1 Y_A (T_D^T Y_A)^-1 B_E, Lambda^-1 Y_R, T_K]                 (A8)
    m^ = J'q' - T's' - J B^-1 n - Lambda^-1 Y_A (T_D^T Y_A)^-1 n_E                    (A7)

with T's' = T_D' s_D' + T_K' s_K' (the full T-dot times s-dot). Q [lambda_A; lambda_R; s_K'']
= m + J B^-1 u (10a), s_D'' = B_E^-1 (T_D^T Y_A lambda_A - n_E) (10b);
Q^ [s_D''; lambda_R; s_K''] = m^ + J B^-1 u (11a), lambda_A = (T_D^T Y_A)^-1 (n_E + B_E s_D'')
(11b). Note Q^ = Q diag((T_D^T Y_A)^-1 B_E, I, I), m^ = m - Q[:, :d] (T_D^T Y_A)^-1 n_E.

Systems: ``generic`` (every entry a symbol: B symmetric n x n, J 3 x n, n = 3 or a redundant
n = 4; d = k = 1; T_D, T_K generic, Y_R = T_D x T_K, Y_A = T_K x w generic or by the rule),
``crank`` (a planar 3R arm with point masses and a gripper inertia turning a crank of inertia
I_c, viscous friction b_c, handle radius rho; s_D = theta the crank angle, s_K = psi the
handle's angle, which turns freely in the gripper; Gamma(theta, psi) = (c_x + rho cos theta,
c_y + rho sin theta, psi)), whose plant is Lagrange's equations of L = T - V in (q, theta, psi)
with the multiplier F for k(q) = Gamma(s), time derivatives taken by sympy on functions of t,
not from the model's B, n, J.

Proofs are decided at seeded rational points (``closed_loop.vanishes_on``): the plant's
unknowns (q'', s'', F) are solved exactly at each point and compared with the claims; the
nested inverses (Lambda_0 = (J B^-1 J^T)^-1, Q^-1) make the symbolic residuals too large for
a canonical simplification in the test's time. ``derive_10``/``derive_11`` and the rule are
exact symbolic identities.

Closed loops (``law_20``, ``law_22``): u = (J B^-1)* {Q r - m} + (I - (J B^-1)* J B^-1) tau_0
with (J B^-1)* = J^T Lambda_0, Lambda_0 = (J B^-1 J^T)^-1 (J B^-1 J^T Lambda_0 = I), or
another right inverse B J^T (J J^T)^-1; the null-space term has J B^-1 (I - (J B^-1)* J B^-1)
= 0 and drops out. ``PERTURBATIONS_20`` /
``PERTURBATIONS_22`` break one term each so the residuals do not vanish.

Cross-paper (``cross_paper_000``): Q = [Lambda_rel^-1 Y_A, Lambda^-1 Y_R, T_K] with 000's
Lambda_rel^-1 = Lambda_0^-1 + Phi_e (Phi_e Y_R = 0, so also Q = [Lambda_rel^-1 Y, T_K]), and
(10a) is 000's contact equation T beta' + Lambda_rel^-1 N alpha = Lambda_0^-1 f' with N = Y,
alpha = lambda, T = T_K, beta = s_K' (theta = T beta), a_e = T_D s_D'' + T_D' s_D' (so
b_e = T_D' s_D' - T_D B_E^-1 n_E), f = Lambda_0 J B^-1 u, mu_0 + p_0 = Lambda_0 (J B^-1 n -
J'q'), T'beta = T_K' s_K'. The environment of 003 is thus 000's (14) with Phi_e of rank d
supported on range T_D, and 004's Phi^e (its environment's inverse inertia seen at the
contact) is the same Phi_e.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import sympy as sp

from .closed_loop import Build, Point, compose, error_dynamics, evaluate, linear_system

PERTURBATIONS_20 = ("m_sign", "transpose_for_right_inverse", "Q_hat")
PERTURBATIONS_22 = ("m_hat_sign", "transpose_for_right_inverse", "Q")


@dataclass(frozen=True)
class Interaction:
    """One robot-environment instant: the model's quantities (n robot joints, task space of
    dimension m, d dynamic and k kinematic environment coordinates) and the plant's rows
    ``plant`` in the unknowns ``unknowns(...)`` and the torque symbols ``u`` (rows = 0);
    plant None: the rows of the module docstring written with the model's own symbols."""
    B: sp.Matrix
    n: sp.Matrix
    J: sp.Matrix
    J_dot_q_dot: sp.Matrix
    T_D: sp.Matrix
    T_K: sp.Matrix
    T_dot_s_dot: sp.Matrix
    Y_A: sp.Matrix
    Y_R: sp.Matrix
    B_E: sp.Matrix
    n_E: sp.Matrix
    plant: sp.Matrix | None = None

    @property
    def dims(self) -> tuple[int, int, int, int]:
        """(n, m, d, k)."""
        return self.B.shape[0], self.J.shape[0], self.T_D.shape[1], self.T_K.shape[1]

    def variables(self) -> list[sp.Expr]:
        """The model's entries and the plant's parameters and trig atoms (not its unknowns):
        what a rational point must assign."""
        out = [e for f in fields(self) if f.name != "plant" for e in getattr(self, f.name)]
        if self.plant is not None:
            x = unknowns(*self.dims)
            skip = {*x.all(), *x.u}
            out += sorted(self.plant.free_symbols - skip, key=str)
            out += sorted(self.plant.atoms(sp.sin, sp.cos), key=str)
        return out

    def at(self, point: Point) -> Interaction:
        """Every matrix evaluated at a rational point (the plant's unknowns stay symbols)."""
        return replace(self, **{f.name: getattr(self, f.name).applyfunc(
            lambda e: evaluate(e, point)) for f in fields(self)
            if getattr(self, f.name) is not None})


@dataclass(frozen=True)
class Unknowns:
    q_ddot: sp.Matrix
    s_ddot_D: sp.Matrix
    s_ddot_K: sp.Matrix
    F: sp.Matrix
    u: sp.Matrix

    def all(self) -> list[sp.Symbol]:
        return [*self.q_ddot, *self.s_ddot_D, *self.s_ddot_K, *self.F]


def unknowns(n: int, m: int, d: int, k: int) -> Unknowns:
    def vec(name: str, size: int) -> sp.Matrix:
        return sp.Matrix(sp.symbols(f"{name}0:{size}", real=True))
    return Unknowns(vec("qdd", n), vec("sddD", d), vec("sddK", k), vec("F", m), vec("u", n))


def plant_rows(c: Interaction, x: Unknowns) -> sp.Matrix:
    """The plant's rows (n + d + k + m) at the unknowns x under the torque x.u."""
    if c.plant is not None:
        return c.plant
    T = sp.Matrix.hstack(c.T_D, c.T_K)
    return sp.Matrix([*(c.B * x.q_ddot + c.n - x.u + c.J.T * x.F),                    # (8a)
                      *(c.B_E * x.s_ddot_D + c.n_E - c.T_D.T * x.F),                  # (8b)
                      *(c.T_K.T * x.F),
                      *(c.J * x.q_ddot + c.J_dot_q_dot
                        - T * sp.Matrix([*x.s_ddot_D, *x.s_ddot_K]) - c.T_dot_s_dot)])  # (9)


# --- the rule for Y_A -------------------------------------------------------------------------

def default_Y_A(T_D: sp.Matrix, T_K: sp.Matrix, W: sp.Matrix) -> sp.Matrix:
    """Y_A of the rule (module docstring): W T_Dp (T_Dp^T W T_Dp)^-1."""
    T_Dp = T_D - T_K * (T_K.T * W * T_K).inv() * T_K.T * W * T_D
    return W * T_Dp * (T_Dp.T * W * T_Dp).inv()


def rule_properties(symmetric_W: bool = False) -> dict[str, sp.Matrix]:
    """The rule's properties in dimension 3 (d = k = 1, Y_R = T_D x T_K, W generic diagonal
    or, ``symmetric_W``, generic symmetric): residuals of T_K^T Y_A = 0, Y_A^T W^-1 Y_R = 0,
    T_D^T Y_A = I, T^T Y_R = 0."""
    T_D, T_K = _vec("tD", 3), _vec("tK", 3)
    W = (sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"w{min(i, j)}{max(i, j)}", real=True))
         if symmetric_W else sp.diag(*sp.symbols("w0:3", positive=True)))
    Y_R = T_D.cross(T_K)
    Y_A = default_Y_A(T_D, T_K, W)
    return {"T_K^T Y_A": T_K.T * Y_A, "Y_A^T W^-1 Y_R": Y_A.T * W.inv() * Y_R,
            "T_D^T Y_A - I": T_D.T * Y_A - sp.eye(1),
            "T^T Y_R": sp.Matrix.hstack(T_D, T_K).T * Y_R}


# --- (10), (11) by elimination and as printed --------------------------------------------------

def derive_10(c: Interaction) -> tuple[sp.Matrix, sp.Matrix]:
    """(Q, m) derived: q'' from (8a), s_D'' from (8b) (A2), F = Y_A lambda_A + Y_R lambda_R
    (6b), substituted into (9) differentiated (A1): J q'' + J'q' - T s'' - T's' = 0 is then
    linear in (lambda_A, lambda_R, s_K'', u); Q is minus its Jacobian in (lambda, s_K''),
    and m + J B^-1 u the rest."""
    n, m_, d, k = c.dims
    x = unknowns(n, m_, d, k)
    lam = sp.Matrix(sp.symbols(f"lam0:{m_ - k}", real=True))
    F = sp.Matrix.hstack(c.Y_A, c.Y_R) * lam
    B_inv, B_E_inv = c.B.inv(), c.B_E.inv()
    q_ddot = B_inv * (x.u - c.J.T * F - c.n)                                       # (A2)
    s_ddot_D = B_E_inv * (c.T_D.T * F - c.n_E)                                     # (A2)
    constraint = (c.J * q_ddot + c.J_dot_q_dot - c.T_D * s_ddot_D - c.T_K * x.s_ddot_K
                  - c.T_dot_s_dot)                                                 # (A1), (A3)
    v = sp.Matrix([*lam, *x.s_ddot_K])
    Q = -constraint.jacobian(v)
    rest = constraint + Q * v                                 # = m + J B^-1 u
    m = rest - c.J * B_inv * x.u
    return Q, m


def derive_11(c: Interaction) -> tuple[sp.Matrix, sp.Matrix]:
    """(Q^, m^) derived: (A6) lambda_A = (T_D^T Y_A)^-1 (n_E + B_E s_D'') (from (8b) with
    T_D^T Y_R = 0) substituted into (10a)."""
    n, m_, d, k = c.dims
    Q, m = derive_10(c)
    s_ddot_D = sp.Matrix(sp.symbols(f"sddD0:{d}", real=True))
    rest = sp.Matrix(sp.symbols(f"r0:{m_ - d}", real=True))  # (lambda_R, s_K'')
    G = (c.T_D.T * c.Y_A).inv()
    lam_A = G * (c.n_E + c.B_E * s_ddot_D)                                         # (A6)
    lhs = Q * sp.Matrix([*lam_A, *rest])
    v = sp.Matrix([*s_ddot_D, *rest])
    Q_hat = lhs.jacobian(v)
    m_hat = m - (lhs - Q_hat * v)
    return Q_hat, m_hat


def Lambda_inv(c: Interaction) -> sp.Matrix:
    """Lambda^-1 = J B^-1 J^T (m x m)."""
    return c.J * c.B.inv() * c.J.T


def model_10(c: Interaction) -> tuple[sp.Matrix, sp.Matrix]:
    """(Q, m) of (A5), (A4) corrected (module docstring)."""
    L_inv, B_E_inv = Lambda_inv(c), c.B_E.inv()
    Phi_e = c.T_D * B_E_inv * c.T_D.T
    Q = sp.Matrix.hstack((Phi_e + L_inv) * c.Y_A, L_inv * c.Y_R, c.T_K)
    m = (c.J_dot_q_dot - c.T_dot_s_dot - c.J * c.B.inv() * c.n
         + c.T_D * B_E_inv * c.n_E)
    return Q, m


def model_11(c: Interaction) -> tuple[sp.Matrix, sp.Matrix]:
    """(Q^, m^) of (A8), (A7) corrected."""
    L_inv = Lambda_inv(c)
    G = (c.T_D.T * c.Y_A).inv()
    Q_hat = sp.Matrix.hstack(c.T_D + L_inv * c.Y_A * G * c.B_E, L_inv * c.Y_R, c.T_K)
    m_hat = (c.J_dot_q_dot - c.T_dot_s_dot - c.J * c.B.inv() * c.n
             - L_inv * c.Y_A * G * c.n_E)
    return Q_hat, m_hat


def solve_plant(c: Interaction, u: sp.Matrix) -> dict[str, sp.Matrix]:
    """The plant's unique solution under u at a rational instant (``c.at(point)``): q'', s_D'',
    s_K'', F and lambda = (Y^T Y)^-1 Y^T F (F in range Y because T_K^T F = 0)."""
    n, m, d, k = c.dims
    x = unknowns(n, m, d, k)
    rows = compose({"plant": plant_rows(c, x)}, dict(zip(x.u, u, strict=True)))["plant"]
    A, b = linear_system(rows, x.all())
    sol = dict(zip(x.all(), A.LUsolve(b), strict=True))
    get = lambda v: v.xreplace(sol)  # noqa: E731
    Y = sp.Matrix.hstack(c.Y_A, c.Y_R)
    F = get(x.F)
    lam = (Y.T * Y).inv() * Y.T * F
    return {"q_ddot": get(x.q_ddot), "s_ddot_D": get(x.s_ddot_D), "s_ddot_K": get(x.s_ddot_K),
            "F": F, "lambda_A": lam[:d, :], "lambda_R": lam[d:, :]}


def open_loop(system: Interaction, velocity_sign: int = 1) -> tuple[Build, list[sp.Expr]]:
    """(10), (11) on the plant for any u: at each point the plant is solved and the residuals
    of (6b) F = Y lambda, (10a), (10b), (11a), (11b) returned (``vanishes_on``).
    ``velocity_sign`` -1 uses m, m^ with T's' - J'q' in place of J'q' - T's' (the opposite
    sign, which must fail)."""
    n, m, d, k = system.dims
    u = sp.Matrix(sp.symbols(f"u_in0:{n}", real=True))

    def build(p: Point) -> dict[str, sp.Matrix]:
        c = system.at(p)
        uv = u.applyfunc(lambda e: evaluate(e, p))
        s = solve_plant(c, uv)
        Q, mm = model_10(c)
        Q_hat, m_hat = model_11(c)
        flip = (velocity_sign - 1) * (c.J_dot_q_dot - c.T_dot_s_dot)
        mm, m_hat = mm + flip, m_hat + flip
        G = (c.T_D.T * c.Y_A).inv()
        JBu = c.J * c.B.inv() * uv
        Y = sp.Matrix.hstack(c.Y_A, c.Y_R)
        return {
            "(6b)": s["F"] - Y * sp.Matrix([*s["lambda_A"], *s["lambda_R"]]),
            "(10a)": Q * sp.Matrix([*s["lambda_A"], *s["lambda_R"], *s["s_ddot_K"]]) - mm - JBu,
            "(10b)": s["s_ddot_D"] - c.B_E.inv() * (c.T_D.T * c.Y_A * s["lambda_A"] - c.n_E),
            "(11a)": (Q_hat * sp.Matrix([*s["s_ddot_D"], *s["lambda_R"], *s["s_ddot_K"]])
                      - m_hat - JBu),
            "(11b)": s["lambda_A"] - G * (c.n_E + c.B_E * s["s_ddot_D"])}

    return build, [*system.variables(), *u]


# --- the decoupling laws (20), (22) ------------------------------------------------------------

@dataclass(frozen=True)
class References:
    lambda_A: sp.Matrix
    lambda_R: sp.Matrix
    a_K: sp.Matrix
    a_D: sp.Matrix
    tau_0: sp.Matrix


def references(n: int, m: int, d: int, k: int) -> References:
    def vec(name: str, size: int) -> sp.Matrix:
        return sp.Matrix(sp.symbols(f"{name}0:{size}", real=True))
    return References(vec("lambda_A_ref", d), vec("lambda_R_ref", m - d - k), vec("a_K_ref", k),
                      vec("a_D_ref", d), vec("tau_0_", n))


RIGHT_INVERSES = ("J^T Lambda_0", "B J^+")


def _law(c: Interaction, Q: sp.Matrix, m: sp.Matrix, r: sp.Matrix, tau_0: sp.Matrix,
         right_inverse: str) -> sp.Matrix:
    """R (Q r - m) + (I - R J B^-1) tau_0 with R a right inverse of J B^-1: "J^T Lambda_0"
    (dynamically consistent, Lambda_0 = (J B^-1 J^T)^-1), "B J^+" (B J^T (J J^T)^-1), or
    "J^T" (not a right inverse: a perturbation). J B^-1 R = I makes the null-space term
    J B^-1 (I - R J B^-1) tau_0 vanish."""
    B_inv = c.B.inv()
    R = {"J^T Lambda_0": lambda: c.J.T * Lambda_inv(c).inv(),
         "B J^+": lambda: c.B * c.J.T * (c.J * c.J.T).inv(),
         "J^T": lambda: c.J.T}[right_inverse]()
    null = sp.eye(c.B.shape[0]) - R * c.J * B_inv
    return R * (Q * r - m) + null * tau_0


def _right_inverse(perturb: str | None, right_inverse: str) -> str:
    return "J^T" if perturb == "transpose_for_right_inverse" else right_inverse


def law_20(c: Interaction, ref: References, perturb: str | None = None,
           right_inverse: str = "J^T Lambda_0") -> sp.Matrix:
    """u of (20) with r = [lambda_A,ref; lambda_R,ref; a_K,ref] (a_K,ref: the printed s_K,ref
    is an acceleration)."""
    Q, m = model_11(c) if perturb == "Q_hat" else model_10(c)
    if perturb == "m_sign":
        m = -m
    r = sp.Matrix([*ref.lambda_A, *ref.lambda_R, *ref.a_K])
    return _law(c, Q, m, r, ref.tau_0, _right_inverse(perturb, right_inverse))


def law_22(c: Interaction, ref: References, perturb: str | None = None,
           right_inverse: str = "J^T Lambda_0") -> sp.Matrix:
    """u of (22) with Q^, m^ and r = [a_D,ref; lambda_R,ref; a_K,ref]."""
    Q, m = model_10(c) if perturb == "Q" else model_11(c)
    if perturb == "m_hat_sign":
        m = -m
    r = sp.Matrix([*ref.a_D, *ref.lambda_R, *ref.a_K])
    return _law(c, Q, m, r, ref.tau_0, _right_inverse(perturb, right_inverse))


def closed_loop(system: Interaction, law: str, perturb: str | None = None,
                right_inverse: str = "J^T Lambda_0") -> tuple[Build, list[sp.Expr]]:
    """law "20": the plant under (20) solved at each point, residuals of (21):
    lambda_A - lambda_A,ref, lambda_R - lambda_R,ref, s_K'' - a_K,ref and the environment's
    s_D'' - B_E^-1 (T_D^T Y_A lambda_A,ref - n_E). law "22": of (23): s_D'' - a_D,ref,
    lambda_R - lambda_R,ref, s_K'' - a_K,ref, lambda_A - (T_D^T Y_A)^-1 (n_E + B_E a_D,ref).
    Any tau_0 (its null-space term drops out), any of ``RIGHT_INVERSES`` ("any right
    inverse", after (20))."""
    n, m, d, k = system.dims
    ref = references(n, m, d, k)

    def build(p: Point) -> dict[str, sp.Matrix]:
        c = system.at(p)
        rv = References(*(getattr(ref, f.name).applyfunc(lambda e: evaluate(e, p))
                          for f in fields(ref)))
        u = (law_20 if law == "20" else law_22)(c, rv, perturb, right_inverse)
        s = solve_plant(c, u)
        G = (c.T_D.T * c.Y_A).inv()
        res = {"lambda_R": s["lambda_R"] - rv.lambda_R, "s_K''": s["s_ddot_K"] - rv.a_K}
        if law == "20":
            res["lambda_A"] = s["lambda_A"] - rv.lambda_A
            res["s_D''"] = s["s_ddot_D"] - c.B_E.inv() * (c.T_D.T * c.Y_A * rv.lambda_A - c.n_E)
        else:
            res["s_D''"] = s["s_ddot_D"] - rv.a_D
            res["lambda_A"] = s["lambda_A"] - G * (c.n_E + c.B_E * rv.a_D)
        return res

    return build, [*system.variables(), *(e for f in fields(ref) for e in getattr(ref, f.name))]


def null_space_term(system: Interaction) -> tuple[Build, list[sp.Expr]]:
    """(I - J^T Lambda_0 J B^-1) tau_0 itself and J B^-1 times it: the first is nonzero for a
    redundant arm (so the closed loop's independence of tau_0 is not vacuous), the second 0."""
    n = system.dims[0]
    tau_0 = sp.Matrix(sp.symbols(f"tau_0_0:{n}", real=True))

    def build(p: Point) -> dict[str, sp.Matrix]:
        c = system.at(p)
        B_inv = c.B.inv()
        t = tau_0.applyfunc(lambda e: evaluate(e, p))
        term = (sp.eye(n) - c.J.T * Lambda_inv(c).inv() * c.J * B_inv) * t
        return {"term": term, "J B^-1 term": c.J * B_inv * term}

    return build, [*system.variables(), *tau_0]


# --- the references (24)-(26) and the error dynamics -------------------------------------------

def error_equations(k: int = 1, d: int = 1, f: int = 1) -> dict[str, list[sp.Matrix]]:
    """The closed loops (21), (23) with the references (24)-(26), measured = actual
    (s_m = s, lambda_m = lambda), rewritten in the errors e = des - actual:

    (21)+(24) s_K'' = a_K,ref     -> e_K'' + K_V e_K' + K_P e_K = 0
    (21)+(24) lambda_R = lambda_R,ref -> (I + K_FR) e_lambdaR = 0
    (21)+(25) lambda_A = lambda_A,ref -> (I + K_FA) e_lambdaA = 0
    (23)+(26) s_D'' = a_D,ref     -> e_D'' + K_VD e_D' + K_PD e_D = 0

    name -> the coefficient matrices of ``closed_loop.error_dynamics`` (gains diagonal
    symbols, sizes k, d and f = 6 - e reaction components)."""
    def diag(name: str, size: int) -> sp.Matrix:
        return sp.diag(*sp.symbols(f"{name}0:{size}", real=True))

    def vec(name: str, size: int) -> sp.Matrix:
        return sp.Matrix(sp.symbols(f"{name}0:{size}", real=True))

    out: dict[str, list[sp.Matrix]] = {}
    for name, size, K_P, K_V in (("e_K", k, diag("k_P", k), diag("k_V", k)),
                                 ("e_D", d, diag("k_PD", d), diag("k_VD", d))):
        s_des, sd_des, sdd_des = vec(f"{name}_des", size), vec(f"{name}d_des", size), \
            vec(f"{name}dd_des", size)
        e, ed, edd = vec(name, size), vec(f"{name}d", size), vec(f"{name}dd", size)
        s, sd, sdd = s_des - e, sd_des - ed, sdd_des - edd                      # actual
        a_ref = sdd_des + K_P * (s_des - s) + K_V * (sd_des - sd)               # (24), (26)
        out[name] = error_dynamics(sdd - a_ref, [e, ed, edd])                   # (21), (23)
    for name, size, K_F in (("e_lambdaR", f, diag("k_FR", f)), ("e_lambdaA", d, diag("k_FA", d))):
        lam_des, e = vec(f"{name}_des", size), vec(name, size)
        lam = lam_des - e
        lam_ref = lam_des + K_F * (lam_des - lam)                               # (24), (25)
        out[name] = error_dynamics(lam_ref - lam, [e])                          # (21)
    return out


def force_integral_loop(K_F: sp.MatrixBase, K_I: sp.MatrixBase, dt: sp.Expr
                        ) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """The force integral of ``force_control`` (docs/003-dynamic-environments.md, "The force
    integral") on (21) with a model error Δ: λ_A = λ_A,ref + Δ, λ_A,ref = λ′ + K_F (λ′ − λ_m),
    λ′ = λ_des + K_I z, measured in the same tick (λ_m = λ_A), e = λ_des − λ_A (size of K_F).
    Derived, not stated: the loop solved for e, then ż = e (continuous) or
    z[k+1] = z[k] + dt e[k] (sampled, z[k] in λ′) with Δ and λ_des constant. Returns (e as a
    function of z and Δ, A with ė = A e, A_d with e[k+1] = A_d e[k])."""
    m = K_F.shape[0]
    lam_des, e, z, Delta = (sp.Matrix(sp.symbols(f"{n}0:{m}", real=True))
                            for n in ("lambda_des", "e", "z", "Delta"))
    lam = lam_des - e
    target = lam_des + K_I * z
    loop = lam - (target + K_F * (target - lam)) - Delta                    # (21) + Δ, = 0
    solution = sp.solve(list(loop), list(e), dict=True)[0]
    e_of = sp.Matrix([sp.simplify(solution[x]) for x in e])
    A = sp.simplify(e_of.jacobian(z))                                       # ė = ∂e/∂z ż
    stepped = e_of.subs(dict(zip(z, z + dt * e_of, strict=True)), simultaneous=True)
    A_d = sp.eye(m) + dt * A  # e is affine in z: e[k+1] = e[k] + A dt e[k], checked
    if any(sp.simplify(x) != 0 for x in stepped - A_d * e_of):
        raise ValueError("the sampled loop is not e[k+1] = (1 + dt A) e[k]")
    return e_of, A, A_d


def force_integral_loop_late(K_F: sp.MatrixBase, K_I: sp.MatrixBase, dt: sp.Expr
                             ) -> tuple[sp.Matrix, sp.Matrix]:
    """``force_integral_loop`` with the force measured one sample late (the harness's default
    sensor, MuJoCo's wrench): λ_m[k] = λ_A[k−1], so λ_A,ref[k] = λ′[k] + K_F (λ′[k] − λ_A[k−1]),
    λ′[k] = λ_des + K_I z[k], z[k+1] = z[k] + dt (λ_des − λ_m[k]) = z[k] + dt e[k−1]. Derived:
    (21) + Δ solved for e[k] in (e[k−1], z[k], Δ), then the state x[k] = (e[k−1], z[k])
    (2m) steps as x[k+1] = F x[k] + G Δ. Returns (e[k] as a function of e[k−1], z[k] and Δ,
    F); det(l I − F) for scalars is l² − (1 − K_F) l + ((1 + K_F) K_I dt − K_F)."""
    m = K_F.shape[0]
    lam_des, e, e_prev, z, Delta = (sp.Matrix(sp.symbols(f"{n}0:{m}", real=True))
                                    for n in ("lambda_des", "e", "e_prev", "z", "Delta"))
    lam, lam_m = lam_des - e, lam_des - e_prev
    target = lam_des + K_I * z
    loop = lam - (target + K_F * (target - lam_m)) - Delta                  # (21) + Δ, = 0
    solution = sp.solve(list(loop), list(e), dict=True)[0]
    e_of = sp.Matrix([sp.simplify(solution[x]) for x in e])
    x = sp.Matrix.vstack(e_prev, z)
    step = sp.Matrix.vstack(e_of, z + dt * e_prev)                          # x[k+1]
    return e_of, sp.simplify(step.jacobian(x))


# --- cross-paper ------------------------------------------------------------------------------

def cross_paper_000(c: Interaction) -> dict[str, sp.Matrix]:
    """Residuals (exact) of Q = [Lambda_rel^-1 Y_A, Lambda^-1 Y_R, T_K] = [Lambda_rel^-1 Y, T_K]
    (000's Lambda_rel^-1 = Lambda_0^-1 + Phi_e, Phi_e = T_D B_E^-1 T_D^T) and of
    m + J B^-1 u = Lambda_0^-1 f' (000's f' = f - mu_0 - p_0 - Lambda_0 (T'beta + b_e) with the
    mapping of the module docstring), for the generic system."""
    n = c.dims[0]
    u = sp.Matrix(sp.symbols(f"u_in0:{n}", real=True))
    Q, m = model_10(c)
    L_inv = Lambda_inv(c)
    Phi_e = c.T_D * c.B_E.inv() * c.T_D.T
    L_rel_inv = L_inv + Phi_e
    Y = sp.Matrix.hstack(c.Y_A, c.Y_R)
    T_D_dot_s_D_dot = sp.Matrix(sp.symbols(f"TDd_sDd0:{c.dims[1]}", real=True))
    T_K_dot_s_K_dot = c.T_dot_s_dot - T_D_dot_s_D_dot
    b_e = T_D_dot_s_D_dot - c.T_D * c.B_E.inv() * c.n_E
    # Lambda_0^-1 f' with f = Lambda_0 J B^-1 u, mu_0 + p_0 = Lambda_0 (J B^-1 n - J'q')
    L0_inv_f_prime = (c.J * c.B.inv() * u - (c.J * c.B.inv() * c.n - c.J_dot_q_dot)
                      - (T_K_dot_s_K_dot + b_e))
    d = c.dims[2]
    return {"Q - [Lambda_rel^-1 Y_A, Lambda^-1 Y_R, T_K]":
            Q - sp.Matrix.hstack(L_rel_inv * c.Y_A, L_inv * c.Y_R, c.T_K),
            "Q - [Lambda_rel^-1 Y, T_K]": Q - sp.Matrix.hstack(L_rel_inv * Y, c.T_K),
            "m + J B^-1 u - Lambda_0^-1 f'": m + c.J * c.B.inv() * u - L0_inv_f_prime,
            "Q^ - Q diag((T_D^T Y_A)^-1 B_E, I)": model_11(c)[0] - Q * sp.diag(
                (c.T_D.T * c.Y_A).inv() * c.B_E, sp.eye(Q.shape[1] - d))}


# --- systems ------------------------------------------------------------------------------------

def _vec(name: str, size: int) -> sp.Matrix:
    return sp.Matrix(sp.symbols(f"{name}0:{size}", real=True))


def generic(n: int = 3, rule: bool = False) -> Interaction:
    """Planar task space (m = 3), d = k = 1, one reaction column; every entry a symbol: B
    symmetric n x n, n, J (3 x n), J'q', T_D, T_K, T's', B_E, n_E; Y_R = T_D x T_K; Y_A = T_K x w
    (w generic: any active direction with T_K^T Y_A = 0), or, ``rule``, by the rule with W a
    generic diagonal."""
    B = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"b{min(i, j)}{max(i, j)}", real=True))
    J = sp.Matrix(3, n, lambda i, j: sp.Symbol(f"j{i}{j}", real=True))
    T_D, T_K = _vec("tD", 3), _vec("tK", 3)
    if rule:
        Y_A = default_Y_A(T_D, T_K, sp.diag(*sp.symbols("W0:3", positive=True)))
    else:
        Y_A = T_K.cross(_vec("w", 3))
    return Interaction(B, _vec("n", n), J, _vec("Jdqd", 3), T_D, T_K, _vec("Tdsd", 3), Y_A,
                       T_D.cross(T_K), sp.Matrix([sp.Symbol("B_E", positive=True)]),
                       sp.Matrix([sp.Symbol("n_E", real=True)]))


def _velocity_product(f: sp.Matrix, x: sp.Matrix, xd: sp.Matrix) -> sp.Matrix:
    """d/dt (df/dx x') at x'' = 0."""
    return (f.jacobian(x) * xd).jacobian(x) * xd


def crank() -> Interaction:
    """The planar 3R arm (point masses m_i at the link ends, gripper inertia I_g, gravity g
    along -y; pose k(q) = (x, y, q1 + q2 + q3)) turning the crank of the module docstring.
    Model: B = sum m_i J_i^T J_i + I_g 1 1^T, n = B'q' - d/dq (q'^T B q'/2) + dV/dq, J = dk/dq,
    T = dGamma/ds, Y_R = T_D x T_K, Y_A by the rule with W = diag(1, 1, alpha^2) ((15) in the
    plane). Plant: Lagrange's equations (module docstring), built separately."""
    q = _vec("q", 3)
    qd = _vec("qd", 3)
    th, ps, thd, psd = sp.symbols("theta psi theta_d psi_d", real=True)
    l1, l2, l3, m1, m2, m3, I_g, g = sp.symbols("l1 l2 l3 m1 m2 m3 I_g g", positive=True)
    I_c, b_c, rho, alpha = sp.symbols("I_c b_c rho alpha", positive=True)
    c_x, c_y = sp.symbols("c_x c_y", real=True)

    def chain(qq: list[sp.Expr]) -> list[sp.Matrix]:
        a1, a12, a123 = qq[0], qq[0] + qq[1], qq[0] + qq[1] + qq[2]
        p1 = sp.Matrix([l1 * sp.cos(a1), l1 * sp.sin(a1)])
        p2 = p1 + sp.Matrix([l2 * sp.cos(a12), l2 * sp.sin(a12)])
        p3 = p2 + sp.Matrix([l3 * sp.cos(a123), l3 * sp.sin(a123)])
        return [p1, p2, p3]

    def pose(qq: list[sp.Expr]) -> sp.Matrix:
        p3 = chain(qq)[2]
        return sp.Matrix([p3[0], p3[1], qq[0] + qq[1] + qq[2]])

    def Gamma(t: sp.Expr, p: sp.Expr) -> sp.Matrix:
        return sp.Matrix([c_x + rho * sp.cos(t), c_y + rho * sp.sin(t), p])

    masses = (m1, m2, m3)
    # the model
    points = chain(list(q))
    Js = [p.jacobian(q) for p in points]
    ones = sp.ones(3, 1)
    B = (sum((mi * Ji.T * Ji for mi, Ji in zip(masses, Js, strict=True)), sp.zeros(3, 3))
         + I_g * ones * ones.T)
    V = g * sum((mi * p[1] for mi, p in zip(masses, points, strict=True)), sp.Integer(0))
    B_dot = sum((B.diff(qk) * qdk for qk, qdk in zip(q, qd, strict=True)), sp.zeros(3, 3))
    n = (B_dot * qd - sp.Matrix([(qd.T * B * qd)[0] / 2]).jacobian(q).T
         + sp.Matrix([V]).jacobian(q).T)
    k_q = pose(list(q))
    J = k_q.jacobian(q)
    s, sd = sp.Matrix([th, ps]), sp.Matrix([thd, psd])
    G = Gamma(th, ps)
    T = G.jacobian(s)
    T_D, T_K = T[:, 0], T[:, 1]
    W = sp.diag(1, 1, alpha**2)
    Y_A = default_Y_A(T_D, T_K, W)
    Y_R = T_D.cross(T_K)
    # the plant: Lagrange in (q, theta, psi) with the multiplier F for k(q) - Gamma(s) = 0
    t = sp.Symbol("t")
    fq = [sp.Function(f"q{i}")(t) for i in range(3)]
    fth, fps = sp.Function("theta")(t), sp.Function("psi")(t)
    coords = [*fq, fth, fps]
    velocities = [c.diff(t) for c in coords]
    v_points = [p.diff(t) for p in chain(fq)]
    phi_dot = sum(velocities[:3], sp.Integer(0))
    kinetic = (sum((mi * (v.T * v)[0] for mi, v in zip(masses, v_points, strict=True)),
                   sp.Integer(0)) + I_g * phi_dot**2 + I_c * velocities[3]**2) / 2
    potential = g * sum((mi * p[1] for mi, p in zip(masses, chain(fq), strict=True)),
                        sp.Integer(0))
    x = unknowns(3, 3, 1, 1)
    F = x.F
    constraint = pose(fq) - Gamma(fth, fps)
    generalized = sp.Matrix([*x.u, -b_c * velocities[3], 0])
    lagrangian = kinetic - potential
    dummies = [sp.Dummy() for _ in coords]
    rows = []
    for i, (c, v) in enumerate(zip(coords, velocities, strict=True)):
        p_i = lagrangian.subs(v, dummies[i]).diff(dummies[i]).subs(dummies[i], v)
        rows.append(p_i.diff(t) - lagrangian.diff(c) - generalized[i]
                    + (constraint.diff(c).T * F)[0])
    rows += list(constraint.diff(t, 2))
    # functions of t back to symbols: accelerations, then velocities, then positions
    plant = sp.Matrix(rows)
    for values, order in (([*x.q_ddot, *x.s_ddot_D, *x.s_ddot_K], 2), ([*qd, thd, psd], 1),
                          ([*q, th, ps], 0)):
        plant = plant.subs({fc.diff(t, order) if order else fc: v
                            for fc, v in zip(coords, values, strict=True)})
    return Interaction(B, n, J, _velocity_product(k_q, q, qd), T_D, T_K,
                       _velocity_product(G, s, sd), Y_A, Y_R, sp.Matrix([I_c]),
                       sp.Matrix([b_c * thd]), plant)


__all__ = ["PERTURBATIONS_20", "PERTURBATIONS_22", "RIGHT_INVERSES", "Interaction", "References",
           "Unknowns",
           "closed_loop", "crank", "cross_paper_000", "default_Y_A", "derive_10", "derive_11",
           "error_equations", "generic", "law_20", "law_22", "model_10", "model_11",
           "null_space_term", "open_loop", "plant_rows", "references", "rule_properties",
           "solve_plant", "unknowns"]
