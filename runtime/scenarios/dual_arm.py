"""Paper 000, Sec. 6 and Figs. 6-7: the dual-arm workcell in closed loop (numeric Python).

Plant: ``Workcell`` (two SCARA arms, the hinges, the rod's two face-vertex contacts, one KKT
solve). Controller, every sample from the operational-space model (13) of the workcell:
N = [N_c  N_b] (6 x 3: the two contacts and the structural direction), theta_dot_0 =
N (N^T N)^-1 d the particular acceleration of the constraints N^T theta_dot = d, and law (21)
with Phi_e = 0,

    f = Lambda_0 theta'_comm + f_ccomm + mu_0 + p_0 + Lambda_0 theta_dot_0,
    theta'_comm = Omega_m(Lambda_0^-1) theta'_u,      f_ccomm = Omega_f(Lambda_0) N_c alpha_cmd,

theta'_u = a_ref + k_v (theta_ref - theta) (a velocity reference along a fixed twist, which
Omega_m makes admissible), alpha_cmd = alpha_d + k_f (alpha_d - alpha_meas) (the Fig. 5 loop:
alpha_meas = N_c^+ Omega_f(Lambda_0o) f'_meas, one sample old); f goes to the joints through
``distribute`` (no squeeze). The sensors between flanges and grippers read the rod's
compensated wrench f'_meas = Lambda_0o theta_dot + f_c; Figs. 6-7 plot the total power
theta^T f'_meas and the projected power theta^T Omega_f(Lambda_0o) f'_meas (N = N_c).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..simulation.dual_arm import Workcell, distribute
from ..simulation.integrator import State, simulate
from .common import Log
from .plots import pyplot, save_figure, suptitle


def omega_f(N: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Omega_f(A) = N (N^T A^-1 N)^-1 N^T A^-1 (6 x 6), 000 Eq. (5)."""
    AiN = np.linalg.solve(A, N)
    return N @ np.linalg.solve(N.T @ AiN, AiN.T)


