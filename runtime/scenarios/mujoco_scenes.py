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

- ``generated``: 004's controller (13), ``unknown_env_control`` on generated/panda_push, with
  the T1^T command ``push_scenario`` used before it moved to S1 coordinates: S1 = T,
  T2 = N from ``contact`` (v_e = 0: the plate's motion unknown),
  u_m = T1^T (a_d + k_v (v_d - theta) + k_p e), u_f = f_d + 2 s^-1 * integral of
  (f_d - alpha), alpha = n . (the MuJoCo wrench's force), tau_0 = -d_0 q_dot (``start_damping``:
  5 N m s/rad on every scene's robot, as for the baselines);
- ``generated_s1``: the same with u_m the S1 coordinates of the motion command less the
  last tick's part of a^r that u_m does not set (least squares, S1 u_m = a_cmd - Phi^r (T2
  u_f - f_meas), ``contact.contact_acceleration`` on the MuJoCo wrench: the plate's a2 along
  S2 and the tip friction's -Phi11 f1^c along S1; ``plate_sensor`` picks S2 a2 alone by
  (15), ``plate_feedforward=False`` none) instead of T1^T a_cmd:
  T1 is S1's dual in (13)'s metric, so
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
5 cm sin 2t along n1 x n2 and turns 0.3 sin 2t rad about its axis. ``generated``: one
``tick_000_pd_lambda`` call a tick on generated/panda_rod, contact -> force_loop (the MuJoCo
wrench at the contacts, so Lambda_0o = 0; k_p = 0.2, k_i = 5 s^-1) -> decoupled_control (21)
with A = Lambda_0, B = Lambda_0^-1 of the tick's own model and the pose PD inside; the
baselines with N the two contacts' wrench basis.

Paper 001's Example 2 (``sphere``, tasks/ur5_sphere.toml, as ``surfaces.cole_scenario``
runs it on ``SurfacePlant``): the UR5's tool0 on a fixed MuJoCo sphere of the task's radius r
about its centre c (a ``TIP_RADIUS`` sphere tip touching it at tool0's origin at u = 0,
the task's robot.q_reference); lambda_d = (0, 0, f_d), f_d ramped to ``SPHERE_FORCE`` over
``RAMP`` s, u_d = (``SPHERE_RATE`` (t - ``MOVE``), 0, 0) after ``MOVE`` s. ``generated`` is
``cole_control`` (24) on generated/ur5_sphere (the MuJoCo wrench as f_meas, ``COLE_GAINS``);
the baselines track the pose phi(u_d) (position on the sphere, roll-pitch-yaw g + u_d) with
the force along the inward normal at the tool's position.

Paper 001's Example 3 (``figure8``, tasks/ur5_figure8.toml): a fixed MuJoCo box whose face is
the task's plane y = a x + b z + c through tool0's origin at the task's robot.q_reference,
the sphere tip on it; lambda_d = f_d ramped to ``FIGURE8_FORCE``, after ``MOVE`` s the figure 8 of
``surfaces.figure8_trajectory`` (``FIGURE8_SIZE``, ``FIGURE8_OMEGA``) about the start's u,
angles held. ``generated``: ``cole_control`` on generated/ur5_figure8; the baselines track
phi(u_d) with the force along the plane's normal. ``generated_tie`` (the sphere) adds
``virtual_tie``: on a real sphere the two tie directions of B have no reaction, so
cole_control's force loop holds them at zero with nothing to push against and the tip drifts
off phi(u_d); lambda_d on those columns is then the reaction of a spring-damper on the tie's
violation, which gives them the motion loop's error dynamics. ``generated_tie_friction`` adds
to them ``SPHERE_K_T`` times the last tick's measured lambda on the same columns (the tip
friction's share there, docs/real-contact.md R3's compensation on the force range), which
the tie's spring alone would resist with a lag of G lambda / k_p.

Paper 002's compliant plane (``parallel_plane``, tasks/ur5_parallel.toml, as
``parallel.scenario`` runs it on ``PlanePlant``): the UR5 with its wrist locked, the sphere
tip at tool0 on ``plate_scene``'s plate along ``parallel.TILTED`` (20 deg about x) with
``PARALLEL_PLATE`` (0.5 kg, the paper's k = 10^4 N/m as the slide's spring, 10 N s/m), the
tip-plate contact stiff by default (2 ms solref: the spring is the compliance). f_d = 10 N
along n; the generated C of ``parallel`` (its gains) on the circle (``parallel.circle``,
inverse dynamics (17)) or to the set point (``parallel.set_point``, PID (48)); the
baselines (position task: the first three rows) know n, the laws do not.

