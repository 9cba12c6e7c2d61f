"""Issue 14's measurement on MuJoCo (runtime/scenarios/mujoco_contact.py), short horizons:
2 s simulated, touchdown at 0.5 s, 0.8 s of the 10 cm line's slide at 5 cm/s. The full run
(line, pause, 3 cm circle; every scene and baseline) is ``mujoco_contact.main`` (docs/mujoco.md).

The frictionless table is the papers' contact: there the generated panda_plane controller must
hold 10 N to 0.05 N (20 ms means) while sliding. With friction it does not, and these tests
record what it does (figures within generous bounds of the measured ones, so a change shows),
next to the Khatib OSC baseline in the same scene. The real-contact tick (``real``,
tick_000_real, docs/real-contact.md) must keep the tool flat where the paper's law tips, with
force and path errors no worse than the better baseline, and hand a lost contact over."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios import mujoco_contact as mc

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 2.0  # s


@pytest.fixture(scope="module")
def panda_plane():
    return load_task(ROOT / "tasks" / "panda_plane.toml"), load(ROOT / "generated" / "panda_plane")


def _run(panda_plane, controller: str, scene: str) -> dict[str, float]:
    task, module = panda_plane
    figures = mc.slide(module, task, controller, mc.SCENES[scene], scene, HORIZON,
                       plant_params=mc.SCENE_PLANT.get(scene)).figures
    assert all(np.isfinite(v) for k, v in figures.items() if k != "tip_1deg_at"), figures
    return figures


def test_path_velocity_and_acceleration_are_its_derivatives():
    """The slide's offset, velocity and acceleration (a line, a pause, a circle) against
    central differences of the offset (h = 1e-5 s): to 1e-6 m/s and 1e-3 m/s^2 (the second
    difference's round-off); rest at the start, at the line's end and after the circle, which
    closes on the line's end with radius 1.5 cm."""
    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])
    path = mc.Path2D(a, b)
    h = 1e-5
    for t in np.linspace(0.0, path.duration, 997)[1:-1]:
        p, v, acc = path.at(t)
        p_plus, v_plus, _ = path.at(t + h)
        p_minus, v_minus, _ = path.at(t - h)
        assert np.abs((p_plus - p_minus) / (2 * h) - v).max() < 1e-6, t
        assert np.abs((v_plus - v_minus) / (2 * h) - acc).max() < 1e-3, t
    line_end = mc.LINE * a
    assert np.allclose(path.at(path.line_time)[0], line_end, atol=1e-15)
    for t in (0.0, path.line_time, path.duration):
        assert np.abs(path.at(t)[1]).max() < 1e-12
    assert np.allclose(path.at(path.duration)[0], line_end, atol=1e-12)
    p_mid = path.at(path.line_time + mc.PAUSE + path.circle_time / 2)[0]
    assert np.linalg.norm(p_mid - line_end) == pytest.approx(mc.CIRCLE, abs=1e-12)


def test_frictionless_slide_holds_the_force_like_the_osc(panda_plane):
    """mu = 0: the generated controller's 20 ms-mean force error < 0.05 N while sliding
    (measured 0.005 N mean, 0.017 N max; the full slide 0.001 N), path error < 0.1 mm, tilt
    < 0.01 degrees, contact never lost, no refusal; the OSC baseline likewise (0.003 N); the
    impedance baseline, without force feedback, misses by 0.1-1 N (measured 0.24 N)."""
    generated = _run(panda_plane, "generated", "mu=0")
    osc = _run(panda_plane, "osc", "mu=0")
    impedance = _run(panda_plane, "impedance", "mu=0")
    for f in (generated, osc):
        assert f["force_error_mean"] < 0.05 and f["force_error_max"] < 0.1, f
        assert f["path_error_max"] < 1e-4 and np.degrees(f["tilt_max"]) < 0.01, f
        assert f["contact_loss"] == 0.0 and f["slide_time"] == pytest.approx(0.8, abs=2e-3), f
        assert f["touchdown_overshoot"] < 0.1, f
    assert generated["refusals"] == 0
    assert 0.1 < impedance["force_error_mean"] < 1.0, impedance


