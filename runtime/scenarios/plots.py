"""Figures of the scenarios (matplotlib, Agg backend). Every figure's suptitle names the paper
(authors, year; docs/references.md) and the claim it shows; every axis is labelled with its
unit in brackets; lines are labelled per component, with the prediction of each component,
targets and phase marks (touchdown, a withdrawn face, a contact loss) drawn and labelled.
tests/test_demo.py checks these on the Figure objects of ``make demo``."""

from __future__ import annotations

import textwrap
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .common import Log, second_order_decay
from .surfaces import Trajectory
from .tracking import TrackingDemo

# Authors and year of each paper (docs/references.md), as the figures cite them.
PAPERS = {
    "000": "Featherstone, Sonck Thiebaut & Khatib 1999",
    "001": "Cole 1989",
    "002": "Siciliano 1996",
    "003": "De Luca & Manes 1991",
    "004": "Featherstone 2003",
}

_RECORDS: list[dict[Path, Any]] = []


def paper(key: str) -> str:
    """'paper 000 (Featherstone, Sonck Thiebaut & Khatib 1999)': how a figure cites a paper."""
    return f"paper {key} ({PAPERS[key]})"


def suptitle(fig: Any, key: str | None, claim: str) -> None:
    """The figure's title: the paper ``key`` (None: no paper, the foundation) and the claim."""
    source = paper(key) if key is not None else "no paper (the foundation)"
    fig.suptitle(textwrap.fill(f"{source}: {claim}", width=int(11 * fig.get_figwidth())),
                 fontsize=11)


@contextmanager
def recorded_figures() -> Iterator[dict[Path, Any]]:
    """Inside the block every figure ``save_figure`` writes is also kept in the yielded dict,
    keyed by its path (closed, its artists still readable), for inspection."""
    record: dict[Path, Any] = {}
    _RECORDS.append(record)
    try:
        yield record
    finally:
        _RECORDS.remove(record)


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
    for record in _RECORDS:
        record[path] = fig
    return path


def _mark(axes: Sequence[Any], t: float, label: str, color: str = "tab:red") -> None:
    """A vertical phase mark at ``t`` (s) on each of ``axes``, labelled in the legend."""
    for ax in axes:
        ax.axvline(t, color=color, ls=":", lw=1.5, label=label)


def plot_tracking(demo: TrackingDemo, path: str | Path, title: str,
                  joint_names: Sequence[str] | None = None) -> Path:
    """Tracking error per joint against the predicted decay (the same for every joint: each
    starts 0.1 rad off at the reference's velocity), and the torques, one labelled line per
    joint. ``title``: the robot and what runs."""
    plt = pyplot()
    res = demo.result
    names = list(joint_names) if joint_names is not None else [
        f"joint {i + 1}" for i in range(demo.error.shape[1])]
    fig, (ax_e, ax_t) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    e0 = np.abs(demo.error[0])
    for j, name in enumerate(names):
        ax_e.semilogy(res.t, np.abs(demo.error[:, j]) + 1e-16, lw=1, label=name)
        ax_t.plot(res.t, res.tau[:, j], lw=1, label=name)
    ax_e.semilogy(res.t, demo.predicted * e0.max(), "k--", lw=2,
                  label=f"predicted e0 (1 + ωt)e^(−ωt), ω = {demo.omega:g} rad/s")
    ax_e.set_ylabel("|q_d − q| per joint [rad]")
    ax_e.set_ylim(1e-9, 1.0)
    ax_e.legend(loc="lower left", fontsize=7, ncol=2)
    ax_e.set_title("joint errors decay as the PD's double pole predicts, until the 1 kHz "
                   "hold's residual", fontsize=10)
    ax_t.set_ylabel("τ [N m]")
    ax_t.set_xlabel("t [s]")
    ax_t.set_title("joint torques from the generated inverse_dynamics", fontsize=10)
    ax_t.legend(loc="upper right", fontsize=7, ncol=4)
    suptitle(fig, None, f"{title}, k_p = ω², k_v = 2ω")
    return save_figure(fig, path, dpi=120)


