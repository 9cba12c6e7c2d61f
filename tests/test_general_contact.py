"""Paper 000 on the generated C: contact geometry, contact dynamics (13)-(20) against the
Pinocchio KKT plant, the decoupled controller (21)-(25), the force loop of Fig. 5, and the
closed-loop rod task of Fig. 1 (fixed and moving environment, filtering and Lambda ablations,
reciprocity monitor of Figs. 6-7)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import generate
from hybridgen.derive.contact import ContactSpec
from hybridgen.derive.models import load_urdf
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.core.contract import ORTHOGONALITY_TOLERANCE
from hybridgen.runtime.scenarios.common import reference_configuration
from hybridgen.runtime.scenarios.contact import rod_scenario, vertices_of
from hybridgen.runtime.simulation import (
    ContactPlant,
    State,
    TranslatingEnvironment,
    Vertex,
    simulate,
)

from conftest import orthogonality_accepted, record_error, status_call
from reference import (
    PANDA_FINGERS,
    PANDA_READY,
    held_torque_jerk,
    null_space,
    pinocchio_reference,
    random_configuration,
    random_contact,
    random_spd,
    random_spsd,
    rel_err,
    zoh_pd_gains,
    zoh_pd_response,
)

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["panda_rod", "panda_plane", "ur5_cone_groove", "ur5_edge", "panda_push"]
MOVING = TranslatingEnvironment(2.0, 400.0, 5.0, [1.0, 0.0, 0.3],
                                force=lambda t: 10.0 * np.sin(6.0 * t))


def _near_ready(rng: np.random.Generator, robot) -> np.ndarray:
    if robot.nq == 7:
        return PANDA_READY + 0.3 * rng.standard_normal(7)
    return random_configuration(robot, rng)


def _regular_configuration(robot, rng: np.random.Generator) -> np.ndarray:
    """A random q at which J's smallest singular value is at least 0.05 (away from the arm's
    singularities, where Lambda_0 is ill-conditioned and every error scales with cond)."""
    data = robot.model.createData()
    while True:
        q = random_configuration(robot, rng)
        J = pin.computeFrameJacobian(robot.model, data, q, robot.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        if np.linalg.svd(J, compute_uv=False)[-1] > 0.05:
            return q


def _frame(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.frame_id]


# --- contact geometry --------------------------------------------------------------------------


def _world_normals_task(task):
    """panda_plane with its three normals read as world coordinates about the world origin
    (a horizontal plane at z = 0.4: f_z, and the couples about x and y): the world-frame
    branch of ``contact`` for normals, which no task file has."""
    assert task.contact.kind == "normals" and task.contact.frame == "operational"
    normals = np.column_stack([unit_force([0.0, 0.0, 0.4], [0.0, 0.0, 1.0]),
                               np.eye(6)[:, 3], np.eye(6)[:, 4]])
    contact = dataclasses.replace(task.contact, frame="world", vectors=normals)
    return dataclasses.replace(task, name="panda_plane_world", contact=contact,
                               functions=("contact",))


def unit_force(point, direction):
    """[d; p x d] for a unit force along d through p: Pinocchio's SE3(1, p).act(Force(d, 0))."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return pin.SE3(np.eye(3), np.asarray(point, float)).act(pin.Force(d, np.zeros(3))).vector


@pytest.fixture(scope="module")
def world_normals(tasks, tmp_path_factory):
    task = _world_normals_task(tasks["panda_plane"])
    return task, load(generate(task, tmp_path_factory.mktemp("world") / task.name))


def _geometry_reference(spec, oMf: pin.SE3) -> tuple[str, np.ndarray]:
    """Which of N, T the spec gives, and its value LWA at the frame origin o, from Pinocchio:
    a vertex (op-frame position r, world normal n) is the force n through o + R r; operational
    normals/tangents are moved by SE3(R, 0).act; world ones, written about the world origin, by
    SE3(1, o).actInv (the world origin's vectors seen at o)."""
    R, o = oMf.rotation, oMf.translation
    if spec.kind == "vertices":
        return "N", np.column_stack([
            pin.SE3(np.eye(3), R @ p).act(pin.Force(n, np.zeros(3))).vector
            for p, n in zip(spec.positions, spec.normals, strict=True)])
    placement = pin.SE3(R, np.zeros(3)) if spec.frame == "operational" else pin.SE3(
        np.eye(3), o).inverse()
    spatial = pin.Force if spec.kind == "normals" else pin.Motion
    cols = [placement.act(spatial(col)).vector for col in spec.vectors.T]
    return ("N" if spec.kind == "normals" else "T"), np.column_stack(cols)


@pytest.mark.parametrize("name", TASKS + ["panda_plane_world"])
def test_contact_geometry_against_pinocchio(name, tasks, modules, world_normals):
    """N(q), T(q) from the task's constants moved by Pinocchio's SE3 actions of the frame
    placement (tool or world frame), N^T T = 0, theta = J q_dot - v_e, and T_dot_beta:
    N^T T_dot_beta = -Ndot^T theta with Ndot by central differences. Exact algebra on O(1)
    entries: 1e-13 relative; the difference (step 1e-6, O(eps^2) ~ 1e-12 truncation and
    1e-16/1e-6 = 1e-10 rounding, times |theta| ~ 3) is held to 1e-7."""
    task, module = world_normals if name == "panda_plane_world" else (tasks[name], modules[name])
    spec, robot = task.contact, task.robot
    rng = np.random.default_rng(7)
    worst_n = worst_b = worst_nt = 0.0
    for _ in range(30):
        q, v = _near_ready(rng, robot), rng.standard_normal(robot.nv)
        v_e = rng.standard_normal(6)
        out = module["contact"](q=q, q_dot=v, v_e=v_e)
        N, T = out["N"].reshape(6, -1), out["T"].reshape(6, -1)
        which, ref = _geometry_reference(spec, _frame(robot, q))
        worst_n = max(worst_n, rel_err(N if which == "N" else T, ref))
        worst_nt = max(worst_nt, float(np.linalg.norm(N.T @ T))
                       / (np.linalg.norm(N) * np.linalg.norm(T)))
        theta = out["theta"]
        J = pin.computeFrameJacobian(robot.model, robot.model.createData(), q, robot.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        assert rel_err(theta, J @ v - v_e) < 1e-13
        eps = 1e-6
        Np = module["contact"](q=pin.integrate(robot.model, q, eps * v), q_dot=v, v_e=v_e)["N"]
        Nm = module["contact"](q=pin.integrate(robot.model, q, -eps * v), q_dot=v, v_e=v_e)["N"]
        Ndot = (Np - Nm).reshape(6, -1) / (2 * eps)
        worst_b = max(worst_b, rel_err(-N.T @ out["T_dot_beta"], Ndot.T @ theta))
    record_error(name, "N(q), T(q) vs Pinocchio", worst_n, 30)
    record_error(name, "N^T T / |N||T|", worst_nt, 30)
    record_error(name, "T_dot_beta (finite diff.)", worst_b, 30)
    assert worst_n < 1e-13 and worst_nt < 1e-13 and worst_b < 1e-7


# --- the task models against the contact plant's physics -------------------------------------


def _plant_contact(plant, frame_id, x):
    """N, T, T_dot_beta of the plant's contact at the operational frame, from Pinocchio alone:
    T = J null(Jn), the frame velocities the plant's vertex rows Jn = [n_i^T J_ci] allow; N its
    reciprocal complement (SVD); T_dot_beta = N (N^T N)^-1 N^T thetadot, thetadot = J q_ddot +
    J_dot q_dot of the plant's exact constrained dynamics (N^T thetadot is the constraint's
    drift whatever the torque: tau = 0 here)."""
    dyn = plant.solve(0.0, x, np.zeros(plant.model.nv), stabilize=False)
    model, data = plant.model, plant.data
    Jn = np.array([n @ pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3]
                   for f, n in zip(plant.vertex_ids, plant.normals, strict=True)])
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    a0 = pin.getFrameClassicalAcceleration(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED).vector
    T = J @ null_space(Jn.T)
    N = null_space(T)
    return N, T, N @ np.linalg.solve(N.T @ N, N.T @ (J @ dyn.q_ddot + a0)), J