Paper 003's crank (``crank``, tasks/ur5_crank.toml, as ``dynamic_environment.crank_motion``
runs it on ``CoupledPlant``): ``crank_scene``'s hinge body with the task's I_c, b_c, the
handle on a free vertical hinge welded to tool0; F_m is the weld's wrench (``weld_wrench``).
``generated``: tick_003_motion (environment_coordinates -> filter_measures -> motion_control
(22)) with ``CRANK_GAINS`` along the quintic theta_des; the baselines track Gamma(theta_des, 0) with
N = Y_R at zero force. ``crank_model_check`` compares the generated coupled_dynamics
((10)-(11)) with MuJoCo's crank acceleration and constraint torque.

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
from ..simulation.mujoco_plant import (
    DEFAULT_SOLREF,
    STIFF_SOLREF,
    MujocoPlant,
    Scene,
    cross3,
    set_contact,
)
from .common import Log, reference_configuration
from .contact import PLATE_SENSORS, PUSH_FORCE_GAIN, contact_acceleration, plate_acceleration
from .mujoco_contact import (
    DT,
    FORCE_KI,
    FORCE_KP,
    IMPEDANCE_D,
    IMPEDANCE_K,
    K_P,
    K_V,
    SUBSTEPS,
    WINDOW,
    _null_damping,
    _operational,
    _osc,
    _pinocchio_terms,
    impedance_gains,
    locked_joints,
    null_damping_gain,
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
SPHERE_RATE, MOVE, SPHERE_FORCE = 0.3, 0.5, 2.0  # rad/s (001 Ex. 2's u_d = 0.3 t), s, N
SPHERE_CONTROLLERS = ("generated", "generated_tie", "generated_tie_friction", "osc", "impedance")
SPHERE_K_T = 1.0  # generated_tie_friction's share of the measured tie-column wrench fed forward
COLE_GAINS = (K_P, K_V, 5.0)  # k_p (s^-2), k_v (s^-1) as the baselines; k_f (s^-1) cole_scenario's
FIGURE8_SIZE, FIGURE8_OMEGA, FIGURE8_FORCE = 0.1, 1.0, 1.0  # m, rad/s, N (001 Example 3)
PUSH_SCENES = {"mu=0": (0.0, False), "mu=0.3": (0.3, False), "mu=0.3, stiff contact": (0.3, True)}


@dataclass
class SceneRun:
    """One controller in one scene: the per-tick log and the figures."""

    controller: str
    scene: str
    log: Log
    figures: dict[str, float]


PLATE_HALF = (0.2, 0.2, 0.01)  # m: the plates' half sizes (their faces 40 x 40 cm)


def sprung_plate(spec: mujoco.MjSpec, face: np.ndarray, normal: np.ndarray, axis: np.ndarray,
                 plate: tuple[float, float, float]) -> mujoco.MjsGeom:
    """A PLATE_HALF box on a slide joint along ``axis`` (world), its face through ``face``
    (world, m) with ``normal`` (world, the direction the tool pushes into it), ``plate`` =
    (mass kg, stiffness N/m, damping N s/m) as its mass and the joint's spring and damper,
    gravity compensated; its com at its centre, under the face (ipos 0; left unset, MjSpec's
    NaN makes MuJoCo 3.3 put it at the body's pos again, 0.8 m away: nothing of a sliding
    body's dynamics changes, but MuJoCo's invweight0 becomes 1/(3m), the average over three
    directions of which the slide allows one, instead of the exact 1/m of a "simple" body,
    and with it the contacts' diagApprox and regularisation R = (1 - d)/d diagApprox).
    Returns the face's geom."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    mass, stiffness, damping = plate
    body = spec.worldbody.add_body()
    body.name = "hybridgen_plate"
    body.pos = list(np.asarray(face, dtype=float) + n * PLATE_HALF[2])
    body.mass = mass
    body.ipos = [0.0, 0.0, 0.0]
    body.inertia = [0.01, 0.01, 0.01]
    body.explicitinertial = True
    body.gravcomp = 1.0
    joint = body.add_joint()
    joint.name = "hybridgen_plate_slide"
    joint.type = mujoco.mjtJoint.mjJNT_SLIDE
    joint.axis = list(np.asarray(axis, dtype=float))
    joint.stiffness = stiffness
    joint.damping = damping
    geom = body.add_geom()
    geom.name = "hybridgen_plate_face"
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = list(PLATE_HALF)
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, -1.0]), n)
    geom.quat = [R.w, R.x, R.y, R.z]
    return geom


def plate_scene(normal: np.ndarray, mu: float, stiff: bool,
                plate: tuple[float, float, float] = PLATE) -> Scene:
    """A plate on a spring along ``normal`` (world, the direction the tool pushes) under a
    sphere tip on the operational frame (module docstring): ``plate`` = (mass kg, stiffness
    N/m, damping N s/m), 004's PLATE by default; friction ``mu`` on both geoms, MuJoCo's
    default or the stiff (2 ms) solref."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    solref = STIFF_SOLREF if stiff else DEFAULT_SOLREF

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        tip = body.add_geom()
        tip.name = "hybridgen_tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [TIP_RADIUS, 0.0, 0.0]
        tip.pos = list(oMf.rotation.T @ (-n * TIP_RADIUS))  # lowest point along n: the TCP
        face = sprung_plate(spec, oMf.translation, n, n, plate)  # top face through the TCP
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


def start_damping(task: Task, plant: MujocoPlant) -> float:
    """The null space's joint damping d_0 (N m s/rad, tau_0 = -d_0 q_dot) of a scene's run:
    ``mujoco_contact.null_damping_gain`` from Pinocchio's M and J at the plant's start (an
    arm of fewer than six joints: J's first three rows, the position task of ``_baseline``);
    TAU_0 on every scene's robot (the null space's dt TAU_0 rho within REAL_SPAN)."""
    robot = task.robot
    x = plant.state()
    M, _, J, _ = _pinocchio_terms(robot.model, robot.model.createData(), robot.frame_id, x.q,
                                  x.v)
    return null_damping_gain(M, J[:6 if robot.nv >= 6 else 3])


def _baseline(controller: str, task: Task, data: pin.Data, x: State, s: Sample, e: np.ndarray,
              alpha: np.ndarray, zn: np.ndarray, d_0: float) -> tuple[np.ndarray, np.ndarray]:
    """``mujoco_contact``'s OSC (force PI on alpha along N, motion on the complement of
    range(N)) or impedance (no stiffness on range(N), N alpha_d feed-forward) from Pinocchio
    numerics, the null space damped by tau_0 = -d_0 q_dot (N m s/rad): (tau, the OSC's force
    integrals). One contact: N = (n, 0). An arm of fewer than six joints (002's UR5 with its
    wrist locked) gets the position task: the first three rows of J, e, v_d, a_d and N."""
    robot = task.robot
    M, h, J, Jdqd = _pinocchio_terms(robot.model, data, robot.frame_id, x.q, x.v)
    rows = 6 if robot.nv >= 6 else 3  # an arm of fewer than 6 joints: the position task
    J, Jdqd, e, v_d, a_d = J[:rows], Jdqd[:rows], e[:rows], s.v_d[:rows], s.a_d[:rows]
    twist = J @ x.v
    N, alpha_d = s.wrenches[:rows], s.alphas
    along = N @ np.linalg.solve(N.T @ N, N.T)  # Euclidean projector onto range(N)
    if controller == "osc":
        zn = zn + DT * (alpha_d - alpha)
        a = a_d + K_V * (v_d - twist) + K_P * e
        a = a - along @ a - K_V * (along @ twist)
        force = N @ (alpha_d + FORCE_KP * (alpha_d - alpha) + FORCE_KI * zn)
        return _osc(M, h, J, Jdqd, a, force, x.v, d_0), zn
    Lam, J_bar = _operational(M, J)
    K, D = impedance_gains(Lam) if rows == 6 else (IMPEDANCE_K[:rows], IMPEDANCE_D[:rows])
    F = K * (e - along @ e) + D * (v_d - twist) + N @ alpha_d
    return J.T @ F + h + _null_damping(J, J_bar, x.v, d_0), zn


def _run(plant: MujocoPlant, task: Task, controller: str, desired: Desired,
         generated: Generated, duration: float, scene: str, d_0: float,
         probe: Callable[[], dict[str, float]] = dict,
         wrench: Callable[[], tuple[np.ndarray, int]] | None = None) -> SceneRun:
    """``controller`` on ``plant`` for ``duration`` s: ``generated`` for the generated ones,
    ``_baseline`` otherwise, with the null-space damping ``d_0`` (N m s/rad,
    ``start_damping``); ``probe`` adds scene quantities to the log, ``wrench`` replaces
    ``plant.wrench`` (a scene whose tool is held by an equality constraint, not a contact).
    A run stops on a non-finite torque or 10 cm off the desired position."""
    data = task.robot.model.createData()
    zn, refusals = np.zeros(0), 0
    log = Log()
    for k in range(int(round(duration / DT))):
        t = k * DT
        x = plant.state()
        f_meas, contacts = (wrench or plant.wrench)()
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
            tau, zn = _baseline(controller, task, data, x, s, e, alpha, zn, d_0)
        U, sv, _ = np.linalg.svd(N[:3], full_matrices=False)
        linear = U[:, sv > 1e-9 * max(sv.max(), 1e-300)]  # the span of N's force parts
        e_t = e[:3] - linear @ (linear.T @ e[:3])
        log.add(t=t, q=x.q, v=x.v, f_n=alpha, f_d=s.alphas, path_error=np.linalg.norm(e_t),
                orientation_error=np.linalg.norm(e[3:]), contacts=contacts, tau=tau, **probe())
        if not np.all(np.isfinite(tau)) or np.linalg.norm(e[:3]) > 0.1:
            break
        plant.step(tau)
    return SceneRun(controller, scene, log, scene_figures(log, refusals, duration))


def push(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
         stiff: bool = False, duration: float = 1.5, scene: str = "",
         plate_feedforward: bool = True, plate_sensor: str = "full") -> SceneRun:
    """004's push on MuJoCo (module docstring): ``controller`` one of CONTROLLERS, friction
    ``mu``, ``duration`` s at 1 kHz from rest at the task robot's reference configuration;
    ``plate_feedforward``: ``generated_s1`` subtracts the last tick's part of a^r that u_m
    does not set, from the MuJoCo wrench f_meas: Phi^r (T2 u_f - f_meas) (``plate_sensor``
    "full", ``contact.contact_acceleration``: the plate's a2 and the friction's f1^c), or
    S2 a2 alone by (15) with f2^c = S2^T f_meas ("wrench") or from its normal part T2 alpha
    ("normal"; ``contact.plate_acceleration``; docs/mujoco.md)."""
    if plate_sensor not in PLATE_SENSORS:
        raise ValueError(f"plate_sensor must be one of {PLATE_SENSORS}, got {plate_sensor!r}")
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
    d_0 = start_damping(task, plant)  # N m s/rad
    R0, p0 = plant.placement()
    slide = np.cross(n, [0.0, 1.0, 0.0])
    slide /= np.linalg.norm(slide)
    zeros6 = np.zeros(6)
    integral = 0.0
    last: list[tuple[dict[str, np.ndarray], np.ndarray]] = []  # the previous tick's (out, u_f)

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
        alpha = np.array([float(n @ f_meas[:3])])  # the force over the last step
        integral += DT * (s.f_d - alpha[0])
        u_f = np.array([s.f_d + PUSH_FORCE_GAIN * integral])
        if controller == "generated":
            probe = module["unknown_env_control"](
                q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=np.zeros(S1.shape[1]), u_f=np.zeros(1),
                tau_0=np.zeros(robot.nv))
            u_m = probe["T1"].T @ a_cmd
        else:  # S1^+ (a_cmd - S2 a2), a2 the last tick's by (15) from the measured wrench
            sensed = T2 @ alpha if plate_sensor == "normal" else f_meas
            if not (last and plate_feedforward):
                feedforward = zeros6
            elif plate_sensor == "full":
                feedforward = contact_acceleration(last[-1][0], T2, last[-1][1], f_meas)
            else:
                feedforward = plate_acceleration(*last[-1], sensed)
            u_m = np.linalg.lstsq(S1, a_cmd - feedforward, rcond=None)[0]
        out = module["unknown_env_control"](q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=u_m, u_f=u_f,
                                            tau_0=-d_0 * x.v)
        last[:] = [(out, u_f)]
        return out["tau"]

    return _run(plant, task, controller, desired, generated, duration, scene, d_0,
                lambda: {"plate": float(plant.data.qpos[slide_adr])})


PARALLEL_PLATE = (0.5, 1e4, 10.0)  # kg, N/m (002's middle stiffness), N s/m
PARALLEL_LAWS = ("inverse_dynamics", "pid")  # parallel.LAWS run on MuJoCo
PARALLEL_REFERENCES = ("circle", "set_point")
PARALLEL_TAIL = 0.5  # s: the steady-state window at the end of a 002 run


def parallel_plane(task: Task, controller: str, reference: str = "circle", mu: float = 0.0,
                   stiff: bool = True, duration: float = 3.0, scene: str = "") -> SceneRun:
    """Paper 002's compliant plane on MuJoCo (module docstring): ``controller`` one of
    PARALLEL_LAWS (the generated C of generated/ur5_parallel with ``parallel``'s gains) or
    "osc", "impedance"; ``reference`` "circle" (``parallel.circle``: 3 cm, 2 s, 5 mm behind
    the plane) or "set_point" (``parallel.set_point``: 2 cm along the plane, 2 cm behind);
    friction ``mu``; ``stiff`` the tip-plate contact's 2 ms solref (the plate's spring is
    then most of the compliance); ``duration`` s from rest at ``parallel.UR5_Q0``."""
    from . import parallel as par

    if controller not in (*PARALLEL_LAWS, "osc", "impedance"):
        raise ValueError(f"controller must be one of {PARALLEL_LAWS} or osc, impedance, "
                         f"got {controller!r}")
    if reference not in PARALLEL_REFERENCES:
        raise ValueError(f"reference must be one of {PARALLEL_REFERENCES}, got {reference!r}")
    if task.robot.nv != 3 or task.robot.frame != "tool0":
        raise ValueError(f"task '{task.name}': 002's plane needs ur5_parallel's robot (the "
                         "UR5 with its wrist locked, frame tool0)")
    a = par.arm("ur5")
    n = par.TILTED
    plane = par.plane_at(a, n, PARALLEL_PLATE[1])
    if reference == "circle":
        ref = par.circle(plane)
    else:
        x_set, zero = par.set_point(plane), np.zeros(3)
        def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return x_set, zero, zero
    plant = MujocoPlant(task_urdf(task), task.robot.model, task.robot.frame,
                        locked_joints(task), None, a.q0, dt=DT, substeps=SUBSTEPS,
                        scene=plate_scene(n, mu, stiff, PARALLEL_PLATE))
    slide_adr = int(plant.mj.joint("hybridgen_plate_slide").qposadr[0])
    R0, p0 = plant.placement()
    law = par.generated_law(controller, a, ref, n) if controller in PARALLEL_LAWS else None

    def desired(t: float, p: np.ndarray) -> Sample:
        x_d, v_d, a_d = ref(t)
        return Sample(x_d, R0, np.concatenate([v_d, np.zeros(3)]),
                      np.concatenate([a_d, np.zeros(3)]), par.F_D, n)

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        assert law is not None  # the laws take the force on the robot: -f_c
        return law.tick(t, x.q, x.v, -f_meas[:3])

    def probe() -> dict[str, float]:
        return {"plate": float(plant.data.qpos[slide_adr]),
                "normal": float(n @ (plant.placement()[1] - plane.x0))}

    out = _run(plant, task, "generated" if law else controller, desired, generated,
               duration, scene, start_damping(task, plant), probe)
    if law is not None:
        out.figures["refusals"] = float(law.refused)
    out.figures.update(parallel_figures(out.log, n @ (ref(0.0)[0] - plane.x0)))
    return out


def parallel_figures(log: Log, behind: float) -> dict[str, float]:
    """002's steady state over the last PARALLEL_TAIL s: the largest |f - f_d| of the 20 ms
    means (N), the mean plate deflection and the tool's mean normal position n^T (x - x0)
    (m: (44) has it at f_d / k, the plane yields, not at x_d's ``behind`` m), the largest
    in-plane error (m)."""
    t = log["t"]
    last = t >= t[-1] - PARALLEL_TAIL
    f_mean = np.convolve(log["f_n"][:, 0], np.ones(WINDOW) / WINDOW, mode="full")[:t.size]
    return {"force_final": float(np.abs(f_mean - log["f_d"][:, 0])[last].max()),
            "plate_final": float(log["plate"][last].mean()),
            "normal_final": float(log["normal"][last].mean()),
            "tangent_final": float(log["path_error"][last].max()),
            "behind": float(behind)}


CRANK_HANDLE = (0.01, 1e-6)  # kg, kg m^2: the handle body between the crank and the weld
CRANK_CONTROLLERS = ("motion_control", "osc", "impedance")
CRANK_GAINS = {"K_PD": K_P, "K_VD": K_V, "K_P": K_P, "K_V": K_V, "K_FR": 0.5}  # s^-2, s^-1, 1
# the grip's solimp (d0, d_width, width, midpoint, power): impedance d = 0.9999 at any violation.
# MuJoCo solves a soft constraint's force from (A + R) f = a_ref - a_0 with R = (1 - d)/d diag(A),
# so its default d = 0.9-0.95 lets the weld give 5-11 % of the acceleration the rigid grip of
# 003's model forbids, whatever solref (measured: the crank's acceleration under the impedance's
# torques 3.2 % off coupled_dynamics with the default, 2.8 % with solref 1 ms, 0.22 % with this)
HARD_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)


