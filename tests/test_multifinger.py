"""Paper 001 Sec. 5-6 (Theorem 4) on the generated C: the three-finger hand holding a pen whose
tip traces a figure 8 on a tilted plane, against the Pinocchio hand-object-plane plant."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog
from test_constraint_surface import pinocchio_dynamics

from hybridgen.derive.codegen import generate
from hybridgen.derive.grasp import GraspError, parse_grasp
from hybridgen.derive.models import example_robot_urdf
from hybridgen.derive.surfaces import parse_surface
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.scenarios.surfaces import (
    HAND_REFERENCE_Q,
    hand_scenario,
    numeric_surface,
    pen_figure8,
)
from hybridgen.runtime.simulation import HandPlant, State, SurfacePlant

from conftest import record_error
from reference import rel_err, zoh_pd_response

ROOT = Path(__file__).resolve().parents[1]
K_P, K_V, K_F, MU, MARGIN = 100.0, 20.0, 5.0, 0.8, 0.2
PEN_SCALE = np.array([0.02, 0.02, 0.2, 0.2, 0.2])  # amplitudes of hand_pen's random u
PEN_NORMAL = np.array([0.2, -0.1, -1.0]) / np.linalg.norm([0.2, -0.1, -1.0])  # B's, into the plane


@pytest.fixture(scope="module")
def task():
    return load_task(ROOT / "tasks" / "hand_pen.toml")


@pytest.fixture(scope="module")
def module():
    return load(ROOT / "generated" / "hand_pen")


@pytest.fixture(scope="module")
def plant(task):
    shape = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    u0 = np.zeros(5)
    return HandPlant(task.robot.model, task.grasp, shape.B(u0)[:3, 0], shape.phi(u0)[:3]), shape


def _consistent_states(task, plant, rng, count, scale=PEN_SCALE):
    """Random object poses on the surface (u within +-scale) and random object twists tangent
    to it; the hand placed on the contact points with q' = J^-1 J_oc v_o (velocity-consistent
    grasp). A pose the fingers cannot reach (HandPlant.place refuses it: rng 3's second draw,
    2.0 mm off at the workspace's edge, was used unconverged before) is drawn again."""
    hand_plant, shape = plant
    tool = SurfacePlant(hand_plant.obj, "tool", numeric_surface(task.surface))
    out: list[tuple[State, np.ndarray, np.ndarray]] = []
    while len(out) < count:
        u = scale * rng.uniform(-1, 1, len(scale))
        try:
            q, qo = hand_plant.place(np.ravel(shape.phi(u)).astype(float), HAND_REFERENCE_Q)
        except ValueError:
            continue
        ud = rng.uniform(-0.3, 0.3, len(scale))
        _, J_A, _, _ = tool.kinematics(qo, np.zeros(6))
        vo = np.linalg.lstsq(J_A, shape.J_r(u) @ ud, rcond=None)[0]
        _, J_h, _ = hand_plant.points(hand_plant.hand, hand_plant.hd, q, np.zeros(9),
                                       hand_plant.tips)
        _, J_oc, _ = hand_plant.points(hand_plant.obj, hand_plant.od, qo, vo,
                                        hand_plant.contacts)
        out.append((State(q, np.linalg.solve(J_h, J_oc @ vo), qo, vo), u, ud))
    return out


def test_hand_urdf_is_three_finger_edu_fingers(task):
    """Each finger of tasks/robots/three_finger_hand.urdf has example-robot-data's finger_edu
    dynamics (joint-space inertia at random q) and kinematics (tip relative to its mount)."""
    finger = pin.buildModelFromUrdf(str(example_robot_urdf("finger_edu")))
    fd, hand = finger.createData(), task.robot.model
    hd = hand.createData()
    rng = np.random.default_rng(0)
    tip = finger.getFrameId("finger_tip_link")
    base = finger.getFrameId("finger_base_link")
    for _ in range(10):
        q = rng.uniform(-1, 1, 9)
        M = pin.crba(hand, hd, q)
        pin.framesForwardKinematics(hand, hd, q)
        for k in range(3):
            qk = q[3 * k:3 * k + 3]
            Mk = pin.crba(finger, fd, qk)
            assert np.allclose(np.triu(M[3 * k:3 * k + 3, 3 * k:3 * k + 3]), np.triu(Mk),
                               rtol=0, atol=1e-12)  # same URDF numbers, same algorithm
            pin.framesForwardKinematics(finger, fd, qk)
            ref = fd.oMf[base].actInv(fd.oMf[tip])
            mine = hd.oMf[hand.getFrameId(f"f{k}_finger_base_link")].actInv(
                hd.oMf[hand.getFrameId(f"f{k}_finger_tip_link")])
            assert np.allclose(ref.translation, mine.translation, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("change", "message"), [
    ({"fingertips": ["f0_finger_tip_link", "nowhere"]}, "no frame 'nowhere'"),
    ({"fingertips": ["f0_finger_tip_link", "f0_finger_lower_link", "f1_finger_tip_link"]},
     "finger of its own"),
    ({"normals": [[0.0, 1.0, 0.0], [0.8660254038, 0.5, 0.0], [-0.8660254038, 0.5, 0.0]]},
     "point into the object"),
    ({"contacts": [[0, 0, 0], [0, 0, 0.01], [0, 0, 0.02]]}, "collinear"),
    ({"mass": 0}, "grasp.mass"),
    ({"inertia": [1.0, 1.0, 3.0, 0, 0, 0]}, "not physical"),
    ({"colour": 1}, "unknown field 'grasp.colour'"),
])
def test_grasp_errors_name_the_field(task, change, message):
    import tomllib

    table = tomllib.loads((ROOT / "tasks" / "hand_pen.toml").read_text())["grasp"]
    with pytest.raises(GraspError, match=message):
        parse_grasp({**table, **change}, task.robot)


def test_grasp_function_against_pinocchio(task, module, plant):
    """G (30), the hand Jacobian (32), the tool pose X_s and the object twist Y measured from
    the fingertips equal the plant's object state; the reference G is G^T = J_oc T^-1 from
    Pinocchio's contact-point Jacobians of the free-flyer pen (Y = T v_o, T = diag(R, R))."""
    hand_plant, _ = plant
    tool = SurfacePlant(hand_plant.obj, "tool", numeric_surface(task.surface))
    worst = 0.0
    for state, u, ud in _consistent_states(task, plant, np.random.default_rng(1), 20):
        out = module["grasp"](q=state.q, q_dot=state.v)
        pin.framesForwardKinematics(hand_plant.obj, hand_plant.od, state.y)
        oMo = hand_plant.od.oMi[1]
        X, J_A, _, _ = tool.kinematics(state.y, state.y_dot)
        Y = np.concatenate([oMo.rotation @ state.y_dot[:3], oMo.rotation @ state.y_dot[3:]])
        _, J_h, _ = hand_plant.points(hand_plant.hand, hand_plant.hd, state.q, state.v,
                                       hand_plant.tips)
        _, J_oc, _ = hand_plant.points(hand_plant.obj, hand_plant.od, state.y, state.y_dot,
                                       hand_plant.contacts)
        R = oMo.rotation
        G_ref = (J_oc @ np.kron(np.eye(2), R.T)).T
        worst = max(worst, rel_err(out["G"], G_ref),
                    rel_err(out["J_hand"], J_h), rel_err(out["X_s"], X), rel_err(out["Y"], Y),
                    rel_err(out["u"], u), rel_err(out["u_dot"], ud))
        assert out["grasp_residual"].item() < 1e-12
    record_error("hand_pen", "G, J, X_s, Y, u from fingertips", worst, 20)
    assert worst < 1e-10


def _control(module, state, rng):
    u_d, u_dot_d, u_ddot_d = (0.02 * rng.standard_normal(5) for _ in range(3))
    lambda_d, z = np.array([0.5]), 0.05 * rng.standard_normal(1)
    # the frictionless plant's reading: a force along the plane's normal (f_T = 0, (F1))
    f_meas = np.concatenate([PEN_NORMAL * rng.uniform(0.0, 1.0), np.zeros(3)])
    out = module["hand_control"](
        q=state.q, q_dot=state.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d, lambda_d=lambda_d,
        f_meas=f_meas, z=z, k_p=np.array([K_P]), k_v=np.array([K_V]), k_f=np.array([K_F]),
        dt=np.array([1e-3]), mu=np.array([MU]), margin=np.array([MARGIN]),
        s_max=np.array([20.0]), k_t=np.array([1.0]))
    return out, (u_d, u_dot_d, u_ddot_d, lambda_d)


def _true_udd(task, plant, state, dyn, u, ud):
    hand_plant, shape = plant
    tool = SurfacePlant(hand_plant.obj, "tool", numeric_surface(task.surface))
    _, J_A, JAdot_vo, _ = tool.kinematics(state.y, state.y_dot)
    return np.linalg.lstsq(shape.J_r(u), J_A @ dyn.v_dot_o + JAdot_vo, rcond=None)[0]


def test_theorem_4_identities_48_and_51_on_the_plant(task, module, plant):
    """tau of (45) (object inertia included) applied to the plant: u'' = u_d'' + k_v e_r' +
    k_p e_r (48), lambda = lambda_d + k_f z+ (51), the actual fingertip forces equal the
    commanded ones (so the internal force is the chosen f_N) and lie in the friction cones with
    at least the requested margin, reached exactly at the tightest contact."""
    hand_plant, _ = plant
    rng = np.random.default_rng(2)
    worst = worst_f = 0.0
    for state, u, ud in _consistent_states(task, plant, rng, 20):
        out, (u_d, u_dot_d, u_ddot_d, lambda_d) = _control(module, state, rng)
        dyn = hand_plant.solve(state, out["tau_unsaturated"], stabilize=False)
        w = u_ddot_d + K_V * (u_dot_d - ud) + K_P * (u_d - u)
        worst = max(worst, rel_err(_true_udd(task, plant, state, dyn, u, ud), w),
                    rel_err(np.array([dyn.f_s]), lambda_d + K_F * out["z_next"]))
        worst_f = max(worst_f, rel_err(dyn.f_c, out["f_c"]))
        margins = hand_plant.friction_margins(state, dyn.f_c, MU)
        # 40 bisection steps on [0, 20] N: s to 20 / 2^40 = 1.8e-11, the margin (slope at most
        # (1 + mu) |f_sq| <= 1.8 per unit s) to 3.3e-11 N; plus the f_c gap (1e-9 relative)
        tol = 2 * (1 + MU) * 20 / 2**40 + (1 + MU) * 1e-9 * float(np.linalg.norm(dyn.f_c))
        assert out["squeeze"].item() > 0  # every state here needs a squeeze: margin is met
        assert abs(margins.min() - MARGIN) <= tol
    record_error("hand_pen", "Theorem 4: (48), (51) on plant", worst, 20)
    record_error("hand_pen", "fingertip forces vs commanded", worst_f, 20)
    assert worst < 1e-9 and worst_f < 1e-9



def test_measured_friction_enters_the_object_wrench_equation(task, module, plant):
    """(F1) against numpy on 20 seeded states: f_meas = [lambda n + f_t; m] (f_t along the
    plane, m a moment about p_o, both random) changes f_c by G^+ [f_t; r_o x f_t + m] and tau
    by J^T of it (s_max = 0: no squeeze), G^T = J_oc T^-1 and r_o = p_o - x_o from Pinocchio's
    free-flyer pen, J from the hand's fingertip Jacobians; lambda, e_f and z_next are those of
    the normal part alone (f_T has no B part). With f_t = 0 and m = 0 the reference change is
    0: Theorem 4's law, which test_theorem_4_identities_48_and_51_on_the_plant checks on the
    plant. With the squeeze (F2): f_c = f_c(s = 0) + s (1 - G^+ G) [n_1; n_2; n_3] and its
    tightest contact at the requested margin, on the whole f_c. The input k_t scales the change
    (k_t = 0: the normal part's f_c exactly, whatever f_T; 0.5: half of G^+ [...])."""
    hand_plant, _ = plant
    rng = np.random.default_rng(4)
    worst = worst_cone = 0.0
    for state, _, _ in _consistent_states(task, plant, rng, 20):
        lam = rng.uniform(0.1, 1.0)
        f_t = 0.3 * lam * rng.standard_normal(3)  # about the friction of a tip at mu = 0.3
        f_t -= PEN_NORMAL * (PEN_NORMAL @ f_t)
        m = 1e-3 * rng.standard_normal(3)
        normal = np.concatenate([lam * PEN_NORMAL, np.zeros(3)])
        full = normal + np.concatenate([f_t, m])
        args = dict(q=state.q, q_dot=state.v, u_d=0.02 * rng.standard_normal(5),
                    u_dot_d=np.zeros(5), u_ddot_d=np.zeros(5), lambda_d=np.array([0.5]),
                    z=0.05 * rng.standard_normal(1), k_p=np.array([K_P]),
                    k_v=np.array([K_V]), k_f=np.array([K_F]), dt=np.array([1e-3]),
                    mu=np.array([MU]), margin=np.array([MARGIN]), k_t=np.array([1.0]))
        fn = module["hand_control"]
        a = fn(f_meas=normal, s_max=np.array([0.0]), **args)
        b = fn(f_meas=full, s_max=np.array([0.0]), **args)
        assert b["grasp_residual"].item() < 1e-12  # a consistent grasp
        pin.framesForwardKinematics(hand_plant.obj, hand_plant.od, state.y)
        oMo = hand_plant.od.oMi[1]
        _, J_oc, _ = hand_plant.points(hand_plant.obj, hand_plant.od, state.y, state.y_dot,
                                       hand_plant.contacts)
        G = (J_oc @ np.kron(np.eye(2), oMo.rotation.T)).T
        r_o = hand_plant.od.oMf[hand_plant.tool].translation - oMo.translation
        df_ref = np.linalg.pinv(G) @ np.concatenate([f_t, np.cross(r_o, f_t) + m])
        _, J_h, _ = hand_plant.points(hand_plant.hand, hand_plant.hd, state.q, state.v,
                                       hand_plant.tips)
        worst = max(worst, rel_err(b["f_c"] - a["f_c"], df_ref),
                    rel_err(b["tau_unsaturated"] - a["tau_unsaturated"], J_h.T @ df_ref))
        for key in ("lambda", "e_f", "z_next"):
            assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-15)
        for k_t in (0.0, 0.5):  # k_t scales (F1): 0 is Theorem 4's (45) whatever f_T
            scaled = fn(f_meas=full, s_max=np.array([0.0]), **{**args, "k_t": np.array([k_t])})
            worst = max(worst, rel_err(scaled["f_c"] - a["f_c"], k_t * df_ref))
        squeezed = fn(f_meas=full, s_max=np.array([20.0]), **args)
        n_all = np.concatenate([oMo.rotation @ n for n in task.grasp.normals])
        f_sq = n_all - np.linalg.pinv(G) @ (G @ n_all)
        worst_cone = max(worst_cone, rel_err(squeezed["f_c"],
                                             b["f_c"] + squeezed["squeeze"].item() * f_sq))
        margins = hand_plant.friction_margins(state, squeezed["f_c"], MU)
        assert squeezed["friction_margin"].item() >= 0  # reached within s_max
        if squeezed["squeeze"].item() > 0:
            assert abs(margins.min() - MARGIN) <= 1e-9
        else:
            assert margins.min() >= MARGIN
    record_error("hand_pen", "(F1): friction in the object wrench", worst, 20)
    assert worst < 1e-10 and worst_cone < 1e-10

