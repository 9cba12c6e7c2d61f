"""Paper 002 (Siciliano): the reference laws (runtime/scenarios/parallel_laws.py) against
independent computations, the printed slips (docs/errata.md) shown on them, and the paper's
claims in closed loop on the compliant-plane plant (runtime/scenarios/parallel.py) at 1 kHz.

Tolerances are set from the measured figures with a margin of 2-10 and from what the claim
allows (a force error of 0.1 N on 10 N, a position error of 1e-5 m); the runs are a few
seconds each (UR5 with its wrist locked unless a test says Panda)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.runtime.scenarios import parallel as P
from hybridgen.runtime.scenarios import parallel_laws as L
from hybridgen.runtime.simulation import PlanePlant, State

from conftest import record_error


@pytest.fixture(scope="module")
def ur5() -> P.Arm:
    return P.arm("ur5")


@pytest.fixture(scope="module")
def panda() -> P.Arm:
    return P.arm("panda")


@pytest.fixture(scope="module")
def ur5_payload() -> P.Arm:
    return P.arm("ur5", payload=True)


def _states(a: P.Arm, count: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (a.q0 + rng.uniform(-0.2, 0.2, a.robot.nv), rng.uniform(-1.0, 1.0, a.robot.nv),
               rng)


# --- the laws against independent computations -----------------------------------------------


def test_passivity_joint_form_is_28_in_task_space(ur5):
    """m = n: the joint-space Slotine-Li torque equals J^T u with u of (28), (42)-(43) written
    with B = J^-T M J^-1, C = J^-T (C_q - M J^-1 J_dot) J^-1, g = J^-T g_q (1e-10 relative)."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    reference = P.circle(plane)
    worst = 0.0
    for q, v, rng in _states(ur5, 50, 1):
        law = P.with_force(P.make_law("passivity", ur5, reference), plane.n)
        law.z[:3] = rng.uniform(-1, 1, 3)
        f_meas, t = rng.uniform(-20, 20, 3), float(rng.uniform(0, 2))
        ts = law.kin.at(q, v)
        Ji = np.linalg.inv(ts.J)
        B = Ji.T @ ts.M @ Ji
        C = Ji.T @ (ts.C_q - ts.M @ Ji @ ts.J_dot) @ Ji
        x_d, xd_dot, xd_ddot = reference(t)
        df = law.f_d + f_meas
        r = xd_dot + 10.0 * (x_d - ts.x) + 0.01 * law.z[:3]
        r_dot = xd_ddot + 10.0 * (xd_dot - ts.x_dot) + 0.01 * df
        u = B @ r_dot + C @ r + Ji.T @ ts.g_q - 50.0 * (ts.x_dot - r) - f_meas
        tau = law.tick(t, q, v, f_meas)
        worst = max(worst, float(np.abs(tau - ts.J.T @ u).max() / np.abs(tau).max()))
    record_error("ur5", "002 passivity joint form vs (28)", worst, 50)
    assert worst <= 1e-10


