"""Issue 14 item 3, the other papers' scenes on MuJoCo (``simulation.mujoco_plant``), each
generated controller against the Khatib OSC and Cartesian impedance baselines of
``mujoco_contact`` in the same scene.

Paper 004's push (``push``, tasks/panda_push.toml, as ``contact.push_scenario`` runs it on the
Pinocchio plant): the Panda's tool tip, a ``TIP_RADIUS`` sphere whose lowest point is the TCP
at the start, presses on a plate the controller does not model: a box body on a slide joint
along the task's contact normal n (world), MuJoCo's joint spring and damper (``PLATE``: the
1 kg, 2000 N/m, 60 N s/m plate of ``closed_loop.unknown_env_loop``; gravity compensated, so
the spring's rest is the start), its top face through the tip at the start. The desired force
ramps to ``F_PUSH`` over ``RAMP`` s while the tip slides ``AMP`` sin(``W`` t) along the plate
(``push_scenario``'s motion), orientation held. Controllers (``CONTROLLERS``):

- ``generated``: 004's controller (13), ``unknown_env_control`` on generated/panda_push, as
  ``push_scenario``: S1 = T, T2 = N from ``contact`` (v_e = 0: the plate's motion unknown),
  u_m = T1^T (a_d + k_v (v_d - theta) + k_p e), u_f = f_d + 2 s^-1 * integral of
  (f_d - alpha), alpha = n . (the MuJoCo wrench's force), tau_0 = -5 q_dot;
- ``generated_s1``: the same with u_m the S1 coordinates of the motion command
  (least squares, S1 a1 = a_cmd) instead of T1^T a_cmd: T1 is S1's dual in (13)'s metric, so
  T1^T also reads the pose error along n (the plate's deflection, which the motion channel
  cannot remove) into the motion channel;
- ``osc``: ``mujoco_contact``'s Khatib OSC (Pinocchio): motion on the five directions other
  than n, force PI along n (k_p = 0.2, k_i = 5 s^-1) plus damping k_v;
- ``impedance``: ``mujoco_contact``'s Cartesian impedance (Pinocchio) with no stiffness along
  n (a set-point along n means nothing on a plate that yields): F = K e + D (v_d - v) +
  n f_d, K = (0 along n, 3000 N/m across, 150 N m/rad).

Paper 000's Fig. 1 (``rod``, tasks/panda_rod.toml, as ``contact.rod_scenario`` runs it on
``ContactPlant``): the task's payload (the 0.4 kg rod) welded to the TCP, a ``ROD_END_RADIUS``
sphere at each of the two vertices, each on a fixed box face normal to the vertex's normal;
alpha_d = (10 + 3 sin 3t, 8) N ramped in over ``RAMP`` s, after ``MOVE`` s the rod slides
5 cm sin 2t along n1 x n2 and turns 0.3 sin 2t rad about its axis. ``generated``: contact ->
force_loop (the MuJoCo wrench at the contacts, so Lambda_0o = 0; k_p = 0.2, k_i = 5 s^-1) ->
decoupled_control (21) with A = Lambda_0, B = Lambda_0^-1 on generated/panda_rod; the
baselines with N the two contacts' wrench basis.

Paper 001's Example 2 (``sphere``, tasks/ur5_sphere.toml, as ``surfaces.cole_scenario``
runs it on ``SurfacePlant``): the UR5's tool0 on a fixed MuJoCo sphere of the task's radius r
about its centre c (a ``TIP_RADIUS`` sphere tip touching it at tool0's origin at u = 0,
``SPHERE_Q``); lambda_d = (0, 0, f_d), f_d ramped to ``SPHERE_FORCE`` over ``RAMP`` s, u_d =
(``SPHERE_RATE`` (t - ``MOVE``), 0, 0) after ``MOVE`` s. ``generated`` is ``cole_control``
(24) on generated/ur5_sphere (the MuJoCo wrench as f_meas, ``COLE_GAINS``); the baselines
track the pose phi(u_d) (position on the sphere, roll-pitch-yaw g + u_d) with the force along
the inward normal at the tool's position.

Paper 001's Example 3 (``figure8``, tasks/ur5_figure8.toml): a fixed MuJoCo box whose face is
the task's plane y = a x + b z + c through tool0's origin at ``FIGURE8_Q``, the sphere tip on
it; lambda_d = f_d ramped to ``FIGURE8_FORCE``, after ``MOVE`` s the figure 8 of
``surfaces.figure8_trajectory`` (``FIGURE8_SIZE``, ``FIGURE8_OMEGA``) about the start's u,
angles held. ``generated``: ``cole_control`` on generated/ur5_figure8; the baselines track
phi(u_d) with the force along the plane's normal.

Figures (``scene_figures``) after ``SETTLE`` s: the normal force's 20 ms means against
f_d's (mean and max |error|, N; the worst contact's with several), the path error across the
normals (mean and max, m), the orientation error (max, rad), the share of ticks with fewer
tool-environment contact points than contacts (each sphere on a face or sphere makes one)
and the plate's largest deflection (m).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedModule, StatusError
from ..simulation.integrator import State
from ..simulation.mujoco_plant import DEFAULT_SOLREF, STIFF_SOLREF, MujocoPlant, Scene, set_contact
from .common import Log, reference_configuration
from .mujoco_contact import (
    DT,
    FORCE_KI,
    FORCE_KP,
    IMPEDANCE_D,
    IMPEDANCE_K,
    K_P,
    K_V,
    SUBSTEPS,
    TAU_0,
    WINDOW,
    _null_damping,
    _operational,
    _osc,
    _pinocchio_terms,
    locked_joints,
    scene_table,
    task_urdf,
)
from .surfaces import figure8_trajectory

CONTROLLERS = ("generated", "generated_s1", "osc", "impedance")
PLATE = (1.0, 2000.0, 60.0)  # kg, N/m, N s/m: closed_loop.unknown_env_loop's plate
TIP_RADIUS = 0.005  # m
ROD_END_RADIUS = 0.01  # m: the rod's radius (tasks/panda_rod.toml)
F_PUSH, RAMP, SETTLE = 15.0, 0.2, 0.5  # N (push_scenario's u_f target), s, s
AMP, W = 0.05, 3.0  # m, rad/s: push_scenario's slide
PUSH_FORCE_GAIN = 2.0  # 1/s: push_scenario's integral gain on the force error
SPHERE_Q = np.array([0.0, -1.2, 1.5, -0.3, 1.57, 0.0])  # rad: the UR5 at u = 0 (the task file)
SPHERE_RATE, MOVE, SPHERE_FORCE = 0.3, 0.5, 2.0  # rad/s (001 Ex. 2's u_d = 0.3 t), s, N
COLE_GAINS = (K_P, K_V, 5.0)  # k_p (s^-2), k_v (s^-1) as the baselines; k_f (s^-1) cole_scenario's
FIGURE8_Q = np.array([0.5, -1.3, 1.7, -0.4, 0.9, 0.2])  # rad: the UR5 on the plane (task file)
FIGURE8_SIZE, FIGURE8_OMEGA, FIGURE8_FORCE = 0.1, 1.0, 1.0  # m, rad/s, N (001 Example 3)
PUSH_SCENES = {"mu=0": (0.0, False), "mu=0.3": (0.3, False), "mu=0.3, stiff contact": (0.3, True)}


@dataclass
class SceneRun:
    """One controller in one scene: the per-tick log and the figures."""

    controller: str
    scene: str
    log: Log
    figures: dict[str, float]


def plate_scene(normal: np.ndarray, mu: float, stiff: bool) -> Scene:
    """004's plate on a spring along ``normal`` (world, the direction the tool pushes) under a
    sphere tip on the operational frame (module docstring); friction ``mu`` on both geoms,
    MuJoCo's default or the stiff (2 ms) solref."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    solref = STIFF_SOLREF if stiff else DEFAULT_SOLREF
    mass, stiffness, damping = PLATE
    half = (0.2, 0.2, 0.01)  # m

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        tip = body.add_geom()
        tip.name = "hybridgen_tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [TIP_RADIUS, 0.0, 0.0]
        tip.pos = list(oMf.rotation.T @ (-n * TIP_RADIUS))  # lowest point along n: the TCP
        plate = spec.worldbody.add_body()
        plate.name = "hybridgen_plate"
        plate.pos = list(oMf.translation + n * half[2])  # top face through the TCP
        plate.mass = mass
        plate.inertia = [0.01, 0.01, 0.01]
        plate.explicitinertial = True
        plate.gravcomp = 1.0
        joint = plate.add_joint()
        joint.name = "hybridgen_plate_slide"
        joint.type = mujoco.mjtJoint.mjJNT_SLIDE
        joint.axis = list(n)
        joint.stiffness = stiffness
        joint.damping = damping
        face = plate.add_geom()
        face.name = "hybridgen_plate_face"
        face.type = mujoco.mjtGeom.mjGEOM_BOX
        face.size = list(half)
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n)
        face.quat = [R.w, R.x, R.y, R.z]
        for g in (tip, face):
            set_contact(g, mu, solref)
        return (tip.name,), (face.name,)

    return add


