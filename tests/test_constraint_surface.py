"""Paper 001 (single manipulator) on the generated C: the surface functions against sympy,
u from the measured pose, the constrained dynamics (15) and Theorem 3's identities (19), (23)
against the Pinocchio surface plant, and the closed-loop examples against Theorems 1-2."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import generate
from hybridgen.derive.surfaces import parse_surface
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.scenarios.surfaces import (
    cole_scenario,
    figure8_trajectory,
    numeric_surface,
    peg_trajectory,
    sphere_trajectory,
)
from hybridgen.runtime.simulation import State, SurfacePlant

from conftest import q_reference, record_error
from reference import rel_err, zoh_pd_response

ROOT = Path(__file__).resolve().parents[1]
UR5_SPHERE_Q = q_reference("ur5_sphere")
UR5_PLANE_Q = q_reference("ur5_figure8")
PLANE_U = np.array([0.396548, 0.251272, 1.570796, -0.2, 2.741593])
JACO_SPHERE_Q = np.array([1.0, 0.0, 3.0, 1.5, 0.8775825618903728, 0.479425538604203, 2.5,
                          0.955336489125606, 0.29552020666133955])
EXAMPLES = {  # task, reference q, a point inside the domain to sample around
    "cartesian3_peg": (np.zeros(3), np.array([0.2])),
    "ur5_sphere": (UR5_SPHERE_Q, np.zeros(3)),
    "ur5_figure8": (UR5_PLANE_Q, PLANE_U),
    "jaco_sphere": (JACO_SPHERE_Q, np.zeros(3)),  # continuous joints: q of 9, (cos, sin)
}
TASKS = tuple(EXAMPLES)  # the tasks and modules fixtures' (conftest)


def _states(task, rng, count, spread=0.1):
    """Random states on the surface: u near the reference, random rates, q placed by
    Newton on Pinocchio's kinematics, q_dot consistent with ud."""
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    q_ref, u_ref = EXAMPLES[task.name]
    out = []
    for _ in range(count):
        u = u_ref + spread * rng.standard_normal(task.surface.r)
        ud = rng.standard_normal(task.surface.r)
        q = plant.place(u, q_ref)
        _, J_A, _, _ = plant.kinematics(q, np.zeros(task.robot.nv))
        q_dot = np.linalg.solve(J_A, plant.J_r(u) @ ud)
        out.append(State(q, q_dot, u, ud))
    return plant, out