def plot_rod(logs: dict[str, Log], path: str | Path, title: str,
             withdrawn: dict[str, float] | None = None) -> Path:
    """000's Fig. 1 rod, one column per run: the two contact forces α_1, α_2 against α_d, the
    pose error, the decoupling residuals of (24), (25) and the powers of Figs. 6-7.
    ``withdrawn``: run label -> the time (s) its second face is withdrawn, marked in every
    row with the time the reciprocity monitor drops the force commands."""
    plt = pyplot()
    withdrawn = withdrawn or {}
    fig, axes = plt.subplots(4, len(logs), figsize=(5.5 * len(logs), 12), sharex="col",
                             squeeze=False)
    for col, (label, log) in enumerate(logs.items()):
        t = log["t"]
        ax = axes[0, col]
        alpha, alpha_d = log["alpha"], log["alpha_d"]
        for i in range(alpha.shape[1]):
            ax.plot(t, alpha[:, i], lw=2, label=f"α_{i + 1} on face {i + 1} (plant)")
        for i in range(alpha.shape[1]):
            ax.plot(t, alpha_d[:, i], "k--", lw=1, zorder=3,
                    label="α_d,1, α_d,2 (targets)" if i == 0 else None)
        ax.set_ylabel("contact force α [N]")
        ax.set_title(f"{title}: {label}\ncontact forces against α_d (force loop of Fig. 5)",
                     fontsize=10)
        ax = axes[1, col]
        ax.semilogy(t, log["pose_error"] + 1e-12, label="position [m]")
        ax.semilogy(t, log["orientation_error"] + 1e-12, label="orientation [rad]")
        ax.set_ylabel("tracking error [m], [rad]")
        ax.set_title("pose tracking error (PD through Ω_m(B))", fontsize=9)
        ax = axes[2, col]
        ax.semilogy(t, log["motion_residual"] + 1e-17, label="|θ̇' − Ω_m θ̇'_u| / |.|  (24)")
        ax.semilogy(t, log["force_residual"] + 1e-17, label="|f_c − Ω_f f_c_u| / |.|  (25)")
        ax.set_ylabel("relative decoupling residual [-]")
        ax.set_title("decoupling: (24) for motion, (25) for force", fontsize=9)
        ax = axes[3, col]
        ax.plot(t, log["power"], lw=1, label="raw θᵀ f_meas")
        ax.plot(t, log["power_projected"], lw=1.5,
                label="projected θᵀ Ω_f(Λ_0o) f_meas (0 in contact)")
        ax.set_ylabel("reciprocity power [W]")
        ax.set_title("reciprocity monitor (Figs. 6–7)", fontsize=9)
        ax.set_xlabel("t [s]")
        if label in withdrawn:
            lost = log["contact_lost"].astype(bool)
            for ax in axes[:, col]:
                ax.axvspan(withdrawn[label], t[-1], color="0.88", zorder=0,
                           label=f"face 2 withdrawn (t ≥ {withdrawn[label]:g} s): (24), (25) "
                                 "hold in contact only")
            if lost.any():
                _mark(axes[:, col], float(t[np.argmax(lost)]),
                      f"monitor trips at {t[np.argmax(lost)]:.3f} s: force commands dropped",
                      color="tab:purple")
        for ax in axes[:, col]:
            ax.legend(loc="best", fontsize=7)
    suptitle(fig, "000", "Ω_m(B), Ω_f(A) decouple the rod's force and motion control "
             "((24), (25) to round-off); the projected power of Figs. 6–7 is 0 until a "
             "contact breaks")
    return save_figure(fig, path)