@dataclass
class Sample:
    """The desired motion and force at one tick: pose (p_d, R_d), twist and acceleration
    (v_d, a_d: 6, world, linear first), normal force f_d (N) along the unit n (world, the
    direction the tool pushes); with several contacts their wrench basis N (6 x r, LWA at the
    frame) and the desired forces alpha_d (r, N) instead."""

    p_d: np.ndarray
    R_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    f_d: float
    n: np.ndarray
    N: np.ndarray | None = None
    alpha_d: np.ndarray | None = None

    @property
    def wrenches(self) -> np.ndarray:
        """N (6 x r): the given one, or (n, 0)."""
        return self.N if self.N is not None else np.concatenate([self.n, np.zeros(3)])[:, None]

    @property
    def alphas(self) -> np.ndarray:
        """alpha_d (r): the given one, or (f_d,)."""
        return self.alpha_d if self.alpha_d is not None else np.array([self.f_d])


Desired = Callable[[float, np.ndarray], Sample]  # (t, the frame's position) -> Sample
# the generated tick: (t, state, f_meas, sample, pose error e) -> tau; raises StatusError
Generated = Callable[[float, State, np.ndarray, Sample, np.ndarray], np.ndarray]


def _baseline(controller: str, task: Task, data: pin.Data, x: State, s: Sample, e: np.ndarray,
              alpha: np.ndarray, zn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mujoco_contact``'s OSC (force PI on alpha along N, motion on the complement of
    range(N)) or impedance (no stiffness on range(N), N alpha_d feed-forward) from Pinocchio
    numerics: (tau, the OSC's force integrals). One contact: N = (n, 0)."""
    robot = task.robot
    M, h, J, Jdqd = _pinocchio_terms(robot.model, data, robot.frame_id, x.q, x.v)
    twist = J @ x.v
    N, alpha_d = s.wrenches, s.alphas
    along = N @ np.linalg.solve(N.T @ N, N.T)  # Euclidean projector onto range(N)
    if controller == "osc":
        zn = zn + DT * (alpha_d - alpha)
        a = s.a_d + K_V * (s.v_d - twist) + K_P * e
        a = a - along @ a - K_V * (along @ twist)
        force = N @ (alpha_d + FORCE_KP * (alpha_d - alpha) + FORCE_KI * zn)
        return _osc(M, h, J, Jdqd, a, force, x.v), zn
    F = IMPEDANCE_K * (e - along @ e) + IMPEDANCE_D * (s.v_d - twist) + N @ alpha_d
    return J.T @ F + h + _null_damping(J, _operational(M, J)[1], x.v), zn


def _run(plant: MujocoPlant, task: Task, controller: str, desired: Desired,
         generated: Generated, duration: float, scene: str,
         probe: Callable[[], dict[str, float]] = dict) -> SceneRun:
    """``controller`` on ``plant`` for ``duration`` s: ``generated`` for the generated ones,
    ``_baseline`` otherwise; ``probe`` adds scene quantities to the log. A run stops on a
    non-finite torque or 10 cm off the desired position."""
    data = task.robot.model.createData()
    zn, refusals = np.zeros(0), 0
    log = Log()
    for k in range(int(round(duration / DT))):
        t = k * DT
        x = plant.state()
        f_meas, contacts = plant.wrench()
        R, p = plant.placement()
        s = desired(t, p)
        N = s.wrenches
        alpha = np.linalg.lstsq(N, f_meas, rcond=None)[0]  # n . f for one contact
        zn = zn if zn.size else np.zeros(alpha.size)
        e = np.concatenate([s.p_d - p, pin.log3(s.R_d @ R.T)])
        if controller.startswith("generated"):
            try:
                tau = generated(t, x, f_meas, s, e)
            except StatusError as err:
                tau, refusals = err.kept["tau_safe"], refusals + 1
        else:
            tau, zn = _baseline(controller, task, data, x, s, e, alpha, zn)
        linear = np.linalg.svd(N[:3], full_matrices=False)[0]  # the normals' span
        e_t = e[:3] - linear @ (linear.T @ e[:3])
        log.add(t=t, f_n=alpha, f_d=s.alphas, path_error=np.linalg.norm(e_t),
                orientation_error=np.linalg.norm(e[3:]), contacts=contacts, tau=tau, **probe())
        if not np.all(np.isfinite(tau)) or np.linalg.norm(e[:3]) > 0.1:
            break
        plant.step(tau)
    return SceneRun(controller, scene, log, scene_figures(log, refusals, duration))


def push(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
         stiff: bool = False, duration: float = 1.5, scene: str = "") -> SceneRun:
    """004's push on MuJoCo (module docstring): ``controller`` one of CONTROLLERS, friction
    ``mu``, ``duration`` s at 1 kHz from rest at the task robot's reference configuration."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    contact = task.contact
    if contact is None or contact.normals is None or len(contact.normals) != 1:
        raise ValueError(f"task '{task.name}': the push needs one face-vertex contact "
                         "([contact] vertices)")
    robot = task.robot
    n = np.asarray(contact.normals[0], dtype=float)
    n /= np.linalg.norm(n)
    q0 = reference_configuration(robot.model, robot.frame_id)
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        q0, dt=DT, substeps=SUBSTEPS, scene=plate_scene(n, mu, stiff))
    slide_adr = int(plant.mj.joint("hybridgen_plate_slide").qposadr[0])
    R0, p0 = plant.placement()
    slide = np.cross(n, [0.0, 1.0, 0.0])
    slide /= np.linalg.norm(slide)
    zeros6 = np.zeros(6)
    integral = 0.0

    def desired(t: float, p: np.ndarray) -> Sample:
        sn, cn = np.sin(W * t), np.cos(W * t)
        return Sample(p0 + slide * AMP * sn, R0,
                      np.concatenate([slide * AMP * W * cn, np.zeros(3)]),
                      np.concatenate([-slide * AMP * W * W * sn, np.zeros(3)]),
                      F_PUSH * min(t / RAMP, 1.0), n)

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal integral
        c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
        S1, T2 = c["T"], c["N"].reshape(6, -1)
        a_cmd = s.a_d + K_V * (s.v_d - c["theta"]) + K_P * e
        integral += DT * (s.f_d - float(n @ f_meas[:3]))
        probe = module["unknown_env_control"](
            q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=np.zeros(S1.shape[1]), u_f=np.zeros(1),
            tau_0=np.zeros(robot.nv))
        u_m = (probe["T1"].T @ a_cmd if controller == "generated"
               else np.linalg.lstsq(S1, a_cmd, rcond=None)[0])
        return module["unknown_env_control"](
            q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=u_m,
            u_f=np.array([s.f_d + PUSH_FORCE_GAIN * integral]), tau_0=-TAU_0 * x.v)["tau"]

    return _run(plant, task, controller, desired, generated, duration, scene,
                lambda: {"plate": float(plant.data.qpos[slide_adr])})


def _cole(module: GeneratedModule, u_of: Callable[[float], tuple[np.ndarray, ...]],
          lambda_of: Callable[[float], np.ndarray]) -> Generated:
    """001's ``cole_control`` (24) as the generated tick: u_d, u_dot_d, u_ddot_d from
    ``u_of(t)``, lambda_d = ``lambda_of(f_d)``, the MuJoCo wrench as f_meas, ``COLE_GAINS``."""
    z: list[np.ndarray] = []

    def tick(t: float, x: State, f_meas: np.ndarray, s: Sample, e: np.ndarray) -> np.ndarray:
        u_d, u_dot_d, u_ddot_d = u_of(t)
        lambda_d = lambda_of(s.f_d)
        out = module["cole_control"](
            q=x.q, q_dot=x.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d, lambda_d=lambda_d,
            f_meas=f_meas, z=z[-1] if z else np.zeros(lambda_d.size),
            k_p=np.array([COLE_GAINS[0]]), k_v=np.array([COLE_GAINS[1]]),
            k_f=np.array([COLE_GAINS[2]]), dt=np.array([DT]))
        z[:] = [out["z_next"]]
        return out["tau"]

    return tick


def plane_scene(normal: np.ndarray, mu: float, stiff: bool) -> Scene:
    """001 Example 3's plane: a fixed box whose face, normal to ``normal`` (world, the direction
    the tool presses), passes through the operational frame's origin at the start, under a
    sphere tip touching it there; friction ``mu``, default or stiff solref."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    solref = STIFF_SOLREF if stiff else DEFAULT_SOLREF
    half = (0.4, 0.4, 0.02)  # m

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        tip = body.add_geom()
        tip.name = "hybridgen_tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [TIP_RADIUS, 0.0, 0.0]
        tip.pos = list(oMf.rotation.T @ (-n * TIP_RADIUS))
        face = spec.worldbody.add_geom()
        face.name = "hybridgen_plane"
        face.type = mujoco.mjtGeom.mjGEOM_BOX
        face.size = list(half)
        face.pos = list(oMf.translation + n * half[2])
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n)
        face.quat = [R.w, R.x, R.y, R.z]
        for g in (tip, face):
            set_contact(g, mu, solref)
        return (tip.name,), (face.name,)

    return add