def crank_scene(task: Task) -> Scene:
    """003's crank (tasks/ur5_crank.toml): a body on a hinge about the world vertical through
    c = (the frame's origin at the start) - rho e_x, its inertia about the axis I_c and
    damping b_c (the task's defaults; the handle's m rho^2 taken off I_c), a handle body at
    radius rho on a second vertical hinge (the handle turns in the gripper: MuJoCo's angle is
    psi - theta) welded to the operational frame's body at its start pose (stiff solref,
    ``HARD_SOLIMP``: as rigid as 003's model takes the grip); dense constraint Jacobians
    (``weld_wrench`` reads them)."""
    spec_env = task.environment
    assert spec_env is not None
    k = {name: float(v) for name, v in dict(spec_env.source["constants"]).items()}
    I_c, b_c = spec_env.defaults
    m_h, I_h = CRANK_HANDLE

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
        crank = spec.worldbody.add_body()
        crank.name = "hybridgen_crank"
        crank.pos = list(oMf.translation - np.array([k["rho"], 0.0, 0.0]))
        crank.mass = 1.0
        crank.ipos = [0.0, 0.0, 0.0]  # on the axis (left unset, MuJoCo 3.3 puts it at pos)
        crank.inertia = [I_c, I_c, I_c - m_h * k["rho"] ** 2]
        crank.explicitinertial = True
        theta = crank.add_joint()
        theta.name = "hybridgen_crank_theta"
        theta.type = mujoco.mjtJoint.mjJNT_HINGE
        theta.axis = [0.0, 0.0, 1.0]
        theta.damping = b_c
        handle = crank.add_body()
        handle.name = "hybridgen_handle"
        handle.pos = [k["rho"], 0.0, 0.0]
        quat = pin.Quaternion(oMf.rotation)
        handle.quat = [quat.w, quat.x, quat.y, quat.z]
        handle.mass = m_h
        handle.ipos = [0.0, 0.0, 0.0]
        handle.inertia = [I_h, I_h, I_h]
        handle.explicitinertial = True
        psi = handle.add_joint()
        psi.name = "hybridgen_handle_psi"
        psi.type = mujoco.mjtJoint.mjJNT_HINGE
        psi.axis = list(oMf.rotation.T @ np.array([0.0, 0.0, 1.0]))
        weld = spec.add_equality()
        weld.name = "hybridgen_grip"
        weld.type = mujoco.mjtEq.mjEQ_WELD
        weld.objtype = mujoco.mjtObj.mjOBJ_BODY
        weld.name1, weld.name2 = "hybridgen_handle", body.name
        weld.data = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]  # relpose: identity
        weld.solref = list(STIFF_SOLREF)
        weld.solimp = list(HARD_SOLIMP)
        marks = []
        # the grip is the weld: two marks whose collision bits match nothing (contype =
        # conaffinity = 0 would make them visual, which the importer discards)
        for owner, name, bits in ((body, "hybridgen_grip_mark", (2, 4)),
                                  (handle, "hybridgen_handle_mark", (8, 16))):
            g = owner.add_geom()
            g.name = name
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [0.005, 0.0, 0.0]
            g.contype, g.conaffinity = bits
            marks.append(name)
        return (marks[0],), (marks[1],)

    return add


