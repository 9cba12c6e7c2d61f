"""Paper 001's multifingered hand (Theorem 4, tasks/hand_pen.toml) on MuJoCo: the three
3-DoF fingers hold the pen by friction and press its tip on the tilted plane while it traces
the figure 8 of ``surfaces.pen_figure8``, against per-fingertip baselines a user would write.

The scene (``hand_scene``, added to the hand's URDF through MuJoCo's importer; the URDF has no
collision geometry): a ``TIP_RADIUS`` sphere on each fingertip link whose surface touches the
pen at the fingertip frame's origin (the grasp's contact point, what ``hand_control``'s rigid
grasp assumes), the pen a free body (the task's mass and inertia at its centre of mass) with a
``GRIP_RADIUS`` cylinder where the fingers hold it and a ``PEN_TIP_RADIUS`` sphere at its tip
p_o, and a fixed box whose face is the task's plane z = z0 + a x + b y through p_o. Friction
``FINGER_MU`` at the fingertips (the controller's mu), ``mu`` at the pen tip; MuJoCo's
default soft contact; the pen starts in the grasp at ``HAND_REFERENCE_Q``'s u_d(0) with no
contact force (the fingers close from there).

The run (``hand``): lambda_d ramped to ``PEN_FORCE`` over RAMP s, the pen held until MOVE, then
the figure 8 (u_d of ``pen_figure8`` from MOVE; at rest before). Controllers (``CONTROLLERS``):

- ``generated``: ``hand_control`` on generated/hand_pen (001 (24) with the grasp of Sec. 6,
  the measured wrench's part along the plane in the object's wrench equation and the squeeze
  chosen for the friction ``margin`` at ``FINGER_MU`` with it, docs/real-contact.md, "The hand
  pressing the pen", (F1)-(F2)), f_meas the MuJoCo wrench of the pen tip on the plane, LWA at
  the law's own p_o (X_s of ``grasp``, the manifest's convention: a controller knows no other
  p_o), ``HAND_GAINS``: k_p = 400 s^-2, k_v = 40 s^-1, k_f = 5 s^-1 (critically damped
  like the Pinocchio demo's 100 s^-2, 20 s^-1; docs/real-contact.md "The gains");
- ``generated_frictionless``: the same law and reading at k_t = 0 (f_T not fed into (F1):
  Theorem 4's law for a frictionless plane);
- ``osc``: each fingertip its own operational-space law from Pinocchio (Lambda_i = (J_i M^-1
  J_i^T)^-1): the fingertip's desired point on the desired pen pose, gains ``FINGER_KP``,
  ``FINGER_KV``, the fingertips' common error along the plane normal n left out (the pen's
  translation along n is force-controlled; their differences, the pen's tilt, are not), plus the
  fingertip forces G^+ w that give the pen the wrench w = [m (a_d - g) + lambda n; p_o x
  lambda n] (relative to the centre of mass; G the grasp matrix of the measured fingertips),
  lambda = lambda_d + a force PI (FORCE_KP, FORCE_KI) on the measured force, and a squeeze
  ``SQUEEZE`` N along each inward contact normal;
- ``impedance``: per fingertip K (p_d - p) + D (v_d - v) (K = IMPEDANCE_K's 3000 N/m,
  D = ``FINGER_D``; the errors less their common part along n), the same G^+ w with lambda =
  lambda_d (no force feedback) and squeeze, plus the hand's h.

Figures (``mujoco_scenes.scene_figures`` after SETTLE): the pen tip's force on the plane
along n as 20 ms means against lambda_d, the tip's distance from u_d's point across n, the
pen's orientation error from u_d's angles, the share of ticks without a pen-plane contact
point; ``hand_figures`` adds the share of ticks with fewer than three fingertip contacts,
the largest fingertip-to-contact-point distance of the rigid-grasp fit (the pen slipping in
the fingers), the law's own rigid-grasp residual and the means of the tip's tangential force
and its moment about the centre of mass. Logged per tick as well:
the tip's tangential force |f_t| (``friction``, N), its moment about the pen's centre of mass
(``friction_moment``, N m) and the moment of the generated law's object wrench G f_c
(``law_moment``, N m; NaN for a baseline).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedModule, StatusError
from ..simulation.grasp import Grasp, HandPlant
from ..simulation.integrator import State
from ..simulation.mujoco_plant import (
    DEFAULT_SOLREF,
    STIFF_SOLREF,
    MujocoPlant,
    Scene,
    cross3,
    set_contact,
)
from ..simulation.surface import SurfacePlant
from .common import Log
from .mujoco_contact import (
    DT,
    FORCE_KI,
    FORCE_KP,
    IMPEDANCE_K,
    SUBSTEPS,
    locked_joints,
    task_urdf,
)
from .mujoco_scenes import MOVE, RAMP, SETTLE, SceneRun, scene_figures
from .surfaces import HAND_REFERENCE_Q, numeric_surface, pen_figure8

CONTROLLERS = ("generated", "generated_frictionless", "osc", "impedance")
TIP_RADIUS, GRIP_RADIUS, PEN_TIP_RADIUS = 0.002, 0.01, 0.001  # m
FINGER_MU = 0.8  # fingertip friction (hand_scenario's mu, the controller's)
PEN_FORCE = 0.5  # N: lambda_d (pen_figure8's)
HAND_GAINS = (400.0, 40.0, 5.0)  # k_p (s^-2), k_v (s^-1), k_f (s^-1): docs/real-contact.md
MARGIN, S_MAX = 0.2, 20.0  # N: hand_scenario's friction margin and largest squeeze
SQUEEZE = 2.0  # N: the baselines' squeeze along each inward contact normal
# The baselines' fingertip gains: at the object gains of hand_control (100 s^-2 per fingertip,
# about 10 N/m on a fingertip's 0.1 kg) both baselines let the pen topple within 0.2 s
# (measured): its tilt about the sliding tip is held only through the fingertips' 1 cm lever,
# against the 0.5 N press 8 cm below. The impedance takes the other scenes' 3000 N/m with the
# damping critical on the fingertip's effective mass (0.097 kg at the start; the other scenes'
# 100 N s/m is unstable at 1 kHz on it); the OSC the same stiffness over that mass.
FINGER_D = 2.0 * np.sqrt(IMPEDANCE_K[0] * 0.097)  # N s/m
FINGER_KP = 3.0e4  # s^-2
FINGER_KV = 2.0 * np.sqrt(FINGER_KP)  # s^-1
IMPRATIO, NOSLIP = 10.0, 10  # MuJoCo's friction-to-normal impedance ratio, noslip iterations


def hand_scene(R: np.ndarray, c: np.ndarray, tips: dict[str, pin.SE3], grasp: Grasp,
               normal: np.ndarray, mu: float) -> Scene:
    """The pen, the plane and the fingertip spheres (module docstring): R, c the pen's
    orientation and centre of mass (world) at the start, ``tips`` each fingertip link's
    placement there (in the grasp's finger order), ``grasp`` the task's (contacts, normals,
    tool, mass, inertia), ``normal`` the plane's unit normal into it, ``mu`` the pen tip's
    friction."""
    contacts = np.asarray(grasp.contacts, dtype=float)
    normals = np.asarray(grasp.normals, dtype=float)
    tool = np.asarray(grasp.tool, dtype=float)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        # MuJoCo's friction is soft (a tangential load creeps at a rate proportional to it):
        # a held pen slides out of the fingers at the default impratio 1 and pyramidal cone
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = IMPRATIO
        spec.option.noslip_iterations = NOSLIP
        pen = spec.worldbody.add_body()
        pen.name = "hybridgen_pen"
        pen.pos = list(c)
        quat = pin.Quaternion(R)
        pen.quat = [quat.w, quat.x, quat.y, quat.z]
        pen.mass = float(grasp.mass)
        pen.ipos = [0.0, 0.0, 0.0]
        inertia = np.asarray(grasp.inertia, dtype=float)
        pen.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1],
                           inertia[0, 2], inertia[1, 2]]
        pen.explicitinertial = True
        pen.add_freejoint().name = "hybridgen_pen_free"
        grip = pen.add_geom()
        grip.name = "hybridgen_pen_grip"
        grip.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        grip.size = [GRIP_RADIUS, 0.02, 0.0]  # half length: the grip from 0 to 4 cm
        grip.pos = [0.0, 0.0, float(contacts[0, 2])]
        grip.mass = 0.0
        tip = pen.add_geom()
        tip.name = "hybridgen_pen_tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [PEN_TIP_RADIUS, 0.0, 0.0]
        tip.pos = list(tool - R.T @ (n * PEN_TIP_RADIUS))  # touching the plane at p_o
        tip.mass = 0.0
        set_contact(grip, FINGER_MU, STIFF_SOLREF)
        set_contact(tip, mu, DEFAULT_SOLREF)
        fingers = []
        for k, (name, frame) in enumerate(tips.items()):
            n_world = R @ normals[k]  # inward at the contact: the sphere lies outside the pen
            g = spec.body(name).add_geom()
            g.name = f"hybridgen_fingertip{k}"
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [TIP_RADIUS, 0.0, 0.0]
            g.pos = list(frame.rotation.T @ (-n_world * TIP_RADIUS))
            set_contact(g, FINGER_MU, STIFF_SOLREF)
            fingers.append(g.name)
        face = spec.worldbody.add_geom()
        face.name = "hybridgen_plane"
        face.type = mujoco.mjtGeom.mjGEOM_BOX
        half = (0.2, 0.2, 0.02)
        face.size = list(half)
        p_o = c + R @ tool
        face.pos = list(p_o + n * half[2])
        Rf = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n)
        face.quat = [Rf.w, Rf.x, Rf.y, Rf.z]
        set_contact(face, mu, DEFAULT_SOLREF)
        return (tip.name,), (face.name,)

    return add


def _desired(trajectory: object, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """u_d, u_dot_d, u_ddot_d (r) and lambda_d (1) at t: ``pen_figure8`` from MOVE s, at its
    start and at rest before; lambda_d ramped over RAMP s."""
    u, u_dot, u_ddot, lam = trajectory(max(t - MOVE, 0.0))  # type: ignore[operator]
    if t <= MOVE:
        u_dot, u_ddot = 0 * u_dot, 0 * u_ddot
    return u, u_dot, u_ddot, lam * min(t / RAMP, 1.0)


def hand(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
         duration: float = 2.0, scene: str = "") -> SceneRun:
    """001's hand on MuJoCo (module docstring): ``controller`` one of CONTROLLERS, the pen
    tip's friction ``mu``, ``duration`` s; the figures of ``scene_figures`` and
    ``hand_figures``."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    spec, grasp, robot = task.surface, task.grasp, task.robot
    if spec is None or grasp is None or list(spec.source.get("parameters", [])) != [
            "x", "y", "roll", "pitch", "yaw"]:
        raise ValueError(f"task '{task.name}': the hand needs hand_pen's [grasp] and its "
                         "[surface] (parameters x, y, roll, pitch, yaw)")
    surface = numeric_surface(spec)
    shape = SurfacePlant(robot.model, robot.frame, surface)  # phi, J_r, B of the plane
    u_zero = np.zeros(spec.r)
    n = shape.B(u_zero)[:3, 0] / np.linalg.norm(shape.B(u_zero)[:3, 0])
    trajectory = pen_figure8(force=PEN_FORCE)
    pen = HandPlant(robot.model, grasp, n, shape.phi(u_zero)[:3])
    q0, y0 = pen.place(shape.phi(_desired(trajectory, 0.0)[0]), HAND_REFERENCE_Q)
    R0 = pin.Quaternion(np.asarray(y0[3:])).toRotationMatrix()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    tips = {robot.model.frames[f].name: data.oMf[f].copy() for f in grasp.frame_ids}
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        q0, dt=DT, substeps=SUBSTEPS,
                        scene=hand_scene(R0, y0[:3], tips, grasp, n, mu))
    pen_id = plant.mj.body("hybridgen_pen").id
    fingertips = {plant.mj.geom(f"hybridgen_fingertip{k}").id for k in range(grasp.fingers)}
    grip = plant.mj.geom("hybridgen_pen_grip").id
    contacts_c, normals_c = np.asarray(grasp.contacts), np.asarray(grasp.normals)
    tool, mass = np.asarray(grasp.tool), float(grasp.mass)
    k_p, k_v, k_f = HAND_GAINS
    gravity = robot.model.gravity.linear
    z, zb, refusals = np.zeros(1), 0.0, 0
    log = Log()
    for k in range(int(round(duration / DT))):
        t = k * DT
        x = plant.state()
        d = plant.data
        R_pen, c_pen = d.xmat[pen_id].reshape(3, 3).copy(), d.xpos[pen_id].copy()
        p_o = c_pen + R_pen @ tool
        f_meas, tip_forces = np.zeros(3), []
        touching, held = 0, 0
        local = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            pair = {int(con.geom1), int(con.geom2)}
            if pair & fingertips and grip in pair:
                held += 1
            if pair != plant.tool_geoms | plant.env_geoms:
                continue
            mujoco.mj_contactForce(plant.mj, d, i, local)
            on_geom2 = con.frame.reshape(3, 3).T @ local[:3]
            force = on_geom2 if int(con.geom1) in plant.tool_geoms else -on_geom2
            f_meas += force
            tip_forces.append((con.pos.copy(), force))
            touching += 1
        u_d, u_dot_d, u_ddot_d, lambda_d = _desired(trajectory, t)
        X_d = shape.phi(u_d)
        R_d = pin.rpy.rpyToMatrix(X_d[3:])
        residual, law_moment = float("nan"), float("nan")
        f_t = f_meas - n * (n @ f_meas)  # the tip's friction on the plane (measured)
        if controller.startswith("generated"):
            try:
                g = module["grasp"](q=x.q, q_dot=x.v)
                # the pen tip on the plane, LWA at the law's p_o; generated_frictionless: k_t = 0,
                # hand_control without (F1) (Theorem 4's law as printed)
                m_o = sum((cross3(pos - g["X_s"][:3], force) for pos, force in tip_forces),
                          np.zeros(3))
                out = module["hand_control"](
                    q=x.q, q_dot=x.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                    lambda_d=lambda_d, f_meas=np.concatenate([f_meas, m_o]), z=z,
                    k_p=np.array([k_p]), k_v=np.array([k_v]), k_f=np.array([k_f]),
                    dt=np.array([DT]), mu=np.array([FINGER_MU]), margin=np.array([MARGIN]),
                    s_max=np.array([S_MAX]),
                    k_t=np.array([1.0 if controller == "generated" else 0.0]))
                z, tau = out["z_next"], out["tau"]
                residual = float(out["grasp_residual"][0])
                law_moment = float(np.linalg.norm((g["G"] @ out["f_c"])[3:]))
            except StatusError as err:
                tau, refusals = err.kept["tau_safe"], refusals + 1
        else:
            tau = _baseline(controller, robot.model, data, grasp.frame_ids, x, shape, u_d,
                            u_dot_d, u_ddot_d, R_d, n, contacts_c, normals_c, tool, mass,
                            gravity, float(lambda_d[0]), float(n @ f_meas), zb)
            zb += DT * (float(lambda_d[0]) - float(n @ f_meas))
        pin.framesForwardKinematics(robot.model, data, x.q)
        slip = max(float(np.linalg.norm(data.oMf[f].translation - (c_pen + R_pen @ c)))
                   for f, c in zip(grasp.frame_ids, contacts_c, strict=True))
        e = X_d[:3] - p_o
        log.add(t=t, q=x.q, f_n=[float(n @ f_meas)], f_d=lambda_d.copy(),
                path_error=float(np.linalg.norm(e - n * (n @ e))),
                orientation_error=float(np.linalg.norm(pin.log3(R_d @ R_pen.T))),
                contacts=touching, fingertip_contacts=held, slip=slip,
                grasp_residual=residual, tau=tau, friction=float(np.linalg.norm(f_t)),
                friction_moment=float(np.linalg.norm(cross3(p_o - c_pen, f_t))),
                law_moment=law_moment)
        if not np.all(np.isfinite(tau)) or np.linalg.norm(e) > 0.05:
            break
        plant.step(tau)
    run = SceneRun(controller, scene, log, scene_figures(log, refusals, duration))
    run.figures.update(hand_figures(log, grasp.fingers))
    return run