def figure8(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
            stiff: bool = False, duration: float = 3.0, scene: str = "") -> SceneRun:
    """001 Example 3 on MuJoCo (module docstring): ``controller`` ("generated" is
    ``cole_control``), friction ``mu``, ``duration`` s from rest at FIGURE8_Q."""
    if controller not in ("generated", "osc", "impedance"):
        raise ValueError(f"controller must be generated, osc or impedance, got {controller!r}")
    spec = task.surface
    if spec is None or list(spec.source.get("parameters", [])) != ["x", "z", "roll", "pitch",
                                                                    "yaw"]:
        raise ValueError(f"task '{task.name}': the figure 8 needs 001 Example 3's [surface] "
                         "(parameters x, z, roll, pitch, yaw)")
    k = {name: float(v) for name, v in dict(spec.source["constants"]).items()}
    a, b, c = k["a"], k["b"], k["c"]
    n = np.array([-a, 1.0, -b]) / np.linalg.norm([-a, 1.0, -b])
    robot = task.robot
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        FIGURE8_Q, dt=DT, substeps=SUBSTEPS, scene=plane_scene(n, mu, stiff))
    R0, p0 = plant.placement()
    u_ref = np.concatenate([p0[[0, 2]], pin.rpy.matrixToRpy(R0)])
    path = figure8_trajectory(u_ref, FIGURE8_SIZE, FIGURE8_OMEGA)

    def u_of(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The figure 8 from MOVE s, at rest at u_ref before."""
        u, u_dot, u_ddot, _ = path(max(t - MOVE, 0.0))
        return (u, u_dot, u_ddot) if t > MOVE else (u, 0 * u_dot, 0 * u_ddot)

    def desired(t: float, p: np.ndarray) -> Sample:
        u, u_dot, u_ddot = u_of(t)  # angles fixed: no angular velocity
        lift = np.array([[1.0, 0.0], [a, b], [0.0, 1.0]])  # (x, z) -> the point on the plane
        return Sample(np.array([u[0], a * u[0] + b * u[1] + c, u[1]]),
                      pin.rpy.rpyToMatrix(u[2:]),
                      np.concatenate([lift @ u_dot[:2], np.zeros(3)]),
                      np.concatenate([lift @ u_ddot[:2], np.zeros(3)]),
                      FIGURE8_FORCE * min(t / RAMP, 1.0), n)

    return _run(plant, task, controller, desired, _cole(module, u_of, lambda f_d: np.array([f_d])),
                duration, scene)


def sphere_scene(centre: np.ndarray, radius: float, mu: float, stiff: bool) -> Scene:
    """001 Example 2's sphere (``radius`` m about ``centre``, world, fixed) under a sphere tip
    on the operational frame, touching it at the frame's origin at the start (the tip's centre
    ``TIP_RADIUS`` out along the sphere's outward normal there); friction ``mu``, MuJoCo's
    default or the stiff (2 ms) solref."""
    solref = STIFF_SOLREF if stiff else DEFAULT_SOLREF
    c = np.asarray(centre, dtype=float)

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        out = (oMf.translation - c) / np.linalg.norm(oMf.translation - c)
        tip = body.add_geom()
        tip.name = "hybridgen_tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [TIP_RADIUS, 0.0, 0.0]
        tip.pos = list(oMf.rotation.T @ (out * TIP_RADIUS))
        ball = spec.worldbody.add_geom()
        ball.name = "hybridgen_sphere"
        ball.type = mujoco.mjtGeom.mjGEOM_SPHERE
        ball.size = [radius, 0.0, 0.0]
        ball.pos = list(c)
        for g in (tip, ball):
            set_contact(g, mu, solref)
        return (tip.name,), (ball.name,)

    return add


def sphere(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
           stiff: bool = False, duration: float = 2.0, scene: str = "") -> SceneRun:
    """001 Example 2 on MuJoCo (module docstring): ``controller`` ("generated" is
    ``cole_control``), friction ``mu``, ``duration`` s from rest at SPHERE_Q (u = 0)."""
    if controller not in ("generated", "osc", "impedance"):
        raise ValueError(f"controller must be generated, osc or impedance, got {controller!r}")
    spec = task.surface
    if spec is None or list(spec.source.get("parameters", [])) != ["alpha", "theta", "psi"]:
        raise ValueError(f"task '{task.name}': the sphere needs 001 Example 2's [surface] "
                         "(parameters alpha, theta, psi)")
    k = {name: float(v) for name, v in dict(spec.source["constants"]).items()}
    r, c = k["r"], np.array([k["cx"], k["cy"], k["cz"]])
    g = np.array([k["g1"], k["g2"], k["g3"]])
    robot = task.robot
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        SPHERE_Q, dt=DT, substeps=SUBSTEPS,
                        scene=sphere_scene(c, r, mu, stiff))

    def u_of(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u_d, u_dot_d, u_ddot_d (001 Example 2: alpha = SPHERE_RATE (t - MOVE) after MOVE
        s)."""
        return (np.array([SPHERE_RATE * max(t - MOVE, 0.0), 0.0, 0.0]),
                np.array([SPHERE_RATE if t > MOVE else 0.0, 0.0, 0.0]), np.zeros(3))

    def desired(t: float, p: np.ndarray) -> Sample:
        (alpha, theta, psi), u_dot, _ = u_of(t)
        radial = np.array([np.cos(theta) * np.sin(alpha), np.cos(theta) * np.cos(alpha),
                           np.sin(theta)])
        p_d = c + r * radial
        rpy = g + np.array([alpha, theta, psi])
        # alpha only: dp/dalpha = r cos(theta) (cos alpha, -sin alpha, 0), constant omega
        v_lin = r * np.cos(theta) * np.array([np.cos(alpha), -np.sin(alpha), 0.0]) * u_dot[0]
        a_lin = -r * np.cos(theta) * np.array([np.sin(alpha), np.cos(alpha), 0.0]) * u_dot[0]**2
        omega = pin.rpy.computeRpyJacobian(rpy, pin.WORLD) @ u_dot
        inward = (c - p) / np.linalg.norm(c - p)
        return Sample(p_d, pin.rpy.rpyToMatrix(rpy), np.concatenate([v_lin, omega]),
                      np.concatenate([a_lin, np.zeros(3)]), SPHERE_FORCE * min(t / RAMP, 1.0),
                      inward)

    return _run(plant, task, controller, desired,
                _cole(module, u_of, lambda f_d: np.array([0.0, 0.0, f_d])), duration, scene)


def rod_scene(task: Task, mu: float, stiff: bool) -> Scene:
    """000 Fig. 1's rod and faces: the task's payload (the rod: mass, inertia at the frame)
    welded to the operational frame's body, a ``ROD_END_RADIUS`` sphere at each of the task's
    vertices whose extreme point along that vertex's normal is the vertex, and a fixed box
    face normal to it through the vertex at the start; friction ``mu``, default or stiff
    solref."""
    contact, payload = task.contact, task.robot.payload
    assert contact is not None and contact.positions is not None and contact.normals is not None
    assert payload is not None
    solref = STIFF_SOLREF if stiff else DEFAULT_SOLREF

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        rod = body.add_body()
        rod.name = "hybridgen_rod"
        rod.mass = payload.mass
        rod.ipos = list(payload.com)
        rod.fullinertia = [payload.inertia[0][0], payload.inertia[1][1], payload.inertia[2][2],
                           payload.inertia[0][1], payload.inertia[0][2], payload.inertia[1][2]]
        rod.explicitinertial = True
        ends, faces = [], []
        for i, (position, normal) in enumerate(zip(contact.positions, contact.normals,
                                                   strict=True)):
            n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
            end = rod.add_geom()
            end.name = f"hybridgen_rod_end{i}"
            end.type = mujoco.mjtGeom.mjGEOM_SPHERE
            end.size = [ROD_END_RADIUS, 0.0, 0.0]
            end.pos = list(np.asarray(position) - oMf.rotation.T @ (n * ROD_END_RADIUS))
            face = spec.worldbody.add_geom()
            face.name = f"hybridgen_face{i}"
            face.type = mujoco.mjtGeom.mjGEOM_BOX
            face.size = [0.1, 0.1, 0.02]
            face.pos = list(oMf.act(np.asarray(position, dtype=float)) + n * 0.02)
            R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n)
            face.quat = [R.w, R.x, R.y, R.z]
            for g in (end, face):
                set_contact(g, mu, solref)
            ends.append(end.name)
            faces.append(face.name)
        return ends, faces

    return add


