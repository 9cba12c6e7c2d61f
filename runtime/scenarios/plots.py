"""Figures of the scenarios (matplotlib, Agg backend): labelled axes with units, legends and
titles naming the paper and the generated function."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .common import Log, second_order_decay
from .surfaces import Trajectory
from .tracking import TrackingDemo


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Lay out, write (PNG at ``dpi``, parent folders created) and close a matplotlib figure."""
    plt = pyplot()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_tracking(demo: TrackingDemo, path: str | Path, title: str) -> Path:
    """Tracking error per joint against the predicted envelope, and the torques."""
    plt = pyplot()
    res = demo.result
    fig, (ax_e, ax_t) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    e0 = np.abs(demo.error[0])
    ax_e.semilogy(res.t, np.abs(demo.error) + 1e-16, lw=1)
    ax_e.semilogy(res.t, demo.predicted * e0.max(), "k--", lw=2,
                  label=f"predicted (1 + ωt)e^(−ωt), ω = {demo.omega:g} rad/s")
    ax_e.set_ylabel("|q_d − q| [rad]")
    ax_e.set_ylim(1e-9, 1.0)
    ax_e.legend(loc="upper right")
    ax_e.set_title(title)
    ax_t.plot(res.t, res.tau, lw=1)
    ax_t.set_ylabel("τ [N m]")
    ax_t.set_xlabel("t [s]")
    return save_figure(fig, path, dpi=120)


def plot_rod(logs: dict[str, Log], path: str | Path, title: str) -> Path:
    """Contact forces (alpha vs alpha_d), motion tracking, decoupling residuals and the powers
    of Figs. 6-7, one column per run."""
    plt = pyplot()
    fig, axes = plt.subplots(4, len(logs), figsize=(5 * len(logs), 10), sharex="col",
                             squeeze=False)
    for col, (label, log) in enumerate(logs.items()):
        t = log["t"]
        ax = axes[0, col]
        ax.plot(t, log["alpha"], lw=1.5)
        ax.plot(t, log["alpha_d"], "k--", lw=1)
        ax.set_ylabel("α [N]: contact 1, 2 (-- α_d)")
        ax.set_title(f"{title}: {label}")
        ax = axes[1, col]
        ax.semilogy(t, log["pose_error"] + 1e-12, label="position [m]")
        ax.semilogy(t, log["orientation_error"] + 1e-12, label="orientation [rad]")
        ax.set_ylabel("tracking error")
        ax.legend(loc="upper right")
        ax = axes[2, col]
        ax.semilogy(t, log["motion_residual"] + 1e-17, label="|θ̇' − Ω_m θ̇'_u| / |.|  (24)")
        ax.semilogy(t, log["force_residual"] + 1e-17, label="|f_c − Ω_f f_c_u| / |.|  (25)")
        ax.set_ylabel("decoupling residual")
        ax.legend(loc="upper right")
        ax = axes[3, col]
        ax.plot(t, log["power"], lw=1, label="θᵀ f_meas")
        ax.plot(t, log["power_projected"], lw=1.5, label="θᵀ Ω_f(Λ_0o) f_meas")
        ax.set_ylabel("power [W]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right")
    return save_figure(fig, path)


