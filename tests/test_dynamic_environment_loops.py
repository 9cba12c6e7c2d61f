"""Paper 003 (De Luca–Manes) in closed loop at 1 kHz: every tick on the generated C
(environment_coordinates -> filter_measures -> force_control | motion_control), the torque held
over the tick while the KKT plant of (8)–(9) integrates (runtime.scenarios.dynamic_environment).
Measured on the plant's own state and wrench against error dynamics derived here:

- positions, (24) and (26): the law makes s̈ = a_ref at the tick's start and the torque is held,
  so e = s_des − s follows the exact zero-order-hold solution of ë + K_V ė + K_P e = 0
  (tests/reference.zoh_pd_response), forced by the desired trajectory's Taylor remainder over
  the tick. The continuous solution differs from it by ~0.6 % at 0.3 s (the hold's first-order
  effect, dt K_V / 2 per unit time), so the ZOH one is the prediction;
- forces, (25) and (24): (21) gives λ = λ_des + K_F (λ_des − λ_m) at the tick's start. The
  same-tick λ_m = λ gives (I + K_F) e_λ = 0, e_λ = 0 at once; the one-sample-late
  λ_m[k] = λ[k − 1] (Y constant, λ_des constant) gives e[k] = −K_F e[k − 1];
- the environment under force control moves by its own dynamics B_E s̈_D + n_E = λ_A,ref (21);
- force_control's force integral against a constant model error Δ of (21) (a preload on the
  plate the model lacks): e_A[k+1] = (1 − K_IA dt) e_A[k] to 0, where the proportional law
  keeps −Δ / (1 + K_FA).

Runs are short (0.03–0.6 s simulated).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.scenarios import dynamic_environment as de

from reference import zoh_pd_response

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3
K_P, K_V = 100.0, 20.0  # Gains(): w = 10 rad/s, critically damped
W_GENERAL = (lambda A: A @ A.T + 0.5 * np.eye(6))(
    np.array([[1.0, 0.2, -0.1, 0.0, 0.3, 0.1], [0.0, 0.8, 0.2, -0.2, 0.0, 0.1],
              [0.1, 0.0, 1.2, 0.1, -0.1, 0.0], [0.0, 0.1, 0.0, 0.3, 0.05, -0.02],
              [0.2, 0.0, 0.1, 0.0, 0.25, 0.03], [0.0, -0.1, 0.0, 0.02, 0.0, 0.2]]))
W_ALPHA = np.diag([1.0, 1.0, 1.0, 0.01, 0.01, 0.01])


@pytest.fixture(scope="module")
def pairs():
    names = ("ur5_crank", "ur5_spring_plate", "panda_rigid_plane", "panda_plane")
    return {n: (load(ROOT / "generated" / n), load_task(ROOT / "tasks" / f"{n}.toml"))
            for n in names}


def _quintic(t: np.ndarray, duration: float, height: float) -> np.ndarray:
    """(p, v, a) (3 x len(t)) of the rest-to-rest quintic h (10 x^3 - 15 x^4 + 6 x^5)."""
    x = np.clip(t / duration, 0.0, 1.0)
    inside = (x > 0) & (x < 1)
    p = height * np.polyval([6, -15, 10, 0, 0, 0], x)
    v = height * np.polyval([30, -60, 30, 0, 0], x) / duration * inside
    a = height * np.polyval([120, -180, 60, 0], x) / duration**2 * inside
    return np.array([p, v, a])


def _zoh_with_reference(e0: float, p: np.ndarray, v: np.ndarray, a: np.ndarray, steps: int
                        ) -> np.ndarray:
    """The ZOH response from (e0, 0) with the desired's Taylor remainders over each tick as
    forcings of reference.zoh_pd_response: ė gains r_v = v+ − v − dt a (d = r_v / dt through
    B_d), e gains r_e = p+ − p − dt v − dt² a / 2 (the part B_d d leaves: d_rate)."""
    r_e = p[1:] - p[:-1] - DT * v[:-1] - DT**2 / 2 * a[:-1]
    r_v = v[1:] - v[:-1] - DT * a[:-1]
    d = r_v / DT
    d_rate = (r_e - DT**2 / 2 * d) / DT
    return zoh_pd_response(np.array([e0]), np.zeros(1), K_P, K_V, DT, steps,
                           d=d[:, None], d_rate=d_rate[:, None])[:, 0]


def test_crank_motion_control_errors_decay_as_the_sampled_pd(pairs):
    """1 (a): θ from θ_des(0) + 0.05 rad, ψ from 0.03 rad, θ_des the quintic rise: e_D and e_K
    at 0.1–0.4 s within 5 % of the ZOH predictions (measured: within 0.1 %); the fit s_m from
    q converges every tick; λ_R stays at its desired 0 up to the late sensor's basis change."""
    module, task = pairs["ur5_crank"]
    res = de.crank_motion(module, task, duration=0.45)
    log = res.log
    t = log["t"]
    n = len(t)
    p, v, a = _quintic(np.arange(n + 1) * DT, 2.0, 1.5)
    e_D = p[:n] - log["s"][:, 0]
    e_K = -log["s"][:, 1]
    pred_D = _zoh_with_reference(e_D[0], p, v, a, n)
    pred_K = zoh_pd_response(np.array([e_K[0]]), np.zeros(1), K_P, K_V, DT, n)[:, 0]
    assert e_D[0] == pytest.approx(-0.05, abs=1e-12) and e_K[0] == pytest.approx(-0.03)
    for c in (100, 200, 300, 400):
        for measured, predicted in ((e_D, pred_D), (e_K, pred_K)):
            ratio, expected = measured[c] / measured[0], predicted[c] / predicted[0]
            assert abs(ratio - expected) <= 0.05 * abs(expected), (c, ratio, expected)
            assert abs(ratio - expected) <= 1e-3, (c, ratio, expected)
    np.testing.assert_allclose(log["out_e_D"][:, 0], e_D, atol=1e-10)  # s_m = plant's s
    assert np.all(log["converged"] == 1)
    assert np.abs(log["lambda"][:, 1:]).max() < 1e-2  # N, N m


