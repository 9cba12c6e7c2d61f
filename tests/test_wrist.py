"""Paper 004, Fig. 3(b) on the generated C: the end effector on a compliant wrist is the robot
body B^r of Eq. (1) (Phi^r its inverse rigid-body inertia, b^r its gravity and velocity
products, f^r the wrench through the spring and damper); the plant conserves energy without
damping; the law (13) on that body in closed loop, next to the rigid robot of Fig. 3(a), on
plates the controller does not model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.task import TaskError, load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.scenarios.common import reference_configuration
from hybridgen.runtime.scenarios.contact import push_scenario, vertices_of
from hybridgen.runtime.scenarios.sweep import SCENARIOS
from hybridgen.runtime.scenarios.wrist import PLATES, wrist_push_scenario
from hybridgen.runtime.simulation import State, TranslatingEnvironment, WristPlant, rest_state
from hybridgen.runtime.simulation.wrist import END_EFFECTOR_FRAME

from conftest import record_error
from reference import null_space, random_contact, rel_err

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tasks" / "panda_wrist_push.toml"


@pytest.fixture(scope="module")
def wrist():
    return load_task(TASK), load(ROOT / "generated" / "panda_wrist_push")


def _rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.standard_normal(3))


# --- the task table ---------------------------------------------------------------------------


@pytest.mark.parametrize(("change", "field"), [
    ("inertia = [1e-3, 1e-3, 0.0, 0.0, 0.0, 0.0]", "inertia"),  # a rod: 5 DMF, Phi^r not SPD
    ("inertia = [1e-3, 1e-3, 5e-3, 0.0, 0.0, 0.0]", "inertia"),  # triangle inequality broken
    ("stiffness = [4000.0, 4000.0, 0.0, 40.0, 40.0, 40.0]", "stiffness"),
    ("damping = [4.0, 4.0, -1.0, 0.0, 0.0, 0.0]", "damping"),
    ("com = [0.0, 0.02]", "com"),
    ("mass = 0.0", "mass"),
])
def test_a_bad_wrist_table_is_a_task_error_naming_the_field(tmp_path, change, field):
    key = change.split(" = ")[0]
    lines = [change if line.startswith(f"{key} = ") else line
             for line in TASK.read_text().splitlines()]
    path = tmp_path / "t.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TaskError, match=rf"robot\.wrist\.{field}'"):
        load_task(path)


def test_a_missing_wrist_key_is_named(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text("\n".join(line for line in TASK.read_text().splitlines()
                              if not line.startswith("damping = ")) + "\n")
    with pytest.raises(TaskError, match=r"missing field 'robot\.wrist\.damping'"):
        load_task(path)


# --- wrist_control: Phi^r, b^r of one rigid body and the law (13) ------------------------------


def _free_body(task):
    """A Pinocchio free-flyer carrying the end effector alone (gravity as the arm's): the
    independent reference for Phi^r and b^r."""
    model = pin.Model()
    model.gravity = task.robot.model.gravity
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "body")
    model.appendBodyToJoint(joint, task.wrist.spatial_inertia(), pin.SE3.Identity())
    frame = model.addFrame(pin.Frame("E", joint, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model, model.createData(), frame


def test_wrist_control_is_law_13_on_the_end_effector(wrist):
    """Random poses, twists, contacts (S1, T2 of condition <= 30) and signals: Phi^r is the
    inverse of Pinocchio's spatial inertia of the body carried to LWA at E, b^r the classical
    acceleration of E's origin by ABA with zero torque, f^r = (Phi^r)^-1 (S1 u_m - b^r) +
    T2 u_f, T1 and S2 the numpy special basis, Phi_22^r = T2^T Phi^r T2: 1e-10 relative
    (measured 2.8e-12; cond(I_E) ~ 1e3)."""
    task, module = wrist
    model, data, frame = _free_body(task)
    inertia = task.wrist.spatial_inertia()
    rng = np.random.default_rng(1600)
    worst = 0.0
    for _ in range(40):
        R, v = _rotation(rng), rng.standard_normal(6)
        T2, S1 = random_contact(rng, 1)
        u_m, u_f = rng.standard_normal(5), rng.standard_normal(1)
        out = module["wrist_control"](R_e=R, v_r=v, S1=S1, T2=T2, u_m=u_m, u_f=u_f)
        I_lwa = np.asarray(inertia.se3Action(pin.SE3(R, np.zeros(3))).matrix())
        q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.standard_normal(3)))
        v_local = np.concatenate([R.T @ v[:3], R.T @ v[3:]])
        a_local = pin.aba(model, data, q, v_local, np.zeros(6))
        pin.forwardKinematics(model, data, q, v_local, a_local)
        b_r = pin.getFrameClassicalAcceleration(model, data, frame,
                                                pin.LOCAL_WORLD_ALIGNED).vector
        Phi = np.linalg.inv(I_lwa)
        PiS1 = I_lwa @ S1
        T1 = PiS1 @ np.linalg.inv(S1.T @ PiS1)
        S2 = Phi @ T2 @ np.linalg.inv(T2.T @ Phi @ T2)
        worst = max(worst, rel_err(out["Phi_r"], Phi), rel_err(out["b_r"], b_r),
                    rel_err(out["f_r"], I_lwa @ (S1 @ u_m - b_r) + T2 @ u_f),
                    rel_err(out["T1"], T1), rel_err(out["S2"], S2[:, 0]),
                    rel_err(out["Phi_22_r"], T2.T @ Phi @ T2))
    record_error("panda_wrist_push", "wrist_control vs Pinocchio", worst, 40)
    assert worst < 1e-10


@pytest.mark.parametrize("R", [1.01 * np.eye(3), np.diag([1.0, 1.0, -1.0])],
                         ids=["scaled", "reflection"])
def test_wrist_control_refuses_a_matrix_that_is_no_rotation(wrist, R):
    _, module = wrist
    T2 = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="rotation"):
        module["wrist_control"](R_e=R, v_r=np.zeros(6), S1=null_space(T2[:, None]), T2=T2,
                                u_m=np.zeros(5), u_f=np.zeros(1))


# --- the plant ---------------------------------------------------------------------------------


def _plant(task, environment, damping=None, vertices=True):
    robot, w = task.robot, task.wrist
    q0 = reference_configuration(robot.model, robot.frame_id)
    x0 = rest_state(robot.model, q0, environment.dim if environment else 0)
    D = w.D if damping is None else damping
    return WristPlant(robot.model, robot.frame, w.spatial_inertia(), w.K, D,
                      vertices_of(task) if vertices else [], x0, environment), x0


def test_end_effector_obeys_eq_1_whatever_the_arm_does(wrist):
    """Fig. 3(b): E is kinematically independent of the arm, so at a given state its
    acceleration a^r and contact force f^c (the plant's KKT solve with the plate) do not depend
    on the arm's torque, and a^r = Phi^r (f^r - f^c) + b^r (1) with f^r the spring's and
    damper's wrench and the generated Phi^r, b^r: 1e-12, while the flange's acceleration
    changes with the torque."""
    task, module = wrist
    plate = TranslatingEnvironment(1.0, 2000.0, 10.0, [0.0, 0.0, -1.0])
    plant, x0 = _plant(task, plate)
    model, data = plant.model, plant.model.createData()
    flange = model.getFrameId(task.robot.frame)
    T2 = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    S1 = null_space(T2[:, None])
    rng = np.random.default_rng(1700)
    worst = independence = 0.0
    for _ in range(20):
        q = np.concatenate([x0.q[:7] + 0.2 * rng.standard_normal(7),
                            pin.SE3ToXYZQUAT(pin.exp6(0.01 * rng.standard_normal(6)))])
        x = State(q, rng.standard_normal(13), np.array([0.002]), np.array([0.05]))
        ee = plant.end_effector(x)
        out = module["wrist_control"](R_e=ee.oMe.rotation, v_r=ee.v, S1=S1, T2=T2,
                                      u_m=np.zeros(5), u_f=np.zeros(1))
        runs = []
        for scale in (0.0, 20.0):
            tau = np.concatenate([scale * rng.standard_normal(7), np.zeros(6)])
            dyn = plant.solve(0.0, x, tau, stabilize=False)
            pin.forwardKinematics(model, data, x.q, x.v, dyn.q_ddot)
            a_flange = pin.getFrameClassicalAcceleration(model, data, flange,
                                                         pin.LOCAL_WORLD_ALIGNED).vector
            runs.append((dyn.frame_acceleration, dyn.f_c, a_flange))
            worst = max(worst, rel_err(out["Phi_r"] @ (ee.f_r - dyn.f_c) + out["b_r"],
                                       dyn.frame_acceleration))
        independence = max(independence, rel_err(runs[1][0], runs[0][0]),
                           rel_err(runs[1][1], runs[0][1]))
        assert rel_err(runs[1][2], runs[0][2]) > 1e-3  # the arm does move differently
    record_error("panda_wrist_push", "(1) on the end effector", worst, 40)
    record_error("panda_wrist_push", "a^r, f^c independent of tau", independence, 20)
    assert worst < 1e-12 and independence < 1e-12


def test_wrist_plant_conserves_energy_without_damping(wrist):
    """D = 0, an undamped plate, tau = 0 under gravity, a random start on the constraint
    (vertex velocity along the normal = the plate's): arm, end effector, spring and plate
    exchange energy (the spring's alone swings by > 1e-3 J) and the total T + V_g + 1/2 xi^T K
    xi + 1/2 m s'^2 + 1/2 k s^2 stays within 1e-5 J over 0.3 s at 1 kHz (measured 3.2e-6 J,
    ten times less at 2 kHz: RK4's error, not a modelling one); without the contact 1.3e-6 J."""
    from hybridgen.runtime.simulation import simulate

    task, _ = wrist
    for plate in (TranslatingEnvironment(1.0, 2000.0, 0.0, [0.0, 0.0, -1.0]), None):
        plant, x0 = _plant(task, plate, damping=np.zeros((6, 6)), vertices=plate is not None)
        rng = np.random.default_rng(1800)
        v = 0.3 * rng.standard_normal(plant.model.nv)
        s_dot = np.array([0.05]) if plate else np.zeros(0)
        if plate:
            contact = plant.contact
            J = pin.computeFrameJacobian(contact.model, contact.data, x0.q,
                                         contact.vertex_ids[0], pin.LOCAL_WORLD_ALIGNED)[:3]
            n = contact.normals[0]
            row = n @ J
            v -= row * (row @ v - n @ contact.D @ s_dot) / (row @ row)
        x0 = State(x0.q, v, x0.y, s_dot)

        def energy(x, plant=plant, plate=plate):
            extra = (0.5 * plate.mass * x.y_dot[0] ** 2 + 0.5 * plate.stiffness * x.y[0] ** 2
                     if plate else 0.0)
            return plant.energy(x) + extra

        trajectory = simulate(plant, lambda t, x, plant=plant: np.zeros(plant.model.nv), x0,
                              1e-3, 0.3)
        E = np.array([energy(x) for x in trajectory.states])
        spring = np.array([plant.spring_energy(x) for x in trajectory.states])
        drift = float(np.abs(E - E[0]).max())
        record_error("panda_wrist_push", f"energy drift, J ({'plate' if plate else 'free'})",
                     drift, len(E))
        assert np.ptp(spring) > 1e-3
        assert drift < 1e-5, drift


# --- closed loop: Fig. 3(a) against Fig. 3(b) on plates the controller does not model ----------


DURATION, SETTLED = 1.2, 0.6  # s: each run, and the start of the compared window
U_F = 15.0  # N: u_f held (no outer force loop), so both plates get the same command


@pytest.fixture(scope="module")
def runs(wrist):
    """{(robot, plate): log}: panda_push (rigid, Fig. 3a) and panda_wrist_push (Fig. 3b), the
    same slide and the same constant u_f = 15 N on both plates."""
    task, module = wrist
    rigid_task = load_task(ROOT / "tasks" / "panda_push.toml")
    rigid = load(ROOT / "generated" / "panda_push")
    logs = {}
    for name, plate in PLATES.items():
        logs["rigid", name] = push_scenario(rigid, rigid_task, plate, duration=DURATION,
                                            force_gain=0.0)
        logs["wrist", name] = wrist_push_scenario(module, task, plate, duration=DURATION,
                                                  force_gain=0.0)
    return logs


def test_wrist_closed_loop_obeys_14_and_15_with_the_realised_f_r(runs):
    """At every sample of both plates, with the wrench f^r the spring and damper actually
    transmit: a1^r = u_m* = T1^T (Phi^r f^r + b^r) (14) and f2^c + (Phi22^r)^-1 a2^r = u_f* =
    S2^T f^r + (Phi22^r)^-1 T2^T b^r (15), the plate's dynamics absent from both: 1e-11
    (measured 7e-14 and 1e-15)."""
    for name in PLATES:
        log = runs["wrist", name]
        record_error("panda_wrist_push", f"(14) residual ({name})",
                     float(log["motion_residual"].max()), len(log["t"]))
        record_error("panda_wrist_push", f"(15) residual ({name})",
                     float(log["force_residual"].max()), len(log["t"]))
        assert log["motion_residual"].max() < 1e-11, name
        assert log["force_residual"].max() < 1e-11, name


def test_controlled_force_is_the_command_on_both_plates(runs):
    """(15)'s controlled force f2^c + (Phi22^r)^-1 a2^r against u_f = 15 N after 0.6 s:
    the rigid robot 1e-12 on both plates (measured 4e-14); the wrist within 1e-3 N (measured
    3.5e-5 N light, 1.6e-4 N shaken: S2^T (f^r - f^r_cmd), the arm's inner loop), while the
    contact force itself moves with the plate (the shaken one swings it by > 0.02 N on the
    wrist, > 0.2 N on the rigid robot, whose mass along the normal is larger)."""
    for name in PLATES:
        for robot, bound in (("rigid", 1e-12), ("wrist", 1e-3)):
            log = runs[robot, name]
            late = log["t"] >= SETTLED
            gap = float(np.abs(log["combined"] - log["u_f"])[late].max())
            record_error(robot, f"|f2c + Phi22^-1 a2 - u_f| ({name})", gap, int(late.sum()))
            assert np.all(log["u_f"] == U_F)
            assert gap < bound, (robot, name, gap)
    shaken = "heavy stiff shaken plate"
    for robot, swing in (("rigid", 0.2), ("wrist", 0.02)):
        log = runs[robot, shaken]
        assert np.ptp(log["alpha"][log["t"] >= SETTLED]) > swing, robot


def test_inner_loop_realises_the_law_and_the_motion_channel_settles(runs):
    """The arm makes the spring transmit f^r_cmd within 0.02 N, N m after 0.6 s (measured
    4.0e-3 on both plates; 2.4 at the start, where the slide's initial velocity command meets
    E at rest), and the motion channel (S1 coordinates of the PD less the previous sample's
    S2 a2: |S1^T e| on the wrist, |Pi e| on the rigid robot) settles within the sweep's
    criterion (``SCENARIOS``' motion_error, 1e-3) on both plates (wrist 3.5e-5, 4.2e-5; rigid
    2.8e-5, 3.5e-5, inside the bound derived from its error dynamics in
    tests/test_unknown_environment.py, 4.4e-5); the two plates' histories differ after 0.6 s
    by less than that criterion too (wrist 1.5e-5, rigid 1.1e-5: the plate's acceleration
    fed forward, 7.6e-4 and 8.2e-4 without) while the plates' motions differ by > 5 mm."""
    criterion = SCENARIOS["unknown_env_control"].tolerances["motion_error"]
    for robot in ("rigid", "wrist"):
        logs = [runs[robot, name] for name in PLATES]
        late = logs[0]["t"] >= SETTLED
        for name, log in zip(PLATES, logs, strict=True):
            channel = float(log["motion_channel_error"][late].max())
            record_error(robot, f"motion channel after {SETTLED} s ({name})", channel,
                         int(late.sum()))
            assert channel < criterion, (robot, name, channel)
            if robot == "wrist":
                assert log["inner_force_error"][late].max() < 0.02, name
        apart = float(np.abs(logs[0]["motion_channel_error"]
                             - logs[1]["motion_channel_error"])[late].max())
        record_error(robot, "motion channel light - shaken", apart, int(late.sum()))
        assert apart < criterion, (robot, apart)
        assert np.abs(logs[0]["s"] - logs[1]["s"]).max() > 5e-3


def test_end_effector_frame_is_the_plants_operational_frame(wrist):
    """The vertex and a^r refer to E, not the flange: at rest with xi = 0 they coincide, and
    a deflection moves E away from the flange by exactly exp6(xi)."""
    task, _ = wrist
    plant, x0 = _plant(task, None, vertices=False)
    xi = np.array([0.002, -0.001, 0.003, 0.01, -0.02, 0.005])
    x = State(np.concatenate([x0.q[:7], pin.SE3ToXYZQUAT(pin.exp6(xi))]), x0.v)
    ee = plant.end_effector(x)
    assert plant.contact.frame_id == plant.model.getFrameId(END_EFFECTOR_FRAME)
    assert rel_err(pin.log6(ee.oMf.actInv(ee.oMe)).vector, xi) < 1e-12
    assert rel_err(plant.deflection(x), xi) < 1e-12


# --- the generated tick: law (13), deflection, flange servo and computed torque in one call --


def test_spring_kinematics_on_sx_match_pinocchio_and_the_power_series():
    """The SX helpers of wrist_tick (CasADi's evaluator) against independent references, for
    rotations from 1e-9 rad to 3 rad (both sides of the series switch at 0.1 rad): exp6 and
    log3 against Pinocchio (1e-13), Jexp6 against the power series sum (-ad)^k / (k+1)!
    (``right_jacobian``; 1e-14), static_deflection against ``deflection_for``, and the
    deflection transmits the wrench: -Jlog6(exp xi)^T K xi = w up to the three fixed-point
    steps' residual (< 1e-3 |w| for |xi_rot| <= 0.3 rad, measured)."""
    import casadi as cs

    from hybridgen.derive.wrist import exp6, jexp6, log3, static_deflection
    from hybridgen.runtime.scenarios.wrist import deflection_for, right_jacobian

    K = np.diag([4000.0, 4000.0, 4000.0, 40.0, 40.0, 40.0])
    x, R, w = cs.SX.sym("x", 6), cs.SX.sym("R", 3, 3), cs.SX.sym("w", 6)
    R_x, p_x = exp6(x)
    f = cs.Function("f", [x, R, w], [R_x, p_x, jexp6(x), log3(R), static_deflection(w, K)])
    rng = np.random.default_rng(16)
    worst = dict.fromkeys(("exp6", "log3", "Jexp6", "deflection", "transmitted"), 0.0)
    for angle in (1e-9, 1e-5, 1e-3, 0.05, 0.0999, 0.1001, 0.3, 1.0, 3.0):
        for _ in range(10):
            xi = 0.01 * rng.standard_normal(6)
            xi[3:] *= angle / np.linalg.norm(xi[3:])
            M = pin.exp6(xi)
            wrench = -K @ xi  # a wrench whose deflection has about this rotation
            R_n, p_n, J_n, log_n, xi_n = (np.array(a) for a in f(xi, M.rotation, wrench))
            worst["exp6"] = max(worst["exp6"], rel_err(R_n, M.rotation),
                                rel_err(p_n.ravel(), M.translation))
            worst["log3"] = max(worst["log3"], rel_err(log_n.ravel(), pin.log3(M.rotation)))
            worst["Jexp6"] = max(worst["Jexp6"], rel_err(J_n, right_jacobian(xi)))
            worst["deflection"] = max(worst["deflection"],
                                      rel_err(xi_n.ravel(), deflection_for(wrench, K)))
            if angle <= 0.3:
                transmitted = -pin.Jlog6(pin.exp6(xi_n.ravel())).T @ K @ xi_n.ravel()
                worst["transmitted"] = max(worst["transmitted"], rel_err(transmitted, wrench))
    for key, err in worst.items():
        record_error("panda_wrist_push", f"SX {key}", err, 90)
    assert worst["exp6"] < 1e-13 and worst["log3"] < 1e-13, worst
    assert worst["Jexp6"] < 1e-14 and worst["deflection"] < 1e-12, worst
    assert worst["transmitted"] < 1e-3, worst


def _tick_inputs(task, rng):
    """A state of the arm, E deflected from the flange by up to 0.3 rad and 1 cm, random
    twist, sensor wrench, accelerometer, commands and servo gains; S1, T2 of the task's vertex
    at E (wrist's ``_basis``)."""
    from hybridgen.runtime.scenarios.wrist import _basis

    robot = task.robot
    data = robot.model.createData()
    q = reference_configuration(robot.model, robot.frame_id) + 0.3 * rng.standard_normal(7)
    pin.framesForwardKinematics(robot.model, data, q)
    xi = np.concatenate([0.01 * rng.standard_normal(3), 0.15 * rng.standard_normal(3)])
    oMe = data.oMf[robot.frame_id] * pin.exp6(xi)
    S1, T2 = _basis(np.asarray(task.contact.normals[0]), np.asarray(task.contact.positions[0]),
                    oMe.rotation)
    return {"q": q, "q_dot": rng.standard_normal(7), "oMe": oMe,
            "v_r": rng.standard_normal(6), "f_r_meas": 10.0 * rng.standard_normal(6),
            "a_r_prev": 5.0 * rng.standard_normal(6), "S1": S1, "T2": T2,
            "u_m": rng.standard_normal(5), "u_f": rng.uniform(5.0, 30.0, 1),
            "k_p": rng.uniform(1e3, 1e5), "k_v": rng.uniform(50.0, 600.0),
            "tau_0": rng.standard_normal(7)}


def _tick_and_reference(module, task, x):
    from hybridgen.runtime.scenarios.wrist import inner_loop

    tick = module["wrist_tick"](q=x["q"], q_dot=x["q_dot"], R_e=x["oMe"].rotation, v_r=x["v_r"],
                                S1=x["S1"], T2=x["T2"], u_m=x["u_m"], u_f=x["u_f"],
                                p_e=x["oMe"].translation, f_r_meas=x["f_r_meas"],
                                a_r_prev=x["a_r_prev"], k_p=np.array([x["k_p"]]),
                                k_v=np.array([x["k_v"]]), tau_0=x["tau_0"])
    ref = inner_loop(module, task.wrist.K, x["q"], x["q_dot"], x["oMe"], x["v_r"], x["f_r_meas"],
                     x["a_r_prev"], x["S1"], x["T2"], x["u_m"], x["u_f"], x["k_p"], x["k_v"],
                     x["tau_0"])
    return tick, ref


TICK_OUTPUTS = ("tau", "f_r", "xi_d", "oMF_d", "a_F", "T1", "S2", "Phi_r", "b_r")


def test_wrist_tick_is_the_python_inner_loop(wrist, runs):
    """The generated wrist_tick (C) against ``inner_loop`` (numpy on the generated
    wrist_control and dynamics, Pinocchio's exp6 and log3, the power-series Jexp6): tau,
    (tau_unsaturated: random states saturate), f^r_cmd, xi_d, the flange pose F_d, a_F (relative
    to k_p |p_F,d|, the terms that cancel in the servo error) and the law's outputs within 1e-10
    relative, on 60
    random states (deflections to 0.3 rad, random gains) and on every 20th sample of the
    closed loop on both plates; u_m_real and u_f_real invert (13) for the measured f^r."""
    task, module = wrist
    rng = np.random.default_rng(160)
    states = [_tick_inputs(task, rng) for _ in range(60)]
    for name in PLATES:
        log = runs["wrist", name]
        for k in range(0, len(log["t"]), 20):
            states.append({"q": log["q"][k][:7], "q_dot": log["v"][k][:7],
                           "oMe": pin.SE3(log["R_e"][k], log["p_e"][k]), "v_r": log["v_r"][k],
                           "f_r_meas": log["f_r"][k], "a_r_prev": log["a_r_prev"][k],
                           "S1": log["S1"][k], "T2": log["T2"][k], "u_m": log["u_m"][k],
                           "u_f": np.array([log["u_f"][k]]), "k_p": 4.0e4, "k_v": 4.0e2,
                           "tau_0": -5.0 * log["v"][k][:7]})
    worst = dict.fromkeys(TICK_OUTPUTS + ("u_m_real", "u_f_real"), 0.0)
    for x in states:
        tick, ref = _tick_and_reference(module, task, x)
        assert module["wrist_tick"].last_status in (0, 3)  # 3: SATURATED (random states)
        for key in TICK_OUTPUTS:
            mine = tick["tau_unsaturated" if key == "tau" else key]
            err = rel_err(np.reshape(mine, np.shape(ref[key])), ref[key])
            if key == "a_F":  # against the terms that cancel in it: k_p p_F,d - k_p p_F
                scale = x["k_p"] * float(np.linalg.norm(ref["oMF_d"][:3, 3]))
                err *= float(np.linalg.norm(ref["a_F"])) / max(scale, float(
                    np.linalg.norm(ref["a_F"])))
            worst[key] = max(worst[key], err)
        Phi, b_r, T2 = ref["Phi_r"], ref["b_r"], x["T2"]
        worst["u_m_real"] = max(worst["u_m_real"], rel_err(
            tick["u_m_real"], ref["T1"].T @ (Phi @ x["f_r_meas"] + b_r)))
        worst["u_f_real"] = max(worst["u_f_real"], rel_err(
            tick["u_f_real"], ref["S2"].T @ x["f_r_meas"]
            + (T2.T @ b_r) / float(np.reshape(ref["Phi_22_r"], -1)[0])))
    for key, err in worst.items():
        record_error("panda_wrist_push", f"wrist_tick {key} vs inner_loop", err, len(states))
        assert err < 1e-10, (key, err)


def test_wrist_tick_refuses_a_bad_rotation_and_gains_with_the_safe_torque(wrist):
    """Per docs/safety.md: R_e no rotation -> INVALID_INPUT (the ``rotation`` condition), a
    flange servo gain <= 0 -> InputError naming it; the C keeps tau_safe = g(q) - D q_dot
    only."""
    task, module = wrist
    x = _tick_inputs(task, np.random.default_rng(7))
    fn = module["wrist_tick"]
    args = dict(q=x["q"], q_dot=x["q_dot"], R_e=x["oMe"].rotation, v_r=x["v_r"], S1=x["S1"],
                T2=x["T2"], u_m=x["u_m"], u_f=x["u_f"], p_e=x["oMe"].translation,
                f_r_meas=x["f_r_meas"], a_r_prev=x["a_r_prev"], k_p=np.array([4e4]),
                k_v=np.array([4e2]), tau_0=x["tau_0"])
    safe = fn(**args)["tau_safe"]
    with pytest.raises(InputError, match="rotation") as err:
        fn(**{**args, "R_e": 1.01 * x["oMe"].rotation})
    assert np.array_equal(err.value.kept["tau_safe"], safe)
    assert list(err.value.kept) == ["tau_safe"]
    for gain in ("k_p", "k_v"):
        with pytest.raises(InputError, match=f"input '{gain}'"):
            fn(**{**args, gain: np.array([0.0])})
