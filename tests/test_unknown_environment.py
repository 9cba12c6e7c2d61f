"""Paper 004 on the generated C: the special basis, the contact force (12), and the control
law (13) whose closed loop a1^r = u_m (14), f2^c + (Phi22^r)^-1 a2^r = u_f (15) does not
depend on the environment; closed loop of the Panda pushing on an unknown plate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.core.contract import ORTHOGONALITY_TOLERANCE
from hybridgen.runtime.scenarios.contact import push_scenario, vertices_of
from hybridgen.runtime.simulation import ContactPlant, State, TranslatingEnvironment

from conftest import orthogonality_accepted, record_error, status_call
from reference import (
    PANDA_READY,
    held_torque_jerk,
    held_torque_rates,
    null_space,
    random_configuration,
    random_contact,
    random_spd,
    random_spsd,
    rel_err,
    zoh_pd_gains,
    zoh_pd_matrices,
    zoh_pd_response,
)

ROOT = Path(__file__).resolve().parents[1]
RANKS = [1, 2, 3, 4, 5]
CONFIGURATIONS = 6  # regular configurations per rank in the closed-form check of (14), (15)


def solve_contact(Phi_r, b_r, f_r, Phi_e, b_e, b_c, S1):
    """Eqs. (1)-(4) of 004 as one linear system, unknowns (a^r, a^e, alphadot, f^c): the
    independent reference for (9)-(12)."""
    k = S1.shape[1]
    n = 18 + k
    K, rhs = np.zeros((n, n)), np.zeros(n)
    I = np.eye(6)
    ar, ae, ad, fc = slice(0, 6), slice(6, 12), slice(12, 12 + k), slice(12 + k, 18 + k)
    K[0:6, ar], K[0:6, fc], rhs[0:6] = I, Phi_r, Phi_r @ f_r + b_r          # (1)
    K[6:12, ae], K[6:12, fc], rhs[6:12] = I, -Phi_e, b_e                      # (2)
    K[12:18, ar], K[12:18, ae], K[12:18, ad], rhs[12:18] = I, -I, -S1, b_c    # (3)
    K[18:, fc] = S1.T                                                         # (4)
    x = np.linalg.solve(K, rhs)
    return x[ar], x[fc], x[ae]


def _basis(module, S1, T2, Phi):
    out = module["special_basis"](S1=S1, T2=T2, Phi_r=Phi)
    return out["T1"].reshape(6, -1), out["S2"].reshape(6, -1)


@pytest.mark.parametrize("d", RANKS)
def test_special_basis_properties(d, rank_modules):
    _, module = rank_modules[d]
    rng = np.random.default_rng(700 + d)
    worst = 0.0
    for _ in range(50):
        T2, S1 = random_contact(rng, d)  # T2 = (S^c)^perp: constraint directions
        Phi = random_spd(rng)
        T1, S2 = _basis(module, S1, T2, Phi)
        X = np.hstack([S1, S2]).T @ np.hstack([T1, T2])
        blocks = np.hstack([T1, T2]).T @ Phi @ np.hstack([T1, T2])  # (5): block diagonal
        k = 6 - d
        worst = max(worst, float(np.abs(X - np.eye(6)).max()),
                    float(np.abs(blocks[:k, k:]).max()) / np.linalg.norm(blocks),
                    rel_err(T1, np.linalg.solve(Phi, S1) @ np.linalg.inv(
                        S1.T @ np.linalg.solve(Phi, S1))),
                    rel_err(S2, Phi @ T2 @ np.linalg.inv(T2.T @ Phi @ T2)))
        assert np.abs(S1.T @ T2).max() < 1e-12  # (8): f1^c = S1^T f^c = 0 for f^c in T2
    record_error(f"ur5 d={d}", "special basis", worst, 50)
    assert worst < 1e-9


@pytest.mark.parametrize("d", RANKS)
def test_contact_force_12_matches_the_full_solve(d, rank_modules):
    """(9)-(12) of the generated C against a numpy solve of (1)-(4) (Phi^e of rank 0..6), with
    (11) a2^e = T2^T a^e, and (8) on both models: the contact force, written f^c = T1 f1^c +
    T2 f2^c, has f1^c = S1^T f^c = 0."""
    _, module = rank_modules[d]
    rng = np.random.default_rng(800 + d)
    worst = worst_8 = 0.0
    for rank_e in range(7):
        for _ in range(8):
            T2, S1 = random_contact(rng, d)
            Phi_r, Phi_e = random_spd(rng, cond=1e2), random_spsd(rng, rank_e)
            b_r, f_r, b_e, b_c = (rng.standard_normal(6) for _ in range(4))
            out = module["unknown_env_contact"](S1=S1, T2=T2, Phi_r=Phi_r, b_r=b_r, f_r=f_r,
                                                Phi_e=Phi_e, b_e=b_e, b_c=b_c)
            a_r, f_c, a_e = solve_contact(Phi_r, b_r, f_r, Phi_e, b_e, b_c, S1)
            worst = max(worst, rel_err(out["a_r"], a_r), rel_err(out["f_c"], f_c),
                        rel_err(out["a2_e"], T2.T @ a_e))
            T1, S2 = _basis(module, S1, T2, Phi_r)
            # (8) on the model: the solved contact force has no T1 coordinate, f1^c = S1^T f^c
            f1_model, f1_reference = S1.T @ out["f_c"], S1.T @ f_c
            worst_8 = max(worst_8, float(np.linalg.norm(f1_model)) / np.linalg.norm(f_c),
                          float(np.linalg.norm(f1_reference)) / np.linalg.norm(f_c))
            assert rel_err(T1 @ f1_reference + T2 @ (S2.T @ f_c), f_c) < 1e-10
    record_error(f"ur5 d={d}", "(9)-(12) vs full solve", worst, 56)
    record_error(f"ur5 d={d}", "(8) f1_c / |f_c|", worst_8, 56)
    assert worst < 1e-9 and worst_8 < 1e-10


@pytest.mark.parametrize("d", RANKS)
def test_closed_loop_14_15_is_independent_of_the_environment(d, rank_modules):
    """Same q, q_dot, u_m, u_f; random Phi^e of every rank and random b^e, b^c: a1^r = u_m and
    f2^c + (Phi22^r)^-1 a2^r = u_f to 1e-9, while f2^c and a2^r themselves change. Six regular
    configurations per rank (sigma_min(J) >= 0.05), drawn until six are found."""
    task, module = rank_modules[d]
    robot = task.robot
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(900 + d)
    worst = worst_pin = 0.0
    used = drawn = 0
    while used < CONFIGURATIONS:  # draw until CONFIGURATIONS regular ones (sigma_min(J) >= 0.05)
        drawn += 1
        assert drawn < 20 * CONFIGURATIONS, "regular configurations are too rare"
        q, v = random_configuration(robot, rng), rng.standard_normal(6)
        J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.05:
            continue
        used += 1
        T2, S1 = random_contact(rng, d)
        u_m, u_f = rng.standard_normal(6 - d), rng.standard_normal(d)
        out = module["unknown_env_control"](q=q, q_dot=v, S1=S1, T2=T2, u_m=u_m, u_f=u_f,
                                            tau_0=np.zeros(6))
        Phi_r, b_r, f_r = out["Phi_r"], out["b_r"], out["f_r"]
        T1, S2 = out["T1"].reshape(6, -1), out["S2"].reshape(6, -1)
        Phi22 = np.reshape(out["Phi_22_r"], (d, d))
        # Phi^r, b^r against Pinocchio: J M^-1 J^T and the frame acceleration at tau = 0
        pin.computeAllTerms(model, data, q, v)
        a_free = J @ pin.aba(model, data, q, v, np.zeros(6))
        pin.forwardKinematics(model, data, q, v, np.zeros(6))
        a_free += pin.getFrameClassicalAcceleration(model, data, robot.frame_id,
                                                    pin.LOCAL_WORLD_ALIGNED).vector
        worst_pin = max(worst_pin, rel_err(Phi_r, J @ np.linalg.solve(data.M, J.T)),
                        rel_err(b_r, a_free))
        # the special-basis form of (13)
        Phi11 = T1.T @ Phi_r @ T1
        worst = max(worst, rel_err(S1.T @ f_r, np.linalg.solve(Phi11, u_m - T1.T @ b_r)),
                    rel_err(S2.T @ f_r, u_f - np.linalg.solve(Phi22, T2.T @ b_r)))
        seen = []
        for rank_e in range(7):
            Phi_e = 0.1 * random_spsd(rng, rank_e)
            b_e, b_c = rng.standard_normal(6), rng.standard_normal(6)
            a_r, f_c, _ = solve_contact(Phi_r, b_r, f_r, Phi_e, b_e, b_c, S1)
            a1, a2, f2 = T1.T @ a_r, T2.T @ a_r, S2.T @ f_c
            # relative to the largest term that cancels: the bias b^r (gravity) is ~1e2 x u
            scale_m = max(np.linalg.norm(u_m), np.linalg.norm(T1.T @ b_r))
            scale_f = max(np.linalg.norm(u_f), np.linalg.norm(np.linalg.solve(Phi22, T2.T @ b_r)))
            worst = max(worst, np.linalg.norm(a1 - u_m) / scale_m,
                        np.linalg.norm(f2 + np.linalg.solve(Phi22, a2) - u_f) / scale_f)
            seen.append(f2)
        assert np.ptp(np.array(seen), axis=0).max() > 1e-3  # the contact force does change
    record_error(f"ur5 d={d}", "(14), (15) for every Phi_e", worst, 7 * used)
    record_error(f"ur5 d={d}", "Phi_r, b_r vs Pinocchio", worst_pin, used)
    assert worst < 1e-9 and worst_pin < 1e-9


@pytest.mark.parametrize("d", RANKS)
def test_constraint_7_binds_only_the_second_block(d, rank_modules):
    """Erratum (docs/errata.md): in the special basis S^c = S1 has coordinates [1; 0], so the
    free alphadot enters a1^r - a1^e (not a1^r - a2^e) and the constraint that remains is
    a2^r - a2^e = b2^c (7)."""
    _, module = rank_modules[d]
    rng = np.random.default_rng(1000 + d)
    for _ in range(20):
        T2, S1 = random_contact(rng, d)
        Phi_r, Phi_e = random_spd(rng, cond=1e2), random_spsd(rng, rng.integers(0, 7))
        b_r, f_r, b_e, b_c = (rng.standard_normal(6) for _ in range(4))
        T1, _ = _basis(module, S1, T2, Phi_r)
        coords = np.vstack([T1.T, T2.T]) @ S1  # S^c in the special basis
        assert np.abs(coords - np.vstack([np.eye(6 - d), np.zeros((d, 6 - d))])).max() < 1e-10
        a_r, _, a_e = solve_contact(Phi_r, b_r, f_r, Phi_e, b_e, b_c, S1)
        assert rel_err(T2.T @ (a_r - a_e), T2.T @ b_c) < 1e-10


# --- panda_push's own functions at its vertex contact ----------------------------------------


@pytest.fixture(scope="module")
def push_task():
    return load_task(ROOT / "tasks" / "panda_push.toml"), load(ROOT / "generated" / "panda_push")


def _tip_normal(task, q):
    """T2 = N at q: the tip's unit normal force, LWA at the tip (the frame origin): [n; 0]."""
    robot = task.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    R = data.oMf[robot.frame_id].rotation
    return pin.SE3(np.eye(3), R @ task.contact.positions[0]).act(
        pin.Force(task.contact.normals[0], np.zeros(3))).vector


