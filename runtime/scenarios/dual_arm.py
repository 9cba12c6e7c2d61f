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
This numeric controller is the reference; ``generated_scenario`` runs the same loop on the
generated C of tasks/scara_rod.toml (``workcell_control``: law (21), the Fig. 5 loop fed by the
plant's two sensor readings, the distribution), and draws Figs. 6-8 from it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..simulation.dual_arm import RodSpec, Workcell, distribute
from ..simulation.integrator import State, simulate
from .common import Log
from .plots import pyplot, save_figure, suptitle

if TYPE_CHECKING:
    from ...derive.task import Task
    from ..core import GeneratedModule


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
    direction = slide_direction(cell, x0)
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


def collisions(log: Log, release_time: float) -> np.ndarray:
    """The times (s) at which face 1, withdrawn at ``release_time``, is hit again (its force
    alpha_1 rises from 0)."""
    t, hit = log["t"], log["alpha"][:, 0] > 0
    starts = np.flatnonzero(hit[1:] & ~hit[:-1]) + 1
    return t[starts[t[starts] > release_time]]


def plot_powers(log: Log, path: str | Path, figure: int, release_time: float | None,
                hits: np.ndarray | None = None) -> Path:
    """000 Fig. 6 (contacts held) or Fig. 7 (a contact lost at ``release_time``; ``hits``:
    the times it is hit again): the total power theta^T f'_meas over the projected power
    theta^T Omega_f(Lambda_0o) f'_meas."""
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
            for k, hit in enumerate(hits if hits is not None else []):
                ax.axvline(hit, color="tab:green", ls="-", lw=0.6, alpha=0.6,
                           label="face 1 hit again (collision)" if k == 0 else None)
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8)
    held = ("while both contacts hold" if release_time is None else "when contact 1 is lost"
            + (" and hit again" if hits is not None else ""))
    suptitle(fig, "000", f"Fig. {figure}, dual-arm workcell (two SCARA arms, hinged rod, law "
             f"(21)): power with and without projection {held}")
    return save_figure(fig, path)


def slide_direction(cell: Workcell, x0: State) -> np.ndarray:
    """The unit twist along which the rod slides: the first axis of the faces' and the
    structure's complement, made admissible by Omega_m(1) (both scenarios use it)."""
    osp0 = cell.operational_space(x0)
    N0 = np.column_stack([cell.contact_normals(x0), osp0.N_b])
    direction = omega_m(np.linalg.svd(N0.T)[2][3:].T, np.eye(6)) @ np.eye(6)[0]
    return direction / np.linalg.norm(direction)