def test_task_space_C_makes_B_dot_minus_2C_skew(ur5):
    """(6)-(7) for C = J^-T (C_q - M J^-1 J_dot) J^-1: B_dot (central differences of B along
    the motion) - 2 C is skew and C x_dot = Lambda (J M^-1 c - J_dot q_dot) (``mu``)."""
    kin = L.Kinematics(ur5.robot.model, ur5.frame)
    h = 1e-6
    for q, v, _ in _states(ur5, 20, 2):
        ts = kin.at(q, v)
        Ji = np.linalg.inv(ts.J)
        C = Ji.T @ (ts.C_q - ts.M @ Ji @ ts.J_dot) @ Ji
        B_dot = (kin.at(q + h * v, v).Lambda - kin.at(q - h * v, v).Lambda) / (2 * h)
        N = B_dot - 2 * C
        assert np.abs(N + N.T).max() <= 1e-6 * np.abs(B_dot).max()
        assert np.abs(C @ ts.x_dot - ts.mu).max() <= 1e-10 * max(np.abs(ts.mu).max(), 1.0)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_task_space_model_is_1_on_the_plant(request, name):
    """tau = J^T u + N_T tau_0 on the plant (ABA, plane force included): Lambda x_ddot + mu +
    g = u - f exactly (f = -f_meas), whatever tau_0 (J M^-1 N_T = 0); for the Panda N_T
    tau_0 moves the self-motion only."""
    a = request.getfixturevalue(name)
    plane = P.plane_at(a, P.TILTED, 1e4)
    plant = PlanePlant(a.robot.model, a.frame, plane)
    kin = L.Kinematics(a.robot.model, a.frame)
    worst = 0.0
    for q, v, rng in _states(a, 40, 3):
        ts = kin.at(q, v)
        u, tau_0 = rng.uniform(-30, 30, 3), rng.uniform(-5, 5, a.robot.nv)
        tau = ts.J.T @ u + ts.N_T @ tau_0
        q_ddot = plant.accelerations(0.0, State(q, v), tau)[0]
        x_ddot = ts.J @ q_ddot + ts.J_dot_q_dot
        f = -plant.measured_force(State(q, v))
        residual = ts.Lambda @ x_ddot + ts.mu + ts.g - (u - f)
        worst = max(worst, float(np.abs(residual).max() / np.abs(u - f).max()))
    record_error(name, "002 task-space model (1) on the plant", worst, 40)
    assert worst <= 1e-9


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_inverse_dynamics_gives_the_resolved_acceleration_18(request, name):
    """(17) on the plant with the controller's model: x_ddot = a of (19)-(21) (1e-9)."""
    a = request.getfixturevalue(name)
    plane = P.plane_at(a, P.TILTED, 1e4)
    plant = PlanePlant(a.robot.model, a.frame, plane)
    reference = P.circle(plane)
    g = P.ID_GAINS
    for q, v, rng in _states(a, 20, 4):
        law = P.with_force(P.make_law("inverse_dynamics", a, reference), plane.n)
        law.z[:3] = rng.uniform(-1, 1, 3)
        x = State(q, v)
        f_meas = plant.measured_force(x)
        ts = law.kin.at(q, v)
        x_d, xd_dot, xd_ddot = reference(0.3)
        a_cmd = xd_ddot + (g["k_D"] * (xd_dot - ts.x_dot) + g["k_P"] * (x_d - ts.x)
                           + g["k_F"] * (law.f_d + f_meas) + g["k_I"] * law.z[:3]) / g["m_d"]
        tau = law.tick(0.3, q, v, f_meas)
        x_ddot = ts.J @ plant.accelerations(0.0, x, tau)[0] + ts.J_dot_q_dot
        assert np.abs(x_ddot - a_cmd).max() <= 1e-9 * max(np.abs(a_cmd).max(), 1.0)


