"""Paper 003 (De Luca, Manes) and the closed-loop mechanism derive/proofs/closed_loop.py.

The plants are derived on their own (003: (8), (9) as rows, or Lagrange's equations of a 3R
arm turning a crank; 000: (13)-(16)) and solved for their unknowns; the claims are compared
with the solution. Residuals too large to simplify symbolically (nested inverses: Lambda_0,
Lambda_rel, the plant's solution) are decided exactly in rational arithmetic at seeded random
points (``vanishes_on``: one nonzero value proves a residual nonzero, zero at every point
proves it zero with probability 1); the elimination (A1)-(A8), the rule for Y_A and the
cross-paper identities are also exact symbolic identities where cheap (``exact=True``). Every
proof has a perturbation that makes it fail.
"""

from __future__ import annotations

import dataclasses
import functools

import pytest
import sympy as sp

from hybridgen.derive.proofs import de_luca_manes as dlm
from hybridgen.derive.proofs.closed_loop import (
    FEATHERSTONE_PERTURBATIONS,
    characteristic_polynomial,
    component_conditions,
    discrete_force_loop_condition,
    error_dynamics,
    featherstone_22_25,
    hurwitz_conditions,
    linear_system,
    nonsingular_at,
    rational_point,
    schur_conditions,
    vanishes,
    vanishes_on,
)

POINTS = 6
SYSTEMS = ["generic", "generic redundant n = 4", "generic with the rule", "crank"]


@functools.cache
def _system(name: str) -> dlm.Interaction:
    return {"generic": lambda: dlm.generic(3), "generic redundant n = 4": lambda: dlm.generic(4),
            "generic with the rule": lambda: dlm.generic(3, rule=True),
            "crank": dlm.crank}[name]()


# --- the mechanism -----------------------------------------------------------------------------

def test_vanishes_decides_zero_and_nonzero():
    a, b, x = sp.symbols("a b x", real=True)
    assert vanishes(sp.sin(a + b) - sp.sin(a) * sp.cos(b) - sp.cos(a) * sp.sin(b), exact=True)
    assert vanishes(sp.Matrix([(a + b)**2 - a**2 - 2 * a * b - b**2, 1 / (1 + x**2)
                               - 1 / (1 + x**2)]), exact=True)
    assert not vanishes(sp.sin(a + b) - sp.sin(a) * sp.cos(b) + sp.cos(a) * sp.sin(b))
    assert not vanishes(x * (x - 1) * (x + 1))
    assert not vanishes(sp.sin(x)**2 + sp.cos(x)**2 - 1 + a * 10**-30)


def test_hurwitz_and_schur_conditions():
    """s^2 + k_v s + k_p: 1, k_v, k_v k_p > 0 (k_p, k_v > 0); the cubic's a b - c > 0;
    z + k: |k| < 1."""
    s, z, kp, kv, k, a, b, c = sp.symbols("s z k_p k_v k a b c", real=True)
    assert hurwitz_conditions(s**2 + kv * s + kp, s) == [1, kv, kp * kv]
    cubic = hurwitz_conditions(s**3 + a * s**2 + b * s + c, s)
    assert [sp.expand(e) for e in cubic] == [1, a, a * b - c, a * b * c - c**2]
    assert schur_conditions(z + k, z) == [1 - k, k + 1]
    # the conditions decide stability: sampled gains against the roots
    for kp_v, kv_v in [(4, 1), (4, -1), (-4, 1), (1, 3), (sp.Rational(1, 10), 0)]:
        roots = sp.Poly(s**2 + kv_v * s + kp_v, s).nroots()
        stable = all(sp.re(x) < 0 for x in roots)
        conditions = [c.subs({kp: kp_v, kv: kv_v}) for c in hurwitz_conditions(
            s**2 + kv * s + kp, s)]
        assert all(c > 0 for c in conditions) == stable