def generated_scenario(module: GeneratedModule, task: Task, release_time: float = float("inf"),
                       duration: float = 1.5, dt: float = 2e-3,
                       alpha_d: Callable[[float], np.ndarray] = lambda t: np.array([10.0, 10.0]),
                       speed: float = 0.05, period: float = 1.5, k_v: float = 20.0,
                       k_f: float = 0.5, monitor: float = 1e-3, flange_mass: float = 0.0,
                       squeeze: float = 0.0,
                       recontact: tuple[float, float, float] | None = None) -> Log:
    """``dual_arm_scenario`` on the generated ``workcell_control`` of ``task`` (the plant's
    rod: ``RodSpec.from_workcell``): each sample the C gets q, q_dot, the sliding reference,
    alpha_d(t), k_f and the two sensors' readings of the previous sample (the first sample
    runs with k_f = 0); after the monitor trips alpha_d = 0 and k_f = 0 (alpha_cmd = 0).
    ``flange_mass`` (kg per flange, plant only) is a model error the Fig. 5 loop acts on;
    ``recontact`` (gap m, stiffness N/m, damping N s/m): the withdrawn face is hit again
    (``Workcell``; with ``monitor`` = inf the controller keeps pushing, the collisions of
    Fig. 7).
    Logs what ``dual_arm_scenario`` logs plus alpha_d, the C's alpha_meas and the sensors."""
    fn = module["workcell_control"]
    assert task.workcell is not None, "a [[robots]] task"
    cell = Workcell(RodSpec.from_workcell(task.workcell), (release_time, float("inf")),
                    flange_mass=flange_mass, recontact=recontact)
    x0 = cell.initial_state()
    direction = slide_direction(cell, x0)
    log = Log()
    memory: dict[str, object] = {"tripped": False}

    def inputs(t: float, x: State, gain: float) -> dict[str, object]:
        w = 2 * np.pi / period
        off = bool(memory["tripped"])
        return {"q": x.q, "q_dot": x.v, "theta_ref": speed * np.sin(w * t) * direction,
                "theta_dot_ref": speed * w * np.cos(w * t) * direction, "k_v": np.array([k_v]),
                "alpha_d": np.zeros(2) if off else np.asarray(alpha_d(t), float),
                "k_f": np.array([0.0 if off else gain]), "squeeze": np.array([squeeze]),
                "f_sensor_left": memory.get("left", np.zeros(6)),
                "f_sensor_right": memory.get("right", np.zeros(6))}

    def controller(t: float, x: State) -> np.ndarray:
        out = fn(**inputs(t, x, k_f if "left" in memory else 0.0))
        tau = out["tau"]
        dyn = cell.solve(t, x, tau)
        N_c = cell.contact_normals(x)
        memory.update(cell.sensor_wrenches(x, dyn))
        if abs(float(out["power_projected"][0])) > monitor:
            memory["tripped"] = True
        log.add(t=t, theta=out["theta"], alpha=dyn.alpha, alpha_cmd=out["alpha_cmd"],
                alpha_meas=out["alpha_meas"], alpha_d=np.asarray(alpha_d(t), float),
                motion_residual=float(np.linalg.norm(dyn.theta_dot - out["theta_dot_0"]
                                                     - out["theta_dot_comm"])),
                power_total=float(out["power_total"][0]),
                power_projected=float(out["power_projected"][0]),
                tripped=float(bool(memory["tripped"])), status=fn.last_status,
                constraint_rate=float(np.abs(N_c[:, cell.active(t)].T @ out["theta"])
                                      .max(initial=0.0)),
                separation=cell.separation(x, 0))
        return tau

    simulate(cell, controller, x0, dt, duration)
    return log


RECONTACT = (0.002, 2e4, 100.0)
"""Fig. 7's re-contact: the withdrawn face stops 2 mm behind, 2e4 N/m and 100 N s/m."""


def profile(t: float) -> np.ndarray:
    """Fig. 8's desired forces (N): 10 N each for 0.1 s, then the figure eight
    alpha_d = (10 + 4 sin w s, 10 + 3 sin 2 w s) in the plane (alpha_1, alpha_2),
    s = t - 0.1, w = 2 pi / 1.2 s."""
    w, s = 2 * np.pi / 1.2, max(t - 0.1, 0.0)
    return np.array([10.0 + 4.0 * np.sin(w * s), 10.0 + 3.0 * np.sin(2 * w * s)])


