"""Issue 14 item 3 on MuJoCo (runtime/scenarios/mujoco_scenes.py), short horizons, each
generated controller against the Khatib OSC and Cartesian impedance baselines in the same
scene: paper 004's push (1.2 s, figures over the last 0.7 s), 001's sphere (with and without
the virtual tie) and figure 8, 000's rod, 002's compliant plane (inverse dynamics and PID),
003's crank (motion control and the coupled-dynamics check) and spring plate (force
control). The full runs are ``mujoco_scenes.main`` (docs/mujoco.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios import mujoco_scenes as ms

from reference import rel_err

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 1.2  # s


@pytest.fixture(scope="module")
def panda_push():
    return load_task(ROOT / "tasks" / "panda_push.toml"), load(ROOT / "generated" / "panda_push")


def _runs(panda_push, mu: float) -> dict[str, ms.SceneRun]:
    task, module = panda_push
    runs = {c: ms.push(module, task, c, mu, False, HORIZON) for c in ms.CONTROLLERS}
    for run in runs.values():
        f = run.figures
        assert f["time"] == pytest.approx(HORIZON) and f["refusals"] == 0, (run.controller, f)
    return runs


def test_plate_scene_spring_and_wrench(panda_push):
    """The Scene callback: the plate's slide joint is MuJoCo's own (nv 8 against the model's
    7) and M, h, J still map to Pinocchio's (1e-10); under tau = g + J^T (10 N n, 0) - 5 q_dot
    the tip pushes the sprung plate to 10 N / 2000 N/m = 5 mm (to 2 %) and the wrench reads
    10 N along n at the TCP (to 2 %, couple below 1e-3 N m)."""
    import pinocchio as pin

    from hybridgen.runtime.scenarios.common import reference_configuration
    from hybridgen.runtime.scenarios.mujoco_contact import locked_joints, task_urdf
    from hybridgen.runtime.simulation.mujoco_plant import MujocoPlant

    task, _ = panda_push
    robot = task.robot
    n = np.asarray(task.contact.normals[0], dtype=float)
    q0 = reference_configuration(robot.model, robot.frame_id)
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None, q0,
                        scene=ms.plate_scene(n, 0.0, False))
    assert plant.mj.nv == robot.model.nv + 1
    data = robot.model.createData()
    push = np.concatenate([10.0 * n, np.zeros(3)])
    for _ in range(1500):
        x = plant.state()
        J = pin.computeFrameJacobian(robot.model, data, x.q, robot.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        plant.step(pin.computeGeneralizedGravity(robot.model, data, x.q) + J.T @ push
                   - 5.0 * x.v)
    x = plant.state()
    plant.set_state(x)  # mj_forward: M, h, J at this state (mj_step leaves the step's start)
    assert np.abs(plant.mass_matrix() - pin.crba(robot.model, data, x.q)).max() < 1e-10
    assert np.abs(plant.bias() - pin.nonLinearEffects(robot.model, data, x.q, x.v)).max() < 1e-10
    J = pin.computeFrameJacobian(robot.model, data, x.q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    assert np.abs(plant.jacobian() - J).max() < 1e-10
    plate = plant.data.qpos[plant.mj.joint("hybridgen_plate_slide").qposadr[0]]
    assert plate == pytest.approx(10.0 / ms.PLATE[1], rel=0.02)
    f_c, contacts = plant.wrench()
    assert contacts == 1 and f_c[:3] @ n == pytest.approx(10.0, rel=0.02), f_c
    assert np.abs(f_c[3:]).max() < 1e-3, f_c


def test_frictionless_push_holds_the_force_on_the_sprung_plate(panda_push):
    """mu = 0: with u_m the S1 coordinates of the motion command the generated controller (13)
    holds 15 N on the plate it does not model to 0.1 N (20 ms means; measured 0.032 N, the OSC
    0.22 N, the impedance 0.32 N), no worse than the better baseline, and the slide to 0.5 mm
    (measured 0.013 mm); the plate rests at 15 N / 2000 N/m = 7.5 mm under every controller;
    contact never lost. As push_scenario runs it (u_m = T1^T a_cmd) the plate's deflection
    leaks into the motion channel: a 7.7 mm path error and 2.7 degrees of tilt (measured),
    the force still held."""
    runs = _runs(panda_push, 0.0)
    f = {c: r.figures for c, r in runs.items()}
    better = min(f["osc"]["force_error_mean"], f["impedance"]["force_error_mean"])
    assert f["generated_s1"]["force_error_mean"] < min(0.1, better), f
    assert f["generated_s1"]["path_error_max"] < 5e-4, f["generated_s1"]
    assert f["generated_s1"]["path_error_mean"] <= min(f["osc"]["path_error_mean"],
                                                       f["impedance"]["path_error_mean"]), f
    for c, run in runs.items():
        assert f[c]["contact_loss"] == 0.0, (c, f[c])
        assert run.log["plate"][-1] == pytest.approx(ms.F_PUSH / ms.PLATE[1], abs=5e-4), c
    leak = f["generated"]
    assert leak["force_error_mean"] < 0.1, leak
    assert 6e-3 < leak["path_error_mean"] < 9e-3, leak
    assert 2.0 < np.degrees(leak["orientation_error_max"]) < 3.5, leak


def test_push_with_friction_recorded(panda_push):
    """mu = 0.3: MuJoCo's soft contact drops the sliding sphere tip in 5-20 % of the ticks
    under every controller (measured 9-12 %), and the generated controller misses 15 N by
    2-5 N (measured 3.1-3.3 N) where the impedance baseline misses by 0.7 N and the OSC by
    2.0 N: worse than the better baseline (documented failure). The path (S1 coordinates):
    with the last tick's Phi^r (T2 u_f - f_meas) fed forward (docs/004 "Friction at the
    tip": the plate's a2 and the friction's -Phi11 f1^c, from the MuJoCo wrench) within 1 mm
    (measured 0.16 mean, 0.6 mm max), below both baselines' (impedance 2.1 / 3.7 mm) and
    below a tenth of the run without it (measured 3.8 / 7.4 mm: the friction's Phi11 f1^c in
    the motion channel)."""
    task, module = panda_push
    f = {c: r.figures for c, r in _runs(panda_push, 0.3).items()}
    for c in ms.CONTROLLERS:
        assert 0.05 < f[c]["contact_loss"] < 0.2, (c, f[c])
    for c in ("generated", "generated_s1"):
        assert 2.0 < f[c]["force_error_mean"] < 5.0, (c, f[c])
        assert f[c]["force_error_mean"] > 2 * f["impedance"]["force_error_mean"], f
    assert f["impedance"]["force_error_mean"] < 1.0, f["impedance"]
    fed = f["generated_s1"]
    assert fed["path_error_max"] < 1e-3, fed
    assert fed["path_error_mean"] < min(f["osc"]["path_error_mean"],
                                        f["impedance"]["path_error_mean"]), f
    unfed = ms.push(module, task, "generated_s1", 0.3, False, HORIZON,
                    plate_feedforward=False).figures
    assert fed["path_error_mean"] < 0.1 * unfed["path_error_mean"], (fed, unfed)


def test_bad_input(panda_push):
    task, module = panda_push
    with pytest.raises(ValueError, match="controller"):
        ms.push(module, task, "pid", duration=0.01)
    with pytest.raises(ValueError, match="face-vertex"):
        ms.push(module, load_task(ROOT / "tasks" / "panda_plane.toml"), "osc", duration=0.01)
    with pytest.raises(ValueError, match="plate_sensor"):
        ms.push(module, task, "generated_s1", duration=0.01, plate_sensor="alpha")


@pytest.fixture(scope="module")
def ur5_sphere():
    return load_task(ROOT / "tasks" / "ur5_sphere.toml"), load(ROOT / "generated" / "ur5_sphere")


SPHERE_HORIZON = 1.7  # s: 2 N by 0.2 s, alpha moving at 0.3 rad/s from 0.5 s


def test_sphere_frictionless_drifts_off_the_tie_and_the_virtual_tie_holds_it(ur5_sphere):
    """001 Example 2 on a real, frictionless sphere. Before (the paper's law, documented
    failure): cole_control holds 2 N to 0.05 N (20 ms means; measured 0.006 N, the OSC 0.016 N,
    the impedance 0.12 N), but the surface's tie of the tool's orientation to the contact point
    is no physical constraint here: the two tie directions are force-controlled at zero with
    nothing to push against, so the tip slides along the sphere away from phi(u_d) while u
    (read from the orientation) tracks. The path error grows (measured 0.17 mm at 1.0 s,
    6.3 mm at 1.7 s); the OSC stays within 1.5 mm (measured 0.84 mm), the impedance within 3 mm
    (measured 2.4 mm). After (``virtual_tie``: lambda_d on the tie columns the reaction of a
    spring-damper on the tie's violation, scaled by the tie's inertia): the path error stays
    below 1.5 mm and at 1.7 s below 0.5 mm (measured 0.84 mm max, the velocity step at 0.5 s;
    0.05 mm at 1.7 s), within 1.5 times the OSC's largest, and 2 N is held to 0.01 N
    (measured 0.001 N), better than both baselines."""
    task, module = ur5_sphere
    runs = {c: ms.sphere(module, task, c, 0.0, False, SPHERE_HORIZON)
            for c in ms.SPHERE_CONTROLLERS}
    f = {c: r.figures for c, r in runs.items()}
    for c in f:
        assert f[c]["time"] == pytest.approx(SPHERE_HORIZON) and f[c]["contact_loss"] == 0.0, f
        assert f[c]["refusals"] == 0, f
    assert f["generated"]["force_error_mean"] < 0.05, f["generated"]
    assert f["generated"]["force_error_mean"] <= 2 * f["osc"]["force_error_mean"], f
    end = round(SPHERE_HORIZON / 1e-3) - 1
    log = runs["generated"].log
    at = {s: float(log["path_error"][i]) for s, i in ((1.0, 1000), (SPHERE_HORIZON, end))}
    assert at[1.0] < 1e-3 and at[SPHERE_HORIZON] > 3e-3, at
    assert f["osc"]["path_error_max"] < 1.5e-3 and f["impedance"]["path_error_max"] < 3e-3, f
    tie = f["generated_tie"]
    assert tie["path_error_max"] < min(1.5e-3, 1.5 * f["osc"]["path_error_max"]), f
    assert float(runs["generated_tie"].log["path_error"][end]) < 5e-4, tie
    assert tie["force_error_mean"] < min(0.01, f["osc"]["force_error_mean"],
                                         f["impedance"]["force_error_mean"]), f
    # frictionless, the measured tie-column wrench fed forward is near zero: the tie's figures
    friction = f["generated_tie_friction"]
    assert friction["path_error_max"] < min(1.5e-3, 1.5 * f["osc"]["path_error_max"]), f
    assert friction["force_error_mean"] < 0.01, friction


def test_sphere_with_friction_the_tie_lags_by_the_friction_over_its_stiffness(ur5_sphere):
    """001 Example 2 at mu = 0.3, 1.7 s. ``generated_tie``: the tip's friction, mu f_d =
    0.6 N along the path, lands on the first tie column of B (lambda_1 = -0.59 N at u = 0),
    which only the virtual tie's spring k_p G^-1 resists: c = G lambda_1 / k_p = 0.52 mm
    (G_11 = 0.35 kg^-1 from the generated dynamics; 0.55 mm with G_12's share across the
    path), plus u's own lag (0.08 mm): 0.63 mm, measured 0.63 mm, twice the OSC's 0.32 mm.
    ``generated_tie_friction`` feeds the measured tie-column wrench forward (k_t = 1, R3's
    compensation on the force range): c's equilibrium is 0 and the path error falls below
    half the OSC's (measured 0.13 mm) and a third of the tie's. The force error is not
    removed (documented miss): 75-78 % of the ticks without a contact point under every
    controller (MuJoCo's soft contact hops the 5 mm tip), the 20 ms-mean force error above the
    OSC's under both tie laws (measured 0.34 and 0.36 N against 0.30 N)."""
    task, module = ur5_sphere
    f = {c: ms.sphere(module, task, c, 0.3, False, SPHERE_HORIZON).figures
         for c in ("generated_tie", "generated_tie_friction", "osc")}
    for c, g in f.items():
        assert g["time"] == pytest.approx(SPHERE_HORIZON) and g["refusals"] == 0, (c, g)
        assert 0.6 < g["contact_loss"] < 0.9, (c, g)
    tie, friction, osc = (f[c]["path_error_mean"]
                          for c in ("generated_tie", "generated_tie_friction", "osc"))
    assert 0.45e-3 < tie < 0.8e-3 and tie > 1.5 * osc, f
    assert friction < min(0.5 * osc, tie / 3), f
    for c in ("generated_tie", "generated_tie_friction"):
        assert f[c]["force_error_mean"] > f["osc"]["force_error_mean"], f


@pytest.fixture(scope="module")
def ur5_parallel():
    return load_task(ROOT / "tasks" / "ur5_parallel.toml")


def test_parallel_plane_frictionless_force_regulated_position_yields(ur5_parallel):
    """002 on MuJoCo (a plate on a 10^4 N/m spring, stiff tip contact, frictionless): the
    generated inverse-dynamics law (17) on the circle (2 s) and the PID regulator (48) to the
    set point (3 s) regulate 10 N (last 0.5 s, 20 ms means: measured 0.002 and 0.023 N;
    below 0.05 and 0.1 N) while the tool's normal position settles at f_d / k = 1 mm (to
    10 %; measured 1.00 mm), not at x_d 5 mm and 2 cm behind the plane: the plane yields as
    (44) says; the plate's spring reads 1 mm (to 2 %). In-plane error below 0.2 mm (measured
    0.007 and 0.001 mm; the OSC 0.007 mm). The impedance baseline, without force feedback,
    misses by more than ten times the generated law's error (measured 0.88 N)."""
    runs = {c: ms.parallel_plane(ur5_parallel, c, "circle", 0.0, True, 2.0)
            for c in ("inverse_dynamics", "osc", "impedance")}
    runs["pid"] = ms.parallel_plane(ur5_parallel, "pid", "set_point", 0.0, True, 3.0)
    f = {c: r.figures for c, r in runs.items()}
    for c, limit in (("inverse_dynamics", 0.05), ("pid", 0.1)):
        g = f[c]
        assert g["refusals"] == 0 and g["contact_loss"] == 0.0, (c, g)
        assert g["force_final"] < limit, (c, g)
        assert g["normal_final"] == pytest.approx(10.0 / ms.PARALLEL_PLATE[1], rel=0.1), g
        assert g["behind"] > 4 * g["normal_final"], g
        assert g["plate_final"] == pytest.approx(10.0 / ms.PARALLEL_PLATE[1], rel=0.02), g
        assert g["tangent_final"] < 2e-4, (c, g)
    assert f["impedance"]["force_final"] > 10 * f["inverse_dynamics"]["force_final"], f


def test_parallel_plane_with_friction_the_force_integral_gives_up_the_position(ur5_parallel):
    """002 at mu = 0.3 (MuJoCo's default contact, 2 s; documented failure): the laws never
    see n, so the friction in the plane is a force error like any other, and the integral of
    Delta f takes it up against the position loop. The PID regulator stops 5-20 mm short of
    the set point (measured 11.7 mm: k_I int(Delta f) along the plane balances k_P Delta x)
    where the OSC and the impedance, whose force loop acts along n only, reach it within
    1 mm; its normal force is still regulated (below 0.5 N; measured 0.26 N, still
    converging). On the circle the inverse-dynamics law's in-plane error is more than twice
    the OSC's (measured 2.8 against 0.94 mm mean) while its force error is smaller than both
    baselines' (0.43 N against 0.58 and 0.84 N); the sliding tip loses contact in 5-20 % of
    the ticks under every controller (measured 10 %)."""
    pid = {c: ms.parallel_plane(ur5_parallel, c, "set_point", 0.3, False, 2.0).figures
           for c in ("pid", "osc", "impedance")}
    assert 5e-3 < pid["pid"]["tangent_final"] < 2e-2, pid["pid"]
    assert pid["pid"]["force_final"] < 0.5, pid["pid"]
    for c in ("osc", "impedance"):
        assert pid[c]["tangent_final"] < 1e-3, (c, pid[c])
    circle = {c: ms.parallel_plane(ur5_parallel, c, "circle", 0.3, False, 2.0).figures
              for c in ("inverse_dynamics", "osc", "impedance")}
    g = circle["inverse_dynamics"]
    assert g["path_error_mean"] > 2 * circle["osc"]["path_error_mean"], circle
    assert g["force_error_mean"] < min(circle["osc"]["force_error_mean"],
                                       circle["impedance"]["force_error_mean"]), circle
    for c, h in circle.items():
        assert 0.05 < h["contact_loss"] < 0.2, (c, h)
    with pytest.raises(ValueError, match="reference"):
        ms.parallel_plane(ur5_parallel, "osc", "square", duration=0.01)
    with pytest.raises(ValueError, match="ur5_parallel"):
        ms.parallel_plane(load_task(ROOT / "tasks" / "ur5_sphere.toml"), "osc", duration=0.01)


def test_crank_motion_control_tracks_and_the_model_predicts_mujoco():
    """003's crank on MuJoCo (a hinge body, I_c = 0.05 kg m^2, b_c = 0.2 N m s, welded to
    tool0 through a free vertical hinge), 1.5 s of the quintic rise: motion_control (22)
    tracks theta_des to 1 mrad (measured 0.05 mrad) where the OSC and the impedance, which do
    not model the crank, lag by more than 20 times as much (measured 11 mrad: 1.3 mm at the
    handle), and keeps the reactions lambda_R below 0.05 (measured 0.004 N; the OSC 0.32,
    the impedance 1.5). 003's split holds on MuJoCo's plant: the active torque (23) the law
    takes, B_E a_D,ref + n_E, is the crank's constraint torque in MuJoCo to 5 mN m (measured
    0.6 of 0.31 N m), and the generated coupled_dynamics ((10)-(11)) predicts MuJoCo's crank
    acceleration to 1 % of its largest under every controller's torques (measured 0.2 %:
    the Euler step's implicit hinge damping b_c h / I_c and the tick's mean acceleration;
    with MuJoCo's default solimp on the weld 0.6 % under the OSC's, 3.2 % under the
    impedance's, which leaves 1.5 N of reactions; docs/mujoco.md), lambda_A to 1 mN m
    (measured 0.25)."""
    task = load_task(ROOT / "tasks" / "ur5_crank.toml")
    module = load(ROOT / "generated" / "ur5_crank")
    f = {c: ms.crank(module, task, c, 1.5).figures for c in ms.CRANK_CONTROLLERS}
    g = f["motion_control"]
    assert g["refusals"] == 0 and g["time"] == pytest.approx(1.5), g
    assert g["e_D_max"] < 1e-3, g
    for c in ("osc", "impedance"):
        assert f[c]["e_D_max"] > 20 * g["e_D_max"], f
        assert f[c]["lambda_R_max"] > 0.1, (c, f[c])
    assert g["lambda_R_max"] < 0.05 and g["lambda_A_gap"] < 5e-3, g
    for c, h in f.items():
        assert h["model_acc_gap"] < 0.01 * h["acc_max"], (c, h)
        assert h["model_lambda_A_gap"] < 1e-3, (c, h)
    with pytest.raises(ValueError, match="controller"):
        ms.crank(module, task, "force_control", duration=0.01)
    with pytest.raises(ValueError, match="ur5_crank"):
        ms.crank(module, load_task(ROOT / "tasks" / "ur5_sphere.toml"), "osc", duration=0.01)


def test_figure8_frictionless_like_the_osc(panda_push):
    """001 Example 3 on a real frictionless plane, 2 s (the figure 8 from 0.5 s): a plane
    contact, no tie of orientation to position, and cole_control does what the paper claims:
    1 N held to 0.01 N (measured 0.001 N mean, the OSC 0.002 N) and the path within 1.5 times
    the OSC's mean error (measured 0.25 and 0.26 mm; both 2.8 mm at the figure's start, a
    velocity step); the impedance baseline misses by 0.1-1 N (measured 0.33 N) and loses the
    plane in 5-30 % of the ticks (measured 14 %), the others never."""
    task = load_task(ROOT / "tasks" / "ur5_figure8.toml")
    module = load(ROOT / "generated" / "ur5_figure8")
    f = {c: ms.figure8(module, task, c, 0.0, False, 2.0).figures
         for c in ("generated", "osc", "impedance")}
    for c in ("generated", "osc"):
        assert f[c]["force_error_mean"] < 0.01 and f[c]["contact_loss"] == 0.0, (c, f[c])
        assert f[c]["time"] == pytest.approx(2.0) and f[c]["refusals"] == 0, (c, f[c])
    assert f["generated"]["path_error_mean"] < 1.5 * f["osc"]["path_error_mean"], f
    assert f["generated"]["path_error_max"] < 4e-3, f["generated"]
    assert 0.1 < f["impedance"]["force_error_mean"] < 1.0, f["impedance"]
    assert 0.05 < f["impedance"]["contact_loss"] < 0.3, f["impedance"]
    with pytest.raises(ValueError, match="figure 8"):
        ms.figure8(module, panda_push[0], "osc", duration=0.01)


def test_rod_frictionless_like_the_osc(panda_push):
    """000 Fig. 1 on real faces, frictionless, 1.3 s (the motion from 0.5 s): the generated
    tick holds both contact forces like the OSC (worst contact's 20 ms-mean error measured
    0.027 N for both over 3 s; here below 0.1 N and within 1.5 times the OSC's) and the path
    within 1.5 times the OSC's (measured 0.023 N both here); the impedance baseline misses by
    more than 0.5 N (measured 2.4 N here, 1.7 N over 3 s); both contacts kept by all three."""
    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    module = load(ROOT / "generated" / "panda_rod")
    f = {c: ms.rod(module, task, c, 0.0, False, 1.3).figures
         for c in ("generated", "osc", "impedance")}
    for c in f:
        assert f[c]["contact_loss"] == 0.0 and f[c]["time"] == pytest.approx(1.3), (c, f[c])
    g, osc = f["generated"], f["osc"]
    assert g["refusals"] == 0 and g["force_error_mean"] < 0.1, g
    assert g["force_error_mean"] < 1.5 * osc["force_error_mean"], f
    assert g["path_error_mean"] < 1.5 * osc["path_error_mean"], f
    assert f["impedance"]["force_error_mean"] > 0.5, f["impedance"]
    with pytest.raises(ValueError, match="two face-vertex"):
        ms.rod(module, panda_push[0], "osc", duration=0.01)


def test_rod_tick_is_the_four_calls_on_the_current_pose(monkeypatch):
    """The rod scene's one tick_000_pd_lambda call a tick, replayed on every tick of 0.8 s
    with mu = 0.3 (the motion from 0.5 s, slip and contact loss): the four calls it replaced,
    contact -> contact_dynamics (Lambda_0) -> force_loop -> decoupled_control with
    A = Lambda_0, B = inv(Lambda_0) and the pose error on this tick's q (Pinocchio), give the
    same torque and z to 1e-12 relative; and the scene's own pose error (``_run``'s e, from
    ``MujocoPlant.placement``) is the one on this tick's q to 1e-12 (m, rad): the plant's
    poses are of the current q after a step (before, mj_step's pose lagged q by a 0.5 ms
    substep and the two differed by up to 2.4e-4; docs/mujoco.md)."""
    import pinocchio as pin

    from hybridgen.runtime.scenarios import mujoco_contact as mc  # the rod scene's gains
    from hybridgen.runtime.scenarios.common import pose_error

    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    module = load(ROOT / "generated" / "panda_rod")
    ticks = []
    run = ms._run
    damping = []

    def recording(plant, task, controller, desired, generated, duration, scene, d_0, **kw):
        def tick(t, x, f_meas, s, e):
            tau = generated(t, x, f_meas, s, e)
            ticks.append((x, f_meas, s, e, tau))
            return tau
        damping.append(d_0)
        return run(plant, task, controller, desired, tick, duration, scene, d_0, **kw)

    monkeypatch.setattr(ms, "_run", recording)
    assert ms.rod(module, task, "generated", 0.3, False, 0.8).figures["refusals"] == 0
    model, data = task.robot.model, task.robot.model.createData()
    zeros6, zeros66, z = np.zeros(6), np.zeros((6, 6)), np.zeros(2)
    worst, lag = 0.0, 0.0
    for x, f_meas, s, e_mujoco, tau in ticks:
        c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
        geometry = {"N": c["N"], "T": c["T"], "T_dot_beta": c["T_dot_beta"]}
        L0 = module["contact_dynamics"](q=x.q, q_dot=x.v, f=zeros6, **geometry, Phi_e=zeros66,
                                        b_e=zeros6)["Lambda_0"]
        pin.framesForwardKinematics(model, data, x.q)
        e = pose_error(s.p_d, s.R_d, data.oMf[task.robot.frame_id].homogeneous)
        fl = module["force_loop"](f_meas=f_meas, theta=c["theta"], N=c["N"], Lambda_0o=zeros66,
                                  alpha_d=s.alphas, z=z, k_p=np.full(2, mc.FORCE_KP),
                                  k_i=np.full(2, mc.FORCE_KI), dt=np.array([mc.DT]))
        u = s.a_d + mc.K_V * (s.v_d - c["theta"]) + mc.K_P * e - c["T_dot_beta"]
        ref = module["decoupled_control"](
            q=x.q, q_dot=x.v, **geometry, Phi_e=zeros66, b_e=zeros6, A=L0,
            B=np.linalg.inv(L0), theta_dot_prime_u=u, f_c_u=fl["f_c_u"],
            tau_0=-damping[0] * x.v)["tau"]
        worst = max(worst, rel_err(tau, ref))
        lag = max(lag, float(np.abs(e_mujoco - e).max()))
        z = fl["z_next"]
    assert len(ticks) == 800
    assert damping == [mc.TAU_0]  # null_damping_gain at the rod's start: the Panda's figure
    assert worst < 1e-12, worst
    assert lag < 1e-12, lag


def test_sphere_bad_input(ur5_sphere, panda_push):
    task, module = ur5_sphere
    with pytest.raises(ValueError, match="controller"):
        ms.sphere(module, task, "generated_s1", duration=0.01)
    with pytest.raises(ValueError, match="surface"):
        ms.sphere(module, panda_push[0], "osc", duration=0.01)


def test_spring_plate_force_control_and_the_penetration_it_reads_as_travel():
    """003's spring plate on MuJoCo (a pad on the task's 2 kg, 40 N s/m, 2000 N/m plate on a
    slide joint), frictionless, 1.5 s: 10 N ramped in, then the 2 cm/s line. On the stiff
    contact force_control (20) holds 10 N to 0.02 N (20 ms means; measured 0.002 N, the OSC
    0.16 N, the impedance 0.006 N), no worse than the better baseline, and the plate moves by
    its own dynamics under lambda_A,ref (21) to 20 um (measured 3 um). On MuJoCo's default
    contact (documented failure) the tool's pose, which Gamma ties rigidly to the plate,
    reads the contact's penetration as plate travel (0.1-0.2 mm; measured 0.15 mm, 0.3 N of
    spring force the plate does not have) and (20), a proportional force loop, keeps the
    error: 0.05-0.3 N (measured 0.13 N), more than the impedance's (0.011 N) and the
    stiff contact's. The path within 1 mm under all (measured 0.38 mm, the impedance 0.66 mm:
    the line's start). ``force_control_pi`` (an outer integral on lambda_A,des at k_I = 5
    s^-1) reads the same travel but removes the constant model error Delta at the rate k_I:
    from 0.2 s its mean over 0.5-1.5 s is (0.13 N) (e^-1.5 - e^-6.5) / (k_I 1 s) = 0.006 N
    (measured 0.0055 N default, 0.0005 N stiff); below 0.02 N and both baselines' on both
    contacts."""
    task = load_task(ROOT / "tasks" / "ur5_spring_plate.toml")
    module = load(ROOT / "generated" / "ur5_spring_plate")
    f = {(c, stiff): ms.spring_plate(module, task, c, 0.0, stiff, 1.5).figures
         for stiff in (True, False) for c in ms.SPRING_PLATE_CONTROLLERS}
    for key, g in f.items():
        assert g["time"] == pytest.approx(1.5) and g["contact_loss"] == 0.0, (key, g)
        assert g["path_error_max"] < 1e-3 and g["refusals"] == 0, (key, g)
    stiff = f["force_control", True]
    assert stiff["force_error_mean"] < min(0.02, f["osc", True]["force_error_mean"],
                                           f["impedance", True]["force_error_mean"]), f
    assert stiff["w_own_gap"] < 2e-5 and stiff["w_read_gap"] < 2e-5, stiff
    soft = f["force_control", False]
    assert 1e-4 < soft["w_read_gap"] < 2e-4, soft
    assert 0.05 < soft["force_error_mean"] < 0.3, soft
    assert soft["force_error_mean"] > 5 * f["impedance", False]["force_error_mean"], f
    assert soft["force_error_mean"] > 10 * stiff["force_error_mean"], f
    for contact in (True, False):
        pi = f["force_control_pi", contact]
        assert pi["force_error_mean"] < min(0.02, f["osc", contact]["force_error_mean"],
                                            f["impedance", contact]["force_error_mean"]), f
        assert pi["w_read_gap"] == pytest.approx(f["force_control", contact]["w_read_gap"],
                                                 rel=0.05, abs=1e-6), f
    with pytest.raises(ValueError, match="controller"):
        ms.spring_plate(module, task, "motion_control", duration=0.01)
    with pytest.raises(ValueError, match="ur5_spring_plate"):
        ms.spring_plate(module, load_task(ROOT / "tasks" / "ur5_crank.toml"), "osc",
                        duration=0.01)


def test_spring_plate_hop_the_force_integral_runs_through_the_flights():
    """003's spring plate at mu = 0.3 on the stiff contact, 1.5 s: the sliding pad hops
    (35-45 % of the ticks without contact under every controller). The
    contact force's mean over a hop cycle equals the mean press (the tool's normal momentum
    returns), so the integral of lambda_A,des - lambda_A,m over every tick, the flights'
    lambda_A,m = 0 included, is the impulse deficit: ``force_control_pi`` holds the 20 ms-mean
    force closer than the paper's proportional (20) (measured 0.62 against 0.84 N; 2.5 s over
    four starts 0.65 +- 0.03 against 1.26 +- 0.49 N), its integral term bounded well inside
    its clamp (the press, 10 N; measured 0.99 N)."""
    task = load_task(ROOT / "tasks" / "ur5_spring_plate.toml")
    module = load(ROOT / "generated" / "ur5_spring_plate")
    runs = {c: ms.spring_plate(module, task, c, 0.3, True, 1.5)
            for c in ("force_control", "force_control_pi")}
    f = {c: r.figures for c, r in runs.items()}
    for c, g in f.items():
        assert g["time"] == pytest.approx(1.5) and g["refusals"] == 0, (c, g)
        assert 0.3 < g["contact_loss"] < 0.5, (c, g)
    assert f["force_control_pi"]["force_error_mean"] < (
        0.85 * f["force_control"]["force_error_mean"]), f
    integral = np.abs(runs["force_control_pi"].log["integral"]).max()
    assert 0.1 < integral < 0.3 * ms.SPRING_PLATE_PRESS, integral
