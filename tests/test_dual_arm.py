"""Paper 000, Sec. 6: the dual-arm workcell (two SCARA arms holding a rod through hinges)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.runtime.scenarios.dual_arm import dual_arm_scenario, plot_powers
from hybridgen.runtime.scenarios.plots import recorded_figures
from hybridgen.runtime.simulation.dual_arm import (
    SIDES,
    RodSpec,
    Workcell,
    distribute,
    solve_13,
)
from hybridgen.runtime.simulation.integrator import State

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "tasks" / "robots"


@pytest.mark.parametrize("side", SIDES)
def test_scara_urdf_dynamics_are_those_of_a_scara(side: str) -> None:
    """M SPD; g only on the quill (m_quill + m_wrist) g; the flange Jacobian has rank 4, no
    rotation about horizontal axes, and equals a finite difference of the flange pose."""
    model = pin.buildModelFromUrdf(str(ROBOTS / f"scara_{side}.urdf"))
    data = model.createData()
    assert (model.nq, model.nv) == (4, 4)
    assert [model.names[i] for i in range(1, 5)] == [
        f"scara_{side}_{j}" for j in ("shoulder", "elbow", "quill", "wrist")]
    frame = model.getFrameId(f"scara_{side}_flange")
    rng = np.random.default_rng(16)
    for _ in range(50):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        M = pin.crba(model, data, q)
        assert np.allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 5e-4  # the wrist's own inertia, kg m^2
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.allclose(g, [0.0, 0.0, (1.5 + 0.8) * 9.81, 0.0], atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(J[3:5], 0.0, atol=1e-14)
        if abs(np.sin(q[1])) > 0.05:  # away from the stretched-out and folded elbow
            assert np.linalg.matrix_rank(J, tol=1e-6) == 4
        pin.framesForwardKinematics(model, data, q)
        p0 = data.oMf[frame].translation.copy()
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = 1e-7
            pin.framesForwardKinematics(model, data, q + dq)
            assert np.allclose((data.oMf[frame].translation - p0) / 1e-7, J[:3, k], atol=1e-6)
    # reach: both links stretched out, 0.425 + 0.375 m from the shoulder axis
    pin.framesForwardKinematics(model, data, np.zeros(4))
    base = np.array([0.0, 0.35 if side == "left" else -0.35])
    assert np.isclose(np.linalg.norm(data.oMf[frame].translation[:2] - base), 0.8)


def _seeded_states(cell: Workcell, count: int) -> list[State]:
    """Rod centres in a 10 cm box, velocities drawn in the null space of every constraint."""
    rng = np.random.default_rng(6)
    states = []
    for _ in range(count):
        x0 = cell.initial_state(tuple(np.array([0.5, 0.0, 0.0]) + rng.uniform(-0.05, 0.05, 3)))
        C = cell.constraint_rows(x0)
        _, S, Vt = np.linalg.svd(C)
        Z = Vt[int((S > 1e-9 * S[0]).sum()):].T
        states.append(State(x0.q, Z @ rng.normal(size=Z.shape[1])))
    return states


def test_combined_operational_space_model_matches_the_closed_chain() -> None:
    """(13) with Lambda_0 = Lambda_0l + Lambda_0r + Lambda_0o, mu_0 + p_0 likewise and f the
    arms' total force (from each arm's own URDF model) gives the rod's acceleration and the
    contact forces of the direct KKT solve of the closed chain (one Pinocchio tree, the right
    hinge welded to the rod); the distribution of f to the joints realises f with no squeeze."""
    cell = Workcell()
    rng = np.random.default_rng(13)
    for x in _seeded_states(cell, 20):
        osp = cell.operational_space(x)
        assert np.linalg.eigvalsh(osp.Lambda_0).min() > 1e-4
        for side in SIDES:  # the arms carry nothing along the structural direction N_b
            assert np.allclose(osp.Lambda[side] @ osp.N_b, 0.0, atol=1e-10)
            assert np.allclose(osp.N_b.T @ osp.G[side], 0.0, atol=1e-12)
        # the rate term of N_b is the same through either arm
        assert np.isclose(osp.N_b[:, 0] @ osp.c["left"], osp.N_b[:, 0] @ osp.c["right"],
                          rtol=1e-9, atol=1e-12)
        N_c = cell.contact_normals(x)
        rates = cell.contact_rates(x, osp)
        tau = rng.normal(scale=5.0, size=10)
        tau[[4, 9]] = 0.0
        direct = cell.solve(0.0, x, tau, stabilize=False)
        assert direct.loop_rank == 5
        theta_dot, alpha = solve_13(osp, osp.force(tau), N_c, rates)
        scale = np.abs(direct.theta_dot).max()
        assert np.abs(theta_dot - direct.theta_dot).max() < 1e-10 * scale
        assert np.allclose(alpha[:2], direct.alpha, rtol=1e-9, atol=1e-9)
        f = rng.normal(scale=10.0, size=6)
        tau_f = distribute(osp, f)
        assert tau_f[4] == tau_f[9] == 0.0
        f_l, f_r = osp.B["left"] @ tau_f[:4], osp.B["right"] @ tau_f[5:9]
        residual = f - f_l - f_r
        assert np.allclose(residual - osp.N_b[:, 0] * (osp.N_b[:, 0] @ residual), 0.0,
                           atol=1e-9)
        assert abs(osp.axis @ (f_l[:3] - f_r[:3])) < 1e-9
        expected, _ = solve_13(osp, f, N_c, rates)
        realised = cell.solve(0.0, x, tau_f, stabilize=False).theta_dot
        assert np.abs(realised - expected).max() < 1e-10 * np.abs(expected).max()
        squeezed = distribute(osp, f, squeeze=7.5)
        f_l, f_r = osp.B["left"] @ squeezed[:4], osp.B["right"] @ squeezed[5:9]
        assert np.isclose(osp.axis @ (f_l[:3] - f_r[:3]) / 2, 7.5)


def test_decoupled_law_on_the_workcell_and_the_power_monitor(tmp_path: Path) -> None:
    """Law (21) with the filters of (24)-(25) on the closed-chain plant: the contact forces are
    the commanded ones and the rod's relative acceleration is Omega_m theta'_u while both faces
    hold, the projected power theta^T Omega_f(Lambda_0o) f'_meas stays at the constraint
    drift's level, far below the total power (000 Fig. 6); when face 1 is withdrawn the
    projected power jumps past the monitor's 1e-3 W within one sample (Fig. 7). Both
    figures name the paper, label their axes with units and carry legends."""
    held = dual_arm_scenario(duration=0.3)
    assert np.abs(held["alpha"] - held["alpha_cmd"]).max() < 1e-8
    assert np.abs(held["alpha"] - 10.0).max() < 1e-3
    assert held["motion_residual"].max() < 1e-7
    assert held["constraint_rate"].max() < 1e-8
    total, projected = np.abs(held["power_total"]), np.abs(held["power_projected"])
    assert total.max() > 1e-4
    assert projected.max() < 1e-6 * total.max()
    lost = dual_arm_scenario(duration=0.3, release_time=0.15)
    before = lost["t"] < 0.15
    assert np.abs(lost["power_projected"][before]).max() < 1e-9
    trip = lost["t"][np.argmax(lost["tripped"] > 0)]
    assert 0.15 <= trip <= 0.15 + 2.5e-3
    assert np.abs(lost["power_projected"]).max() > 1e-3
    assert np.all(lost["alpha_cmd"][lost["t"] > trip] == 0.0)
    assert lost["separation"][-1] > 1e-4  # rod end 1 has moved through where its face was
    with recorded_figures() as figs:
        plot_powers(held, tmp_path / "fig6.png", 6, None)
        plot_powers(lost, tmp_path / "fig7.png", 7, 0.15)
    assert {p.name for p in figs} == {"fig6.png", "fig7.png"}
    for fig in figs.values():
        assert fig._suptitle.get_text().startswith("paper 000 (Featherstone")
        for ax in fig.axes:
            assert "[W]" in ax.get_ylabel() and ax.get_legend() is not None


TASK = ROOT / "tasks" / "scara_rod.toml"


@pytest.fixture(scope="module")
def scara_rod():
    """tasks/scara_rod.toml and its generated C (generated/scara_rod/)."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load

    return load_task(TASK), load(ROOT / "generated" / "scara_rod")