def _operational_space(robot, data, q: np.ndarray, v: np.ndarray):
    """Lambda_0 = (J M^-1 J^T)^-1 (6 x 6) and mu_p = Lambda_0 (J M^-1 h - J_dot q_dot) (6) of
    the operational frame at (q, v), from Pinocchio (LOCAL_WORLD_ALIGNED) on robot.model's
    ``data``: the references of contact_dynamics' (13)."""
    model = robot.model
    pin.computeAllTerms(model, data, q, v)
    J = pin.getFrameJacobian(model, data, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    L0 = np.linalg.inv(J @ np.linalg.solve(data.M, J.T))
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    a0 = pin.getFrameClassicalAcceleration(model, data, robot.frame_id,
                                           pin.LOCAL_WORLD_ALIGNED).vector
    return L0, L0 @ (J @ np.linalg.solve(data.M, data.nle) - a0)


def _former_model(name, task, oMf0):
    """The task's previous [contact]: ur5_edge's normals fixed in the tool frame (force along
    its z, couple about its y); ur5_cone_groove's tangents constant in the world, here placed
    at the start pose of the current geometry (rotation about the axis through o along the
    tool's z, translation along the groove)."""
    if name == "ur5_edge":
        return ContactSpec("normals", 2, "operational", vectors=np.eye(6)[:, [2, 4]])
    groove = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
    axis = oMf0.rotation[:, 2]
    return ContactSpec("tangents", 4, "world", vectors=np.column_stack([
        np.concatenate([np.cross(oMf0.translation, axis), axis]),
        np.concatenate([groove, np.zeros(3)])]))


def _start_twist(name, oMf0):
    """The start velocity along the contact (LWA at o): the edge slides (0.28 m/s), turns about
    the plane normal and rolls about itself (1 rad/s each); the cone slides along the groove
    (0.2 m/s) and turns about its axis (1 rad/s)."""
    R = oMf0.rotation
    if name == "ur5_edge":
        return np.concatenate([0.2 * R[:, 0] + 0.2 * R[:, 1], R[:, 2] + R[:, 0]])
    groove = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
    return np.concatenate([0.2 * groove, R[:, 2]])


@pytest.mark.parametrize("name", ["ur5_edge", "ur5_cone_groove"])
def test_task_contact_follows_the_plant_along_a_moving_trajectory(name, tasks, modules,
                                                                  tmp_path):
    """The task's generated ``contact`` against the Pinocchio plant of its physics (the task's
    vertices on ``ContactPlant``: the edge's two points on the world plane; the cone's two axis
    points each on two planes containing the groove direction, which allow exactly the turn
    about the axis and the slide along the groove) along 0.5 s of the plant's own motion from
    the reference configuration (tau = h, start twist ``_start_twist``, Baumgarte-held): N and
    T span the plant's spaces and T_dot_beta equals the plant's constraint term at every 10 ms
    (exact algebra: 1e-9 absolute, m/s^2 and rad/s^2, on |T_dot_beta| ~ 1). The former model
    of the task (``_former_model``), generated the same way, is off by more than 0.05 m/s^2
    (median) on the same trajectory."""
    task, module = tasks[name], modules[name]
    robot = task.robot
    model = robot.model
    q0 = reference_configuration(model, robot.frame_id)
    oMf0 = _frame(robot, q0)
    if name == "ur5_edge":  # the plane normal is the tool's z at the start, the edge in it
        assert np.abs(task.contact.normals - oMf0.rotation[:, 2]).max() < 1e-15
        assert abs(oMf0.rotation[:, 0] @ task.contact.normals[0]) < 1e-15
    plant = ContactPlant(model, robot.frame, vertices_of(task), State(q0, np.zeros(6)))
    _, T0, _, J0 = _plant_contact(plant, robot.frame_id, State(q0, np.zeros(6)))
    theta0 = _start_twist(name, oMf0)
    beta0 = np.linalg.lstsq(T0, theta0, rcond=None)[0]
    assert rel_err(T0 @ beta0, theta0) < 1e-12  # a motion the contact allows
    data = model.createData()
    run = simulate(plant, lambda t, x: pin.nonLinearEffects(model, data, x.q, x.v),
                   State(q0, np.linalg.solve(J0, theta0)), 1e-3, 0.5)
    former = dataclasses.replace(task, name=f"{name}_former",
                                 contact=_former_model(name, task, oMf0), functions=("contact",))
    former_module = load(generate(former, tmp_path / former.name))
    worst_tdb = worst_span = 0.0
    former_tdb = []
    for k in range(0, len(run.t), 10):
        x = State(run.q[k], run.v[k])
        N, T, Tdb, _ = _plant_contact(plant, robot.frame_id, x)
        out = module["contact"](q=x.q, q_dot=x.v, v_e=np.zeros(6))
        Ng, Tg = out["N"].reshape(6, -1), out["T"].reshape(6, -1)
        worst_tdb = max(worst_tdb, float(np.linalg.norm(out["T_dot_beta"] - Tdb)))
        worst_span = max(worst_span, float(np.linalg.norm(Ng.T @ T)) / np.linalg.norm(Ng),
                         float(np.linalg.norm(Tg.T @ N)) / np.linalg.norm(Tg))
        old = former_module["contact"](q=x.q, q_dot=x.v, v_e=np.zeros(6))
        former_tdb.append(float(np.linalg.norm(old["T_dot_beta"] - Tdb)))
    oMf = _frame(robot, run.q[-1])
    turned = float(np.linalg.norm(pin.log3(oMf0.rotation.T @ oMf.rotation)))
    slid = float(np.linalg.norm(oMf.translation - oMf0.translation))
    rolled = float(np.arccos(oMf.rotation[:, 2] @ oMf0.rotation[:, 2]))  # the tool's z turned
    if name == "ur5_edge":
        assert rolled > 0.3 and slid > 0.04
    else:  # the cone's axis keeps its direction
        assert rolled < 1e-9 and turned > 0.3 and slid > 0.04
    record_error(name, "T_dot_beta vs plant (moving)", worst_tdb, len(former_tdb))
    record_error(name, "N, T span vs plant (moving)", worst_span, len(former_tdb))
    record_error(name, "former model: median T_dot_beta error (m/s^2)",
                 float(np.median(former_tdb)), len(former_tdb))
    assert worst_tdb <= 1e-9 and worst_span <= 1e-9
    assert np.median(former_tdb) > 0.05


# --- contact dynamics against the plant -------------------------------------------------------


@pytest.mark.parametrize("environment", [None, MOVING], ids=["fixed", "moving"])
def test_contact_dynamics_match_the_kkt_plant(environment, tasks, modules):
    """(17)-(20) from the derived Lambda_0, mu_0 + p_0 and N equal the constrained dynamics the
    plant solves from Pinocchio's M, h and vertex Jacobians, for tau = J^T f."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    spec, robot = task.contact, task.robot
    vertices = [Vertex(p, n) for p, n in zip(spec.positions, spec.normals, strict=True)]
    rng = np.random.default_rng(8)
    worst = {"alpha": 0.0, "f_c": 0.0, "theta_dot_prime": 0.0, "(19) = T beta_dot": 0.0}
    for _ in range(40):
        state = State(PANDA_READY + 0.2 * rng.standard_normal(7), rng.standard_normal(7),
                      0.01 * rng.standard_normal(1), rng.standard_normal(1))
        plant = ContactPlant(robot.model, robot.frame, vertices, state, environment)
        env = environment
        v_e = env.v_e(state.y_dot) if env else np.zeros(6)
        Phi_e = env.Phi_e() if env else np.zeros((6, 6))
        b_e = env.b_e(0.0, state.y, state.y_dot) if env else np.zeros(6)
        c = module["contact"](q=state.q, q_dot=state.v, v_e=v_e)
        f = 20.0 * rng.standard_normal(6)
        J = module["dynamics"](q=state.q, q_dot=state.v)["J"]
        dyn = plant.solve(0.0, state, J.T @ f, stabilize=False)
        cd = module["contact_dynamics"](q=state.q, q_dot=state.v, f=f, N=c["N"], T=c["T"],
                                        T_dot_beta=c["T_dot_beta"], Phi_e=Phi_e, b_e=b_e)
        a_e = env.a_e(dyn.s_ddot) if env else np.zeros(6)
        worst["alpha"] = max(worst["alpha"], rel_err(cd["alpha"], dyn.alpha))
        worst["f_c"] = max(worst["f_c"], rel_err(cd["f_c"], dyn.f_c))
        worst["theta_dot_prime"] = max(worst["theta_dot_prime"], rel_err(
            cd["theta_dot_prime"], dyn.frame_acceleration - a_e - c["T_dot_beta"]))
        worst["(19) = T beta_dot"] = max(worst["(19) = T beta_dot"], rel_err(
            cd["theta_dot_prime"], c["T"] @ cd["beta_dot"]))
    label = "moving" if environment else "fixed"
    for key, err in worst.items():
        record_error("panda_rod", f"{key} vs plant ({label})", err, 40)
        assert err < 1e-9, key


def test_lambda_rel_and_f_prime_against_numpy(tasks, modules):
    """(17)'s Lambda_rel = (Lambda_0^-1 + Phi_e)^-1 and f' = f - mu_0 - p_0 - Lambda_0 (T_dot_beta
    + b_e) on the generated C, against numpy inverses of Pinocchio's Lambda_0 = (J M^-1 J^T)^-1
    and mu_0 + p_0 = Lambda_0 (J M^-1 h - Jdot qdot): Panda with the rod (7 DoF, redundant), Phi_e
    random SPSD of every rank 0..6 (rank 0: Lambda_rel = Lambda_0)."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    robot = task.robot
    data = robot.model.createData()
    rng = np.random.default_rng(17)
    worst = {"Lambda_rel": 0.0, "f'": 0.0}
    for rank_e in range(7):
        for _ in range(6):
            q, v = PANDA_READY + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
            N, T = random_contact(rng, 2)
            Phi_e, b_e = 0.5 * random_spsd(rng, rank_e), rng.standard_normal(6)
            f, Tdb = 20 * rng.standard_normal(6), rng.standard_normal(6)
            cd = module["contact_dynamics"](q=q, q_dot=v, f=f, N=N, T=T, T_dot_beta=Tdb,
                                            Phi_e=Phi_e, b_e=b_e)
            L0, mu_p = _operational_space(robot, data, q, v)
            worst["Lambda_rel"] = max(worst["Lambda_rel"], rel_err(
                cd["Lambda_rel"], np.linalg.inv(np.linalg.inv(L0) + Phi_e)))
            worst["f'"] = max(worst["f'"], rel_err(cd["f_prime"], f - mu_p - L0 @ (Tdb + b_e)))
            if rank_e == 0:
                assert rel_err(cd["Lambda_rel"], cd["Lambda_0"]) < 1e-12
    for key, err in worst.items():
        record_error("panda_rod", f"{key} vs numpy", err, 42)
        assert err < 1e-10, (key, err)


def test_force_loop_manifest_names_the_relative_velocity():
    """docs/errata.md (Figs. 6-7): the monitor's powers are theta^T f'_meas and theta^T Omega_f
    f'_meas with theta the relative velocity input, not the end-effector velocity."""
    for name in ("panda_rod", "panda_rod_franka", "panda_plane"):
        manifest = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
        loop = manifest["functions"]["force_loop"]
        symbols = {p["name"]: p["symbol"] for p in loop["inputs"] + loop["outputs"]}
        assert symbols["theta"] == "θ", name
        assert symbols["power"] == "θᵀ f'_meas", name
        assert symbols["power_projected"] == "θᵀ Ω_f f'_meas", name


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5])
def test_contact_dynamics_solve_the_model_for_every_rank(r, rank_modules):
    """For random N of rank r and random SPSD Phi_e of every rank 0..6, the outputs satisfy
    (13)-(16): Lambda_0 (thetadot' + a_e + T_dot_beta) + mu_p + f_c = f with a_e = Phi_e f_c +
    b_e, thetadot' = T betadot (15), f_c = N alpha (16); Lambda_0, mu_p against Pinocchio."""
    task, module = rank_modules[r]
    robot = task.robot
    data = robot.model.createData()
    rng = np.random.default_rng(500 + r)
    worst = worst_pin = 0.0
    for rank_e in range(7):
        for _ in range(6):
            q, v = _regular_configuration(robot, rng), rng.standard_normal(6)
            N, T = random_contact(rng, r)
            Phi_e, b_e = 0.1 * random_spsd(rng, rank_e), rng.standard_normal(6)
            f, Tdb = 10 * rng.standard_normal(6), rng.standard_normal(6)
            cd = module["contact_dynamics"](q=q, q_dot=v, f=f, N=N, T=T, T_dot_beta=Tdb,
                                            Phi_e=Phi_e, b_e=b_e)
            L0, mu_p = cd["Lambda_0"], cd["mu_p"]
            f_c, tdp = cd["f_c"], cd["theta_dot_prime"]
            a_e = Phi_e @ f_c + b_e
            residual = L0 @ (tdp + a_e + Tdb) + mu_p + f_c - f
            worst = max(worst, rel_err(residual, np.zeros(6)) / np.linalg.norm(f),
                        rel_err(tdp, T @ cd["beta_dot"]), rel_err(f_c, N @ cd["alpha"]),
                        float(np.abs(N.T @ tdp).max()) / max(1.0, float(np.linalg.norm(tdp))))
            L_ref, mu_ref = _operational_space(robot, data, q, v)
            worst_pin = max(worst_pin, rel_err(L0, L_ref), rel_err(mu_p, mu_ref))
    record_error(f"ur5 r={r}", "(13)-(20) residual", worst, 42)
    record_error(f"ur5 r={r}", "Lambda_0, mu_p vs Pinocchio", worst_pin, 42)
    assert worst < 1e-10 and worst_pin < 1e-12


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5])
def test_decoupled_control_gives_24_and_25_for_any_environment(r, rank_modules):
    """Eq. (21) on the generated C, substituted into the generated (17)-(20): thetadot' =
    Omega_m(B) thetadot'_u and f_c = Omega_f(A) f_c_u, for random N, A, B, Phi_e (every rank)."""
    _, module = rank_modules[r]
    rng = np.random.default_rng(600 + r)
    worst = 0.0
    for rank_e in range(7):
        for _ in range(6):
            q = _regular_configuration(rank_modules[r][0].robot, rng)
            v = rng.standard_normal(6)
            N, T = random_contact(rng, r)
            A, B = random_spd(rng, cond=1e2), random_spd(rng, cond=1e2)
            Phi_e, b_e = 0.1 * random_spsd(rng, rank_e), rng.standard_normal(6)
            Tdb, tdu, fcu = (rng.standard_normal(6) for _ in range(3))
            out = module["decoupled_control"](q=q, q_dot=v, N=N, T=T, T_dot_beta=Tdb, Phi_e=Phi_e,
                                              b_e=b_e, A=A, B=B, theta_dot_prime_u=tdu, f_c_u=fcu,
                                              tau_0=np.zeros(6))
            cd = module["contact_dynamics"](q=q, q_dot=v, f=out["f"], N=N, T=T, T_dot_beta=Tdb,
                                            Phi_e=Phi_e, b_e=b_e)
            proj = module["projections"](N=N, T=T, A=A, B=B)
            worst = max(worst, rel_err(cd["theta_dot_prime"], proj["Omega_m"] @ tdu),
                        rel_err(cd["f_c"], proj["Omega_f"] @ fcu),
                        rel_err(out["theta_dot_prime_cmd"], proj["Omega_m"] @ tdu),
                        rel_err(out["f_c_cmd"], proj["Omega_f"] @ fcu))
    record_error(f"ur5 r={r}", "decoupling (24), (25)", worst, 42)
    assert worst < 1e-10