def plot_push(logs: dict[str, Log], path: str | Path, title: str,
              target: float = 15.0) -> Path:
    """004: contact force against its target, plate motion and the motion channel on plates of
    different dynamics (the controller knows none of them)."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 12.5), sharex=True)
    for label, log in logs.items():
        t = log["t"]
        axes[0].plot(t, log["alpha"], lw=1.2, label=label)
        axes[1].plot(t, 1e3 * log["s"], lw=1.2, label=label)
        axes[2].semilogy(t, log["motion_channel_error"] + 1e-12, lw=1.2, label=label)
        line, = axes[3].semilogy(t, log["motion_residual"] + 1e-17, lw=1,
                                 label=f"{label}: |a1ʳ − u_m| / |.| (14)")
        axes[3].semilogy(t, log["force_residual"] + 1e-17, ":", color=line.get_color(), lw=1.5,
                         label=f"{label}: |f2ᶜ + (Φ22ʳ)⁻¹a2ʳ − u_f| / |.| (15)")
    axes[0].axhline(target, color="k", ls="--", lw=1, label=f"target u_f = {target:g} N")
    axes[0].set_ylabel("contact force α [N]")
    axes[0].set_title("contact force: integral action on u_f of (15)", fontsize=10)
    axes[1].set_ylabel("plate displacement s [mm]")
    axes[1].set_title("the plates move differently (unknown to the controller)", fontsize=10)
    axes[2].set_ylabel("motion-channel error |Π e| [m, rad]")
    axes[2].set_title("the PD on the motion channel (S1 coordinates, the last sample's S2 a2 "
                      "fed forward): the plate acts through one sample's change of it",
                      fontsize=10)
    axes[3].set_ylabel("relative residual [-]")
    axes[3].set_ylim(1e-18, 1e-8)  # room above the round-off for the legend
    axes[3].set_title("(14) and (15) hold at every sample on both plates (round-off)",
                      fontsize=10)
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8)
    suptitle(fig, "004", f"{title}: motion and force subsystems independent of the "
             "environment ((14), (15))")
    return save_figure(fig, path)


def plot_cole(logs: dict[str, tuple[Log, float, float, float]], path: str | Path,
              components: dict[str, tuple[Sequence[str], Sequence[str]]]) -> Path:
    """001's examples, one column each: every component of the position error on the surface
    with its predicted decay (19) and every component of the force error with (23).
    ``components``: example label -> (names of u's components with units, of λ's)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, len(logs), figsize=(5.5 * len(logs), 8), squeeze=False)
    for col, (label, (log, k_p, k_v, k_f)) in enumerate(logs.items()):
        t, e_r, e_f = log["t"], log["e_r"], log["e_f"]
        u_names, lambda_names = components[label]
        ax = axes[0, col]
        for k, name in enumerate(u_names):
            ax.plot(t, e_r[:, k], lw=2.5, alpha=0.6, label=f"e_r: {name}")
            ax.plot(t, second_order_decay(t, e_r[0, k], log["e_rd"][0][k], k_p, k_v), "k--",
                    lw=1, label="predicted (19), each component" if k == 0 else None)
        ax.set_title(f"{label}: Theorem 1, e'' + {k_v:g}e' + {k_p:g}e = 0 (19)", fontsize=10)
        ax.set_ylabel(f"e_r = u_d − u [{_units(u_names)}]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best", fontsize=7)
        ax = axes[1, col]
        for j, name in enumerate(lambda_names):
            ax.plot(t, e_f[:, j], lw=2.5, alpha=0.6, label=f"e_f: {name}")
            ax.plot(t[1:], e_f[1, j] * np.exp(-k_f * (t[1:] - t[1])), "k--", lw=1,
                    label=f"predicted e_f(dt) e^(−{k_f:g}(t − dt)), each component"
                    if j == 0 else None)
        ax.set_title(f"{label}: Theorem 2, e_f + {k_f:g} ∫e_f = 0 (23)", fontsize=10)
        ax.set_ylabel(f"e_f = λ_d − λ [{_units(lambda_names)}]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best", fontsize=7)
    suptitle(fig, "001", "Theorem 3's law (24) on the surface plant: position and force "
             "errors decay as predicted, component by component")
    return save_figure(fig, path)


def _units(names: Sequence[str]) -> str:
    """The units of components named 'x [m]', ... : one unit, or 'm, rad' if they differ."""
    units = list(dict.fromkeys(n.split("[")[-1].rstrip("]") for n in names))
    return ", ".join(units) + (" per component" if len(units) > 1 else "")