def test_the_task_describes_the_plants_workcell(scara_rod) -> None:
    """tasks/scara_rod.toml's [[robots]] and [object] are the numeric plant's workcell
    (RodSpec's defaults), its robot the workcell tree: q = [q_l, phi_l, q_r, phi_r]."""
    task, _ = scara_rod
    spec = task.workcell
    rod = RodSpec.from_workcell(spec)
    default = RodSpec()
    for field in ("length", "mass", "radius", "grip", "hinge_drop"):
        assert np.isclose(getattr(rod, field), getattr(default, field), rtol=1e-12), field
    assert np.allclose(spec.normals, Workcell().normals, atol=1e-15)
    assert [a.name for a in spec.arms] == ["left", "right"]
    assert [j.name for j in task.robot.joints][4::5] == ["left_hinge", "right_hinge"]
    assert spec.offsets() == [0, 5]


def test_generated_workcell_matches_the_tree_solve(scara_rod) -> None:
    """The generated C on the 20 seeded states of the closed-chain tests (1e-10 relative,
    max-norm): workcell_model is the Pinocchio (13) (N_b and d up to N_b's sign); the torques
    of workcell_distribute realise f in the tree with the commanded squeeze; workcell_control's
    torques give alpha = alpha_cmd and theta_dot = theta_dot_0 + Omega_m theta'_u in the tree,
    and its alpha_meas, from the tree's two sensor readings, is the tree's alpha; tau_safe
    holds the workcell at rest with the faces withdrawn (q_ddot = 0)."""
    _, module = scara_rod
    model, dist, control = (module[f"workcell_{k}"] for k in ("model", "distribute", "control"))
    cell = Workcell()
    rng = np.random.default_rng(16)
    worst = 0.0

    def close(got, ref, what, bound=1e-10):
        nonlocal worst
        err = np.abs(np.asarray(got).reshape(np.shape(ref)) - ref).max() / max(
            np.abs(ref).max(), 1.0)
        worst = max(worst, err)
        assert err <= bound, (what, err)

    for x in _seeded_states(cell, 20):
        osp = cell.operational_space(x)
        out = model(q=x.q, q_dot=x.v)
        assert model.last_status == 0
        sign = np.sign(out["N_b"] @ osp.N_b[:, 0])
        for name, ref in (("Lambda_0", osp.Lambda_0), ("Lambda_0o", osp.Lambda["object"]),
                          ("mu_p", osp.mu_p), ("B_left", osp.B["left"]),
                          ("B_right", osp.B["right"]), ("N_c", cell.contact_normals(x)),
                          ("theta", osp.theta)):
            close(out[name], ref, name)
        close(sign * out["N_b"], osp.N_b[:, 0], "N_b")
        close(out["d"], np.r_[-cell.contact_rates(x, osp), sign * osp.b_rate], "d")
        assert out["loop_residual"][0] < 1e-12
        f = rng.normal(scale=10.0, size=6)
        for squeeze in (0.0, 7.5):
            tau = dist(q=x.q, q_dot=x.v, f=f, squeeze=np.array([squeeze]))["tau"]
            f_l, f_r = osp.B["left"] @ tau[:4], osp.B["right"] @ tau[5:9]
            assert tau[4] == tau[9] == 0.0
            residual = f - f_l - f_r
            close(residual - osp.N_b[:, 0] * (osp.N_b[:, 0] @ residual), np.zeros(6), "f")
            assert abs(osp.axis @ (f_l[:3] - f_r[:3]) / 2 - squeeze) < 1e-9
        close(dist(q=x.q, q_dot=x.v, f=f, squeeze=np.zeros(1))["tau"], distribute(osp, f),
              "distribute")
        probe = cell.solve(0.0, x, np.r_[rng.normal(scale=5.0, size=4), 0.0,
                                         rng.normal(scale=5.0, size=4), 0.0], stabilize=False)
        sensors = cell.sensor_wrenches(x, probe)
        inputs = {"q": x.q, "q_dot": x.v, "theta_ref": rng.normal(scale=0.05, size=6),
                  "theta_dot_ref": rng.normal(scale=0.1, size=6), "k_v": np.array([20.0]),
                  "alpha_d": np.array([10.0, 12.0]), "k_f": np.array([0.5]),
                  "f_sensor_left": sensors["left"], "f_sensor_right": sensors["right"],
                  "squeeze": np.zeros(1)}
        out = control(**inputs)
        close(out["alpha_meas"], probe.alpha, "alpha_meas")
        close(out["alpha_cmd"], 10.0 * np.array([1.0, 1.2]) * 1.5 - 0.5 * probe.alpha,
              "alpha_cmd")
        realised = cell.solve(0.0, x, out["tau"], stabilize=False)
        close(realised.alpha, out["alpha_cmd"], "alpha = alpha_cmd (25)")
        close(realised.theta_dot - out["theta_dot_0"], out["theta_dot_comm"],
              "theta_dot' = Omega_m theta'_u (24)")
        rest = State(x.q, np.zeros(10))
        tau_safe = control(**{**inputs, "q_dot": np.zeros(10)})["tau_safe"]
        still = Workcell(release_times=(0.0, 0.0))
        still.initial_state()
        close(still.solve(1.0, rest, tau_safe, stabilize=False).q_ddot, np.zeros(10),
              "tau_safe holds the rod")
    assert worst < 1e-10