def test_output_feedback_does_not_use_the_velocity(ur5):
    """(69): the torque and z_next do not depend on q_dot."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    reference = L.constant(P.set_point(plane))
    rng = np.random.default_rng(5)
    q, f = ur5.q0 + 0.01, np.array([0.0, 1.0, -8.0])
    runs = []
    for _ in range(2):
        law = P.with_force(P.make_law("output_feedback", ur5, reference), plane.n)
        law.start(q, np.zeros(3), f)
        runs.append((law.tick(0.0, q, rng.uniform(-2, 2, 3), f), law.z.copy()))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def test_adaptive_regressors(ur5, ur5_payload):
    """(41): Y pi = M q_ddot_r + C q_dot_r + g for the frame body's parameters pi (the
    regressor from differences is the exact linear map, 1e-9); (13), (66): the gravity
    regressor's theta columns carry the payload: g_q(plant) = g_q(model) + Y_g (theta_plant -
    theta_model) (1e-10)."""
    law = P.make_law("passivity_adaptive", ur5, L.constant(np.zeros(3)))
    assert isinstance(law, L.Passivity)
    pid = P.make_law("pid_adaptive_gravity", ur5, L.constant(np.zeros(3)))
    assert isinstance(pid, L.PID)
    body = law.kin.body
    theta_plant = ur5_payload.plant_robot.model.inertias[body].toDynamicParameters()[:4]
    plant_kin = L.Kinematics(ur5_payload.plant_robot.model, ur5.frame)
    for q, v, rng in _states(ur5, 20, 6):
        pi = law.z[3:] + rng.uniform(-0.05, 0.05, 10)
        qr, qrr = rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3)
        base = law._slotine_li(pi, q, v, qr, qrr)
        zero = law._slotine_li(np.r_[1.0, np.zeros(9)], q, v, qr, qrr)
        Y = np.column_stack([law._slotine_li(np.r_[1.0, np.zeros(9)] + e, q, v, qr, qrr) - zero
                             for e in np.eye(10)])
        assert np.abs(base - (zero + Y @ (pi - np.r_[1.0, np.zeros(9)]))).max() \
            <= 1e-9 * np.abs(base).max()
        ts = pid.kin.at(q, np.zeros(3))
        pid.z[3:] = theta_plant
        g_hat, _ = pid.gravity(q, ts)
        g_plant = plant_kin.at(q, np.zeros(3)).g_q
        assert np.abs(g_hat - g_plant).max() <= 1e-10 * np.abs(g_plant).max()


@pytest.mark.parametrize("field, value", [("k_P", 0.0), ("k_D", -1.0), ("k_I", np.nan),
                                          ("alpha", 0.0), ("beta", -2.0), ("dt", 0.0)])
def test_bad_gains_are_refused_naming_the_field(ur5, field, value):
    with pytest.raises(ValueError, match=field):
        L.OutputFeedback(ur5.robot.model, ur5.frame, np.zeros(3), np.zeros(3),
                         **{**P.OF_GAINS, "dt": 1e-3, field: value})


def test_bad_adaptation_gains_are_refused(ur5):
    with pytest.raises(ValueError, match="Gamma"):
        P.make_law("passivity", ur5, L.constant(np.zeros(3))).__class__(
            ur5.robot.model, ur5.frame, L.constant(np.zeros(3)), np.zeros(3), 50.0, 10.0,
            0.01, 1e-3, Gamma=-np.eye(10))
    with pytest.raises(ValueError, match="nu"):
        L.PID(ur5.robot.model, ur5.frame, np.zeros(3), np.zeros(3), **P.PID_GAINS, dt=1e-3,
              nu=0.0, delta=1.0)


# --- errata, shown on the laws -----------------------------------------------------------------


def test_erratum_sign_of_delta_in_42(ur5):
    """(42)-(43) as printed with Delta of (21) is r = x_d_dot - lambda_1 Delta x -
    lambda_2 int Delta f, i.e. the corrected law with lambda_1, lambda_2 negated: the normal
    dynamics s^2 - lambda_1 s - lambda_2 k is unstable and the run leaves (stopped at |f| >
    1e3 N or 0.3 m of travel) while the corrected one converges."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    reference = L.constant(P.set_point(plane))
    good = P.scenario("passivity", ur5, plane, reference, 2.5)
    printed = P.scenario("passivity", ur5, plane, reference, 1.5, source="reference",
                         lambda_1=-10.0, lambda_2=-0.01)
    assert good.diverged_at is None and P.figures(good)["delta_f"] < 0.2
    assert printed.diverged_at is not None and printed.diverged_at < 1.5
    # the generated law refuses the negated gains (its positive checks): tau_safe every tick
    refused = P.generated_law("passivity", ur5, reference, plane.n, lambda_1=-10.0,
                              lambda_2=-0.01)
    r = P.run(ur5, plane, refused, reference, 0.1)
    assert refused.refused == len(r.t) and r.diverged_at is None


