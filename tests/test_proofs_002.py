"""Paper 002 (Siciliano, parallel force/position control): derive/proofs/siciliano.py.

Symbolic: each law composed with the model (1) (B symmetric symbols, C generic symbols, (7) as
B' = C + C^T) and the plane (14)-(16) (n = R e_3, R rational in three symbols), the claims
decided exactly at seeded rational points (``vanishes``); every claim has a perturbation or a
printed form that makes it fail. Numeric: every derived linear closed loop predicts an
independent numpy simulation of the law on a constant, non-diagonal B with gravity, to 1e-8
(classical Runge-Kutta at 1e-4 s against a scaling-and-squaring exponential: scipy is not a
project dependency); the gain conditions are compared with the eigenvalues of the derived state
matrices at seeded random gains; the bound (5) is measured on a 3-link arm near its elbow
singularity.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
import sympy as sp

from hybridgen.derive.proofs import siciliano as S
from hybridgen.derive.proofs.closed_loop import (
    affine_state_space,
    characteristic_polynomial,
    error_dynamics,
    evaluate,
    quadratic_form_matrix,
    sylvester_conditions,
    time_derivative,
    vanishes,
    vanishes_on,
)

s_ = sp.Symbol("s")
m_ = sp.Symbol("m", positive=True)


@functools.cache
def tracking() -> S.Setting:
    return S.generic()


@functools.cache
def regulation() -> S.Setting:
    return S.generic(tracking=False)


def point_mass(m: sp.Expr = m_) -> S.Setting:
    R = S.contact_frame()
    T = R[:, :2]
    return S.Setting(m * sp.eye(3), sp.zeros(3, 3), S.vec("g"), R, S.vec("x0_"), S.vec("xd"),
                     T * S.vec("w", 2), T * S.vec("wd", 2))


# --- the generic additions to closed_loop.py ---------------------------------------------------

def test_closed_loop_helpers():
    """time_derivative along rates; affine_state_space's remainder decides a claimed solution
    and refuses nonaffine rates; quadratic_form_matrix refuses a non-form; Sylvester minors."""
    x, y, a = sp.symbols("x y a", real=True)
    assert sp.expand(time_derivative(x**2 * y, {x: -y, y: x}) - (-2 * x * y**2 + x**3)) == 0
    A, rem = affine_state_space(sp.Matrix([-a * x + 1]), [x], sp.Matrix([1 / a]),
                                sp.Matrix([0]))
    assert A == sp.Matrix([[-a]]) and sp.simplify(rem[0]) == 0
    _, rem = affine_state_space(sp.Matrix([-a * x + 1]), [x], sp.Matrix([2 / a]),
                                sp.Matrix([0]))
    assert sp.simplify(rem[0]) != 0
    with pytest.raises(ValueError, match="affine"):
        affine_state_space(sp.Matrix([x**2]), [x], sp.Matrix([0]), sp.Matrix([0]))
    assert quadratic_form_matrix(x**2 + 3 * x * y, [x, y]) == sp.Matrix(
        [[1, sp.Rational(3, 2)], [sp.Rational(3, 2), 0]])
    with pytest.raises(ValueError, match="quadratic"):
        quadratic_form_matrix(x**2 + y, [x, y])
    assert sylvester_conditions(sp.Matrix([[a, 1], [1, a]])) == [a, (a - 1) * (a + 1)]


def test_contact_frame_is_a_rotation():
    R = S.contact_frame()
    assert vanishes(R.T * R - sp.eye(3), exact=True) and vanishes(R.det() - 1)


# --- 3.1 inverse dynamics ----------------------------------------------------------------------

def test_inverse_dynamics_composes_to_18_22_23_and_decouples_to_25_27():
    """(17) on (1): x'' = a (18); with (19)-(21): (22); with (14), (16): (23); in the contact
    frame the unforced (23) is (25)-(27) for any n. A law without the measured f breaks all."""
    s = tracking()
    assert all(vanishes(r) for r in S.inverse_dynamics_claims(s).values())
    x, x_dot, xi = S.vec("x"), S.vec("xdot"), S.vec("xi")
    u, a = S.inverse_dynamics_law(s, x, x_dot, xi)
    assert not vanishes(S.plant_acceleration(s, x, x_dot, u - s.force(x)) - a)  # (17) less f


def test_inverse_dynamics_characteristic_polynomial_is_independent_of_n():
    """det of the unforced (23) in [int x, x, x', x'']: s^2 (m_d s^2 + k_D s + k_P)^2 times
    the (27) cubic, / m_d^3 (s^2: the in-plane integral), the same for two planes ((25)-(27)
    prove it for any n)."""
    expected = (s_**2 * (S.m_d * s_**2 + S.k_D * s_ + S.k_P)**2 * S.normal_polynomial(s_)
                / S.m_d**3)
    for frame in [(sp.Rational(1, 3), sp.Rational(-2, 7), sp.Rational(5, 4)),
                  (sp.Rational(-3, 2), sp.Rational(1, 5), sp.Rational(2, 9))]:
        s = dataclasses.replace(tracking(), R=S.contact_frame(*frame))
        residual, errors = S.inverse_dynamics_unforced(s)
        poly = characteristic_polynomial(error_dynamics(residual, errors), s_)
        assert vanishes(sp.expand(poly - expected))
        assert not vanishes(sp.expand(poly - expected.xreplace({S.k_F: 2 * S.k_F})))


def test_inverse_dynamics_equilibrium_is_44_with_xi_e():
    A, rem, _ = S.inverse_dynamics_state_space(point_mass())
    assert vanishes(rem)
    s = point_mass()
    wrong = S.Setting(s.B, s.C, s.g, s.R, s.x_0, s.x_d, s.x_d_dot + s.n, s.x_d_ddot)
    assert not vanishes(S.inverse_dynamics_state_space(wrong)[1])   # x_dn moving: no (44)


GAINS_ID = {"m_d": 2.0, "k_P": 400.0, "k_D": 60.0, "k_F": 0.5, "k_I": 8.0}


def test_inverse_dynamics_hurwitz_is_exact_and_depends_on_k():
    """The conditions agree with the eigenvalues of the derived 9 x 9 state matrix
    (restricted to the invariant subspace of a zero in-plane integral) at seeded random gains
    and k in {1e3, 1e4, 1e5}; the minor k_D (k_P + k_F k) - m_d k_I k makes a gain set stable
    at k = 1e3 and unstable at 1e5, while k_D k_F >= m_d k_I keeps every k stable."""
    rng = np.random.default_rng(2)
    A_sym, _, _ = S.inverse_dynamics_state_space(point_mass(sp.Integer(3)))
    n = S.numeric(S.contact_frame()[:, 2], _frame_values())[:, 0]
    agree = 0
    for _ in range(25):
        g = {"m_d": rng.uniform(0.5, 3), "k_P": rng.uniform(1, 400), "k_D": rng.uniform(1, 60),
             "k_F": rng.uniform(0.0, 0.1), "k_I": rng.uniform(1, 40)}
        for kk in (1e3, 1e4, 1e5):
            A = S.restrict(S.numeric(A_sym, {**_sym(g), S.k: kk, **_frame_values()}), n)
            assert S.is_stable_inverse_dynamics(g, kk) == S.is_stable(A)
            normal = S.holds(S.normal_dynamics_hurwitz(g, kk))
            assert S.holds(S.inverse_dynamics_hurwitz(g, kk)) == normal   # tangent: all > 0
            agree += 1
    assert agree == 75
    g = {**GAINS_ID, "k_F": 0.0}
    assert S.holds(S.inverse_dynamics_hurwitz(g, 1e3)) and not S.holds(
        S.inverse_dynamics_hurwitz(g, 1e5))
    assert S.holds(S.inverse_dynamics_for_every_k(GAINS_ID))
    assert all(S.holds(S.inverse_dynamics_hurwitz(GAINS_ID, kk)) for kk in (1e2, 1e5, 1e8))
    assert not S.holds(S.inverse_dynamics_for_every_k(g))


def test_inverse_dynamics_boundary_one_percent_either_side():
    """k_I at 0.99 and 1.01 of the Hurwitz boundary k_I* = k_D (k_P + k_F k) / (m_d k):
    the slow normal pair crosses at Re s = -0.033 / +0.032: over 200 s inside decays, outside
    grows (derived A)."""
    kk = 1e4
    g = {**GAINS_ID, "k_F": 0.01}
    k_I_star = g["k_D"] * (g["k_P"] + g["k_F"] * kk) / (g["m_d"] * kk)
    A_sym, _, _ = S.inverse_dynamics_state_space(point_mass(sp.Integer(3)))
    n = S.numeric(S.contact_frame()[:, 2], _frame_values())[:, 0]
    growth = {}
    for f in (0.99, 1.01):
        gi = {**g, "k_I": f * k_I_star}
        A = S.restrict(S.numeric(A_sym, {**_sym(gi), S.k: kk, **_frame_values()}), n)
        assert S.holds(S.inverse_dynamics_hurwitz(gi, kk)) == (f < 1) == S.is_stable(A)
        growth[f] = np.linalg.norm(expm(A * 200.0) @ np.ones(7))
    assert growth[0.99] < 0.1 and growth[1.01] > 10.0


# --- 4.1 passivity-based control ---------------------------------------------------------------

def test_erratum_29_prints_pi_tilde_for_pi_hat():
    """(29) u = Y pi^ - k_D (x' - r) + f on (1) gives (32) with pi~ = pi^ - pi; (29) as
    printed (Y pi~) leaves B e' + C e + k_D e = Y (pi^ - 2 pi)."""
    assert all(vanishes(r) for r in S.passivity_claims().values())
    assert not vanishes(S.passivity_claims(printed_29=True)["(32)"])


def test_adaptive_41_gives_V_dot_and_the_sign_of_pi_tilde():
    """V = e^T B e / 2 + pi~^T Gamma pi~ / 2 along (32), (41), (7): V' = -k_D e^T e with
    pi~ = pi^ - pi (32); with the theta~ = theta - theta^ of (63) used for pi~, (32) as printed
    and (41) give V' = -k_D e^T e + 2 e^T Y pi~ (indefinite)."""
    derived, claimed = S.passivity_V_dot("hat_minus_true")
    assert vanishes(derived - claimed)
    derived, claimed = S.passivity_V_dot("true_minus_hat")
    assert not vanishes(derived - claimed)


def test_erratum_33_43_use_delta_actual_minus_desired():
    """(34)-(40) solved with (14)-(16): in the convention Delta = actual - desired, (35), (36),
    (37)-(39) hold as printed; with the Delta defined after (21) (desired - actual), (35),
    (36) and (37) fail ((37)'s h term changes sign); (40) and h = (s + k_x) g hold in both."""
    printed = S.transfer_functions("printed")
    assert all(sp.simplify(v) == 0 for v in printed.values())
    with_21 = S.transfer_functions("21")
    assert {k for k, v in with_21.items() if sp.simplify(v) != 0} == {"(35)", "(36)", "(37)"}


def test_passivity_equilibrium_44_47():
    """(28) with (42)-(43) (the project's reading) on (1), B = m I: the trajectory (44)-(46)
    with xi_e = (lambda_1 / lambda_2) d n is a solution (x_dn constant), and f = f_d n there
    (47); with x_d moving along n it is not."""
    s = point_mass()
    _, rem, traj = S.passivity_state_space(s)
    assert vanishes(rem)
    assert vanishes(s.force(traj[:3, :]) - S.f_d * s.n)
    wrong = S.Setting(s.B, s.C, s.g, s.R, s.x_0, s.x_d, s.x_d_dot + s.n, s.x_d_ddot)
    assert not vanishes(S.passivity_state_space(wrong)[1])


def _passivity_poly_build(reading: str):
    A, _, _ = S.passivity_state_space(point_mass(), reading)

    def build(p):
        Ap = A.applyfunc(lambda e: evaluate(e, p))
        expected = evaluate(S.passivity_polynomial(s_, m_, reading), p)
        return {"poly": sp.Matrix([sp.expand((s_ * sp.eye(9) - Ap).det(method="berkowitz")
                                             - expected)])}
    return build, list(A) + [m_, S.k, S.k_D, S.lambda_1, S.lambda_2]


@pytest.mark.parametrize("reading", S.READINGS)
def test_erratum_42_read_with_21_is_destabilising(reading):
    """det(s I - A) of (28), (42)-(43) on (1) (B = m I, any n): s^2 (m s + k_D)^3 (s + l1)^2
    (s^2 + l1 s + k l2) / m^3 in the project's reading; (42)-(43) as printed with the Delta of
    (21) flip l1, l2: roots at s = +lambda_1 and s^2 - lambda_1 s - k lambda_2 (unstable for
    every positive gain)."""
    assert vanishes_on(*_passivity_poly_build(reading), points=3)["poly"]
    poly = S.passivity_polynomial(s_, m_, reading).xreplace(
        {m_: 2, S.k: 1e3, S.k_D: 30, S.lambda_1: 10, S.lambda_2: 0.5})
    roots = np.roots([float(c) for c in sp.Poly(poly, s_).all_coeffs()])
    assert (roots.real.max() > 5) == (reading == "printed_with_21")


def test_pi_force_compensator_double_zero_and_region():
    """k_f = lambda_2 + lambda_3 / s: h(s) has a double zero at 0 (h(s) / s^2 finite at 0), g
    and h share s^3 + lambda_1 s^2 + k lambda_2 s + k lambda_3; the region lambda_1 lambda_2 >
    lambda_3 agrees with the poles' real parts at k in {1e3, 1e5}."""
    g_s, h_s = S.pi_force_compensator(s_)
    assert sp.limit(h_s / s_**2, s_, 0) == 1 / (S.k * S.lambda_3) * S.lambda_1
    den = s_**3 + S.lambda_1 * s_**2 + S.k * S.lambda_2 * s_ + S.k * S.lambda_3
    assert sp.simplify(h_s - s_**2 * (s_ + S.lambda_1) / den) == 0
    assert sp.simplify(g_s - s_**2 / den) == 0
    rng = np.random.default_rng(8)
    for _ in range(20):
        g = {"k_D": 10.0, "lambda_1": rng.uniform(0.1, 20), "lambda_2": rng.uniform(0.01, 1),
             "lambda_3": rng.uniform(0.01, 10)}
        for kk in (1e3, 1e5):
            poles = np.roots([1, g["lambda_1"], kk * g["lambda_2"], kk * g["lambda_3"]])
            assert S.holds(S.passivity_pi_hurwitz(g, kk)) == (poles.real.max() < 0)
            assert S.holds(S.passivity_pi_hurwitz(g, kk)) == (
                g["lambda_1"] * g["lambda_2"] > g["lambda_3"])


GAINS_PB = {"k_D": 30.0, "lambda_1": 12.0, "lambda_2": 0.05}


def test_passivity_hurwitz_matches_eigenvalues():
    rng = np.random.default_rng(3)
    A_sym, _, _ = S.passivity_state_space(point_mass(sp.Integer(2)))
    n = S.numeric(S.contact_frame()[:, 2], _frame_values())[:, 0]
    for _ in range(20):
        g = {"k_D": rng.uniform(-5, 40), "lambda_1": rng.uniform(-2, 20),
             "lambda_2": rng.uniform(-0.1, 0.5)}
        A = S.restrict(S.numeric(A_sym, {**_sym(g), S.k: 1e3, **_frame_values()}), n)
        assert S.is_stable_passivity(g, 1e3) == S.is_stable(A)


def test_erratum_29_needs_the_slotine_li_regressor_not_12():
    """(29) "in view of (12)": (12)'s Y(x, x', x'') pi = B x'' + C(x, x') x' + g evaluated at
    (x, r, r') gives C(x, r) r, but (28) has C(x, x') r; for B(x) = I + x x^T (Christoffel C,
    B' - 2 C skew) the two differ, and a law built on C(x, r) r leaves (C(x, x') - C(x, r)) r in
    (32)."""
    x, v, r = S.vec("x"), S.vec("v"), S.vec("r")
    B = sp.eye(3) + x * x.T
    C = S.christoffel(B, x, v)
    B_dot = time_derivative(B, dict(zip(x, v, strict=True)))
    assert vanishes((B_dot - 2 * C) + (B_dot - 2 * C).T)                      # (6)
    assert not vanishes(C * r - S.christoffel(B, x, r) * r)


# --- 5.1 PID regulation ------------------------------------------------------------------------

def test_pid_state_space_56_57_and_the_printed_layout():
    """(48) on (1), (14) in z = (x', eps, w) (49)-(51): z' = F z with F of (57) read as 3 x 3
    blocks (generic B, C, n); the printed layout (six block rows) is not a matrix."""
    s = regulation()
    z, z_dot = S.pid_z_rates(s)
    assert vanishes(z_dot - S.pid_F(s) * z)
    perturbed = S.pid_F(s)
    perturbed[0:3, 6] = -perturbed[0:3, 6]
    assert not vanishes(z_dot - perturbed * z)
    with pytest.raises(sp.ShapeError):
        sp.Matrix.vstack(*S.pid_F_printed_rows(s))


def test_pid_lyapunov_59_61_derivatives():
    """V = z^T P z / 2 (59) and W = z^T Q z / 2 (61) along (56)-(57) with (7): V', W' equal the
    closed forms of pid_V_dot_claimed, pid_W_dot_claimed (generic B, C, n); P, Q are symmetric
    (their printed layouts only read as 3 x 3 blocks); a P with the sign of rho B flipped fails."""
    s = regulation()
    z, _ = S.pid_z_rates(s)
    F = S.pid_F(s)
    assert vanishes(S.lyapunov_derivative(s, S.pid_P(s), z, F * z) - S.pid_V_dot_claimed(s, z))
    assert vanishes(S.lyapunov_derivative(s, S.pid_Q(s), z, F * z) - S.pid_W_dot_claimed(s, z))
    assert S.pid_P(s) == S.pid_P(s).T and S.pid_Q(s) == S.pid_Q(s).T
    assert not vanishes(S.lyapunov_derivative(s, S.pid_P(s, -S.rho), z, F * z)
                        - S.pid_V_dot_claimed(s, z))


def test_pid_62_63_and_wrong_gravity_equilibrium_64_65():
    """g^ = G theta^ (13): z' = F z + mu with mu of (63), theta~ = theta - theta^; at rest the
    plant balances at x^_e of (64) with f = f_d n (65) for any g~ = g(x^_e) - g^(x^_e); the
    point (44) does not (unless g~ is along n)."""
    s = regulation()
    G = sp.Matrix(3, 2, lambda i, j: sp.Symbol(f"Gm{i}{j}", real=True))
    th = S.vec("tht", 2)
    z, z_dot = S.pid_z_rates(s, g_hat=s.g - G * th)
    assert vanishes(z_dot - S.pid_F(s) * z - S.pid_mu(s, G, th))
    assert not vanishes(z_dot - S.pid_F(s) * z + S.pid_mu(s, G, th))
    g_t = S.vec("gt")
    x_hat, xi = S.pid_wrong_gravity_equilibrium(s, g_t)
    at_rest = lambda x: s.g - S.pid_law(s, x, sp.zeros(3, 1), xi, g_hat=s.g - g_t) + s.force(x)  # noqa: E731
    assert vanishes(at_rest(x_hat)) and vanishes(s.force(x_hat) - S.f_d * s.n)
    assert not vanishes(at_rest(s.x_e))


def test_adaptive_66_needs_gamma_delta_k_k_I_over_k_P():
    """(67) W' along (48) + (66): the theta~ cross terms cancel (W'' = W' of (61)) iff
    gamma = delta k k_I / k_P, which (66) fixes without knowing k (k cancels in the law)."""
    s = regulation()
    derived, claimed = S.pid_adaptive_W_dot(s, S.delta * S.k * S.k_I / S.k_P)
    assert vanishes(derived - claimed)
    derived, claimed = S.pid_adaptive_W_dot(s, S.gamma)
    assert not vanishes(derived - claimed)


GAINS_PID = {"k_P": 300.0, "k_D": 60.0, "k_F": 0.5, "k_I": 6.0}


def test_pid_conditions_against_eigenvalues_and_certificates():
    """pid_hurwitz (B = m I) agrees with the eigenvalues of F (57) at seeded random gains; the
    Lyapunov gain condition k_D (1 + k_F) > k_I lambda_M implies, with its rho, P > 0 and
    -V' > 0 (quadratic part) for random B <= lambda_M I and k in {1e3, 1e5}, and lies inside
    the Hurwitz region (sufficient, not necessary: a stable gain set violates it)."""
    rng = np.random.default_rng(4)
    s_num = _num_setting(np.eye(3) * 2.0)
    F_sym = S.pid_F(s_num)
    z = sp.Matrix([*S.vec("xdot"), *S.vec("eps"), sp.Symbol("w", real=True)])
    for _ in range(20):
        g = {"k_P": rng.uniform(1, 300), "k_D": rng.uniform(1, 60), "k_F": rng.uniform(-1, 1),
             "k_I": rng.uniform(1, 200)}
        F = S.numeric(F_sym, {**_sym(g), S.k: 1e3})
        assert S.holds(S.pid_hurwitz(g, 1e3, 2.0)) == S.is_stable(F)
        assert S.is_stable_pid(g, 1e3, 2.0 * np.eye(3), N_NUM) == S.is_stable(F)
    lambda_M = 5.0
    for _ in range(20):
        g = {"k_P": rng.uniform(1, 300), "k_D": rng.uniform(1, 60), "k_F": rng.uniform(0, 1),
             "k_I": rng.uniform(1, 20)}
        if not S.holds(S.pid_asymptotic_gain_condition(g, lambda_M)):
            continue
        r = S.pid_asymptotic_rho(g, lambda_M)
        B = _random_spd(rng, lambda_M)
        s_b = _num_setting(B)
        for kk in (1e3, 1e5):
            assert S.holds(S.pid_asymptotic_conditions(g, kk, r, lambda_M))
            vals = {**_sym(g), S.k: kk, S.rho: r}
            assert S.is_positive_definite(S.numeric(S.pid_P(s_b), vals))
            Vq = quadratic_form_matrix(-S.pid_V_dot_claimed(s_b, z), list(z[:6, :]))
            assert S.is_positive_definite(S.numeric(Vq, vals))
            F = S.numeric(S.pid_F(s_b), {**_sym(g), S.k: kk})
            assert S.is_stable(F)
    for _ in range(5):   # the numpy (57) of the gain-region grids is the derived one
        B, n = _random_spd(rng, lambda_M), _unit(rng)
        s_b = dataclasses.replace(_num_setting(B), R=sp.Matrix.hstack(sp.zeros(3, 2),
                                                                      _exact(n)))
        assert np.allclose(S.pid_F_numeric(GAINS_PID, 1e3, B, n),
                           S.numeric(S.pid_F(s_b), {**_sym(GAINS_PID), S.k: 1e3}), rtol=1e-12)
    g = {**GAINS_PID, "k_I": 20.0}          # k_D (1 + k_F) = 90 < k_I lambda_M = 100
    assert not S.holds(S.pid_asymptotic_gain_condition(g, lambda_M))
    assert S.holds(S.pid_hurwitz(g, 1e3, lambda_M))


def test_pid_exponential_conditions_match_numeric_Q_and_W_dot():
    """pid_exponential_conditions at B = b I equals the numeric positive definiteness of Q (61)
    and of -W''s quadratic part for a tilted n (they do not depend on n at B = b I)."""
    rng = np.random.default_rng(5)
    b = 2.5
    s_b = _num_setting(np.eye(3) * b)
    z = sp.Matrix([*S.vec("xdot"), *S.vec("eps"), sp.Symbol("w", real=True)])
    Wq = quadratic_form_matrix(-S.pid_W_dot_claimed(s_b, z), list(z))
    args = [S.k_P, S.k_D, S.k_F, S.k_I, S.k, S.delta, S.gamma]
    Q_f, W_f = _lam(S.pid_Q(s_b), args), _lam(Wq, args)
    seen = set()
    for _ in range(30):
        g = {"k_P": rng.uniform(1, 300), "k_D": rng.uniform(1, 60), "k_F": rng.uniform(0, 1),
             "k_I": rng.uniform(0.1, 10)}
        d_, gm = rng.uniform(0.01, 10), rng.uniform(0.0, 0.05)
        v = (*g.values(), 1e3, d_, gm)
        numeric = S.is_positive_definite(Q_f(*v)) and S.is_positive_definite(W_f(*v))
        assert S.holds(S.pid_exponential_conditions(g, 1e3, d_, gm, b)) == numeric
        seen.add(numeric)
    assert seen == {True, False}


# --- 5.2 output feedback -----------------------------------------------------------------------

def test_erratum_71_needs_phi0_beta_over_alpha():
    """q = phi' + K v obeys q' = -alpha q under (68), (70), (14): (71) holds for all t iff
    q(0) = 0, i.e. with v(0) = 0, phi(0) = (beta / alpha) Delta f(0); the printed
    phi(0) = beta Delta f(0) leaves q(0) = beta (1 - alpha) Delta f(0)."""
    rate, claimed = S.filter_mismatch_rate()
    assert vanishes(rate - claimed)
    a_, b_, Df0 = sp.symbols("alpha beta Df0", positive=True)
    q0 = lambda phi0: -a_ * phi0 + b_ * Df0  # noqa: E731   (v(0) = 0)
    assert sp.simplify(q0(b_ / a_ * Df0)) == 0
    assert sp.factor(q0(b_ * Df0)) == -b_ * Df0 * (a_ - 1)


def test_erratum_73_sign_of_kP_d_n_and_H_78():
    """(69) with (68), (70) on (1), (14) on the manifold (71), in z' = (e', e, v, y) (76):
    z'' = H z' with H of (78) when y has - k_P d n; with + k_P d n (73 as printed) a constant
    2 k_P d is left in the e' rows."""
    s = regulation()
    z, z_dot, _ = S.output_feedback_state(s)
    assert vanishes(z_dot - S.output_feedback_H(s) * z)
    z, z_dot, _ = S.output_feedback_state(s, printed_73=True)
    residual = z_dot - S.output_feedback_H(s) * z
    assert not vanishes(residual)
    assert vanishes(s.B * residual[:3, :] - 2 * S.k_P * s.d * s.n)


def test_output_feedback_S_80_and_k_phi_83():
    """V'' = z'^T S z' / 2 along (77)-(78) with (7): the closed form with k_phi = rho_2 k_I
    (83); with any other k_phi a y v cross term is left."""
    s = regulation()
    z, _, _ = S.output_feedback_state(s)
    H = S.output_feedback_H(s)
    claimed = S.output_feedback_V_dot_claimed(s, z)
    H83 = H.xreplace({S.k_phi: S.k_D * S.k_I / S.k_P})
    assert vanishes(S.lyapunov_derivative(s, S.output_feedback_S(s), z, H83 * z) - claimed)
    assert not vanishes(S.lyapunov_derivative(s, S.output_feedback_S(s), z, H * z) - claimed)


GAINS_OF = {"k_P": 400.0, "k_D": 40.0, "k_F": 1.0, "k_I": 4.0}
ALPHA, BETA = 60.0, 60.0


def test_output_feedback_conditions_against_eigenvalues():
    """output_feedback_hurwitz (B = m I) agrees with eig H (78) at seeded random gains; the
    sufficient conditions give S > 0, -V'' > 0 for random B <= lambda_M I and a stable H at
    k in {1e3, 1e5} (k-independent)."""
    rng = np.random.default_rng(6)
    m = 2.0
    H_f = _lam(S.output_feedback_H(_num_setting(np.eye(3) * m)),
               [S.k_P, S.k_D, S.k_F, S.k_I, S.k, S.alpha, S.beta, S.k_phi])
    z = sp.Matrix([*S.vec("ed"), *S.vec("e"), *S.vec("vz"), sp.Symbol("y", real=True)])
    for _ in range(20):
        g = {"k_P": rng.uniform(1, 400), "k_D": rng.uniform(1, 60), "k_F": rng.uniform(-1, 1),
             "k_I": rng.uniform(1, 100)}
        a_, b_ = rng.uniform(1, 80), rng.uniform(1, 80)
        H = H_f(*g.values(), 1e3, a_, b_, g["k_D"] * g["k_I"] / g["k_P"])
        assert S.holds(S.output_feedback_hurwitz(g, 1e3, m, a_, b_)) == S.is_stable(H)
    lambda_M = 3.0
    assert S.holds(S.output_feedback_conditions(GAINS_OF, 1e3, ALPHA, BETA, lambda_M))
    for _ in range(5):
        s_b = _num_setting(_random_spd(rng, lambda_M))
        for kk in (1e3, 1e5):
            vals = {**_sym(GAINS_OF), S.k: kk, S.alpha: ALPHA, S.beta: BETA,
                    S.k_phi: GAINS_OF["k_D"] * GAINS_OF["k_I"] / GAINS_OF["k_P"]}
            assert S.is_positive_definite(S.numeric(S.output_feedback_S(s_b), vals))
            Vq = quadratic_form_matrix(-S.output_feedback_V_dot_claimed(s_b, z), list(z[:9, :]))
            assert S.is_positive_definite(S.numeric(Vq, vals))
            assert S.is_stable(S.numeric(S.output_feedback_H(s_b), vals))
    assert not S.holds(S.output_feedback_conditions({**GAINS_OF, "k_D": 4.0}, 1e3, ALPHA, BETA,
                                                    lambda_M))
    B, n = _random_spd(rng, lambda_M), _unit(rng)
    s_b = dataclasses.replace(_num_setting(B), R=sp.Matrix.hstack(sp.zeros(3, 2), _exact(n)))
    vals = {**_sym(GAINS_OF), S.k: 1e3, S.alpha: ALPHA, S.beta: BETA,
            S.k_phi: GAINS_OF["k_D"] * GAINS_OF["k_I"] / GAINS_OF["k_P"]}
    assert np.allclose(S.output_feedback_H_numeric(GAINS_OF, 1e3, B, n, ALPHA, BETA),
                       S.numeric(S.output_feedback_H(s_b), vals), rtol=1e-12)
    assert S.is_stable_output_feedback(GAINS_OF, 1e3, B, n, ALPHA, BETA)


# --- (5) near a task-space singularity ---------------------------------------------------------

def _arm(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3-link arm (base yaw, shoulder and elbow pitch, links 0.4 m, point masses 3 and 2 kg at
    the elbow and the tip, rotor inertias 0.02 kg m^2): joint M(q), tip J_A(q), B = J^-T M J^-1."""
    def points(q):
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        r_e, z_e = 0.4 * np.cos(q[1]), 0.4 * np.sin(q[1])
        r_t, z_t = r_e + 0.4 * np.cos(q[1] + q[2]), z_e + 0.4 * np.sin(q[1] + q[2])
        return (np.array([c1 * r_e, s1 * r_e, z_e]), np.array([c1 * r_t, s1 * r_t, z_t]))

    h = 1e-7
    Js = [np.zeros((3, 3)), np.zeros((3, 3))]
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        plus, minus = points(q + dq), points(q - dq)
        for i in range(2):
            Js[i][:, j] = (plus[i] - minus[i]) / (2 * h)
    M = 3.0 * Js[0].T @ Js[0] + 2.0 * Js[1].T @ Js[1] + 0.02 * np.eye(3)
    J_inv = np.linalg.inv(Js[1])
    return M, Js[1], J_inv.T @ M @ J_inv


def test_erratum_bound_5_fails_near_a_task_space_singularity():
    """lambda_M(M(q)) stays bounded (all revolute joints), lambda_M(B(x)) grows like q_3^-2 as
    the elbow straightens (J_A singular at q_3 = 0): x100 per decade; a gain set that meets
    the Lyapunov condition k_D (1 + k_F) > k_I lambda_M at q_3 = 1 fails it at q_3 = 1e-2."""
    lam_B, lam_M = [], []
    for q3 in (1e-1, 1e-2, 1e-3):
        M, _, B = _arm(np.array([0.3, 0.4, q3]))
        lam_B.append(np.linalg.eigvalsh(B).max())
        lam_M.append(np.linalg.eigvalsh(M).max())
    assert max(lam_M) < 2.5
    for a, b in zip(lam_B, lam_B[1:], strict=False):
        assert 80 < b / a < 120
    _, _, B1 = _arm(np.array([0.3, 0.4, 1.0]))
    g = {"k_P": 300.0, "k_D": 60.0, "k_F": 0.5, "k_I": 2.0}
    assert S.holds(S.pid_asymptotic_gain_condition(g, np.linalg.eigvalsh(B1).max()))
    assert not S.holds(S.pid_asymptotic_gain_condition(g, lam_B[1]))


# --- numeric cross-checks: derived closed loops against simulated laws ---------------------------

K_NUM, F_D = 1e3, 10.0
FRAME = (sp.Rational(3, 10), sp.Rational(-1, 5), sp.Rational(3, 20))   # the plane: R (15)
X0 = np.array([0.5, 0.1, 0.2])
G_NUM = np.array([0.3, -0.2, 19.6])


def _frame_values() -> dict[sp.Symbol, float]:
    return {sp.Symbol(f"q_{c}", real=True): float(v) for c, v in zip("abc", FRAME, strict=True)}


def _sym(g: dict[str, float]) -> dict[sp.Symbol, float]:
    return {S.SYMBOLS[k]: v for k, v in g.items()}


def _random_spd(rng: np.random.Generator, lambda_M: float) -> np.ndarray:
    Qr, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Qr @ np.diag(rng.uniform(0.3, 1.0, 3) * lambda_M) @ Qr.T


def _exact(a: np.ndarray) -> sp.Matrix:
    return sp.Matrix(a.tolist()).applyfunc(sp.Rational)


def _lam(M: sp.MatrixBase, symbols: list[sp.Symbol]):
    """M as a numpy function of ``symbols`` (for loops over seeded gains)."""
    f = sp.lambdify(symbols, sp.Matrix(M), "numpy")
    return lambda *v: np.array(f(*v), dtype=float)


def _unit(rng: np.random.Generator) -> np.ndarray:
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


def _num_setting(B: np.ndarray) -> S.Setting:
    """The numeric plant of the cross-checks, exact (rational) so that quadratic forms and
    residuals are decided exactly."""
    return S.Setting(_exact(B), sp.zeros(3, 3), _exact(G_NUM), S.contact_frame(*FRAME),
                     _exact(X0), S.vec("xd"), sp.zeros(3, 1), sp.zeros(3, 1))


B_NUM = np.array([[2.0, 0.3, -0.2], [0.3, 1.5, 0.1], [-0.2, 0.1, 2.5]])
R_NUM = S.numeric(S.contact_frame(), _frame_values())
N_NUM, T_NUM = R_NUM[:, 2], R_NUM[:, :2]


def _circle(t: float, depth: float = 0.01, w: float = 3.0):
    """x_d(t): a 5 cm circle in the plane, `depth` behind it (x_dn = x_0n - depth)."""
    c = X0 - depth * N_NUM
    p = c + 0.05 * (np.cos(w * t) * T_NUM[:, 0] + np.sin(w * t) * T_NUM[:, 1])
    v = 0.05 * w * (-np.sin(w * t) * T_NUM[:, 0] + np.cos(w * t) * T_NUM[:, 1])
    a = -w**2 * (p - c)
    return p, v, a


def _x_e(x_d: np.ndarray) -> np.ndarray:
    """(44)."""
    P = np.eye(3) - np.outer(N_NUM, N_NUM)
    return P @ x_d + N_NUM * (F_D / K_NUM + N_NUM @ X0)


def _force(x: np.ndarray) -> np.ndarray:
    return K_NUM * N_NUM * (N_NUM @ (x - X0))


def expm(A: np.ndarray) -> np.ndarray:
    """e^A: Taylor series of degree 24 on A / 2^j, squared j times (|A / 2^j| <= 1/2)."""
    j = max(0, int(np.ceil(np.log2(max(np.abs(A).sum(axis=1).max(), 1e-300)))) + 1)
    X = A / 2.0**j
    E, term = np.eye(len(A)), np.eye(len(A))
    for i in range(1, 25):
        term = term @ X / i
        E = E + term
    for _ in range(j):
        E = E @ E
    return E


def _simulate(rhs, y0, T, n=21, dt=1e-4):
    """Classical Runge-Kutta with step dt; the state at n equally spaced times in [0, T]."""
    steps = int(round(T / dt))
    every = steps // (n - 1)
    y, t, out = np.array(y0, dtype=float), 0.0, [np.array(y0, dtype=float)]
    for i in range(1, steps + 1):
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, y + dt / 2 * k1)
        k3 = rhs(t + dt / 2, y + dt / 2 * k2)
        k4 = rhs(t + dt, y + dt * k3)
        y, t = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), i * dt
        if i % every == 0:
            out.append(y)
    return np.linspace(0.0, T, n), np.array(out)


def _plant(u, x, x_dot):
    return np.linalg.solve(B_NUM, u - _force(x) - G_NUM)     # (1) with C = 0 (constant B)


def _setting_num() -> S.Setting:
    return _num_setting(B_NUM)


def _prediction_error(A, dev0, ts, devs):
    return max(np.abs(expm(A * t) @ dev0 - d).max() for t, d in zip(ts, devs,
                                                                                strict=True))


def test_simulated_inverse_dynamics_follows_the_derived_loop():
    """(17), (19)-(21) simulated on (1) (constant B, gravity) tracking a circle: the deviation
    from (44) with xi_e = (k_P d / k_I) n equals expm(A t) of the derived A to 1e-8 over 0.5 s;
    at 4 s the state is on (44), (47)."""
    g = GAINS_ID
    d = F_D / K_NUM + N_NUM @ X0 - N_NUM @ _circle(0)[0]
    xi_e = g["k_P"] * d / g["k_I"] * N_NUM

    def rhs(t, y):
        x, x_dot, xi = y[:3], y[3:6], y[6:]
        x_d, v_d, a_d = _circle(t)
        Df = F_D * N_NUM - _force(x)
        a = a_d + (g["k_D"] * (v_d - x_dot) + g["k_P"] * (x_d - x) + g["k_F"] * Df
                   + g["k_I"] * xi) / g["m_d"]
        u = B_NUM @ a + G_NUM + _force(x)                                          # (17)
        return np.concatenate([x_dot, _plant(u, x, x_dot), Df])

    y0 = np.concatenate([_x_e(_circle(0)[0]) + [0.003, -0.002, 0.001], [0.01, 0, 0], xi_e])
    ts, ys = _simulate(rhs, y0, 0.5)
    devs = [y - np.concatenate([_x_e(_circle(t)[0]), _circle(t)[1], xi_e])
            for t, y in zip(ts, ys, strict=True)]
    A = S.numeric(S.inverse_dynamics_state_space(_setting_num())[0], {**_sym(g), S.k: K_NUM})
    assert _prediction_error(A, devs[0], ts, devs) < 1e-8
    assert np.abs(devs[0]).max() > 1e-3
    _, ys = _simulate(lambda t, y: rhs(t + 0.5, y), ys[-1], 3.5, n=2, dt=1e-3)  # to t = 4 s
    x_d = _circle(4.0)[0]
    assert np.abs(ys[-1][:3] - _x_e(x_d)).max() < 1e-8                             # (44)
    assert np.abs(_force(ys[-1][:3]) - F_D * N_NUM).max() < 1e-5                   # (47)


@pytest.mark.parametrize("reading", S.READINGS)
def test_simulated_passivity_follows_the_derived_loop(reading):
    """(28) with (42)-(43) simulated on (1) tracking a circle: the deviation from (44)-(46),
    xi_e = (lambda_1 d / lambda_2) n, equals expm(A t) to 1e-8 over 0.5 s; in the project's
    reading it decays (f -> f_d n), read with the Delta of (21) it grows."""
    g = GAINS_PB
    d = F_D / K_NUM + N_NUM @ X0 - N_NUM @ _circle(0)[0]
    xi_e = g["lambda_1"] * d / g["lambda_2"] * N_NUM
    sign = 1.0 if reading == "project" else -1.0

    def rhs(t, y):
        x, x_dot, xi = y[:3], y[3:6], y[6:]
        x_d, v_d, a_d = _circle(t)
        Df = F_D * N_NUM - _force(x)
        r = v_d + sign * (g["lambda_1"] * (x_d - x) + g["lambda_2"] * xi)
        r_dot = a_d + sign * (g["lambda_1"] * (v_d - x_dot) + g["lambda_2"] * Df)
        u = B_NUM @ r_dot + G_NUM - g["k_D"] * (x_dot - r) + _force(x)            # (28)
        return np.concatenate([x_dot, _plant(u, x, x_dot), Df])

    y0 = np.concatenate([_x_e(_circle(0)[0]) + [0.003, -0.002, 0.001], _circle(0)[1], xi_e])
    ts, ys = _simulate(rhs, y0, 0.5)
    devs = [y - np.concatenate([_x_e(_circle(t)[0]), _circle(t)[1], xi_e])
            for t, y in zip(ts, ys, strict=True)]
    A = S.numeric(S.passivity_state_space(_setting_num(), reading)[0], {**_sym(g), S.k: K_NUM})
    scale = max(1.0, np.abs(devs[-1]).max())
    assert _prediction_error(A, devs[0], ts, devs) < 1e-8 * scale
    if reading == "project":
        assert np.abs(devs[-1][:3]).max() < 0.1 * np.abs(devs[0][:3]).max()
    else:
        assert np.abs(devs[-1][:3]).max() > 10 * np.abs(devs[0][:3]).max()


def _pid_rhs(g, g_hat, x_d):
    def rhs(t, y):
        x, x_dot, xi = y[:3], y[3:6], y[6:]
        Df = F_D * N_NUM - _force(x)
        u = (g["k_P"] * (x_d - x) - g["k_D"] * x_dot + g_hat + F_D * N_NUM + g["k_F"] * Df
             + g["k_I"] * xi)                                                      # (48)
        return np.concatenate([x_dot, _plant(u, x, x_dot), Df])
    return rhs


X_D_REG = X0 + np.array([0.02, -0.03, 0.01]) - 0.01 * N_NUM


def _pid_z(g, y, x_d):
    d = F_D / K_NUM + N_NUM @ (X0 - x_d)
    return np.concatenate([y[3:6], _x_e(x_d) - y[:3],
                           [(N_NUM @ y[6:] - g["k_P"] * d / g["k_I"]) / K_NUM]])


def test_simulated_pid_follows_F_and_V_decreases():
    """(48) simulated on (1) (constant B, exact gravity): z = (x', eps, w) equals expm(F t) z(0)
    (57) to 1e-8 over 0.5 s; V = z^T P z / 2 with the certified rho is nonincreasing and
    V(T) - V(0) equals the integral of the closed-form V' to 1e-8 (relative)."""
    g = GAINS_PID
    s_num = _setting_num()
    lambda_M = np.linalg.eigvalsh(B_NUM).max()
    assert S.holds(S.pid_asymptotic_gain_condition(g, lambda_M))
    r = S.pid_asymptotic_rho(g, lambda_M)
    vals = {**_sym(g), S.k: K_NUM, S.rho: r}
    z_sym = sp.Matrix([*S.vec("xdot"), *S.vec("eps"), sp.Symbol("w", real=True)])
    V_dot = sp.lambdify(list(z_sym), S.pid_V_dot_claimed(s_num, z_sym).xreplace(
        {k_: sp.Float(v) for k_, v in vals.items()}))
    plant = _pid_rhs(g, G_NUM, X_D_REG)

    def rhs(t, y):   # the law, and the closed-form V' integrated alongside
        return np.concatenate([plant(t, y[:9]), [V_dot(*_pid_z(g, y[:9], X_D_REG))]])

    y0 = np.concatenate([X_D_REG + [0.01, 0.0, 0.004], [0.0, 0.02, 0.0], np.zeros(4)])
    ts, ys = _simulate(rhs, y0, 0.5, n=101)
    zs = np.array([_pid_z(g, y[:9], X_D_REG) for y in ys])
    F = S.numeric(S.pid_F(s_num), {**_sym(g), S.k: K_NUM})
    assert _prediction_error(F, zs[0], ts, zs) < 1e-8
    P = S.numeric(S.pid_P(s_num), vals)
    V = np.array([z @ P @ z / 2 for z in zs])
    assert np.all(np.diff(V) <= 1e-12 * V[0]) and V[-1] < 0.5 * V[0]
    assert abs(V[-1] - V[0] - ys[-1][9]) < 1e-8 * V[0]


def test_simulated_pid_with_wrong_gravity_reaches_64_65():
    """(48) with g^ = g + (0.5, -0.4, 3) N: after 20 s the state is at x^_e of (64) and
    f = f_d n (65) to 1e-7; (44) is missed by |(I - n n^T) g~| / k_P."""
    g = GAINS_PID
    g_err = np.array([0.5, -0.4, 3.0])
    y0 = np.concatenate([X_D_REG, np.zeros(6)])
    _, ys = _simulate(_pid_rhs(g, G_NUM + g_err, X_D_REG), y0, 20.0, n=3, dt=1e-3)
    P = np.eye(3) - np.outer(N_NUM, N_NUM)
    x_hat = N_NUM * (F_D / K_NUM + N_NUM @ X0) + P @ (X_D_REG + g_err / g["k_P"])  # (64)
    assert np.abs(ys[-1][:3] - x_hat).max() < 1e-7
    assert np.abs(_force(ys[-1][:3]) - F_D * N_NUM).max() < 1e-4                    # (65)
    miss = np.linalg.norm(ys[-1][:3] - _x_e(X_D_REG))
    assert abs(miss - np.linalg.norm(P @ g_err) / g["k_P"]) < 1e-7


def test_simulated_adaptive_gravity_66_converges_and_W_prime_decreases():
    """(48) with theta^ (13) (g = G theta, G = (0, 0, 9.81), theta = 2 kg, theta^(0) = 1 kg)
    and (66): W' (67) with gamma = delta k k_I / k_P is nonincreasing and the state converges
    to (44) with theta^ -> theta."""
    g = {**GAINS_PID, "k_I": 2.0}
    Gm = np.array([0.0, 0.0, 9.81])
    theta, nu_, delta_ = 2.0, 0.05, 5.0
    b = 2.0
    B = np.eye(3) * b
    gm = delta_ * K_NUM * g["k_I"] / g["k_P"]
    assert S.holds(S.pid_exponential_conditions(g, K_NUM, delta_, gm, b))

    def rhs(t, y):
        x, x_dot, xi, th_hat = y[:3], y[3:6], y[6:9], y[9]
        Df = F_D * N_NUM - _force(x)
        u = (g["k_P"] * (X_D_REG - x) - g["k_D"] * x_dot + Gm * th_hat + F_D * N_NUM
             + g["k_F"] * Df + g["k_I"] * xi)
        x_ddot = np.linalg.solve(B, u - _force(x) - Gm * theta)
        th_dot = -Gm @ (x_dot - delta_ * ((X_D_REG - x) + g["k_I"] / g["k_P"] * xi)) / nu_
        return np.concatenate([x_dot, x_ddot, Df, [th_dot]])

    y0 = np.concatenate([X_D_REG, np.zeros(6), [1.0]])
    ts, ys = _simulate(rhs, y0, 30.0, n=601, dt=2e-3)
    s_b = _num_setting(B)
    Q = S.numeric(S.pid_Q(s_b), {**_sym(g), S.k: K_NUM, S.delta: delta_, S.gamma: gm})
    assert S.is_positive_definite(Q)
    zs = [_pid_z(g, y[:9], X_D_REG) for y in ys]
    W = np.array([z @ Q @ z / 2 + nu_ * (theta - y[9])**2 / 2 for z, y in zip(zs, ys,
                                                                             strict=True)])
    assert np.all(np.diff(W) <= 1e-9 * W[0])
    assert np.abs(ys[-1][:3] - _x_e(X_D_REG)).max() < 1e-5 and abs(ys[-1][9] - theta) < 1e-3


def test_simulated_adaptive_passivity_41_V_identity():
    """(28)-(29) with (41) on (1) with B = pi_1 B_1 + pi_2 I, g = pi_3 g_3 (C = 0), pi^(0) off
    by 30%: V(T) - V(0) = -k_D int |e|^2 to 1e-8 (relative), the closed-form V' of (32)."""
    g = GAINS_PB
    B1, g3 = np.array([[1.0, 0.2, 0], [0.2, 0.5, 0.1], [0, 0.1, 0.8]]), np.array([0, 0, 9.81])
    pi = np.array([1.5, 0.8, 2.0])
    Gamma = np.diag([2.0, 2.0, 0.5])

    def model(p):
        return p[0] * B1 + p[1] * np.eye(3), p[2] * g3

    def rhs(t, y):
        x, x_dot, xi, p_hat = y[:3], y[3:6], y[6:9], y[9:12]
        x_d, v_d, a_d = _circle(t)
        Df = F_D * N_NUM - _force(x)
        r = v_d + g["lambda_1"] * (x_d - x) + g["lambda_2"] * xi
        r_dot = a_d + g["lambda_1"] * (v_d - x_dot) + g["lambda_2"] * Df
        Y = np.column_stack([B1 @ r_dot, r_dot, g3])
        e = x_dot - r
        u = Y @ p_hat - g["k_D"] * e + _force(x)                                   # (29)
        B, gv = model(pi)
        x_ddot = np.linalg.solve(B, u - _force(x) - gv)
        return np.concatenate([x_dot, x_ddot, Df, -np.linalg.solve(Gamma, Y.T @ e),
                               [g["k_D"] * e @ e]])

    def V(t, y):
        x, x_dot, xi = y[:3], y[3:6], y[6:9]
        x_d, v_d, _ = _circle(t)
        e = x_dot - (v_d + g["lambda_1"] * (x_d - x) + g["lambda_2"] * xi)
        pt = y[9:12] - pi
        return e @ model(pi)[0] @ e / 2 + pt @ Gamma @ pt / 2

    y0 = np.concatenate([_x_e(_circle(0)[0]), _circle(0)[1] + 0.05, np.zeros(3), 0.7 * pi, [0]])
    ts, ys = _simulate(rhs, y0, 0.5)
    Vs = np.array([V(t, y) for t, y in zip(ts, ys, strict=True)])
    assert abs(Vs[-1] - Vs[0] + ys[-1][12]) < 1e-8 * Vs[0]
    assert np.all(np.diff(Vs) <= 1e-12 * Vs[0])


@pytest.mark.parametrize("phi0", ["beta/alpha", "beta (printed)"])
def test_simulated_output_feedback_follows_H(phi0):
    """(69) with the filters (68), (70) simulated on (1) (velocity never measured): with
    v(0) = 0, phi(0) = (beta / alpha) Delta f(0), z' = (e', e, v, y) equals expm(H t) z'(0) (78)
    to 1e-8 over 0.5 s; with the printed phi(0) = beta Delta f(0) it does not (> 1e-4). Both
    reach (44), (47) by t = 8.5 s (the defect q of (71) decays as e^(-alpha t))."""
    g = GAINS_OF
    kphi = g["k_D"] * g["k_I"] / g["k_P"]                                          # (83)
    d = F_D / K_NUM + N_NUM @ (X0 - X_D_REG)

    def rhs(t, y):
        x, x_dot, xi, v, phi = y[:3], y[3:6], y[6:9], y[9:12], y[12:]
        Df = F_D * N_NUM - _force(x)
        u = (g["k_P"] * (X_D_REG - x) - g["k_D"] * v + G_NUM + F_D * N_NUM + g["k_F"] * Df
             + g["k_I"] * xi - kphi * phi)                                         # (69)
        return np.concatenate([x_dot, _plant(u, x, x_dot), Df, -ALPHA * v + BETA * x_dot,
                               -ALPHA * phi + BETA * Df])

    def z_of(y):
        x, x_dot, xi, v, phi = y[:3], y[3:6], y[6:9], y[9:12], y[12:]
        Df = F_D * N_NUM - _force(x)
        y_ = N_NUM @ ((1 + g["k_F"]) * Df + g["k_I"] * xi - kphi * phi - g["k_P"] * d * N_NUM)
        return np.concatenate([-x_dot, _x_e(X_D_REG) - x, v, [y_]])

    x0 = X_D_REG + [0.01, 0.0, 0.004]
    Df0 = F_D * N_NUM - _force(x0)
    phi_0 = BETA / ALPHA * Df0 if phi0 == "beta/alpha" else BETA * Df0
    y0 = np.concatenate([x0, np.zeros(9), phi_0])
    ts, ys = _simulate(rhs, y0, 0.5)
    zs = np.array([z_of(y) for y in ys])
    H = S.numeric(S.output_feedback_H(_setting_num()),
                  {**_sym(g), S.k: K_NUM, S.alpha: ALPHA, S.beta: BETA, S.k_phi: kphi})
    err = _prediction_error(H, zs[0], ts, zs)
    assert (err < 1e-8) if phi0 == "beta/alpha" else (err > 1e-4)
    # either way the loop reaches (44), (47): the defect of (71) decays at the rate alpha
    _, ys = _simulate(rhs, ys[-1], 8.0, n=2, dt=1e-3)
    assert np.abs(ys[-1][:3] - _x_e(X_D_REG)).max() < 1e-8
    assert np.abs(_force(ys[-1][:3]) - F_D * N_NUM).max() < 1e-5


def test_lyapunov_conditions_are_exact_at_B_lambda_M():
    """At B = lambda_M I (the worst case of B <= lambda_M I) pid_asymptotic_conditions and
    output_feedback_conditions equal the numeric positive definiteness of P (59) with the
    quadratic part of -V', and of S (80) with that of -V'' (seeded gains, both verdicts met);
    where output_feedback_necessary fails, -V'' is indefinite for a small and a random B."""
    rng = np.random.default_rng(7)
    lM = 2.5
    s_b = _num_setting(np.eye(3) * lM)
    z7 = sp.Matrix([*S.vec("xdot"), *S.vec("eps"), sp.Symbol("w", real=True)])
    z10 = sp.Matrix([*S.vec("ed"), *S.vec("e"), *S.vec("vz"), sp.Symbol("y", real=True)])
    Vq = quadratic_form_matrix(-S.pid_V_dot_claimed(s_b, z7), list(z7[:6, :]))
    Vq2 = quadratic_form_matrix(-S.output_feedback_V_dot_claimed(s_b, z10), list(z10[:9, :]))
    seen: set[tuple[str, bool]] = set()
    for _ in range(25):
        g = {"k_P": rng.uniform(1, 300), "k_D": rng.uniform(1, 60), "k_F": rng.uniform(0, 1),
             "k_I": rng.uniform(1, 40)}
        r = rng.uniform(0.5, 30)
        vals = {**_sym(g), S.k: 1e3, S.rho: r}
        num = (S.is_positive_definite(S.numeric(S.pid_P(s_b), vals))
               and S.is_positive_definite(S.numeric(Vq, vals)))
        assert S.holds(S.pid_asymptotic_conditions(g, 1e3, r, lM)) == num
        seen.add(("pid", num))
        a_, b_ = rng.uniform(1, 100), rng.uniform(1, 100)
        vals = {**_sym(g), S.k: 1e3, S.alpha: a_, S.beta: b_}
        num = (S.is_positive_definite(S.numeric(S.output_feedback_S(s_b), vals))
               and S.is_positive_definite(S.numeric(Vq2, vals)))
        assert S.holds(S.output_feedback_conditions(g, 1e3, a_, b_, lM)) == num
        seen.add(("of", num))
        if not S.holds(S.output_feedback_necessary(g, a_, b_)):   # then no B can help
            seen.add(("necessary fails", True))
            for B in (np.eye(3) * 0.01, _random_spd(rng, 10.0)):
                Vq_B = quadratic_form_matrix(
                    -S.output_feedback_V_dot_claimed(_num_setting(B), z10), list(z10[:9, :]))
                assert not S.is_positive_definite(S.numeric(Vq_B, vals))
        elif num:
            assert S.holds(S.output_feedback_necessary(g, a_, b_))
    assert len(seen) == 5