# --- Theorem 4 with r = 3 and r = 2 (Sec. 5.1: the contact at a smooth point of the object) -----

# The pen's flat end on the horizontal plane z = -0.40 (the pen upright, as at u = 0 of
# hand_pen): r = 3 slides and turns about the normal (a frictional point contact in Cole's
# words), r = 2 only slides (a soft finger contact). B: the push along -z and the couples about
# the blocked roll (and pitch, yaw) rates; only the push is one-sided.
FACE_SURFACES = {
    3: ({"space": "pose", "parameters": ["x", "y", "yaw"], "constants": {"z0": -0.40},
         "phi": ["x", "y", "z0", "0", "0", "yaw"],
         "domain": {"x": [-0.05, 0.05], "y": [-0.05, 0.05], "yaw": [-0.5, 0.5]},
         "normals": [[0, 0, -1, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0]],
         "unilateral": [True, False, False]},
        np.array([0.02, 0.02, 0.2]), np.eye(3)[:2]),
    2: ({"space": "pose", "parameters": ["x", "y"], "constants": {"z0": -0.40},
         "phi": ["x", "y", "z0", "0", "0", "0"],
         "domain": {"x": [-0.05, 0.05], "y": [-0.05, 0.05]},
         "normals": [[0, 0, -1, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0],
                     [0, 0, 0, 0, 0, 1]],
         "unilateral": [True, False, False, False]},
        np.array([0.02, 0.02]), np.eye(3)),
}