def _baseline(controller: str, model: pin.Model, data: pin.Data, frames: Sequence[int],
              x: State, shape: SurfacePlant, u_d: np.ndarray, u_dot_d: np.ndarray,
              u_ddot_d: np.ndarray, R_d: np.ndarray, n: np.ndarray, contacts: np.ndarray,
              normals: np.ndarray, tool: np.ndarray, mass: float, gravity: np.ndarray,
              lambda_d: float, lambda_m: float, zb: float) -> np.ndarray:
    """The per-fingertip OSC or impedance (module docstring) from Pinocchio numerics: tau
    (nv) = h + sum_i J_i^T (motion_i + f_i), motion_i across n, f = G^+ w + SQUEEZE R_d n_i."""
    M = pin.crba(model, data, x.q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, x.q, x.v)
    pin.forwardKinematics(model, data, x.q, x.v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, x.q)
    pin.updateFramePlacements(model, data)
    X_d = shape.phi(u_d)
    J_r = shape.J_r(u_d)
    v_o, a_o = J_r[:3] @ u_dot_d, J_r[:3] @ u_ddot_d  # the angles are held: omega_d = 0
    com_d = X_d[:3] - R_d @ tool
    lam = lambda_d if controller == "impedance" else (
        lambda_d + FORCE_KP * (lambda_d - lambda_m) + FORCE_KI * zb)
    w = np.concatenate([mass * (a_o - gravity) + lam * n, cross3(R_d @ tool, lam * n)])
    G = np.vstack([np.hstack([np.eye(3)] * len(frames)),
                   np.hstack([pin.skew(R_d @ c) for c in contacts])])
    f = np.linalg.pinv(G) @ w + SQUEEZE * np.concatenate([R_d @ c for c in normals])
    # the fingertips' errors less their common part along n (the pen's translation along n,
    # force-controlled); their differences along n (the pen's tilt) stay under motion control
    Js, e, e_v, a0 = [], [], [], []
    for i, frame in enumerate(frames):
        J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        Js.append(J)
        e.append(com_d + R_d @ contacts[i] - data.oMf[frame].translation)
        e_v.append(v_o - J @ x.v)
        a0.append(pin.getFrameClassicalAcceleration(model, data, frame,
                                                    pin.LOCAL_WORLD_ALIGNED).linear)
    common = np.outer(n, n)
    e_n, e_v_n = common @ np.mean(e, axis=0), common @ np.mean(e_v, axis=0)
    tau = h.copy()
    for i, J in enumerate(Js):
        if controller == "osc":
            Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
            motion = Lam @ (a_o - common @ a_o + FINGER_KV * (e_v[i] - e_v_n)
                            + FINGER_KP * (e[i] - e_n) - a0[i])
        else:
            motion = IMPEDANCE_K[0] * (e[i] - e_n) + FINGER_D * (e_v[i] - e_v_n)
        tau += J.T @ (motion + f[3 * i:3 * i + 3])
    return tau