def plot_hand(log: Log, trajectory: Trajectory, path: str | Path, k_p: float, k_v: float,
              margin: float = 0.2,
              components: Sequence[str] = ("x [m]", "y [m]", "roll [rad]", "pitch [rad]",
                                           "yaw [rad]")) -> Path:
    """001 Theorem 4: the pen tip's path on the plane against the figure 8, every error
    component with its predicted decay (19), the contact force and squeeze against λ_d and the
    friction margin of each finger against its target ``margin`` (N)."""
    plt = pyplot()
    t = log["t"]
    u, desired = log["u_true"], np.array([trajectory(tk)[0] for tk in t])
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0, 0]
    ax.plot(1e3 * desired[:, 0], 1e3 * desired[:, 1], "k--", lw=1, label="u_d (figure 8)")
    ax.plot(1e3 * u[:, 0], 1e3 * u[:, 1], lw=1.2, label="pen tip (plant)")
    ax.plot(1e3 * u[0, 0], 1e3 * u[0, 1], "o", color="tab:blue", label="pen tip at t = 0")
    ax.plot(1e3 * desired[0, 0], 1e3 * desired[0, 1], "ko", ms=4, label="u_d at t = 0")
    ax.set_xlabel("x on the plane [mm]")
    ax.set_ylabel("y on the plane [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("the pen tip's path on the tilted plane", fontsize=10)
    ax = axes[0, 1]
    e_r, e_rd = log["e_r"], log["e_rd"]
    for k, name in enumerate(components):
        line, = ax.semilogy(t, np.abs(e_r[:, k]) + 1e-12, lw=1.2, label=f"|e_r|: {name}")
        ax.semilogy(t, np.abs(second_order_decay(t, e_r[0, k], e_rd[0, k], k_p, k_v)) + 1e-12,
                    "--", color=line.get_color(), lw=1,
                    label=f"dashed, same colour: predicted e'' + {k_v:g}e' + {k_p:g}e = 0"
                    if k == 0 else None)
    ax.set_ylim(1e-9, 0.2)
    ax.set_ylabel("|e_r| = |u_d − u| [m, rad per component]")
    ax.set_xlabel("t [s]")
    ax.set_title("object pose errors (the figure 8's own error floor after 1 s)", fontsize=10)
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax = axes[1, 0]
    ax.plot(t, log["lam"], lw=1.2, label="λ: pen tip on the plane (plant)")
    ax.plot(t, log["lambda_d"], "k--", lw=1, label="λ_d (target)")
    ax.plot(t, log["squeeze"], lw=1.2, label="internal squeeze s (null space of G)")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("t [s]")
    ax.set_title("contact force λ → λ_d; the squeeze keeps the grasp", fontsize=10)
    ax.legend(loc="center right", fontsize=8)
    ax = axes[1, 1]
    margins = log["margins"]
    ax.axhline(margin, color="k", ls="--", lw=1, label=f"target margin {margin:g} N")
    late = t > t[-1] / 2
    for i in range(margins.shape[1]):
        held = np.abs(margins[late, i] - margin).max() < 1e-3
        ax.plot(t, margins[:, i], lw=2 if held else 1.2,
                label=f"finger {i + 1}" + (" (held at the target)" if held else ""))
    ax.set_ylabel("friction margin μ f_n − |f_t| [N]")
    ax.set_xlabel("t [s]")
    ax.set_title("no finger slips: every margin stays at or above the target", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    suptitle(fig, "001", "Theorem 4: a three-fingered hand writes a figure 8 with a pen "
             "pressed on a plane")
    return save_figure(fig, path)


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
    ax.set_title("motion_control turns the crank", fontsize=10)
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
    ax.set_title("motion_control, e_D, e_K decay (K_P = 100, K_V = 20)",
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
    ax.set_title("force_control drives the crank (K_FA = 0.5)", fontsize=10)
    ax.legend(loc="upper right", ncol=2, fontsize=8)
    ax = axes[1, 1]
    theta = log["s"][:, 0]
    ax.plot(t, theta, lw=1.5, label="θ (plant)")
    ax.plot(t, c["theta_own"], "k--", lw=1, label="own dynamics I_c θ̈ + b_c θ̇ = λ_A,ref")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("crank angle θ [rad]")
    ax.set_title("force_control, the environment left in (21)", fontsize=10)
    twin = ax.twinx()
    twin.plot(t, 1e3 * (theta - c["theta_own"]), color="tab:red", lw=1,
              label="θ − own (λ_A,ref held) [mrad]")
    twin.plot(t, 1e3 * (theta - c["theta_drift"]), color="tab:green", lw=1,
              label="θ − own (with the hold's drift) [mrad]")
    twin.set_ylabel("difference [mrad]")
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="center right", fontsize=8)
    suptitle(fig, "003", "the UR5 turns a crank with inertia: motion_control (22) tracks θ "
             "as predicted, force_control (20) leaves the crank its own dynamics (21)")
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
    ax.set_xlabel("tick k [1 ms each]")
    ax.set_ylabel(f"force error |λ_des − λ| [{unit}]")
    ax.set_ylim(1e-16, 1e7)  # room above the data for the legend
    ax.legend(loc="upper right", fontsize=8)


def _first_ticks(ax: Any, t: np.ndarray, value: np.ndarray, desired: np.ndarray, label: str,
                 ticks: int = 25) -> None:
    """An inset with the first ``ticks`` ticks (the force error's decay) as points; ``label``
    names the force (in N) on its y axis."""
    inset = ax.inset_axes([0.45, 0.35, 0.5, 0.4])
    inset.plot(1e3 * t[:ticks], value[:ticks], "o-", ms=2.5, lw=0.8)
    inset.plot(1e3 * t[:ticks], desired[:ticks], "k--", lw=0.8)
    inset.set_xlabel("t [ms]", fontsize=7)
    inset.set_ylabel(f"{label} [N]", fontsize=7)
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
    ax.set_title("force_control presses the spring plate", fontsize=10)
    _first_ticks(ax, t, log["lambda"][:, 0], log["ref_lambda_A_des"][:, 0], "λ_A")
    ax.legend(loc="lower right")
    ax = axes[0, 1]
    _force_error_panel(ax, late, same, 40, "N", sampled)
    ax.set_title("force_control, force error (start 6 N)", fontsize=10)
    ax = axes[1, 0]
    ax.plot(1e3 * c["s_K_des"][:, 0], 1e3 * c["s_K_des"][:, 1], "k--", lw=1,
            label="desired: 5 cm line at 2 cm/s")
    ax.plot(1e3 * log["s"][:, 1], 1e3 * log["s"][:, 2], lw=1.5, label="tool on the plate")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("force_control, path in x-y (s_K, (24))", fontsize=10)
    ax.legend(loc="lower right")
    ax = axes[1, 1]
    w = log["s"][:, 0]
    ax.plot(t, 1e3 * w, lw=1.5, label="plate travel w (plant)")
    ax.plot(t, 1e3 * c["w_own"], "k--", lw=1,
            label="own dynamics m_p ẅ + b_p ẇ + k_p w = λ_A,ref")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plate travel w [mm]")
    ax.set_title("force_control, the environment left in (21)", fontsize=10)
    twin = ax.twinx()
    twin.plot(t, 1e6 * (w - c["w_own"]), color="tab:red", lw=1,
              label="w − own (λ_A,ref held) [µm]")
    twin.plot(t, 1e6 * (w - c["w_drift"]), color="tab:green", lw=1,
              label="w − own (with the hold's drift) [µm]")
    twin.set_ylabel("difference [µm]")
    lines, more = ax.get_legend_handles_labels(), twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="center right", fontsize=8)
    suptitle(fig, "003", "the UR5 presses a spring plate: force_control (20) sets λ_A, the "
             "force error follows the derived sampled law, the plate moves by its own dynamics")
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
    ax.set_title("force_control (d = 0) presses the rigid plane",
                 fontsize=10)
    _first_ticks(ax, t, log["lambda"][:, 0], log["ref_lambda_R_des"][:, 0], "λ_R[0]")
    ax.legend(loc="upper right")
    ax = axes[0, 1]
    _force_error_panel(ax, late, same, 40, "N")
    ax.set_title("force_control, normal force error (start −6 N)",
                 fontsize=10)
    ax = axes[1, 0]
    j = int(late.figures["e_K_index"])
    ax.semilogy(t, np.abs(c["e_K"][:, j]) + 1e-12, lw=1.5, label="|e_K| (yaw) measured")
    ax.semilogy(t, np.abs(c["e_K_pred"]) + 1e-12, "k--", lw=1,
                label="predicted: ZOH of ë + K_V ė + K_P e = 0")
    ax.set_ylim(1e-8, 0.1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("yaw error [rad]")
    ax.set_title("force_control, s_K error decay (24)", fontsize=10)
    ax.legend(loc="upper right")
    ax = axes[1, 1]
    ax.semilogy(np.arange(equality.size), equality + 1e-18, "o", ms=3)
    ax.set_xlabel(f"sample [-] ({equality.size} ticks spread over the run)")
    ax.set_ylabel("|τ_003 − τ_000| / |τ_003| [-]")
    ax.set_title(f"force_control vs {paper('000')}'s decoupled_control, same states",
                 fontsize=9)
    suptitle(fig, "003", "the Panda presses a rigid plane (d = 0): force_control (20) is "
             "paper 000's decoupled control")
    return save_figure(fig, path)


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
    axes[0, 0].set_title("force regulated while tracking (Sec. 4)", fontsize=10)
    axes[0, 1].set_ylabel("|nᵀ(x − x_e)|, x_e of (44) [m]")
    axes[0, 1].set_title("position along n settles at (44), not at x_d",
                         fontsize=10)
    axes[1, 0].set_ylabel("in-plane error |(I − nnᵀ)(x_d − x)| [m]")
    axes[1, 0].set_title("tracking the circle in the plane", fontsize=10)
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
    ax.set_title("path in the plane (t1, t2 of (15))", fontsize=10)
    ax.legend(fontsize=7, loc="center")
    suptitle(fig, "002", "parallel force/position tracking (Sec. 4): the force is regulated to "
             "f_d while the position tracks a circle in the plane")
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
    axes[0, 0].set_title("force error, PID (48) to a point 2 cm behind the "
                         "plane", fontsize=10)
    axes[0, 1].set_ylabel("depth nᵀ(x − x0) [mm] (dotted: (44), k⁻¹ f_d)")
    axes[0, 1].set_ylim(-0.5, 25)
    axes[0, 1].set_title("force dominance, x_d is 20 mm deep", fontsize=10)
    for label, r in normals.items():
        axes[1, 0].semilogy(r.t, np.abs(r.delta_f_n) + 1e-12, lw=1.2, label=f"n: {label}")
    axes[1, 0].set_ylabel("|Δf_n| [N]")
    axes[1, 0].set_title("the same gains for several normals n (k = 1e4 N/m)",
                         fontsize=10)
    for label, (t, values) in lyapunov.items():
        axes[1, 1].semilogy(t, values / values[0], lw=1.2, label=label)
    axes[1, 1].set_ylabel("Lyapunov function / its value at t = 0 [-]")
    axes[1, 1].set_title("V (58), W (60), V′ (79) along the runs", fontsize=10)
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="best")
    suptitle(fig, "002", "PID regulation (Sec. 5): force dominance, the force error vanishes "
             "at the expense of a position error k⁻¹ f_d (44)")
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
        ax.set_title(f"{panel['title']}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    suptitle(fig, "002", "the derived stability regions of each law's gains, checked by "
             "simulations inside and outside them")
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
    ax.set_title("imperfect gravity (62)-(65) and adaptation (66)", fontsize=10)
    ax = axes[0, 1]
    ax.plot(adaptive.t, mass_pid, lw=1.2,
            label="θ̂_m of (66) (PID at rest: only ĝ(q) = g(q) is needed,\nthe other "
                  "bodies' θ̂ share the correction)")
    ax.plot(passivity_adaptive.t, mass_passivity, lw=1.2,
            label="π̂_m of (41) (passivity, circle)")
    ax.axhline(mass, color="k", ls="--", lw=1, label=f"true mass of the tool body {mass:.3f} kg")
    ax.set_ylabel("mass estimate of the tool body [kg]")
    ax.set_title("mass estimates with 0.5 kg unknown", fontsize=10)
    ax.legend(fontsize=7, loc="center right")
    ax = axes[1, 0]
    ax.semilogy(passivity.t, passivity.tangent_error() + 1e-12, lw=1.2,
                label="passivity (28), model without the payload")
    ax.semilogy(passivity_adaptive.t, passivity_adaptive.tangent_error() + 1e-12, lw=1.2,
                label="passivity + adaptive law (41)")
    ax.set_ylabel("in-plane error |(I − nnᵀ)(x_d − x)| [m]")
    ax.set_title("circle tracking with the unknown payload", fontsize=10)
    ax = axes[1, 1]
    for label, r in (("passivity (28)", passivity), ("passivity + (41)", passivity_adaptive),
                     ("PID (48)", pid), ("adaptive gravity (66)", adaptive)):
        ax.semilogy(r.t, np.abs(r.delta_f_n) + 1e-12, lw=1.2, label=label)
    ax.set_ylabel("|Δf_n| [N]")
    ax.set_title("force error with the unknown payload", fontsize=10)
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        if ax.get_legend() is None:
            ax.legend(fontsize=7, loc="best")
    suptitle(fig, "002", "an unknown 0.5 kg payload: imperfect gravity shifts the equilibrium "
             "(64), adaptation (66), (41) removes the shift")
    return save_figure(fig, path)


def plot_contact_loss_002(runs: dict[str, Any], path: str | Path) -> Path:
    """x_d 5 cm in front of the plane: depth and force per law, with the contact loss (the
    force first 0) and the touchdown (the force back above 0) of each law marked."""
    from .parallel import F_D

    plt = pyplot()
    fig, (ax_p, ax_f) = plt.subplots(2, 1, figsize=(11, 8.5), sharex=True)
    for k, (label, r) in enumerate(runs.items()):
        line, = ax_p.plot(r.t, _normal_position(r), lw=1.2, label=label)
        ax_f.plot(r.t, r.force_n, lw=1.2, label=label)
        touching = np.asarray(r.force_n) > 0.0
        lost = int(np.argmin(touching)) if not touching.all() else None
        if lost is None:
            continue
        back = lost + int(np.argmax(touching[lost:])) if touching[lost:].any() else None
        for ax in (ax_p, ax_f):
            ax.plot(r.t[lost], 0.0, "x", color=line.get_color(), ms=7, mew=2,
                    label="contact loss (force 0)" if k == 0 else None)
            if back is not None:
                ax.plot(r.t[back], 0.0, "v", color=line.get_color(), ms=8,
                        label="touchdown (force back)" if k == 0 else None)
    ax_p.axhline(0.0, color="k", lw=0.8)
    ax_p.set_ylabel("depth nᵀ(x − x0) [mm] (< 0: off the plane)")
    ax_p.set_title("x_d 50 mm in front of the plane (k = 1e4 N/m): every law leaves the "
                   "plane", fontsize=10)
    ax_f.axhline(F_D, color="k", ls="--", lw=1, label="f_d = 10 N")
    ax_f.set_ylabel("force on the plane along n [N]")
    ax_f.set_xlabel("t [s]")
    ax_f.set_title("the integral of Δf brings the contact back to f_d", fontsize=10)
    ax_p.legend(fontsize=8, loc="lower right")
    ax_f.legend(fontsize=8, loc="upper right")
    suptitle(fig, "002", "loss of contact: force dominance brings every law back to the "
             "plane, whatever x_d says")
    return save_figure(fig, path)