def _robot_body(task, q, v):
    """From Pinocchio: Phi^r = J M^-1 J^T and b^r = the frame's acceleration at tau = 0."""
    robot = task.robot
    model, data = robot.model, robot.model.createData()
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    pin.computeAllTerms(model, data, q, v)
    M = np.triu(data.M) + np.triu(data.M, 1).T
    b_r = J @ pin.aba(model, data, q, v, np.zeros(7))
    pin.forwardKinematics(model, data, q, v, np.zeros(7))
    b_r += pin.getFrameClassicalAcceleration(model, data, robot.frame_id,
                                             pin.LOCAL_WORLD_ALIGNED).vector
    return J @ np.linalg.solve(M, J.T), b_r


def _push_state(task, rng):
    """q near the Panda's ready pose, q_dot, and from Pinocchio: T2 = N (``_tip_normal``),
    S1 = its numpy null space, Phi^r and b^r (``_robot_body``)."""
    q, v = PANDA_READY + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
    T2 = _tip_normal(task, q)
    return (null_space(T2[:, None]), T2, *_robot_body(task, q, v))


def test_push_special_basis_at_the_tip(push_task):
    """panda_push's ``special_basis`` with Phi^r = J M^-1 J^T from Pinocchio: T1 =
    Phi^-1 S1 (S1^T Phi^-1 S1)^-1, S2 = Phi T2 (T2^T Phi T2)^-1 (004 Sec. 3.3, numpy), so that
    [S1 S2]^T [T1 T2] = 1 and (T1 T2)^T Phi (T1 T2) is block diagonal (5). Solves with
    cond(Phi^r) ~ 1e3 (the Panda's J M^-1 J^T): 1e-11 relative."""
    task, module = push_task
    rng = np.random.default_rng(1100)
    worst = 0.0
    for _ in range(30):
        S1, T2, Phi, _ = _push_state(task, rng)
        out = module["special_basis"](S1=S1, T2=T2, Phi_r=Phi)
        T1, S2 = out["T1"].reshape(6, 5), out["S2"].reshape(6, 1)
        PiS1 = np.linalg.solve(Phi, S1)
        worst = max(worst, rel_err(T1, PiS1 @ np.linalg.inv(S1.T @ PiS1)),
                    rel_err(S2[:, 0], Phi @ T2 / (T2 @ Phi @ T2)),
                    rel_err(np.hstack([S1, S2]).T @ np.hstack([T1, T2[:, None]]), np.eye(6)),
                    float(np.linalg.norm(T1.T @ Phi @ T2)) / np.linalg.norm(Phi))
    record_error("panda_push", "special basis vs numpy", worst, 30)
    assert worst < 1e-11


