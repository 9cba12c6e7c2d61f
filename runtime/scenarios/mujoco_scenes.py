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

Figures (``push_figures``) after ``SETTLE`` s: the normal force's 20 ms means against f_d
(mean and max |error|, N), the tangential path error (mean and max, m), the orientation error
(max, rad), the share of ticks without a tip-plate contact point and the plate's largest
deflection (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from ...derive.task import Task
from ..core import GeneratedModule, StatusError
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
    task_urdf,
)

CONTROLLERS = ("generated", "generated_s1", "osc", "impedance")
PLATE = (1.0, 2000.0, 60.0)  # kg, N/m, N s/m: closed_loop.unknown_env_loop's plate
TIP_RADIUS = 0.005  # m
F_PUSH, RAMP, SETTLE = 15.0, 0.2, 0.5  # N (push_scenario's u_f target), s, s
AMP, W = 0.05, 3.0  # m, rad/s: push_scenario's slide
PUSH_FORCE_GAIN = 2.0  # 1/s: push_scenario's integral gain on the force error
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

    def add(spec: mujoco.MjSpec, body: mujoco.MjsBody, oMf: pin.SE3) -> tuple[str, str]:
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
        return tip.name, face.name

    return add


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
    data = robot.model.createData()
    R0, p0 = plant.placement()
    slide = np.cross(n, [0.0, 1.0, 0.0])
    slide /= np.linalg.norm(slide)
    zeros6 = np.zeros(6)
    integral, zn, refusals = 0.0, 0.0, 0
    log = Log()
    for k in range(int(round(duration / DT))):
        t = k * DT
        x = plant.state()
        f_meas, contacts = plant.wrench()
        alpha = float(n @ f_meas[:3])
        R, p = plant.placement()
        sn, cn = np.sin(W * t), np.cos(W * t)
        p_d = p0 + slide * AMP * sn
        v_d = np.concatenate([slide * AMP * W * cn, np.zeros(3)])
        a_d = np.concatenate([-slide * AMP * W * W * sn, np.zeros(3)])
        e = np.concatenate([p_d - p, pin.log3(R0 @ R.T)])
        f_d = F_PUSH * min(t / RAMP, 1.0)
        if controller in ("generated", "generated_s1"):
            c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
            S1, T2 = c["T"], c["N"].reshape(6, -1)
            a_cmd = a_d + K_V * (v_d - c["theta"]) + K_P * e
            integral += DT * (f_d - alpha)
            try:
                probe = module["unknown_env_control"](
                    q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=np.zeros(S1.shape[1]),
                    u_f=np.zeros(1), tau_0=np.zeros(robot.nv))
                u_m = (probe["T1"].T @ a_cmd if controller == "generated"
                       else np.linalg.lstsq(S1, a_cmd, rcond=None)[0])
                tau = module["unknown_env_control"](
                    q=x.q, q_dot=x.v, S1=S1, T2=T2, u_m=u_m,
                    u_f=np.array([f_d + PUSH_FORCE_GAIN * integral]),
                    tau_0=-TAU_0 * x.v)["tau"]
            except StatusError as err:
                tau, refusals = err.kept["tau_safe"], refusals + 1
        else:
            M, h, J, Jdqd = _pinocchio_terms(robot.model, data, robot.frame_id, x.q, x.v)
            twist = J @ x.v
            if controller == "osc":
                zn += DT * (f_d - alpha)
                a = a_d + K_V * (v_d - twist) + K_P * e
                a[:3] -= n * (n @ a[:3]) + K_V * n * (n @ twist[:3])
                force = np.concatenate([n * (f_d + FORCE_KP * (f_d - alpha) + FORCE_KI * zn),
                                        np.zeros(3)])
                tau = _osc(M, h, J, Jdqd, a, force, x.v)
            else:
                e_imp = e.copy()
                e_imp[:3] -= n * (n @ e[:3])  # no stiffness along n
                F = IMPEDANCE_K * e_imp + IMPEDANCE_D * (v_d - twist) + np.concatenate(
                    [n * f_d, np.zeros(3)])
                tau = J.T @ F + h + _null_damping(J, _operational(M, J)[1], x.v)
        e_t = e[:3] - n * (n @ e[:3])
        log.add(t=t, f_n=alpha, f_d=f_d, path_error=np.linalg.norm(e_t),
                orientation_error=np.linalg.norm(e[3:]), contacts=contacts,
                plate=float(plant.data.qpos[slide_adr]), tau=tau)
        if not np.all(np.isfinite(tau)) or np.linalg.norm(e[:3]) > 0.1:
            break
        plant.step(tau)
    return SceneRun(controller, scene, log, push_figures(log, refusals, duration))


def push_figures(log: Log, refusals: int, duration: float) -> dict[str, float]:
    """The figures after SETTLE s (module docstring); ``time`` the seconds simulated (less
    than ``duration`` when a run stopped: non-finite torque or 10 cm off the path)."""
    t, f_n = log["t"], log["f_n"]
    f_mean = np.convolve(f_n, np.ones(WINDOW) / WINDOW, mode="full")[:f_n.size]
    late = t >= SETTLE
    nan = float("nan")
    force_error = np.abs(f_mean - log["f_d"])[late]
    return {
        "force_error_mean": float(force_error.mean()) if late.any() else nan,
        "force_error_max": float(force_error.max()) if late.any() else nan,
        "path_error_mean": float(log["path_error"][late].mean()) if late.any() else nan,
        "path_error_max": float(log["path_error"][late].max()) if late.any() else nan,
        "orientation_error_max": float(log["orientation_error"][late].max())
        if late.any() else nan,
        "contact_loss": float(np.mean(log["contacts"][late] == 0)) if late.any() else nan,
        "plate_max": float(np.abs(log["plate"]).max()),
        "time": float(t[-1] + DT) if t.size else 0.0,
        "duration": duration,
        "refusals": float(refusals),
    }


def markdown(runs: list[SceneRun]) -> str:
    """Runs as a table: per cell force error mean / max (N), path error mean / max (mm),
    orientation error max (degrees), contact loss (%), plate deflection (mm)."""
    scenes = list(dict.fromkeys(r.scene for r in runs))
    controllers = list(dict.fromkeys(r.controller for r in runs))
    lines = ["| scene | " + " | ".join(controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    for scene in scenes:
        cells = []
        for c in controllers:
            f = next(r.figures for r in runs if r.scene == scene and r.controller == c)
            cell = (f"{f['force_error_mean']:.3f} / {f['force_error_max']:.2f} N, "
                    f"{1e3 * f['path_error_mean']:.2f} / {1e3 * f['path_error_max']:.1f} mm, "
                    f"{np.degrees(f['orientation_error_max']):.2f} deg, "
                    f"loss {100 * f['contact_loss']:.1f} %, "
                    f"plate {1e3 * f['plate_max']:.1f} mm")
            if f["time"] < f["duration"] - 2 * DT:
                cell += f", stopped at {f['time']:.2f} s"
            if f["refusals"]:
                cell += f", {f['refusals']:.0f} refusals"
            cells.append(cell)
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_scenes``: 004's push in PUSH_SCENES,
    every controller, 3 s each, printed as markdown."""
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


if __name__ == "__main__":
    main()