@pytest.fixture(scope="module", params=[3, 2], ids=["r=3", "r=2"])
def face(request, task, tmp_path_factory):
    """hand_pen with the pen's flat end on the plane (r = 3 or 2): the task, its generated
    module, the plant (tool on the plane, the object not turning about the blocked axes) and
    the amplitudes of the random surface coordinates."""
    r = request.param
    table, scale, blocked = FACE_SURFACES[r]
    variant = dataclasses.replace(task, name=f"hand_face_r{r}", surface=parse_surface(table),
                                  functions=("grasp", "hand_control"))
    module = load(generate(variant, tmp_path_factory.mktemp("face") / variant.name))
    shape = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(variant.surface))
    hand_plant = HandPlant(task.robot.model, task.grasp, [0.0, 0.0, -1.0], [0.0, 0.0, -0.40],
                           blocked=blocked)
    return variant, module, (hand_plant, shape), scale


def test_theorem_4_with_r_3_and_2_on_the_plant(face):
    """(45) for the pen's flat end on the plane, on a plant that enforces the face contact
    (the tip on the plane and A omega = 0 for the blocked axes, multipliers f_s and the couples
    m_s): u'' = w (48); the plant's generalized contact force P^T [n f_s; A^T m_s] lies in
    range(B) (J_r^T of it is zero: the frictionless surface of Sec. 2) and its lambda =
    lambda_d + k_f z+ (51) in all 6 - r components; fingertip forces as commanded."""
    variant, module, plant, scale = face
    hand_plant, shape = plant
    r = len(scale)
    tool = SurfacePlant(hand_plant.obj, "tool", numeric_surface(variant.surface))
    rng = np.random.default_rng(40 + r)
    worst = worst_f = worst_range = 0.0
    for state, u, ud in _consistent_states(variant, plant, rng, 10, scale):
        u_d, u_dot_d, u_ddot_d = (0.02 * rng.standard_normal(r) for _ in range(3))
        lambda_d = np.concatenate([[0.5], 0.005 * rng.standard_normal(5 - r)])
        z = 0.05 * rng.standard_normal(6 - r)
        # the plant's kind of reading, [n f_s; A^T m_s] (P^T of it in range(B): f_T = 0, (F1))
        f_meas = np.concatenate([hand_plant.n * rng.uniform(0.0, 1.0),
                                 hand_plant.A.T @ rng.standard_normal(len(hand_plant.A))])
        out = module["hand_control"](
            q=state.q, q_dot=state.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
            lambda_d=lambda_d, f_meas=f_meas, z=z, k_p=np.array([K_P]),
            k_v=np.array([K_V]), k_f=np.array([K_F]), dt=np.array([1e-3]), mu=np.array([MU]),
            margin=np.array([MARGIN]), s_max=np.array([20.0]), k_t=np.array([1.0]))
        dyn = hand_plant.solve(state, out["tau_unsaturated"], stabilize=False)
        w = u_ddot_d + K_V * (u_dot_d - ud) + K_P * (u_d - u)
        _, J_A, JAdot_vo, P_T = tool.kinematics(state.y, state.y_dot)
        u_ddot = np.linalg.lstsq(shape.J_r(u), J_A @ dyn.v_dot_o + JAdot_vo, rcond=None)[0]
        wrench = np.concatenate([hand_plant.n * dyn.f_s, hand_plant.A.T @ dyn.m_s])
        f_surface = P_T @ wrench
        B = shape.B(u)
        worst_range = max(worst_range, float(np.abs(shape.J_r(u).T @ f_surface).max())
                          / np.linalg.norm(f_surface))
        worst = max(worst, rel_err(u_ddot, w),
                    rel_err(np.linalg.lstsq(B, f_surface, rcond=None)[0],
                            lambda_d + K_F * out["z_next"]))
        worst_f = max(worst_f, rel_err(dyn.f_c, out["f_c"]))
        # on the constraint manifold the Baumgarte terms (A log(R R0^T) with yaw free) vanish
        held = hand_plant.solve(state, out["tau_unsaturated"], stabilize=True)
        assert rel_err(held.v_dot_o, dyn.v_dot_o) < 1e-8
    record_error(variant.name, "Theorem 4: (48), (51) on plant", worst, 10)
    record_error(variant.name, "fingertip forces vs commanded", worst_f, 10)
    assert worst < 1e-9 and worst_f < 1e-9 and worst_range < 1e-12