def test_force_loop_late_measurement_needs_spectral_radius_below_one():
    """lambda_ref = lambda_des + K_F (lambda_des - lambda_m), lambda_m one sample late:
    e[k] = -K_F e[k - 1]; diagonal K_F: -1 < k_i < 1 per component; symmetric K_F (2 x 2):
    det(I - K_F) > 0, 1 - det K_F > 0, det(I + K_F) > 0, i.e. both eigenvalues in (-1, 1)."""
    k0, k1, p, q, r = sp.symbols("k0 k1 p q r", real=True)
    A, poly, conditions = discrete_force_loop_condition(sp.diag(k0, k1), late=True)
    assert A == -sp.diag(k0, k1)
    assert sorted(map(str, conditions)) == sorted(map(str, [[1 - k0, k0 + 1], [1 - k1, k1 + 1]]))
    K = sp.Matrix([[p, q], [q, r]])
    _, poly, (conditions,) = discrete_force_loop_condition(K, late=True)
    expected = [(sp.eye(2) - K).det(), 2 * (1 - K.det()), 2 * (1 - K.det()) * (sp.eye(2) + K).det()]
    assert all(sp.expand(c - e) == 0 for c, e in zip(conditions, expected, strict=True))
    # the conditions hold exactly inside the spectral-radius-one set: sample eigenvalue pairs
    for l1, l2 in [(sp.Rational(9, 10), sp.Rational(-9, 10)), (sp.Rational(11, 10), 0),
                   (sp.Rational(1, 2), sp.Rational(-3, 2)), (sp.Rational(3, 2), 2)]:
        values = [c.subs({p: l1, q: 0, r: l2}) for c in conditions]
        assert all(v > 0 for v in values) == (abs(l1) < 1 and abs(l2) < 1)


def test_force_loop_exact_measurement_needs_I_plus_K_F_nonsingular():
    """lambda_m = lambda: (I + K_F) e = 0, so e = 0 iff det(I + K_F) != 0."""
    k0, k1 = sp.symbols("k0 k1", real=True)
    C, det, _ = discrete_force_loop_condition(sp.diag(k0, k1), late=False)
    assert C == sp.eye(2) + sp.diag(k0, k1) and det == (k0 + 1) * (k1 + 1)


# --- paper 000's (22)-(25) ---------------------------------------------------------------------

@pytest.mark.parametrize("r", [1, 2])
def test_000_law_21_on_the_contact_model_gives_22_to_25(r):
    """000's (13)-(16) solved under (21) for generic SPD Lambda_0^-1, Phi_e, A, B (3 x 3, rank
    r contact): theta' and f_c are (22), (23) for any commands and (24), (25) for filtered ones."""
    assert all(vanishes_on(*featherstone_22_25(r), points=POINTS).values())


@pytest.mark.parametrize("r", [1, 2])
@pytest.mark.parametrize("perturb", FEATHERSTONE_PERTURBATIONS)
def test_000_proof_fails_for_a_wrong_law_or_unfiltered_commands(perturb, r):
    """Without Lambda_0 Lambda_rel^-1 on f_ccomm every one of (22)-(25) fails; unfiltered
    commands leave (22), (23) true and break (24), (25)."""
    result = vanishes_on(*featherstone_22_25(r, perturb), points=POINTS)
    failing = {"no_Lambda_rel": {"(22)", "(23)", "(24)", "(25)"}, "unfiltered": {"(24)", "(25)"}}
    assert {k for k, v in result.items() if not v} == failing[perturb]


# --- paper 003: the rule for Y_A, (A1)-(A8), (10), (11) -----------------------------------------

def test_rule_for_Y_A():
    """T_K^T Y_A = 0, Y_A^T W^-1 Y_R = 0, T_D^T Y_A = I (and T^T Y_R = 0 for Y_R = T_D x T_K):
    exact for a generic diagonal W, at rational points for a generic symmetric W."""
    assert all(vanishes(v, exact=True) for v in dlm.rule_properties().values())
    assert all(vanishes(v, points=POINTS) for v in dlm.rule_properties(symmetric_W=True).values())