def _late_ratios(e: np.ndarray, e_start: float, floor: float) -> np.ndarray:
    e = np.concatenate([[e_start], e])
    keep = np.abs(e[:-1]) > floor
    return e[1:][keep] / e[:-1][keep]


@pytest.mark.parametrize("name", ["ur5_spring_plate", "panda_rigid_plane"])
@pytest.mark.parametrize("k_f", [0.5, 0.2])
def test_a_late_force_measurement_gives_e_k_equal_minus_K_F_e_k_minus_1(pairs, name, k_f):
    """From a lighter press (6 N instead of 10 N) with the wrench read one tick late, the
    force error on the plant obeys e[k] = −K_F e[k−1]: for K_F = 0.5 it halves and flips sign
    every tick. Measured while |e| > 1e-4 |λ| (the law's algebra holds to ~1e-9 |λ|)."""
    module, task = pairs[name]
    run = de.plate_press if name == "ur5_spring_plate" else de.plane_press
    gains = de.Gains(K_FA=k_f, K_FR=k_f)
    res = run(module, task, duration=0.03, gains=gains)
    press = 10.0 if name == "ur5_spring_plate" else -10.0
    e = press - res.log["lambda"][:, 0]
    e_start = press - 0.6 * press
    assert e[0] == pytest.approx(-k_f * e_start, rel=1e-9)
    ratios = _late_ratios(e, e_start, 1e-4 * abs(press))
    assert ratios.size >= 5
    assert np.all(np.abs(ratios + k_f) <= 0.05 * k_f)
    np.testing.assert_allclose(ratios, -k_f, atol=1e-5)
    if name == "ur5_spring_plate":  # λ_R (the moments) stay at their desired 0
        assert np.abs(res.log["lambda"][:, 1:]).max() < 1e-9 * abs(press)