def rod(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
        stiff: bool = False, duration: float = 2.5, scene: str = "") -> SceneRun:
    """000 Fig. 1 on MuJoCo (module docstring): ``controller`` ("generated": contact ->
    force_loop -> decoupled_control, A = Lambda_0, B = Lambda_0^-1, as ``rod_scenario``),
    friction ``mu``, ``duration`` s from rest at the reference configuration."""
    if controller not in ("generated", "osc", "impedance"):
        raise ValueError(f"controller must be generated, osc or impedance, got {controller!r}")
    contact, robot = task.contact, task.robot
    if (contact is None or contact.positions is None or contact.normals is None
            or len(contact.normals) != 2 or robot.payload is None):
        raise ValueError(f"task '{task.name}': the rod needs two face-vertex contacts "
                         "([contact] vertices) and [robot.payload]")
    q0 = reference_configuration(robot.model, robot.frame_id)
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        q0, dt=DT, substeps=SUBSTEPS, scene=rod_scene(task, mu, stiff))
    R0, p0 = plant.placement()
    n1, n2 = (np.asarray(v, dtype=float) for v in contact.normals)
    slide = np.cross(n1, n2) / np.linalg.norm(np.cross(n1, n2))
    axis = R0 @ (contact.positions[0] - contact.positions[1])
    axis /= np.linalg.norm(axis)
    amp, turn, w = 0.05, 0.3, 2.0  # m, rad, rad/s: rod_scenario's
    zeros6, zeros66 = np.zeros(6), np.zeros((6, 6))
    z = np.zeros(2)

    def desired(t: float, p: np.ndarray) -> Sample:
        tm = max(t - MOVE, 0.0)
        sn = np.sin(w * tm)
        cn = np.cos(w * tm) if t > MOVE else 0.0  # at rest until MOVE
        R = pin.exp3(axis * turn * sn) @ R0
        Rm, pm = plant.placement()
        N = np.stack([np.concatenate([n, np.cross(Rm @ np.asarray(r), n)])
                      for r, n in zip(contact.positions, (n1, n2), strict=True)], axis=1)
        alpha_d = np.array([10.0 + 3.0 * np.sin(3.0 * tm), 8.0]) * min(t / RAMP, 1.0)
        return Sample(p0 + slide * amp * sn, R,
                      w * cn * np.concatenate([slide * amp, axis * turn]),
                      -w * w * sn * np.concatenate([slide * amp, axis * turn]),
                      float(alpha_d[0]), n1, N, alpha_d)

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal z
        c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
        L0 = module["contact_dynamics"](q=x.q, q_dot=x.v, f=zeros6, N=c["N"], T=c["T"],
                                        T_dot_beta=c["T_dot_beta"], Phi_e=zeros66,
                                        b_e=zeros6)["Lambda_0"]
        u = s.a_d + K_V * (s.v_d - c["theta"]) + K_P * e - c["T_dot_beta"]
        fl = module["force_loop"](f_meas=f_meas, theta=c["theta"], N=c["N"],
                                  Lambda_0o=zeros66, alpha_d=s.alphas, z=z,
                                  k_p=np.full(2, FORCE_KP), k_i=np.full(2, FORCE_KI),
                                  dt=np.array([DT]))
        z = fl["z_next"]
        return module["decoupled_control"](
            q=x.q, q_dot=x.v, N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"], Phi_e=zeros66,
            b_e=zeros6, A=L0, B=np.linalg.inv(L0), theta_dot_prime_u=u, f_c_u=fl["f_c_u"],
            tau_0=-TAU_0 * x.v)["tau"]

    return _run(plant, task, controller, desired, generated, duration, scene)