def plot_forces(logs: dict[str, Log], path: str | Path) -> Path:
    """000 Fig. 8: desired and measured contact forces f_c1 = n_1 alpha_1, f_c2 = n_2 alpha_2
    over time and in the two-dimensional force space N (alpha_1, alpha_2)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.5))
    first = next(iter(logs.values()))
    t = first["t"]
    for k, ax in enumerate(axes[:2]):
        ax.plot(t, first["alpha_d"][:, k], "k--", label=f"desired α_{k + 1}")
        for label, log in logs.items():  # from the second sample: the first has no reading
            ax.plot(log["t"][1:], log["alpha_meas"][1:, k],
                    label=f"measured α_{k + 1}, {label}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"α_{k + 1} (f_c{k + 1} = n_{k + 1} α_{k + 1}) [N]")
        ax.set_title(f"contact {k + 1}", fontsize=10)
    ax = axes[2]
    ax.plot(first["alpha_d"][:, 0], first["alpha_d"][:, 1], "k--", label="desired")
    for label, log in logs.items():
        ax.plot(log["alpha_meas"][1:, 0], log["alpha_meas"][1:, 1], label=f"measured, {label}")
    ax.set_xlabel("α_1 [N]")
    ax.set_ylabel("α_2 [N]")
    ax.set_title("in the 2-D force space N = [N_c1 N_c2]", fontsize=10)
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7)
    suptitle(fig, "000", "Fig. 8, dual-arm workcell on the generated C: the measured contact "
             "forces follow the desired ones in the force space N (sensors between flanges "
             "and grippers, Fig. 5 loop)")
    return save_figure(fig, path)


def demo(root: Path, out: Path, duration: float = 1.5, release_time: float = 0.75,
         flange_mass: float = 0.1) -> list[Path]:
    """Figs. 6, 7 (a loss with the monitor; a loss with collisions, no monitor) and 8 of 000
    on the generated C of tasks/scara_rod.toml; prints the measured powers and forces."""
    from ...derive.task import load_task
    from ..core import load

    task = load_task(root / "tasks" / "scara_rod.toml")
    module = load(root / "generated" / "scara_rod")
    held = generated_scenario(module, task, duration=duration)
    lost = generated_scenario(module, task, duration=duration, release_time=release_time)
    print(f"scara_rod (000 Sec. 6, generated C), contacts held: max |theta^T f'_meas| "
          f"{np.abs(held['power_total']).max():.2e} W, max |theta^T Omega_f f'_meas| "
          f"{np.abs(held['power_projected']).max():.2e} W, max |alpha - alpha_cmd| "
          f"{np.abs(held['alpha'] - held['alpha_cmd']).max():.1e} N, residual (24) "
          f"{held['motion_residual'].max():.1e}, max |N_c^T theta| "
          f"{held['constraint_rate'].max():.1e} m/s")
    t, p = lost["t"], np.abs(lost["power_projected"])
    trip = t[np.argmax(lost["tripped"] > 0)]
    print(f"scara_rod (000 Sec. 6, generated C), face 1 withdrawn at {release_time} s: max "
          f"|projected| before {p[t < release_time].max():.1e} W, peak {p.max():.2e} W, "
          f"monitor trips at {trip:.3f} s, after it median {np.median(p[t > trip]):.1e} W; "
          f"rod end 1 {lost['separation'][-1] * 1e3:.1f} mm past the face at {t[-1]:.2f} s")
    bounce = generated_scenario(module, task, duration=duration, release_time=release_time,
                                monitor=float("inf"), recontact=RECONTACT)
    t, p = bounce["t"], np.abs(bounce["power_projected"])
    hits = collisions(bounce, release_time)
    after = np.flatnonzero(t >= hits[0])[1:-1]
    peaks = [p[i] for i in after if p[i] > max(p[i - 1], p[i + 1], 1e-4)][:4]
    quiet = t[(t > hits[-1]) & (p < 1e-6)][0] if len(hits) else float("nan")
    print(f"scara_rod (000 Sec. 6, generated C), face 1 withdrawn at {release_time} s and hit "
          f"again {RECONTACT[0] * 1e3:.0f} mm behind (k = {RECONTACT[1]:.0e} N/m, c = "
          f"{RECONTACT[2]:.0f} N s/m, no monitor): {len(hits)} collision(s) from {hits[0]:.3f} s, "
          f"peaks of |projected| after it {', '.join(f'{x:.2e}' for x in peaks)} W (loss: "
          f"{p[(t >= release_time) & (t < hits[0])].max():.2e} W); below 1e-6 W from "
          f"{quiet:.3f} s; alpha at {t[-1]:.2f} s {bounce['alpha'][-1][0]:.3f} N, "
          f"{bounce['alpha'][-1][1]:.3f} N")
    tracking = {f"k_f = {k}": generated_scenario(module, task, duration=duration,
                                                alpha_d=profile, k_f=k,
                                                flange_mass=flange_mass) for k in (0.0, 0.5)}
    for label, log in tracking.items():
        late = log["t"] > 0.1
        err = np.abs(log["alpha_meas"] - log["alpha_d"])[late].max(axis=0)
        print(f"scara_rod Fig. 8 ({label}, {flange_mass} kg unmodelled at each flange): "
              f"max |alpha_meas - alpha_d| after 0.1 s {err[0]:.3f} N, {err[1]:.3f} N; "
              f"max |alpha_meas - alpha one sample before| "
              f"{np.abs(log['alpha'][:-1] - log['alpha_meas'][1:]).max():.1e} N, max "
              f"|alpha - alpha_d| {np.abs(log['alpha'] - log['alpha_d'])[late].max():.3f} N")
    return [plot_powers(held, out / "dual_arm_fig6_000.png", 6, None),
            plot_powers(lost, out / "dual_arm_fig7_000.png", 7, release_time),
            plot_powers(bounce, out / "dual_arm_fig7_collisions_000.png", 7, release_time,
                        hits),
            plot_forces(tracking, out / "dual_arm_fig8_000.png")]


if __name__ == "__main__":
    import sys

    demo(Path(__file__).resolve().parents[2],
         Path(sys.argv[1] if len(sys.argv) > 1 else "demo"))