@pytest.mark.parametrize("name", ["ur5_spring_plate", "panda_rigid_plane"])
def test_a_same_tick_force_measurement_removes_the_error_at_once(pairs, name):
    """(I + K_F) e_λ = 0: with the exact same-tick wrench the force error is zero from the
    first tick (to the law's rounding), although the plate and the plane start 4 N lighter."""
    module, task = pairs[name]
    run = de.plate_press if name == "ur5_spring_plate" else de.plane_press
    res = run(module, task, duration=0.02, sensor="same")
    press = 10.0 if name == "ur5_spring_plate" else -10.0
    e = press - res.log["lambda"][:, 0]
    assert np.abs(e).max() <= 1e-9 * abs(press)
    np.testing.assert_allclose(res.log["lambda_m"][:, 0], res.log["lambda"][:, 0],
                               atol=1e-9 * abs(press))


def _crank_own_dynamics(lam: np.ndarray, inertia: float, friction: float) -> np.ndarray:
    """θ at the ticks of I θ̈ + b θ̇ = λ_k held over tick k, from rest: exact (first order in
    θ̇): θ̇+ = a θ̇ + (1 − a) λ / b, θ+ = θ + dt λ / b + (θ̇ − λ / b)(I / b)(1 − a),
    a = exp(−b dt / I)."""
    a = np.exp(-friction * DT / inertia)
    theta, rate, out = 0.0, 0.0, []
    for lk in lam:
        out.append(theta)
        terminal = lk / friction
        theta += DT * terminal + (rate - terminal) * inertia / friction * (1 - a)
        rate = a * rate + (1 - a) * terminal
    return np.array(out)


def test_the_crank_under_force_control_moves_by_its_own_dynamics(pairs):
    """1 (b): λ_A,des a smooth 0 -> 0.3 N m rise: λ_A on the plant equals λ_A,ref at every
    tick's start (21), the generated s_ddot_D equals the plant's θ̈, and θ follows
    I_c θ̈ + b_c θ̇ = λ_A,ref (exact ZOH integration here). Under the held torque λ_A drifts
    from λ_A,ref within the tick at the plant's rate λ̇ (measured by a forward difference), so
    the held-λ_A,ref prediction is off by at most t (dt / 2) max|λ̇| / b_c (the crank's
    l1 gain from force to angle over t is at most t / b_c), with a 10 % margin for the
    drift's curvature; with the drift added the prediction agrees to < 1 % of that."""
    module, task = pairs["ur5_crank"]
    res = de.crank_force(module, task, duration=0.6)
    log = res.log
    inertia, friction = task.environment.defaults
    lam_ref = log["out_lambda_A_ref"][:, 0]
    theta = log["s"][:, 0]
    own = _crank_own_dynamics(lam_ref, inertia, friction)
    np.testing.assert_allclose(log["lambda"][:, 0], lam_ref, atol=1e-9)
    np.testing.assert_allclose(log["out_s_ddot_D"][:, 0], log["s_ddot"][:, 0], atol=1e-8)
    rate = res.figures["held_rate_max"]
    bound = 1.1 * log["t"][-1] * DT / 2 * rate / friction
    travel = np.abs(theta).max()
    assert travel > 0.05  # the crank did turn
    assert np.abs(theta - own).max() <= bound
    assert np.abs(theta - own).max() <= 0.05 * travel
    np.testing.assert_allclose(res.curves["theta_own"], own, atol=1e-9)  # the runtime's RK4
    assert res.figures["own_dynamics_drift_error"] <= 0.01 * bound


