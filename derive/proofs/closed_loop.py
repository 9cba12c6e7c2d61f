"""The closed-loop proof mechanism (sympy): a law composed with a plant derived on its own,
residuals decided zero or not, the error dynamics they leave and the gains' conditions.

A proof in derive/proofs/ has three parts, each a function here:

1. the plant's equations as rows (``rows = 0``), written without the law (Lagrange's equations
   with multipliers, or a paper's model equations);
2. ``compose(rows, substitutions)``: the law and the claimed closed-loop solution substituted
   into the rows; the claim holds iff every residual vanishes (``vanishes``), and the plant's
   solution is unique iff its matrix in the unknowns is nonsingular (``nonsingular_at``);
3. ``error_dynamics`` reads the linear error ODE  C_0 e + C_1 e' + ... + C_p e^(p) = 0  off a
   residual, ``characteristic_polynomial`` is det(sum C_i s^i), ``hurwitz_conditions`` its
   Routh-Hurwitz minors (all > 0 <=> every root in Re s < 0), ``schur_conditions`` the same for
   |z| < 1 (sampled loops, by z = (1 + w)/(1 - w)), ``discrete_force_loop_condition`` the force
   loop lambda = lambda_ref = lambda_des + K_F (lambda_des - lambda_m).

For nonlinear loops (Lyapunov): ``time_derivative`` differentiates along a flow given as rates
(state right-hand sides and model identities such as B' = C + C^T), ``affine_state_space``
splits an affine flow about a claimed solution into A and a remainder (zero iff the claim is a
solution), ``quadratic_form_matrix`` reads the symmetric matrix of a quadratic form and
``sylvester_conditions`` its leading principal minors.

Matrix gains: for diagonal K_P, K_V (or any commuting symmetric pair, which one orthogonal
change of coordinates diagonalises simultaneously) det(I s^2 + K_V s + K_P) is the product of
the components' s^2 + k_v,i s + k_p,i, so the conditions are the components' (k_v,i > 0,
k_p,i > 0): ``component_conditions`` factors the polynomial and applies ``hurwitz_conditions``
to each factor. For non-commuting gains SPD K_P, K_V still suffice (Lyapunov), not derived here.

Deciding zero: ``vanishes`` evaluates the residual exactly (rational arithmetic) at seeded
random points, sines and cosines replaced by rational points of the unit circle
(c, s) = ((1 - t^2)/(1 + t^2), 2t/(1 + t^2)): one nonzero value proves the residual nonzero;
zero at every point proves it zero with probability 1 (Schwartz-Zippel). With ``exact=True``
a zero verdict is confirmed by ``trig_remainder``, a canonical form (zero iff the expression
vanishes identically), which is slower on large residuals.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Mapping, Sequence

import sympy as sp

Point = Mapping[sp.Basic, sp.Rational]
Build = Callable[[Point], Mapping[str, sp.MatrixBase]]
"""A residual builder for ``vanishes_on``: name -> residual evaluated at a rational point."""


def trig_remainder(e: sp.Expr) -> sp.Expr:
    """A canonical remainder of e, zero iff e vanishes identically: sines and cosines of sums
    expanded, each angle's sin and cos replaced by symbols s, c, the numerator of the single
    fraction reduced modulo s^2 + c^2 - 1 (one relation per angle, in disjoint variables, so
    they form a Groebner basis and the remainder is unique)."""
    e = sp.expand_trig(sp.sympify(e))
    angles = sorted({f.args[0] for f in e.atoms(sp.sin, sp.cos)}, key=str)
    if any(not a.is_Symbol for a in angles):
        raise ValueError(f"not an expression in sines and cosines of symbols: {angles}")
    subs, relations = {}, []
    for a in angles:
        sa, ca = sp.symbols(f"s_{a} c_{a}", real=True)
        subs.update({sp.sin(a): sa, sp.cos(a): ca})
        relations.append(sa**2 + ca**2 - 1)
    e = e.xreplace(subs)
    gens = sorted(e.free_symbols | {g for r in relations for g in r.free_symbols}, key=str)
    if not gens:
        return e
    field, *_ = sp.field(gens, sp.QQ)
    numerator = field.from_expr(e).numer
    if numerator == 0 or not relations:
        return numerator.as_expr()
    ring = numerator.ring
    return numerator.rem([ring.from_expr(r) for r in relations]).as_expr()


def rational_point(expressions: Iterable[sp.Expr], seed: int) -> dict[sp.Basic, sp.Rational]:
    """Seeded random rational values for every free symbol and every sin(x), cos(x) of a
    symbol x in ``expressions`` (sums of angles expanded first by ``evaluate``); sin and cos of
    one angle lie on the unit circle. Values in [-3, 3] \\ {0} with denominators up to 13."""
    rng = random.Random(seed)
    exprs = [sp.expand_trig(sp.sympify(e)) for e in expressions]
    angles = sorted({f.args[0] for e in exprs for f in e.atoms(sp.sin, sp.cos)}, key=str)
    point: dict[sp.Basic, sp.Rational] = {}
    for a in angles:
        t = sp.Rational(rng.randint(1, 12), rng.randint(1, 13)) * rng.choice((-1, 1))
        point[sp.cos(a)] = (1 - t**2) / (1 + t**2)
        point[sp.sin(a)] = 2 * t / (1 + t**2)
    for x in sorted({x for e in exprs for x in e.free_symbols}, key=str):
        point[x] = sp.Rational(rng.randint(1, 39), rng.randint(1, 13)) * rng.choice((-1, 1))
    return point


def evaluate(e: sp.Expr, point: Mapping[sp.Basic, sp.Rational]) -> sp.Expr:
    """e at ``point`` (from ``rational_point``): exact, trig functions first."""
    e = sp.expand_trig(sp.sympify(e))
    trig = {k: v for k, v in point.items() if isinstance(k, sp.sin | sp.cos)}
    plain = {k: v for k, v in point.items() if k.is_Symbol}
    return e.xreplace(trig).xreplace(plain)


def vanishes_on(build: Build, variables: Iterable[sp.Expr], points: int = 4, seed: int = 0
                ) -> dict[str, bool]:
    """For residuals too large to form symbolically (nested inverses, a plant solved for its
    unknowns): ``build(point)`` computes them exactly at a point of ``rational_point(variables)``
    (the system evaluated first, then composed and solved in rational arithmetic). Returns
    name -> True iff the residual is zero at all ``points`` points (a single nonzero value
    proves it nonzero; zero everywhere proves it zero with probability 1). A point where the
    build meets a singular matrix (ZeroDivisionError, ValueError) or a pole is skipped."""
    variables = list(variables)
    zero: dict[str, bool] = {}
    done, k = 0, 0
    while done < points:
        point = rational_point(variables, seed + k)
        k += 1
        try:
            values = build(point)
        except (ZeroDivisionError, ValueError, sp.matrices.exceptions.NonInvertibleMatrixError):
            values = None
        if values is None or any(sp.Matrix(v).has(sp.zoo, sp.nan, sp.oo)
                                 for v in values.values()):
            if k > 10 * points:
                raise ValueError("singular at every sampled point")
            continue
        for name, v in values.items():
            zero[name] = zero.get(name, True) and all(x == 0 for x in sp.Matrix(v))
        done += 1
    return zero


def vanishes(residual: sp.Expr | sp.MatrixBase, points: int = 4, seed: int = 0,
             exact: bool = False) -> bool:
    """True iff the residual (an expression or every entry of a matrix) is identically zero:
    decided at ``points`` seeded rational points (a nonzero value is a proof of nonzero), and,
    with ``exact``, a zero verdict confirmed by the canonical ``trig_remainder``. A residual
    with a pole at a sampled point is moved to the next seed."""
    entries = list(residual) if isinstance(residual, sp.MatrixBase) else [residual]
    entries = [sp.sympify(e) for e in entries if sp.sympify(e) != 0]
    if not entries:
        return True
    at_points = vanishes_on(lambda p: {"r": sp.Matrix([evaluate(e, p) for e in entries])},
                            entries, points, seed)["r"]
    return at_points and (not exact or all(trig_remainder(e) == 0 for e in entries))


def compose(rows: Mapping[str, sp.MatrixBase], substitutions: Mapping[sp.Basic, sp.Expr]
            ) -> dict[str, sp.Matrix]:
    """The plant's rows (name -> column of expressions that the plant sets to zero) with the
    law and the claimed closed-loop solution substituted (simultaneously): name -> residual.
    The claim holds iff ``vanishes`` every residual."""
    return {name: sp.Matrix(r).xreplace(dict(substitutions)) for name, r in rows.items()}


def linear_system(rows: sp.MatrixBase, unknowns: Sequence[sp.Symbol]
                  ) -> tuple[sp.Matrix, sp.Matrix]:
    """(A, b) with rows = A x - b in the unknowns x (rows affine in x)."""
    x = sp.Matrix(unknowns)
    A = sp.Matrix(rows).jacobian(x)
    b = -sp.Matrix(rows).xreplace(dict.fromkeys(unknowns, 0))
    return A, b


def nonsingular_at(A: sp.MatrixBase, seed: int = 0) -> bool:
    """det A nonzero at a seeded rational point, hence not identically zero (the plant's
    solution is unique at generic states, so the rows' zero fixes the claimed solution)."""
    point = rational_point(list(A), seed)
    return sp.Matrix(A).applyfunc(lambda e: evaluate(e, point)).det() != 0


def error_dynamics(residual: sp.MatrixBase, errors: Sequence[sp.MatrixBase]
                   ) -> list[sp.Matrix]:
    """[C_0, ..., C_p] with residual = C_p (sum_i C_p^-1 C_i errors[i]) exactly (errors[i]
    the i-th derivative of the error vector, symbols): the linear error ODE the residual sets
    to zero, made monic (C_p = I returned) when p >= 1; for p = 0 the equation C_0 e = 0 is
    returned as it is. Raises if the residual is not linear and homogeneous in the errors (a
    forcing term left means the errors do not obey an autonomous linear ODE)."""
    r = sp.Matrix(residual)
    coefficients = [r.jacobian(sp.Matrix(e)).applyfunc(sp.simplify) for e in errors]
    rest = r - sum((C * sp.Matrix(e) for C, e in zip(coefficients, errors, strict=True)),
                   sp.zeros(*r.shape))
    if not vanishes(rest.applyfunc(sp.expand), exact=True):
        raise ValueError(f"not a homogeneous linear error equation: remainder {rest}")
    if len(coefficients) > 1:
        lead_inv = coefficients[-1].inv()
        coefficients = [(lead_inv * C).applyfunc(sp.simplify) for C in coefficients]
    return coefficients


def characteristic_polynomial(coefficients: Sequence[sp.MatrixBase], s: sp.Symbol) -> sp.Expr:
    """det(sum_i C_i s^i) of the matrix polynomial of ``error_dynamics``, expanded in s."""
    P = sum((sp.Matrix(C) * s**i for i, C in enumerate(coefficients)),
            sp.zeros(*coefficients[0].shape))
    return sp.expand(P.det())


def hurwitz_conditions(poly: sp.Expr, s: sp.Symbol) -> list[sp.Expr]:
    """[a_0, Delta_1, ..., Delta_n] for p = a_0 s^n + a_1 s^(n-1) + ... + a_n: every root has
    Re s < 0 iff all are > 0 (Routh-Hurwitz, leading coefficient taken positive; the
    all-negative case is -p). Delta_k are the leading principal minors of the Hurwitz matrix
    H_ij = a_(2j - i) (a_k = 0 outside 0..n); each is factored."""
    a = sp.Poly(poly, s).all_coeffs()
    n = len(a) - 1

    def coeff(k: int) -> sp.Expr:
        return a[k] if 0 <= k <= n else sp.Integer(0)

    H = sp.Matrix(n, n, lambda i, j: coeff(2 * (j + 1) - (i + 1)))
    return [sp.factor(a[0])] + [sp.factor(H[:k, :k].det()) for k in range(1, n + 1)]


def schur_conditions(poly: sp.Expr, z: sp.Symbol) -> list[sp.Expr]:
    """Conditions (all > 0) for every root of p(z) to lie in |z| < 1: the Hurwitz conditions of
    (1 - w)^n p((1 + w)/(1 - w)), which maps |z| < 1 onto Re w < 0."""
    w = sp.Symbol("w")
    n = sp.Poly(poly, z).degree()
    mapped = sp.expand(sp.cancel((1 - w)**n * poly.subs(z, (1 + w) / (1 - w))))
    return hurwitz_conditions(mapped, w)


def component_conditions(poly: sp.Expr, s: sp.Symbol, discrete: bool = False
                         ) -> list[list[sp.Expr]]:
    """The Hurwitz (or, ``discrete``, Schur) conditions of each factor of ``poly`` in s: for
    decoupled (diagonal) gains the characteristic polynomial is the product of the
    components' and so are the conditions."""
    _, factors = sp.factor_list(poly, s)
    test = schur_conditions if discrete else hurwitz_conditions
    return [test(f, s) for f, multiplicity in factors if sp.Poly(f, s).degree() > 0]


def discrete_force_loop_condition(K_F: sp.MatrixBase, late: bool
                                  ) -> tuple[sp.Matrix, sp.Expr, list[list[sp.Expr]]]:
    """The force loop lambda[k] = lambda_ref[k] = lambda_des + K_F (lambda_des - lambda_m[k])
    for a constant lambda_des, with the error e = lambda_des - lambda.

    late: lambda_m[k] = lambda[k - 1] (the sensor one sample behind) gives
    e[k] = -K_F e[k - 1]: returns (A = -K_F, det(z I - A), the Schur conditions per factor),
    i.e. spectral radius of K_F < 1 (symmetric K_F: -I < K_F < I, its eigenvalues in (-1, 1)).
    Not late: lambda_m[k] = lambda[k] gives (I + K_F) e = 0: returns (I + K_F, det(I + K_F),
    []), e = 0 iff I + K_F is nonsingular.
    Both are derived from the loop's equation (not stated): the residual of the loop is solved
    for e[k] (late) or read as a linear equation in e (not late)."""
    m = K_F.shape[0]
    lam_des = sp.Matrix(sp.symbols(f"lambda_des0:{m}", real=True))
    e_now = sp.Matrix(sp.symbols(f"e_k0:{m}", real=True))
    e_before = sp.Matrix(sp.symbols(f"e_km0:{m}", real=True))
    lam_now, lam_before = lam_des - e_now, lam_des - e_before
    lam_m = lam_before if late else lam_now
    loop = lam_now - (lam_des + K_F * (lam_des - lam_m))          # = 0
    if not late:
        (C,) = error_dynamics(-loop, [e_now])
        return C, sp.factor(C.det()), []
    solution = sp.solve(list(loop), list(e_now), dict=True)[0]
    A = sp.Matrix([solution[x] for x in e_now]).jacobian(e_before)
    z = sp.Symbol("z")
    poly = sp.expand((z * sp.eye(m) - A).det())
    return A, poly, component_conditions(poly, z, discrete=True)


def time_derivative(e: sp.Expr | sp.MatrixBase, rates: Mapping[sp.Symbol, sp.Expr]
                    ) -> sp.Expr | sp.MatrixBase:
    """de/dt = sum_s (de/ds) rates[s] along a flow: each time-varying symbol s with its rate
    (a state's right-hand side, or a model identity such as (7) B' = C + C^T written entry by
    entry); symbols not in ``rates`` are constants."""
    if isinstance(e, sp.MatrixBase):
        return sp.Matrix(e).applyfunc(lambda x: time_derivative(x, rates))
    e = sp.sympify(e)
    return sp.Add(*[sp.diff(e, s) * r for s, r in rates.items() if e.has(s)])


def affine_state_space(rates: sp.MatrixBase, state: Sequence[sp.Symbol],
                       trajectory: sp.MatrixBase, trajectory_rates: sp.MatrixBase
                       ) -> tuple[sp.Matrix, sp.Matrix]:
    """(A, remainder) of z' = rates(z) about a claimed solution z_e(t) (``trajectory``, its
    time derivative ``trajectory_rates``): for rates affine in z, the deviation z - z_e obeys
    (z - z_e)' = A (z - z_e) + remainder, remainder = rates(z_e) - z_e'; z_e is a solution
    (an equilibrium trajectory) iff the remainder vanishes. Raises if A depends on the state
    (the rates are not affine: linearise first)."""
    z = sp.Matrix(state)
    A = sp.Matrix(rates).jacobian(z)
    if A.free_symbols & set(z):
        raise ValueError("rates not affine in the state")
    at = dict(zip(z, trajectory, strict=True))
    return A, sp.Matrix(rates).xreplace(at) - sp.Matrix(trajectory_rates)


def quadratic_form_matrix(e: sp.Expr, variables: Sequence[sp.Symbol]) -> sp.Matrix:
    """The symmetric M with e = v^T M v (v = ``variables``); raises if e is not a quadratic
    form in v (a constant, linear or higher-order term left)."""
    v = sp.Matrix(variables)
    M = sp.hessian(e, v) / 2
    if M.free_symbols & set(v) or not vanishes(sp.expand(e - (v.T * M * v)[0])):
        raise ValueError("not a quadratic form in the variables")
    return M


def sylvester_conditions(M: sp.MatrixBase) -> list[sp.Expr]:
    """The leading principal minors of a symmetric M, factored: M > 0 iff all are > 0."""
    M = sp.Matrix(M)
    return [sp.factor(M[:k, :k].det()) for k in range(1, M.shape[0] + 1)]


# --- Paper 000, Sec. 5: the closed loop (21) of the contact model (13)-(16) -----------------
# The project's projections (derive/projections.py, Eqs. (5)-(8) of 000):
#   Omega_f(A) = N (N^T A^-1 N)^-1 N^T A^-1,   Omega_f_bar(A) = A T (T^T A T)^-1 T^T,
#   Omega_m(B) = T (T^T B^-1 T)^-1 T^T B^-1,   Omega_m_bar(B) = B N (N^T B N)^-1 N^T.

FEATHERSTONE_PERTURBATIONS = ("no_Lambda_rel", "unfiltered")


def omega_f(N: sp.Matrix, A: sp.Matrix) -> sp.Matrix:
    A_inv = A.inv()
    return N * (N.T * A_inv * N).inv() * N.T * A_inv


def omega_f_bar(T: sp.Matrix, A: sp.Matrix) -> sp.Matrix:
    return A * T * (T.T * A * T).inv() * T.T


def omega_m(T: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    B_inv = B.inv()
    return T * (T.T * B_inv * T).inv() * T.T * B_inv


def omega_m_bar(N: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    return B * N * (N.T * B * N).inv() * N.T


def _symmetric(name: str, m: int) -> sp.Matrix:
    return sp.Matrix(m, m, lambda i, j: sp.Symbol(f"{name}{min(i, j)}{max(i, j)}", real=True))


def _vector(name: str, m: int) -> sp.Matrix:
    return sp.Matrix(sp.symbols(f"{name}0:{m}", real=True))


def contact_basis_3(r: int) -> tuple[sp.Matrix, sp.Matrix]:
    """(N, T) in dimension 3 with N^T T = 0 identically: r = 1, N = t1 x t2; r = 2,
    T = n1 x n2 (t_i, n_i generic symbols)."""
    if r == 1:
        t1, t2 = _vector("t1_", 3), _vector("t2_", 3)
        return t1.cross(t2), sp.Matrix.hstack(t1, t2)
    if r == 2:
        n1, n2 = _vector("n1_", 3), _vector("n2_", 3)
        return sp.Matrix.hstack(n1, n2), n1.cross(n2)
    raise ValueError("r is 1 or 2 in dimension 3")


def featherstone_22_25(r: int, perturb: str | None = None) -> tuple[Build, list[sp.Expr]]:
    """Paper 000's (22)-(25) in dimension 3 (the 6 x 6 structure with rank r = 1, 2), for
    generic SPD Lambda_0^-1, A, B and PD Phi_e (Gram matrices of generic symmetric symbols),
    N, T of ``contact_basis_3``, any commands and bias terms mu_0 + p_0, T_dot beta, b_e.
    Notation: th_dot is 000's end-effector acceleration (vartheta-dot), th_p its theta-dot-prime
    = th_dot - a_e - T_dot beta, beta_dot the unknown of (15).

    The plant is (13)-(16) as they stand, unknowns (th_dot, a_e, beta_dot, alpha, f_c):
        Lambda_0 th_dot + mu_0 + p_0 + f_c = f       (13)      a_e = Phi_e f_c + b_e    (14)
        th_dot - a_e - T_dot beta = T beta_dot       (15)      f_c = N alpha            (16)
    under the law (21) f = mu_0 + p_0 + Lambda_0 (T_dot beta + b_e) + Lambda_0 th_p_comm
    + Lambda_0 Lambda_rel^-1 f_ccomm (f' of Sec. 5 solved for f), Lambda_rel^-1 =
    Lambda_0^-1 + Phi_e. The plant is solved at each rational point and its th_p and f_c
    compared with (22), (23) for any commands, and with (24), (25) for commands filtered by
    Omega_m(B), Omega_f(A). Returns (build, variables) for ``vanishes_on``. Perturbations:
    "no_Lambda_rel" (the law's Lambda_0 Lambda_rel^-1 replaced by 1, i.e. Phi_e ignored),
    "unfiltered" ((24), (25) claimed for the unfiltered commands)."""
    N, T = contact_basis_3(r)
    L0_inv, Phi_e = _symmetric("L0i", 3), _symmetric("Phi", 3)
    A, B = _symmetric("A", 3), _symmetric("B", 3)
    mu_p, Tdb, b_e = _vector("mu_p", 3), _vector("Tdb", 3), _vector("b_e", 3)
    th_comm, fc_comm = _vector("thc", 3), _vector("fcc", 3)
    th_u, fc_u = _vector("thu", 3), _vector("fcu", 3)
    variables = [*N, *T, *L0_inv, *Phi_e, *A, *B, *mu_p, *Tdb, *b_e, *th_comm, *fc_comm,
                 *th_u, *fc_u]
    x = sp.Matrix(sp.symbols("x0:12"))  # theta_dot, a_e, (beta', alpha), f_c
    th_dot, a_e, f_c = x[0:3, :], x[3:6, :], x[9:12, :]
    beta_dot, alpha = x[6:9 - r, :], x[9 - r:9, :]

    def build(p: Point) -> dict[str, sp.Matrix]:
        v = {k: sp.Matrix(M).applyfunc(lambda e: evaluate(e, p)) for k, M in {
            "N": N, "T": T, "L0i": L0_inv, "Phi": Phi_e, "A": A, "B": B, "mu_p": mu_p,
            "Tdb": Tdb, "b_e": b_e, "thc": th_comm, "fcc": fc_comm, "thu": th_u,
            "fcu": fc_u}.items()}
        Nv, Tv = v["N"], v["T"]
        # SPD Lambda_0^-1, A, B and PSD Phi_e: Gram matrices of the sampled symmetric ones
        L0i, Phi = v["L0i"] * v["L0i"].T, v["Phi"] * v["Phi"].T
        Av, Bv = v["A"] * v["A"].T, v["B"] * v["B"].T
        L0 = L0i.inv()
        L_rel_inv = L0i + Phi
        L_rel = L_rel_inv.inv()

        def close(thc: sp.Matrix, fcc: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
            gain = sp.eye(3) if perturb == "no_Lambda_rel" else L0 * L_rel_inv
            f = v["mu_p"] + L0 * (v["Tdb"] + v["b_e"]) + L0 * thc + gain * fcc   # (21)
            rows = sp.Matrix([*(L0 * th_dot + v["mu_p"] + f_c - f),               # (13)
                              *(a_e - Phi * f_c - v["b_e"]),                      # (14)
                              *(th_dot - a_e - v["Tdb"] - Tv * beta_dot),         # (15)
                              *(f_c - Nv * alpha)])                               # (16)
            Am, bm = linear_system(rows, list(x))
            sol = Am.LUsolve(bm)
            return sol[0:3, :] - sol[3:6, :] - v["Tdb"], sol[9:12, :]

        thc, fcc = v["thc"], v["fcc"]
        th_p, fc = close(thc, fcc)
        res = {"(22)": th_p - (omega_m(Tv, L_rel_inv) * thc
                                + L_rel_inv * omega_f_bar(Tv, L_rel) * fcc),
               "(23)": fc - (omega_f(Nv, L_rel) * fcc
                             + L_rel * omega_m_bar(Nv, L_rel_inv) * thc)}
        Om, Of = omega_m(Tv, Bv), omega_f(Nv, Av)
        filtered = perturb != "unfiltered"
        th_p, fc = close(Om * v["thu"] if filtered else v["thu"],
                         Of * v["fcu"] if filtered else v["fcu"])
        res["(24)"] = th_p - Om * v["thu"]
        res["(25)"] = fc - Of * v["fcu"]
        return res

    return build, variables


__all__ = ["FEATHERSTONE_PERTURBATIONS", "Build", "Point", "affine_state_space",
           "characteristic_polynomial",
           "component_conditions", "compose", "contact_basis_3",
           "discrete_force_loop_condition", "error_dynamics", "evaluate", "featherstone_22_25",
           "hurwitz_conditions", "linear_system", "nonsingular_at", "omega_f", "omega_f_bar",
           "omega_m", "omega_m_bar", "quadratic_form_matrix", "rational_point",
           "schur_conditions", "sylvester_conditions", "time_derivative", "trig_remainder",
           "vanishes", "vanishes_on"]