def hand_figures(log: Log, fingers: int) -> dict[str, float]:
    """After SETTLE s: the share of ticks with fewer than ``fingers`` fingertip-pen contact
    points, the largest fingertip-to-contact-point distance (the pen slipping in the fingers,
    m, MuJoCo's), the generated law's own rigid-grasp residual (largest, m; NaN for a
    baseline), the mean tangential force of the tip on the plane (N) and the mean of its
    moment about the pen's centre of mass (N m)."""
    late = log["t"] >= SETTLE
    residual = log["grasp_residual"][late]
    return {"fingertip_loss": float(np.mean(log["fingertip_contacts"][late] < fingers)),
            "slip_max": float(log["slip"][late].max()),
            "friction_mean": float(log["friction"][late].mean()),
            "friction_moment_mean": float(log["friction_moment"][late].mean()),
            "grasp_residual_max": float(np.nanmax(residual))
            if np.isfinite(residual).any() else float("nan")}


def _cell(f: dict[str, float]) -> str:
    """One cell of ``main``'s table (docs/real-contact.md, "The hand pressing the pen")."""
    return (f"{f['force_error_mean']:.4f} N, {1e3 * f['path_error_mean']:.2f} mm, "
            f"{np.degrees(f['orientation_error_max']):.2f} deg, "
            f"{100 * f['contact_loss']:.0f} %, {100 * f['fingertip_loss']:.0f} %, "
            f"slip {1e3 * f['slip_max']:.2f} mm")


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_hand``: every controller at mu = 0, 0.3
    and 1 at the pen tip, 2 s each, printed as markdown (about 15 s)."""
    from pathlib import Path

    from ...derive.task import load_task
    from ..core import load
    from .mujoco_contact import scene_table

    root = Path(__file__).resolve().parents[2]
    task = load_task(root / "tasks" / "hand_pen.toml")
    module = load(root / "generated" / "hand_pen")
    runs = [hand(module, task, c, mu, 2.0, f"mu={mu:g} at the pen tip")
            for mu in (0.0, 0.3, 1.0) for c in CONTROLLERS]
    print(scene_table(runs, _cell))


if __name__ == "__main__":
    main()