def test_push_contact_force_12_matches_the_full_solve(push_task):
    """panda_push's ``unknown_env_contact`` (9), (10), (12) at the tip, with Phi^r, b^r from
    Pinocchio, a random f^r and the plates' Phi^e = w w^T / m (rank 1) or a random SPSD one:
    a^r, f^c equal the direct numpy solve of (1)-(4), and a1^r = T1^T a^r, a2^r = T2^T a^r,
    f2^c = S2^T f^c with the numpy special basis. KKT of cond ~1e4: 1e-10 relative."""
    task, module = push_task
    rng = np.random.default_rng(1200)
    worst = 0.0
    for k in range(30):
        S1, T2, Phi_r, b_r = _push_state(task, rng)
        plate = list(PLATES.values())[k % 2]
        Phi_e = plate.Phi_e() if k % 3 else random_spsd(rng, int(rng.integers(0, 7)))
        f_r, b_e, b_c = (10.0 * rng.standard_normal(6) for _ in range(3))
        out = module["unknown_env_contact"](S1=S1, T2=T2, Phi_r=Phi_r, b_r=b_r, f_r=f_r,
                                            Phi_e=Phi_e, b_e=b_e, b_c=b_c)
        a_r, f_c, _ = solve_contact(Phi_r, b_r, f_r, Phi_e, b_e, b_c, S1)
        PiS1 = np.linalg.solve(Phi_r, S1)
        T1 = PiS1 @ np.linalg.inv(S1.T @ PiS1)
        S2 = Phi_r @ T2 / (T2 @ Phi_r @ T2)
        worst = max(worst, rel_err(out["a_r"], a_r), rel_err(out["f_c"], f_c),
                    rel_err(out["a1_r"], T1.T @ a_r), rel_err(out["a2_r"], [T2 @ a_r]),
                    rel_err(out["f2_c"], [S2 @ f_c]))
    record_error("panda_push", "(9), (10), (12) vs full solve", worst, 30)
    assert worst < 1e-10


