"""Real contact (docs/real-contact.md) in sympy: the closed loops of ``tick_000_real``.

- ``friction_closed_loop(r)``: paper 000's plant (13)-(16) with a tangential wrench f_fr added
  to the contact wrench (f_c = N alpha + f_fr, f_fr outside range N: friction), under (21) with
  the compensation f_c_cmd = Omega_f(A) f_c_u + Omega_f(Lambda_rel) f_t, in dimension 3 as
  ``closed_loop.featherstone_22_25``. Claims, for any f_t:
      (R3a)  N alpha = Omega_f(A) f_c_u + Omega_f(Lambda_rel) (f_t - f_fr),
      (R3b)  thetadot' = Omega_m(B) thetadot'_u - Lambda_rel^-1 Omega_f_bar(Lambda_rel) f_fr,
  so f_t = f_fr restores (25) exactly and the motion does not depend on f_t; with f_t = 0
  the friction's projection Omega_f(Lambda_rel) f_fr lands on the force-controlled directions.
- ``friction_metric(r, m)``: Fig. 5's filter alpha_meas = (N^T P N)^-1 N^T P f' (P = W^-1 SPD)
  ignores a friction wrench F phi (F: 6 x m) for every phi iff N^T P F = 0. For X = [N F] of
  full column rank r + m <= 6, W = X X^T + (1 - X X^+) is SPD with
      (R3c)  N^T W^-1 F = 0,  (N^T W^-1 N)^-1 N^T W^-1 = [1_r 0] (X^T X)^-1 X^T,
  the N part of the least-squares fit f' = N alpha + F phi; W = 1 misses it (N^T F != 0 for
  friction away from o). Necessity (in words, docs/real-contact.md): v = N a = F b gives
  v^T P v = a^T N^T P F b = 0, so range N and range F meet only in 0, and r + rank F <= 6.
- ``vertex_friction_rank(tangents)``: two vertex contacts (p_i, n_i), the friction wrenches
  [t; p_i x t]: with two tangents per vertex [N F] (6 x 6) is singular for every geometry
  (the force along p_1 - p_2 acts through both vertices): (R3d) det = 0; with one tangent per
  vertex along its slip it has rank 4 except when the slip is the projection of the axis
  p_1 - p_2 on both faces (the rod sliding along itself), where it has rank 3.
- ``compliant_force_loop()``: one force-controlled direction on a compliant contact (spring
  k_e, damper b_e: alpha = k_e x + b_e x_dot, x the penetration along N_i), the robot along
  it x_ddot = phi (alpha_cmd - alpha) (phi = N_i^T Lambda_rel^-1 N_i, the decoupled law's
  closed loop (21) with thetadot'_comm in range T), alpha_cmd = alpha_d + k_p e + k_i z
  - d x_dot + k (x_ref - x), z_dot = e = alpha_d - alpha. Characteristic polynomial
      s^3 + phi (d + (1 + k_p) b_e) s^2 + phi ((1 + k_p) k_e + k + k_i b_e) s + phi k_i k_e
  and its Hurwitz conditions; with d = b_e = 0 (Fig. 5 on an undamped spring) the s^2
  coefficient is zero: no gains make it asymptotically stable.
- ``sampled_damping()``: a free direction (no contact, or held = 0) under the damping and
  stiffness held over a tick (zero-order hold, exact for the double integrator): x+ = x + dt v
  + dt^2 a / 2, v+ = v + dt a, a = -phi (k x + d v); Schur conditions phi d dt < 2 and
  k dt < 2 d (k > 0); the generated ``stability`` condition of ``tick_000_real``.
"""

from __future__ import annotations

import sympy as sp

from .closed_loop import (
    Build,
    Point,
    _symmetric,
    _vector,
    contact_basis_3,
    evaluate,
    hurwitz_conditions,
    linear_system,
    omega_f,
    omega_f_bar,
    omega_m,
    schur_conditions,
)

phi, k_e, b_e, k_p, k_i, d, k, dt = sp.symbols("phi k_e b_e k_p k_i d k dt", real=True)