def test_unmodelled_payload_frictionless(panda_plane):
    """mu = 0 with 0.5 kg at the tool that no controller models: the force loop's integrator
    takes the weight; 20 ms-mean error < 0.1 N over the first 0.96 s of slide (measured
    0.051 N; 0.014 N over the full slide), path error < 0.5 mm."""
    f = _run(panda_plane, "generated", "mu=0, +0.5 kg payload")
    assert f["force_error_mean"] < 0.1 and f["path_error_max"] < 5e-4, f


@pytest.mark.parametrize("scene, force_mean, tip_at", [("mu=0.3", 2.60, 0.10),
                                                       ("mu=1 (MuJoCo's default)", 3.72, 0.09)])
def test_friction_tips_the_generated_controller(panda_plane, scene, force_mean, tip_at):
    """With friction the generated controller tips (docs/mujoco.md: friction couples into the
    force-controlled tilts, which have no stiffness or damping): it tilts past 1 degree
    ~0.1 s into the slide (measured 0.10 s at mu = 0.3, 0.09 s at mu = 1) and past 45 degrees
    before 0.8 s (the run stops), with 20 ms-mean force errors of measured 2.6 N and 3.7 N
    (asserted within a factor 3). The OSC baseline in the same scene holds the tool within
    10 degrees and runs the whole horizon with a smaller force error."""
    generated = _run(panda_plane, "generated", scene)
    osc = _run(panda_plane, "osc", scene)
    assert force_mean / 3 < generated["force_error_mean"] < 3 * force_mean, generated
    assert tip_at / 3 < generated["tip_1deg_at"] < 3 * tip_at, generated
    assert generated["slide_time"] < 0.75 and np.degrees(generated["tilt_max"]) > 40, generated
    assert osc["slide_time"] == pytest.approx(0.8, abs=2e-3), osc
    assert np.degrees(osc["tilt_max"]) < 10 and osc["force_error_mean"] < generated[
        "force_error_mean"], osc