def test_the_spring_plate_moves_by_its_own_dynamics(pairs):
    """2: pressing 10 N from a 6 N rest, the plate goes to 5 mm by m_p ẅ + b_p ẇ + k_p w =
    λ_A,ref; the held-λ_A,ref prediction is off by at most ||h||_1 (dt / 2) max|λ̇| (h: the
    plate's impulse response, 10 % margin), within 5 % of the travel."""
    module, task = pairs["ur5_spring_plate"]
    res = de.plate_press(module, task, duration=0.5)
    m, b, k = task.environment.defaults
    wn, zeta = np.sqrt(k / m), b / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    tt = np.linspace(0, 0.5, 50001)
    h_l1 = np.trapezoid(np.abs(np.exp(-zeta * wn * tt) * np.sin(wd * tt) / (m * wd)), tt)
    bound = 1.1 * h_l1 * DT / 2 * res.figures["held_rate_max"]
    f = res.figures
    assert f["travel"] == pytest.approx(4.0 / k, rel=0.5)  # towards 10/k from 6/k
    assert f["own_dynamics_error"] <= bound
    assert f["own_dynamics_error"] <= 0.05 * f["travel"]
    assert f["own_dynamics_drift_error"] <= 0.05 * bound


def test_the_force_integral_removes_a_constant_model_error(pairs):
    """A 2 N preload on the plate that the task's n_E lacks (the kind of error the MuJoCo
    contact's misread penetration makes, docs/mujoco.md) gives a constant Δ = λ_A − λ_A,ref
    (spread < 1e-5 of it); at K_IA = 0 the error stays at −Δ / (1 + K_FA) (1e-5 N), at
    K_IA = 5 s^-1 it falls by (1 − K_IA dt)^n over 0.6 s to 1e-4 relative, the exact
    sampled decay of docs/003's derivation (e^(−K_IA t) to 0.8 %: n K_IA² dt² / 2)."""
    module, task = pairs["ur5_spring_plate"]
    off = de.plate_preload(module, task, 0.0, duration=0.05)
    on = de.plate_preload(module, task, 5.0)
    for res in (off, on):
        f = res.figures
        assert 0.5 < f["delta"] < de.PLATE_PRELOAD and f["delta_spread"] < 1e-5 * f["delta"]
    assert off.figures["e_last"] == pytest.approx(off.predicted["e_proportional"], abs=1e-5)
    assert on.figures["e_first"] == pytest.approx(off.figures["e_first"], abs=1e-12)
    assert on.figures["ratio"] == pytest.approx(on.predicted["ratio"], rel=1e-4)
    assert on.predicted["ratio"] == pytest.approx(np.exp(-5.0 * 0.598), rel=1e-2)
    assert np.abs(on.log["out_z_A_next"]).max() < 10.0 / 5.0  # the clamp never acted


def test_the_force_integral_with_a_late_force_needs_k_ia_dt_below_1(pairs):
    """The preload of the test above with the force measured one tick late (the harness's
    default sensor, MuJoCo's wrench): e_A follows the late loop's recurrence e_A[k] =
    −(1 + K_FA) K_IA z_A[k] − K_FA e_A[k−1] − Δ (docs/003's derivation; Schur iff
    K_IA dt < 1 at K_FA = 0.5) to 2e-5 of its start (4e-6 measured) at K_IA = 5 and 800
    s^-1 and converges (800: |l| = 0.837, 3e-8 of the start after 0.1 s); K_IA = 1200 s^-1,
    which before the check fell into a ±18.9 N, 250 Hz limit cycle bounded only by the clamp
    (docs/003), is refused naming K_IA (its condition output
    K_IA_stability = 1 − dt K_IA)."""
    module, task = pairs["ur5_spring_plate"]
    for K_IA, duration in ((5.0, 0.3), (800.0, 0.1)):
        res = de.plate_preload(module, task, K_IA, duration=duration, sensor="late")
        e, model = res.curves["e_A"], res.curves["e_model"]
        np.testing.assert_allclose(e, model, rtol=0, atol=2e-5 * abs(e[0]))
        assert (res.log["out_K_IA_stability"][:, 0] == 1 - K_IA * DT).all()
    assert abs(e[-1]) < 1e-7 * abs(e[0])
    with pytest.raises(InputError, match="K_IA_stability"):
        de.plate_preload(module, task, 1200.0, duration=0.01, sensor="late")
    for sensor in ("sampled", "lat"):  # its recurrence models "same" and "late" only
        with pytest.raises(ValueError, match="sensor"):
            de.plate_preload(module, task, 5.0, duration=0.01, sensor=sensor)