def test_push_8_and_11_hold_on_the_pinocchio_plant(push_task):
    """panda_push on ``ContactPlant`` (the tip on each plate, Pinocchio's KKT solve, never the
    derived model), tau = J^T f^r for a random f^r: (8) the plant's contact force has no
    component along the freedoms S1 = J null(J_n) of the plant's own vertex Jacobian J_n;
    (11) the plate's acceleration T2^T a^e = Phi22^e S2^T f^c + T2^T b^e; and the generated
    a2_e (11) and f_c (12) equal the plant's, with b2^c = T2^T (a^r - a^e) taken from a
    second solve at f^r = 0 (b^c depends on the state only)."""
    task, module = push_task
    robot = task.robot
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(1300)
    worst = {"(8) plant": 0.0, "(11) plant": 0.0, "a2_e vs plant": 0.0, "f_c vs plant": 0.0}
    for k in range(20):
        plate = list(PLATES.values())[k % 2]
        q, v = PANDA_READY + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
        state = State(q, v, 1e-3 * rng.standard_normal(1), rng.standard_normal(1))
        plant = ContactPlant(robot.model, robot.frame, vertices_of(task), state, plate)
        J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        f_r = 20.0 * rng.standard_normal(6)
        dyn = plant.solve(0.0, state, J.T @ f_r, stabilize=False)
        free = plant.solve(0.0, state, np.zeros(7), stabilize=False)
        Jn = plant.normals[0] @ pin.computeFrameJacobian(
            plant.model, plant.data, q, plant.vertex_ids[0], pin.LOCAL_WORLD_ALIGNED)[:3]
        S1_plant = J @ null_space(Jn[:, None])  # the tip's admissible twists, 6 x 5
        worst["(8) plant"] = max(worst["(8) plant"], float(np.linalg.norm(
            S1_plant.T @ dyn.f_c)) / (np.linalg.norm(S1_plant) * np.linalg.norm(dyn.f_c)))
        S1, T2 = null_space(_tip_normal(task, q)[:, None]), _tip_normal(task, q)
        Phi_r, b_r = _robot_body(task, q, v)
        S2 = Phi_r @ T2 / (T2 @ Phi_r @ T2)
        a_e = plate.a_e(dyn.s_ddot)
        Phi_e, b_e = plate.Phi_e(), plate.b_e(0.0, state.y, state.y_dot)
        f2_c = S2 @ dyn.f_c
        worst["(11) plant"] = max(worst["(11) plant"], rel_err(
            T2 @ a_e, (T2 @ Phi_e @ T2) * f2_c + T2 @ b_e))
        b2_c = T2 @ (free.frame_acceleration - plate.a_e(free.s_ddot))
        out = module["unknown_env_contact"](S1=S1, T2=T2, Phi_r=Phi_r, b_r=b_r, f_r=f_r,
                                            Phi_e=Phi_e, b_e=b_e, b_c=S2 * b2_c)
        worst["a2_e vs plant"] = max(worst["a2_e vs plant"], rel_err(out["a2_e"], [T2 @ a_e]))
        worst["f_c vs plant"] = max(worst["f_c vs plant"], rel_err(out["f_c"], dyn.f_c))
    for key, err in worst.items():
        record_error("panda_push", key, err, 20)
        assert err < 1e-9, (key, err)


# --- closed loop: the Panda pushes on a plate it does not model -------------------------------


PLATES = {
    "light soft plate": TranslatingEnvironment(1.0, 2000.0, 60.0, [0.0, 0.0, -1.0]),
    "heavy stiff shaken plate": TranslatingEnvironment(
        5.0, 20000.0, 300.0, [0.0, 0.0, -1.0], force=lambda t: 20.0 * np.sin(8.0 * t)),
}


@pytest.fixture(scope="module")
def push_runs():
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    module = load(ROOT / "generated" / "panda_push")
    return {name: push_scenario(module, task, env) for name, env in PLATES.items()}


def test_push_closed_loop_obeys_14_and_15_at_every_step(push_runs):
    for name, log in push_runs.items():
        record_error("panda_push", f"(14) residual ({name})", float(log["motion_residual"].max()),
                     len(log["t"]))
        record_error("panda_push", f"(15) residual ({name})", float(log["force_residual"].max()),
                     len(log["t"]))
        assert log["motion_residual"].max() < 1e-9, name
        assert log["force_residual"].max() < 1e-9, name


PUSH_DT, PUSH_KP, PUSH_KD = 1e-3, 400.0, 40.0  # push_scenario's sample time and pose PD
PUSH_W, PUSH_AMP = 3.0, 0.05  # its desired slide: 5 cm at 3 rad/s
FORCE_TARGET, FORCE_GAIN = 15.0, 2.0  # u_f = 15 N + 2 s^-1 * integral of (15 N - alpha)


def _push_quantities(task, log):
    """From Pinocchio at the plant's q, v (not the generated model): T2 = [n; 0] (the tip is
    the frame origin), S1 = null(T2^T) (orthonormal), Phi^r = J M^-1 J^T, T1 = Phi^-1 S1
    (S1^T Phi^-1 S1)^-1 and S2 = Phi T2 (T2^T Phi T2)^-1 (004's special basis in numpy), the
    pose error e = [p_d - p; log3(R_d R^T)], the controller's rate psi = v_d - J v, the
    log-rate forcing n (e' = psi + n, as for the rod) and the robot's mass along the normal
    m_r = 1 / (T2^T Phi^r T2)."""
    robot = task.robot
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    steps = len(log["t"])
    T1, S1, S2, e, psi, n_log, m_r = (np.zeros((steps, 6, 5)), np.zeros((steps, 6, 5)),
                                      np.zeros((steps, 6)), np.zeros((steps, 6)),
                                      np.zeros((steps, 6)), np.zeros((steps, 6)),
                                      np.zeros(steps))
    for k in range(steps):
        pin.computeAllTerms(model, data, log["q"][k], log["v"][k])
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[fid]
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        T2 = pin.SE3(np.eye(3), oMf.rotation @ task.contact.positions[0]).act(
            pin.Force(task.contact.normals[0], np.zeros(3))).vector
        S1[k] = null_space(T2[:, None])
        Phi = J @ np.linalg.solve(data.M, J.T)
        PiS1 = np.linalg.solve(Phi, S1[k])
        T1[k] = PiS1 @ np.linalg.inv(S1[k].T @ PiS1)
        S2[k] = Phi @ T2 / (T2 @ Phi @ T2)
        E = log["R_d"][k] @ oMf.rotation.T
        e[k] = np.concatenate([log["p_d"][k] - oMf.translation, pin.log3(E)])
        theta = J @ log["v"][k]
        psi[k] = log["v_d"][k] - theta
        w_d, w = log["v_d"][k][3:], theta[3:]
        n_log[k, 3:] = pin.Jlog3(E) @ (E.T @ w_d - w) - (w_d - w)
        m_r[k] = 1.0 / (T2 @ Phi @ T2)
    return {"T1": T1, "S1": S1, "S2": S2, "e": e, "psi": psi, "n_log": n_log, "m_r": m_r}


