"""``make demo``'s MuJoCo part (issue 14): every MuJoCo scene of the project, each generated
controller against the Khatib OSC and the Cartesian impedance baselines in the same scene,
run for a demo horizon and plotted as force, path error and tilt against time.

Scenes (``FAMILIES``, one figure each; columns = the family's scenes, rows = force, path,
tilt), and 000's table (``mujoco_contact.SCENES``, one ``plot_runs`` figure per row):

- panda_plane on the table (``mujoco_contact.slide``, the four controllers, ``TABLE_HORIZON``);
- 000's rod (``mujoco_rod.rod_real``: the slip and W = 1 filters, the paper's law);
- 004's push (``mujoco_scenes.push``); 001's sphere (with the virtual tie) and figure 8;
- 002's compliant plane, the circle under (17) and the set point under (48);
- 003's crank (``mujoco_scenes.crank``) and spring plate (``mujoco_scenes.spring_plate``);
- 001's hand pressing the pen on the plane (``mujoco_hand.hand``, per-fingertip baselines).

The horizons are shorter than the modules' own tables (docs/mujoco.md, docs/real-contact.md:
3 s, the full slide): each run stops once what its figure shows is visible (the tip within
0.1-0.5 s of the line, the sphere's drift, 002's depth at f_d / k, the crank's rise), so the
printed figures are those of the horizon, not the tables'. Each run prints one line: the
20 ms-mean force error and the path error (means after the settling time, as in the tables)
and the largest tilt.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .common import Log
from .mujoco_contact import WINDOW
from .mujoco_scenes import RAMP, SETTLE, SceneRun

TABLE_HORIZON = 2.0  # s: approach (0.5 s), ramp and hold (0.7 s), 0.8 s of the line
HORIZON = 1.5  # s: the force ramp, SETTLE, 1 s of motion (the scenes of mujoco_scenes)
CRANK_HORIZON = 2.0  # s: the quintic rise of 1.5 rad in 2 s


def _mean(f: np.ndarray) -> np.ndarray:
    """Causal WINDOW-tick means of each column of f (ticks x r)."""
    kernel = np.ones(WINDOW) / WINDOW
    return np.stack([np.convolve(c, kernel, mode="full")[:f.shape[0]] for c in f.T], axis=1)


@dataclass
class Rows:
    """What a family's figure plots per run: the force (ticks x r, N; target ticks x r), its
    axis label, and the path error (ticks, in ``path_unit``) with its label."""

    force: Callable[[Log], np.ndarray] = lambda log: log["f_n"]
    target: Callable[[Log], np.ndarray] = lambda log: log["f_d"]
    force_label: str = "normal force, 20 ms mean [N]"
    path: Callable[[Log], np.ndarray] = lambda log: 1e3 * log["path_error"]
    path_label: str = "path error across the normal [mm]"
    tilt: Callable[[Log], np.ndarray] = lambda log: np.degrees(log["orientation_error"])
    tilt_label: str = "orientation error [deg]"
    tilt_log: bool = True  # a log scale with the 1 degree line
    tilt_target: float | None = None  # a target line (tilt_label's unit), if any


def plot_scene_runs(runs: Sequence[SceneRun], path: str | Path, key: str, claim: str,
                    rows: Rows | None = None, marks: Sequence[tuple[float, str]] = (
                        (RAMP, "f_d ramped in until 0.2 s"),),
                    contacts: Sequence[str] = ()) -> Path:
    """One column per scene (first-seen order of ``runs``' scenes), each with its runs: the
    force's 20 ms means against the target (dotted black; with several contacts, one line
    style per contact, named by ``contacts``), the path error and the orientation error
    (degrees, log scale, the 1 degree line); the settling time before SETTLE (not in the
    printed figures) shaded, ``marks`` (time s, label) drawn; the suptitle cites paper
    ``key`` and states ``claim``."""
    from .plots import pyplot, save_figure, suptitle

    rows = rows or Rows()
    plt = pyplot()
    scenes = list(dict.fromkeys(r.scene for r in runs))
    fig, axes = plt.subplots(3, len(scenes), figsize=(5.2 * len(scenes) + 1.0, 10.5),
                             sharex="col", squeeze=False)
    styles = ("-", "--", ":", "-.")
    for col, scene in enumerate(scenes):
        ax_f, ax_p, ax_t = axes[:, col]
        here = [r for r in runs if r.scene == scene]
        for k, run in enumerate(here):
            log, colour = run.log, f"C{k}"
            t = log["t"]
            force = _mean(np.asarray(rows.force(log), dtype=float).reshape(t.size, -1))
            for i in range(force.shape[1]):
                ax_f.plot(t, force[:, i], styles[i % 4], color=colour, lw=1,
                          label=run.controller if i == 0 else None)
            ax_p.plot(t, rows.path(log), color=colour, lw=1, label=run.controller)
            tilt = rows.tilt(log)
            ax_t.plot(t, np.maximum(tilt, 1e-4) if rows.tilt_log else tilt, color=colour,
                      lw=1, label=run.controller)
        longest = max(here, key=lambda r: r.log["t"].size).log
        target = np.asarray(rows.target(longest), dtype=float).reshape(longest["t"].size, -1)
        for i in range(target.shape[1]):
            ax_f.plot(longest["t"], target[:, i], "k:", lw=1.2,
                      label="target" if i == 0 else None)
        for i, name in enumerate(contacts):  # the line style of each contact, in the legend
            ax_f.plot([], [], styles[i % 4], color="0.3", lw=1, label=f"{styles[i % 4]} {name}")
        for ax in axes[:, col]:
            ax.axvspan(0.0, SETTLE, color="0.92",
                       label=f"before {SETTLE:g} s: not in the figures" if ax is ax_f else None)
            for j, (t_mark, label) in enumerate(marks):
                ax.axvline(t_mark, color=f"C{6 + j}", ls="--", lw=0.8,
                           label=label if ax is ax_f else None)
        if rows.tilt_log:
            ax_t.set_yscale("log")
            ax_t.axhline(1.0, color="r", ls=":", lw=0.8, label="1 degree")
        if rows.tilt_target is not None:
            ax_t.axhline(rows.tilt_target, color="k", ls=":", lw=1.2, label="target")
        ax_f.set_title(f"{scene}: force against its target", fontsize=10)
        ax_p.set_title(f"{scene}: path error", fontsize=10)
        ax_t.set_title(f"{scene}: {rows.tilt_label.split(' [')[0]}", fontsize=10)
        ax_f.set_ylabel(rows.force_label)
        ax_p.set_ylabel(rows.path_label)
        ax_t.set_ylabel(rows.tilt_label)
        ax_t.set_xlabel("t [s]")
        for ax in (ax_f, ax_p, ax_t):  # a fixed place: "best" scans every line's points
            ax.legend(fontsize=7, ncol=2, loc="upper left", framealpha=0.7)
    suptitle(fig, key, claim)
    return save_figure(fig, path)


def _print(family: str, run: Any) -> None:
    """One line per run: 20 ms-mean force error and path error (means after the settling
    time; ``mujoco_contact.figures`` or ``mujoco_scenes.scene_figures``), the largest tilt."""
    f = run.figures
    tilt = f.get("tilt_max", f.get("orientation_error_max", float("nan")))
    true = (f" (true end forces {f['true_force_error_mean']:.3f} N)"
            if "true_force_error_mean" in f else "")
    print(f"mujoco {family}, {run.scene}, {run.controller}: 20 ms-mean force error "
          f"{f['force_error_mean']:.3f} N{true}, path error {1e3 * f['path_error_mean']:.2f} mm, "
          f"largest tilt {np.degrees(tilt):.2f} deg", flush=True)


# 000's table: the claim of each row's figure over TABLE_HORIZON (docs/real-contact.md).
TABLE_CLAIMS = {
    "mu=0": "frictionless, the paper's law and tick_000_real hold 10 N like the OSC; the "
            "impedance, without force feedback, misses it",
    "mu=0, +0.5 kg payload": "an unmodelled 0.5 kg payload: the force integrators hold 10 N, "
                             "the impedance misses by its weight",
    "mu=0.3": "with friction the paper's law tips past 1 degree within 0.1 s of the line, "
              "tick_000_real stays flat",
    "mu=0.3, stiff contact": "the paper's law tips, tick_000_real stays flat and touches "
                             "down without the OSC's and the impedance's spike",
    "mu=1 (MuJoCo's default)": "the paper's law tips within 0.1 s of the line, the OSC rides "
                               "the pad's edge, tick_000_real stays flat while the pad hops",
    "mu=1, stiff contact": "the paper's law tips, tick_000_real stays flat and touches down "
                           "without a spike while the pad hops",
    "mu=0.3, menagerie Panda parameters": "a model mismatch (the Menagerie Panda's armature "
                                          "and damping): tick_000_real stays flat, the "
                                          "paper's law tips",
}


def table_demo(root: Path, out: Path) -> list[Path]:
    """000's table (``mujoco_contact.SCENES``), every controller, TABLE_HORIZON s: one
    ``plot_runs`` figure per scene, ``mujoco_table_<k>_000.png``."""
    from ...derive.task import load_task
    from ..core import load
    from . import mujoco_contact as mc

    task = load_task(root / "tasks" / "panda_plane.toml")
    module = load(root / "generated" / "panda_plane")
    paths = []
    for k, (scene, table) in enumerate(mc.SCENES.items()):
        runs = [mc.slide(module, task, c, table, scene, TABLE_HORIZON,
                         plant_params=mc.SCENE_PLANT.get(scene)) for c in mc.CONTROLLERS]
        for run in runs:
            _print("panda_plane", run)
        paths.append(mc.plot_runs(runs, out / f"mujoco_table_{k}_000.png",
                                  f"panda_plane on a MuJoCo table ({scene}): "
                                  f"{TABLE_CLAIMS[scene]}"))
    return paths


def _family(name: str, run: Callable[..., SceneRun],
            scenes: Sequence[tuple[str, dict[str, Any]]],
            controllers: Sequence[str]) -> list[SceneRun]:
    """``run(controller=c, **keywords)`` for each (scene label, keywords) of ``scenes`` and
    every controller c, labelled with the scene and c (``mujoco_scenes._run`` calls 002's and
    003's laws "generated") and printed."""
    runs = []
    for scene, keywords in scenes:
        for c in controllers:
            out = run(controller=c, **keywords)
            out.scene, out.controller = scene, c
            _print(name, out)
            runs.append(out)
    return runs


def scenes_demo(root: Path, out: Path) -> list[Path]:
    """The other papers' scenes (module docstring), one figure per family."""
    from ...derive.task import load_task
    from ..core import load
    from . import mujoco_hand as mh
    from . import mujoco_rod as mr
    from . import mujoco_scenes as ms

    def loaded(name: str) -> tuple[Any, Any]:
        return load(root / "generated" / name), load_task(root / "tasks" / f"{name}.toml")

    paths = []
    mod, task = loaded("panda_rod")
    runs = _family("panda_rod", partial(mr.rod_real, mod, task, duration=HORIZON),
                   [(f"mu={mu:g}", {"mu": mu}) for mu in (0.0, 0.3, 1.0)], mr.CONTROLLERS)
    true_ends = Rows(force=lambda log: np.stack([log["alpha_true_0"], log["alpha_true_1"]], 1),
                     force_label="normal force at each end (MuJoCo), 20 ms mean [N]")
    paths.append(plot_scene_runs(
        runs, out / "mujoco_rod_000.png", "000",
        "the rod on two MuJoCo faces: frictionless, the paper's law holds alpha_d like the OSC "
        "and tick_000_real closer; with friction every controller's end forces chatter",
        true_ends, marks=((RAMP, "alpha_d ramped in until 0.2 s"),
                          (ms.MOVE, "the rod slides and turns from 0.5 s")),
        contacts=("end 1", "end 2")))
    mod, task = loaded("panda_push")
    runs = _family("panda_push", partial(ms.push, mod, task, duration=HORIZON),
                   [(scene, {"mu": mu, "stiff": stiff})
                    for scene, (mu, stiff) in ms.PUSH_SCENES.items()], ms.CONTROLLERS)
    paths.append(plot_scene_runs(
        runs, out / "mujoco_push_004.png", "004",
        "pushing on a MuJoCo plate on a spring the controller does not know: frictionless, "
        "(13) holds 15 N better than both baselines, the S1 command removes T1^T's path leak; "
        "with friction the fed-forward Phi^r (T2 u_f - f_meas) keeps the S1 path",
        marks=((RAMP, "f_d ramped in until 0.2 s"),)))
    mod, task = loaded("ur5_sphere")
    runs = _family("ur5_sphere", partial(ms.sphere, mod, task, duration=HORIZON),
                   [(f"mu={mu:g}", {"mu": mu}) for mu in (0.0, 0.3)], ms.SPHERE_CONTROLLERS)
    marks = ((RAMP, "f_d ramped in until 0.2 s"), (ms.MOVE, "u_d moves from 0.5 s"))
    paths.append(plot_scene_runs(
        runs, out / "mujoco_sphere_001.png", "001",
        "Example 2 on a MuJoCo sphere: no reaction holds the tie, cole_control's tip drifts "
        "off phi(u_d); the virtual tie keeps it on the path like the OSC, and with friction "
        "closer once the tie columns' measured wrench is fed forward", marks=marks))
    mod, task = loaded("ur5_figure8")
    runs = _family("ur5_figure8", partial(ms.figure8, mod, task, duration=HORIZON),
                   [(f"mu={mu:g}", {"mu": mu}) for mu in (0.0, 0.3)],
                   ("generated", "osc", "impedance"))
    paths.append(plot_scene_runs(
        runs, out / "mujoco_figure8_001.png", "001",
        "Example 3's figure 8 on a MuJoCo plane: frictionless, cole_control matches the OSC "
        "in force and path", marks=marks))
    from .parallel import F_D

    task = load_task(root / "tasks" / "ur5_parallel.toml")
    for reference, law, claim in (
            ("circle", "inverse_dynamics", "the inverse-dynamics law (17) tracks the circle "
             "and regulates 10 N on a plane whose normal and stiffness it does not know"),
            ("set_point", "pid", "the PID (48) regulates 10 N and the depth settles at "
             "f_d / k (44), not at x_d; with friction the integral gives up the position")):
        runs = _family(f"ur5_parallel ({reference})",
                       partial(ms.parallel_plane, task, reference=reference, duration=HORIZON),
                       [(scene, {"mu": mu, "stiff": stiff})
                        for scene, (mu, stiff) in ms.PARALLEL_SCENES.items()],
                       (law, "osc", "impedance"))
        depth = Rows(tilt=lambda log: 1e3 * log["normal"], tilt_log=False,
                     tilt_label="depth into the plane n^T(x - x0) [mm]",
                     tilt_target=1e3 * F_D / ms.PARALLEL_PLATE[1])
        paths.append(plot_scene_runs(
            runs, out / f"mujoco_parallel_{reference}_002.png", "002",
            f"the compliant plane on MuJoCo: {claim}", depth,
            marks=((ms.SETTLE, "figures from 0.5 s"),)))
    mod, task = loaded("ur5_crank")
    runs = _family("ur5_crank", partial(ms.crank, mod, task, duration=CRANK_HORIZON),
                   [("crank", {})], ms.CRANK_CONTROLLERS)
    crank_rows = Rows(
        force=lambda log: np.abs(log["f_n"]).max(axis=1),
        target=lambda log: np.zeros(log["t"].size),
        force_label="largest reaction |lambda_R|, 20 ms mean [N, N m]",
        path=lambda log: 1e3 * (log["theta_des"] - log["theta"]),
        path_label="crank angle error theta_des - theta [mrad]")
    paths.append(plot_scene_runs(
        runs, out / "mujoco_crank_003.png", "003",
        "turning a MuJoCo crank with inertia: motion_control (22), which models the crank, "
        "tracks theta_des 200 times closer than the baselines and keeps the reactions at 0",
        crank_rows, marks=((ms.SETTLE, "figures from 0.5 s"),)))
    mod, task = loaded("ur5_spring_plate")
    runs = _family("ur5_spring_plate", partial(ms.spring_plate, mod, task, duration=HORIZON),
                   [(scene, {"mu": mu, "stiff": stiff})
                    for scene, (mu, stiff) in ms.SPRING_PLATE_SCENES.items()],
                   ms.SPRING_PLATE_CONTROLLERS)
    paths.append(plot_scene_runs(
        runs, out / "mujoco_spring_plate_003.png", "003",
        "pressing a MuJoCo plate on a spring: force_control (20) holds 10 N on the stiff "
        "contact; on the default one it reads the penetration as plate travel, which an "
        "integral on the force loop (generated_pi) removes",
        marks=((RAMP, "lambda_A,des ramped in until 0.2 s"),
               (ms.MOVE, "the line starts at 0.5 s"))))
    mod, task = loaded("hand_pen")
    runs = _family("hand_pen", partial(mh.hand, mod, task, duration=HORIZON),
                   [(f"mu={mu:g}", {"mu": mu}) for mu in (0.0, 0.3)], mh.CONTROLLERS)
    paths.append(plot_scene_runs(
        runs, out / "mujoco_hand_001.png", "001",
        "three MuJoCo fingers hold the pen by friction and press its tip on the plane: "
        "frictionless, hand_control (Theorem 4) holds 0.5 N closer than per-fingertip OSC "
        "and impedance baselines, with the grasp kept",
        Rows(force_label="pen tip force on the plane, 20 ms mean [N]",
             path_label="pen tip path error across n [mm]"),
        marks=((RAMP, "lambda_d ramped in until 0.2 s"),
               (ms.MOVE, "the figure 8 starts at 0.5 s"))))
    return paths


def demo(root: Path, out: Path) -> list[Path]:
    """Every MuJoCo figure of ``make demo`` (module docstring), written to ``out``."""
    return table_demo(root, out) + scenes_demo(root, out)