def test_massless_object_law_of_the_paper_misses_with_a_real_pen(task, module, plant, tmp_path):
    """(39)/(45) assume a massless object; derived that way (mass 1e-9 kg) and applied to the
    20 g pen, (48) fails by more than 1e-2 relative, while the law with the object's inertia
    holds to 1e-9 (previous test)."""
    light = dataclasses.replace(task.grasp, mass=1e-9, inertia=1e-12 * np.eye(3))
    paper = dataclasses.replace(task, name="hand_pen_massless", grasp=light)
    paper_module = load(generate(paper, tmp_path / paper.name))
    hand_plant, _ = plant
    rng = np.random.default_rng(3)
    worst = 0.0
    for state, u, ud in _consistent_states(task, plant, rng, 5):
        out, (u_d, u_dot_d, u_ddot_d, _) = _control(paper_module, state, rng)
        dyn = hand_plant.solve(state, out["tau_unsaturated"], stabilize=False)
        w = u_ddot_d + K_V * (u_dot_d - ud) + K_P * (u_d - u)
        worst = max(worst, rel_err(_true_udd(task, plant, state, dyn, u, ud), w))
    assert worst > 1e-2


@pytest.fixture(scope="module")
def pen_run(task, module):
    return hand_scenario(module, task, pen_figure8(), np.array([0.005, -0.005, 0.05, -0.05, 0.05]),
                         np.array([0.04]), K_P, K_V, K_F, MU, MARGIN, duration=1.5)


def _decay_gaps(log, dt):
    """Position: max |e_r - ZOH response| / max |e_r(0)| from the plant's pose. Force: the
    discrete integrator z+ = z + dt e_f with lambda = lambda_d + k_f z+ gives exactly
    e_f,k = e_f,0 (1 - k_f dt)^k; max relative deviation, and its bound: a per-sample identity
    error delta (absolute, N) is damped by (1 - k_f dt) per sample, so it accumulates to at
    most max delta / (k_f dt)."""
    t, e_r, e_f = log["t"], log["e_r_true"], log["e_f"]
    pred = zoh_pd_response(e_r[0], log["e_rd_true"][0], K_P, K_V, dt, len(t))
    gap = np.abs(e_r - pred).max() / np.abs(e_r[0]).max()
    force_pred = e_f[0] * ((1 - K_F * dt) ** np.arange(len(t)))[:, None]
    force_gap = np.abs(e_f - force_pred).max() / np.abs(e_f[0]).max()
    force_bound = log["force_identity"].max() / (K_F * dt) / np.abs(e_f[0]).max()
    return gap, force_gap, force_bound