@pytest.fixture(scope="module")
def push_quantities(push_runs):
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    return {name: _push_quantities(task, log) for name, log in push_runs.items()}


def _motion_channel(task, log, pq, environment):
    """The motion channel's sampled error dynamics on the plant (u_m the S1 coordinates of the
    pose PD less the fed-forward S2 a2, push_scenario): in orthonormal S1 coordinates (eps =
    S1^T e, eta = S1^T psi, S1 = null(T2^T) from Pinocchio on the plant) a^r = S1 u_m + S2 a2
    gives eps' = eta + f_E, eta' = -k_p eps - k_v eta + f_V with f_E = S1^T n + S1'^T e,
    f_V = S1'^T psi - leak, leak = S1^T (S2 a2 - ff): the plate enters only through its
    acceleration a2 = T2^T a^r (the tip rides it) less the fed-forward ff = S2 a2 of the
    previous sample, never through its deflection. Returns eps, the forcings, the exact ZOH
    solution with them held over each sample and the bound G_e dE + G_v dV
    (``zoh_pd_gains``) on the gap to it: dV <= J dt^2 / 2 + 1.25 (dt / 2)
    max |f_V(k+1) - f_V(k)|, J = 1.25 max |S1^T j| + |S1| |a_d'| with j the plant's
    held-torque jerk (``held_torque_jerk``, x 1.25 within a sample as for the rod) and
    |a_d'| <= w^3 amplitude; dE <= J dt^3 / 6 + 1.25 (dt / 2) max |f_E(k+1) - f_E(k)|."""
    G_e, G_v = zoh_pd_gains(PUSH_KP, PUSH_KD, PUSH_DT)
    dt = PUSH_DT
    S1, S2, e, psi = pq["S1"], pq["S2"], pq["e"], pq["psi"]
    eps = np.einsum("kij,ki->kj", S1, e)
    S1_dot = np.gradient(S1, dt, axis=0)
    a2 = -log["a_r"][:, 2]  # T2^T a^r, T2 = [n; 0], n = (0, 0, -1)
    leak = np.einsum("kij,ki->kj", S1, S2 * a2[:, None] - log["feedforward"])
    f_E = np.einsum("kij,ki->kj", S1, pq["n_log"]) + np.einsum("kij,ki->kj", S1_dot, e)
    rate = np.einsum("kij,ki->kj", S1_dot, psi)
    f_V = rate - leak
    predicted = zoh_pd_response(eps[0], S1[0].T @ psi[0], PUSH_KP, PUSH_KD, dt, len(eps),
                                d=f_V, d_rate=f_E)
    plant = ContactPlant(task.robot.model, task.robot.frame, vertices_of(task),
                         State(log["q"][0], log["v"][0], log["y"][0], log["y_dot"][0]),
                         environment)
    jerk = held_torque_jerk(plant, log, None)  # the absolute acceleration, as controlled
    J = (1.25 * np.linalg.norm(np.einsum("kij,ki->kj", S1, jerk), axis=1)
         + PUSH_W ** 3 * PUSH_AMP)
    change_V = np.linalg.norm(np.diff(f_V, axis=0, append=f_V[-1:]), axis=1)
    change_E = np.linalg.norm(np.diff(f_E, axis=0, append=f_E[-1:]), axis=1)
    dV = J * dt * dt / 2 + 1.25 * dt / 2 * change_V  # per sample, to the rate
    dE = J * dt ** 3 / 6 + 1.25 * dt / 2 * change_E  # per sample, to the error
    return {"eps": eps, "eta0": S1[0].T @ psi[0], "leak": leak, "rate": rate, "f_E": f_E,
            "predicted": predicted, "dE": dE, "dV": dV,
            "gap_bound": G_e * float(dE.max()) + G_v * float(dV.max())}


@pytest.fixture(scope="module")
def push_channels(push_runs, push_quantities):
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    return {name: _motion_channel(task, push_runs[name], push_quantities[name], environment)
            for name, environment in PLATES.items()}


def test_push_motion_channel_follows_the_zoh_solution_on_both_plates(push_runs, push_channels):
    """004's claim a1^r = u_m with u_m the S1 coordinates of the pose PD less the previous
    sample's S2 a2 (push_scenario): the measured eps follows the exact ZOH solution of the
    loop of ``_motion_channel`` (forcings from the plant) on both plates, within its bound."""
    for name, ch in push_channels.items():
        gap = float(np.linalg.norm(ch["eps"] - ch["predicted"], axis=1).max())
        peak = float(np.linalg.norm(ch["predicted"], axis=1).max())
        record_error("panda_push", f"{name}: |eps - eps_zoh| / bound", gap / ch["gap_bound"],
                     len(ch["eps"]))
        record_error("panda_push", f"{name}: |eps - eps_zoh| / peak", gap / peak, len(ch["eps"]))
        assert gap <= ch["gap_bound"], (name, gap, ch["gap_bound"])
    logs = list(push_runs.values())
    assert np.abs(logs[0]["s"] - logs[1]["s"]).max() > 1e-3  # the plates do move differently