def friction_closed_loop(r: int) -> tuple[Build, list[sp.Expr]]:
    """(build, variables) for ``closed_loop.vanishes_on``: the residuals of (R3a), (R3b)
    (module docstring) on the plant (13)-(16) with friction, and "(25) without f_t": the
    uncompensated law's force error against Omega_f(A) f_c_u, which must not vanish."""
    N, T = contact_basis_3(r)
    L0_inv, Phi_e = _symmetric("L0i", 3), _symmetric("Phi", 3)
    A, B = _symmetric("A", 3), _symmetric("B", 3)
    mu_p, Tdb, b = _vector("mu_p", 3), _vector("Tdb", 3), _vector("b_e", 3)
    th_u, fc_u, f_fr, f_t = (_vector(n, 3) for n in ("thu", "fcu", "ffr", "ft"))
    variables = [*N, *T, *L0_inv, *Phi_e, *A, *B, *mu_p, *Tdb, *b, *th_u, *fc_u, *f_fr, *f_t]
    x = sp.Matrix(sp.symbols("x0:12"))  # theta_dot, a_e, (beta_dot, alpha), f_c
    th_dot, a_e, f_c = x[0:3, :], x[3:6, :], x[9:12, :]
    beta_dot, alpha = x[6:9 - r, :], x[9 - r:9, :]

    def build(p: Point) -> dict[str, sp.Matrix]:
        v = {name: sp.Matrix(M).applyfunc(lambda e: evaluate(e, p)) for name, M in {
            "N": N, "T": T, "L0i": L0_inv, "Phi": Phi_e, "A": A, "B": B, "mu_p": mu_p,
            "Tdb": Tdb, "b_e": b, "thu": th_u, "fcu": fc_u, "ffr": f_fr, "ft": f_t}.items()}
        Nv, Tv = v["N"], v["T"]
        L0i, Phi = v["L0i"] * v["L0i"].T, v["Phi"] * v["Phi"].T
        Av, Bv = v["A"] * v["A"].T, v["B"] * v["B"].T
        L0 = L0i.inv()
        L_rel_inv = L0i + Phi
        L_rel = L_rel_inv.inv()
        th_comm = omega_m(Tv, Bv) * v["thu"]
        f_cmd_A = omega_f(Nv, Av) * v["fcu"]

        def close(f_t_value: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
            fcc = f_cmd_A + omega_f(Nv, L_rel) * f_t_value
            f = v["mu_p"] + L0 * (v["Tdb"] + v["b_e"]) + L0 * th_comm + L0 * L_rel_inv * fcc
            rows = sp.Matrix([*(L0 * th_dot + v["mu_p"] + f_c - f),               # (13)
                              *(a_e - Phi * f_c - v["b_e"]),                      # (14)
                              *(th_dot - a_e - v["Tdb"] - Tv * beta_dot),         # (15)
                              *(f_c - Nv * alpha - v["ffr"])])                    # friction
            Am, bm = linear_system(rows, list(x))
            sol = Am.LUsolve(bm)
            return sol[0:3, :] - sol[3:6, :] - v["Tdb"], Nv * sol[9 - r:9, :]

        th_p, n_alpha = close(v["ft"])
        _, n_alpha_0 = close(sp.zeros(3, 1))
        return {"(R3a)": n_alpha - (f_cmd_A + omega_f(Nv, L_rel) * (v["ft"] - v["ffr"])),
                "(R3b)": th_p - (th_comm - L_rel_inv * omega_f_bar(Tv, L_rel) * v["ffr"]),
                "(25) without f_t": n_alpha_0 - f_cmd_A}

    return build, variables


def _wrench(p: sp.Matrix, f: sp.Matrix) -> sp.Matrix:
    """[f; p x f] (6): a force f through p, about o."""
    return sp.Matrix([*f, *p.cross(f)])


def friction_metric(r: int, m: int) -> tuple[Build, list[sp.Expr]]:
    """(build, variables) for ``closed_loop.vanishes_on``: N (6 x r), F (6 x m) generic,
    r + m <= 6; residuals of (R3c) (module docstring), "W SPD" (0 iff the leading minors of
    W are positive) and "W = 1 ignores F" (N^T F, which must not vanish)."""
    if r + m > 6:
        raise ValueError(f"r + m = {r + m} > 6: no metric ignores the friction (R3c)")
    N = sp.Matrix(6, r, lambda i, j: sp.Symbol(f"N{i}{j}", real=True))
    F = sp.Matrix(6, m, lambda i, j: sp.Symbol(f"F{i}{j}", real=True))
    variables = [*N, *F]

    def build(p: Point) -> dict[str, sp.Matrix]:
        Nv, Fv = N.applyfunc(lambda e: evaluate(e, p)), F.applyfunc(lambda e: evaluate(e, p))
        X = Nv.row_join(Fv)
        G_inv = (X.T * X).inv()
        W = X * X.T + sp.eye(6) - X * G_inv * X.T
        P = W.inv()
        filt = (Nv.T * P * Nv).inv() * Nv.T * P
        spd = all(W[:k, :k].det() > 0 for k in range(1, 7))
        return {"(R3c) N^T W^-1 F": Nv.T * P * Fv,
                "(R3c) least squares": filt - (G_inv * X.T)[:r, :],
                "W SPD": sp.Matrix([0 if spd else 1]),
                "W = 1 ignores F": Nv.T * Fv}

    return build, variables


def vertex_friction_rank(tangents: str) -> tuple[Build, list[sp.Expr]]:
    """(build, variables): two vertices p_i with normals n_i (generic), X = [N F]; tangents =
    "two": F_i = [t; p_i x t] for t = n_i x e, n_i x (n_i x e) (e generic), residual (R3d)
    det X; "slip": one tangent per vertex, t_i = (1 - n_i n_i^T / |n_i|^2) s (s a generic
    slip velocity of both ends, a translation), residual "rank 4" (0 iff rank X = 4) and
    "axial slip": s = p_1 - p_2, rank X - 3 (0 iff rank 3)."""
    p1, p2, n1, n2, e, s = (_vector(n, 3) for n in ("p1_", "p2_", "n1_", "n2_", "e_", "s_"))
    variables = [*p1, *p2, *n1, *n2, *e, *s]

    def build(pt: Point) -> dict[str, sp.Matrix]:
        P1, P2, N1, N2, E, S = (v.applyfunc(lambda x: evaluate(x, pt))
                                for v in (p1, p2, n1, n2, e, s))
        N = _wrench(P1, N1).row_join(_wrench(P2, N2))

        def slip(p: sp.Matrix, n: sp.Matrix, v: sp.Matrix) -> sp.Matrix:
            return _wrench(p, v - n * n.dot(v) / n.dot(n))

        if tangents == "two":
            cols = [_wrench(P, Nn.cross(E)) for P, Nn in ((P1, N1), (P2, N2))]
            cols += [_wrench(P, Nn.cross(Nn.cross(E))) for P, Nn in ((P1, N1), (P2, N2))]
            return {"(R3d) det [N F]": sp.Matrix([N.row_join(sp.Matrix.hstack(*cols)).det()])}
        X = N.row_join(slip(P1, N1, S)).row_join(slip(P2, N2, S))
        axial = N.row_join(slip(P1, N1, P1 - P2)).row_join(slip(P2, N2, P1 - P2))
        return {"rank 4": sp.Matrix([X.rank() - 4]), "axial slip": sp.Matrix([axial.rank() - 3])}

    return build, variables


def compliant_force_loop() -> tuple[sp.Expr, list[sp.Expr]]:
    """(characteristic polynomial in s, Hurwitz conditions) of the module docstring's
    compliant loop, the polynomial derived from the loop's equations (not stated)."""
    s = sp.Symbol("s")
    x, z = sp.Function("x"), sp.Function("z")
    t = sp.Symbol("t")
    alpha = k_e * x(t) + b_e * x(t).diff(t)
    e = -alpha  # alpha_d and x_ref enter only the equilibrium
    alpha_cmd = k_p * e + k_i * z(t) - d * x(t).diff(t) - k * x(t)
    rows = [x(t).diff(t, 2) - phi * (alpha_cmd - alpha), z(t).diff(t) - e]
    X, Z = sp.symbols("X Z")
    laplace = {x(t).diff(t, 2): s**2 * X, x(t).diff(t): s * X, x(t): X,
               z(t).diff(t): s * Z, z(t): Z}
    eqs = [sp.expand(r.subs(laplace)) for r in rows]
    M = sp.Matrix(eqs).jacobian(sp.Matrix([X, Z]))
    poly = sp.expand(M.det())
    poly = sp.expand(poly / sp.Poly(poly, s).LC())
    return poly, hurwitz_conditions(poly, s)


def sampled_damping() -> tuple[sp.Matrix, sp.Expr, list[sp.Expr]]:
    """(A, det(zI - A), Schur conditions) of the free direction under damping d and stiffness
    k held over a tick (module docstring)."""
    x, v = sp.symbols("x v", real=True)
    a = -phi * (k * x + d * v)
    step = sp.Matrix([x + dt * v + dt**2 * a / 2, v + dt * a])
    A = step.jacobian(sp.Matrix([x, v]))
    zs = sp.Symbol("z")
    poly = sp.expand((zs * sp.eye(2) - A).det())
    return A, poly, schur_conditions(poly, zs)


__all__ = ["b_e", "compliant_force_loop", "d", "dt", "friction_closed_loop", "friction_metric",
           "k", "k_e", "k_i", "k_p", "phi", "sampled_damping", "vertex_friction_rank"]
