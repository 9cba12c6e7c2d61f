"""The MuJoCo table harness on robots its constants were not tuned on (docs/mujoco.md, "Other
robots"): a UR10 and a Kinova Jaco (continuous joints, a tool frame rotated from its flange)
holding panda_plane's flat face (r = 3, tool frame), generated into a temporary folder.

- tick_000_real's tilt damping and stiffness (``mujoco_contact.real_gains``): the critical
  damping 2 sqrt(k / Phi_ii) of the tilts' 3000 N m/rad puts dt sum_j sqrt(d_i d_j) |Phi_ij|
  at 1.41 (UR10: inside REAL_SPAN, unscaled) and 3.93 (Kinova: beyond the tick's sampled
  region, 2; the fixed 40 N m s/rad used before gave 6.6 and 51) at the start; scaled
  (stiffness c^2, damping c), zeta stays 1 and the slide runs; on the Panda c = 1.
- the impedance baseline's rotational gains (``impedance_gains``): 5 N m s/rad diverged in the
  approach on both wrists.
- continuous joints: MuJoCo's URDF importer made them hinges limited to the URDF's ignored
  bounds.
- the harness's force and compliance constants (docs/real-contact.md, R4, R5): the touchdown
  threshold, a fixed 1 N, was crossed 0.18 s late on the Jaco (its impact at 2 cm/s: 0.74 N)
  and never at f_d = 1 N on the stiff contact; the loss rule's contact compliance, the
  Panda's 9.4e-6 m/N, is 0.43 of the Jaco's penetration at rest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import generate
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.scenarios import mujoco_contact as mc
from hybridgen.runtime.scenarios.common import start_configuration
from hybridgen.runtime.simulation.mujoco_plant import Table

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = {"ur10_plane": "UR10", "kinova_plane": "Kinova Jaco"}  # mc.OTHER_ROBOTS' labels
FUNCTIONS = ("dynamics", "contact", "tick_000_real")


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    """name -> (task, generated module, start configuration)."""
    root = tmp_path_factory.mktemp("holdout")
    out = {}
    for name, label in ROBOTS.items():
        task = load_task(mc.other_robot_task(label, root, FUNCTIONS))
        out[name] = (task, load(generate(task, root / name)), start_configuration(task))
    return out


def _tick_inputs(module, task, q0, d_f, k_f):
    nv = task.robot.model.nv
    zeros6, eye6 = np.zeros(6), np.eye(6)
    return dict(q=q0, q_dot=np.zeros(nv), v_e=zeros6, f_meas=zeros6,
                Lambda_0o=np.zeros((6, 6)), alpha_d=np.array([mc.F_D, 0.0, 0.0]),
                z=np.zeros(3), k_p=np.full(3, mc.FORCE_KP), k_i=np.full(3, mc.FORCE_KI),
                dt=np.array([mc.DT]), Phi_e=np.zeros((6, 6)), b_e=zeros6, A=eye6, B=eye6,
                theta_dot_prime_u=zeros6, tau_0=np.zeros(nv), e_x=zeros6, d_f=d_f, k_f=k_f,
                z_max=mc.REAL_Z_MAX, k_t=np.array([mc.REAL_K_T]), held=np.ones(3))


def _lambda_and_N(module, q0, nv):
    d = module["dynamics"](q=q0, q_dot=np.zeros(nv))
    Lam = np.linalg.inv(d["J"] @ np.linalg.solve(d["M"], d["J"].T))
    return Lam, module["contact"](q=q0, q_dot=np.zeros(nv), v_e=np.zeros(6))["N"]


@pytest.mark.parametrize("name", ROBOTS)
def test_real_gains_inside_the_ticks_region(robots, name):
    """real_gains at the start: the tick accepts them with its stability margin at least
    2 - REAL_SPAN (equal where they are scaled); on the Kinova, whose unscaled critical
    damping lies beyond the sampled region, those are refused and the stiffness is scaled by
    c^2 (< REAL_K)."""
    task, module, q0 = robots[name]
    Lam, N = _lambda_and_N(module, q0, task.robot.model.nv)
    d_f, k_f = mc.real_gains(N, Lam)
    Phi_tilt = np.diag(N.T @ np.linalg.solve(Lam, N))[1:]
    out = module["tick_000_real"](**_tick_inputs(module, task, q0, d_f, k_f))
    assert out["stability"][0] >= 2 - mc.REAL_SPAN - 1e-9
    if name == "kinova_plane":
        unscaled = np.concatenate([d_f[:1], 2 * np.sqrt(mc.REAL_K[1:] / Phi_tilt)])
        with pytest.raises(InputError, match="stability"):
            module["tick_000_real"](**_tick_inputs(module, task, q0, unscaled, mc.REAL_K))
        assert out["stability"][0] == pytest.approx(2 - mc.REAL_SPAN, abs=1e-9)
        assert np.all(k_f[1:] < mc.REAL_K[1:])


def _modal_damping_ratios(P: np.ndarray, k: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The modal damping ratios of x'' = -P (diag(k) x + diag(d) x') (P: n x n inverse
    inertia, k > 0, d): with y = K^1/2 x, S = K^1/2 P K^1/2 = U Omega^2 U^T (the undamped
    modes), zeta_i = (U^T K^1/2 P D K^-1/2 U)_ii / (2 omega_i) (1 per column when P is
    diagonal and d_i = 2 sqrt(k_i / P_ii))."""
    r = np.sqrt(k)
    w2, U = np.linalg.eigh(r[:, None] * P * r[None, :])
    C = U.T @ (r[:, None] * P * (d / r)[None, :]) @ U
    return np.diag(C) / (2 * np.sqrt(w2))