def _channel_bound(ch):
    """|eps_k| <= |C A^k x0| + sum_(j<k) |h_(k-1-j)| (|leak_j| + |rate_j|) + |g_(k-1-j)|
    |f_E,j| + |C A^(k-1-j) e_1| dE_j + |C A^(k-1-j) e_2| dV_j: the triangle inequality on the
    sampled loop of ``_motion_channel`` (C = [1 0], A, B_d from ``zoh_pd_matrices``; h_m =
    C A^m B_d its response to a held acceleration, g_m = C A^m [dt; 0] to a held error rate),
    its forcings and each sample's departure dE_j, dV_j from holding them, all measured on the
    plant; the sample's own terms, not the run's worst, so that the start's fades. Returns the
    bound per sample and its leak term alone."""
    A, B_d = zoh_pd_matrices(PUSH_KP, PUSH_KD, PUSH_DT)
    steps = len(ch["eps"])
    rows = np.zeros((steps, 2))  # C A^m
    rows[0] = [1.0, 0.0]
    for m in range(1, steps):
        rows[m] = rows[m - 1] @ A
    x0 = np.stack([ch["eps"][0], ch["eta0"]])
    free = np.linalg.norm(rows @ x0, axis=1)

    def convolve(kernel, size):  # sum over j < k of |kernel_(k-1-j)| size_j
        return np.concatenate([[0.0], np.convolve(np.abs(kernel), size)[:steps - 1]])

    def norm(forcing):
        return np.linalg.norm(forcing, axis=1)

    leak = convolve(rows @ B_d[:, 0], norm(ch["leak"]))
    rest = (convolve(rows @ B_d[:, 0], norm(ch["rate"])) + convolve(rows[:, 0] * PUSH_DT,
            norm(ch["f_E"])) + convolve(rows[:, 0], ch["dE"]) + convolve(rows[:, 1], ch["dV"]))
    return free + leak + rest, leak


def test_push_feedforward_keeps_the_plates_acceleration_out_of_the_motion_channel(
        push_runs, push_quantities, push_channels):
    """docs/004 "Closed loop": S1 u_m = a_cmd alone lets the plate's acceleration into the
    motion channel as the forcing -S1^T S2 a2 (8.5e-4 after 0.6 s on the shaken plate); the
    previous sample's S2 a2 fed forward (a2 by (15) from the force sensor) leaves
    leak = S1^T (S2 a2(t_k) - S2 a2(t_(k-1))), one sample's change. After 0.6 s the motion
    channel |eps| stays within ``_channel_bound`` (derived from the sampled error dynamics with
    the forcings measured on the plant) on both plates (bound 4.3e-5 light, 4.4e-5 shaken;
    measured up to 0.76 and 0.79 of it); the bound's leak term is below a tenth of the same
    term for S1^T S2 a2 unfed (measured 0.024 light, 0.008 = 8 rad/s x dt shaken); without the
    feed-forward the shaken plate's channel exceeds the fed-forward bound tenfold (8.1e-4)."""
    for name, ch in push_channels.items():
        late = push_runs[name]["t"] >= 0.6
        bound, leak = _channel_bound(ch)
        channel = np.linalg.norm(ch["eps"], axis=1)
        record_error("panda_push", f"{name}: motion channel after 0.6 s / derived bound",
                     float((channel[late] / bound[late]).max()), int(late.sum()))
        record_error("panda_push", f"{name}: derived bound after 0.6 s", float(bound[late].max()),
                     int(late.sum()))
        record_error("panda_push", f"{name}: its leak term after 0.6 s", float(leak[late].max()),
                     int(late.sum()))
        S1 = push_quantities[name]["S1"]
        unfed = dict(ch, leak=ch["leak"] + np.einsum("kij,ki->kj", S1,
                                                     push_runs[name]["feedforward"]))
        leak_unfed = _channel_bound(unfed)[1]  # the same term for S1^T S2 a2 itself
        record_error("panda_push", f"{name}: leak term / its value for S1^T S2 a2",
                     float(leak[late].max() / leak_unfed[late].max()), int(late.sum()))
        assert np.all(channel <= bound), name
        assert leak[late].max() < 0.1 * leak_unfed[late].max(), name
    shaken = "heavy stiff shaken plate"
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    module = load(ROOT / "generated" / "panda_push")
    log = push_scenario(module, task, PLATES[shaken], duration=0.9, plate_feedforward=False)
    late = log["t"] >= 0.6
    bound = _channel_bound(push_channels[shaken])[0][:len(log["t"])]
    without = float(log["motion_channel_error"][late].max())
    record_error("panda_push", "shaken plate, no feed-forward: motion channel after 0.6 s",
                 without, int(late.sum()))
    assert without > 10.0 * bound[late].max(), (without, bound[late].max())


def test_push_s1_coordinates_keep_the_deflection_out_of_the_path(push_runs, push_quantities):
    """docs/004 "Closed loop": with u_m = T1^T a_cmd the loop drives T1^T e to 0, and since
    e = S1 eps + T2 e_n with T1^T S1 = 1, that leaves eps = -T1^T T2 e_n: the plate's
    deflection e_n (7.5 mm, which the force channel must allow) along the path. In S1
    coordinates the deflection is invisible to the PD (S1^T T2 = 0). Measured on the light
    plate after 0.5 s: the tangential path error stays below 0.05 mm on average (0.0018 mm;
    0.009 mm without the plate's feed-forward) and the orientation error below 0.1 deg
    (0.0016 deg; 0.037 deg without), against the -T1^T T2 e_n the T1^T
    command would settle at (> 5 mm, > 1.5 deg, computed here from the plant's T1 and e_n)."""
    log, pq = push_runs["light soft plate"], push_quantities["light soft plate"]
    late = log["t"] >= 0.5
    n = np.array([0.0, 0.0, -1.0])
    e_n = pq["e"][:, :3] @ n  # the deflection along T2 = [n; 0]
    leak = -np.einsum("kij,i->kj", pq["T1"], np.concatenate([n, np.zeros(3)])) * e_n[:, None]
    leak_path = np.einsum("kij,kj->ki", pq["S1"], leak)  # S1 eps back in 6D
    path_leak = float(np.linalg.norm(leak_path[late, :3], axis=1).mean())
    turn_leak = float(np.degrees(np.linalg.norm(leak_path[late, 3:], axis=1).mean()))
    tangential = float(log["tangential_error"][late].mean())
    turn = float(np.degrees(log["orientation_error"][late].max()))
    record_error("panda_push", "S1 coordinates: mean tangential error after 0.5 s, m",
                 tangential, int(late.sum()))
    record_error("panda_push", "T1^T command's leak -T1^T T2 e_n (path), m", path_leak,
                 int(late.sum()))
    record_error("panda_push", "T1^T command's leak (orientation), deg", turn_leak,
                 int(late.sum()))
    assert tangential < 5e-5 and turn < 0.1, (tangential, turn)
    assert path_leak > 5e-3 and turn_leak > 1.5, (path_leak, turn_leak)