def test_null_space_torque_does_not_move_the_frame(tasks, modules):
    """For the redundant Panda, tau_0 changes tau but not the frame's acceleration (Pinocchio
    ABA), and with a zero tau_0 nothing is added."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    robot = task.robot
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(9)
    for _ in range(20):
        q, v = PANDA_READY + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
        args = dict(q=q, q_dot=v, N=np.eye(6)[:, :2], T=np.eye(6)[:, 2:], T_dot_beta=np.zeros(6),
                    Phi_e=np.zeros((6, 6)), b_e=np.zeros(6), A=np.eye(6), B=np.eye(6),
                    theta_dot_prime_u=rng.standard_normal(6), f_c_u=rng.standard_normal(6))
        tau_a = module["decoupled_control"](**args, tau_0=np.zeros(7))["tau_unsaturated"]
        tau_b = module["decoupled_control"](
            **args, tau_0=10 * rng.standard_normal(7))["tau_unsaturated"]
        J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        accel = [J @ pin.aba(model, data, q, v, tau) for tau in (tau_a, tau_b)]
        assert np.linalg.norm(tau_b - tau_a) > 1e-3
        assert rel_err(accel[1], accel[0]) < 1e-10


def test_singular_arm_configuration_gives_status_singular(rank_modules):
    """UR5 with the wrist aligned (q5 = 0): J loses rank, Lambda_0 does not exist."""
    _, module = rank_modules[2]
    q = np.array([0.3, -1.0, 1.2, 0.4, 0.0, 0.7])
    N, T = random_contact(np.random.default_rng(0), 2)
    with pytest.raises(StatusError) as err:
        module["decoupled_control"](q=q, q_dot=np.zeros(6), N=N, T=T, T_dot_beta=np.zeros(6),
                                    Phi_e=np.zeros((6, 6)), b_e=np.zeros(6), A=np.eye(6),
                                    B=np.eye(6), theta_dot_prime_u=np.zeros(6), f_c_u=np.zeros(6),
                                    tau_0=np.zeros(6))
    assert err.value.status == -5


# --- the task files' own functions against Pinocchio and the paper's formulas ----------------


def _omega_f(N, A):
    """(5), 000: N (N^T A^-1 N)^-1 N^T A^-1 (numpy)."""
    AiN = np.linalg.solve(A, N)
    return N @ np.linalg.solve(N.T @ AiN, AiN.T)


def _omega_m(T, B):
    """(7), 000: T (T^T B^-1 T)^-1 T^T B^-1 (numpy)."""
    BiT = np.linalg.solve(B, T)
    return T @ np.linalg.solve(T.T @ BiT, BiT.T)


def _task_contact(task, q):
    """(N, T) of a task with a fixed geometry, from Pinocchio (N or T as the task gives it,
    the other its numpy null space)."""
    which, ref = _geometry_reference(task.contact, _frame(task.robot, q))
    return (ref, null_space(ref)) if which == "N" else (null_space(ref), ref)


@pytest.mark.parametrize("name", ["panda_plane", "ur5_cone_groove"])
def test_task_dynamics_equal_pinocchio(name, tasks, modules):
    """M, h, g, oMf, J, J_dot q_dot of the task's own generated ``dynamics`` against
    Pinocchio (crba, nonLinearEffects, frame placement and LWA Jacobians). Exact algebra in
    another operation order: 1e-12 relative (foundation: <= 6.4e-14 measured elsewhere)."""
    task, module = tasks[name], modules[name]
    robot = task.robot
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(20):
        q, v = _near_ready(rng, robot), rng.standard_normal(robot.nv)
        out = module["dynamics"](q=q, q_dot=v)
        ref = pinocchio_reference(robot, q, v, np.zeros(robot.nv))
        for key in ("M", "h", "g", "oMf", "J", "J_dot_q_dot"):
            worst = max(worst, rel_err(out[key].reshape(ref[key].shape), ref[key]))
    record_error(name, "dynamics vs Pinocchio", worst, 20)
    assert worst < 1e-12


def _kkt(M, h, J, Jdqd, N, Phi_e, b_e, Tdb, tau):
    """The contact model (13)-(16) of 000 as one numpy solve over Pinocchio's M, h, J, J_dot
    q_dot: M q_ddot + h = tau - J^T N alpha (f_c = N alpha is what the robot applies) and
    N^T thetadot' = 0 with thetadot' = J q_ddot + J_dot q_dot - a_e - T_dot_beta,
    a_e = Phi_e f_c + b_e. Returns (thetadot', f_c, cond(K))."""
    nv = M.shape[0]
    K = np.block([[M, J.T @ N], [N.T @ J, -N.T @ Phi_e @ N]])
    sol = np.linalg.solve(K, np.concatenate([tau - h, N.T @ (b_e + Tdb - Jdqd)]))
    q_ddot, alpha = sol[:nv], sol[nv:]
    f_c = N @ alpha
    return J @ q_ddot + Jdqd - Phi_e @ f_c - b_e - Tdb, f_c, float(np.linalg.cond(K))


@pytest.mark.parametrize("name", ["panda_plane", "ur5_cone_groove"])
def test_task_decoupled_control_gives_24_and_25_on_a_pinocchio_kkt_solve(name, tasks, modules):
    """The task's ``decoupled_control`` (21) at its own contact geometry (N, T from Pinocchio),
    random SPD A, B, SPSD Phi_e of every rank, random T_dot_beta, b_e, commands and tau_0:
    the KKT solve of the model over Pinocchio's M, h, J gives thetadot' = Omega_m(B)
    thetadot'_u (24) and f_c = Omega_f(A) f_c_u (25), Omega from (5), (7) in numpy. Bound
    1e-9 relative: the solve's error is ~eps cond(K) (cond(K) <= 1e7 is asserted, so 2e-9 at
    worst, 1e-10 typical); the tasks' regular configurations keep it there."""
    task, module = tasks[name], modules[name]
    robot = task.robot
    rng = np.random.default_rng(12)
    worst = worst_cond = 0.0
    for rank_e in range(7):
        for _ in range(3):
            q = (_near_ready(rng, robot) if robot.nq == 7
                 else _regular_configuration(robot, rng))
            v = rng.standard_normal(robot.nv)
            N, T = _task_contact(task, q)
            A, B = random_spd(rng, cond=1e2), random_spd(rng, cond=1e2)
            Phi_e, b_e = 0.1 * random_spsd(rng, rank_e), rng.standard_normal(6)
            Tdb, tdu, fcu = (rng.standard_normal(6) for _ in range(3))
            out = module["decoupled_control"](
                q=q, q_dot=v, N=N, T=T, T_dot_beta=Tdb, Phi_e=Phi_e, b_e=b_e, A=A, B=B,
                theta_dot_prime_u=tdu, f_c_u=fcu, tau_0=rng.standard_normal(robot.nv))
            ref = pinocchio_reference(robot, q, v, np.zeros(robot.nv))
            tdp, f_c, cond = _kkt(ref["M"], ref["h"], ref["J"], ref["J_dot_q_dot"], N, Phi_e,
                                  b_e, Tdb, out["tau_unsaturated"])
            worst_cond = max(worst_cond, cond)
            worst = max(worst, rel_err(tdp, _omega_m(T, B) @ tdu),
                        rel_err(f_c, _omega_f(N, A) @ fcu),
                        rel_err(out["theta_dot_prime_cmd"], _omega_m(T, B) @ tdu),
                        rel_err(out["f_c_cmd"], _omega_f(N, A) @ fcu))
    record_error(name, "decoupling (24), (25) vs Pinocchio KKT", worst, 21)
    assert worst_cond < 1e7
    assert worst < 1e-9


def test_task_force_loop_of_the_plane(tasks, modules):
    """panda_plane's Fig. 5 loop (r = 3) against numpy: alpha_meas =
    (N^T L^-1 N)^-1 N^T L^-1 f_meas, z+ = z + dt e, f_c_u = N (alpha_d + k_p e + k_i z+),
    power = theta^T f_meas, power_projected = theta^T N alpha_meas. Solves of cond <= 1e2
    Lambda_0o and cond(N) = 1: 1e-12 relative."""
    task, module = tasks["panda_plane"], modules["panda_plane"]
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(30):
        N, _ = _task_contact(task, _near_ready(rng, task.robot))
        L0o = random_spd(rng, cond=1e2)
        f, theta = rng.standard_normal(6), rng.standard_normal(6)
        alpha_d, z = rng.standard_normal(3), rng.standard_normal(3)
        # k_p inside the loop's region -1 < k_p < 1 - k_i dt / 2 (its stability condition)
        k_p, k_i, dt = rng.uniform(0.1, 0.9, 3), rng.uniform(1.0, 10.0, 3), np.array([1e-3])
        out = module["force_loop"](f_meas=f, theta=theta, N=N, Lambda_0o=L0o, alpha_d=alpha_d,
                                   z=z, k_p=k_p, k_i=k_i, dt=dt)
        LiN = np.linalg.solve(L0o, N)
        alpha = np.linalg.solve(N.T @ LiN, LiN.T @ f)
        e = alpha_d - alpha
        z_next = z + dt * e
        worst = max(worst, rel_err(out["alpha_meas"], alpha), rel_err(out["z_next"], z_next),
                    rel_err(out["f_c_u"], N @ (alpha_d + k_p * e + k_i * z_next)),
                    abs(out["power"].item() - theta @ f) / (np.linalg.norm(theta)
                                                           * np.linalg.norm(f)),
                    abs(out["power_projected"].item() - theta @ N @ alpha)
                    / (np.linalg.norm(theta) * np.linalg.norm(N @ alpha)))
    record_error("panda_plane", "force loop vs numpy", worst, 30)
    assert worst < 1e-12


def test_rod_complement_spans_the_reciprocal_complement(tasks, modules):
    """panda_rod's ``complement`` at the rod's N(q): N^T T = 0, T^T T = 1 and T T^T equals the
    projector onto numpy's SVD null space of N^T (orthonormal bases of one subspace). Exact
    algebra on cond(N) ~ 2 matrices: 1e-13."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(30):
        N, T_ref = _task_contact(task, _near_ready(rng, task.robot))
        T = module["complement"](N=N)["T"].reshape(6, 4)
        worst = max(worst, float(np.linalg.norm(N.T @ T)) / np.linalg.norm(N),
                    float(np.linalg.norm(T.T @ T - np.eye(4))),
                    float(np.linalg.norm(T @ T.T - T_ref @ T_ref.T)))
    record_error("panda_rod", "complement vs SVD null space", worst, 30)
    assert worst < 1e-13


def test_rod_projections_general_are_3_and_4(tasks, modules):
    """panda_rod's ``projections_general`` for the rod's N(q), T from numpy and complements
    N' = null(T^T) + N X, T' = null(N^T) + T Y (random X, Y): equal to N' (T^T N')^-1 T^T (3)
    and T' (N^T T')^-1 N^T (4) written in numpy. Solves of cond <= ~1e2: 1e-12 relative."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    rng = np.random.default_rng(15)
    worst = 0.0
    for _ in range(30):
        N, T = _task_contact(task, _near_ready(rng, task.robot))
        Np = null_space(N) + N @ rng.standard_normal((2, 4))
        Tp = null_space(T) + T @ rng.standard_normal((4, 2))
        g = module["projections_general"](N=N, T=T, N_prime=Np, T_prime=Tp)
        worst = max(worst, rel_err(g["Omega_f_bar_general"], Np @ np.linalg.solve(T.T @ Np, T.T)),
                    rel_err(g["Omega_m_bar_general"], Tp @ np.linalg.solve(N.T @ Tp, N.T)))
    record_error("panda_rod", "projections_general vs (3), (4)", worst, 30)
    assert worst < 1e-12