def test_pen_errors_decay_as_theorem_4_predicts(task, module, pen_run):
    """e_f follows the exact discrete response of e_f + k_f int e_f = 0 (51) within the bound
    accumulated from the per-sample force identity (``_decay_gaps``). e_r departs from the
    zero-order-hold response of (48) (9.0 % of the initial error at 1 ms): the hand about the
    pen's axis is so light that its acceleration changes within a sample; the deviation is
    first order in dt and vanishes with it: halving dt halves it (ratio in [0.4, 0.6]) and
    the Richardson extrapolation 2 gap(dt/2) - gap(dt) is below 10 % of gap(dt) (second-order
    remainder)."""
    gap, force_gap, force_bound = _decay_gaps(pen_run, 1e-3)
    fine = hand_scenario(module, task, pen_figure8(),
                         np.array([0.005, -0.005, 0.05, -0.05, 0.05]), np.array([0.04]),
                         K_P, K_V, K_F, MU, MARGIN, duration=1.5, dt=5e-4)
    gap_fine, force_gap_fine, force_bound_fine = _decay_gaps(fine, 5e-4)
    record_error("hand_pen", "e_r vs ZOH response of (48)", gap, len(pen_run["t"]))
    record_error("hand_pen", "e_r vs ZOH response at dt/2", gap_fine, len(fine["t"]))
    record_error("hand_pen", "e_f vs discrete response of (51)", force_gap, len(pen_run["t"]))
    assert force_gap <= force_bound and force_gap_fine <= force_bound_fine
    assert 0.4 < gap_fine / gap < 0.6
    assert abs(2 * gap_fine - gap) < 0.1 * gap


def test_pen_loop_identities_hold_at_every_sample(pen_run):
    """Per sample on the plant's exact dynamics: lambda = lambda_d + k_f z+ (51) and the
    fingertip forces equal the commanded ones to 1e-9 (relative, well-conditioned 3x3-block
    solves); u'' = w (48) to 1e-6: the state drifts off the grasp by up to 1e-7 m/s
    (``grasp_drift``, Baumgarte-bounded) and the law, which reads the object's twist from the
    fingertips, sees that drift amplified by k_v = 20 (20 x 1e-7 / |w| ~ 1e-6)."""
    log = pen_run
    record_error("hand_pen", "loop (48) identity per sample", float(log["motion_identity"].max()),
                 len(log["t"]))
    assert log["force_identity"].max() < 1e-9
    assert log["f_c_gap"].max() < 1e-9 * 3.0  # N; |f_c| < 3 N over the run
    assert log["motion_identity"].max() < 1e-6


def test_pen_figure_8_tracks_position_and_force(pen_run):
    log = pen_run
    t, e_r = log["t"], log["e_r_true"]  # from the plant's object pose
    assert np.abs(e_r[t > 1.0]).max() < 2e-3  # rad or m, on a moving figure 8
    assert np.abs(log["lam"][t > 1.0] - 0.5).max() < 0.01  # N
    assert log["grasp_residual"].max() < 1e-8 and log["grasp_drift"].max() < 1e-7


def test_pen_contact_forces_stay_in_the_friction_cones(pen_run):
    margins = pen_run["margins"]
    record_error("hand_pen", "min friction margin [N]", float(margins.min()), len(margins))
    # the bisection resolution (3.3e-11 N, previous test) and f_c to 1e-9 x |f_c| (< 3 N)
    tol = 2 * (1 + MU) * 20 / 2**40 + (1 + MU) * 1e-9 * 3.0
    assert margins.min() >= MARGIN - tol
    assert np.abs(pen_run["margins"] - pen_run["margins_commanded"]).max() < tol


# --- errata of Sec. 5-6 ----------------------------------------------------------------------


def test_erratum_45_uses_J_r_and_G_pseudo_inverse(task, module, plant):
    """(45) prints H~ = J^-1 G^T U^-1 J_r' (a time derivative) and tau_n = J^T G + U^T B (...):
    for the plane J_r is constant, so the printed H~ vanishes and (47) says nothing, and the
    printed tau_n adds a 9 x 6 matrix to a 6-vector. With J_r and G^+ (as generated), H~ has
    full column rank and G J^-T tau_n = Ubar^T B (lambda_d + k_f z), Eq. (50)."""
    hand_plant, shape = plant
    state, u, ud = _consistent_states(task, plant, np.random.default_rng(4), 1)[0]
    out = module["grasp"](q=state.q, q_dot=state.v)
    G, U_bar, J = out["G"], out["U_bar"], out["J_hand"]
    J_r = shape.J_r(u)
    eps = 1e-6
    J_r_dot = (shape.J_r(u + eps * ud) - shape.J_r(u - eps * ud)) / (2 * eps)
    printed = np.linalg.solve(J, G.T @ np.linalg.solve(U_bar, J_r_dot))
    assert np.abs(printed).max() < 1e-12
    H_tilde = np.linalg.solve(J, G.T @ np.linalg.solve(U_bar, J_r))
    assert np.linalg.matrix_rank(H_tilde) == 5
    B = shape.B(u)
    force = np.array([0.7])
    tau_n = J.T @ np.linalg.pinv(G) @ U_bar.T @ B @ force
    assert rel_err(G @ np.linalg.solve(J.T, tau_n), U_bar.T @ B @ force) < 1e-12
    assert rel_err(H_tilde.T @ tau_n, np.zeros(5)) < 1e-12  # tau_n in null(H~^T)