def scene_figures(log: Log, refusals: int, duration: float) -> dict[str, float]:
    """The figures after SETTLE s (module docstring); ``time`` the seconds simulated (less
    than ``duration`` when a run stopped: non-finite torque or 10 cm off the path)."""
    t, f_n = log["t"], log["f_n"]  # f_n, f_d: ticks x r
    def mean(f: np.ndarray) -> np.ndarray:  # causal 20 ms means, per column
        return np.stack([np.convolve(c, np.ones(WINDOW) / WINDOW, mode="full")[:t.size]
                         for c in f.T], axis=1)

    late = t >= SETTLE
    nan = float("nan")
    force_error = np.abs(mean(f_n) - mean(log["f_d"])).max(axis=1)[late]  # the worst contact
    return {
        "force_error_mean": float(force_error.mean()) if late.any() else nan,
        "force_error_max": float(force_error.max()) if late.any() else nan,
        "path_error_mean": float(log["path_error"][late].mean()) if late.any() else nan,
        "path_error_max": float(log["path_error"][late].max()) if late.any() else nan,
        "orientation_error_max": float(log["orientation_error"][late].max())
        if late.any() else nan,
        "contact_loss": float(np.mean(log["contacts"][late] < f_n.shape[1]))
        if late.any() else nan,
        "plate_max": float(np.abs(log["plate"]).max()) if "plate" in log.rows else nan,
        "time": float(t[-1] + DT) if t.size else 0.0,
        "duration": duration,
        "refusals": float(refusals),
    }


