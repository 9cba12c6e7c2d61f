"""Paper 000's rod (Fig. 1, tasks/panda_rod.toml) with friction at its ends on MuJoCo:
``tick_000_real``'s filter metric for friction away from o (docs/real-contact.md, R3) against
the W = 1 tick, the paper's law and the baselines, in ``mujoco_scenes.rod``'s scene and motion.

Controllers (``CONTROLLERS``; the three of ``mujoco_scenes.rod`` run through it; the names
start with "generated" as ``mujoco_scenes._run`` expects of a generated controller):

- ``generated_slip``: ``tick_000_real`` on generated/panda_rod with Lambda_0o = 0, i.e. the
  ``[contact] friction_metric = "slip"`` filter (alpha_meas the N part of the least-squares
  fit of the MuJoCo wrench on [N F], F each end's friction wrench along its slip); k_t = 1
  (R3's compensation), damping ``ROD_D`` on both columns, no stiffness, integrator bound
  ``ROD_Z_MAX``, held = 1; A = Lambda_0, B = Lambda_0^-1, the motion command and tau_0 as
  ``mujoco_scenes.rod``'s ``generated``;
- ``generated_unit``: the same tick with Lambda_0o = 1, i.e. W = 1, the filter a task without
  ``friction_metric`` gets at Lambda_0o = 0: friction at the ends leaks into alpha_meas;
- ``generated``: the paper's law, tick_000_real at zero new gains with Lambda_0o = 1 (= W = 1,
  contact -> force_loop -> decoupled_control as ``mujoco_scenes.rod``'s ``generated``);
- ``osc``, ``impedance``: ``mujoco_scenes``' Pinocchio baselines in the same motion.

Figures: ``mujoco_scenes.scene_figures`` (force error of the worst end's 20 ms means, path
error across the normals, orientation error, contact loss) after its SETTLE; its force error
is that of the W = 1 estimate lstsq(N, f_meas), which friction biases, so ``rod_real`` adds
the error of the true normal forces at the ends (``end_forces``, MuJoCo's contact forces).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ...derive.task import Task
from ..core import GeneratedModule
from ..simulation.integrator import State
from ..simulation.mujoco_plant import MujocoPlant
from .common import Log
from .mujoco_contact import (
    DT,
    FORCE_KI,
    FORCE_KP,
    K_P,
    K_V,
    WINDOW,
    scene_table,
)
from .mujoco_scenes import (
    SETTLE,
    Sample,
    SceneRun,
    _run,
    _scene_cell,
    rod_motion,
    start_damping,
)

CONTROLLERS = ("generated_slip", "generated_unit", "generated", "osc", "impedance")
ROD_D = np.array([20.0, 20.0])  # N s/m: damping of each end's normal velocity (R1)
ROD_Z_MAX = np.array([2.0, 2.0])  # N s: 10 N of integral action at k_i = 5 s^-1 (R2)
SCENES = {"mu=0": (0.0, False), "mu=0.3": (0.3, False), "mu=1": (1.0, False)}


# (Lambda_0o, k_t, d_f, z_max) of each tick_000_real controller: ``generated`` is the paper's
# law (tick_000_real at zero new gains is tick_000: contact -> force_loop -> decoupled_control,
# docs/real-contact.md), W = 1 as mujoco_scenes.rod's ``generated``.
TICKS = {"generated_slip": (np.zeros((6, 6)), 1.0, ROD_D, ROD_Z_MAX),
         "generated_unit": (np.eye(6), 1.0, ROD_D, ROD_Z_MAX),
         "generated": (np.eye(6), 0.0, np.zeros(2), np.full(2, 1e300))}


def end_forces(plant: MujocoPlant, normals: np.ndarray) -> np.ndarray:
    """The true normal force of each rod end on its face (r, N): n_i . the force the end's
    geom ``hybridgen_rod_end{i}`` applies to ``hybridgen_face{i}`` (mj_contactForce, summed
    over their contact points), what the filter estimates from the wrench."""
    mj, data = plant.mj, plant.data
    alpha = np.zeros(len(normals))
    local = np.zeros(6)
    for i, n in enumerate(normals):
        end, face = mj.geom(f"hybridgen_rod_end{i}").id, mj.geom(f"hybridgen_face{i}").id
        for k in range(data.ncon):
            c = data.contact[k]
            if {int(c.geom1), int(c.geom2)} != {end, face}:
                continue
            mujoco.mj_contactForce(mj, data, k, local)
            on_geom2 = c.frame.reshape(3, 3).T @ local[:3]
            alpha[i] += n @ (on_geom2 if int(c.geom1) == end else -on_geom2)
    return alpha


def true_force_error(log: Log) -> tuple[float, float]:
    """(mean, max) after SETTLE of the worst end's |20 ms mean of the true normal force -
    alpha_d| (N; the log's alpha_true_i), as ``mujoco_scenes.scene_figures`` does for the
    estimate."""
    t = log["t"]

    def mean(f: np.ndarray) -> np.ndarray:
        return np.stack([np.convolve(c, np.ones(WINDOW) / WINDOW, mode="full")[:t.size]
                         for c in f.T], axis=1)

    late = t >= SETTLE
    alpha = np.stack([log[f"alpha_true_{i}"] for i in range(log["f_d"].shape[1])], axis=1)
    error = np.abs(mean(alpha) - mean(log["f_d"])).max(axis=1)[late]
    return float(error.mean()), float(error.max())


def rod_real(module: GeneratedModule, task: Task, controller: str, mu: float = 0.0,
             stiff: bool = False, duration: float = 2.5, scene: str = "") -> SceneRun:
    """``controller`` of ``CONTROLLERS`` on the rod scene with friction ``mu`` for
    ``duration`` s (module docstring); the figures gain ``true_force_error_mean``/``_max``
    (``true_force_error``)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    contact = task.contact
    if contact is None or contact.friction_metric != "slip" or contact.positions is None \
            or contact.normals is None or len(contact.normals) != 2:
        raise ValueError(f"task '{task.name}': two face-vertex contacts with "
                         "[contact] friction_metric = 'slip' expected")
    plant, desired = rod_motion(task, mu, stiff)
    d_0 = start_damping(task, plant)  # N m s/rad
    normals = np.asarray(contact.normals, dtype=float)
    zeros2, zeros6, zeros66 = np.zeros(2), np.zeros(6), np.zeros((6, 6))
    L0o, k_t, d_f, z_max = TICKS.get(controller, TICKS["generated"])
    z = np.zeros(2)

    def generated(t: float, x: State, f_meas: np.ndarray, s: Sample,
                  e: np.ndarray) -> np.ndarray:
        nonlocal z
        c = module["contact"](q=x.q, q_dot=x.v, v_e=zeros6)
        L0 = module["contact_dynamics"](q=x.q, q_dot=x.v, f=zeros6, N=c["N"], T=c["T"],
                                        T_dot_beta=c["T_dot_beta"], Phi_e=zeros66,
                                        b_e=zeros6)["Lambda_0"]
        u = s.a_d + K_V * (s.v_d - c["theta"]) + K_P * e - c["T_dot_beta"]
        out = module["tick_000_real"](
            q=x.q, q_dot=x.v, v_e=zeros6, f_meas=f_meas, Lambda_0o=L0o, alpha_d=s.alphas,
            z=z, k_p=np.full(2, FORCE_KP), k_i=np.full(2, FORCE_KI), dt=np.array([DT]),
            Phi_e=zeros66, b_e=zeros6, A=L0, B=np.linalg.inv(L0), theta_dot_prime_u=u,
            tau_0=-d_0 * x.v, e_x=e, d_f=d_f, k_f=zeros2, z_max=z_max,
            k_t=np.array([k_t]), held=np.ones(2))
        z = out["z_next"]
        return out["tau"]

    def probe() -> dict[str, float]:
        return {f"alpha_true_{i}": float(a) for i, a in enumerate(end_forces(plant, normals))}

    run = _run(plant, task, controller, desired, generated, duration, scene, d_0, probe)
    mean, worst = true_force_error(run.log)
    run.figures.update(true_force_error_mean=mean, true_force_error_max=worst)
    return run


def _cell(f: dict[str, float]) -> str:
    """One cell of ``main``'s table: the true force error mean / max (N), then
    ``mujoco_scenes``' cell (its force error is the W = 1 estimate's)."""
    return (f"true {f['true_force_error_mean']:.3f} / {f['true_force_error_max']:.2f} N; "
            + _scene_cell(f))


def main() -> None:
    """``python -m hybridgen.runtime.scenarios.mujoco_rod``: every controller in every scene
    of ``SCENES``, 3 s each, printed as markdown (about a minute)."""
    from pathlib import Path

    from ...derive.task import load_task
    from ..core import load

    root = Path(__file__).resolve().parents[2]
    task = load_task(root / "tasks" / "panda_rod.toml")
    module = load(root / "generated" / "panda_rod")
    runs = []
    for scene, (mu, stiff) in SCENES.items():
        for controller in CONTROLLERS:
            run = rod_real(module, task, controller, mu, stiff, 3.0, scene)
            print(scene, controller, run.figures, flush=True)
            runs.append(run)
    print(scene_table(runs, _cell))


if __name__ == "__main__":
    main()
