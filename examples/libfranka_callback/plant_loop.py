"""Close the loop of the libfranka-shaped callback (main.cpp) against the Pinocchio plant.

The compiled example reads one robot state per line on stdin and answers with tau_J (desired
torque WITHOUT gravity), its status and alpha_meas. This driver plays the robot: it sends the
plant's q, dq, O_T_EE and libfranka's external-wrench estimate O_F_ext_hat_K (here the plant's
contact wrench f_c of the previous sample: the wrench the robot applies to the faces, LWA at
the TCP, which is libfranka's sign and point with K = the TCP and the rod configured as the
load), adds g(q) to tau_J as libfranka does, and steps the plant (RK4, 1 kHz, torque held).
Next to each tick it evaluates the same controller through the Python runtime (the generated
functions loaded by hybridgen.runtime: ``payload`` and the fused ``tick_000_pd``, or for a task
without it the three calls), so that a test compares the two torques.

    python examples/libfranka_callback/plant_loop.py [ticks]   # after make -C this folder
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hybridgen.derive.task import Task, load_task
from hybridgen.runtime import GeneratedModule, load
from hybridgen.runtime.scenarios.common import pose_error
from hybridgen.runtime.scenarios.contact import start_state, vertices_of
from hybridgen.runtime.simulation import ContactPlant, rk4_step

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
BINARY = HERE / "build" / "libfranka_callback"
# main.cpp's Gains: pose kp (1/s^2), kd (1/s), alpha_d (N), force-loop k_p, k_i (1/s) and the
# null-space joint damping (N m s/rad)
KP, KD, ALPHA_D, K_P, K_I, DAMPING = 400.0, 40.0, np.array([10.0, 8.0]), 0.2, 5.0, 5.0


@dataclass
class Reference:
    """main.cpp's HybridController on the Python runtime (the same generated functions): where
    the task generates ``tick_000_pd`` (``fused``, the default there) ``payload`` and one
    ``tick_000_pd`` call, the pose PD inside it on this tick's theta, as main.cpp does; else
    the three calls ``contact``, ``force_loop``, ``decoupled_control`` with the same law formed
    between them (e = ``pose_error``, log3 of R_d R^T)."""

    module: GeneratedModule
    T_d: np.ndarray | None = None
    z: np.ndarray | None = None
    fused: bool | None = None

    def __call__(self, q: np.ndarray, dq: np.ndarray, f_ext: np.ndarray, O_T_EE: np.ndarray,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(tau without gravity, alpha_meas) for one tick."""
        if self.T_d is None:
            self.T_d, self.z = O_T_EE.copy(), np.zeros(len(ALPHA_D))
        if self.fused is None:
            self.fused = "tick_000_pd" in self.module.functions
        L0o = self.module["payload"](q=q)["Lambda_0o"]
        loop = {"f_meas": f_ext, "Lambda_0o": L0o, "alpha_d": ALPHA_D, "z": self.z,
                "k_p": np.full(2, K_P), "k_i": np.full(2, K_I), "dt": np.array([dt])}
        common = {"q": q, "q_dot": dq, "Phi_e": np.zeros((6, 6)), "b_e": np.zeros(6),
                  "A": np.eye(6), "B": np.eye(6), "tau_0": -DAMPING * dq}
        if self.fused:
            out = self.module["tick_000_pd"](
                v_e=np.zeros(6), p_d=self.T_d[:3, 3], R_d=self.T_d[:3, :3], v_d=np.zeros(6),
                a_d=np.zeros(6), K_P_pose=np.full(6, KP), K_V_pose=np.full(6, KD), **loop,
                **common)
            self.z = out["z_next"]
            return out["tau"], out["alpha_meas"]
        c = self.module["contact"](q=q, q_dot=dq, v_e=np.zeros(6))
        fl = self.module["force_loop"](theta=c["theta"], N=c["N"], **loop)
        self.z = fl["z_next"]
        e = pose_error(self.T_d[:3, 3], self.T_d[:3, :3], O_T_EE)
        out = self.module["decoupled_control"](
            N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"],
            theta_dot_prime_u=KP * e - KD * c["theta"] - c["T_dot_beta"], f_c_u=fl["f_c_u"],
            **common)
        return out["tau"], fl["alpha_meas"]


def run(ticks: int, binary: Path = BINARY, task: Task | None = None,
        module: GeneratedModule | None = None, dt: float = 1e-3) -> dict[str, np.ndarray]:
    """Run ``ticks`` samples; per tick: tau_cpp and tau_py (without gravity, N m), the example's
    status, alpha_meas (N) and the plant's contact forces alpha (N) over the sample."""
    task = task or load_task(ROOT / "tasks" / "panda_rod_franka.toml")
    module = module or load(ROOT / "generated" / task.name)
    model = task.robot.model
    data = model.createData()
    x = start_state(task, None, None)
    plant = ContactPlant(model, task.robot.frame, vertices_of(task), x, None)
    reference = Reference(module)
    f_ext = np.zeros(6)
    log: dict[str, list[np.ndarray]] = {k: [] for k in ("tau_cpp", "tau_py", "status",
                                                        "alpha_meas", "alpha")}
    with subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          text=True) as proc:
        assert proc.stdin is not None and proc.stdout is not None
        for k in range(ticks):
            pin.framesForwardKinematics(model, data, x.q)
            O_T_EE = data.oMf[task.robot.frame_id].homogeneous
            period_ms = 0 if k == 0 else round(dt * 1000)
            fields = [*x.q, *x.v, *f_ext, *O_T_EE.flatten(order="F"), period_ms]
            proc.stdin.write(" ".join(repr(float(v)) for v in fields[:-1])
                             + f" {period_ms}\n")
            proc.stdin.flush()
            answer = np.array(proc.stdout.readline().split(), dtype=float)
            tau_cpp, status, alpha_meas = answer[:7], answer[7], answer[8:]
            tau_py, _ = reference(x.q, x.v, f_ext, O_T_EE, dt)
            # the robot adds gravity (its own and the configured load's: the plant's model)
            tau_total = tau_cpp + pin.computeGeneralizedGravity(model, data, x.q)
            dyn = plant.solve(k * dt, x, tau_total, stabilize=False)
            f_ext = dyn.f_c  # what libfranka's estimate reads at the next tick
            for key, value in (("tau_cpp", tau_cpp), ("tau_py", tau_py), ("status", status),
                               ("alpha_meas", alpha_meas), ("alpha", dyn.alpha)):
                log[key].append(np.asarray(value, dtype=float))
            x = rk4_step(plant, k * dt, x, tau_total, dt)
        proc.stdin.close()
        proc.wait(timeout=10)
    return {key: np.array(values) for key, values in log.items()}


if __name__ == "__main__":
    result = run(int(sys.argv[1]) if len(sys.argv) > 1 else 500)
    gap = np.abs(result["tau_cpp"] - result["tau_py"]).max()
    print(f"{len(result['status'])} ticks: max |tau_cpp - tau_py| = {gap:.3g} N m, statuses "
          f"{sorted(set(result['status'].astype(int)))}, final alpha {result['alpha'][-1]} N "
          f"(alpha_d {ALPHA_D}), alpha_meas {result['alpha_meas'][-1]} N")