def omega_m(T: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Omega_m(B) = T (T^T B^-1 T)^-1 T^T B^-1 (6 x 6), 000 Eq. (7)."""
    BiT = np.linalg.solve(B, T)
    return T @ np.linalg.solve(T.T @ BiT, BiT.T)


def dual_arm_scenario(release_time: float = float("inf"), duration: float = 1.5,
                      dt: float = 2e-3, alpha_d: tuple[float, float] = (10.0, 10.0),
                      speed: float = 0.05, period: float = 1.5, k_v: float = 20.0,
                      k_f: float = 0.5, monitor: float = 1e-3) -> Log:
    """The rod slides to and fro along its faces (peak ``speed`` m/s, ``period`` s) pressed
    with ``alpha_d`` (N); face 1 is withdrawn at ``release_time`` (s), the controller keeps
    its two-contact model (000 Fig. 7); once |theta^T Omega_f f'_meas| exceeds ``monitor`` (W)
    the reciprocity monitor drops the force commands (alpha_cmd = 0 from then on).
    Logs per sample: t, theta (6), alpha (plant), the commanded alpha_cmd, the residual of
    (24) |theta' - Omega_m theta'_u|, max |N_c^T theta| of the held contacts (m/s), the
    total and projected powers (W), the monitor's state and rod end 1's separation (m)."""
    cell = Workcell(release_times=(release_time, float("inf")))
    x0 = cell.initial_state()
    osp0 = cell.operational_space(x0)
    N0 = np.column_stack([cell.contact_normals(x0), osp0.N_b])
    direction = omega_m(np.linalg.svd(N0.T)[2][3:].T, np.eye(6)) @ np.eye(6)[0]
    direction /= np.linalg.norm(direction)
    log = Log()
    ad = np.asarray(alpha_d, float)
    memory: dict[str, np.ndarray] = {"alpha_meas": ad.copy(), "tripped": np.zeros(1)}

    def controller(t: float, x: State) -> np.ndarray:
        osp = cell.operational_space(x)
        N_c = cell.contact_normals(x)
        N = np.column_stack([N_c, osp.N_b])
        d = np.concatenate([-cell.contact_rates(x, osp), [osp.b_rate]])
        theta_dot_0 = N @ np.linalg.solve(N.T @ N, d)
        T = np.linalg.svd(N.T)[2][3:].T
        L0 = osp.Lambda_0
        w = 2 * np.pi / period
        ref = speed * np.sin(w * t) * direction
        u = speed * w * np.cos(w * t) * direction + k_v * (ref - osp.theta)
        Om = omega_m(T, np.linalg.inv(L0))
        alpha_cmd = (ad + k_f * (ad - memory["alpha_meas"])) * (1.0 - memory["tripped"][0])
        f = L0 @ (Om @ u) + omega_f(N, L0) @ (N_c @ alpha_cmd) + osp.mu_p + L0 @ theta_dot_0
        tau = distribute(osp, f)
        dyn = cell.solve(t, x, tau)
        f_meas = osp.Lambda["object"] @ dyn.theta_dot + N_c @ dyn.alpha
        projected = omega_f(N_c, osp.Lambda["object"]) @ f_meas
        memory["alpha_meas"] = np.linalg.pinv(N_c) @ projected
        if abs(osp.theta @ projected) > monitor:
            memory["tripped"][0] = 1.0
        log.add(t=t, theta=osp.theta, alpha=dyn.alpha, alpha_cmd=alpha_cmd,
                motion_residual=float(np.linalg.norm(dyn.theta_dot - theta_dot_0 - Om @ u)),
                power_total=float(osp.theta @ f_meas),
                power_projected=float(osp.theta @ projected), tripped=memory["tripped"][0],
                constraint_rate=float(np.abs(N_c[:, cell.active(t)].T @ osp.theta)
                                      .max(initial=0.0)),
                separation=cell.separation(x, 0))
        return tau

    simulate(cell, controller, x0, dt, duration)
    return log


def plot_powers(log: Log, path: str | Path, figure: int, release_time: float | None) -> Path:
    """000 Fig. 6 (contacts held) or Fig. 7 (a contact lost at ``release_time``): the total
    power theta^T f'_meas over the projected power theta^T Omega_f(Lambda_0o) f'_meas."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    t = log["t"]
    axes[0].plot(t, log["power_total"], label="ϑᵀ f′_meas (total)")
    axes[0].set_ylabel("total power [W]")
    axes[0].set_title("total instantaneous power, object motion included", fontsize=10)
    axes[1].semilogy(t, np.abs(log["power_projected"]) + 1e-18, color="C1",
                     label="|ϑᵀ Ω_f(Λ_0o) f′_meas| (projected)")
    axes[1].set_ylabel("|projected power| [W]")
    axes[1].set_title("power of the forces projected in the contact space N", fontsize=10)
    axes[1].set_xlabel("t [s]")
    if release_time is not None:
        for ax in axes:
            ax.axvline(release_time, color="tab:red", ls=":", label="face 1 withdrawn")
            trip = t[np.argmax(log["tripped"] > 0)] if log["tripped"].any() else None
            if trip is not None:
                ax.axvline(trip, color="k", ls="--", lw=0.8, label="monitor drops α_cmd")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8)
    held = "while both contacts hold" if release_time is None else "when contact 1 is lost"
    suptitle(fig, "000", f"Fig. {figure}, dual-arm workcell (two SCARA arms, hinged rod, law "
             f"(21)): power with and without projection {held}")
    return save_figure(fig, path)


def demo(out: Path, duration: float = 1.5, release_time: float = 0.75) -> list[Path]:
    """Figs. 6 and 7 of 000 on the workcell; prints the measured powers and forces."""
    held = dual_arm_scenario(duration=duration)
    lost = dual_arm_scenario(duration=duration, release_time=release_time)
    print(f"000 Sec. 6 workcell, contacts held: max |theta^T f'_meas| "
          f"{np.abs(held['power_total']).max():.2e} W, max |theta^T Omega_f f'_meas| "
          f"{np.abs(held['power_projected']).max():.2e} W, max |alpha - alpha_cmd| "
          f"{np.abs(held['alpha'] - held['alpha_cmd']).max():.1e} N, residual (24) "
          f"{held['motion_residual'].max():.1e}, max |N_c^T theta| "
          f"{held['constraint_rate'].max():.1e} m/s")
    t, p = lost["t"], np.abs(lost["power_projected"])
    trip = t[np.argmax(lost["tripped"] > 0)]
    print(f"000 Sec. 6 workcell, face 1 withdrawn at {release_time} s: max |projected| before "
          f"{p[t < release_time].max():.1e} W, peak {p.max():.2e} W, monitor trips at "
          f"{trip:.3f} s, after it median {np.median(p[t > trip]):.1e} W; rod end 1 "
          f"{lost['separation'][-1] * 1e3:.1f} mm past the face at {t[-1]:.2f} s")
    return [plot_powers(held, out / "dual_arm_fig6_000.png", 6, None),
            plot_powers(lost, out / "dual_arm_fig7_000.png", 7, release_time)]


if __name__ == "__main__":
    import sys

    demo(Path(sys.argv[1] if len(sys.argv) > 1 else "demo"))