def plot_push(logs: dict[str, Log], path: str | Path, title: str) -> Path:
    """004: contact force, plate motion and the motion channel on plates of different
    dynamics."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for label, log in logs.items():
        t = log["t"]
        axes[0].plot(t, log["alpha"], lw=1.2, label=label)
        axes[1].plot(t, 1e3 * log["s"], lw=1.2, label=label)
        axes[2].semilogy(t, log["motion_channel_error"] + 1e-12, lw=1.2, label=label)
    axes[0].axhline(15.0, color="k", ls="--", lw=1)
    axes[0].set_ylabel("contact force α [N] (-- target)")
    axes[0].set_title(title)
    axes[1].set_ylabel("plate displacement s [mm]")
    axes[2].set_ylabel("motion channel |T1ᵀ e|")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(loc="upper right")
    return save_figure(fig, path)


def plot_cole(logs: dict[str, tuple[Log, float, float, float]], path: str | Path) -> Path:
    """Position error (with the predicted decay) and force error per example."""
    plt = pyplot()
    fig, axes = plt.subplots(2, len(logs), figsize=(5 * len(logs), 7), squeeze=False)
    for col, (label, (log, k_p, k_v, k_f)) in enumerate(logs.items()):
        t, e_r, e_f = log["t"], log["e_r"], log["e_f"]
        k = int(np.argmax(np.abs(e_r[0])))
        ax = axes[0, col]
        ax.plot(t, e_r, lw=1.2)
        ax.plot(t, second_order_decay(t, e_r[0, k], log["e_rd"][0][k], k_p, k_v), "k--", lw=1,
                label=f"s² + {k_v:g}s + {k_p:g}")
        ax.set_title(f"001 {label}")
        ax.set_ylabel("e_r = u_d − u")
        ax.legend(loc="upper right")
        ax = axes[1, col]
        ax.plot(t, e_f, lw=1.2)
        j = int(np.argmax(np.abs(e_f[1])))
        ax.plot(t, e_f[1, j] * np.exp(-k_f * (t - t[1])), "k--", lw=1,
                label=f"e_f(0) e^(−{k_f:g} t)")
        ax.set_ylabel("e_f = λ_d − λ")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right")
    return save_figure(fig, path)


def plot_hand(log: Log, trajectory: Trajectory, path: str | Path) -> Path:
    """The pen tip's path on the plane against the figure 8, the errors, the contact force and
    the friction margins."""
    plt = pyplot()
    t = log["t"]
    u, desired = log["u_true"], np.array([trajectory(tk)[0] for tk in t])
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    ax.plot(1e3 * desired[:, 0], 1e3 * desired[:, 1], "k--", lw=1, label="u_d")
    ax.plot(1e3 * u[:, 0], 1e3 * u[:, 1], lw=1.2, label="pen tip")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal")
    ax.legend(loc="upper right")
    ax.set_title("001 Theorem 4: pen tip on the tilted plane")
    ax = axes[0, 1]
    ax.semilogy(t, np.abs(log["e_r"]) + 1e-12, lw=1)
    ax.set_ylabel("|e_r| (x, y [m]; angles [rad])")
    ax = axes[1, 0]
    ax.plot(t, log["lam"], lw=1.2, label="λ (plane)")
    ax.plot(t, log["lambda_d"], "k--", lw=1, label="λ_d")
    ax.plot(t, log["squeeze"], lw=1.2, label="internal squeeze s")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right")
    ax = axes[1, 1]
    ax.plot(t, log["margins"], lw=1.2)
    ax.set_ylabel("μ f_n − |f_t| per finger [N]")
    ax.set_xlabel("t [s]")
    return save_figure(fig, path)


_PAPER_003 = "003 (De Luca–Manes)"


def plot_crank_003(motion: Any, force: Any, path: str | Path) -> Path:
    """003 on the UR5 crank (``dynamic_environment.crank_motion`` and ``crank_force``
    results): θ against θ_des under motion_control, e_D with its ZOH prediction, λ_A under
    force_control and the crank's own dynamics (21) against the measured θ."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    log, c = motion.log, motion.curves
    t = log["t"]
    ax = axes[0, 0]
    ax.plot(t, log["s"][:, 0], lw=1.5, label="θ (plant)")
    ax.plot(t, c["theta_des"], "k--", lw=1, label="θ_des (quintic, 1.5 rad in 2 s)")
    ax.plot(t, log["s"][:, 1], lw=1.2, label="ψ (handle turn), ψ_des = 0")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("crank angle θ, handle angle ψ [rad]")
    ax.set_title(f"{_PAPER_003}: motion_control turns the crank", fontsize=10)
    ax.legend(loc="center right")
    ax = axes[0, 1]
    ax.semilogy(t, np.abs(c["e_D"]) + 1e-12, lw=1.5, label="|e_D| = |θ_des − θ| (plant)")
    ax.semilogy(t, np.abs(c["e_D_pred"]) + 1e-12, "k--", lw=1,
                label="predicted: ZOH of ë + K_VD ė + K_PD e = 0 (with θ_des's remainder)")
    ax.semilogy(t, np.abs(c["e_K"]) + 1e-12, lw=1.2, label="|e_K| = |ψ_des − ψ|")
    ax.semilogy(t, np.abs(c["e_K_pred"]) + 1e-12, ":", color="gray", lw=1.5,
                label="predicted e_K (ZOH)")
    ax.set_ylim(1e-8, 0.1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [rad]")
    ax.set_title(f"{_PAPER_003}: motion_control, e_D, e_K decay (K_P = 100, K_V = 20)",
                 fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    log, c = force.log, force.curves
    t = log["t"]
    ax = axes[1, 0]
    ax.plot(t, log["ref_lambda_A_des"][:, 0], "k--", lw=1, label="λ_A,des")
    ax.plot(t, c["lambda_A_ref"], lw=1.5, label="λ_A,ref (25), late sensor")
    ax.plot(t, log["lambda"][:, 0], ":", lw=2, label="λ_A on the plant (tick start)")
    ax.set_ylim(-0.02, 0.4)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("active torque on the crank λ_A [N m]")
    ax.set_title(f"{_PAPER_003}: force_control drives the crank (K_FA = 0.5)", fontsize=10)
    ax.legend(loc="upper right", ncol=2, fontsize=8)
    ax = axes[1, 1]
    theta = log["s"][:, 0]
    ax.plot(t, theta, lw=1.5, label="θ (plant)")
    ax.plot(t, c["theta_own"], "k--", lw=1, label="own dynamics I_c θ̈ + b_c θ̇ = λ_A,ref")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("crank angle θ [rad]")
    ax.set_title(f"{_PAPER_003}: force_control, the environment left in (21)", fontsize=10)
    twin = ax.twinx()
    twin.plot(t, 1e3 * (theta - c["theta_own"]), color="tab:red", lw=1,
              label="θ − own (λ_A,ref held) [mrad]")
    twin.plot(t, 1e3 * (theta - c["theta_drift"]), color="tab:green", lw=1,
              label="θ − own (with the hold's drift) [mrad]")
    twin.set_ylabel("difference [mrad]")
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="center right", fontsize=8)
    return save_figure(fig, path)


def _force_error_panel(ax: Any, late: Any, same: Any, ticks: int, unit: str,
                       sampled: Any = None) -> None:
    """|e_λ| per tick with the late and the same-tick sensor (and the one sampled at the tick
    under the previous torque), and the late prediction."""
    runs = [("late sensor", late), ("same-tick sensor", same)]
    if sampled is not None:
        runs.append(("sampled at the tick, previous torque", sampled))
    for label, res in runs:
        e = np.abs(res.curves["e_F"][:ticks]) + 1e-15
        ax.semilogy(np.arange(e.size), e, "o-", ms=3, lw=1, label=f"|e_λ| measured, {label}")
    pred = np.abs(late.curves["e_F_pred"][:ticks])
    ax.semilogy(np.arange(pred.size), pred + 1e-15, "k--", lw=1,
                label="predicted, late: e[k] = −K_F e[k−1] (K_F = 0.5)")
    ax.axhline(1e-9, color="gray", ls=":", lw=1,
               label="predicted, same tick: (1 + K_F) e = 0 (rounding)")
    ax.set_xlabel("tick k (1 ms)")
    ax.set_ylabel(f"force error |λ_des − λ| [{unit}]")
    ax.set_ylim(1e-16, 1e7)  # room above the data for the legend
    ax.legend(loc="upper right", fontsize=8)


def _first_ticks(ax: Any, t: np.ndarray, value: np.ndarray, desired: np.ndarray,
                 ticks: int = 25) -> None:
    """An inset with the first ``ticks`` ticks (the force error's decay) as points."""
    inset = ax.inset_axes([0.45, 0.35, 0.5, 0.4])
    inset.plot(1e3 * t[:ticks], value[:ticks], "o-", ms=2.5, lw=0.8)
    inset.plot(1e3 * t[:ticks], desired[:ticks], "k--", lw=0.8)
    inset.set_xlabel("t [ms]", fontsize=7)
    inset.tick_params(labelsize=7)


def plot_plate_003(late: Any, same: Any, path: str | Path, sampled: Any = None) -> Path:
    """003 on the spring plate (``dynamic_environment.plate_press``): the pressing force
    against the desired, the force error per tick (late and same-tick sensor) with the
    derived decay, the path in x-y and the plate's travel against its own dynamics."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    log, c = late.log, late.curves
    t = log["t"]
    ax = axes[0, 0]
    ax.plot(t, log["lambda"][:, 0], lw=1.5, label="λ_A on the plant (pressing force)")
    ax.plot(t, log["ref_lambda_A_des"][:, 0], "k--", lw=1, label="λ_A,des = 10 N")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("pressing force λ_A [N]")
    ax.set_ylim(0, 14)
    ax.set_title(f"{_PAPER_003}: force_control presses the spring plate", fontsize=10)
    _first_ticks(ax, t, log["lambda"][:, 0], log["ref_lambda_A_des"][:, 0])
    ax.legend(loc="lower right")
    ax = axes[0, 1]
    _force_error_panel(ax, late, same, 40, "N", sampled)
    ax.set_title(f"{_PAPER_003}: force_control, force error (start 6 N)", fontsize=10)
    ax = axes[1, 0]
    ax.plot(1e3 * c["s_K_des"][:, 0], 1e3 * c["s_K_des"][:, 1], "k--", lw=1,
            label="desired: 5 cm line at 2 cm/s")
    ax.plot(1e3 * log["s"][:, 1], 1e3 * log["s"][:, 2], lw=1.5, label="tool on the plate")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{_PAPER_003}: force_control, path in x-y (s_K, (24))", fontsize=10)
    ax.legend(loc="lower right")
    ax = axes[1, 1]
    w = log["s"][:, 0]
    ax.plot(t, 1e3 * w, lw=1.5, label="plate travel w (plant)")
    ax.plot(t, 1e3 * c["w_own"], "k--", lw=1,
            label="own dynamics m_p ẅ + b_p ẇ + k_p w = λ_A,ref")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plate travel w [mm]")
    ax.set_title(f"{_PAPER_003}: force_control, the environment left in (21)", fontsize=10)
    twin = ax.twinx()
    twin.plot(t, 1e6 * (w - c["w_own"]), color="tab:red", lw=1,
              label="w − own (λ_A,ref held) [µm]")
    twin.plot(t, 1e6 * (w - c["w_drift"]), color="tab:green", lw=1,
              label="w − own (with the hold's drift) [µm]")
    twin.set_ylabel("difference [µm]")
    lines, more = ax.get_legend_handles_labels(), twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="center right", fontsize=8)
    return save_figure(fig, path)


def plot_plane_003(late: Any, same: Any, equality: np.ndarray, path: str | Path) -> Path:
    """003 with d = 0 (``dynamic_environment.plane_press``): the normal force against the
    desired, its error per tick, e_K with its ZOH prediction and |τ_003 − τ_000| / |τ|
    (paper 000's decoupled_control on the same states) per tick."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    log, c = late.log, late.curves
    t = log["t"]
    ax = axes[0, 0]
    ax.plot(t, log["lambda"][:, 0], lw=1.5, label="λ_R[0] on the plant (normal force)")
    ax.plot(t, log["ref_lambda_R_des"][:, 0], "k--", lw=1, label="λ_R,des[0] = −10 N (down)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("normal force λ_R[0] [N] (+z up, robot on plane)")
    ax.set_title(f"{_PAPER_003}: force_control (d = 0) presses the rigid plane",
                 fontsize=10)
    _first_ticks(ax, t, log["lambda"][:, 0], log["ref_lambda_R_des"][:, 0])
    ax.legend(loc="upper right")
    ax = axes[0, 1]
    _force_error_panel(ax, late, same, 40, "N")
    ax.set_title(f"{_PAPER_003}: force_control, normal force error (start −6 N)",
                 fontsize=10)
    ax = axes[1, 0]
    j = int(late.figures["e_K_index"])
    ax.semilogy(t, np.abs(c["e_K"][:, j]) + 1e-12, lw=1.5, label="|e_K| (yaw) measured")
    ax.semilogy(t, np.abs(c["e_K_pred"]) + 1e-12, "k--", lw=1,
                label="predicted: ZOH of ë + K_V ė + K_P e = 0")
    ax.set_ylim(1e-8, 0.1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("yaw error [rad]")
    ax.set_title(f"{_PAPER_003}: force_control, s_K error decay (24)", fontsize=10)
    ax.legend(loc="upper right")
    ax = axes[1, 1]
    ax.semilogy(np.arange(equality.size), equality + 1e-18, "o", ms=3)
    ax.set_xlabel("sampled tick")
    ax.set_ylabel("|τ_003 − τ_000| / |τ_003|")
    ax.set_title(f"{_PAPER_003} force_control vs 000 decoupled_control, same states",
                 fontsize=10)
    return save_figure(fig, path)


_PAPER_002 = "paper 002 (Siciliano)"


def _normal_position(r: Any) -> np.ndarray:
    """n^T (x - x0) (mm): the tool's depth into the plane."""
    return 1e3 * r.penetration


def plot_tracking_002(runs: dict[str, Any], path: str | Path) -> Path:
    """Sec. 4: the force along n, the depth against (44), the in-plane error and the path in
    the plane's axes (t1, t2) for each run (``parallel.Run``, keyed by its label)."""
    from .parallel import F_D, in_plane_axes

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    for label, r in runs.items():
        axes[0, 0].plot(r.t, r.force_n, lw=1.2, label=label)
        axes[0, 1].semilogy(r.t, np.abs(r.normal_error()) + 1e-12, lw=1.2, label=label)
        axes[1, 0].semilogy(r.t, r.tangent_error() + 1e-12, lw=1.2, label=label)
    axes[0, 0].axhline(F_D, color="k", ls="--", lw=1, label="f_d = 10 N")
    axes[0, 0].set_ylabel("force on the plane along n, nᵀf [N]")
    axes[0, 0].set_title(f"{_PAPER_002}: force regulated while tracking (Sec. 4)", fontsize=10)
    axes[0, 1].set_ylabel("|nᵀ(x − x_e)|, x_e of (44) [m]")
    axes[0, 1].set_title(f"{_PAPER_002}: position along n settles at (44), not at x_d",
                         fontsize=10)
    axes[1, 0].set_ylabel("in-plane error |(I − nnᵀ)(x_d − x)| [m]")
    axes[1, 0].set_title(f"{_PAPER_002}: tracking the circle in the plane", fontsize=10)
    for ax in (axes[0, 0], axes[0, 1], axes[1, 0]):
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="best")
    ax = axes[1, 1]
    first = next(iter(runs.values()))
    t1, t2 = in_plane_axes(first.plane.n)
    d = first.x_d - first.plane.x0
    ax.plot(1e3 * d @ t1, 1e3 * d @ t2, "k--", lw=1.5, label="x_d (3 cm circle, 2 s)")
    for label, r in runs.items():
        p = r.x - r.plane.x0
        ax.plot(1e3 * p @ t1, 1e3 * p @ t2, lw=1, label=label)
    ax.set_xlabel("t1 component of x − x0 [mm]")
    ax.set_ylabel("t2 component of x − x0 [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{_PAPER_002}: path in the plane (t1, t2 of (15))", fontsize=10)
    ax.legend(fontsize=7, loc="center")
    return save_figure(fig, path)


def plot_regulation_002(runs: dict[str, Any], normals: dict[str, Any],
                        lyapunov: dict[str, tuple[np.ndarray, np.ndarray]],
                        path: str | Path) -> Path:
    """Sec. 5: |Δf_n| and the depth against (44) per stiffness, the same gains on several
    normals, and V, W, V′ along the runs (each over its start value)."""
    from .parallel import F_D

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    for label, r in runs.items():
        axes[0, 0].semilogy(r.t, np.abs(r.delta_f_n) + 1e-12, lw=1.2, label=label)
        line, = axes[0, 1].plot(r.t, _normal_position(r), lw=1.2, label=label)
        axes[0, 1].axhline(1e3 * F_D / r.plane.stiffness, color=line.get_color(), ls=":",
                           lw=1)
    axes[0, 0].set_ylabel("|Δf_n| = |f_d − nᵀf| [N]")
    axes[0, 0].set_title(f"{_PAPER_002}: force error, PID (48) to a point 2 cm behind the "
                         "plane", fontsize=10)
    axes[0, 1].set_ylabel("depth nᵀ(x − x0) [mm] (dotted: (44), k⁻¹ f_d)")
    axes[0, 1].set_ylim(-0.5, 25)
    axes[0, 1].set_title(f"{_PAPER_002}: force dominance, x_d is 20 mm deep", fontsize=10)
    for label, r in normals.items():
        axes[1, 0].semilogy(r.t, np.abs(r.delta_f_n) + 1e-12, lw=1.2, label=f"n: {label}")
    axes[1, 0].set_ylabel("|Δf_n| [N]")
    axes[1, 0].set_title(f"{_PAPER_002}: the same gains for several normals n (k = 1e4 N/m)",
                         fontsize=10)
    for label, (t, values) in lyapunov.items():
        axes[1, 1].semilogy(t, values / values[0], lw=1.2, label=label)
    axes[1, 1].set_ylabel("Lyapunov function / its value at t = 0")
    axes[1, 1].set_title(f"{_PAPER_002}: V (58), W (60), V′ (79) along the runs", fontsize=10)
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="best")
    return save_figure(fig, path)


def plot_gain_regions_002(panels: list[dict[str, Any]], path: str | Path) -> Path:
    """One slice per scheme: the derived stable region (shaded) with its boundary, the
    module's gains (star) and the simulated runs (green circle: converged, red cross:
    diverged). A panel: title, xlabel, ylabel, boundary (x, y), stable (x, y -> bool mask
    over a grid), extent, runs [(x, y, stable)], nominal (x, y)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    for ax, panel in zip(axes.flat, panels, strict=True):
        (x0, x1), (y0, y1) = panel["extent"]
        X, Y = np.meshgrid(np.linspace(x0, x1, 200), np.linspace(y0, y1, 200))
        ax.contourf(X, Y, panel["stable"](X, Y).astype(float), levels=[0.5, 1.5],
                    colors=["#cfe8cf"])
        bx, by = panel["boundary"]
        ax.plot(bx, by, "k-", lw=1.5, label=panel.get("boundary_label", "stability boundary"))
        for i, (x, y, stable) in enumerate(panel["runs"]):
            ax.plot(x, y, "o" if stable else "x", color="tab:green" if stable else "tab:red",
                    ms=9, mew=2, label=("simulated: converged" if stable else
                                        "simulated: diverged") if i < 2 else None)
        ax.plot(*panel["nominal"], "*", color="tab:blue", ms=12, label="scenario gains")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_xlabel(panel["xlabel"])
        ax.set_ylabel(panel["ylabel"])
        ax.set_title(f"{_PAPER_002}:\n{panel['title']}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    return save_figure(fig, path)


def plot_adaptive_002(pid: Any, adaptive: Any, x64: np.ndarray, x44: np.ndarray,
                      passivity: Any, passivity_adaptive: Any, mass: float,
                      path: str | Path, mass_pid: np.ndarray, mass_passivity: np.ndarray
                      ) -> Path:
    """The unknown 0.5 kg payload: PID reaching (64) and the adaptive gravity law (66)
    reaching (44), the tracking error with and without (41), and the mass estimates."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    ax.semilogy(pid.t, np.linalg.norm(pid.x - x64, axis=1), lw=1.2,
                label="PID (48): |x − x̂_e|, x̂_e of (64)")
    ax.semilogy(pid.t, np.linalg.norm(pid.x - x44, axis=1), lw=1.2,
                label="PID (48): |x − x_e|, x_e of (44)")
    ax.semilogy(adaptive.t, np.linalg.norm(adaptive.x - x44, axis=1), lw=1.2,
                label="adaptive gravity (66): |x − x_e| (44)")
    ax.set_ylabel("distance to the equilibrium [m]")
    ax.set_title(f"{_PAPER_002}: imperfect gravity (62)-(65) and adaptation (66)", fontsize=10)
    ax = axes[0, 1]
    ax.plot(adaptive.t, mass_pid, lw=1.2, label="θ̂_m of (66) (PID)")
    ax.plot(passivity_adaptive.t, mass_passivity, lw=1.2,
            label="π̂_m of (41) (passivity, circle)")
    ax.axhline(mass, color="k", ls="--", lw=1, label=f"true mass of the tool body {mass:.3f} kg")
    ax.set_ylabel("mass estimate of the tool body [kg]")
    ax.set_title(f"{_PAPER_002}: mass estimates with 0.5 kg unknown", fontsize=10)
    ax = axes[1, 0]
    ax.semilogy(passivity.t, passivity.tangent_error() + 1e-12, lw=1.2,
                label="passivity (28), model without the payload")
    ax.semilogy(passivity_adaptive.t, passivity_adaptive.tangent_error() + 1e-12, lw=1.2,
                label="passivity + adaptive law (41)")
    ax.set_ylabel("in-plane error |(I − nnᵀ)(x_d − x)| [m]")
    ax.set_title(f"{_PAPER_002}: circle tracking with the unknown payload", fontsize=10)
    ax = axes[1, 1]
    for label, r in (("passivity (28)", passivity), ("passivity + (41)", passivity_adaptive),
                     ("PID (48)", pid), ("adaptive gravity (66)", adaptive)):
        ax.semilogy(r.t, np.abs(r.delta_f_n) + 1e-12, lw=1.2, label=label)
    ax.set_ylabel("|Δf_n| [N]")
    ax.set_title(f"{_PAPER_002}: force error with the unknown payload", fontsize=10)
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="best")
    return save_figure(fig, path)


def plot_contact_loss_002(runs: dict[str, Any], path: str | Path) -> Path:
    """x_d 5 cm in front of the plane: depth and force per law."""
    from .parallel import F_D

    plt = pyplot()
    fig, (ax_p, ax_f) = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    for label, r in runs.items():
        ax_p.plot(r.t, _normal_position(r), lw=1.2, label=label)
        ax_f.plot(r.t, r.force_n, lw=1.2, label=label)
    ax_p.axhline(0.0, color="k", lw=0.8)
    ax_p.set_ylabel("depth nᵀ(x − x0) [mm] (< 0: contact lost)")
    ax_p.set_title(f"{_PAPER_002}: x_d 50 mm in front of the plane (k = 1e4 N/m)", fontsize=10)
    ax_f.axhline(F_D, color="k", ls="--", lw=1, label="f_d = 10 N")
    ax_f.set_ylabel("force on the plane along n [N]")
    ax_f.set_xlabel("t [s]")
    ax_f.set_title(f"{_PAPER_002}: the integral of Δf brings the contact back", fontsize=10)
    ax_p.legend(fontsize=8, loc="lower right")
    ax_f.legend(fontsize=8, loc="upper right")
    return save_figure(fig, path)