def weld_wrench(plant: MujocoPlant, weld: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, tau_c): tau_c (MuJoCo's nv) the generalized force of the weld ``weld``'s
    constraint rows (efc_J^T efc_force) and F = -J^-T tau_c,robot, the wrench the robot
    applies to what it holds, LWA at the frame, force first (003's F: B q_ddot + n = u -
    J^T F, (8a)); from the last MuJoCo step."""
    d = plant.data
    rows = np.flatnonzero((d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                          & (d.efc_id[:d.nefc] == weld))
    efc_J = d.efc_J[:d.nefc * plant.mj.nv].reshape(d.nefc, plant.mj.nv)
    tau_c = efc_J[rows].T @ d.efc_force[rows]
    F = -np.linalg.lstsq(plant.sensed_jacobian().T, plant._to_model(tau_c), rcond=None)[0]
    return F, tau_c


def crank(module: GeneratedModule, task: Task, controller: str, duration: float = 2.5,
          scene: str = "") -> SceneRun:
    """003's crank on MuJoCo (module docstring): ``controller`` "motion_control" (the
    generated tick_003_motion: environment_coordinates -> filter_measures (W = 1) ->
    motion_control (22) with CRANK_GAINS, lambda_R,des = 0) or "osc", "impedance" (motion
    along span T, the reactions Y_R at zero force), theta_des the quintic rise of 1.5 rad in 2 s
    (``dynamic_environment.CRANK_RISE``), psi_des = 0, from rest at the task's robot.q_reference."""
    from .dynamic_environment import CRANK_RISE, quintic, reference_q

    if controller not in CRANK_CONTROLLERS:
        raise ValueError(f"controller must be one of {CRANK_CONTROLLERS}, got {controller!r}")
    spec = task.environment
    if spec is None or [str(v) for v in spec.s] != ["theta", "psi"]:
        raise ValueError(f"task '{task.name}': the crank needs ur5_crank's [environment] "
                         "(dynamic theta, kinematic psi)")
    robot = task.robot
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        reference_q(task), dt=DT, substeps=SUBSTEPS, scene=crank_scene(task))
    d_0 = start_damping(task, plant)  # N m s/rad
    weld = int(plant.mj.equality("hybridgen_grip").id)
    theta_dof = int(plant.mj.joint("hybridgen_crank_theta").dofadr[0])
    psi_dof = int(plant.mj.joint("hybridgen_handle_psi").dofadr[0])
    theta_adr = int(plant.mj.joint("hybridgen_crank_theta").qposadr[0])
    psi_adr = int(plant.mj.joint("hybridgen_handle_psi").qposadr[0])
    params = {"env_params": np.asarray(spec.defaults, dtype=float)}
    R0, p0 = plant.placement()
    centre = p0 - np.array([float(dict(spec.source["constants"])["rho"]), 0.0, 0.0])
    gains = {name: np.atleast_2d(v) if name != "K_FR" else v * np.eye(4)
             for name, v in CRANK_GAINS.items()}
    s_prev = np.zeros(2)
    last: dict[str, np.ndarray] = {}

    def des(t: float) -> tuple[float, float, float]:
        return quintic(t, *CRANK_RISE)

    def desired(t: float, p: np.ndarray) -> Sample:
        th, th_dot, th_ddot = des(t)
        env = module["environment"](s=np.array([th, 0.0]), s_dot=np.array([th_dot, 0.0]),
                                    **params)
        angle = np.arctan2(p[1] - centre[1], p[0] - centre[0])  # the handle's, from p
        Y_R = module["environment"](s=np.array([angle, 0.0]), s_dot=np.zeros(2),
                                    **params)["Y"][:, 1:]
        T_D = env["T"][:, 0]
        return Sample(env["p"][:3], R0, T_D * th_dot, T_D * th_ddot + env["T_dot_s_dot"],
                      0.0, np.array([0.0, 0.0, 1.0]), Y_R, np.zeros(4))

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal s_prev
        th, th_dot, th_ddot = des(t)
        out = module["tick_003_motion"](  # fit, filter and law (22) in one call
            q=x.q, q_dot=x.v, s_guess=s_prev, A=np.ones(6), F_m=f_meas, W=np.eye(6), **params,
            s_D_des=np.array([th]), s_dot_D_des=np.array([th_dot]),
            s_ddot_D_des=np.array([th_ddot]), s_K_des=np.zeros(1), s_dot_K_des=np.zeros(1),
            s_ddot_K_des=np.zeros(1), lambda_R_des=np.zeros(4), **gains, tau_0=-d_0 * x.v)
        s_prev = out["s"]
        last.update(out)
        return out["tau"]

    def wrench() -> tuple[np.ndarray, int]:  # the weld holds: count it as the 4 reactions
        return weld_wrench(plant, weld)[0], 4

    def probe() -> dict[str, float]:
        _, tau_c = weld_wrench(plant, weld)
        d = plant.data
        return {"theta": float(d.qpos[theta_adr]), "theta_dot": float(d.qvel[theta_dof]),
                "psi": float(d.qpos[theta_adr] + d.qpos[psi_adr]),
                "psi_dot": float(d.qvel[theta_dof] + d.qvel[psi_dof]),
                "theta_des": des(plant.time)[0],
                # the generalized force on theta at psi held (MuJoCo's psi angle is psi - theta)
                "lambda_A_crank": float(tau_c[theta_dof] - tau_c[psi_dof]),
                "lambda_A_law": float(last["lambda_A"][0]) if last else float("nan")}

    out = _run(plant, task, "generated" if controller == "motion_control" else controller,
               desired, generated, duration, scene, d_0, probe, wrench)
    out.figures.update(crank_figures(out.log))
    out.figures.update(crank_model_check(module, task, out.log))
    return out