def test_erratum_28_needs_P_inverse_with_euler_angles(task, module, plant):
    """Xdot_s = P^-1 U Y, not U Y (28): the gamma rates are not the angular velocity."""
    hand_plant, _ = plant
    state, _, _ = _consistent_states(task, plant, np.random.default_rng(5), 1)[0]
    eps = 1e-6
    X = [module["grasp"](q=pin.integrate(hand_plant.hand, state.q, s * eps * state.v),
                         q_dot=state.v)["X_s"] for s in (1.0, -1.0)]
    Xdot = (X[0] - X[1]) / (2 * eps)
    out = module["grasp"](q=state.q, q_dot=state.v)
    assert rel_err(out["U_bar"] @ out["Y"], Xdot) < 1e-7
    U = np.eye(6)
    U[:3, 3:] = out["U_bar"][:3, 3:]  # [[1, -(R c_o)x], [0, 1]]
    assert rel_err(U @ out["Y"], Xdot) > 1e-3


def _contact_frame(n: np.ndarray) -> np.ndarray:
    """A contact frame C_f (object axes): z along the inward normal n, x horizontal."""
    x = np.cross([0.0, 0.0, 1.0], n)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(n, x), n])


def test_erratum_29_offsets_are_R_o_c_i(task, module, plant):
    """(29) prints U_i = [1, -(R_i c_i)x] with R_i the contact frame's orientation relative to
    the object; the contact point's offset from the centre of mass in world axes is R_o c_i.
    Against Pinocchio's contact-point velocities of the free-flyer pen (v_i = J_oc v_o): the
    generated G (R_o c_i) to 1e-12; the printed U_i, with R_i the natural contact frames (z
    along the normal) or even R_i = 1 (frames aligned with the object), miss the rotational
    part v_i - v_o = w x (R_o c_i) by more than 5e-2 relative once the pen is turned (angles
    up to 0.2 rad), and R_i = 1 agrees only where R_o = 1."""
    hand_plant, _ = plant
    worst, printed_min = 0.0, np.inf
    for state, _, _ in _consistent_states(task, plant, np.random.default_rng(29), 10):
        out = module["grasp"](q=state.q, q_dot=state.v)
        _, J_oc, _ = hand_plant.points(hand_plant.obj, hand_plant.od, state.y, state.y_dot,
                                        hand_plant.contacts)
        v_true = J_oc @ state.y_dot
        rotation = v_true - np.tile(out["Y"][:3], 3)  # w x (offset_i): what the offsets give
        worst = max(worst, rel_err(out["G"].T @ out["Y"], v_true))
        for frames in ([_contact_frame(n) for n in task.grasp.normals], [np.eye(3)] * 3):
            U_printed = np.vstack([np.hstack([np.eye(3), -pin.skew(R_i @ c)])
                                   for R_i, c in zip(frames, task.grasp.contacts, strict=True)])
            printed_min = min(printed_min, rel_err(
                U_printed @ out["Y"] - np.tile(out["Y"][:3], 3), rotation))
    record_error("hand_pen", "(29) with R_o c_i vs Pinocchio", worst, 10)
    record_error("hand_pen", "(29) as printed: min error", printed_min, 10)
    assert worst < 1e-12 and printed_min > 5e-2
    upright = hand_plant.place(np.array([0.0, 0.0, -0.40, 0.0, 0.0, 0.0]), HAND_REFERENCE_Q)[0]
    G = module["grasp"](q=upright, q_dot=np.zeros(9))["G"]
    G_aligned = np.hstack([np.vstack([np.eye(3), pin.skew(c)]) for c in task.grasp.contacts])
    assert rel_err(G, G_aligned) < 1e-9


# --- force closure with the friction cones (Sec. 5.1: G maps FC onto R^6) ---------------------

CONE_EDGES = 16


def _cone_wrenches(G: np.ndarray, normals: list[np.ndarray], mu: float) -> np.ndarray:
    """G times the edges of each contact's friction cone, linearised as an inscribed pyramid
    of CONE_EDGES faces (6 x m CONE_EDGES): the cone image G(FC) is their nonnegative span."""
    cols = []
    for i, n in enumerate(normals):
        C = _contact_frame(n)
        for a in np.linspace(0, 2 * np.pi, CONE_EDGES, endpoint=False):
            edge = n + mu * (np.cos(a) * C[:, 0] + np.sin(a) * C[:, 1])
            cols.append(G[:, 3 * i:3 * i + 3] @ edge)
    return np.column_stack(cols)


def force_closure(G: np.ndarray, normals: list[np.ndarray], mu: float) -> bool:
    """G(FC) = R^6 iff each of the 12 wrenches +-e_k is a nonnegative combination of the cone
    wrenches (a convex cone containing +-e_k for every k is R^6): 12 LP feasibility problems
    (HiGHS, scipy.optimize.linprog)."""
    W = _cone_wrenches(G, normals, mu)
    for target in np.vstack([np.eye(6), -np.eye(6)]):
        res = linprog(np.zeros(W.shape[1]), A_eq=W, b_eq=target, bounds=(0, None),
                      method="highs")
        if res.status != 0:
            return False
    return True


def closure_threshold(G: np.ndarray, normals: list[np.ndarray]) -> float:
    """The smallest friction coefficient (to 1e-4) at which the linearised grasp is force
    closure (bisection on [0, 1])."""
    lo, hi = 0.0, 1.0
    assert force_closure(G, normals, hi)
    while hi - lo > 1e-4:
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if force_closure(G, normals, mid) else (mid, hi)
    return hi