def test_rule_normalisation_is_not_automatic():
    """Without the factor (T_Dp^T W T_Dp)^-1, Y_A = W T_Dp is still orthogonal to T_K but has
    T_D^T Y_A != 1: the factor is what makes lambda_A the generalised force on s_D."""
    T_D, T_K = sp.Matrix(sp.symbols("tD0:3")), sp.Matrix(sp.symbols("tK0:3"))
    W = sp.diag(*sp.symbols("w0:3", positive=True))
    unnormalised = W * (T_D - T_K * (T_K.T * W * T_K).inv() * T_K.T * W * T_D)
    assert vanishes(T_K.T * unnormalised) and not vanishes(T_D.T * unnormalised - sp.eye(1))


def test_derive_A1_to_A5_gives_the_corrected_Q_and_m():
    """Eliminating q'' (8a), s_D'' (8b), F = Y lambda in J q'' + J'q' = T s'' + T's' gives
    exactly Q of (A5) and m = J'q' - T's' - J B^-1 n + T_D B_E^-1 n_E (A4 with J'q' for J'q
    and '-' for '+ -'): exact, generic 3 x 3 symbols."""
    c = _system("generic")
    Q, m = dlm.derive_10(c)
    Q0, m0 = dlm.model_10(c)
    assert vanishes(Q - Q0, exact=True) and vanishes(m - m0, exact=True)


def test_derive_A6_to_A8_gives_Q_hat_and_m_hat():
    """(A6) in (10a) gives Q^ of (A8) and m^ of (A7) (J'q' for J'q); Q^ exact, m^ at points."""
    c = _system("generic")
    Q_hat, m_hat = dlm.derive_11(c)
    Q0, m0 = dlm.model_11(c)
    assert vanishes(Q_hat - Q0, exact=True) and vanishes(m_hat - m0, points=POINTS)


@pytest.mark.parametrize("system", SYSTEMS)
def test_plant_solution_obeys_10_and_11(system):
    """For any u, the plant's unique solution (q'', s'', F) satisfies F = Y lambda (6b), (10a),
    (10b), (11a), (11b) with the m, m^ above. For the crank the plant is Lagrange's equations
    with a multiplier for k(q) = Gamma(s), derived without the model's B, n, J."""
    assert all(vanishes_on(*dlm.open_loop(_system(system)), points=POINTS).values())


@pytest.mark.parametrize("system", ["generic", "crank"])
def test_opposite_sign_of_the_velocity_terms_of_m_fails(system):
    """m with T's' - J'q' (the opposite sign) violates (10a) and (11a) on the plant."""
    result = vanishes_on(*dlm.open_loop(_system(system), velocity_sign=-1), points=POINTS)
    assert not result["(10a)"] and not result["(11a)"]


def test_erratum_J_dot_q_for_J_dot_q_dot_fails_on_the_crank():
    """(A3), (A4), (A7) print J'q; with J'q (J' = sum_i dJ/dq_i q_i') in m the crank's plant
    violates (10a): the term is the velocity product J'q'."""
    c = _system("crank")
    q, qd = sp.Matrix(sp.symbols("q0:3", real=True)), sp.Matrix(sp.symbols("qd0:3", real=True))
    J_dot = sum((c.J.diff(qi) * qdi for qi, qdi in zip(q, qd, strict=True)), sp.zeros(3, 3))
    wrong = dataclasses.replace(c, J_dot_q_dot=J_dot * q)
    assert not vanishes_on(*dlm.open_loop(wrong), points=POINTS)["(10a)"]