@pytest.mark.parametrize("name", ["panda_plane", *ROBOTS])
@pytest.mark.parametrize("f_d", [mc.F_D, 1.0])
def test_tilt_loop_damping_ratio_at_the_start(robots, name, f_d):
    """The free tilt loop x'' = -Phi_tt (K x + D x') (R1) on the tick's own Phi = N^T
    Lambda_0^-1 N at the start pose, its 2 x 2 tilt block with the coupling that real_gains
    (which uses the diagonal) leaves out, at f_d = 10 N and 1 N: the modal damping ratios
    within 5 % of 1 (the Panda's 0.969 and 1.029 from Phi_23 = 2.0 (kg m^2)^-1, the UR10's
    and the Jaco's 1.000; the former fixed 40 N m s/rad: 1.5-13; the damping of 10 N at
    1 N, before it followed f_d: 3.1-3.3); during the ramp (stiffness times ramp, damping
    kept) they are those over sqrt(ramp), 2 at a quarter of f_d (>= 1, the safe side)."""
    if name == "panda_plane":
        task, module = load_task(ROOT / "tasks" / "panda_plane.toml"), load(
            ROOT / "generated" / "panda_plane")
        q0 = mc.Q0
    else:
        task, module, q0 = robots[name]
    Lam, N = _lambda_and_N(module, q0, task.robot.model.nv)
    d_f, k_f = mc.real_gains(N, Lam, f_d)
    P = (N.T @ np.linalg.solve(Lam, N))[1:, 1:]
    zeta = _modal_damping_ratios(P, k_f[1:], d_f[1:])
    assert np.all(np.abs(zeta - 1) < 0.05), zeta
    d_r, k_r = mc.real_gains(N, Lam, f_d, 0.25)
    assert np.array_equal(d_r, d_f)
    assert _modal_damping_ratios(P, k_r[1:], d_r[1:]) == pytest.approx(2 * zeta, rel=1e-9)


def test_real_gains_keep_the_pandas_constants():
    """On the Panda's start pose real_gains is unscaled: REAL_K and its critical damping
    (20.4 and 21.5 N m s/rad)."""
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    module = load(ROOT / "generated" / "panda_plane")
    Lam, N = _lambda_and_N(module, mc.Q0, task.robot.model.nv)
    d_f, k_f = mc.real_gains(N, Lam)
    Phi_tilt = np.diag(N.T @ np.linalg.solve(Lam, N))[1:]
    assert d_f[1:] == pytest.approx(2 * np.sqrt(mc.REAL_K[1:] / Phi_tilt), rel=0, abs=0)
    assert d_f[1:] == pytest.approx([20.4, 21.5], abs=0.05)
    assert k_f == pytest.approx(mc.REAL_K, rel=0, abs=0)
    K, D = mc.impedance_gains(Lam)
    assert np.array_equal(K, mc.IMPEDANCE_K) and np.array_equal(D, mc.IMPEDANCE_D)


