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