def test_erratum_phi_0_in_71_and_the_sign_in_73(ur5):
    """(71) phi_dot = -K v holds only from phi(0) = (beta/alpha) Delta f(0): psi = phi_dot +
    K v obeys psi_dot = -alpha psi, so with the law's start |psi| stays at the discretisation's
    O(dt) level (< 1 N/s here) while the printed phi(0) = beta Delta f(0) gives |psi(0)| =
    beta (alpha - 1) |Delta f(0)|; y of (73) with -k_P d n is 0 at the equilibrium (z' = 0),
    the printed +k_P d n leaves 2 k_P d."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    x_d = P.set_point(plane)
    r = P.scenario("output_feedback", ur5, plane, L.constant(x_d), 2.0)
    g = P.OF_GAINS
    K = plane.K
    df = P.F_D * plane.n + r.f_meas
    phi, v = r.z[:, 6:9], g["beta"] * (r.x - r.z[:, 3:6])
    psi = -g["alpha"] * phi + g["beta"] * df + v @ K.T
    assert np.abs(psi).max() < 1.0
    printed_psi0 = -g["alpha"] * g["beta"] * df[0] + g["beta"] * df[0]
    assert np.linalg.norm(printed_psi0) == pytest.approx(g["beta"] * (g["alpha"] - 1) * P.F_D)
    assert np.linalg.norm(printed_psi0) > 1e4 * np.abs(psi).max()
    y = P.of_state(r, x_d, g)[:, 9]
    d = P.F_D / plane.stiffness + plane.n @ plane.x0 - plane.n @ x_d
    assert abs(y[-1]) < 1e-3
    assert abs(y[-1] + 2 * g["k_P"] * d) == pytest.approx(2 * g["k_P"] * abs(d), rel=1e-3)


# --- Sec. 4: tracking a circle in the plane ----------------------------------------------------


@pytest.mark.parametrize("law, delta_f, tangent", [("inverse_dynamics", 0.01, 1e-5),
                                                   ("passivity", 0.1, 5e-5)])
def test_circle_tracking_with_force_dominance(ur5, law, delta_f, tangent):
    """A 3 cm circle in 2 s in the tilted plane (k = 1e4 N/m), x_d 5 mm behind it: over the
    last 0.5 s of 3 s |Delta f_n| (measured 1.4e-3 N / 0.032 N), the position along n against
    (44) (|error| <= |Delta f_n| / k: the force error is the normal position error times k)
    and the in-plane error (2.4e-6 m / 1.4e-5 m)."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    r = P.scenario(law, ur5, plane, P.circle(plane), 3.0)
    f = P.figures(r)
    assert f["delta_f"] <= delta_f
    assert f["normal_error"] <= delta_f / 1e4 * (1 + 1e-6)
    assert f["tangent_error"] <= tangent
    assert f["min_force"] >= 0.0 and r.diverged_at is None


def test_panda_circle_with_null_space_damping(panda):
    """The redundant Panda (n = 7, null-space damping k_N = 5 N m s/rad) under (17): the same
    claims (measured 4.7e-4 N, 1.7e-6 m)."""
    plane = P.plane_at(panda, P.TILTED, 1e4)
    f = P.figures(P.scenario("inverse_dynamics", panda, plane, P.circle(plane), 2.0))
    assert f["delta_f"] <= 0.01 and f["tangent_error"] <= 1e-5


# --- Sec. 5: regulation, three stiffnesses, several normals, Lyapunov functions ----------------


@pytest.fixture(scope="module")
def pid_runs(ur5):
    runs = {}
    for k in P.STIFFNESSES:
        plane = P.plane_at(ur5, P.TILTED, k)
        runs[k] = P.scenario("pid", ur5, plane, L.constant(P.set_point(plane)), 3.0)
    return runs


@pytest.mark.parametrize("k", P.STIFFNESSES)
def test_pid_reaches_44_47_for_every_stiffness(pid_runs, k):
    """(48) to a point 2 cm behind the plane: Delta f_n -> 0 (measured 0.05 / 0.022 / 0.021 N
    after 3 s) while x_n settles at (44), k^-1 f_d behind x0 (1 cm, 1 mm, 0.1 mm), not at x_d;
    the in-plane error vanishes."""
    r = pid_runs[k]
    f = P.figures(r)
    assert f["delta_f"] <= 0.1
    assert f["normal_error"] <= 0.1 / k * (1 + 1e-6)
    assert f["tangent_error"] <= 1e-6
    assert abs((r.x[-1] - r.plane.x0) @ r.plane.n - P.F_D / k) <= 0.1 / k
    assert abs((r.x_d[-1] - r.x[-1]) @ r.plane.n) >= 0.02 - P.F_D / k - 1e-4  # Delta x_n stays