@pytest.mark.parametrize("system", ["generic", "crank"])
def test_plant_Q_and_Q_hat_are_nonsingular(system):
    """The plant's matrix in (q'', s'', F) and Q, Q^ are nonsingular at a generic instant (the
    paper's claim for T and J^T Y_R of full rank): the solutions above are unique."""
    c = _system(system)
    x = dlm.unknowns(*c.dims)
    A, _ = linear_system(dlm.plant_rows(c, x), x.all())
    assert nonsingular_at(A)
    point = rational_point(c.variables(), 1)
    at = c.at(point)
    assert dlm.model_10(at)[0].det() != 0 and dlm.model_11(at)[0].det() != 0


def test_erratum_Y_has_6_minus_k_columns():
    """Y = [Y_A Y_R] has d + (m - e) = m - k columns (6 - k in space, as lambda in R^(6 - k)),
    not the 6 - e printed in (7); Y_R alone has m - e."""
    for name in SYSTEMS:
        n, m, d, k = _system(name).dims
        Y = sp.Matrix.hstack(_system(name).Y_A, _system(name).Y_R)
        assert Y.shape[1] == m - k and _system(name).Y_R.shape[1] == m - d - k


def test_erratum_17_weighted_pseudo_inverses():
    """(17) prints T^T and Y^T; the minimisers are T^# = (T^T W T)^-1 T^T W and
    Y^# = (Y^T W^-1 Y)^-1 Y^T W^-1: they invert T, Y on their ranges (T^# T = I), T^T does not."""
    c = _system("generic")
    T = sp.Matrix.hstack(c.T_D, c.T_K)
    Y = sp.Matrix.hstack(c.Y_A, c.Y_R)
    W = sp.diag(*sp.symbols("W0:3", positive=True))
    assert vanishes((T.T * W * T).inv() * T.T * W * T - sp.eye(2))
    assert vanishes((Y.T * W.inv() * Y).inv() * Y.T * W.inv() * Y - sp.eye(2))
    assert not vanishes(T.T * T - sp.eye(2))


# --- the decoupling laws (20), (22) --------------------------------------------------------------

@pytest.mark.parametrize("system", SYSTEMS)
def test_law_20_gives_21(system):
    """u of (20) (with the right inverse J^T Lambda_0 and any null-space tau_0) on the plant:
    lambda_A = lambda_A,ref, lambda_R = lambda_R,ref, s_K'' = a_K,ref and the environment's
    s_D'' = B_E^-1 (T_D^T Y_A lambda_A,ref - n_E)."""
    assert all(vanishes_on(*dlm.closed_loop(_system(system), "20"), points=POINTS).values())


@pytest.mark.parametrize("system", SYSTEMS)
def test_law_22_gives_23(system):
    """u of (22) with Q^, m^: s_D'' = a_D,ref, lambda_R = lambda_R,ref, s_K'' = a_K,ref and
    lambda_A = (T_D^T Y_A)^-1 (n_E + B_E a_D,ref)."""
    assert all(vanishes_on(*dlm.closed_loop(_system(system), "22"), points=POINTS).values())


@pytest.mark.parametrize("law", ["20", "22"])
@pytest.mark.parametrize("system", ["generic redundant n = 4", "crank"])
def test_laws_hold_for_another_right_inverse(law, system):
    """"Any right inverse" (after (20)): with (J B^-1)* = B J^T (J J^T)^-1 and its own
    null-space projector the closed loops are still (21) and (23)."""
    result = vanishes_on(*dlm.closed_loop(_system(system), law, right_inverse="B J^+"),
                         points=POINTS)
    assert all(result.values())


FAILING = {"m_sign": {"lambda_A", "lambda_R", "s_K''", "s_D''"},
           "m_hat_sign": {"lambda_A", "lambda_R", "s_K''", "s_D''"},
           "transpose_for_right_inverse": {"lambda_A", "lambda_R", "s_K''", "s_D''"},
           "Q_hat": {"lambda_A", "s_D''"}, "Q": {"lambda_A", "s_D''"}}