# --- Fig. 5 force loop ---------------------------------------------------------------------------


def test_force_loop_alpha_meas_is_the_same_for_every_generalized_inverse(tasks, modules):
    module = modules["panda_rod"]
    rng = np.random.default_rng(10)
    for _ in range(30):
        N, _ = random_contact(rng, 2)
        L0o = random_spd(rng, cond=1e2)
        f = rng.standard_normal(6)
        # the rod's contacts are unilateral: alpha_d >= 0 (a pull is refused)
        alpha_d, z = np.abs(rng.standard_normal(2)), rng.standard_normal(2)
        k_p, k_i, dt = np.array([0.2, 0.3]), np.array([5.0, 4.0]), np.array([1e-3])
        out = module["force_loop"](f_meas=f, theta=rng.standard_normal(6), N=N, Lambda_0o=L0o,
                                   alpha_d=alpha_d, z=z, k_p=k_p, k_i=k_i, dt=dt)
        Linv = np.linalg.inv(L0o)
        Omega_f = N @ np.linalg.solve(N.T @ Linv @ N, N.T @ Linv)
        W = random_spd(rng)
        for G in (np.linalg.pinv(N), np.linalg.solve(N.T @ W @ N, N.T @ W)):
            assert rel_err(out["alpha_meas"], G @ Omega_f @ f) < 1e-10
        e = alpha_d - out["alpha_meas"]
        assert rel_err(out["z_next"], z + dt * e) < 1e-14
        assert rel_err(out["f_c_u"], N @ (alpha_d + k_p * e + k_i * out["z_next"])) < 1e-12