@pytest.mark.parametrize("normal", [n for n in P.NORMALS if n != "20° about x"])
def test_same_gains_for_every_normal(ur5, normal):
    """n is never seen by the law: the same gains give the same force regulation on the
    other three planes as on the tilted one of ``pid_runs`` (measured 0.0222-0.0223 N after
    3 s, (44) along each n)."""
    plane = P.plane_at(ur5, P.NORMALS[normal], 1e4)
    f = P.figures(P.scenario("pid", ur5, plane, L.constant(P.set_point(plane)), 3.0))
    assert f["delta_f"] <= 0.05 and f["normal_error"] <= 0.05 / 1e4 * (1 + 1e-6)


@pytest.mark.parametrize("k", P.STIFFNESSES)
def test_V_and_W_decrease_along_the_pid_runs(ur5, pid_runs, k):
    """V (58)-(59) with rho inside its interval (k_I k / (k_P + k_F' k), k_D / lambda_M(B))
    and W (60)-(61) (delta = rho, gamma = 0.1 s^-1): P, Q > 0 and P F + F^T P <= 0 (one zero
    eigenvalue: V_dot has no w^2 term), Q F + F^T Q < 0 at the equilibrium; along the run V
    and W never rise by more than 1e-9 of their start and fall by more than 1e4."""
    r = pid_runs[k]
    x_d = P.set_point(r.plane)
    B = P._task_inertia(ur5, P.equilibrium_configuration(ur5, r.plane))
    lo, hi = P.rho_interval(B, k, P.PID_GAINS)
    assert lo < hi
    rho = np.sqrt(lo * hi)
    F = P.F_matrix(B, r.plane.n, k, P.PID_GAINS)
    p_min, p_dot = P.lyapunov_margins(P.P_matrix(B, r.plane.n, k, P.PID_GAINS, rho), F)
    q_min, q_dot = P.lyapunov_margins(P.P_matrix(B, r.plane.n, k, P.PID_GAINS, rho, 0.1), F)
    assert p_min > 0 and p_dot <= 1e-9 * k and q_min > 0 and q_dot < 0
    for gamma in (0.0, 0.1):
        V = P.lyapunov(r, ur5, x_d, P.PID_GAINS, rho, gamma)[::5]
        assert P.monotone(V) <= 1e-9
        assert V[-1] <= 1e-4 * V[0]