def test_generated_c_equals_the_casadi_evaluator(scara_rod) -> None:
    """Each of the three generated functions, compiled, equals its CasADi expression
    (derive/dual_arm.py) to 1e-13 relative on 3 seeded states (random other inputs)."""
    from hybridgen.derive.schemes import DERIVATIONS

    task, module = scara_rod
    rng = np.random.default_rng(7)
    for name in task.functions:
        fn, c_fn = DERIVATIONS[name].build(task).fn, module[name]
        for x in _seeded_states(Workcell(), 3):
            inputs = {p.name: (x.q if p.name == "q" else x.v if p.name == "q_dot" else
                               rng.uniform(0.5, 2.0, p.shape)) for p in c_fn.inputs}
            ours = c_fn(**inputs)
            ref = fn.call({k: np.asarray(v, float).reshape(-1, 1) if np.ndim(v) == 1 else v
                           for k, v in inputs.items()})
            for out in fn.name_out():
                expected = np.asarray(ref[out]).reshape(ours[out].shape, order="F")
                scale = max(np.abs(expected).max(), 1.0)
                assert np.abs(ours[out] - expected).max() <= 1e-13 * scale, (name, out)


def test_generated_closed_loop_keeps_the_papers_claims(scara_rod, tmp_path: Path) -> None:
    """The closed loop on the generated workcell_control (0.3 s): alpha = alpha_cmd and (24)
    while both faces hold, the projected power at the drift's level far below the total
    power, the same alpha as the numeric reference controller to 1e-4 N; face 1 withdrawn:
    the monitor trips within one sample; without the monitor and the face 2 mm behind, one
    collision, a projected power peak above 1 W that decays. Fig. 8: with 0.1 kg unmodelled
    at each flange the Fig. 5 loop (k_f = 0.5) cuts the force error by 1/(1 + k_f) (within
    5 %). Figs. 6-8 name
    the paper and a claim and put units on every axis (test_demo's check)."""
    from test_demo import _problems

    from hybridgen.runtime.scenarios.dual_arm import (
        RECONTACT,
        collisions,
        generated_scenario,
        plot_forces,
        profile,
    )

    task, module = scara_rod
    held = generated_scenario(module, task, duration=0.3)
    assert set(held["status"]) == {0}  # Lambda_0o's 5e-5 pivot is above NEAR_SINGULAR_THRESHOLD
    assert np.abs(held["alpha"] - held["alpha_cmd"]).max() < 1e-8
    assert held["motion_residual"].max() < 1e-7
    total, projected = np.abs(held["power_total"]), np.abs(held["power_projected"])
    assert total.max() > 1e-4 and projected.max() < 1e-6 * total.max()
    reference = dual_arm_scenario(duration=0.3)
    assert np.abs(reference["alpha"] - held["alpha"]).max() < 1e-4
    lost = generated_scenario(module, task, duration=0.3, release_time=0.15)
    trip = lost["t"][np.argmax(lost["tripped"] > 0)]
    assert 0.15 <= trip <= 0.15 + 2.5e-3 and np.abs(lost["power_projected"]).max() > 1e-3
    bounce = generated_scenario(module, task, duration=0.4, release_time=0.05,
                                monitor=float("inf"), recontact=RECONTACT)
    hits = collisions(bounce, 0.05)
    t, p = bounce["t"], np.abs(bounce["power_projected"])
    assert len(hits) == 1 and 0.05 < hits[0] < 0.08  # 2 mm behind, pushed with 10 N
    assert p[t < 0.05].max() < 1e-9 and p[t >= hits[0]].max() > 1.0
    assert p[t > 0.35].max() < 1e-3 * p.max()  # the collision's oscillation decays
    assert np.abs(bounce["alpha"][-1] - 10.0).max() < 0.1
    errors = {}
    tracking = {}
    for k_f in (0.0, 0.5):
        log = generated_scenario(module, task, duration=0.4, alpha_d=profile, k_f=k_f,
                                 flange_mass=0.1)
        late = log["t"] > 0.1
        errors[k_f] = np.abs(log["alpha"] - log["alpha_d"])[late].max()
        tracking[f"k_f = {k_f}"] = log
    assert errors[0.0] > 0.1
    assert abs(errors[0.5] / errors[0.0] - 1 / 1.5) < 0.05 / 1.5
    with recorded_figures() as figs:
        plot_powers(held, tmp_path / "fig6.png", 6, None)
        plot_powers(lost, tmp_path / "fig7.png", 7, 0.15)
        plot_powers(bounce, tmp_path / "fig7c.png", 7, 0.05, hits)
        plot_forces(tracking, tmp_path / "fig8.png")
    problems = [p for path, fig in figs.items() for p in _problems(path.name, fig)]
    assert not problems, problems