# --- closed loop: the rod of Fig. 1 --------------------------------------------------------------


@pytest.fixture(scope="module")
def rod_runs(tasks, modules):
    task, module = tasks["panda_rod"], modules["panda_rod"]
    return {
        "fixed": rod_scenario(module, task, duration=1.5),
        "moving": rod_scenario(module, task, MOVING, duration=1.5),
    }


ROD_DT, ROD_KP, ROD_KD = 1e-3, 400.0, 40.0  # rod_scenario's sample time and pose PD
ROD_W, ROD_AMP, ROD_TURN = 2.0, 0.05, 0.3  # its desired slide (m) and turn (rad) at 2 rad/s
FORCE_KP, FORCE_KI = 0.2, 5.0  # its Fig. 5 loop gains


def _rod_plant(task, log, environment):
    """A fresh ContactPlant with the scenario's vertices and reference (the logged start)."""
    from hybridgen.runtime.scenarios.contact import vertices_of

    start = State(log["q"][0], log["v"][0], log["y"][0], log["y_dot"][0])
    return ContactPlant(task.robot.model, task.robot.frame, vertices_of(task), start, environment)


def _plant_errors(task, log, environment):
    """Measured on the plant's own state with Pinocchio (not the generated oMf): the pose
    error e = [p_d - p; phi], phi = log3(E), E = R_d R^T; its rate as the controller forms it,
    psi = v_d - theta_rel; the log-rate forcing n = phi' - psi_angular = Jlog3(E)(E^T w_d - w)
    - (w_d - w) (E^T E' = [E^T w_d - w]x, Pinocchio's Jlog3 is log3's right Jacobian); and the
    constraint term c = Omega_bar_m(B)(T_dot_beta - PD) by which the relative acceleration
    differs from the PD law a_d + k_v psi + k_p e when (24) holds (a_rel = PD + c), with
    B = Lambda_0^-1 = J M^-1 J^T, N(q) and T_dot_beta = -N (N^T N)^-1 Ndot^T theta_rel from
    Pinocchio (Ndot_i = [0; (w x R r_i) x n_i] for faces that translate)."""
    robot, spec = task.robot, task.contact
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    steps = len(log["t"])
    e, psi, n_log, c = (np.zeros((steps, 6)) for _ in range(4))
    for k in range(steps):
        q, v = log["q"][k], log["v"][k]
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[fid]
        R = oMf.rotation
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        v_e = environment.v_e(log["y_dot"][k]) if environment else np.zeros(6)
        theta = J @ v - v_e
        w = (J @ v)[3:]
        E = log["R_d"][k] @ R.T
        e[k] = np.concatenate([log["p_d"][k] - oMf.translation, pin.log3(E)])
        psi[k] = log["v_d"][k] - theta
        w_d = log["v_d"][k][3:]
        n_log[k, 3:] = pin.Jlog3(E) @ (E.T @ w_d - w) - (w_d - w)
        arms = [R @ p for p in spec.positions]
        N = np.column_stack([np.concatenate([nv, np.cross(a, nv)])
                             for a, nv in zip(arms, spec.normals, strict=True)])
        N_dot = np.column_stack([np.concatenate([np.zeros(3), np.cross(np.cross(w, a), nv)])
                                 for a, nv in zip(arms, spec.normals, strict=True)])
        T_dot_beta = -N @ np.linalg.solve(N.T @ N, N_dot.T @ theta)
        B = J @ np.linalg.solve(data.M, J.T)
        pd = log["a_d"][k] + ROD_KD * psi[k] + ROD_KP * e[k]
        c[k] = B @ N @ np.linalg.solve(N.T @ B @ N, N.T @ (T_dot_beta - pd))
    return e, psi, n_log, c


def _zoh_bound(jerk, feedforward_rate, c, n_log):
    """Bound on |e_k - e_pred_k| for one 3-vector part (position or orientation) of the pose
    error, e_pred the ZOH solution of e'' + k_v e' + k_p e = 0 from the measured (e_0, psi_0).
    Within sample k the true loop is e' = psi + n, psi' = -(k_p e_k + k_v psi_k) - c_k - delta(t),
    delta(t) = (a_rel(t) - a_rel(t_k)) - (a_d(t) - a_d(t_k)): the plant's acceleration drifts
    under the held torque at the rate j (``held_torque_jerk`` at the samples, x 1.25 for its
    change within a sample: j varies on the loop's 1/sqrt(k_p) = 50 ms, i.e. <= 2 % a sample,
    and O(sqrt(k_p) dt) = 2 % terms), the feed-forward at |a_d'| <= w^3 amplitude. So each sample
    adds dV <= dt |c| + J dt^2 / 2 to the rate and dE <= dt^2 |c| / 2 + J dt^3 / 6 + 1.25 dt |n|
    to the error (J = 1.25 j + |a_d'|), and |e_k - e_pred_k| <= G_e sup dE + G_v sup dV
    (``zoh_pd_gains``: the l1 gains of the sampled loop, 100 and 2.45 at these gains)."""
    G_e, G_v = zoh_pd_gains(ROD_KP, ROD_KD, ROD_DT)
    dt = ROD_DT
    J = 1.25 * float(np.linalg.norm(jerk, axis=1).max()) + feedforward_rate
    c_max = float(np.linalg.norm(c, axis=1).max())
    n_max = float(np.linalg.norm(n_log, axis=1).max())
    dE = dt * dt / 2 * c_max + J * dt ** 3 / 6 + 1.25 * dt * n_max
    dV = dt * c_max + J * dt * dt / 2
    return G_e * dE + G_v * dV