def _plate_prediction(environment, m_r, steps, target=FORCE_TARGET, force=True, s0=0.0,
                      sd0=0.0):
    """(alpha_k, s_k) predicted by (15) on the plate: f2^c + (Phi22^r)^-1 a2^r = u_f with
    f2^c = alpha and a2^r = s'' (the tip rides the plate, n = d), so the plate and the robot's
    mass m_r along the normal move as (m + m_r) s'' + c s' + k s = u_f + F(t) and
    alpha = u_f - m_r s'': u_f = target + 2 I held over each sample, I += dt (target -
    alpha_{k-1}) from the second sample on (the scenario's integral), m_r from the plant's q_k;
    each sample integrated by RK4 in 20 substeps (error ~ (dt/20)^4 w^5, w <= 70 rad/s: 1e-14).
    ``force=False``, ``target=0`` give the linear part (for the gains)."""
    m, c, k_s = environment.mass, environment.damping, environment.stiffness
    s, sd, integral, previous = s0, sd0, 0.0, None
    alpha, position = np.zeros(steps), np.zeros(steps)
    h = PUSH_DT / 20
    for k in range(steps):
        t = k * PUSH_DT
        if previous is not None:
            integral += PUSH_DT * (target - previous)
        u_f, mass = target + FORCE_GAIN * integral, m + m_r[k]

        def rate(tt, x, u_f=u_f, mass=mass):
            external = environment.force(tt) if force else 0.0
            return np.array([x[1], (u_f + external - c * x[1] - k_s * x[0]) / mass])

        x = np.array([s, sd])
        alpha[k] = u_f - m_r[k] * rate(t, x)[1]
        position[k] = s
        previous = alpha[k]
        for i in range(20):
            ti = t + i * h
            k1 = rate(ti, x)
            k2 = rate(ti + h / 2, x + h / 2 * k1)
            k3 = rate(ti + h / 2, x + h / 2 * k2)
            k4 = rate(ti + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s, sd = x
    return alpha, position


def test_push_force_follows_the_prediction_of_15_on_each_plate(push_runs, push_quantities):
    """The contact force and the plate's motion the environment-independent law (15)
    predicts, with the plate's own dynamics (``_plate_prediction``), against the plant: alpha
    and s agree within the effect of (15)'s drift inside a sample. Under the held torque
    alpha + m_r s'' - u_f = rho(t), rho(t_k) = 0, |rho| <= 1.25 max rho' (t - t_k) (rho' from
    the plant, ``held_torque_rates``; x 1.25 for its change within a sample), which enters the
    plate as a force: each sample adds |ds'| <= R dt^2 / (2 M), |ds| <= R dt^3 / (6 M)
    (M = m + min m_r) and alpha_k deviates by <= G_v |ds'| + G_s |ds| (the l1 gains of the
    predicted loop from the plate's rate and position, by its linear impulse response). The
    force settles on the target only through the outer integral; on the light plate it
    swings from 4.5 N to 20 N and is predicted to the bound."""
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    for (name, log), environment in zip(push_runs.items(), PLATES.values(), strict=True):
        m_r = push_quantities[name]["m_r"]
        steps = len(log["t"])
        alpha_pred, s_pred = _plate_prediction(environment, m_r, steps)
        G_v = float(np.abs(_plate_prediction(environment, m_r, steps, 0.0, False, sd0=1.0)[0])
                    .sum())
        G_s = float(np.abs(_plate_prediction(environment, m_r, steps, 0.0, False, s0=1.0)[0])
                    .sum())
        plant = ContactPlant(task.robot.model, task.robot.frame, vertices_of(task),
                             State(log["q"][0], log["v"][0], log["y"][0], log["y_dot"][0]),
                             environment)
        # rho' = d/dt (alpha + m_r(q_k) s'') along the plant's flow; rho(t_k) = 0 by (15)
        drift = held_torque_rates(plant, log,
                                  lambda k, d, m_r=m_r: d.alpha[0] + m_r[k] * d.s_ddot[0])
        R = 1.25 * float(np.abs(drift).max())
        M = environment.mass + float(m_r.min())
        bound_alpha = G_v * R * PUSH_DT ** 2 / (2 * M) + G_s * R * PUSH_DT ** 3 / (6 * M)
        gap_alpha = float(np.abs(log["alpha"] - alpha_pred).max())
        gap_s = float(np.abs(log["s"] - s_pred).max())
        record_error("panda_push", f"{name}: |alpha - alpha_pred| / bound", gap_alpha / bound_alpha,
                     steps)
        record_error("panda_push", f"{name}: |s - s_pred| / max |s|",
                     gap_s / float(np.abs(log["s"]).max()), steps)
        assert gap_alpha <= bound_alpha, (name, gap_alpha, bound_alpha)


# --- preconditions checked in the generated code (issue 13, docs/safety.md) ------------------


def _push_inputs(fn, rng, S1, T2):
    values = {}
    for p in fn.inputs:
        if p.name == "Phi_r":
            values[p.name] = random_spd(rng, cond=10.0)
        elif p.name == "Phi_e":
            values[p.name] = random_spsd(rng, 3)
        elif p.name == "q":
            values[p.name] = PANDA_READY + 0.3 * rng.standard_normal(7)
        else:
            values[p.name] = rng.uniform(-1.0, 1.0, p.shape)
    return {**values, "S1": S1, "T2": T2}


@pytest.mark.parametrize("fn_name", ["special_basis", "unknown_env_contact",
                                     "unknown_env_control"])
def test_T2_not_reciprocal_to_S1_is_refused(fn_name, push_task):
    """S1^T T2 = 0 (Sec. 5, 004) as the ``orthogonality`` condition (ORTHOGONALITY_TOLERANCE
    less the largest cosine between a column of S1 and one of T2), on panda_push (d = 1):
    T2 = null(S1^T) + eps S1 c with eps log-uniform in [1e-12, 1e2] (large eps: T2 nearly
    inside span(S1), [S1 T2] nearly rank-deficient). The output equals numpy's value to 1e-15
    where accepted, the call is refused (INVALID_INPUT) exactly where the cosine exceeds 1e-9.
    The former code returned status 0 for T2 = S1 c + 1e-8 w with |[S1 S2]^T [T1 T2] - 1| =
    6.0 (pivot ratio 0.048: no pivot sees it)."""
    _, module = push_task
    fn = module[fn_name]
    rng = np.random.default_rng(1310)
    refused = accepted = 0
    for _ in range(40):
        T2_0, S1 = random_contact(rng, 1)
        eps = 10.0 ** rng.uniform(-12, 2)
        tilt = S1 @ rng.standard_normal((5, 1))
        T2 = T2_0 + eps * np.linalg.norm(T2_0) * tilt / np.linalg.norm(tilt)
        cosine = float((np.abs(S1.T @ T2).ravel()
                        / (np.linalg.norm(S1, axis=0) * np.linalg.norm(T2))).max())
        if orthogonality_accepted(fn, _push_inputs(fn, rng, S1, T2),
                                  ORTHOGONALITY_TOLERANCE - cosine):
            accepted += 1
        else:
            refused += 1
    assert refused >= 10 and accepted >= 5, (refused, accepted)


def test_environment_inverse_inertia_of_12_must_be_psd(push_task):
    """unknown_env_contact's Phi_e is checked ``psd``: rank-3 PSD accepted, one eigenvalue
    set to -1e-6 of the largest refused (INVALID_INPUT naming Phi_e); the former symmetric
    check accepted an indefinite environment inertia."""
    _, module = push_task
    fn = module["unknown_env_contact"]
    rng = np.random.default_rng(1311)
    for _ in range(10):
        T2, S1 = random_contact(rng, 1)
        values = _push_inputs(fn, rng, S1, T2)
        assert status_call(fn, values)[0] in (0, 2)
        w, V = np.linalg.eigh(values["Phi_e"])
        w[0] = -1e-6 * w[-1]
        with pytest.raises(InputError, match="input 'Phi_e'"):
            fn(**{**values, "Phi_e": (V * w) @ V.T})


def test_push_with_tip_friction_a2_from_the_full_wrench():
    """docs/004 "Friction at the tip": the light plate with Coulomb (mu = 0.3) and viscous
    (5 N s/m) friction at the tip (``Vertex``; the controller does not know it). Under (13)
    a^r = Phi^r (f^r - f_c) + b^r = S1 (u_m - Phi11 f1^c) + S2 Phi22 (u_f - f2^c) with
    f_i^c = S_i^T f_c, so (15) holds with f2^c = S2^T f_c (residual < 1e-9; measured 4e-15)
    and a2 = Phi22^r (u_f - S2^T f_c) from the sensor's wrench equals the plant's T2^T a^r
    to 1e-9 m/s^2 (measured 2e-14 against a2 up to 4.8 m/s^2), where the normal reading's
    Phi22^r (u_f - alpha) misses S2^T f_t (off by > 1 m/s^2; measured 3.5). The path (0.9 s,
    tangential error after 0.5 s): tick_004 fed the normal reading (f_meas = T2 alpha, S2 a2
    from alpha) leaves the friction's -Phi11 f1^c in the motion channel and adds alpha's miss
    (measured 7.8 mm mean on 1.5 s runs); fed the whole wrench, Phi^r (T2 u_f - f_c) removes
    both to one sample's change, below a tenth of that (measured 0.035 mm)."""
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    module = load(ROOT / "generated" / "panda_push")
    plate = PLATES["light soft plate"]
    logs = {s: push_scenario(module, task, plate, duration=0.9, friction=(0.3, 5.0),
                             plate_sensor=s) for s in ("normal", "full")}
    log = logs["normal"]
    a2 = log["a2"]
    wrench_error = float(np.abs(log["a2_wrench"] - a2).max())
    normal_error = float(np.abs(log["a2_normal"] - a2).max())
    record_error("panda_push", "tip friction: a2 from the wrench against the plant's",
                 wrench_error, len(a2))
    assert log["force_residual"].max() < 1e-9
    assert wrench_error < 1e-9 and np.abs(a2).max() > 1.0
    assert normal_error > 1.0, normal_error
    late = log["t"] >= 0.5
    path = {s: float(lg["tangential_error"][late].mean()) for s, lg in logs.items()}
    assert path["full"] < 0.1 * path["normal"], path


def test_push_friction_input_is_checked():
    """A negative friction coefficient, a zero slip speed, an unknown plate_sensor and
    "wrench" (S2 a2 alone, which tick_004 cannot express): a ValueError naming the field."""
    from hybridgen.runtime.simulation import Vertex

    for field, kwargs in (("mu", {"mu": -0.1}), ("viscous", {"viscous": -1.0}),
                          ("slip_speed", {"slip_speed": 0.0})):
        with pytest.raises(ValueError, match=f"Vertex.{field}"):
            Vertex([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], **kwargs)
    task = load_task(ROOT / "tasks" / "panda_push.toml")
    module = load(ROOT / "generated" / "panda_push")
    for sensor in ("alpha", "wrench"):
        with pytest.raises(ValueError, match="plate_sensor"):
            push_scenario(module, task, PLATES["light soft plate"], duration=0.01,
                          plate_sensor=sensor)