@pytest.mark.parametrize("name", ROBOTS)
def test_ramp_start_gains_accepted(robots, name):
    """The ramp's first tick (ramp = 0) at f_d = 10 N and 1 N: real_gains gives the tilts
    k = 0 and the damping of the held f_d (> 0: the tilts are damped from touchdown; damping
    that followed the ramp left them free, +3.73 N touchdown overshoot at mu = 1 stiff) and
    tick_000_real accepts them (status 0); a negative or NaN f_d, a ramp outside [0, 1]
    raise naming it."""
    task, module, q0 = robots[name]
    Lam, N = _lambda_and_N(module, q0, task.robot.model.nv)
    fn = module["tick_000_real"]
    for f_d in (mc.F_D, 1.0):
        d_f, k_f = mc.real_gains(N, Lam, f_d, 0.0)
        assert np.array_equal(k_f, [0.0, 0.0, 0.0])
        assert np.array_equal(d_f, mc.real_gains(N, Lam, f_d)[0]) and np.all(d_f > 0)
        fn(**{**_tick_inputs(module, task, q0, d_f, k_f), "alpha_d": np.zeros(3)})
        assert fn.last_status == 0
    for bad in (-1e-9, float("nan")):
        with pytest.raises(ValueError, match="f_d must be finite and >= 0"):
            mc.real_gains(N, Lam, bad)
    for bad in (-1e-9, 1.0 + 1e-9, float("nan")):
        with pytest.raises(ValueError, match="ramp must be finite and in"):
            mc.real_gains(N, Lam, mc.F_D, bad)


@pytest.mark.parametrize("controller", ["real", "impedance"])
def test_slide_runs_on_a_ur10(robots, controller):
    """1.2 s: the approach, touchdown and the press; the old gains refused every tick (real)
    or diverged before touchdown (impedance)."""
    task, module, q0 = robots["ur10_plane"]
    run = mc.slide(module, task, controller, Table(mu=0.3), "mu=0.3", duration=1.2, q0=q0)
    f = run.figures
    assert f["refusals"] == 0 and 0.45 < f["touchdown"] < 0.6
    press = run.log["phase"] == "press"
    assert abs(run.log["f_n"][press][-50:].mean() - mc.F_D) < 1.0
    assert np.degrees(run.log["tilt"][press].max()) < 0.5


def test_continuous_joints_unlimited(robots):
    task, _, q0 = robots["kinova_plane"]
    plant = mc.plant_for(task, None, q0)
    model = task.robot.model
    for jid in range(1, model.njoints):
        limited = plant.mj.jnt_limited[plant.mj.joint(model.names[jid]).id]
        assert limited == (model.joints[jid].nq == 1), model.names[jid]


@pytest.mark.parametrize("name", ROBOTS)
def test_wrench_convention_on_a_rotated_tool_frame(robots, name):
    """The tool frame turned from its joint's frame (tool0, the Jaco's end effector), the pad on
    the table (gap 0), tau = g + J^T f_push - 20/s M q_dot (the Panda test's 5 N m s/rad is
    unstable on these wrists at 0.5 ms), f_push = 10 N along the tool's z and 0.05 N m about
    its x, 0.6 s: near rest (below 5 mrad/s: nothing holds the pad on a frictionless table)
    the wrench read from the contacts is f_push to 2 % (test_mujoco_plant's check, on the
    Panda there)."""
    task, module, q0 = robots[name]
    frame = task.robot.model.frames[task.robot.frame_id]
    assert np.linalg.norm(frame.placement.rotation - np.eye(3)) > 1.0
    plant = mc.plant_for(task, Table(mu=0.0), q0)
    R0, p0 = plant.placement()
    f_push = np.concatenate([10.0 * R0[:, 2], 0.05 * R0[:, 0]])
    for _ in range(600):
        x = plant.state()
        d = module["dynamics"](q=x.q, q_dot=x.v)
        plant.step(d["g"] + d["J"].T @ f_push - 20.0 * d["M"] @ x.v)
    f_c, count = plant.wrench()
    assert count >= 3 and np.abs(plant.state().v).max() < 5e-3  # frictionless: a slow drift
    assert np.abs(f_c - f_push).max() < 0.02 * 10.0, (f_c, f_push)
    assert abs(f_c[3:] @ R0[:, 0] - 0.05) < 0.01
    # the loss rule's compliance (R4) against the penetration at rest: the Panda's constant
    # is 0.43 (Jaco) and 0.47 (UR10) of it
    depth = float(R0[:, 2] @ (plant.placement()[1] - p0))  # m into the table
    c = mc.compliance(Table(mu=0.0), float(plant.mj.body_invweight0[plant.body_id, 0]))
    assert abs(depth - 10.0 * c) < 0.03 * depth, (depth, 10.0 * c)
    assert abs(depth - 10.0 * mc.COMPLIANCE) > 0.4 * depth