def test_the_plate_s_K_error_decays_as_the_sampled_pd(pairs):
    """2: the 5 mm, −3 mm, 0.02 rad start error on the line at 2 cm/s (no acceleration: no
    reference forcing) decays as the ZOH PD from (e0, ė0 = the line's rate) in each of x, y,
    φ, within 5 % at 0.1–0.3 s."""
    module, task = pairs["ur5_spring_plate"]
    res = de.plate_press(module, task, duration=0.31)
    log = res.log
    n = len(log["t"])
    velocity = de.PLATE_PATH[0]
    desired = de.PLATE_S0[1:] + np.outer(log["t"], velocity)
    e = desired - log["s"][:, 1:]
    pred = zoh_pd_response(e[0], velocity, K_P, K_V, DT, n)
    for c in (100, 200, 300):
        np.testing.assert_allclose(e[c], pred[c], rtol=0.05, atol=0.05 * np.abs(pred[c]).max())
        assert np.abs(e[c] - pred[c]).max() <= 1e-3 * np.abs(e[0]).max()


def _joints(name: str) -> dict:
    return json.loads((ROOT / "generated" / name / "manifest.json").read_text())["robot"]


def test_the_rigid_plane_law_is_paper_000s_decoupled_control(pairs):
    """d = 0: (20) with (J B⁻¹)* = Jᵀ Λ_0 is 000's (21) with N = Y_R, T = T_K, Φ_e = 0, b_e = 0,
    Ṫβ = Ṫṡ, A = B = 1, θ̇'_u = T_K a_K,ref, f_c_u = Y_R λ_R,ref and the same τ_0, on the
    states of a sliding, pressing run: equal to 1e-9 relative. panda_plane and
    panda_rigid_plane are the same Panda (fingers locked): same joints, model hash, frame."""
    assert _joints("panda_plane") == _joints("panda_rigid_plane")
    module, task = pairs["panda_rigid_plane"]
    m000, _ = pairs["panda_plane"]
    res = de.plane_press(module, task, duration=0.1)
    log = res.log
    worst = 0.0
    for k in range(0, len(log["t"]), 5):
        s, s_dot = log["s_m"][k], log["s_dot_m"][k]
        env = module["environment"](s=s, s_dot=s_dot)
        T_K, Y_R = env["T"], env["Y"]
        v = log["v"][k]
        tau = m000["decoupled_control"](
            q=log["q"][k], q_dot=v, N=Y_R, T=T_K, T_dot_beta=env["T_dot_s_dot"],
            Phi_e=np.zeros((6, 6)), b_e=np.zeros(6), A=np.eye(6), B=np.eye(6),
            theta_dot_prime_u=T_K @ log["out_a_K_ref"][k],
            f_c_u=Y_R @ log["out_lambda_R_ref"][k], tau_0=-5.0 * v)["tau"]
        worst = max(worst, np.linalg.norm(tau - log["out_tau"][k])
                    / np.linalg.norm(log["out_tau"][k]))
    assert worst < 1e-9
    assert np.abs(log["v"]).max() > 1e-3  # the states move (sliding, turning)