@pytest.mark.parametrize("label", ["fixed", "moving"])
def test_rod_pose_error_follows_the_zoh_solution_of_the_pd(label, rod_runs, tasks):
    """The rod starts at rest on its path while the path moves (psi_0 = v_d(0): 0.1 m/s,
    0.6 rad/s): the pose error measured on the plant (Pinocchio kinematics of its q) follows
    the exact ZOH solution of e'' + 40 e' + 400 e = 0 from the measured (e_0, psi_0), in both
    parts, within the bound derived in ``_zoh_bound`` from the plant's held-torque jerk, the
    constraint term and the log's curvature; the decay is the derived one, with the fixture
    moving as well (the error is relative to it)."""
    task, log = tasks["panda_rod"], rod_runs[label]
    environment = MOVING if label == "moving" else None
    e, psi, n_log, c = _plant_errors(task, log, environment)
    predicted = zoh_pd_response(e[0], psi[0], ROD_KP, ROD_KD, ROD_DT, len(e))
    jerk = held_torque_jerk(_rod_plant(task, log, environment), log, environment)
    for part, cols, amplitude in (("position", slice(0, 3), ROD_AMP),
                                  ("orientation", slice(3, 6), ROD_TURN)):
        gap = float(np.linalg.norm(e[:, cols] - predicted[:, cols], axis=1).max())
        bound = _zoh_bound(jerk[:, cols], ROD_W ** 3 * amplitude, c[:, cols], n_log[:, cols])
        peak = float(np.linalg.norm(predicted[:, cols], axis=1).max())
        record_error("panda_rod", f"{label} {part}: |e - e_zoh| / bound", gap / bound, len(e))
        record_error("panda_rod", f"{label} {part}: |e - e_zoh| / peak", gap / peak, len(e))
        assert gap <= bound, (part, gap, bound)
        # the prediction itself: peak |psi_0| / (sqrt(k_p) e) of the critically damped decay
        assert peak == pytest.approx(np.linalg.norm(psi[0, cols]) / (20.0 * np.e), rel=0.02)


@pytest.mark.parametrize("label", ["fixed", "moving"])
def test_rod_closed_loop_identities_hold_at_every_step(label, rod_runs, rod_gap_rates):
    """Every sample: (24), (25) on the plant's exact instantaneous dynamics (<= 1e-9 relative;
    measured <= 1.4e-11: Lambda_0's conditioning); the force loop's own identity on the plant,
    alpha = alpha_d + k_p (alpha_d - alpha_meas) + k_i z+ (f_c = Omega_f(A) f_c_u = f_c_u,
    N of full rank; 1e-9 relative); reciprocity, power_projected = sum_i alpha_meas_i n_i . v_i
    (theta^T N alpha_meas, with N_i^T theta the plant's gap rate of vertex i from Pinocchio;
    1e-9 of |theta| |N alpha_meas|); the plant keeps its contacts (gaps <= 1e-9 m)."""
    log = rod_runs[label]
    assert log["motion_residual"].max() <= 1e-9
    assert log["force_residual"].max() <= 1e-9
    alpha, alpha_d, alpha_meas = log["alpha"], log["alpha_d"], log["alpha_meas"]
    law = alpha_d + FORCE_KP * (alpha_d - alpha_meas) + FORCE_KI * log["z"]
    force_identity = float((np.linalg.norm(alpha - law, axis=1)
                            / np.linalg.norm(law, axis=1)).max())
    rates, scales = rod_gap_rates[label]
    reciprocity = float((np.abs(log["power_projected"] - np.einsum("ki,ki->k", rates, alpha_meas))
                         / np.maximum(scales, 1e-300)).max())
    drift = float(np.abs(rates).max())
    for name, value in (("(24)", log["motion_residual"].max()),
                        ("(25)", log["force_residual"].max()),
                        ("force loop identity", force_identity),
                        ("reciprocity identity", reciprocity),
                        ("max gap rate n_i . v_i (m/s)", drift)):
        record_error("panda_rod", f"closed loop {name} ({label})", float(value), len(log["t"]))
    assert force_identity <= 1e-9 and reciprocity <= 1e-9
    assert log["gap"].max() < 1e-9


def _gap_rates(task, log, environment):
    """Per sample, each vertex's gap rate on the plant, N_i^T theta_rel = n_i . (v + w x R r_i)
    (Pinocchio's frame velocity of the plant's q, v), and |theta_rel| |N alpha_meas|."""
    model, data, fid = task.robot.model, task.robot.model.createData(), task.robot.frame_id
    pairs = list(zip(task.contact.positions, task.contact.normals, strict=True))
    rates, scales = np.zeros((len(log["t"]), len(pairs))), np.zeros(len(log["t"]))
    for k in range(len(log["t"])):
        pin.forwardKinematics(model, data, log["q"][k], log["v"][k])
        pin.updateFramePlacements(model, data)
        R = data.oMf[fid].rotation
        v_e = environment.v_e(log["y_dot"][k]) if environment else np.zeros(6)
        theta = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector - v_e
        rates[k] = [n @ (theta[:3] + np.cross(theta[3:], R @ p)) for p, n in pairs]
        N = np.column_stack([np.concatenate([n, np.cross(R @ p, n)]) for p, n in pairs])
        scales[k] = np.linalg.norm(theta) * np.linalg.norm(N @ log["alpha_meas"][k])
    return rates, scales


@pytest.fixture(scope="module")
def rod_gap_rates(rod_runs, tasks):
    return {label: _gap_rates(tasks["panda_rod"], log, MOVING if label == "moving" else None)
            for label, log in rod_runs.items()}


def _force_loop_prediction(alpha_d):
    """The Fig. 5 loop closed on an ideal one-sample-late sensor (alpha_meas_k = alpha_{k-1},
    alpha_meas_0 = alpha_d_0, z_0 = 0): alpha_k = alpha_d + k_p e + k_i z+, e = alpha_d -
    alpha_meas, z+ = z + dt e, as the controller applies it with f_c = Omega_f(A) f_c_u."""
    alpha = np.zeros_like(alpha_d)
    z = np.zeros(alpha_d.shape[1])
    meas = alpha_d[0]
    for k in range(len(alpha_d)):
        err = alpha_d[k] - meas
        z = z + ROD_DT * err
        alpha[k] = alpha_d[k] + FORCE_KP * err + FORCE_KI * z
        meas = alpha[k]
    return alpha


def _force_loop_gain(steps=5000):
    """l1 gain from a per-sample sensor deviation delta_k (alpha_meas_k = alpha_{k-1} +
    delta_k) to alpha_k: the impulse response of the linear loop above."""
    gain, z, prev, delta = 0.0, 0.0, 0.0, 1.0
    for _ in range(steps):
        meas = prev + delta
        z -= ROD_DT * meas
        prev = -FORCE_KP * meas + FORCE_KI * z
        gain += abs(prev)
        delta = 0.0
    return gain


@pytest.mark.parametrize("label", ["fixed", "moving"])
def test_rod_contact_forces_follow_the_force_loop_prediction(label, rod_runs, tasks):
    """The plant's contact forces alpha equal the prediction of the Fig. 5 loop on a
    one-sample-late sensor, within G delta: delta_k = the plant sensor's deviation from the
    last force, alpha_meas_k - alpha_{k-1}, with alpha_meas_k = (N^T L^-1 N)^-1 N^T L^-1 f_meas_k
    from the plant's reading f_meas = f_c + Lambda_0o thetadot (numpy, N(q_k) and
    L = Lambda_0o(R_k) from Pinocchio: the object's inertia term and N's change over a sample),
    G its l1 gain through the loop (``_force_loop_gain``, 1.07)."""
    task, log = tasks["panda_rod"], rod_runs[label]
    from hybridgen.runtime.simulation import object_inertia

    payload = task.robot.payload.spatial_inertia()
    model, data, fid = task.robot.model, task.robot.model.createData(), task.robot.frame_id
    alpha = log["alpha"]
    delta = 0.0
    for k in range(1, len(log["t"])):
        pin.framesForwardKinematics(model, data, log["q"][k])
        R = data.oMf[fid].rotation
        N = np.column_stack([np.concatenate([n, np.cross(R @ p, n)])
                             for p, n in zip(task.contact.positions, task.contact.normals,
                                             strict=True)])
        LiN = np.linalg.solve(object_inertia(payload, R), N)
        meas = np.linalg.solve(N.T @ LiN, LiN.T @ log["f_meas"][k])
        delta = max(delta, float(np.linalg.norm(meas - alpha[k - 1])))
    predicted = _force_loop_prediction(log["alpha_d"])
    gap = float(np.linalg.norm(alpha - predicted, axis=1).max())
    bound = _force_loop_gain() * delta
    record_error("panda_rod", f"{label} forces: |alpha - alpha_pred| / bound", gap / bound,
                 len(alpha))
    assert gap <= bound, (gap, bound)