def test_effort_limits_honoured(robots, tmp_path):
    """The OSC baseline on the UR10 with the shoulder pan's effort limit lowered to 5 N m (its
    torque peaks at 10 N m in the press; the plant's qfrc_applied has no limit of its own):
    the torque the plant gets stays within it, and the clipped ticks are counted."""
    task, module, q0 = robots["ur10_plane"]
    path = tmp_path / "ur10_limited.toml"
    text = mc.other_robot_task("UR10", tmp_path, FUNCTIONS).read_text()
    path.write_text(text.replace('name = "ur10_plane"', 'name = "ur10_limited"').replace(
        'frame = "tool0"\n[contact]',
        'frame = "tool0"\neffort_limits = { shoulder_pan_joint = 5.0 }\n[contact]'))
    limited = load_task(path)
    run = mc.slide(module, limited, "osc", Table(mu=0.3), "mu=0.3", duration=1.2, q0=q0)
    tau = np.array(run.log["tau"])
    assert np.abs(tau[:, 0]).max() <= 5.0 and run.figures["saturated"] > 0
    assert np.abs(tau[:, 1:]).max() < 330.0


def test_default_start_is_the_tasks(robots):
    """Without a q0 the slide starts at the task's start_configuration (the Panda's Q0, a
    7-vector, was the default for every robot: a size error on a UR10)."""
    task, module, q0 = robots["ur10_plane"]
    run = mc.slide(module, task, "osc", Table(mu=0.0), "mu=0", duration=0.1)
    assert np.allclose(mc.plant_for(task, None).state().q, q0) and run.log["t"].size == 100
    panda = load_task(ROOT / "tasks" / "panda_plane.toml")
    assert np.array_equal(mc.default_start(panda), mc.Q0)


def test_touchdown_at_the_first_contact_tick(robots, monkeypatch):
    """The Jaco, 0.37 kg along the normal, lands at 2 cm/s (its guarded speed, 0.5 f_d tau_c /
    (2 m_n) = 0.13 m/s, is above DESCENT) with an impact 2 m_n v / tau_c = 0.74 N: the
    Panda's fixed 1 N threshold was crossed 0.18 s later, the approach pressing on;
    ``touch_threshold`` (0.25 of the impact here) takes over at the first contact tick."""
    task, module, q0 = robots["kinova_plane"]

    def touchdown() -> float:
        return mc.slide(module, task, "real", Table(mu=0.3), "mu=0.3", duration=0.75,
                        q0=q0).figures["touchdown"]

    assert touchdown() < mc.GAP / mc.DESCENT + 0.005
    monkeypatch.setattr(mc, "touch_threshold", lambda f_d, impact: 1.0)  # the Panda's 1 N
    assert not touchdown() < mc.GAP / mc.DESCENT + 0.1