def test_hand_pen_grasp_is_force_closure_with_friction_cones(task, module, plant):
    """Theorem 4 needs force closure, not only rank G = 6 (what the task check tests). For the
    generated G at the grasp's states and the task's normals (R_o n_i): force closure at the
    demo's mu = 0.8 (linearised cones, 16 edges, inscribed: conservative); not at mu = 0 (three
    frictionless points cannot resist a couple about the pen's axis), though rank G = 6 there
    too; the hand_pen grasp is force closure already at mu = 0.01. A grasp
    with the three contacts on one half of the grip (90, 150 and 210 degrees) also has
    rank G = 6 but needs mu above a threshold: measured 0.5774 (= tan 30 deg)."""
    hand_plant, _ = plant
    for state, _, _ in _consistent_states(task, plant, np.random.default_rng(31), 2):
        G = module["grasp"](q=state.q, q_dot=state.v)["G"]
        pin.framesForwardKinematics(hand_plant.obj, hand_plant.od, state.y)
        R = hand_plant.od.oMi[1].rotation
        normals = [R @ n for n in task.grasp.normals]
        assert np.linalg.matrix_rank(G) == 6
        assert force_closure(G, normals, MU)
        assert not force_closure(G, normals, 0.0)
        assert force_closure(G, normals, 0.01)
    angles = np.radians([90.0, 150.0, 210.0])
    contacts = [0.01 * np.array([np.cos(a), np.sin(a), 0.0]) for a in angles]
    normals = [-c / np.linalg.norm(c) for c in contacts]
    G = np.hstack([np.vstack([np.eye(3), pin.skew(c)]) for c in contacts])
    assert np.linalg.matrix_rank(G) == 6
    threshold = closure_threshold(G, normals)
    record_error("half grip (90, 150, 210 deg)", "force-closure mu threshold", threshold, 1)
    assert not force_closure(G, normals, 0.5) and force_closure(G, normals, 0.8)
    # the in-plane friction the threshold needs lies along a pyramid edge: tan 30 deg exactly
    assert abs(threshold - np.tan(np.radians(30.0))) < 2e-4


def test_erratum_41_42_drop_velocity_product_terms(task, plant):
    """d/dt (G^T Y) = G^T Y' + G'^T Y: at Y' = 0 the contact points still accelerate by
    w x (w x R c_i), which (42) leaves out. Pinocchio's classical accelerations at zero
    free-flyer acceleration (whose centre of mass accelerates by w x v) confirm it."""
    hand_plant, _ = plant
    state, _, _ = _consistent_states(task, plant, np.random.default_rng(6), 1)[0]
    state.y_dot[3:] = [0.5, -0.3, 0.8]  # a clear angular velocity
    _, _, drift = hand_plant.points(hand_plant.obj, hand_plant.od, state.y, state.y_dot,
                                     hand_plant.contacts)
    pin.framesForwardKinematics(hand_plant.obj, hand_plant.od, state.y)
    R = hand_plant.od.oMi[1].rotation
    w, v = R @ state.y_dot[3:], R @ state.y_dot[:3]
    expected = np.concatenate([np.cross(w, v) + np.cross(w, np.cross(w, R @ c))
                               for c in task.grasp.contacts])
    assert np.abs(drift).max() > 1e-3
    assert rel_err(drift, expected) < 1e-10


def test_dynamics_function_matches_pinocchio(task, module):
    """The generated hand ``dynamics`` (M, h, g, oMf, J, J' q' at the first fingertip) equals
    Pinocchio at 20 seeded random states; 1e-12 relative: the same algebra reordered."""
    model = task.robot.model
    rng = np.random.default_rng(8)
    worst: dict[str, float] = {}
    for _ in range(20):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.standard_normal(model.nv)
        out = module["dynamics"](q=q, q_dot=v)
        ref = pinocchio_dynamics(model, task.robot.frame, q, v)
        for key, value in ref.items():
            worst[key] = max(worst.get(key, 0.0), rel_err(out[key], value))
    for key, err in worst.items():
        record_error("hand_pen", f"dynamics vs Pinocchio: {key}", err, 20)
    assert max(worst.values()) <= 1e-12, worst


# --- issue 13: hand_control's preconditions, checked in the generated code ----------------------

def _hand_args(state, margin: float = MARGIN, s_max: float = 20.0,
               lambda_d: float = 0.5) -> dict:
    """hand_control's inputs at ``state``: u_d = 0, lambda_d, the gains of the runs."""
    return dict(q=state.q, q_dot=state.v, u_d=np.zeros(5), u_dot_d=np.zeros(5),
                u_ddot_d=np.zeros(5), lambda_d=np.array([lambda_d]), f_meas=np.zeros(6),
                z=np.zeros(1), k_p=np.array([K_P]), k_v=np.array([K_V]), k_f=np.array([K_F]),
                dt=np.array([1e-3]), mu=np.array([MU]), margin=np.array([margin]),
                s_max=np.array([s_max]), k_t=np.array([1.0]))


@pytest.mark.parametrize(("port", "value"), [("s_max", -1.0), ("margin", -0.5),
                                             ("lambda_d", -1.0)])
def test_fingers_that_would_pull_are_refused(task, module, plant, port, value):
    """s_max < 0 (a negative squeeze: the fingers pull on the pen), a negative friction
    margin (admits f_n < 0 at a contact) and lambda_d < 0 (the pen's tip pulling on the plane,
    a unilateral contact) -> INVALID_INPUT naming the input, tau_safe kept; 0 is accepted."""
    fn = module["hand_control"]
    state = _consistent_states(task, plant, np.random.default_rng(21), 1)[0][0]
    with pytest.raises(InputError, match=f"input '{port}' must be nonnegative") as err:
        fn(**{**_hand_args(state), port: np.array([value])})
    assert fn.last_status == -6 and np.isfinite(err.value.kept["tau_safe"]).all()
    fn(**{**_hand_args(state), port: np.array([0.0])})
    assert fn.last_status >= 0