def test_friction_lands_on_the_force_controlled_tilts(panda_plane):
    """Why friction tips the tool (docs/mujoco.md): law (21) gives f_c = Omega_f(A) f_c_u -
    Omega_f(Lambda_0) f_fr, Omega_f(Lambda_0) = N (N^T Lambda_0^-1 N)^-1 N^T Lambda_0^-1.
    At the start pose, from Pinocchio's M and J (independent of the generated code) and the
    generated N: a unit tangential force along the tool's x or y puts 0.16-0.19 N m on the
    couple about the other tilt axis (asserted 0.1-0.3 N m per N), which panda_plane
    force-controls at zero; with A = Lambda_0 the same projection of a wrench in range(N)
    is the identity (to 1e-12)."""
    import pinocchio as pin

    task, module = panda_plane
    model = task.robot.model
    data = model.createData()
    q, v = mc.Q0, np.zeros(model.nv)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    J = pin.computeFrameJacobian(model, data, q, task.robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    N = module["contact"](q=q, q_dot=v, v_e=np.zeros(6))["N"]
    R = data.oMf[task.robot.frame_id].rotation
    Lam_inv = J @ np.linalg.solve(M, J.T)
    Omega = N @ np.linalg.solve(N.T @ Lam_inv @ N, N.T @ Lam_inv)
    for axis, other in ((0, 1), (1, 0)):
        couple = R.T @ (Omega @ np.concatenate([R[:, axis], np.zeros(3)]))[3:]
        assert 0.1 < abs(couple[other]) < 0.3, couple
    assert np.abs(Omega @ N - N).max() < 1e-12


@pytest.mark.parametrize("scene, force_margin", [("mu=0.3", 1.0),
                                                 ("mu=0.3, stiff contact", 1.05),
                                                 ("mu=1 (MuJoCo's default)", 1.0),
                                                 ("mu=0.3, menagerie Panda parameters", 1.0)])
def test_real_contact_tick_keeps_the_tool_flat(panda_plane, scene, force_margin):
    """tick_000_real (normal damping K_V m_n, stiffness and its critical damping on the tilts,
    friction compensation, no held object) in the scenes where the paper's law tips within
    0.1 s, and on the Menagerie Panda's joint armature and damping (a model mismatch): the
    whole horizon slid, the tilt below 0.2 degrees (measured <= 0.03), the mean path error no
    worse than the better of the OSC and impedance baselines in the same run and the 20 ms-mean
    force error no worse than force_margin times theirs (measured over this horizon: mu = 0.3
    0.628 N, 0.61 mm against the impedance's 0.698 N, 1.16 mm; mu = 1 0.712 N, 1.95 mm against
    the OSC's 1.57 N and the impedance's 2.92 mm; the Menagerie's 0.68 N, 0.82 mm against the
    impedance's 0.72 N, 1.49 mm; with the tilts' earlier 40 N m s/rad 0.573, 1.51 and 0.63 N).
    On the stiff contact, whose force error is the pad's friction-driven hop (87 % of this
    horizon's ticks without a contact point, 80-82 % for the baselines), this horizon gives
    2.33 against the OSC's 2.57 N (the full slide: docs/real-contact.md); 1.05 there, set
    when it gave 2.185 against 2.178 N with the plant's poses a substep behind q, is kept for
    the hop's chaos."""
    real = _run(panda_plane, "real", scene)
    baselines = [_run(panda_plane, c, scene) for c in ("osc", "impedance")]
    assert real["slide_time"] == pytest.approx(0.8, abs=2e-3) and real["refusals"] == 0, real
    assert np.degrees(real["tilt_max"]) < 0.2, real
    assert real["force_error_mean"] <= force_margin * min(
        b["force_error_mean"] for b in baselines), (real, baselines)
    assert real["path_error_mean"] <= min(b["path_error_mean"] for b in baselines), \
        (real, baselines)


def test_real_contact_tick_frictionless_is_the_papers(panda_plane):
    """mu = 0: the real-contact tick holds 10 N like the paper's law (20 ms-mean error within
    10 % + 1e-4 N of the generated controller's, measured 0.0015 against 0.0049 N over the
    horizon; 0.0012 N both over the full slide), path error < 0.1 mm, no contact loss."""
    real = _run(panda_plane, "real", "mu=0")
    paper = _run(panda_plane, "generated", "mu=0")
    assert real["force_error_mean"] <= 1.1 * paper["force_error_mean"] + 1e-4, (real, paper)
    assert real["path_error_max"] < 1e-4 and real["contact_loss"] == 0.0, real


def test_contact_loss_is_handed_over(panda_plane):
    """mu = 0.3, the table dropped 3 mm 0.2 s into the slide: the real-contact tick detects one
    loss (R4), hands the pad to the approach law (2 cm/s) with its integrator frozen and takes
    the contact back: the largest force after the drop is under half the paper's law's
    (measured 21.7 N against 81.8 N, which also winds its integrator up to 0.62 N s and
    tips), |z| stays within z_max, and the tool stays flat. The guarded re-approach (R5: at
    v_touch from where the contact was lost, the desired force ramped again from 0) re-touches
    with a peak (largest force in the 20 ms from the re-touch) below the OSC's (measured
    13.1 N against 38.7 N; 22.0 N, before the plant's pose fix, when the re-approach ran at
    DESCENT and resumed at 10 N)."""
    task, module = panda_plane
    runs = {c: mc.slide(module, task, c, mc.SCENES["mu=0.3"], "mu=0.3", HORIZON, mc.DROP)
            for c in ("real", "generated", "osc")}
    real, paper = runs["real"].figures, runs["generated"].figures
    assert real["drop_retouch_peak"] < runs["osc"].figures["drop_retouch_peak"], (
        real, runs["osc"].figures)
    assert real["losses"] == 1 and np.isfinite(real["drop_recovery"]), real
    assert real["drop_peak_force"] < 0.5 * paper["drop_peak_force"], (real, paper)
    assert real["drop_z_peak"] <= mc.REAL_Z_MAX[0] and real["drop_z_peak"] < paper[
        "drop_z_peak"], (real, paper)
    assert np.degrees(real["tilt_max"]) < 0.2 and real["slide_time"] == pytest.approx(
        0.8, abs=2e-3), real


def test_a_bounce_is_not_a_loss(panda_plane):
    """mu = 1 on the stiff contact: the flat pad hops (friction-driven, ~0.15 mm, every ~20 ms;
    docs/real-contact.md, R4), moving away from the table while its force is gone, which no
    loss explains: the signed rule (drift beyond the surface, not |drift|) hands over 0 times
    (the |drift| rule: 25) and the tilt stays below 0.2 degrees (measured 0.03)."""
    f = _run(panda_plane, "real", "mu=1, stiff contact")
    assert f["losses"] == 0 and np.degrees(f["tilt_max"]) < 0.2, f


def test_menagerie_parameters_override_the_plants_joints(panda_plane):
    """plant_params="menagerie" sets every arm joint's armature to 0.1 kg m^2 and damping to
    1 N m s/rad in the compiled MuJoCo model (the fingers, locked, and the URDF's inertials
    untouched), so M differs from the controllers' model by the armature on its diagonal
    (to 1e-12); an unknown name is refused naming the field."""
    task, _ = panda_plane
    plain = mc.plant_for(task, None)
    menagerie = mc.plant_for(task, None, plant_params="menagerie")
    dofs = [menagerie.mj.joint(f"panda_joint{i}").dofadr[0] for i in range(1, 8)]
    assert np.all(menagerie.mj.dof_armature[dofs] == 0.1)
    assert np.all(menagerie.mj.dof_damping[dofs] == 1.0)
    assert np.array_equal(menagerie.mj.body_mass, plain.mj.body_mass)
    assert np.abs(menagerie.mass_matrix() - plain.mass_matrix() - 0.1 * np.eye(7)).max() < 1e-12
    with pytest.raises(ValueError, match="plant_params"):
        mc.plant_for(task, None, plant_params="menagery")


def test_plot_runs_writes_a_labelled_figure(panda_plane, tmp_path):
    """plot_runs writes a PNG (> 10 kB) for two short runs (0.8 s: touchdown and press)."""
    task, module = panda_plane
    runs = [mc.slide(module, task, c, mc.SCENES["mu=0.3"], "mu=0.3", 0.8)
            for c in ("generated", "real")]
    path = mc.plot_runs(runs, tmp_path / "mu03.png", "mu = 0.3")
    assert path.stat().st_size > 10_000


def test_guarded_approach_slows_to_the_touchdown_speed():
    """The guarded approach's reference speed: DESCENT until GUARD above the expected surface,
    continuous through it, v_touch at and beyond the surface, its rate the derivative of the
    speed along the descent (to 1e-6 by a central difference); v_touch on the stiff contact
    for the Panda's 4.12 kg is TOUCH_SHARE F_D tau_c / (2 m_n) = 1.2 mm/s, capped at DESCENT
    on a soft one."""
    v_t = mc.touchdown_speed(4.12, mc.SCENES["mu=0.3, stiff contact"])
    assert v_t == pytest.approx(0.5 * 10.0 * 0.002 / (2 * 4.12))
    assert mc.touchdown_speed(0.01, mc.SCENES["mu=0"]) == mc.DESCENT
    assert mc.guarded_approach(0.0, v_t) == (mc.DESCENT, 0.0)
    assert mc.guarded_approach(mc.GAP - mc.GUARD + 1e-12, v_t)[0] == pytest.approx(mc.DESCENT)
    assert mc.guarded_approach(mc.GAP, v_t)[0] == v_t == mc.guarded_approach(mc.GAP + 1e-3, v_t)[0]
    h = 1e-9
    for s in np.linspace(mc.GAP - mc.GUARD, mc.GAP, 7)[1:-1]:
        v, a = mc.guarded_approach(s, v_t)
        dv = (mc.guarded_approach(s + h, v_t)[0] - mc.guarded_approach(s - h, v_t)[0]) / (2 * h)
        assert a == pytest.approx(dv * v, rel=1e-6)


def test_touchdown_mode_overshoot_at_most_the_oscs(panda_plane):
    """Touchdown on the stiff contact (mu = 0.3, touchdown and press only): the real-contact
    tick's touchdown mode (guarded approach, desired force ramped from 0, z = 0) overshoots
    10 N by no more than the Khatib OSC does (measured +0.02 N against +102.0 N), and its
    impact (largest force in the first 20 ms) stays below F_D (measured 6.8 N against the
    OSC's 112.0 N, a sampling-phase reading: docs/real-contact.md, R5)."""
    task, module = panda_plane
    scene = "mu=0.3, stiff contact"
    real, osc = (mc.slide(module, task, c, mc.SCENES[scene], scene, mc.TOUCHDOWN_HORIZON).figures
                 for c in ("real", "osc"))
    assert real["touchdown_overshoot"] <= osc["touchdown_overshoot"], (real, osc)
    assert real["touchdown_impact"] < mc.F_D < osc["touchdown_impact"], (real, osc)


def test_touchdown_tilts_damped_from_the_first_tick(panda_plane):
    """Touchdown on the stiff contact at mu = 1 (touchdown and press, 1.2 s): with the tilts'
    damping held at f_d's through the ramp (``real_gains(..., ramp)``, R1) the overshoot
    stays below 1 % of F_D (measured +0.02 N); a damping that followed the ramp (zero on its
    first tick) gave +3.73 N, one landing while the pad rocked on an edge."""
    task, module = panda_plane
    scene = "mu=1, stiff contact"
    f = mc.slide(module, task, "real", mc.SCENES[scene], scene, mc.TOUCHDOWN_HORIZON).figures
    assert abs(f["touchdown_overshoot"]) < 0.01 * mc.F_D, f


def test_spread_repetitions_differ_and_report_finite_figures(panda_plane):
    """spread's perturbation (the base joint turned by -/+ SPREAD_STEP / 2: the pad starts
    0.23 mm apart in the table's plane) changes a frictional run: two repetitions of the three
    controllers at mu = 1 (1.6 s: touchdown, press, 0.4 s of the line) give finite figures, and
    ``real``'s force errors differ (chaos, not a fixed offset); spread_markdown gives one row
    with mean +- sd for every controller and the verdict against the better baseline. Fewer
    than two repetitions are refused."""
    task, module = panda_plane
    scene = "mu=1 (MuJoCo's default)"
    text = mc.spread_markdown(module, task, 2, (scene,), ("real", "osc", "impedance"), 1.6)
    row = text.splitlines()[-1]
    assert row.startswith(f"| {scene} |") and row.count("±") == 6 and " sd)" in row, text
    assert "nan" not in text and "0.23 mm" in text, text
    runs = mc.spread(module, task, 2, (scene,), ("real",), 1.6)[scene, "real"]
    assert np.all(np.isfinite(runs)) and runs[0, 0] != runs[1, 0], runs
    with pytest.raises(ValueError, match="reps"):
        mc.spread_starts(1)


def test_pyramid_edges_see_the_slip(panda_plane):
    """Why the sliding pad hops (docs/real-contact.md, "Why a flat pad hops"): MuJoCo's
    pyramidal cone gives each contact point four rows J_n +- mu J_t, every one with the
    penetration as its position and the reference acceleration a_ref = -b J_e v - k I r
    (b = 2 / (d_max tau_c)). The pad a few micrometres into the stiff table at mu = 1,
    sliding at 5 cm/s and leaving it at 1 cm/s: the rows' velocities are v_n -+ mu v_t to
    1e-12 (0.06 and -0.04 m/s), the row against the slip reads an approach of mu v_t - v_n
    and its a_ref pushes the pad off at b (mu v_t - v_n) = 42 m/s^2 although the pad is
    already leaving."""
    import mujoco

    from hybridgen.runtime.simulation.integrator import State
    from hybridgen.runtime.simulation.mujoco_plant import Table

    task, _ = panda_plane
    plant = mc.plant_for(task, Table(mu=1.0, stiff=True, gap=-5e-6))
    R0, _ = plant.placement()
    n = R0[:, 2]
    a = np.cross(n, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    v_t, v_n = 0.05, 0.01  # m/s: slip along a, separation (against n)
    twist = np.concatenate([v_t * a - v_n * n, np.zeros(3)])
    plant.set_state(State(mc.Q0, np.linalg.lstsq(plant.jacobian(), twist, rcond=None)[0]))
    d = plant.data
    rows = np.flatnonzero(d.efc_type == mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL)
    assert d.ncon == 4 and rows.size == 16
    K, B, imp, _ = d.efc_KBIP[rows].T
    vel, pos = d.efc_vel[rows], d.efc_pos[rows]
    assert np.allclose(d.efc_aref[rows], -B * vel - K * imp * pos, rtol=0, atol=1e-9)
    dist = np.repeat([d.contact[c].dist for c in range(d.ncon)], 4)
    assert np.all(pos == dist) and np.all(dist < 0), dist
    assert np.allclose(B, 2 / (0.95 * Table(stiff=True).solref[0]), rtol=1e-12)
    for c in range(d.ncon):
        frame = d.contact[c].frame.reshape(3, 3)  # normal (table to pad), t1, t2
        expected = [frame[0] @ twist[:3] + s * frame[i] @ twist[:3]
                    for i in (1, 2) for s in (1.0, -1.0)]
        assert np.allclose(vel[4 * c:4 * c + 4], expected, rtol=0, atol=1e-12)
    against = rows[np.argmin(vel)]
    assert vel.min() == pytest.approx(-(v_t - v_n), abs=1e-12)
    assert d.efc_aref[against] == pytest.approx(B[0] * (v_t - v_n) - K[0] * imp[0] * dist[0],
                                                rel=1e-12)
    assert d.efc_aref[against] > 40.0


@pytest.mark.parametrize("speed, without_contact", [(0.008, (0.0, 0.0)), (0.016, (0.1, 0.5))])
def test_the_hop_starts_with_the_slip_speed(panda_plane, monkeypatch, speed, without_contact):
    """The hop is set by the slip speed, not by the controller's gains: tick_000_real on
    MuJoCo's default contact at mu = 1 (1.6 s: 0.25 s of the line's cruise after its blend)
    keeps every contact tick at 8 mm/s and hops at 16 mm/s (measured 0 % and 31 % of the
    cruise ticks without a contact point; 6 % at 10 mm/s)."""
    task, module = panda_plane
    monkeypatch.setattr(mc, "SPEED", speed)
    scene = "mu=1 (MuJoCo's default)"
    log = mc.slide(module, task, "real", mc.SCENES[scene], scene, 1.6).log
    line = np.flatnonzero(log["phase"] == "line")
    cruise = line[line > line[0] + int(round(1.5 * mc.BLEND / mc.DT))]
    share = float(np.mean(log["contacts"][cruise] == 0))
    assert cruise.size > 200 and without_contact[0] <= share <= without_contact[1], share


def test_the_oscs_mu1_force_figure_comes_with_a_slower_slip(panda_plane):
    """mu = 1, MuJoCo's default contact (docs/real-contact.md, "Why a flat pad hops"): the
    OSC's lower force error comes with a pad that does not keep up with the slide. Over this
    horizon (0.8 s of the line, the reference's mean speed 46.9 mm/s) the OSC's pad moves at
    19.1 mm/s against the real-contact tick's 44.0 mm/s (asserted below 0.6 times), with a
    path error of 14.0 against 1.95 mm (above 4 times), while the real tick keeps 85 % of the
    reference's speed; the full slide: 30.6 against 42.2 mm/s (the path's 44.3 mm/s)."""
    real = _run(panda_plane, "real", "mu=1 (MuJoCo's default)")
    osc = _run(panda_plane, "osc", "mu=1 (MuJoCo's default)")
    reference = mc.SPEED * (0.8 - mc.BLEND / 2) / 0.8  # m/s: the line's mean over 0.8 s
    assert osc["slip_speed_mean"] < 0.6 * real["slip_speed_mean"], (osc, real)
    assert osc["path_error_mean"] > 4 * real["path_error_mean"], (osc, real)
    assert real["slip_speed_mean"] > 0.85 * reference, real


def test_generated_fused_tick_is_the_three_calls(panda_plane):
    """The scene's ``generated`` controller, one tick_000_pd call, is the law it replaced:
    contact -> force_loop (PAD_INERTIA, 0.2, 5 s^-1) -> decoupled_control (21) with A = B = 1
    and theta_dot'_u = a_d + K_V (v_d - theta) + K_P e - T_dot_beta, e = [p_d - p;
    log3(R_d R^T)] on the generated pose of q: tau and z_next to 1e-12 relative on 10 seeded
    states near the start pose (measured 5e-16)."""
    import pinocchio as pin

    task, module = panda_plane
    rng = np.random.default_rng(446)
    z6, z66, eye6 = np.zeros(6), np.zeros((6, 6)), np.eye(6)
    gains = {"k_p": np.full(3, mc.FORCE_KP), "k_i": np.full(3, mc.FORCE_KI),
             "dt": np.array([mc.DT])}
    for _ in range(10):
        q, v = mc.Q0 + rng.uniform(-0.1, 0.1, 7), rng.uniform(-0.5, 0.5, 7)
        oMf = module["dynamics"](q=q, q_dot=v)["oMf"]
        R_d = pin.exp3(rng.normal(size=3) * 0.02) @ oMf[:3, :3]
        p_d = oMf[:3, 3] + rng.normal(size=3) * 1e-3
        v_d, a_d = rng.normal(size=6) * 0.05, rng.normal(size=6) * 0.1
        f_meas, z = rng.normal(size=6), rng.normal(size=3) * 0.1
        alpha_d = np.array([10.0, 0.0, 0.0])
        e = np.concatenate([p_d - oMf[:3, 3], pin.log3(R_d @ oMf[:3, :3].T)])
        c = module["contact"](q=q, q_dot=v, v_e=z6)
        fl = module["force_loop"](f_meas=f_meas, theta=c["theta"], N=c["N"],
                                  Lambda_0o=mc.PAD_INERTIA, alpha_d=alpha_d, z=z, **gains)
        u = a_d + mc.K_V * (v_d - c["theta"]) + mc.K_P * e - c["T_dot_beta"]
        tau = module["decoupled_control"](
            q=q, q_dot=v, N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"], Phi_e=z66, b_e=z6,
            A=eye6, B=eye6, theta_dot_prime_u=u, f_c_u=fl["f_c_u"], tau_0=-mc.TAU_0 * v)["tau"]
        out = module["tick_000_pd"](
            q=q, q_dot=v, v_e=z6, f_meas=f_meas, Lambda_0o=mc.PAD_INERTIA, alpha_d=alpha_d,
            z=z, **gains, Phi_e=z66, b_e=z6, A=eye6, B=eye6, p_d=p_d, R_d=R_d, v_d=v_d,
            a_d=a_d, K_P_pose=np.full(6, mc.K_P), K_V_pose=np.full(6, mc.K_V),
            tau_0=-mc.TAU_0 * v)
        assert np.abs(out["tau"] - tau).max() < 1e-12 * np.abs(tau).max()
        assert np.abs(out["z_next"] - fl["z_next"]).max() < 1e-12