WORKCELL = TASK.read_text()


@pytest.mark.parametrize(("old", "new", "match"), [
    ('gripper = "hinge"\naxis = [1.0, 0.0, 0.0]\noffset = [0.0, 0.0, -0.05]\n\n# The rod',
     'gripper = "hinge"\naxis = [0.0, 1.0, 0.0]\noffset = [0.0, 0.0, -0.05]\n\n# The rod',
     r"robots\[1\]\.axis': the hinge axes must be parallel"),
    ('gripper = "hinge"', 'gripper = "ball"', r"robots\[0\]\.gripper' must be one of"),
    ("axis = [1.0, 0.0, 0.0]", "axis = [1.0, 1.0, 0.0]", r"robots\[0\]\.axis' must be a unit"),
    ('flange = "scara_left_flange"', 'flange = "scara_left_hand"', r"robots\[0\]': no frame"),
    ('name = "right"', 'name = "left"', "robots.name': names must differ"),
    ('name = "left"', 'name = "left"\nbase = { xyz = [0.0, 0.0] }', r"robots\[0\]\.base\.xyz"),
    ("mass = 0.5", "mass = -0.5", "object.mass' must be a positive number"),
    ("inertia = [0.0150125, 2.5e-5, 0.0150125", "inertia = [0.0150125, 0.1, 0.0150125",
     "object.inertia' is not physical"),
    ("grips = [[0.0, 0.2, 0.0], [0.0, -0.2, 0.0]]", "grips = [[0.0, 0.2, 0.0]]",
     "object.grips' needs one point per robot"),
    ("contact_normals = [[0.0, 0.3, -1.0], [1.0, -0.2, 0.3]]",
     "contact_normals = [[0.0, 0.3, -1.0], [0.0, 0.0, 0.0]]", r"contact_normals\[1\]' is zero"),
    ("contact_normals = [[0.0, 0.3, -1.0], [1.0, -0.2, 0.3]]",
     "contact_normals = [[0.0, 0.3, -1.0]]", "object.contact_normals' needs one normal"),
    ("[object]", "[object]\ncolour = 1", "unknown field 'object.colour'"),
    ("[object]", "[robot]\nframe = 'x'\n[object]", "field 'robot': not with"),
])
def test_a_bad_workcell_task_is_refused_naming_the_field(tmp_path: Path, old: str, new: str,
                                                         match: str) -> None:
    from hybridgen.derive.task import TaskError, load_task

    assert old in WORKCELL
    path = tmp_path / "scara_rod.toml"
    path.write_text(WORKCELL.replace(old, new, 1))
    (tmp_path / "robots").symlink_to(ROOT / "tasks" / "robots")
    with pytest.raises(TaskError, match=match):
        load_task(path)