def test_touchdown_at_a_small_desired_force(monkeypatch):
    """The Panda pressing f_d = 1 N on the stiff contact: the guarded approach lands at
    0.12 mm/s, an impact of 0.5 N, below the fixed 1 N threshold, which the run never crossed;
    TOUCH f_d = 0.1 N is crossed at the first contact (0.713 s: the guard's 0.21 s, R5) and
    the press holds 1 N to 2 %."""
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    module = load(ROOT / "generated" / "panda_plane")
    scene = "mu=0.3, stiff contact"

    def run() -> mc.Run:
        return mc.slide(module, task, "real", mc.SCENES[scene], scene, 1.0, f_d=1.0)

    r = run()
    press = r.log["phase"] == "press"
    assert 0.70 < r.figures["touchdown"] < 0.73
    assert abs(r.log["f_n"][press][-50:].mean() - 1.0) < 0.02
    monkeypatch.setattr(mc, "touch_threshold", lambda f_d, impact: 1.0)  # the Panda's 1 N
    assert not run().figures["touchdown"] < 1.0


def _pinocchio_effective_mass(task, q0) -> float:
    """m_n = (n^T (J M^-1 J^T)_vv n)^-1 (kg) at q0 from Pinocchio numerics, n the tool's z
    (the table normal ``slide`` lays the table along)."""
    model, data = task.robot.model, task.robot.model.createData()
    M = pin.crba(model, data, q0)
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, task.robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    n = data.oMf[task.robot.frame_id].rotation[:, 2]
    return 1.0 / float(n @ (J @ np.linalg.solve(M, J.T))[:3, :3] @ n)


PANDA_TOUCH = (  # (controller, scene, guarded, expected impact N): 1 N (TOUCH f_d) binds
    ("real", "mu=0", True, 5.0), ("real", "mu=0.3, stiff contact", True, 5.0),
    ("osc", "mu=0", False, 8.25), ("osc", "mu=0.3, stiff contact", False, 82.5))


@pytest.mark.parametrize("case", PANDA_TOUCH, ids=lambda c: f"{c[0]}-{c[1]}")
def test_touch_threshold_slide_computes_on_the_panda(case):
    """The threshold ``slide`` itself uses (``Run.settings``) from the run's m_n (the
    generated ``dynamics``, equal to Pinocchio's 4.12 kg) and tau_c: the impact 2 m_n v / tau_c
    at the arrival speed (guarded: 0.5 f_d tau_c / (2 m_n), 5 N; 2 cm/s: 8.25 N default,
    82.5 N stiff), the threshold min(TOUCH f_d, TOUCH_IMPACT impact) = TOUCH f_d = 1 N: the
    Panda's constant unchanged."""
    controller, scene, guarded, expected = case
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    module = load(ROOT / "generated" / "panda_plane")
    table = mc.SCENES[scene]
    s = mc.slide(module, task, controller, table, scene, 2 * mc.DT).settings
    m_n = _pinocchio_effective_mass(task, mc.Q0)
    assert s["m_n"] == pytest.approx(m_n, rel=1e-9) and m_n == pytest.approx(4.12, abs=0.005)
    v = min(mc.DESCENT, mc.TOUCH_SHARE * mc.F_D * table.solref[0] / (2 * m_n)) if guarded \
        else mc.DESCENT
    assert s["v_touch"] == pytest.approx(v, rel=1e-9)
    assert s["impact"] == pytest.approx(2 * m_n * v / table.solref[0], rel=1e-9)
    assert s["impact"] == pytest.approx(expected, rel=0.01)
    assert s["touch"] == mc.TOUCH * mc.F_D == 1.0


def test_touch_threshold_slide_computes_on_the_jaco(robots):
    """On the Jaco (m_n 0.37 kg, Pinocchio's; its guarded speed 0.13 m/s is above DESCENT, so
    it lands at 2 cm/s) ``slide``'s threshold is the impact's share, TOUCH_IMPACT 0.74 N =
    0.19 N, below TOUCH f_d = 1 N."""
    task, module, q0 = robots["kinova_plane"]
    table = Table(mu=0.3)
    s = mc.slide(module, task, "real", table, "mu=0.3", 2 * mc.DT, q0=q0).settings
    m_n = _pinocchio_effective_mass(task, q0)
    assert s["m_n"] == pytest.approx(m_n, rel=1e-9) and m_n == pytest.approx(0.37, abs=0.005)
    assert s["v_touch"] == mc.DESCENT
    assert s["impact"] == pytest.approx(2 * m_n * mc.DESCENT / table.solref[0], rel=1e-9)
    assert s["touch"] == pytest.approx(mc.TOUCH_IMPACT * s["impact"], rel=1e-12)
    assert s["touch"] == pytest.approx(0.19, abs=0.005) and s["touch"] < mc.TOUCH * mc.F_D