@pytest.mark.parametrize(("law", "perturb", "system"), [
    *(("20", p, s) for p in dlm.PERTURBATIONS_20 for s in ("generic", "crank")),
    *(("22", p, s) for p in dlm.PERTURBATIONS_22 for s in ("generic", "crank"))])
def test_decoupling_proofs_fail_for_a_wrong_law(law, perturb, system):
    """-m (or -m^) for m, J^T for the right inverse J^T Lambda_0, Q^ in (20) or Q in (22): the
    residuals named in FAILING do not vanish (Q and Q^ differ only in the dynamic column, so
    lambda_R and s_K'' stay decoupled there)."""
    result = vanishes_on(*dlm.closed_loop(_system(system), law, perturb), points=POINTS)
    assert {k for k, v in result.items() if not v} == FAILING[perturb]


def test_null_space_torque_is_nonzero_and_drops_out():
    """For the redundant n = 4 arm (I - J^T Lambda_0 J B^-1) tau_0 is not zero but J B^-1 maps
    it to zero, so the closed loops above hold for any tau_0."""
    result = vanishes_on(*dlm.null_space_term(_system("generic redundant n = 4")),
                         points=POINTS)
    assert result == {"term": False, "J B^-1 term": True}


# --- the error dynamics of (24)-(26) -------------------------------------------------------------

def test_force_integral_removes_a_constant_model_error():
    """force_control's force integral on (21) with a model error Δ (2 x 2, diagonal K_FA,
    symmetric K_IA): e = −K_IA z − (I + K_FA)⁻¹ Δ, ė = −K_IA e (e^(−K_IA t) whatever K_FA
    and Δ), sampled e[k+1] = (I − dt K_IA) e[k], Schur per component iff 0 < k_I dt < 2;
    K_IA = 0 leaves the proportional −(I + K_FA)⁻¹ Δ."""
    k0, k1, p, q, r, dt = sp.symbols("k0 k1 p q r dt", real=True)
    K_F, K_I = sp.diag(k0, k1), sp.Matrix([[p, q], [q, r]])
    e_of, A, A_d = dlm.force_integral_loop(K_F, K_I, dt)
    z = sp.Matrix(sp.symbols("z0:2", real=True))
    Delta = sp.Matrix(sp.symbols("Delta0:2", real=True))
    assert sp.simplify(e_of - (-K_I * z - (sp.eye(2) + K_F).inv() * Delta)) == sp.zeros(2, 1)
    assert A == -K_I and sp.simplify(A_d - (sp.eye(2) - dt * K_I)) == sp.zeros(2, 2)
    e_off, A_off, _ = dlm.force_integral_loop(K_F, sp.zeros(2, 2), dt)
    assert A_off == sp.zeros(2, 2) and sp.simplify(
        e_off + (sp.eye(2) + K_F).inv() * Delta) == sp.zeros(2, 1)
    kI = sp.symbols("kI0:2", positive=True)
    _, _, A_diag = dlm.force_integral_loop(K_F, sp.diag(*kI), dt)
    zz = sp.Symbol("z")
    conditions = component_conditions(sp.expand((zz * sp.eye(2) - A_diag).det()), zz,
                                      discrete=True)
    assert len(conditions) == 2
    for i, cond in enumerate(conditions):  # inside (0, 2) / dt every condition holds
        for value, inside in ((sp.Rational(1, 2), True), (sp.Rational(5, 2), False)):
            point = {kI[0]: 1000 * value, kI[1]: 1000 * value, dt: sp.Rational(1, 1000)}
            assert all(c.subs(point) > 0 for c in cond) == inside, (i, cond)