def _scene_cell(f: dict[str, float]) -> str:
    """One cell of ``markdown``."""
    cell = (f"{f['force_error_mean']:.3f} / {f['force_error_max']:.2f} N, "
            f"{1e3 * f['path_error_mean']:.2f} / {1e3 * f['path_error_max']:.1f} mm, "
            f"{np.degrees(f['orientation_error_max']):.2f} deg, "
            f"loss {100 * f['contact_loss']:.1f} %")
    if np.isfinite(f["plate_max"]):
        cell += f", plate {1e3 * f['plate_max']:.1f} mm"
    if f["time"] < f["duration"] - 2 * DT:
        cell += f", stopped at {f['time']:.2f} s"
    if f["refusals"]:
        cell += f", {f['refusals']:.0f} refusals"
    return cell


def markdown(runs: list[SceneRun]) -> str:
    """Runs as a table: per cell force error mean / max (N), path error mean / max (mm),
    orientation error max (degrees), contact loss (%), plate deflection (mm)."""
    return scene_table(runs, _scene_cell)


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_scenes``: 004's push in PUSH_SCENES and
    001's sphere and figure 8 and 000's rod at mu = 0 and 0.3, every controller, 3 s each,
    printed as markdown (about three minutes)."""
    from pathlib import Path

    from ...derive.task import load_task
    from ..core import load

    root = Path(__file__).resolve().parents[2]
    task = load_task(root / "tasks" / "panda_push.toml")
    module = load(root / "generated" / "panda_push")
    runs = []
    for scene, (mu, stiff) in PUSH_SCENES.items():
        for controller in CONTROLLERS:
            run = push(module, task, controller, mu, stiff, 3.0, scene)
            print(scene, controller, run.figures, flush=True)
            runs.append(run)
    print(markdown(runs))
    for name, scenario in (("ur5_sphere", sphere), ("ur5_figure8", figure8),
                           ("panda_rod", rod)):
        task = load_task(root / "tasks" / f"{name}.toml")
        module = load(root / "generated" / name)
        runs = []
        for mu in (0.0, 0.3):
            for controller in ("generated", "osc", "impedance"):
                run = scenario(module, task, controller, mu, False, 3.0, f"{name}, mu={mu}")
                print(run.scene, controller, run.figures, flush=True)
                runs.append(run)
        print(markdown(runs))


if __name__ == "__main__":
    main()