def test_V_prime_decreases_along_the_output_feedback_run(ur5):
    """V' (79)-(80) with rho_1, rho_2 of (81)-(82) and k_phi of (83): S > 0 and
    S H + H^T S <= 0 at the equilibrium for the module's gains (k_F = 1, alpha = 50, beta =
    100: chosen to satisfy them), and V' non-increasing along the run, down by 1e6."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    x_d = P.set_point(plane)
    B = P._task_inertia(ur5, P.equilibrium_configuration(ur5, plane))
    s_min, s_dot = P.lyapunov_margins(P.S_matrix(B, 1e4, P.OF_GAINS),
                                      P.H_matrix(B, plane.n, 1e4, P.OF_GAINS))
    assert s_min > 0 and s_dot <= 1e-9
    r = P.scenario("output_feedback", ur5, plane, L.constant(x_d), 2.0)
    V = P.lyapunov_of(r, ur5, x_d, P.OF_GAINS)[::5]
    assert P.monotone(V) <= 1e-9 and V[-1] <= 1e-6 * V[0]


# --- imperfect gravity (62)-(65) and adaptation (66), (41) with an unknown payload -------------


def test_unknown_payload_moves_the_pid_equilibrium_to_64(ur5_payload):
    """0.5 kg the law does not know: (48) reaches (64) (measured 7e-8 m after 4 s), 1.7 mm
    from (44) in the plane while the normal components coincide, and f_e = f_d (65); the
    adaptive gravity law (66) reaches (44) instead (7e-7 m) with its gravity torque estimate
    equal to the plant's at rest (1e-3 of the payload's torque)."""
    a = ur5_payload
    plane = P.plane_at(a, P.TILTED, 1e4)
    x_d = P.set_point(plane)
    x44, x64 = P.equilibrium(plane, x_d), P.imperfect_gravity_equilibrium(a, plane, x_d)
    assert abs((x64 - x44) @ plane.n) <= 1e-12 and np.linalg.norm(x64 - x44) > 1e-3
    pid = P.scenario("pid", a, plane, L.constant(x_d), 4.0)
    assert np.linalg.norm(pid.x[-1] - x64) <= 1e-6
    assert P.figures(pid)["delta_f"] <= 0.01
    adaptive = P.scenario("pid_adaptive_gravity", a, plane, L.constant(x_d), 4.0)
    assert np.linalg.norm(adaptive.x[-1] - x44) <= 2e-5
    # the generated (66) adapts every body's theta (4 per body): at rest it needs only the
    # gravity torque right, g_hat(q) = G(q) theta_hat = g(q) (m = n: J_A invertible), not the
    # mass itself, which it leaves short without excitation
    q = adaptive.q[-1]
    model = a.robot.model
    Y = pin.computeJointTorqueRegressor(model, model.createData(), q, np.zeros(3), np.zeros(3))
    G = np.hstack([Y[:, 10 * i:10 * i + 4] for i in range(model.nv)])
    g_true = pin.computeGeneralizedGravity(a.plant_robot.model, a.plant_robot.model.createData(),
                                           q)
    g_model = pin.computeGeneralizedGravity(model, model.createData(), q)
    g_hat = G @ adaptive.z[-1, 3:]
    assert np.linalg.norm(g_hat - g_true) <= 1e-3 * np.linalg.norm(g_true - g_model)
    estimate = P.payload_mass_estimate(adaptive, "pid_adaptive_gravity", a)
    assert estimate[-1] > estimate[0]  # the tool body's mass estimate moves towards the truth


def test_adaptive_passivity_with_an_unknown_payload(ur5_payload):
    """The circle with 0.5 kg unknown: (41) brings the in-plane error under a quarter of the
    non-adaptive law's over the last 0.5 s of 3 s and its mass estimate from 4.90 kg to
    within 2 % of the true 5.40 kg."""
    a = ur5_payload
    plane = P.plane_at(a, P.TILTED, 1e4)
    plain = P.figures(P.scenario("passivity", a, plane, P.circle(plane), 3.0))
    r = P.scenario("passivity_adaptive", a, plane, P.circle(plane), 3.0)
    body = P.laws.Kinematics(a.robot.model, a.frame).body
    mass = a.plant_robot.model.inertias[body].mass
    assert P.figures(r)["tangent_error"] <= 0.25 * plain["tangent_error"]
    estimate = P.payload_mass_estimate(r, "passivity_adaptive", a)
    assert abs(estimate[-1] - mass) <= 0.02 * mass < abs(estimate[0] - mass)


# --- gain regions: just inside converges, just outside diverges --------------------------------


@pytest.fixture(scope="module")
def bilateral(ur5):
    return P.plane_at(ur5, P.TILTED, 1e4, bilateral=True)


def _boundary(law: str, a: P.Arm, plane) -> tuple[str, float]:
    if law == "inverse_dynamics":
        return "k_I", float(P.id_boundary(P.ID_GAINS["k_F"], plane.stiffness))
    if law == "pid":
        return "k_I", P.boundary_k_I(P.pid_matrix(a, plane), P.PID_GAINS)
    if law == "pid_adaptive_gravity":
        return "k_I", P.boundary_k_I(P.pid_adaptive_matrix(a, plane), P.PID_GAINS)
    return "k_I", P.boundary_k_I(P.of_matrix(a, plane), P.OF_GAINS)


def test_id_boundary_is_routh_hurwitz_of_27():
    """The closed form against the roots of m_d s^3 + k_D s^2 + (k_P + k_F k) s + k_I k."""
    g = P.ID_GAINS
    for k in P.STIFFNESSES:
        k_I = float(P.id_boundary(g["k_F"], k))
        for factor, stable in ((0.99, True), (1.01, False)):
            roots = np.roots([g["m_d"], g["k_D"], g["k_P"] + g["k_F"] * k, factor * k_I * k])
            assert (roots.real.max() < 0) == stable


@pytest.mark.parametrize("law", ["inverse_dynamics", "pid", "pid_adaptive_gravity",
                                 "output_feedback"])
def test_gain_just_outside_the_boundary_diverges(ur5, bilateral, law):
    """k_I at 0.8 and 1.25 times the boundary (Routh-Hurwitz of (27); the eigenvalues of the
    linearisation F (57), with (66), H (78) at (44): necessary and sufficient for local
    stability): inside, |Delta f_n| over the last second is under half its value over
    [0.5, 1] s; outside the run is stopped (|f| > 1e3 N) within 3 s."""
    name, boundary = _boundary(law, ur5, bilateral)
    inside = P.region_run(law, ur5, bilateral, {name: 0.8 * boundary}, True)
    outside = P.region_run(law, ur5, bilateral, {name: 1.25 * boundary}, False)
    assert inside.measured_stable and inside.growth < 0.5
    assert not outside.measured_stable and outside.diverged_at is not None


def test_passivity_boundary_lambda_1_zero(ur5, bilateral):
    """(38): s^2 + lambda_1 s + lambda_2 k is Hurwitz iff lambda_1, lambda_2 > 0: lambda_1 = 2
    converges, lambda_1 = -2 diverges."""
    inside = P.region_run("passivity", ur5, bilateral, {"lambda_1": 2.0}, True)
    outside = P.region_run("passivity", ur5, bilateral, {"lambda_1": -2.0}, False)
    assert inside.measured_stable and not outside.measured_stable


# --- loss of contact ----------------------------------------------------------------------------


@pytest.mark.parametrize("law, t_back", [("pid", 1.5), ("inverse_dynamics", 2.5)])
def test_x_d_off_the_plane_force_dominance_brings_the_contact_back(ur5, law, t_back):
    """x_d 5 cm in front of the plane: the position action pulls the tool off (gap > 1 cm),
    the integral of Delta f = f_d winds up and pushes it back (measured back at 0.77 s (PID),
    2.05 s (inverse dynamics)), and the run ends at f_d and (44) as if x_d were behind it."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    r = P.scenario(law, ur5, plane, L.constant(P.set_point(plane, behind=-0.05)), 4.0)
    loss = P.contact_loss(r)
    assert loss["gap"] > 0.01 and loss["t_back"] <= t_back
    assert P.figures(r)["delta_f"] <= 0.05


# --- the generated controllers against the reference laws ------------------------------------


@pytest.mark.parametrize("law", ["inverse_dynamics", "passivity", "pid"])
def test_generated_laws_follow_the_reference_laws_on_the_ur5(ur5, law):
    """The scenarios run the generated C (generated/ur5_parallel); on the UR5 (m = n, no
    adaptation, Euler state updates in both) its closed loop is the numpy reference law's to
    rounding: the task point of the two runs agrees to 1e-12 m over 1 s."""
    plane = P.plane_at(ur5, P.TILTED, 1e4)
    reference = (P.circle(plane) if law != "pid" else L.constant(P.set_point(plane)))
    gen = P.scenario(law, ur5, plane, reference, 1.0)
    ref = P.scenario(law, ur5, plane, reference, 1.0, source="reference")
    assert gen.diverged_at is None and ref.diverged_at is None
    assert np.abs(gen.x - ref.x).max() <= 1e-12
    assert np.abs(gen.tau - ref.tau).max() <= 1e-9 * np.abs(ref.tau).max()