def test_force_integral_with_a_late_force_needs_k_i_dt_below_1():
    """The force integral with λ_A measured one sample late (λ_m[k] = λ_A[k−1]): e[k] =
    −(1 + K_F) K_I z[k] − K_F e[k−1] − Δ, the state (e[k−1], z[k]) with det(l I − F) =
    l² − (1 − K_F) l + ((1 + K_F) K_I dt − K_F) per component (diagonal gains, 2 x 2); its
    Schur conditions are Jury's p(1) = (1 + K_F) K_I dt > 0, 1 − p(0) = (1 + K_F)(1 − K_I dt)
    > 0, p(−1) = 2 (1 − K_F) + (1 + K_F) K_I dt > 0: with 1 + K_F > 0, 0 < K_I dt < 1 and
    K_F < (2 + K_I dt) / (2 − K_I dt). At K_F = 0.5, dt = 1 ms: K_I = 800 s^-1 inside, 1200
    and 1500 outside (the KKT plant's divergence), while the same-tick bound is 2000."""
    kF, kI, dt, l = sp.symbols("kF kI dt l", real=True)
    e_of, F = dlm.force_integral_loop_late(sp.Matrix([[kF]]), sp.Matrix([[kI]]), dt)
    e_prev, z, Delta = sp.symbols("e_prev0 z0 Delta0", real=True)
    assert sp.expand(e_of[0] - (-(1 + kF) * kI * z - kF * e_prev - Delta)) == 0
    poly = sp.expand((l * sp.eye(2) - F).det())
    assert sp.expand(poly - (l**2 - (1 - kF) * l + ((1 + kF) * kI * dt - kF))) == 0
    jury = [(1 + kF) * kI * dt, (1 + kF) * (1 - kI * dt), 2 * (1 - kF) + (1 + kF) * kI * dt]
    (conditions,) = component_conditions(poly, l, discrete=True)
    for kF_v in (-1.5, -0.5, 0.0, 0.5, 0.9, 1.2, 2.0):
        for k_v in (-100, 5, 500, 800, 999, 1001, 1200, 1500, 2500):
            point = {kF: sp.Rational(kF_v).limit_denominator(100), kI: k_v,
                     dt: sp.Rational(1, 1000)}
            inside = all(c.subs(point) > 0 for c in jury)
            assert all(c.subs(point) > 0 for c in conditions) == inside, point
            assert inside == (kF_v > -1 and 0 < k_v < 1000
                              and kF_v < (2 + k_v / 1000) / (2 - k_v / 1000)), point
    kF2, kI2 = sp.symbols("kF0:2", real=True), sp.symbols("kI0:2", real=True)
    _, F2 = dlm.force_integral_loop_late(sp.diag(*kF2), sp.diag(*kI2), dt)
    poly2 = sp.expand((l * sp.eye(4) - F2).det())
    assert sp.expand(poly2 - sp.prod(l**2 - (1 - a) * l + ((1 + a) * b * dt - a)
                                     for a, b in zip(kF2, kI2, strict=True))) == 0


def test_force_integral_late_with_non_commuting_gains_is_sampled_not_proved():
    """The per-component Jury region above is proved for commuting (diagonal) K_F, K_I only. For
    symmetric 2 x 2 K_F, K_I that do not commute, the late loop's F (the same derivation,
    general symmetric entries) on 2000 seeded pairs with |eig K_F| < 1 and 0 < eig(dt K_I) < 1
    (rotated apart by a random angle each) has spectral radius < 1 (the review's 200 000 pairs:
    <= 0.99999): evidence, not a proof, that |eig K_F| < 1 with dt lambda_max(K_I) < 1
    suffices there too."""
    import numpy as np

    f, g, dt = sp.symbols("f0:3", real=True), sp.symbols("g0:3", real=True), sp.Symbol("dt")
    K_F = sp.Matrix([[f[0], f[1]], [f[1], f[2]]])
    K_I = sp.Matrix([[g[0], g[1]], [g[1], g[2]]])
    _, F = dlm.force_integral_loop_late(K_F, K_I, dt)
    F_of = sp.lambdify([*f, *g, dt], F, "numpy")
    rng = np.random.default_rng(7)

    def symmetric(low: float, high: float) -> np.ndarray:
        c, s = np.cos(a := rng.uniform(0, np.pi)), np.sin(a)
        R = np.array([[c, -s], [s, c]])
        return R @ np.diag(rng.uniform(low, high, 2)) @ R.T

    worst, non_commuting = 0.0, 0
    for _ in range(2000):
        KF, G = symmetric(-1, 1), symmetric(0, 1)  # G = dt K_I, dt = 1 ms
        non_commuting += np.abs(KF @ G - G @ KF).max() > 1e-3
        F_v = np.array(F_of(KF[0, 0], KF[0, 1], KF[1, 1], *(1e3 * G[[0, 0, 1], [0, 1, 1]]),
                            1e-3), float)
        worst = max(worst, float(np.abs(np.linalg.eigvals(F_v)).max()))
    assert non_commuting > 1500
    assert 0.99 < worst < 1.0, worst