def test_reciprocity_power_is_zero_while_contact_holds(rod_runs, rod_gap_rates):
    """Figs. 6-7: theta^T Omega_f(Lambda_0o) f_meas = sum_i alpha_meas_i N_i^T theta (the
    identity above) is nothing but the plant's constraint drift: at most max |N_i^T theta| (the
    gap rates under Baumgarte stabilisation, measured on the plant: <= 1e-9 m/s) times
    |alpha_meas|_1, while theta^T f_meas carries the object's inertial power (> 1e-3 W); with a
    moving environment the end-effector velocity (not the relative one) gives a non-zero
    projected power (docs/errata.md)."""
    for label, log in rod_runs.items():
        rates, _ = rod_gap_rates[label]
        drift_power = np.abs(rates).max(axis=1) * np.abs(log["alpha_meas"]).sum(axis=1)
        assert (np.abs(log["power_projected"]) <= drift_power * (1 + 1e-9) + 1e-15).all(), label
        assert np.abs(log["power"]).max() > 1e-3
    moving = rod_runs["moving"]
    assert np.abs(moving["power_end_effector"]).max() > 1e3 * np.abs(
        moving["power_projected"]).max()


def test_reciprocity_power_jumps_when_a_contact_breaks(tasks, modules, rod_runs):
    """The second face is withdrawn at 1 s. Before, the run is the fixed-face run (identical
    plant states and torques: every prediction above holds); the projected power leaves the
    constraint drift within a few samples, the monitor trips and the force commands are
    dropped. Predicted after the trip: with f_c_cmd = 0 the controller commands
    thetadot' + T_dot_beta, which satisfies the remaining face's constraint exactly
    (N^T T_dot_beta = -Ndot^T theta), so the plant's force on face 1 is zero up to its KKT
    solve's rounding (bound 1e-10 of the 13 N forces: eps cond(K) for cond(K) up to 4e5); the
    rod keeps moving along n_2, where the face was (N_2^T theta > 0 at every sample)."""
    task = tasks["panda_rod"]
    log = rod_scenario(modules["panda_rod"], task, duration=1.5, release_time=1.0)
    fixed = rod_runs["fixed"]
    t, power = log["t"], np.abs(log["power_projected"])
    before = t < 1.0
    assert np.array_equal(log["q"][before], fixed["q"][before])
    assert np.array_equal(log["tau"][before], fixed["tau"][before])
    assert not log["contact_lost"][before].any()  # (its power: the fixed run's drift, above)
    k_trip = int(np.argmax(log["contact_lost"]))
    assert 1.0 <= t[k_trip] < 1.02  # the RK4 step ending at 1 s already sees the face gone
    assert power[(t >= 1.0) & (t < 1.02)].max() > 1e-3
    after = slice(k_trip + 1, None)
    face1 = float(np.abs(log["alpha"][after, 0]).max())
    record_error("panda_rod", "after the break: |alpha_1| (N)", face1, len(t) - k_trip - 1)
    assert face1 <= 1e-10 * float(np.abs(log["alpha_d"]).max())
    assert (log["alpha"][after, 1] == 0.0).all()
    rates, _ = _gap_rates(task, log, None)
    leaving = rates[after, 1]
    assert leaving.min() > 0.0  # along n_2, into the space the face left
    assert np.abs(log["separation"][t > 1.1]).max() > 1e-4  # the rod left the second face