def _variant(tmp_path: Path, text: str):
    from hybridgen.derive.task import load_task

    tmp_path.mkdir()
    path = tmp_path / "scara_rod.toml"
    path.write_text(text)
    (tmp_path / "robots").symlink_to(ROOT / "tasks" / "robots")
    return load_task(path)


def test_base_poses_and_rigid_grippers(tmp_path: Path) -> None:
    """``base`` moves an arm's URDF root (flange and tree shifted by xyz, turned by rpy);
    ``rigid`` grippers add no hinge coordinate (q of 8), and the generated functions refuse
    such a task: its arms reach the rod in 4 DoF, not the 5 the structural N_b needs."""
    from hybridgen.derive.schemes import check_task
    from hybridgen.derive.task import TaskError

    shifted = _variant(tmp_path / "a", WORKCELL.replace(
        'name = "left"', 'name = "left"\nbase = { xyz = [0.1, 0.0, 0.02], rpy = [0.0, 0.0, 0.3] }',
        1))
    plain = _variant(tmp_path / "b", WORKCELL)
    q = np.array([0.3, 0.8, -0.1, 0.2])
    poses = []
    for task in (shifted, plain):
        robot = task.workcell.arms[0].robot
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        poses.append(data.oMf[robot.frame_id].homogeneous)
        tree = task.robot.model  # the workcell tree holds the arm as given
        data = tree.createData()
        pin.framesForwardKinematics(tree, data, np.r_[q, np.zeros(6)])
        assert np.allclose(data.oMf[tree.getFrameId(robot.frame)].homogeneous, poses[-1])
    base = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), np.array([0.1, 0.0, 0.02]))
    assert np.allclose(base.homogeneous @ poses[1], poses[0])
    rigid = WORKCELL.replace("axis = [1.0, 0.0, 0.0]\n", "").replace('"hinge"', '"rigid"')
    task = _variant(tmp_path / "c", rigid)
    assert task.robot.nq == 8 and [a.columns for a in task.workcell.arms] == [4, 4]
    with pytest.raises(TaskError, match="each reaching the object in 5 DoF"):
        check_task(task)