def test_error_dynamics_and_gain_conditions():
    """(21) + (24): e_K'' + K_V e_K' + K_P e_K = 0; (23) + (26): the same with K_PD, K_VD;
    (21) + (24), (25): (I + K_FR) e_lambdaR = 0, (I + K_FA) e_lambdaA = 0. Characteristic
    polynomials det(I s^2 + K_V s + K_P); Routh-Hurwitz per component (diagonal gains, k = 2):
    k_V,i > 0 and k_P,i > 0; the force loops need det(I + K_F) != 0."""
    s = sp.Symbol("s")
    eqs = dlm.error_equations(k=2, d=1, f=1)
    kP, kV = sp.symbols("k_P0:2", real=True), sp.symbols("k_V0:2", real=True)
    assert eqs["e_K"] == [sp.diag(*kP), sp.diag(*kV), sp.eye(2)]
    poly = characteristic_polynomial(eqs["e_K"], s)
    assert sp.factor(poly - (s**2 + kV[0] * s + kP[0]) * (s**2 + kV[1] * s + kP[1])) == 0
    assert sorted(map(str, component_conditions(poly, s))) == sorted(
        map(str, [[1, kV[i], kP[i] * kV[i]] for i in range(2)]))
    kPD, kVD = sp.symbols("k_PD0 k_VD0", real=True)
    assert hurwitz_conditions(characteristic_polynomial(eqs["e_D"], s), s) == [1, kVD, kPD * kVD]
    for name, gain in (("e_lambdaR", "k_FR0"), ("e_lambdaA", "k_FA0")):
        (C,) = eqs[name]
        assert C == sp.Matrix([1 + sp.Symbol(gain, real=True)])


def test_error_dynamics_rejects_a_forcing_term():
    """A residual with a term that is not in the errors is not an autonomous error ODE."""
    e, ed, a = sp.symbols("e ed a", real=True)
    assert error_dynamics(sp.Matrix([ed + 2 * e]), [[e], [ed]]) == [sp.Matrix([2]),
                                                                     sp.Matrix([1])]
    with pytest.raises(ValueError, match="homogeneous"):
        error_dynamics(sp.Matrix([ed + 2 * e + a]), [[e], [ed]])


# --- cross-paper ----------------------------------------------------------------------------------

def test_cross_paper_Q_is_000s_relative_inertia():
    """Q = [Lambda_rel^-1 Y_A, Lambda^-1 Y_R, T_K] = [Lambda_rel^-1 Y, T_K] with 000's
    Lambda_rel^-1 = Lambda_0^-1 + Phi_e, Phi_e = T_D B_E^-1 T_D^T; m + J B^-1 u = 000's
    Lambda_0^-1 f'; Q^ = Q diag((T_D^T Y_A)^-1 B_E, I) (exact, generic symbols)."""
    assert all(vanishes(v, exact=True) for v in dlm.cross_paper_000(_system("generic")).values())