def _lam(module, s: State, mu: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
    """lambda in the controller's basis B (the generated ``surface``): B^+ mu, with mu the
    plant's multiplier (the plant's own B is the SVD null space of J_r^T); asserts mu lies in
    range(B), i.e. the generated B spans null(J_r^T), to 1e-10 relative (KKT solve). ``u``:
    where to take B (default the plant's u; the controller's own measured u where B depends on
    it discontinuously, see the Householder test)."""
    B = module["surface"](u=s.y if u is None else u, u_dot=s.y_dot)["B"].reshape(len(mu), -1)
    lam = np.linalg.lstsq(B, mu, rcond=None)[0]
    assert rel_err(B @ lam, mu) < 1e-10
    return lam


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_surface_function_matches_the_task_phi(name, tasks, modules):
    """The generated ``surface`` against references built from the task file's phi strings
    (sympy in the plant-side ``numeric_surface``, nothing of derive/surfaces.py): phi and J_r
    to 1e-13 relative (the same expressions, other operation order); J_r also against central
    differences of phi, and J_r' u' against central differences of J_r (step 1e-6: truncation
    1e-12 x the third derivative, roundoff 1e-16 / 1e-6 = 1e-10 relative; bound 1e-7);
    J_r^T B = 0 and unit columns to 1e-12 (exact algebra); B = the task's normals normalised
    (1e-13) where the task gives them."""
    task, module = tasks[name], modules[name]
    spec = task.surface
    ref = numeric_surface(spec)
    rng = np.random.default_rng(1)
    worst = 0.0
    eps = 1e-6
    for _ in range(50):
        u = EXAMPLES[name][1] + 0.1 * rng.standard_normal(spec.r)
        ud = rng.standard_normal(spec.r)
        out = module["surface"](u=u, u_dot=ud)
        Jr = out["J_r"].reshape(spec.m, spec.r)
        B = out["B"].reshape(spec.m, spec.m - spec.r)
        Jr_fd = np.column_stack([(ref.phi(u + eps * e) - ref.phi(u - eps * e)) / (2 * eps)
                                 for e in np.eye(spec.r)])
        Jr_dot = (ref.J_r(u + eps * ud) - ref.J_r(u - eps * ud)) / (2 * eps)
        worst = max(worst, rel_err(out["phi"], ref.phi(u)), rel_err(Jr, ref.J_r(u)))
        assert rel_err(Jr, Jr_fd) < 1e-7
        assert rel_err(out["J_r_dot_u_dot"], Jr_dot @ ud) < 1e-7
        assert np.abs(ref.J_r(u).T @ B).max() < 1e-12
        assert np.allclose(np.linalg.norm(B, axis=0), 1.0, rtol=0, atol=1e-12)
        if ref.B is not None:  # the task gives its normals (all but the peg)
            assert rel_err(B, ref.B(u)) < 1e-13
    record_error(name, "phi, J_r vs the task's phi (sympy)", worst, 50)
    assert worst < 1e-13


def test_peg_B_is_the_papers_example_1():
    """Example 1 gives no normals: B = [e_x e_y] (sympy's null space of J_r^T = e_z^T)."""
    module = load(ROOT / "generated" / "cartesian3_peg")
    B = module["surface"](u=np.array([0.2]), u_dot=np.array([0.1]))["B"].reshape(3, 2)
    assert np.array_equal(B, np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_surface_coordinates_from_the_measured_pose(name, tasks, modules):
    task, module = tasks[name], modules[name]
    _, states = _states(task, np.random.default_rng(2), 30)
    worst = 0.0
    for s in states:
        out = module["surface_coordinates"](q=s.q, q_dot=s.v)
        worst = max(worst, rel_err(out["u"], s.y), rel_err(out["u_dot"], s.y_dot))
        assert out["residual"].item() < 1e-10
    record_error(name, "u, u_dot from q, q_dot", worst, 30)
    assert worst < 1e-10


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_surface_dynamics_15_matches_the_plant(name, tasks, modules):
    """(13)-(15) solved for (u'', lambda) equal the Pinocchio plant's constrained dynamics."""
    task, module = tasks[name], modules[name]
    plant, states = _states(task, np.random.default_rng(3), 30)
    rng = np.random.default_rng(4)
    worst = 0.0
    for s in states:
        tau = 20 * rng.standard_normal(task.robot.nv)
        out = module["surface_dynamics"](q=s.q, q_dot=s.v, u=s.y, u_dot=s.y_dot, tau=tau)
        dyn = plant.solve(s, tau, stabilize=False)
        worst = max(worst, rel_err(out["u_ddot"], dyn.u_ddot),
                    rel_err(out["lambda"], _lam(module, s, dyn.mu)))
    record_error(name, "(15) u_ddot, lambda vs plant", worst, 30)
    assert worst < 1e-9


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_theorem_3_identities_19_and_23_on_the_plant(name, tasks, modules):
    """tau of (24) applied to the plant gives u'' = u_d'' + k_v e_r' + k_p e_r (19) and
    lambda = lambda_d + k_f z+ (so that e_f + k_f int e_f = 0, 23) at every random state, with
    random desired values and gains."""
    task, module = tasks[name], modules[name]
    plant, states = _states(task, np.random.default_rng(5), 30)
    rng = np.random.default_rng(6)
    r, k = task.surface.r, task.surface.m - task.surface.r
    worst = 0.0
    for s in states:
        u_d, u_dot_d, u_ddot_d = (s.y + 0.05 * rng.standard_normal(r), rng.standard_normal(r),
                            rng.standard_normal(r))
        lambda_d, z = rng.standard_normal(k), rng.standard_normal(k)
        lambda_d = np.where(task.surface.unilateral, np.abs(lambda_d), lambda_d)  # presses
        gains = {"k_p": rng.uniform(10, 200, 1), "k_v": rng.uniform(5, 30, 1),
                 "k_f": rng.uniform(1, 10, 1)}
        f_meas = 10 * rng.standard_normal(6 if task.surface.space == "pose" else 3)
        out = module["cole_control"](q=s.q, q_dot=s.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                                     lambda_d=lambda_d, f_meas=f_meas, z=z, dt=np.array([1e-3]),
                                     **gains)
        dyn = plant.solve(s, out["tau_unsaturated"], stabilize=False)
        commanded = u_ddot_d + gains["k_v"] * (u_dot_d - s.y_dot) + gains["k_p"] * (u_d - s.y)
        worst = max(worst, rel_err(dyn.u_ddot, commanded),
                    rel_err(_lam(module, s, dyn.mu), lambda_d + gains["k_f"] * out["z_next"]))
        # lambda from the measured wrench: B^+ P^T f_meas (the generalized force dual to X)
        _, _, _, P_T = plant.kinematics(s.q, s.v)
        B = module["surface"](u=s.y, u_dot=s.y_dot)["B"].reshape(len(P_T), -1)
        assert rel_err(out["lambda"], np.linalg.lstsq(B, P_T @ f_meas, rcond=None)[0]) < 1e-9
    record_error(name, "Theorem 3: (19), (23) on plant", worst, 30)
    assert worst < 1e-9


def test_singular_arm_configuration_gives_status_singular(modules):
    """UR5 with the wrist aligned (q5 = 0): J is singular, H = J^-1 J_r does not exist."""
    q = np.array([0.0, -1.2, 1.5, -0.3, 0.0, 0.0])
    with pytest.raises(StatusError) as err:
        modules["ur5_sphere"]["cole_control"](
            q=q, q_dot=np.zeros(6), u_d=np.zeros(3), u_dot_d=np.zeros(3), u_ddot_d=np.zeros(3),
            lambda_d=np.zeros(3), f_meas=np.zeros(6), z=np.zeros(3), k_p=np.array([1.0]),
            k_v=np.array([1.0]), k_f=np.array([1.0]), dt=np.array([1e-3]))
    assert err.value.status == -5


# --- the paper's three examples in closed loop ---------------------------------------------

K_P, K_V, K_F = 100.0, 20.0, 5.0
RUNS = {
    "cartesian3_peg": (peg_trajectory, np.array([0.02]), np.array([0.1, -0.1])),
    "ur5_sphere": (sphere_trajectory, np.array([0.05, -0.05, 0.05]), np.array([0.1, 0.05, -0.2])),
    "ur5_figure8": (figure8_trajectory(PLANE_U), np.array([0.01, -0.01, 0.02, 0.02, -0.02]),
                    np.array([-0.2])),
}


@pytest.fixture(scope="module")
def runs(tasks, modules):
    return {name: cole_scenario(modules[name], tasks[name], traj, EXAMPLES[name][0], offset, z0,
                                K_P, K_V, K_F, duration=1.5)
            for name, (traj, offset, z0) in RUNS.items()}


@pytest.mark.parametrize("name", list(RUNS))
def test_examples_decay_as_theorems_1_and_2_predict(name, runs):
    """e_r (from the plant's u, u') against the zero-order-hold response of (19) and the
    plant's e_f against the exact discrete response e_f,k = e_f,0 (1 - k_f dt)^k of (23) with
    z+ = z + dt e_f. The sensor reads the previous sample's wrench: e_f,k = (1 - k_f dt)
    e_f,k-1 - k_f dt s_k + d_k with s_k the sensor gap (nonzero where B turns: the sphere) and
    d_k the per-sample identity error, so the deviation is at most max|s| + max|d| / (k_f dt).
    The position deviation, relative to the initial error and rate (|e| + |e'| / 10 s), is
    below 1 %: (19) holds at the sampling instants, the plant's u'' drifts within a sample."""
    log, dt = runs[name], 1e-3
    t, e_r, e_f = log["t"], log["e_r_true"], log["e_f_true"]
    de0 = log["e_rd_true"][0]
    pred = zoh_pd_response(e_r[0], de0, K_P, K_V, dt, len(t))
    scale = np.abs(e_r[0]).max() + np.abs(de0).max() / 10
    position_gap = np.abs(e_r - pred).max() / scale
    force_pred = e_f[0] * ((1 - K_F * dt) ** np.arange(len(t)))[:, None]
    force_gap = np.linalg.norm(e_f - force_pred, axis=1).max() / np.linalg.norm(e_f[0])
    identity = log["force_identity"].max() * max(1.0, np.linalg.norm(log["lambda_d"], axis=1).max())
    force_bound = (log["sensor_gap"].max() + identity / (K_F * dt)) / np.linalg.norm(e_f[0])
    record_error(name, "e_r vs ZOH response of (19)", position_gap, len(t))
    record_error(name, "e_f vs discrete response of (23)", force_gap, len(t))
    record_error(name, "e_f: derived bound on that", force_bound, len(t))
    assert force_gap <= force_bound
    assert position_gap < 0.01
    assert log["motion_identity"].max() < 1e-9 and log["force_identity"].max() < 1e-9
    assert log["normal_gap"].max() < 1e-10  # the generated B spans the plant's normals
    assert log["surface_error"].max() < 1e-8  # the plant stays on the surface


def test_gauss_newton_inverse_gives_the_same_loop(tasks, modules, tmp_path):
    """The figure-8 task with u recovered by the generated Gauss-Newton solve instead of the
    closed form: the same tracking to 1e-9."""
    task = tasks["ur5_figure8"]
    table = dict(task.surface.source, inverse="gauss_newton")
    gn_task = dataclasses.replace(task, name="ur5_figure8_gn", surface=parse_surface(table))
    module = load(generate(gn_task, tmp_path / gn_task.name))
    traj, offset, z0 = RUNS["ur5_figure8"]
    log = cole_scenario(module, gn_task, traj, UR5_PLANE_Q, offset, z0, K_P, K_V, K_F,
                        duration=0.3)
    ref = cole_scenario(modules["ur5_figure8"], task, traj, UR5_PLANE_Q, offset, z0, K_P, K_V,
                        K_F, duration=0.3)
    assert np.abs(log["e_r"] - ref["e_r"]).max() < 1e-9
    assert log["residual"].max() < 1e-9


@pytest.mark.parametrize("gain", ["k_p", "k_v", "k_f", "dt"])
def test_gains_outside_the_stability_region_are_refused(modules, gain):
    """s^2 + k_v s + k_p is Hurwitz and e_f + k_f int e_f = 0 decays only for positive gains;
    the generated wrapper returns STATUS_INVALID_INPUT (zero outputs) and the runtime names the
    input."""
    args = dict(q=UR5_SPHERE_Q, q_dot=np.zeros(6), u_d=np.zeros(3), u_dot_d=np.zeros(3),
                u_ddot_d=np.zeros(3), lambda_d=np.zeros(3), f_meas=np.zeros(6), z=np.zeros(3),
                k_p=np.array([100.0]), k_v=np.array([20.0]), k_f=np.array([5.0]),
                dt=np.array([1e-3]))
    args[gain] = np.array([0.0])
    rule = r"must be within \[1e-06, 0.1\]" if gain == "dt" else "must be positive"
    with pytest.raises(InputError, match=f"input '{gain}' {rule}"):
        modules["ur5_sphere"]["cole_control"](**args)
    batch = {k: np.asarray(v)[None] for k, v in args.items()}
    with pytest.raises(StatusError) as err:
        modules["ur5_sphere"]["cole_control"].batch(**batch)
    assert err.value.status == -6


def pinocchio_dynamics(model, frame: str, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """M, h, g, oMf, J, J_dot_q_dot (LOCAL_WORLD_ALIGNED) from Pinocchio's own algorithms."""
    data = model.createData()
    fid = model.getFrameId(frame)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, v)
    g = pin.computeGeneralizedGravity(model, data, q)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
    return {"M": M, "h": h, "g": g, "oMf": data.oMf[fid].homogeneous, "J": J,
            "J_dot_q_dot": a}


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_dynamics_function_matches_pinocchio(name, tasks, modules):
    """The generated ``dynamics`` (M, h, g, oMf, J, J' q') equals Pinocchio at 20 seeded random
    states; 1e-12 relative: the same rigid-body algebra in another operation order."""
    task = tasks[name]
    model = task.robot.model
    rng = np.random.default_rng(7)
    worst: dict[str, float] = {}
    for _ in range(20):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.standard_normal(model.nv)
        out = modules[name]["dynamics"](q=q, q_dot=v)
        ref = pinocchio_dynamics(model, task.robot.frame, q, v)
        for key, value in ref.items():
            worst[key] = max(worst.get(key, 0.0), rel_err(out[key], value))
    for key, err in worst.items():
        record_error(name, f"dynamics vs Pinocchio: {key}", err, 20)
    assert max(worst.values()) <= 1e-12, worst


# --- a surface without a closed-form normal: B by Householder in the generated code ---------


def test_numeric_B_surface_householder_against_the_sphere_normals_and_the_plant():
    """tasks/ur5_sphere_numeric.toml (the sphere, no normals: sympy's null space divides by
    tan(theta), infinite at theta = 0, so the generated code builds B by Householder). At
    random states, theta = 0 among them: J_r^T B = 0 against the task's phi (sympy, plant
    side) and B^T B = I to 1e-12 (exact algebra, orthogonal reflections); range(B) equals the
    range of the hand-derived normals of tasks/ur5_sphere.toml (projectors to 1e-12); on the
    plant (SVD null space), (15) and Theorem 3's (19), (23) to 1e-9 as for the other tasks,
    lambda in the basis B at the controller's measured u."""
    task = load_task(ROOT / "tasks" / "ur5_sphere_numeric.toml")
    closed = load_task(ROOT / "tasks" / "ur5_sphere.toml")
    module = load(ROOT / "generated" / "ur5_sphere_numeric")
    assert task.surface.B is None  # the path under test
    ref, normals = numeric_surface(task.surface), numeric_surface(closed.surface)
    plant = SurfacePlant(task.robot.model, task.robot.frame, ref)
    rng = np.random.default_rng(9)
    worst = 0.0
    for k in range(20):
        u = 0.1 * rng.standard_normal(3)
        u[1] = 0.0 if k < 3 else u[1]  # theta = 0: where sympy's closed form is infinite
        ud = rng.standard_normal(3)
        B = module["surface"](u=u, u_dot=ud)["B"].reshape(6, 3)
        assert np.abs(ref.J_r(u).T @ B).max() <= 1e-12
        assert np.abs(B.T @ B - np.eye(3)).max() <= 1e-12
        N = normals.B(u)
        P_ref = N @ np.linalg.solve(N.T @ N, N.T)
        assert np.abs(B @ B.T - P_ref).max() <= 1e-12
        q = plant.place(u, UR5_SPHERE_Q)
        _, J_A, _, _ = plant.kinematics(q, np.zeros(6))
        s = State(q, np.linalg.solve(J_A, ref.J_r(u) @ ud), u, ud)
        tau = 20 * rng.standard_normal(6)
        robot = module["dynamics"](q=s.q, q_dot=s.v)
        for key, value in pinocchio_dynamics(task.robot.model, task.robot.frame, s.q,
                                             s.v).items():
            assert rel_err(robot[key], value) <= 1e-12, key  # as for the other tasks
        out = module["surface_dynamics"](q=s.q, q_dot=s.v, u=s.y, u_dot=s.y_dot, tau=tau)
        dyn = plant.solve(s, tau, stabilize=False)
        worst = max(worst, rel_err(out["u_ddot"], dyn.u_ddot),
                    rel_err(out["lambda"], _lam(module, s, dyn.mu)))
        u_d, u_dot_d, u_ddot_d = (u + 0.05 * rng.standard_normal(3), rng.standard_normal(3),
                                  rng.standard_normal(3))
        lambda_d, z = rng.standard_normal(3), rng.standard_normal(3)
        ctl = module["cole_control"](q=s.q, q_dot=s.v, u_d=u_d, u_dot_d=u_dot_d,
                                     u_ddot_d=u_ddot_d, lambda_d=lambda_d,
                                     f_meas=10 * rng.standard_normal(6), z=z,
                                     k_p=np.array([K_P]), k_v=np.array([K_V]),
                                     k_f=np.array([K_F]), dt=np.array([1e-3]))
        dyn = plant.solve(s, ctl["tau_unsaturated"], stabilize=False)
        w = u_ddot_d + K_V * (u_dot_d - ud) + K_P * (u_d - u)
        worst = max(worst, rel_err(dyn.u_ddot, w),
                    rel_err(_lam(module, s, dyn.mu, ctl["u"]), lambda_d + K_F * ctl["z_next"]))
    record_error("ur5_sphere_numeric", "Householder B: (15), (19), (23) on plant", worst, 20)
    assert worst < 1e-9


@pytest.mark.xfail(strict=True, reason="derive/linalg.py householder_complement picks each "
                   "reflection's sign from sign(x): on the sphere two columns of B flip as "
                   "theta crosses 0, so lambda_d names other forces on either side (a basis "
                   "that is not continuous in u)")
def test_numeric_B_is_continuous_across_theta_zero():
    """B(u) of a surface must be continuous for lambda_d to mean one force along a path: at
    theta = +-1e-16 the generated Householder B must agree to 1e-12."""
    module = load(ROOT / "generated" / "ur5_sphere_numeric")
    B = [module["surface"](u=np.array([0.02, th, 0.01]), u_dot=np.zeros(3))["B"]
         for th in (1e-16, -1e-16)]
    assert np.abs(B[0] - B[1]).max() <= 1e-12


def test_yaw_measured_across_pi_is_no_two_pi_error(tasks, modules):
    """ur5_figure8's tool turned to a yaw of pi - 0.004 and then pi + 0.004 (measured as
    -pi + 0.004): e_r's yaw is u_d - u modulo 2 pi on both sides (-0.138, -0.146 rad for
    u_d = 3.0) and |tau| moves by under 1 %; without the wrap the second tick read an error of
    6.14 rad and |tau| jumped from 34.4 to 208 N m."""
    task, mod = tasks["ur5_figure8"], modules["ur5_figure8"]
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    q = UR5_PLANE_Q
    for yaw in np.linspace(PLANE_U[4], np.pi - 0.004, 6):
        q = plant.place(np.r_[PLANE_U[:4], yaw], q)
    taus = []
    for yaw in (np.pi - 0.004, np.pi + 0.004):
        q = plant.place(np.r_[PLANE_U[:4], yaw], q)
        out = mod["cole_control"](
            q=q, q_dot=np.zeros(6), u_d=np.r_[PLANE_U[:4], 3.0], u_dot_d=np.zeros(5),
            u_ddot_d=np.zeros(5), lambda_d=np.ones(1), f_meas=np.zeros(6), z=np.zeros(1),
            k_p=np.array([100.0]), k_v=np.array([20.0]), k_f=np.array([5.0]),
            dt=np.array([1e-3]))
        assert out["e_r"][4] == pytest.approx(3.0 - yaw, abs=1e-12)
        assert out["residual"].item() < 1e-12
        taus.append(np.linalg.norm(out["tau_unsaturated"]))
    assert abs(taus[1] - taus[0]) < 0.01 * taus[0]


# --- issue 13: the preconditions of the arm laws, checked in the generated code -----------------

def _law_args(q: np.ndarray, q_dot: np.ndarray, r: int, k: int, space: str,
              u_d: np.ndarray | None = None) -> dict:
    """cole_control's inputs at (q, q_dot) with u_d (default 0), lambda_d = 1 on every column,
    and the gains of the closed-loop runs."""
    u_d = np.zeros(r) if u_d is None else u_d
    return dict(q=q, q_dot=q_dot, u_d=u_d, u_dot_d=np.zeros(r), u_ddot_d=np.zeros(r),
                lambda_d=np.ones(k), f_meas=np.zeros(6 if space == "pose" else 3),
                z=np.zeros(k), k_p=np.array([K_P]), k_v=np.array([K_V]), k_f=np.array([K_F]),
                dt=np.array([1e-3]))


def _pose_residual(task, q: np.ndarray) -> float:
    """|X - phi(u)| from Pinocchio's pose (position, pin.rpy) and the task file's phi (sympy,
    ``numeric_surface``), with u from the closed form (each parameter is one coordinate of X
    here: the plane's x, z and angles, the sphere's angles less their offsets)."""
    spec = task.surface
    ref = numeric_surface(spec)
    data = task.robot.model.createData()
    pin.framesForwardKinematics(task.robot.model, data, q)
    oMf = data.oMf[task.robot.model.getFrameId(task.robot.frame)]
    X = np.r_[oMf.translation, pin.rpy.matrixToRpy(oMf.rotation)]
    u = np.array([float(e.subs(dict(zip(spec.X, X, strict=True)))) for e in spec.inverse])
    d = X - ref.phi(u)
    d[3:] = np.arctan2(np.sin(d[3:]), np.cos(d[3:]))
    return float(np.linalg.norm(d))


@pytest.mark.parametrize("name", ["ur5_figure8", "ur5_sphere"])
def test_arm_off_its_surface_is_off_model(name, tasks, modules):
    """The law assumes the arm on its surface. At 20 seeded states 0.3 rad (per joint) off the
    reference, the residual output equals |X - phi(u)| from Pinocchio and the task's phi (to
    1e-12 m), every one above the 1e-3 tolerance returns OFF_MODEL (+4) with the outputs kept
    (tau the law's), in cole_control and surface_coordinates; states on the surface stay below
    1e-10 and are not OFF_MODEL. Before, cole_control returned status 0 at 0.36 m off. u_d is
    the task's domain point (u_d = 0 puts ur5_figure8's yaw reference 2.7 rad from the tool's,
    within ROTATION_ERROR_MARGIN of pi at some of these states: SINGULAR)."""
    task, module = tasks[name], modules[name]
    fn, coords = module["cole_control"], module["surface_coordinates"]
    tolerance = next(p for p in fn.spec["outputs"] if p["name"] == "residual")["tolerance"]
    assert tolerance == 1e-3
    rng = np.random.default_rng(11)
    r, k = task.surface.r, task.surface.m - task.surface.r
    q_ref = EXAMPLES[name][0]
    residuals = []
    for _ in range(20):
        q = q_ref + 0.3 * rng.uniform(-1, 1, 6)
        out = fn(**_law_args(q, np.zeros(6), r, k, "pose", EXAMPLES[name][1]))
        expected = _pose_residual(task, q)
        assert out["residual"].item() == pytest.approx(expected, abs=1e-12)
        assert expected > tolerance and fn.last_status == 4
        assert np.isfinite(out["tau"]).all() and np.abs(out["tau_unsaturated"]).max() > 0
        coords(q=q, q_dot=np.zeros(6))
        assert coords.last_status == 4
        residuals.append(expected)
    assert max(residuals) > 0.1  # states a tenth of a metre (or radian) off
    _, states = _states(task, np.random.default_rng(12), 5)
    for s in states:
        out = fn(**_law_args(s.q, s.v, r, k, "pose", EXAMPLES[name][1]))
        assert out["residual"].item() < 1e-10 and fn.last_status in (0, 3)


def test_residual_tolerance_of_the_task(tasks, modules, tmp_path):
    """``[safety] residual_tolerance = 0.5`` becomes the residual port's tolerance: the same
    state 4.4 cm off the plane is OFF_MODEL with the contract's 1e-3 and accepted with 0.5."""
    task = dataclasses.replace(tasks["ur5_figure8"], name="ur5_figure8_tol",
                               residual_tolerance=0.5, functions=("cole_control",))
    loose = load(generate(task, tmp_path / task.name))["cole_control"]
    assert next(p for p in loose.spec["outputs"]
                if p["name"] == "residual")["tolerance"] == 0.5
    strict = modules["ur5_figure8"]["cole_control"]
    q = UR5_PLANE_Q + np.array([0.0, 0.35, 0.0, 0.0, 0.0, 0.0])
    args = _law_args(q, np.zeros(6), 5, 1, "pose")
    residual = _pose_residual(task, q)
    assert 0.04 < residual < 0.05
    out = strict(**args)
    assert strict.last_status == 4
    out_loose = loose(**args)
    assert loose.last_status in (0, 3)
    assert np.array_equal(out["tau_unsaturated"], out_loose["tau_unsaturated"])


@pytest.mark.parametrize(("name", "pulling", "accepted"), [
    ("ur5_figure8", [[-1.0], [-1e-9]], [[0.0], [2.0]]),
    ("ur5_sphere", [[0.0, 0.0, -1.0], [3.0, -3.0, -1e-9]], [[-3.0, 3.0, 0.0], [1.0, -1.0, 2.0]]),
    ("cartesian3_peg", [], [[-1.0, -2.0], [1.0, 0.0]]),
])
def test_pulling_on_a_unilateral_contact_is_refused(name, pulling, accepted, tasks, modules):
    """f_c = B lambda is the force the robot applies to the surface (8), B's unilateral columns
    pointing into it: the plane of ur5_figure8 and the sphere's inward normal (its third
    column) cannot pull, so lambda_d < 0 there is refused (INVALID_INPUT, naming lambda_d or
    the condition lambda_d_unilateral, tau_safe kept); lambda_d = 0 and the bilateral columns
    (the sphere's orientation duals, the peg's hole walls) take either sign."""
    task, fn = tasks[name], modules[name]["cole_control"]
    r, k = task.surface.r, task.surface.m - task.surface.r
    q = EXAMPLES[name][0]
    base = _law_args(q, np.zeros(task.robot.nv), r, k, task.surface.space)
    for lam in pulling:
        with pytest.raises(InputError, match="lambda_d") as err:
            fn(**{**base, "lambda_d": np.array(lam)})
        assert fn.last_status == -6 and np.isfinite(err.value.kept["tau_safe"]).all()
    for lam in accepted:
        fn(**{**base, "lambda_d": np.array(lam)})
        assert fn.last_status >= 0


def test_euler_map_singularity_is_refused_before_the_torque_blows_up(tasks, modules):
    """ur5_figure8's tool turned towards pitch = pi/2 on the plane (q placed by Newton, the
    arm itself far from singular: pivot_ratio of J J^T > 1e-6 down to cos(pitch) = 0.01): the
    Euler rates u' = E^-1 w grow like 1 / cos(pitch) (32 rad/s at 0.01 for joint rates of
    0.2 rad/s) and the law's max |tau| (the CasADi kernel, unguarded) is 10.7 N m at 0.5, 11.6
    at 0.0101, then 59 at 1e-3, 538 at 1e-4 and 5.3e4 at 1e-6 (the issue: 77 vs 34). The
    generated code refuses (SINGULAR, tau_safe kept) every state with |cos(pitch)| below
    EULER_PITCH_MARGIN = 0.01 in cole_control, surface_coordinates and surface_dynamics, and
    accepts the states above it."""
    from hybridgen.derive.schemes import DERIVATIONS
    from hybridgen.runtime.core.contract import EULER_PITCH_MARGIN

    task, module = tasks["ur5_figure8"], modules["ur5_figure8"]
    kernel = DERIVATIONS["cole_control"].build(task).fn
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    q_dot = 0.2 * np.random.default_rng(13).standard_normal(6)
    q, law, rates = UR5_PLANE_Q, {}, {}
    for cos in (0.5, 0.1, 0.02, 0.0101, 0.0099, 1e-3, 1e-4, 1e-6):
        pitch = np.arccos(cos)
        q = plant.place(np.r_[PLANE_U[:3], pitch, PLANE_U[4]], q)
        args = _law_args(q, q_dot, 5, 1, "pose")
        ref = kernel(**{key: value for key, value in args.items()})
        args["u_d"] = np.array(ref["u"]).ravel()  # e_r = 0: the torque is the rates' and N_cal's
        ref = kernel(**args)
        law[cos] = np.abs(np.array(ref["tau_unsaturated"])).max()
        rates[cos] = np.abs(np.array(ref["u_dot"])).max()
        calls = [(module["cole_control"], args), (module["surface_coordinates"],
                                                  dict(q=q, q_dot=q_dot)),
                 (module["surface_dynamics"], dict(q=q, q_dot=q_dot, u=args["u_d"],
                                                   u_dot=np.zeros(5), tau=np.zeros(6)))]
        for fn, inputs in calls:
            if cos < EULER_PITCH_MARGIN:
                with pytest.raises(StatusError) as err:
                    fn(**inputs)
                assert err.value.status == -5
            else:
                out = fn(**inputs)  # NEAR_SINGULAR below the law's own threshold (1e-3:
                # cole_control's torque grows like 1 / pivot_ratio on the UR5)
                ratio, near = out["pivot_ratio"].item(), next(
                    p["near_singular_threshold"] for p in fn.spec["outputs"]
                    if p["name"] == "pivot_ratio")
                assert fn.last_status in ((0, 3) if ratio >= near else (2,)) and ratio > 1e-6
    assert rates[0.0101] * 0.0101 == pytest.approx(rates[0.5] * 0.5, rel=0.5)  # ~ 1 / cos
    assert law[0.0101] < 1.2 * law[0.5]  # refused before the torque grows ...
    assert law[1e-3] > 4 * law[0.0101] and law[1e-6] > 1e4  # ... which it does past the margin


def test_surface_dynamics_guarded_solve_near_the_wrist_singularity(tasks, modules):
    """(15) solved through Cholesky factorisations with pivots (M, B^T Lambda^-1 B, J_r^T
    J_r) and J J^T's: along q5 -> 0 (the UR5's wrist singularity, ur5_sphere) u'' and lambda
    equal numpy's solve of [M H, J^T B] x = tau - N_cal (from the function's own H, N_cal and
    Pinocchio's M, J, the surface's B) to 1e-12 while accepted (measured 5e-16 at q5 = 1e-5,
    pivot ratio 1.9e-11: NEAR_SINGULAR), and refused (SINGULAR) from q5 = 1e-6 on; lambda
    stays near 47.5 N throughout. casadi.solve had no guard (|lambda| up to 2e300, status 0)."""
    task, module = tasks["ur5_sphere"], modules["ur5_sphere"]
    fn = module["surface_dynamics"]
    model, data = task.robot.model, task.robot.model.createData()
    fid = model.getFrameId(task.robot.frame)
    rng = np.random.default_rng(14)
    u, u_dot, tau = np.zeros(3), rng.standard_normal(3), 10 * rng.standard_normal(6)
    refused = []
    for q5 in (0.5, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 0.0):
        q = np.array([0.0, -1.2, 1.5, -0.3, q5, 0.0])
        q_dot = 0.1 * rng.standard_normal(6)
        try:
            out = fn(q=q, q_dot=q_dot, u=u, u_dot=u_dot, tau=tau)
        except StatusError as err:
            assert err.status == -5
            refused.append(q5)
            continue
        assert np.abs(out["lambda"]).max() < 1e6
        M = pin.crba(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        gamma = pin.rpy.matrixToRpy(data.oMf[fid].rotation)
        E = pin.rpy.computeRpyJacobian(gamma, pin.WORLD)
        J = np.vstack([J6[:3], np.linalg.solve(E, J6[3:])])
        B = module["surface"](u=u, u_dot=u_dot)["B"].reshape(6, 3)
        H = out["H"].reshape(6, 3)
        x = np.linalg.solve(np.hstack([M @ H, J.T @ B]), tau - out["N_cal"])
        assert rel_err(np.r_[out["u_ddot"], out["lambda"]], x) < 1e-12
    assert refused and refused[0] <= 1e-5 and 0.0 in refused


def test_gauss_newton_residual_is_the_distance_to_the_surface(tasks, tmp_path):
    """With u from the generated Gauss-Newton solve (no closed form), the residual is the
    least-squares distance min_u |X - phi(u)|: for ur5_figure8's plane y = a x + b z + c
    (angles free) |y - a x - b z - c| / sqrt(1 + a^2 + b^2), Pinocchio's pose, to 1e-12 m
    (phi is affine: ten steps are exact); 0.2-0.35 rad on the shoulder puts the tool 2.5 cm or
    more off, OFF_MODEL as with the closed form."""
    task = tasks["ur5_figure8"]
    table = dict(task.surface.source, inverse="gauss_newton")
    gn_task = dataclasses.replace(task, name="ur5_figure8_gn_off", surface=parse_surface(table),
                                  functions=("cole_control",))
    fn = load(generate(gn_task, tmp_path / gn_task.name))["cole_control"]
    a, b, c = (task.surface.source["constants"][k] for k in ("a", "b", "c"))
    data = task.robot.model.createData()
    for shoulder in (0.35, -0.35, 0.2):
        q = UR5_PLANE_Q + np.array([0.0, shoulder, 0.0, 0.0, 0.0, 0.0])
        pin.framesForwardKinematics(task.robot.model, data, q)
        x, y, z = data.oMf[task.robot.model.getFrameId(task.robot.frame)].translation
        expected = abs(y - a * x - b * z - c) / np.sqrt(1 + a * a + b * b)
        out = fn(**_law_args(q, np.zeros(6), 5, 1, "pose"), u_guess=PLANE_U)
        assert out["residual"].item() == pytest.approx(expected, abs=1e-12)
        assert expected > 0.02 and fn.last_status == 4


def test_gauss_newton_guess_near_pi_off_is_refused(tasks, tmp_path):
    """The Gauss-Newton solve wraps the angle rows of X - phi(u) to (-pi, pi], so a yaw guess
    pi + 0.05 off the measured one converged to yaw + 2 pi (accepted: e_r of the laws then
    holds the 2 pi that their own wrap removes, but u, u' and the residual are those of another
    turn) and pi - 0.05 off to the yaw. Now a step within ROTATION_ERROR_MARGIN of pi is
    SINGULAR (as 003's fit), both sides; pi - 0.2 off is accepted and converges to the yaw."""
    task = tasks["ur5_figure8"]
    table = dict(task.surface.source, inverse="gauss_newton")
    gn_task = dataclasses.replace(task, name="ur5_figure8_gn_pi", surface=parse_surface(table),
                                  functions=("surface_coordinates",))
    fn = load(generate(gn_task, tmp_path / gn_task.name))["surface_coordinates"]
    q = UR5_PLANE_Q
    yaw = fn(q=q, q_dot=np.zeros(6), u_guess=PLANE_U)["u"][4]
    for offset, accepted in ((np.pi - 0.2, True), (np.pi - 0.05, False),
                             (np.pi + 0.05, False), (-np.pi - 0.05, False)):
        guess = PLANE_U.copy()
        guess[4] = yaw + offset
        if accepted:
            assert fn(q=q, q_dot=np.zeros(6), u_guess=guess)["u"][4] == pytest.approx(
                yaw, abs=1e-9)
            continue
        with pytest.raises(StatusError) as err:
            fn(q=q, q_dot=np.zeros(6), u_guess=guess)
        assert err.value.status == -5, offset


# --- Theorem 1 with a general tau_n; Example 1's printed tau ----------------------------------


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_theorem_1_holds_for_any_tau_n_in_the_null_space_of_H_T(name, tasks, modules):
    """Theorem 1: tau = M H w + N_cal + tau_n (16) gives u'' = w (19) for every tau_n with
    H^T tau_n = 0, H = J^-1 J_r. The generated law at lambda_d = 0, z = 0 is (16) with
    tau_n = 0; tau_n is then drawn from an SVD basis of null(H^T) (numpy, from Pinocchio's J_A
    and the task's J_r, not from the generated B), |tau_n| ~ 30 N m. On the plant u'' = w and
    the surface takes exactly tau_n: lambda = (J^T B)^+ tau_n; a tau_n outside null(H^T)
    breaks (19)."""
    task, module = tasks[name], modules[name]
    plant, states = _states(task, np.random.default_rng(21), 10)
    r, m = task.surface.r, (6 if task.surface.space == "pose" else 3)
    rng = np.random.default_rng(22)
    worst = worst_lam = 0.0
    for s in states:
        u_d, u_dot_d, u_ddot_d = (s.y + 0.05 * rng.standard_normal(r), rng.standard_normal(r),
                                  rng.standard_normal(r))
        out = module["cole_control"](q=s.q, q_dot=s.v, u_d=u_d, u_dot_d=u_dot_d,
                                     u_ddot_d=u_ddot_d, lambda_d=np.zeros(m - r),
                                     f_meas=np.zeros(m), z=np.zeros(m - r), k_p=np.array([K_P]),
                                     k_v=np.array([K_V]), k_f=np.array([K_F]),
                                     dt=np.array([1e-3]))
        _, J_A, _, _ = plant.kinematics(s.q, s.v)
        H = np.linalg.solve(J_A, plant.J_r(s.y))
        _, sv, Vt = np.linalg.svd(H.T)
        assert sv[-1] > 1e-6 * sv[0]
        null = Vt[r:].T  # nv x (m - r): H^T null = 0
        tau_n = 30.0 * null @ rng.standard_normal(m - r)
        w = u_ddot_d + K_V * (u_dot_d - s.y_dot) + K_P * (u_d - s.y)
        dyn = plant.solve(s, out["tau_unsaturated"] + tau_n, stabilize=False)
        B = module["surface"](u=s.y, u_dot=s.y_dot)["B"].reshape(m, -1)
        worst = max(worst, rel_err(dyn.u_ddot, w))
        worst_lam = max(worst_lam, rel_err(_lam(module, s, dyn.mu),
                                           np.linalg.lstsq(J_A.T @ B, tau_n, rcond=None)[0]))
        outside = plant.solve(s, out["tau_unsaturated"] + 30.0 * H[:, 0] / np.linalg.norm(
            H[:, 0]), stabilize=False)
        assert rel_err(outside.u_ddot, w) > 1e-2
    record_error(name, "Theorem 1, general tau_n: (19)", worst, len(states))
    record_error(name, "Theorem 1: lambda = (J^T B)^+ tau_n", worst_lam, len(states))
    assert worst < 1e-9 and worst_lam < 1e-9


def test_erratum_example_1_tau_keeps_the_integral_force_term(tasks, modules):
    """Example 1 prints tau = [0 0 1]^T (u_d'' + k_1 e_r' + k_2 e_r) + [1 0 0]^T: Theorem 3's
    law (24) at z = int e_f = 0. The generated law is (24): with Pinocchio's M and N_cal = h
    (J = 1, J_r constant) tau = M e_z w + h + B (lambda_d + k_f z+), i.e. the printed tau plus
    J^T B k_f z+. The term matters: under a constant unmodelled push d = 0.3 N into the wall
    (x), the printed law leaves e_f = -d forever, while (24) drives e_f to 0 as (1 - k_f dt)^k
    (the exact discrete response of e_f + k_f int e_f = 0 with the sensor a sample late)."""
    task, module = tasks["cartesian3_peg"], modules["cartesian3_peg"]
    plant, states = _states(task, np.random.default_rng(23), 10)
    rng = np.random.default_rng(24)
    lambda_d = np.array([1.0, 0.0])
    worst = 0.0
    for s in states:
        u_d, u_dot_d, u_ddot_d = (s.y + 0.05 * rng.standard_normal(1), rng.standard_normal(1),
                                  rng.standard_normal(1))
        z = rng.standard_normal(2)
        out = module["cole_control"](q=s.q, q_dot=s.v, u_d=u_d, u_dot_d=u_dot_d,
                                     u_ddot_d=u_ddot_d, lambda_d=lambda_d,
                                     f_meas=rng.standard_normal(3), z=z, k_p=np.array([K_P]),
                                     k_v=np.array([K_V]), k_f=np.array([K_F]),
                                     dt=np.array([1e-3]))
        ref = pinocchio_dynamics(task.robot.model, task.robot.frame, s.q, s.v)
        B = module["surface"](u=s.y, u_dot=s.y_dot)["B"].reshape(3, 2)
        assert rel_err(np.abs(B), np.eye(3)[:, :2]) < 1e-15  # the paper's B (columns' signs)
        w = u_ddot_d + K_V * (u_dot_d - s.y_dot) + K_P * (u_d - s.y)
        printed = ref["M"] @ np.array([0.0, 0.0, 1.0]) * w + ref["h"] + B @ lambda_d
        dropped = B @ (K_F * out["z_next"])
        worst = max(worst, rel_err(out["tau_unsaturated"], printed + dropped))
        assert np.linalg.norm(dropped) > 1e-2
    record_error("cartesian3_peg", "Example 1: tau = printed + J^T B k_f z+", worst, 10)
    assert worst < 1e-12
    # a constant push d into the wall: the robot at rest on its hole, u_d = u
    s, dt, d, steps = states[0], 1e-3, 0.3, 1000
    s = State(s.q, np.zeros(3), s.y, np.zeros(1))
    push = np.array([d, 0.0, 0.0])
    e_f = {"(24)": [], "printed": []}
    for law in e_f:
        z, f_meas = np.zeros(2), B @ lambda_d
        for _ in range(steps):
            out = module["cole_control"](q=s.q, q_dot=s.v, u_d=s.y, u_dot_d=np.zeros(1),
                                         u_ddot_d=np.zeros(1), lambda_d=lambda_d, f_meas=f_meas,
                                         z=z, k_p=np.array([K_P]), k_v=np.array([K_V]),
                                         k_f=np.array([K_F]), dt=np.array([dt]))
            tau = out["tau_unsaturated"] - (B @ (K_F * out["z_next"]) if law == "printed" else 0)
            dyn = plant.solve(s, tau + push, stabilize=False)
            assert np.abs(dyn.u_ddot).max() < 1e-9  # the force channel does not move the peg
            lam = _lam(module, s, dyn.mu)
            e_f[law].append(lambda_d - lam)
            z, f_meas = out["z_next"], dyn.mu
    full, printed_e = np.array(e_f["(24)"]), np.array(e_f["printed"])
    k = np.arange(steps)
    sign = B[0, 0]  # lambda_1 is the force along B's first column, +-x
    # the measured lambda lags one sample: e_f,k = -d (1 - k_f dt)^k exactly
    assert np.abs(full[:, 0] + sign * d * (1 - K_F * dt) ** k).max() < 1e-9
    assert abs(full[-1, 0]) < 0.01 * d and np.abs(full[:, 1]).max() < 1e-12
    assert np.abs(printed_e[:, 0] + sign * d).max() < 1e-12
    record_error("cartesian3_peg", "Example 1: |e_f(1 s)| / d, (24)", abs(full[-1, 0] / d), 1)