def test_two_arms_from_one_urdf(tmp_path: Path) -> None:
    """Both arms from scara_left.urdf, the second's base 0.7 m along -y (where
    scara_right.urdf's root joint puts it): pin.appendModel refused the second arm's joint and
    frame names ("The two models have conflicting frame names", a ValueError out of the task
    loader); they are now prefixed with the arm's name, and the workcell is scara_rod's: the
    same joint-space M and object pose at random q (the generated workcell_model,
    workcell_distribute and workcell_control gave bit-identical outputs on 100 states)."""
    twin = WORKCELL.replace("robots/scara_right.urdf", "robots/scara_left.urdf").replace(
        'flange = "scara_right_flange"', 'base = { xyz = [0.0, -0.7, 0.0], rpy = [0.0, 0.0, 0.0] }'
        '\nflange = "scara_left_flange"')
    task, plain = _variant(tmp_path / "twin", twin), _variant(tmp_path / "plain", WORKCELL)
    names = [j.name for j in task.robot.joints]
    assert names[5:] == ["right_scara_left_shoulder", "right_scara_left_elbow",
                         "right_scara_left_quill", "right_scara_left_wrist", "right_hinge"]
    assert task.robot.model.existFrame("right_grip")
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(-1.0, 1.0, task.robot.nq)
        M, oMf = [], []
        for robot in (task.robot, plain.robot):
            data = robot.model.createData()
            M.append(pin.crba(robot.model, data, q))
            pin.framesForwardKinematics(robot.model, data, q)
            oMf.append(data.oMf[robot.frame_id].homogeneous)
        assert np.allclose(M[0], M[1], rtol=0, atol=1e-12)
        assert np.allclose(oMf[0], oMf[1], rtol=0, atol=1e-12)