def test_harness_constants_fit_the_panda_unchanged():
    """Factor 1 on the Panda: the contact's compliance the measured COMPLIANCE (scaled by
    tau_c^2 only), the null-space damping TAU_0."""
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    module = load(ROOT / "generated" / "panda_plane")
    for scene in ("mu=0", "mu=0.3, stiff contact"):
        table = mc.SCENES[scene]
        plant = mc.plant_for(task, table)
        c = mc.compliance(table, float(plant.mj.body_invweight0[plant.body_id, 0]))
        assert c == mc.COMPLIANCE * (table.solref[0] / 0.02) ** 2
    d = module["dynamics"](q=mc.Q0, q_dot=np.zeros(7))
    assert mc.null_damping_gain(d["M"], d["J"]) == mc.TAU_0


def test_integrator_bound_covers_the_payload_at_a_small_force(monkeypatch):
    """REAL_Z_MAX is the model error's, not a share of f_d (R2): with the 0.5 kg payload the
    controller does not model (4.9 N into the table) and f_d = 1 N, the integral settles at
    k_i z = -4.9 N (z = -0.98 N s, inside 2 N s) and the force at 1 N (1.02 N over the last
    0.1 s of 1.6 s); the bound scaled to f_d (k_i z_max = 1 N) caps z at -0.2 N s and holds
    f_d + (4.9 - 1) N / (1 + k_p) = 4.25 N."""
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    module = load(ROOT / "generated" / "panda_plane")
    scene = "mu=0, +0.5 kg payload"
    weight = mc.SCENES[scene].payload * 9.81  # N

    def run() -> tuple[float, float]:
        log = mc.slide(module, task, "real", mc.SCENES[scene], scene, 1.6, f_d=1.0).log
        return float(log["f_n"][-100:].mean()), float(np.array(log["z"])[-1, 0])

    f, z = run()
    assert abs(f - 1.0) < 0.05 and z == pytest.approx(-weight / mc.FORCE_KI, rel=0.02)
    monkeypatch.setattr(mc, "REAL_Z_MAX", mc.REAL_Z_MAX * 1.0 / mc.F_D)
    f, z = run()
    assert z == pytest.approx(-mc.REAL_Z_MAX[0]) and f == pytest.approx(
        1.0 + (weight - mc.FORCE_KI * mc.REAL_Z_MAX[0]) / (1 + mc.FORCE_KP), abs=0.05)


def test_null_damping_scaled_into_the_sampled_region():
    """A null space 100 times lighter than the Panda's (its M / 100): dt TAU_0 rho would be
    11.6 (stable below 2); the gain brings it to REAL_SPAN."""
    module = load(ROOT / "generated" / "panda_plane")
    d = module["dynamics"](q=mc.Q0, q_dot=np.zeros(7))
    M, J = d["M"] / 100.0, d["J"]
    Lam, J_bar = mc._operational(M, J)
    rho = np.abs(np.linalg.eigvals(np.linalg.solve(M, np.eye(7) - J.T @ J_bar.T))).max()
    assert mc.DT * mc.TAU_0 * rho > 10.0
    assert mc.DT * mc.null_damping_gain(M, J) * rho == pytest.approx(mc.REAL_SPAN)


def test_bad_configuration_names_the_field(robots):
    task, module, q0 = robots["ur10_plane"]
    with pytest.raises(ValueError, match="f_d must be finite and > 0"):
        mc.slide(module, task, "real", Table(mu=0.0), "mu=0", 0.01, q0=q0, f_d=0.0)
    with pytest.raises(ValueError, match="f_d"):
        mc.touch_threshold(float("nan"), 1.0)
    with pytest.raises(ValueError, match="impact"):
        mc.touch_threshold(10.0, -1.0)
    with pytest.raises(ValueError, match="invweight"):
        mc.compliance(Table(), 0.0)
    with pytest.raises(ValueError, match="m_n"):
        mc.touchdown_speed(float("inf"), Table())
    with pytest.raises(ValueError, match="robot must be one of"):
        mc.other_robot_task("iiwa", Path("."))