def test_rod_decoupling_fails_without_filtering(tasks, modules):
    """A target 2 mm inside the first face, filters with A = B = 1: the filtered controller
    still gives (24), (25) (<= 1e-9); applying (21) to the unfiltered commands lets the
    motion controller push on the face (f_c leaves Omega_f(A) f_c_u) and the motion follow
    Omega_m(Lambda_rel^-1), not Omega_m(B) (Eq. 22)."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    offset = tuple(-0.002 * task.contact.normals[0])
    good = rod_scenario(module, task, duration=0.3, target_offset=offset, unit_metrics=True)
    bad = rod_scenario(module, task, duration=0.3, filtered=False, target_offset=offset,
                       unit_metrics=True)
    assert good["force_residual"].max() <= 1e-9 and good["motion_residual"].max() <= 1e-9
    assert bad["force_residual"].max() > 1e-2
    assert bad["motion_residual"].max() > 1e-2
    record_error("panda_rod", "unfiltered: (25) residual", float(bad["force_residual"].max()),
                 len(bad["t"]))


def test_rod_decoupling_fails_with_a_wrong_lambda(tasks, modules, tmp_path):
    """The controller derived without the rod (0.4 kg) commands the wrong forces."""
    task = tasks["panda_rod"]
    from hybridgen.derive.models import example_robot_urdf

    bare = load_urdf(example_robot_urdf("panda"), task.robot.frame, PANDA_FINGERS)
    wrong = dataclasses.replace(task, name="panda_rod_bare", robot=bare,
                                functions=("contact", "contact_dynamics", "decoupled_control",
                                           "force_loop"))
    module = load(generate(wrong, tmp_path / wrong.name))
    log = rod_scenario(modules["panda_rod"], task, duration=0.3, controller_module=module)
    assert log["force_residual"].max() > 1e-3
    assert log["motion_residual"].max() > 1e-3


# --- preconditions checked in the generated code (issue 13, docs/safety.md) ------------------


def _cosines(X, Y):
    """max_ij |X_i^T Y_j| / (|X_i| |Y_j|), numpy."""
    return float((np.abs(X.T @ Y) / np.outer(np.linalg.norm(X, axis=0),
                                             np.linalg.norm(Y, axis=0))).max())


def _rod_inputs(fn, rng, N, T):
    """Valid inputs of a panda_rod function that takes N and T (A, B, Lambda SPD; Phi_e PSD)."""
    values = {}
    for p in fn.inputs:
        if p.name in ("A", "B"):
            values[p.name] = random_spd(rng, cond=10.0)
        elif p.name == "Phi_e":
            values[p.name] = random_spsd(rng, 3)
        elif p.name == "N_prime":
            values[p.name] = null_space(N) + N @ rng.standard_normal((2, 4))
        elif p.name == "T_prime":
            values[p.name] = null_space(T) + T @ rng.standard_normal((4, 2))
        else:
            values[p.name] = rng.uniform(-1.0, 1.0, p.shape)
    values["q"] = PANDA_READY + 0.3 * rng.standard_normal(7) if "q" in values else None
    return {k: v for k, v in {**values, "N": N, "T": T}.items() if v is not None}


@pytest.mark.parametrize("fn_name", ["projections", "projections_general", "contact_dynamics",
                                     "decoupled_control"])
def test_non_orthogonal_N_and_T_are_refused(fn_name, modules):
    """N^T T = 0 (000 (3)) as the ``orthogonality`` condition: ORTHOGONALITY_TOLERANCE less the
    largest cosine between a column of N and one of T. On random contacts (random_contact,
    cond <= 30) with T tilted towards N by a cosine c log-uniform in [1e-12, 1e-6], the output
    equals numpy's value to 1e-15 where accepted, and the call is refused (INVALID_INPUT,
    outputs zero) exactly where c > 1e-9. Without the check, random non-orthogonal N, T gave
    max |Omega_f + Omega_f_bar - 1| = 1.19 at status 0 (the issue: 2.03)."""
    fn = modules["panda_rod"][fn_name]
    rng = np.random.default_rng(1300)
    refused = accepted = 0
    for _ in range(40):
        N, T = random_contact(rng, 2)
        c = 10.0 ** rng.uniform(-12, -6)
        T = T.copy()
        j, i = rng.integers(4), rng.integers(2)
        n = N[:, i] / np.linalg.norm(N[:, i])
        T[:, j] += c * np.linalg.norm(T[:, j]) * n  # cosine ~ c with N_i
        expected = ORTHOGONALITY_TOLERANCE - _cosines(N, T)
        if orthogonality_accepted(fn, _rod_inputs(fn, rng, N, T), expected):
            accepted += 1
        else:
            refused += 1
    assert refused >= 10 and accepted >= 10, (refused, accepted)


def test_singular_T_transpose_N_prime_is_refused(modules):
    """projections_general's pivot_ratio (Householder QR of T^T N' and N^T T'): equal to
    numpy's min_k R_kk^2 / max_j |X_j|^2 (1e-9 relative) on random complements; N' with a
    column in range N (T^T N' singular) is SINGULAR, where the former CasADi solve returned
    entries of 1.5e16 with status 0 (the issue: ~6e15)."""
    fn = modules["panda_rod"]["projections_general"]
    rng = np.random.default_rng(1301)

    def ratio(X):
        R = np.linalg.qr(X, mode="r")
        return float((np.diag(R) ** 2).min() / (np.linalg.norm(X, axis=0) ** 2).max())

    for _ in range(20):
        N, T = random_contact(rng, 2)
        values = _rod_inputs(fn, rng, N, T)
        out = fn(**values)
        expected = min(ratio(T.T @ values["N_prime"]), ratio(N.T @ values["T_prime"]))
        assert rel_err(out["pivot_ratio"], np.array([expected])) < 1e-9
        Np = values["N_prime"].copy()
        Np[:, 0] = N @ rng.standard_normal(2) + 1e-15 * rng.standard_normal(6)
        with pytest.raises(StatusError) as err:
            fn(**{**values, "N_prime": Np})
        assert err.value.status == -5


def _edge_along_normal(task) -> np.ndarray:
    """A UR5 configuration at which ur5_edge's edge (R e_x, its two vertices' offset) lies
    along the common normal n: Gauss-Newton on r = (R e_x) x n from the reference
    configuration + 0.3 rad, dr = skew(n) skew(R e_x) J_w dq (J_w: the angular rows of the LWA
    Jacobian)."""
    model, data, fid = task.robot.model, task.robot.model.createData(), task.robot.frame_id
    n = task.contact.normals[0]
    q = reference_configuration(model, fid) + 0.3  # there R e_x is normal to n: a stationary r
    for _ in range(30):
        pin.framesForwardKinematics(model, data, q)
        u = data.oMf[fid].rotation[:, 0]
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        q = q - np.linalg.lstsq(pin.skew(n) @ pin.skew(u) @ J[3:], np.cross(u, n),
                                rcond=None)[0]
    pin.framesForwardKinematics(model, data, q)
    assert np.linalg.norm(np.cross(data.oMf[fid].rotation[:, 0], n)) < 1e-14
    return q


def test_contact_pivot_refuses_coinciding_lines_of_action(tasks, modules):
    """``contact``'s pivot_ratio, the Cholesky ratio of N^T N: equal to numpy's
    min_k L_kk^2 / max_j (N^T N)_jj (1e-9 relative) at random poses of every contact task;
    ur5_edge's two vertices share their normal, so where the edge lies along it their lines
    of action coincide, N has two equal columns and the call is SINGULAR (T_dot_beta would
    divide by the clamped pivot); 1e-3 rad away (joint 4) it is NEAR_SINGULAR, 0.1 rad away OK."""
    rng = np.random.default_rng(1302)
    for name in ("panda_rod", "panda_plane", "ur5_cone_groove", "ur5_edge", "panda_push"):
        task, module = tasks[name], modules[name]
        for _ in range(10):
            q = random_configuration(task.robot, rng)
            out = module["contact"](q=q, q_dot=rng.standard_normal(task.robot.nv),
                                    v_e=np.zeros(6))
            N = out["N"].reshape(6, -1)
            L = np.linalg.cholesky(N.T @ N)
            expected = (np.diag(L) ** 2).min() / np.diag(N.T @ N).max()
            assert abs(out["pivot_ratio"].item() - expected) <= 1e-9 * expected, name
    task, module = tasks["ur5_edge"], modules["ur5_edge"]
    q = _edge_along_normal(task)
    with pytest.raises(StatusError) as err:
        module["contact"](q=q, q_dot=np.ones(6), v_e=np.zeros(6))
    assert err.value.status == -5
    for step, status in ((1e-3, 2), (0.1, 0)):  # NEAR_SINGULAR, then OK
        ratio = module["contact"](q=q + step * np.eye(6)[3], q_dot=np.ones(6),
                                  v_e=np.zeros(6))["pivot_ratio"].item()
        assert module["contact"].last_status == status, (step, ratio)


def test_force_loop_gain_region_is_the_proofs(modules):
    """force_loop's ``stability`` condition against the sampled loop's Schur conditions
    derived in derive/proofs/force_loop_000.py (and the loop matrix's spectral radius, numpy):
    at 200 random (dt log-uniform in [1e-4, 1e-2] s, k_i dt in [0, 3.9]) each boundary
    k_p = -1 and k_p = 1 - k_i dt / 2 is crossed by +-1e-9: just inside is accepted and the
    spectral radius < 1, just outside refused (INVALID_INPUT) and the radius > 1; k_i < 0 is
    refused (nonnegative); k_i = 0 with |k_p| < 1 (the proportional loop) is accepted. The
    former code accepted k_p = -2, k_i = -5 with status 0."""
    import sympy as sp

    from hybridgen.derive.proofs.force_loop_000 import dt as dt_s
    from hybridgen.derive.proofs.force_loop_000 import k_i as ki_s
    from hybridgen.derive.proofs.force_loop_000 import k_p as kp_s
    from hybridgen.derive.proofs.force_loop_000 import pi_force_loop

    A, poly, conditions = pi_force_loop()
    z = sp.Symbol("z")
    assert sp.expand(poly - (z**2 + (kp_s + ki_s * dt_s - 1) * z - kp_s)) == 0
    schur = sp.lambdify((kp_s, ki_s, dt_s), conditions)
    loop = sp.lambdify((kp_s, ki_s, dt_s), A)
    fn = modules["panda_rod"]["force_loop"]
    rng = np.random.default_rng(1303)
    N, _ = random_contact(rng, 2)
    base = {"f_meas": rng.standard_normal(6), "theta": rng.standard_normal(6), "N": N,
            "Lambda_0o": random_spd(rng, cond=10.0), "alpha_d": np.array([10.0, 8.0]),
            "z": np.zeros(2)}
    for _ in range(200):
        dt = 10.0 ** rng.uniform(-4, -2)
        k_i = rng.uniform(0.0, 3.9) / dt  # k_i dt < 4, else the region is empty
        for edge, inward in ((-1.0, 1.0), (1.0 - k_i * dt / 2, -1.0)):
            for side in (1.0, -1.0):  # inside, outside
                k_p = edge + side * inward * 1e-9 * max(1.0, abs(edge))
                stable = all(c > 0 for c in schur(k_p, k_i, dt))
                radius = np.abs(np.linalg.eigvals(np.array(loop(k_p, k_i, dt), float))).max()
                assert stable == (side > 0) == (radius < 1), (k_p, k_i, dt, radius)
                status, _ = status_call(fn, {**base, "k_p": np.array([0.2, k_p]),
                                             "k_i": np.array([5.0, k_i]), "dt": np.array([dt])})
                assert status == (0 if stable else -6), (k_p, k_i, dt, status)
    for k_p, k_i, expected in ((-2.0, -5.0, -6), (0.2, -1e-3, -6), (0.99, 0.0, 0),
                               (-0.99, 0.0, 0), (1.0, 0.0, -6)):
        assert status_call(fn, {**base, "k_p": np.full(2, k_p), "k_i": np.full(2, k_i),
                                "dt": np.array([1e-3])})[0] == expected, (k_p, k_i)


def test_unilateral_contact_refuses_a_pulling_reference(tasks, modules):
    """panda_rod's vertices are unilateral (the default for vertex contacts): force_loop's
    alpha_d must be >= 0, -1e-9 N on either contact is refused (INVALID_INPUT, naming alpha_d),
    0 is accepted; panda_plane's normals are bilateral (the default for normals), so a
    negative alpha_d passes there."""
    assert tasks["panda_rod"].contact.unilateral and not tasks["panda_plane"].contact.unilateral
    rng = np.random.default_rng(1304)
    for name, r in (("panda_rod", 2), ("panda_plane", 3)):
        fn = modules[name]["force_loop"]
        N, _ = random_contact(rng, r)
        base = {"f_meas": rng.standard_normal(6), "theta": rng.standard_normal(6), "N": N,
                "Lambda_0o": random_spd(rng, cond=10.0), "z": np.zeros(r),
                "k_p": np.full(r, 0.2), "k_i": np.full(r, 5.0), "dt": np.array([1e-3])}
        for i in range(r):
            alpha_d = np.full(r, 8.0)
            alpha_d[i] = -1e-9
            if name == "panda_rod":
                with pytest.raises(InputError, match="input 'alpha_d' must be nonnegative"):
                    fn(**base, alpha_d=alpha_d)
            else:
                fn(**base, alpha_d=alpha_d)
                assert fn.last_status == 0
            alpha_d[i] = 0.0
            fn(**base, alpha_d=alpha_d)
            assert fn.last_status == 0


@pytest.mark.parametrize("fn_name", ["contact_dynamics", "decoupled_control"])
def test_environment_inverse_inertia_must_be_psd(fn_name, modules):
    """Phi_e is checked ``psd``: rank-3 PSD matrices are accepted, the same with one eigenvalue
    set to -1e-6 of the largest refused (INVALID_INPUT naming Phi_e); the former check
    (symmetric only) accepted Phi_e = -5e-4 I with status 0."""
    fn = modules["panda_rod"][fn_name]
    rng = np.random.default_rng(1305)
    for _ in range(10):
        N, T = random_contact(rng, 2)
        values = _rod_inputs(fn, rng, N, T)
        Phi = values["Phi_e"]
        assert status_call(fn, values)[0] in (0, 2, 3)
        w, V = np.linalg.eigh(Phi)
        w[0] = -1e-6 * w[-1]
        with pytest.raises(InputError, match="input 'Phi_e'"):
            fn(**{**values, "Phi_e": (V * w) @ V.T})
        assert fn.last_status == -6