def crank_model_check(module: GeneratedModule, task: Task, log: Log,
                      stride: int = 10) -> dict[str, float]:
    """003's (10)-(11) on MuJoCo's plant: at every ``stride``-th tick after SETTLE the generated
    ``coupled_dynamics`` at the logged state (q, q_dot, s = (theta, psi), s_dot) and torque
    predicts s_ddot_D and lambda_A; MuJoCo's are the crank's (theta_dot[k+1] -
    theta_dot[k]) / dt and the next tick's measured lambda_A (the weld's force over the
    tick). Returns the largest differences (rad/s^2, N m) and the largest |s_ddot_D|."""
    assert task.environment is not None
    params = np.asarray(task.environment.defaults, dtype=float)
    t = log["t"]
    ticks = np.flatnonzero(t[:-1] >= SETTLE)[::stride]
    acc_gap, lam_gap, acc_max = 0.0, 0.0, 0.0
    for k in ticks:
        out = module["coupled_dynamics"](
            q=log["q"][k], q_dot=log["v"][k], s=np.array([log["theta"][k], log["psi"][k]]),
            s_dot=np.array([log["theta_dot"][k], log["psi_dot"][k]]), u=log["tau"][k],
            env_params=params)
        measured = (log["theta_dot"][k + 1] - log["theta_dot"][k]) / DT
        acc_gap = max(acc_gap, abs(float(out["s_ddot_D"][0] - measured)))
        lam_gap = max(lam_gap, abs(float(out["lambda_A"][0] - log["lambda_A_crank"][k + 1])))
        acc_max = max(acc_max, abs(float(measured)))
    return {"model_acc_gap": acc_gap, "model_lambda_A_gap": lam_gap, "acc_max": acc_max}


def crank_figures(log: Log) -> dict[str, float]:
    """003's crank after SETTLE s: the crank's tracking error theta_des - theta (rad, MuJoCo's
    hinge; max and RMS), the largest reaction |lambda_R| (N or N m, 20 ms means: the
    internal force the task asks zero), and the active torque on the crank from MuJoCo's
    constraint (lambda_A, N m) against I_c theta_ddot + b_c theta_dot's (23) from the law
    (largest difference; NaN for a baseline)."""
    t = log["t"]
    late = t >= SETTLE
    e_D = (log["theta_des"] - log["theta"])[late]
    lam = log["f_n"]
    kernel = np.ones(WINDOW) / WINDOW
    mean = np.stack([np.convolve(c, kernel, mode="full")[:t.size] for c in lam.T], axis=1)
    gap = np.abs(log["lambda_A_crank"] - log["lambda_A_law"])[late]
    return {"e_D_max": float(np.abs(e_D).max()), "e_D_rms": float(np.sqrt(np.mean(e_D**2))),
            "lambda_R_max": float(np.abs(mean[late]).max()),
            "lambda_A_max": float(np.abs(log["lambda_A_crank"][late]).max()),
            "lambda_A_gap": float(gap.max()) if np.all(np.isfinite(gap)) else float("nan")}


SPRING_PLATE_CONTROLLERS = ("force_control", "force_control_pi", "osc", "impedance")
SPRING_PLATE_KI = FORCE_KI  # 1/s: force_control_pi's outer integral, the OSC's force k_i
SPRING_PLATE_PRESS = 10.0  # N: lambda_A,des (dynamic_environment.plate_press's), ramped over RAMP s
SPRING_PLATE_GAINS = {"K_P": K_P, "K_V": K_V, "K_FA": 0.5, "K_FR": 0.5}  # s^-2, s^-1, 1, 1
PAD_HALF, PAD_THICKNESS = 0.02, 0.005  # m: the tool's face (mujoco_contact's pad)


def spring_plate_scene(task: Task, mu: float, stiff: bool) -> Scene:
    """003's spring plate (tasks/ur5_spring_plate.toml): a PAD_HALF box pad on the operational
    frame, its face through the frame's origin normal to the frame's z (mujoco_contact's
    pad), on a plate body on a slide joint along the world -z (its angle is the task's w)
    with the task's m_p, b_p, k_p (joint spring and damper; gravity compensated), the plate's
    face flush with the pad at the start; friction ``mu``, MuJoCo's default or the stiff
    (2 ms) solref."""
    spec_env = task.environment
    assert spec_env is not None
    m_p, b_p, k_p = spec_env.defaults

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody,
            oMf: pin.SE3) -> tuple[Sequence[str], Sequence[str]]:
        pad = body.add_geom()
        pad.name = "hybridgen_pad"
        pad.type = mujoco.mjtGeom.mjGEOM_BOX
        pad.size = [PAD_HALF, PAD_HALF, PAD_THICKNESS / 2]
        pad.pos = [0.0, 0.0, -PAD_THICKNESS / 2]
        # the pad's normal into the plate; the slide along the task's w: the plate pushed down
        face = sprung_plate(spec, oMf.translation, oMf.rotation[:, 2],
                            np.array([0.0, 0.0, -1.0]), (m_p, k_p, b_p))
        for g in (pad, face):
            set_contact(g, mu, STIFF_SOLREF if stiff else DEFAULT_SOLREF)
        return (pad.name,), (face.name,)

    return add