def test_unreachable_friction_margin_is_flagged(task, module, plant):
    """At 10 consistent states: the margin of the runs (0.2 N, s_max = 20 N) is reached
    (friction_margin in [0, 1e-9], status 0 or SATURATED); 5 N with s_max = 1 N is not: the
    law's best (squeeze = s_max), status MARGIN_NOT_REACHED (+5) with the outputs kept, and
    friction_margin = min_i (mu f_n,i - |f_t,i|) - margin < 0 from the plant's normals at the
    commanded f_c (to 1e-12 N). Before, the shortfall came back with status 0."""
    hand_plant, _ = plant
    fn = module["hand_control"]
    for state, _, _ in _consistent_states(task, plant, np.random.default_rng(22), 10):
        out = fn(**_hand_args(state))
        assert fn.last_status in (0, 3) and 0 <= out["friction_margin"].item() < 1e-9
        out = fn(**_hand_args(state, margin=5.0, s_max=1.0))
        assert fn.last_status == 5 and out["squeeze"].item() == 1.0
        margins = hand_plant.friction_margins(state, out["f_c"], MU)
        assert out["friction_margin"].item() == pytest.approx(margins.min() - 5.0, abs=1e-12)
        assert out["friction_margin"].item() < 0 and np.isfinite(out["tau"]).all()


def test_pen_off_its_plane_is_off_model(task, module, plant):
    """The pen held 5 cm above its plane (hand and pen placed consistently, the grasp exact):
    the surface residual |X_s - phi(u)| is 0.05 m to 1e-10 (phi's z row minus the tip's
    height, u being the tip's x, y and the pen's angles) and hand_control returns OFF_MODEL
    (+4), outputs kept; on the plane the residual is below 1e-10 and the status is not +4.
    Before, both gave the same answer with status 0."""
    hand_plant, shape = plant
    fn = module["hand_control"]
    rng = np.random.default_rng(23)
    for _ in range(5):
        u = np.array([0.02, 0.02, 0.2, 0.2, 0.2]) * rng.uniform(-1, 1, 5)
        for lift, expected in ((0.0, 0.0), (0.05, 0.05)):
            q, qo = hand_plant.place(shape.phi(u) + np.r_[0, 0, lift, 0, 0, 0],
                                     HAND_REFERENCE_Q)
            state = State(q, np.zeros(9), qo, np.zeros(6))
            out = fn(**_hand_args(state))
            assert out["residual"].item() == pytest.approx(expected, abs=1e-10)
            assert out["grasp_residual"].item() < 1e-10
            assert (fn.last_status == 4) == (lift > 0), fn.last_status


def test_fingertips_off_the_grasp_are_off_model(task, module, plant):
    """A fingertip 1 cm off its contact point (the pen slipped): grasp_residual is the largest
    fingertip-to-contact distance of the rigid fit, above the 1e-3 m tolerance, and both grasp
    and hand_control return OFF_MODEL with the outputs kept."""
    fn, grasp = module["hand_control"], module["grasp"]
    state = _consistent_states(task, plant, np.random.default_rng(24), 1)[0][0]
    q = state.q.copy()
    q[7] += 0.05  # the third finger's middle joint: its tip moves by about 1 cm
    slipped = State(q, state.v, state.y, state.y_dot)
    out = grasp(q=q, q_dot=state.v)
    assert out["grasp_residual"].item() > 1e-3 and grasp.last_status == 4
    fn(**_hand_args(slipped))
    assert fn.last_status == 4


def test_grasp_pivot_ratio_is_that_of_G_G_T_and_J_r(task, module, plant):
    """grasp's pivot_ratio at 10 consistent states equals min_k d_k / max_j |A_jj| of the
    Cholesky pivots of G G^T (G from the plant, as in test_grasp_function_against_pinocchio)
    and of J_r^T J_r (the plane's, constant), numpy's, to 1e-12."""
    hand_plant, shape = plant

    def ratio(A: np.ndarray) -> float:
        return float((np.diag(np.linalg.cholesky(A)) ** 2).min() / np.abs(np.diag(A)).max())

    for state, u, _ in _consistent_states(task, plant, np.random.default_rng(25), 10):
        out = module["grasp"](q=state.q, q_dot=state.v)
        G = out["G"].reshape(6, 9)
        expected = min(ratio(G @ G.T), ratio(shape.J_r(u).T @ shape.J_r(u)))
        assert out["pivot_ratio"].item() == pytest.approx(expected, rel=1e-12)
        assert module["grasp"].last_status == 0


def _pitched_hand(task, pitch: float) -> np.ndarray:
    """A hand configuration whose fingertips put the measured pen at the given pitch (Newton
    on the unguarded CasADi kernel of ``grasp``; the fingers cannot hold the pen there
    consistently, which does not matter: a refusal precedes OFF_MODEL)."""
    from hybridgen.derive.schemes import DERIVATIONS

    kernel = DERIVATIONS["grasp"].build(task).fn

    def measured(q: np.ndarray) -> float:
        return float(kernel(q=q, q_dot=np.zeros(9))["X_s"][4])

    q = np.full(9, 0.3)
    for _ in range(60):
        gap = measured(q) - pitch
        if abs(gap) < 1e-13:
            break
        grad = np.array([(measured(q + 1e-7 * e) - measured(q - 1e-7 * e)) / 2e-7
                         for e in np.eye(9)])
        q = q - gap * grad / (grad @ grad)
    assert abs(measured(q) - pitch) < 1e-12
    return q


def test_pen_pitched_to_the_euler_singularity_is_refused(task, module):
    """U_bar = P^-1 U divides by cos(pitch) of the measured pen: with |cos(pitch)| = 1e-3 (below
    EULER_PITCH_MARGIN = 0.01) grasp and hand_control return SINGULAR (tau_safe kept), with
    0.05 the outputs come back (degraded OFF_MODEL only: the fingertips are off the grasp)."""
    for cos, refused in ((1e-3, True), (0.05, False)):
        q = _pitched_hand(task, np.arccos(cos))
        state = State(q, np.zeros(9), None, None)
        for fn, inputs in ((module["grasp"], dict(q=q, q_dot=np.zeros(9))),
                           (module["hand_control"], _hand_args(state))):
            if refused:
                with pytest.raises(StatusError) as err:
                    fn(**inputs)
                assert err.value.status == -5
            else:
                out = fn(**inputs)
                assert fn.last_status == 4 and out["pivot_ratio"].item() > 1e-6