def test_per_joint_overrides_apply_per_arm(tmp_path: Path) -> None:
    """effort_limits and damping in a [[robots]] entry, keyed on that arm's URDF joint names,
    reach that arm's joints of the workcell tree, also when both arms come from one URDF (the
    second's joints are prefixed there: a key on the URDF name matched the first arm only, and
    [[robots]] had no such key at all), the limits workcell_distribute's tau is clipped at. A
    joint the arm does not have is refused naming robots[i] and the key."""
    from hybridgen.derive.robot import effort_limits, joint_damping
    from hybridgen.derive.task import TaskError

    twin = WORKCELL.replace("robots/scara_right.urdf", "robots/scara_left.urdf").replace(
        'flange = "scara_right_flange"', 'base = { xyz = [0.0, -0.7, 0.0], rpy = [0.0, 0.0, 0.0] }'
        '\nflange = "scara_left_flange"\neffort_limits = { scara_left_shoulder = 22.0 }'
        "\ndamping = 3.0").replace(
        'name = "left"\n', 'name = "left"\neffort_limits = { scara_left_shoulder = 11.0 }\n'
        "damping = { scara_left_elbow = 2.0 }\n", 1)
    task, plain = _variant(tmp_path / "twin", twin), _variant(tmp_path / "plain", WORKCELL)
    limits, urdf = effort_limits(task), effort_limits(plain)
    left, right = task.workcell.offsets()
    assert (limits[left], limits[right]) == (11.0, 22.0)
    assert limits[:left] + limits[left + 1:right] + limits[right + 1:] == (
        urdf[:left] + urdf[left + 1:right] + urdf[right + 1:])
    D, D0 = joint_damping(task), joint_damping(plain)
    assert D[left + 1] == 2.0 and D[right:right + 4] == (3.0,) * 4
    assert D[left] == D0[left] and D[right + 4] == D0[right + 4]  # the right hinge: default
    bad = twin.replace("scara_left_shoulder = 22.0", "shoulder = 22.0")
    with pytest.raises(TaskError, match=r"field 'robots\[1\]\.effort_limits\.shoulder': no "
                       "actuated joint 'shoulder'"):
        _variant(tmp_path / "bad", bad)


def test_the_workcell_functions_need_a_workcell_task() -> None:
    from hybridgen.derive.schemes import check_task
    from hybridgen.derive.task import TaskError, load_task

    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    import dataclasses

    with pytest.raises(TaskError, match="'workcell_control' needs \\[\\[robots\\]\\]"):
        check_task(dataclasses.replace(task, functions=("workcell_control",)))


@pytest.mark.parametrize(("field", "value", "match"), [
    ("grip", 0.35, "RodSpec.grip"), ("mass", 0.0, "RodSpec.mass"),
    ("hinge_drop", -0.01, "RodSpec.hinge_drop"),
    ("normals", ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), "RodSpec.normals")])
def test_bad_rod_is_refused_naming_the_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RodSpec(**{field: value})  # type: ignore[arg-type]


def test_a_rod_out_of_reach_is_refused() -> None:
    with pytest.raises(ValueError, match="out of the left arm's reach"):
        Workcell().initial_state((1.2, 0.0, 0.0))