def spring_plate(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
                 stiff: bool = False, duration: float = 2.5, scene: str = "") -> SceneRun:
    """003's spring plate on MuJoCo (module docstring): ``controller`` "force_control" (the
    generated tick_003_force: environment_coordinates -> filter_measures (W = 1) ->
    force_control (20) with SPRING_PLATE_GAINS, K_IA = 0), "force_control_pi" (the same tick
    with its force integral on: K_IA = SPRING_PLATE_KI, z_A the integral of lambda_A,des -
    lambda_A,m (N s) over every tick, contact or not, its z_A_next fed back, clamped at
    |K_IA z_A| <= SPRING_PLATE_PRESS (z_A_max = SPRING_PLATE_PRESS / K_IA); with (21) and a
    constant model error the force error decays as exp(-K_IA t) whatever K_FA) or "osc",
    "impedance" (the force along n = -e_z); lambda_A,des
    ramped to SPRING_PLATE_PRESS over RAMP s, s_K,des = ``dynamic_environment.PLATE_PATH``'s
    line from PLATE_S0 (5 cm at 2 cm/s after MOVE s), phi_des = 0, lambda_R,des = 0, from
    rest at the task's robot.q_reference on the unloaded plate; friction ``mu``, ``stiff``
    the pad-plate contact's 2 ms solref."""
    from .dynamic_environment import PLATE_PATH, PLATE_S0, line, reference_q

    if controller not in SPRING_PLATE_CONTROLLERS:
        raise ValueError(f"controller must be one of {SPRING_PLATE_CONTROLLERS}, "
                         f"got {controller!r}")
    spec = task.environment
    if spec is None or [str(v) for v in spec.s] != ["w", "x", "y", "phi"]:
        raise ValueError(f"task '{task.name}': the spring plate needs ur5_spring_plate's "
                         "[environment] (dynamic w, kinematic x, y, phi)")
    robot = task.robot
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        reference_q(task), dt=DT, substeps=SUBSTEPS,
                        scene=spring_plate_scene(task, mu, stiff))
    d_0 = start_damping(task, plant)  # N m s/rad
    w_adr = int(plant.mj.joint("hybridgen_plate_slide").qposadr[0])
    params = {"env_params": np.asarray(spec.defaults, dtype=float)}
    R0, p0 = plant.placement()
    n = np.array([0.0, 0.0, -1.0])
    velocity, stop = PLATE_PATH
    s_K0 = PLATE_S0[1:]
    gains = {"K_P": K_P * np.eye(3), "K_V": K_V * np.eye(3),
             "K_FA": np.array([SPRING_PLATE_GAINS["K_FA"]]),
             "K_FR": SPRING_PLATE_GAINS["K_FR"] * np.eye(2)}
    s_prev = np.concatenate([[0.0], s_K0])
    last: dict[str, np.ndarray] = {}
    k_i = SPRING_PLATE_KI if controller == "force_control_pi" else 0.0
    integral = {"K_IA": np.array([[k_i]]),  # z_A_max: 0 with the integral off (K_IA = 0)
                "z_A_max": np.array([SPRING_PLATE_PRESS / k_i if k_i else 0.0]),
                "dt": np.array([DT])}
    z = np.zeros(1)  # N s: z_A, the integral of lambda_A,des - lambda_A,m (the law's state)

    def des(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return line(max(t - MOVE, 0.0), s_K0, velocity if t > MOVE else 0 * velocity, stop)

    def desired(t: float, p: np.ndarray) -> Sample:
        s_K, s_K_dot, _ = des(t)
        env = module["environment"](s=np.concatenate([[0.0], s_K]),
                                    s_dot=np.concatenate([[0.0], s_K_dot]), **params)
        v_d = np.asarray(env["T"])[:, 1:] @ s_K_dot
        return Sample(np.array([s_K[0], s_K[1], p0[2]]),
                      pin.rpy.rpyToMatrix(np.asarray(env["p"])[3:]), v_d,
                      np.asarray(env["T_dot_s_dot"]), SPRING_PLATE_PRESS * min(t / RAMP, 1.0),
                      n)

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal s_prev, z
        s_K, s_K_dot, s_K_ddot = des(t)
        out = module["tick_003_force"](  # fit, filter and law (20) in one call
            q=x.q, q_dot=x.v, s_guess=s_prev, A=np.ones(6), F_m=f_meas, W=np.eye(6), **params,
            s_K_des=s_K, s_dot_K_des=s_K_dot, s_ddot_K_des=s_K_ddot,
            lambda_A_des=np.array([s.f_d]), lambda_R_des=np.zeros(2), **gains, z_A=z,
            **integral, tau_0=-d_0 * x.v)
        z = np.asarray(out["z_A_next"])  # every tick, those without contact too (docs/mujoco.md)
        s_prev = out["s"]
        last["w_m"] = np.asarray(out["s"])[:1]
        last.update(out)
        return out["tau"]

    def probe() -> dict[str, float]:
        return {"w": float(plant.data.qpos[w_adr]),
                "w_m": float(last["w_m"][0]) if last else float("nan"),
                "lambda_A_ref": float(last["lambda_A_ref"][0]) if last else float("nan"),
                "integral": k_i * float(z[0])}

    name = {"force_control": "generated", "force_control_pi": "generated_pi"}.get(controller,
                                                                                  controller)
    out = _run(plant, task, name, desired, generated, duration, scene, d_0, probe)
    out.figures.update(spring_plate_figures(task, out.log))
    return out


def spring_plate_figures(task: Task, log: Log) -> dict[str, float]:
    """003's claim (21) on the spring plate after SETTLE s: under force control the plate
    moves by its own dynamics m_p w_ddot + b_p w_dot + k_p w = lambda_A,ref
    (``dynamic_environment.own_dynamics`` from MuJoCo's w at SETTLE, lambda_A,ref the law's,
    per tick): the largest |w - w_own| (m; NaN for a baseline); the plate's travel read from
    the tool's pose (``environment_coordinates``' w) minus MuJoCo's slide (m, mean: the
    contact's penetration, which Gamma's rigid tie counts as the plate's), the largest
    deflection and the last one against lambda_A,des / k_p (m)."""
    from .dynamic_environment import own_dynamics
    from .environments import SpecEnvironment

    assert task.environment is not None
    t, w = log["t"], log["w"]
    late = np.flatnonzero(t >= SETTLE)
    k_p = float(task.environment.defaults[2])
    out = {"w_max": float(np.abs(w).max()),
           "w_final_gap": float(abs(w[-1] - log["f_d"][-1, 0] / k_p)),
           "w_own_gap": float("nan"), "w_read_gap": float("nan")}
    lam = log["lambda_A_ref"]
    if np.all(np.isfinite(lam[late])) and late.size > 1:
        env = SpecEnvironment(task.environment)
        k0 = late[0]
        w_dot0 = np.array([(w[k0 + 1] - w[k0 - 1]) / (2 * DT)])
        w_own = own_dynamics(env, w[k0:k0 + 1], w_dot0, lam[late][:, None], DT)[:-1, 0]
        out["w_own_gap"] = float(np.abs(w[late] - w_own).max())
        out["w_read_gap"] = float(np.mean(log["w_m"][late] - w[late]))
    return out


def _cole(module: GeneratedModule, u_of: Callable[[float], tuple[np.ndarray, ...]],
          lambda_of: Callable[[float, State, np.ndarray | None], np.ndarray]) -> Generated:
    """001's ``cole_control`` (24) as the generated tick: u_d, u_dot_d, u_ddot_d from
    ``u_of(t)``, lambda_d = ``lambda_of(f_d, state, lambda)``, lambda the previous tick's
    measured lambda (its output; None at the first tick), the MuJoCo wrench as f_meas,
    ``COLE_GAINS``."""
    z: list[np.ndarray] = []
    measured: list[np.ndarray] = []

    def tick(t: float, x: State, f_meas: np.ndarray, s: Sample, e: np.ndarray) -> np.ndarray:
        u_d, u_dot_d, u_ddot_d = u_of(t)
        lambda_d = lambda_of(s.f_d, x, measured[-1] if measured else None)
        out = module["cole_control"](
            q=x.q, q_dot=x.v, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d, lambda_d=lambda_d,
            f_meas=f_meas, z=z[-1] if z else np.zeros(lambda_d.size),
            k_p=np.array([COLE_GAINS[0]]), k_v=np.array([COLE_GAINS[1]]),
            k_f=np.array([COLE_GAINS[2]]), dt=np.array([DT]))
        z[:] = [out["z_next"]]
        measured[:] = [np.asarray(out["lambda"])]
        return out["tau"]

    return tick


def virtual_tie(module: GeneratedModule, x: State, ties: int) -> np.ndarray:
    """The reaction a rigid tie would give, as a spring and damper on its violation, for the
    first ``ties`` columns of B (001 Example 2's orientation tied to the contact point, which
    a real sphere does not hold): with u, u_dot read from the pose (``surface_coordinates``)
    the violation is delta = X - phi(u) (m, rad; 0 on the paper's constraint), its rate
    delta_dot = X_dot - J_r u_dot, and c = B_t^T delta (B_t the tie columns: delta's
    coordinates along them, B^T J_r = 0 leaves u's motion out). lambda_t = -G^-1 (k_p c +
    k_v c_dot), G = B_t^T J_A M^-1 J_A^T B_t (the tie's inverse inertia; J_A = diag(1, E^-1) J,
    omega = E gamma_dot), k_p, k_v the motion gains (COLE_GAINS): the law's J^T B lambda
    term then gives c_ddot = G lambda_t = -(k_p c + k_v c_dot), the motion loop's error
    dynamics on the two directions the paper's plant holds rigid; with cole_control's
    integrator (the measured lambda_t ~ 0) the loop is s^3 + k_v s^2 + k_p s + k_f k_p,
    Hurwitz for k_v > k_f (40 > 5 s^-1). Returns lambda_t (ties, N m)."""
    sc = module["surface_coordinates"](q=x.q, q_dot=x.v)
    sf = module["surface"](u=sc["u"], u_dot=sc["u_dot"])
    dyn = module["dynamics"](q=x.q, q_dot=x.v)
    X, phi = np.asarray(sc["X"]), np.asarray(sf["phi"])
    delta = X - phi
    delta[3:] = np.angle(np.exp(1j * delta[3:]))  # wrapped angles
    E = pin.rpy.computeRpyJacobian(X[3:], pin.WORLD)
    J_A = np.asarray(dyn["J"]).copy()
    J_A[3:] = np.linalg.solve(E, J_A[3:])
    delta_dot = J_A @ x.v - np.asarray(sf["J_r"]) @ np.asarray(sc["u_dot"])
    B_t = np.asarray(sf["B"])[:, :ties]
    G = B_t.T @ J_A @ np.linalg.solve(np.asarray(dyn["M"]), J_A.T @ B_t)
    return -np.linalg.solve(G, COLE_GAINS[0] * B_t.T @ delta + COLE_GAINS[1] * B_t.T @ delta_dot)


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
    ``cole_control``), friction ``mu``, ``duration`` s from rest at the task's
    robot.q_reference (on the plane)."""
    from .dynamic_environment import reference_q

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
                        reference_q(task), dt=DT, substeps=SUBSTEPS,
                        scene=plane_scene(n, mu, stiff))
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

    return _run(plant, task, controller, desired,
                _cole(module, u_of, lambda f_d, x, measured: np.array([f_d])),
                duration, scene, start_damping(task, plant))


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
    """001 Example 2 on MuJoCo (module docstring): ``controller`` one of SPHERE_CONTROLLERS
    ("generated" is ``cole_control``, "generated_tie" the same with ``virtual_tie`` as
    lambda_d on the two tie columns, "generated_tie_friction" with SPHERE_K_T times the
    previous tick's measured lambda on them added), friction ``mu``, ``duration`` s from
    rest at the task's robot.q_reference (u = 0)."""
    from .dynamic_environment import reference_q

    if controller not in SPHERE_CONTROLLERS:
        raise ValueError(f"controller must be one of {SPHERE_CONTROLLERS}, got {controller!r}")
    spec = task.surface
    if spec is None or list(spec.source.get("parameters", [])) != ["alpha", "theta", "psi"]:
        raise ValueError(f"task '{task.name}': the sphere needs 001 Example 2's [surface] "
                         "(parameters alpha, theta, psi)")
    k = {name: float(v) for name, v in dict(spec.source["constants"]).items()}
    r, c = k["r"], np.array([k["cx"], k["cy"], k["cz"]])
    g = np.array([k["g1"], k["g2"], k["g3"]])
    robot = task.robot
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        reference_q(task), dt=DT, substeps=SUBSTEPS,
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

    def lambda_d(f_d: float, x: State, measured: np.ndarray | None) -> np.ndarray:
        tie = np.zeros(2)
        if controller.startswith("generated_tie"):
            tie = virtual_tie(module, x, 2)
        if controller == "generated_tie_friction" and measured is not None:
            tie = tie + SPHERE_K_T * measured[:2]  # the friction's share on the tie columns
        return np.concatenate([tie, [f_d]])

    return _run(plant, task, controller, desired, _cole(module, u_of, lambda_d), duration,
                scene, start_damping(task, plant))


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


def rod_motion(task: Task, mu: float, stiff: bool
               ) -> tuple[MujocoPlant, Desired]:
    """The rod's MuJoCo plant (``rod_scene``, from rest at the reference configuration) and
    its desired motion (``rod_scenario``'s): at rest until MOVE, then 5 cm · sin(2 t) along
    n1 × n2 and 0.3 rad · sin(2 t) about the rod's axis; alpha_d = (10 + 3 sin 3t, 8) N ramped
    in over RAMP; N from the plant's current pose (task.contact's two vertices)."""
    contact, robot = task.contact, task.robot
    assert contact is not None and contact.positions is not None and contact.normals is not None
    q0 = reference_configuration(robot.model, robot.frame_id)
    plant = MujocoPlant(task_urdf(task), robot.model, robot.frame, locked_joints(task), None,
                        q0, dt=DT, substeps=SUBSTEPS, scene=rod_scene(task, mu, stiff))
    R0, p0 = plant.placement()
    n1, n2 = (np.asarray(v, dtype=float) for v in contact.normals)
    slide = np.cross(n1, n2) / np.linalg.norm(np.cross(n1, n2))
    axis = R0 @ (contact.positions[0] - contact.positions[1])
    axis /= np.linalg.norm(axis)
    amp, turn, w = 0.05, 0.3, 2.0  # m, rad, rad/s: rod_scenario's
    positions = contact.positions

    def desired(t: float, p: np.ndarray) -> Sample:
        tm = max(t - MOVE, 0.0)
        sn = np.sin(w * tm)
        cn = np.cos(w * tm) if t > MOVE else 0.0  # at rest until MOVE
        Rm, _ = plant.placement()
        N = np.stack([np.concatenate([n, cross3(Rm @ np.asarray(r), n)])
                      for r, n in zip(positions, (n1, n2), strict=True)], axis=1)
        alpha_d = np.array([10.0 + 3.0 * np.sin(3.0 * tm), 8.0]) * min(t / RAMP, 1.0)
        return Sample(p0 + slide * amp * sn, pin.exp3(axis * turn * sn) @ R0,
                      w * cn * np.concatenate([slide * amp, axis * turn]),
                      -w * w * sn * np.concatenate([slide * amp, axis * turn]),
                      float(alpha_d[0]), n1, N, alpha_d)

    return plant, desired


def rod(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
        stiff: bool = False, duration: float = 2.5, scene: str = "") -> SceneRun:
    """000 Fig. 1 on MuJoCo (module docstring): ``controller`` ("generated": one
    ``tick_000_pd_lambda`` call a tick, contact -> force_loop -> decoupled_control with
    A = Lambda_0, B = Lambda_0^-1 and the pose PD on this tick's theta, as ``rod_scenario``),
    friction ``mu``, ``duration`` s from rest at the reference configuration."""
    if controller not in ("generated", "osc", "impedance"):
        raise ValueError(f"controller must be generated, osc or impedance, got {controller!r}")
    contact, robot = task.contact, task.robot
    if (contact is None or contact.positions is None or contact.normals is None
            or len(contact.normals) != 2 or robot.payload is None):
        raise ValueError(f"task '{task.name}': the rod needs two face-vertex contacts "
                         "([contact] vertices) and [robot.payload]")
    plant, desired = rod_motion(task, mu, stiff)
    d_0 = start_damping(task, plant)  # N m s/rad
    zeros6, zeros66 = np.zeros(6), np.zeros((6, 6))
    z = np.zeros(2)
    tick = module["tick_000_pd_lambda"]
    loop = {"Lambda_0o": zeros66, "k_p": np.full(2, FORCE_KP), "k_i": np.full(2, FORCE_KI),
            "dt": np.array([DT]), "K_P_pose": np.full(6, K_P), "K_V_pose": np.full(6, K_V)}

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal z
        out = tick(q=x.q, q_dot=x.v, v_e=zeros6, f_meas=f_meas, alpha_d=s.alphas, z=z,
                   Phi_e=zeros66, b_e=zeros6, p_d=s.p_d, R_d=s.R_d, v_d=s.v_d, a_d=s.a_d,
                   tau_0=-d_0 * x.v, **loop)
        z = out["z_next"]
        return out["tau"]

    return _run(plant, task, controller, desired, generated, duration, scene, d_0)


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


def _parallel_cell(f: dict[str, float]) -> str:
    """One cell of ``parallel_markdown``."""
    cell = (f"{f['force_final']:.3f} N, normal {1e3 * f['normal_final']:.2f} mm "
            f"(plate {1e3 * f['plate_final']:.2f} mm), in-plane {1e3 * f['tangent_final']:.2f} "
            f"mm; {f['force_error_mean']:.2f} N, loss {100 * f['contact_loss']:.0f} %")
    if f["time"] < f["duration"] - 2 * DT:
        cell += f", stopped at {f['time']:.2f} s"
    if f["refusals"]:
        cell += f", {f['refusals']:.0f} refusals"
    return cell


def parallel_markdown(runs: list[SceneRun]) -> str:
    """002's runs as a table: per cell the steady state (``parallel_figures``: |f - f_d|, the
    tool's and the plate's normal displacement, the in-plane error), then the 20 ms-mean force
    error after SETTLE s and the contact loss."""
    return scene_table(runs, _parallel_cell)


def _crank_cell(f: dict[str, float]) -> str:
    """One cell of ``crank_markdown``."""
    cell = (f"e_D {1e3 * f['e_D_max']:.3f} / {1e3 * f['e_D_rms']:.3f} mrad, "
            f"|lambda_R| {f['lambda_R_max']:.3f}, model: s_ddot_D {f['model_acc_gap']:.4f} "
            f"rad/s^2, lambda_A {1e3 * f['model_lambda_A_gap']:.2f} mN m")
    if np.isfinite(f["lambda_A_gap"]):
        cell += f"; (23)'s lambda_A {1e3 * f['lambda_A_gap']:.2f} mN m off"
    return cell


def crank_markdown(runs: list[SceneRun]) -> str:
    """003's crank runs as a table (``crank_figures``, ``crank_model_check``)."""
    return scene_table(runs, _crank_cell)


PARALLEL_SCENES = {"mu=0, stiff contact": (0.0, True), "mu=0.3": (0.3, False),
                   "mu=0.3, stiff contact": (0.3, True)}
SPRING_PLATE_SCENES = {"mu=0": (0.0, False), "mu=0, stiff contact": (0.0, True),
                       "mu=0.3": (0.3, False), "mu=0.3, stiff contact": (0.3, True)}


def _spring_plate_cell(f: dict[str, float]) -> str:
    """One cell of ``spring_plate_markdown``: ``_scene_cell``'s, then (the generated law)
    the plate's travel read from the tool's pose minus MuJoCo's and |w - w_own| (21)."""
    cell = _scene_cell(f)
    if np.isfinite(f["w_own_gap"]):
        cell += (f"; w read {1e3 * f['w_read_gap']:.3f} mm too far, (21) "
                 f"{1e3 * f['w_own_gap']:.3f} mm")
    return cell


def spring_plate_markdown(runs: list[SceneRun]) -> str:
    """003's spring-plate runs as a table (``scene_figures``, ``spring_plate_figures``)."""
    return scene_table(runs, _spring_plate_cell)


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_scenes``: 004's push in PUSH_SCENES,
    002's plane in PARALLEL_SCENES (the circle under (17), the set point under (48)), 003's
    crank and spring plate (SPRING_PLATE_SCENES) and 001's sphere and figure 8 and 000's rod
    at mu = 0 and 0.3, every controller, 3 s each (the crank and the plate 2.5 s), printed
    as markdown (about two minutes)."""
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
    task = load_task(root / "tasks" / "ur5_parallel.toml")
    runs = []
    for scene, (mu, stiff) in PARALLEL_SCENES.items():
        for reference, law in (("circle", "inverse_dynamics"), ("set_point", "pid")):
            for controller in (law, "osc", "impedance"):
                run = parallel_plane(task, controller, reference, mu, stiff, 3.0,
                                     f"{scene}, {reference} ({law})")
                print(run.scene, controller, run.figures, flush=True)
                runs.append(run)
    print(parallel_markdown(runs))
    task = load_task(root / "tasks" / "ur5_crank.toml")
    module = load(root / "generated" / "ur5_crank")
    runs = [crank(module, task, c, 2.5, "crank, quintic 1.5 rad in 2 s")
            for c in CRANK_CONTROLLERS]
    for run in runs:
        print(run.controller, run.figures, flush=True)
    print(crank_markdown(runs))
    task = load_task(root / "tasks" / "ur5_spring_plate.toml")
    module = load(root / "generated" / "ur5_spring_plate")
    runs = []
    for scene, (mu, stiff) in SPRING_PLATE_SCENES.items():
        for controller in SPRING_PLATE_CONTROLLERS:
            run = spring_plate(module, task, controller, mu, stiff, 2.5, scene)
            print(scene, controller, run.figures, flush=True)
            runs.append(run)
    print(spring_plate_markdown(runs))
    for name, scenario in (("ur5_sphere", sphere), ("ur5_figure8", figure8),
                           ("panda_rod", rod)):
        task = load_task(root / "tasks" / f"{name}.toml")
        module = load(root / "generated" / name)
        runs = []
        for mu in (0.0, 0.3):
            for controller in (SPHERE_CONTROLLERS if name == "ur5_sphere"
                               else ("generated", "osc", "impedance")):
                run = scenario(module, task, controller, mu, False, 3.0, f"{name}, mu={mu}")
                print(run.scene, controller, run.figures, flush=True)
                runs.append(run)
        print(markdown(runs))


if __name__ == "__main__":
    main()