def test_off_model_measurements_are_filtered_out(pairs):
    """A measured twist W⁻¹ Y_R c (W-orthogonal to span T) and wrench W T_K c' (W⁻¹-orthogonal
    to span Y), with a metric W without structural zeros: the filter's residual outputs are
    exactly their share, |v_off|_W / |v_m + v_off|_W and |F_off|_W⁻¹ / |F_m + F_off|_W⁻¹, and
    the torques and the motion do not change. W plays no role for model measurements (v_m =
    J q̇ ∈ span T, F_m ∈ span Y): τ is the same for 1, W_alpha and W. A component only
    Euclidean-orthogonal to span T does pass a non-diagonal W (the test is not vacuous)."""
    module, task = pairs["ur5_spring_plate"]
    clean = de.plate_press(module, task, duration=0.05, W=W_GENERAL)
    noisy = de.plate_press(module, task, duration=0.05, W=W_GENERAL,
                           off_model=de.off_model_components())
    a, b = clean.log, noisy.log
    Wi = np.linalg.inv(W_GENERAL)

    def norm(x: np.ndarray, M: np.ndarray) -> float:
        return float(np.sqrt(x @ M @ x))

    for k in range(len(b["t"])):
        v_off, F_off, v_m, F_m = b["v_off"][k], b["F_off"][k], b["v_m"][k], b["F_m"][k]
        assert norm(v_off, W_GENERAL) > 0 and norm(F_off, Wi) > 0
        assert b["residual_v"][k] == pytest.approx(
            norm(v_off, W_GENERAL) / norm(v_m + v_off, W_GENERAL), rel=1e-6, abs=1e-9)
        assert b["residual_F"][k] == pytest.approx(
            norm(F_off, Wi) / norm(F_m + F_off, Wi), rel=1e-6)
    assert a["residual_v"].max() < 1e-9 and a["residual_F"].max() < 1e-9
    assert b["residual_F"].min() > 1e-3
    for x, y in zip(a["out_tau"], b["out_tau"], strict=True):
        assert np.linalg.norm(x - y) <= 1e-10 * np.linalg.norm(x)
    assert np.abs(a["s"] - b["s"]).max() < 1e-12
    assert de.w_independence(clean.setup, a, "force_control", [W_ALPHA, W_GENERAL],
                             ticks=10) < 1e-9
    k = len(a["t"]) - 1
    env = module["environment"](s=a["s_m"][k], s_dot=a["s_dot_m"][k],
                                env_params=np.array(task.environment.defaults))
    Y_R = env["Y"][:, 1:]  # Euclidean-orthogonal to span T, not W-orthogonal
    base = module["filter_measures"](s=a["s_m"][k], v_m=a["v_m"][k], F_m=a["F_m"][k],
                                     W=W_GENERAL)["s_dot"]
    moved = module["filter_measures"](s=a["s_m"][k], v_m=a["v_m"][k] + 0.01 * Y_R[:, 0],
                                      F_m=a["F_m"][k], W=W_GENERAL)["s_dot"]
    assert np.abs(moved - base).max() > 1e-5


def test_a_wrench_sampled_at_the_tick_carries_the_ticks_drift(pairs):
    """A sensor read at the tick's start, before the new torque acts, gives the wrench of the
    previous torque at the new state: λ_m[k] = λ[k−1] + δ_k, δ_k the drift over the held tick.
    The law then gives e[k] = −K_F (e[k−1] − δ_k) (to rounding), and δ_k = dt dλ/dt|held to
    first order (within 5 % here): while the plate moves the error does not vanish but stays
    at most K_F / (1 − K_F) max|δ| (the geometric series of the recursion)."""
    module, task = pairs["ur5_spring_plate"]
    res = de.plate_press(module, task, duration=0.04, sensor="sampled")
    log = res.log
    e = 10.0 - log["lambda"][:, 0]
    delta = de.sampled_drift(log)
    np.testing.assert_allclose(e[1:], -0.5 * (e[:-1] - delta), atol=1e-9)
    rates = de.held_lambda_rates(res.setup, log)[:-1, 0]
    np.testing.assert_allclose(delta, DT * rates, rtol=0.05, atol=0.05 * np.abs(delta).max())
    assert np.abs(delta).max() > 1e-2  # N: a drift worth a sensor's attention
    assert np.abs(e[20:]).max() <= 0.5 / (1 - 0.5) * np.abs(delta).max() + 2 * 0.5**20
