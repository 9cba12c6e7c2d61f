"""Command line: ``python -m hybridgen codegen ...``.

    python -m hybridgen codegen TASK.toml [TASK.toml ...] [--out DIR]
    python -m hybridgen codegen --urdf PATH --frame FRAME [--lock J1,J2] --name NAME [--out DIR]
    python -m hybridgen codegen --example-robot-data ROBOT --frame FRAME --name NAME ...
    python -m hybridgen codegen --task NAME [--task NAME ...] [--out DIR]

Each task is written to ``DIR/<task name>/`` (default DIR: ``generated``), and DIR gets the
CMake package of its task folders, ``DIR/CMakeLists.txt`` (``hybridgen.derive.package``).
``codegen --list-functions`` names every function, ``--list-robots`` every example-robot-data
robot by the name ``--example-robot-data`` and a task's ``robot.example_robot_data`` take.
``--task NAME`` is a task file shipped with hybridgen (also in an installed wheel):

    python -m hybridgen tasks [--path]

lists the shipped task files (name, robot, description); ``--path`` prints their folder, to copy
one as the start of your own.

    python -m hybridgen schema [--markdown]

prints every key of a task file (table, key, type, unit, default, meaning) from the parser's own
tables; ``--markdown`` prints docs/tasks.md (the reference and the "your own robot" guide).

    python -m hybridgen demo [--out DIR] [--only PART ...] [--root DIR | --cache DIR]

runs the closed-loop demonstrations (``hybridgen.runtime.scenarios``) and saves their plots in DIR;
``--only`` runs some of them (``DEMO_PARTS``). It reads tasks/ and generated/ of ``--root``, by
default the current folder when it is a checkout; elsewhere (an installed wheel) it copies the
shipped tasks to a cache folder and generates the ones it needs there once (``--cache`` BASE:
``BASE/demo/<version>-<digest>``, default base ``$HYBRIDGEN_CACHE`` or ``~/.cache/hybridgen``).

    python -m hybridgen simulate TASK.toml [--out DIR] [--duration S] [--dt S] [--generated DIR]

closes the loop of the task's control functions (generated in ``DIR/<task name>/``, default
``generated``) on the Pinocchio plant; writes ``<task>_<function>.png`` and ``.json`` (measured
against predicted error decay, identity residuals) to DIR (default ``simulate``); exit 2 if the
task has no control function or lacks what its scheme needs.

    python -m hybridgen view TASK.toml [--q Q ...] [--out FILE.html] [--geometry collision]

writes the task's robot at q with its operational frame, contact vertices and normals, surface
and environment as one HTML page that works offline (``hybridgen.view``, docs/view.md).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hybridgen import shipped, sweep_cli


class UsageError(Exception):
    """A user error the CLI reports as one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose epilog can be computed when its help is printed
    (``epilog_from``), so that listing the registry's functions in ``codegen --help`` does not
    import the derivations for every command."""

    epilog_from: Callable[[], str] | None = None

    def format_help(self) -> str:
        if self.epilog_from is not None:
            self.epilog = self.epilog_from()
        return super().format_help()


def _functions_epilog() -> str:
    from hybridgen.derive.schemes import DERIVATIONS

    return (f"functions (--functions, a task's codegen.functions; --list-functions gives each "
            f"one's module): {', '.join(DERIVATIONS)}")


def _load_task_file(path: str):
    """``load_task`` with the file-system errors it leaves to the caller (a directory, an
    unreadable file) turned into the same one-line ``TaskError``."""
    from hybridgen.derive.task import TaskError, load_task

    if Path(path).is_dir():
        raise TaskError(f"{path} is a directory, not a task file (give tasks/<name>.toml)")
    try:
        return load_task(path)
    except OSError as exc:
        raise TaskError(f"cannot read task file {path}: {exc.strerror or exc}") from exc


def _writable_folder(folder: Path, option: str) -> Path:
    """Create ``folder`` (and its parents) or raise ``UsageError`` naming ``option``."""
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{option} {folder}: a file is in the way, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {folder}: cannot create the folder "
                         f"({exc.strerror or exc})") from exc
    return folder


def _one_line(exc: BaseException) -> str:
    """The first line of an exception's message and, for a compiler's report, its first
    error line."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()] or [repr(exc)]
    first = lines[0].rstrip(":")
    errors = [line for line in lines[1:] if ": error:" in line]
    return f"{first}: {errors[0]}" if errors else first


def _check_manifest(folder: Path, task_name: str) -> None:
    """Refuse a generated folder whose manifest.json is not what ``make codegen`` writes (not
    JSON, a missing section, another task's) before the runtime compiles and loads it."""
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path} is not valid JSON ({exc}); regenerate it with `hybridgen "
                         "codegen`") from exc
    problem = None
    if not isinstance(manifest, dict):
        problem = "not a JSON object"
    elif not isinstance(manifest.get("task"), dict) or "name" not in manifest["task"]:
        problem = "no 'task.name'"
    elif not isinstance(manifest.get("functions"), dict) or not manifest["functions"]:
        problem = "no 'functions' table"
    elif not isinstance(manifest.get("contract"), dict):
        problem = "no 'contract' table"
    elif manifest["task"]["name"] != task_name:
        problem = f"it is task '{manifest['task']['name']}', not '{task_name}'"
    if problem:
        raise UsageError(f"{path} is not a manifest written by `hybridgen codegen`: {problem}; "
                         "regenerate it")


def _list_functions() -> int:
    """One line per registered function: its name and the module it is derived in (whose
    docstring gives the paper and equations)."""
    from hybridgen.derive.schemes import DERIVATIONS

    for name, derivation in DERIVATIONS.items():
        print(f"{name:24s} {derivation.module}")
    return 0


def _list_robots() -> int:
    """One line per example-robot-data name (``models.example_robot_names``) and its URDF."""
    from hybridgen.derive.models import example_robot_names

    for name, rel in example_robot_names().items():
        print(f"{name:32s} {rel}")
    return 0


def _command_line_urdf(args: argparse.Namespace) -> tuple[str, str, str]:
    """(URDF path, manifest source, the option errors name) of ``--urdf PATH`` or
    ``--example-robot-data ROBOT``."""
    from hybridgen.derive.models import ModelError, example_robot_urdf
    from hybridgen.derive.task import TaskError

    if args.urdf:
        return args.urdf, f"urdf:{Path(args.urdf).name}", f"--urdf {args.urdf}"
    where = f"--example-robot-data {args.example_robot_data}"
    try:
        urdf = str(example_robot_urdf(args.example_robot_data))
    except ModelError as exc:
        raise TaskError(f"{where}: {exc}") from exc
    return urdf, f"example-robot-data:{args.example_robot_data}", where


def _codegen(args: argparse.Namespace) -> int:
    from hybridgen.derive.codegen import generate
    from hybridgen.derive.package import write_cmake_package
    from hybridgen.derive.schemes import check_task
    from hybridgen.derive.task import TaskError, task_from_urdf
    from hybridgen.runtime.core.build import BuildError

    if args.list_functions:
        return _list_functions()
    if args.list_robots:
        return _list_robots()
    try:
        if args.urdf and args.example_robot_data:
            raise TaskError("give --urdf or --example-robot-data, not both")
        task_files = list(args.tasks)
        for name in args.task or []:
            try:
                task_files.append(str(shipped.task_file(name)))
            except KeyError as exc:
                raise TaskError(f"--task {name}: {exc.args[0]}") from exc
        if args.urdf or args.example_robot_data:
            option = "--urdf" if args.urdf else "--example-robot-data"
            if task_files or not (args.frame and args.name):
                raise TaskError(f"{option} needs --frame and --name, and no task file")
            urdf, source, where = _command_line_urdf(args)
            lock = [j for j in (args.lock or "").split(",") if j]
            tasks = [task_from_urdf(urdf, args.frame, args.name, lock,
                                    args.functions.split(","), source, where)]
        else:
            if not task_files:
                raise TaskError("give task files (or --task NAME), or --urdf (or "
                                "--example-robot-data), --frame and --name")
            tasks = [_load_task_file(path) for path in task_files]
        for task in tasks:
            check_task(task)
    except TaskError as exc:
        print(f"hybridgen codegen: error: {exc}", file=sys.stderr)
        return 2
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        print(f"hybridgen codegen: error: two tasks share a name: {names}", file=sys.stderr)
        return 2
    try:
        _writable_folder(Path(args.out), "--out")
    except UsageError as exc:
        print(f"hybridgen codegen: error: {exc}", file=sys.stderr)
        return 2
    for task in tasks:
        start = time.perf_counter()
        try:
            folder = generate(task, Path(args.out) / task.name)
        except BuildError as exc:  # codegen compiles the C once (its stack use): no compiler,
            # or a C compiler that refuses it; nothing is written to --out
            print(f"hybridgen codegen: error: task '{task.name}': {_one_line(exc)}",
                  file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"hybridgen codegen: error: --out {args.out}: cannot write "
                  f"{exc.filename or Path(args.out) / task.name} ({exc.strerror or exc})",
                  file=sys.stderr)
            return 2
        print(f"{task.name}: {', '.join(task.functions)} -> {folder} "
              f"({time.perf_counter() - start:.1f} s)")
    try:
        write_cmake_package(Path(args.out))
    except OSError as exc:
        print(f"hybridgen codegen: error: --out {args.out}: cannot write the CMake package "
              f"({exc.strerror or exc})", file=sys.stderr)
        return 2
    return 0


def _schema(args: argparse.Namespace) -> int:
    from hybridgen.derive import schema

    sys.stdout.write(schema.markdown() if args.markdown else schema.text())
    return 0


def _tasks(args: argparse.Namespace) -> int:
    """``hybridgen tasks``: one line per shipped task file (name, robot, description), or with
    ``--path`` the folder that holds them."""
    import tomllib

    if args.path:
        print(shipped.tasks_folder())
        return 0
    for name in shipped.task_names():
        table = tomllib.loads(shipped.task_file(name).read_text())
        robot = table.get("robot", {})
        source = robot.get("example_robot_data") or robot.get("urdf", "?")
        print(f"{name:22s} {source:30s} {table.get('description', '')}")
    return 0


# The parts of the demo (``--only``) and the tasks each loads (tasks/<name>.toml and
# generated/<name>/ of the demo root)
DEMO_PARTS = {
    "computed_torque": ("panda", "ur5"),
    "contact": ("panda_rod", "panda_push", "panda_wrist_push"),
    "surfaces": ("cartesian3_peg", "ur5_sphere", "ur5_figure8", "hand_pen"),
    "environment": ("ur5_crank", "ur5_spring_plate", "panda_rigid_plane", "panda_plane"),
    "parallel": ("ur5_parallel", "panda_parallel"),
    "mujoco": ("panda_plane", "panda_rod", "panda_push", "ur5_sphere", "ur5_figure8",
               "ur5_parallel", "ur5_crank", "ur5_spring_plate", "hand_pen"),
    "dual_arm": ("scara_rod",),
}
DEMO_TASKS = tuple(name for names in DEMO_PARTS.values() for name in names)


def _demo_root(root: Path, names: tuple[str, ...] = DEMO_TASKS) -> Path:
    """``root`` if it holds the task file and generated folder of each of ``names``, else a
    ``UsageError`` naming the first missing one."""
    for name in names:
        for path in (root / "tasks" / f"{name}.toml", root / "generated" / name / "manifest.json"):
            if not path.is_file():
                raise UsageError(f"--root {root}: no {path.relative_to(root)}; --root is a "
                                 "checkout of the hybridgen repository (tasks/ and generated/, "
                                 "after `make codegen`); without --root, outside a checkout, the "
                                 "demo generates the shipped tasks into a cache folder")
    return root


def _demo_parts(only: list[str] | None) -> list[str]:
    """The parts ``--only`` names (comma-separated, repeatable), in ``DEMO_PARTS`` order;
    all of them without ``--only``."""
    if not only:
        return list(DEMO_PARTS)
    named = {part for value in only for part in value.split(",") if part}
    unknown = sorted(named - set(DEMO_PARTS))
    if unknown or not named:
        raise UsageError(f"--only {','.join(only)}: no part named {', '.join(unknown) or 'at all'}"
                         f" (parts: {', '.join(DEMO_PARTS)})")
    return [part for part in DEMO_PARTS if part in named]


def _demo_setup(args: argparse.Namespace, parts: list[str]) -> Path:
    """The demo root: ``--root``; else the current folder when it is a checkout holding what
    ``parts`` need; else ``shipped.demo_cache(--cache)``, prepared (tasks copied, the needed
    ones generated) by ``shipped.prepare_root``."""
    names = tuple(name for part in parts for name in DEMO_PARTS[part])
    if args.root is not None:
        if args.cache is not None:
            raise UsageError("give --root or --cache, not both")
        return _demo_root(Path(args.root), names)
    if args.cache is None:
        try:
            return _demo_root(Path("."), names)
        except UsageError:
            pass
    base = _writable_folder(Path(args.cache), "--cache") if args.cache is not None else None
    root = shipped.demo_cache(base)
    print(f"hybridgen demo: shipped tasks, generated code in {root / 'generated'}")
    try:
        root.mkdir(parents=True, exist_ok=True)
        return shipped.prepare_root(root, names)
    except OSError as exc:
        raise UsageError(f"cannot write the demo's cache folder {exc.filename or root} "
                         f"({exc.strerror or exc}); give --cache DIR") from exc


def _demo(args: argparse.Namespace) -> int:
    """``hybridgen demo``: the parts of ``--only`` (all by default) on the demo root's
    generated code, their plots in ``--out``."""
    try:
        parts = _demo_parts(args.only)
        root = _demo_setup(args, parts)
        _writable_folder(Path(args.out), "--out")
    except UsageError as exc:
        print(f"hybridgen demo: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if "computed_torque" in parts:
        _computed_torque_demos(root, out)
    if "contact" in parts:
        _contact_demos(root, out)
    if "surfaces" in parts:
        _surface_demos(root, out)
    if "environment" in parts:
        _environment_demos(root, out)
    if "parallel" in parts:
        _parallel_demos(root, out)
    if "mujoco" in parts:
        _mujoco_demo(root, out)
    if "dual_arm" in parts:
        from hybridgen.runtime.scenarios import dual_arm

        dual_arm.demo(root, out)  # 000 Sec. 6, Figs. 6-8 on the generated C of scara_rod
    return 0


def _computed_torque_demos(root: Path, out: Path) -> None:
    """Computed-torque tracking on the Panda and the UR5 with their generated
    inverse_dynamics."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load
    from hybridgen.runtime.scenarios.plots import plot_tracking
    from hybridgen.runtime.scenarios.tracking import computed_torque
    from hybridgen.runtime.simulation import RobotPlant

    for name in ("panda", "ur5"):
        task = load_task(root / "tasks" / f"{name}.toml")
        demo = computed_torque(load(root / "generated" / name), RobotPlant(task.robot.model))
        model = task.robot.model
        path = plot_tracking(demo, out / f"{name}_computed_torque.png",
                             f"{name}: computed-torque tracking with generated inverse_dynamics",
                             [model.names[j] for j in range(1, model.njoints)
                              for _ in range(model.joints[j].nv)])
        t = demo.result.t
        ratio = np.abs(demo.error).max(axis=1) / np.abs(demo.error[0]).max()
        checkpoints = ", ".join(
            f"|e|/|e0| at {t[k]:.1f} s = {ratio[k]:.2e} (predicted {demo.predicted[k]:.2e})"
            for k in (len(t) // 7, 2 * len(t) // 7)
        )
        checkpoints += (f"; residual {np.abs(demo.error[-1]).max():.1e} rad at {t[-1]:.1f} s "
                        "(zero-order hold, proportional to dt)")
        print(f"{name}: {checkpoints} -> {path}")


def _mujoco_demo(root: Path, out: Path) -> None:
    """Issue 14: every MuJoCo scene (runtime/scenarios/mujoco_demo.py: 000's table, the rod,
    004's push, 001's sphere, figure 8 and hand, 002's plane, 003's crank and spring plate), each
    generated controller against the OSC and impedance baselines; skipped with a note where
    MuJoCo (the dev extra) is not installed."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        print("mujoco: not installed (pip install -e .[dev]); the MuJoCo contact plots are "
              "skipped")
        return
    from hybridgen.runtime.scenarios import mujoco_demo

    for path in mujoco_demo.demo(root, out):
        print(f"mujoco: -> {path}")


def _parallel_demos(root: Path, out: Path) -> None:
    """Paper 002 (Siciliano): the six parallel force/position laws on the compliant plane, on
    the generated C of ``root``'s generated/ur5_parallel and generated/panda_parallel."""
    from hybridgen.runtime.scenarios import parallel

    parallel.demo(out, root / "generated")


W_ALPHA = np.diag([1.0, 1.0, 1.0, 0.01, 0.01, 0.01])  # (15) with alpha = 0.1 m
# A metric with no structural zeros (its W-orthogonal complements are not coordinate axes):
# the filter's removal of W-orthogonal measurement components is then rounding, not exact.
W_GENERAL = (lambda A: A @ A.T + 0.5 * np.eye(6))(
    np.array([[1.0, 0.2, -0.1, 0.0, 0.3, 0.1], [0.0, 0.8, 0.2, -0.2, 0.0, 0.1],
              [0.1, 0.0, 1.2, 0.1, -0.1, 0.0], [0.0, 0.1, 0.0, 0.3, 0.05, -0.02],
              [0.2, 0.0, 0.1, 0.0, 0.25, 0.03], [0.0, -0.1, 0.0, 0.02, 0.0, 0.2]]))


def _environment_demos(root: Path, out: Path) -> None:
    """Paper 003 (De Luca-Manes): the UR5 turning a crank (motion_control, force_control), the
    UR5 pressing a spring plate and the Panda pressing a rigid plane (force_control), every
    tick on the generated C (environment_coordinates, filter_measures, the law) at 1 kHz."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load
    from hybridgen.runtime.scenarios import dynamic_environment as de
    from hybridgen.runtime.scenarios.common import second_order_decay
    from hybridgen.runtime.scenarios.plots import plot_crank_003, plot_plane_003, plot_plate_003

    def task_module(name: str):
        return load(root / "generated" / name), load_task(root / "tasks" / f"{name}.toml")

    crank = task_module("ur5_crank")
    motion = de.crank_motion(*crank, duration=2.5)
    f, p = motion.figures, motion.predicted
    continuous = second_order_decay(np.array([0.3]), 1.0, 0.0, 100.0, 20.0)[0]
    print(f"ur5_crank (motion_control): e_D(0.3 s)/e_D(0) = {f['e_D_ratio']:.5f} (predicted "
          f"{p['e_D_ratio']:.5f}, ZOH; continuous {continuous:.5f}); e_K(0.3 s)/e_K(0) = "
          f"{f['e_K_ratio']:.5f} (predicted {p['e_K_ratio']:.5f}); |e_D| after 1 s "
          f"{f['e_D_late']:.1e} rad; |lambda_R| {f['lambda_R_max']:.1e}; fit not converged "
          f"{int(f['not_converged'])} ticks")
    force = de.crank_force(*crank, duration=2.0)
    f = force.figures
    print(f"ur5_crank (force_control): |theta - own dynamics| {f['own_dynamics_error']:.2e} rad "
          f"over {f['travel']:.3f} rad travelled (lambda_A_ref held), "
          f"{f['own_dynamics_drift_error']:.2e} rad with the hold's drift (held rate max "
          f"{f['held_rate_max']:.3e} N m/s); |lambda_A - "
          f"lambda_A_ref| {f['lambda_A_vs_ref']:.1e} N m; |s_ddot_D - plant| "
          f"{f['s_ddot_D_vs_plant']:.1e} rad/s^2")
    print(f"ur5_crank -> {plot_crank_003(motion, force, out / 'crank_003.png')}")

    plate = task_module("ur5_spring_plate")
    late = de.plate_press(*plate, duration=3.0)
    same = de.plate_press(*plate, duration=0.1, sensor="same")
    _print_press("ur5_spring_plate", late, same)
    f = late.figures
    print(f"ur5_spring_plate (own dynamics): |w - own dynamics| {f['own_dynamics_error']:.2e} m "
          f"over {f['travel']:.2e} m travelled (lambda_A_ref held), "
          f"{f['own_dynamics_drift_error']:.2e} m with the hold's drift (held rate max "
          f"{f['held_rate_max']:.3e} N/s)")
    sampled = de.plate_press(*plate, duration=0.5, sensor="sampled")
    e = 10.0 - sampled.log["lambda"][:, 0]
    drift = np.abs(de.sampled_drift(sampled.log)).max()
    print(f"ur5_spring_plate (sensor sampled at the tick, previous torque): e[k]/e[k-1] = "
          f"{e[1] / e[0]:.4f}, {e[2] / e[1]:.4f}, {e[3] / e[2]:.4f} (first ticks; predicted "
          f"-0.5 while |e| >> drift); drift over a tick max {drift:.3e} N; |e| after 20 ticks "
          f"{np.abs(e[20:]).max():.3e} N (e[k] = -K_F (e[k-1] - drift): at most "
          f"K_F/(1 - K_F) drift)")
    clean = de.plate_press(*plate, duration=0.3, W=W_GENERAL)
    noisy = de.plate_press(*plate, duration=0.3, W=W_GENERAL,
                           off_model=de.off_model_components())
    o = de.off_model_figures(clean, noisy)
    w_ind = de.w_independence(clean.setup, clean.log, "force_control", [W_ALPHA, W_GENERAL])
    print(f"ur5_spring_plate (off-model measurements): residual_v max {o['residual_v_max']:.3f} "
          f"(clean {o['residual_v_clean']:.1e}), residual_F max {o['residual_F_max']:.3f} (clean "
          f"{o['residual_F_clean']:.1e}); |dtau|/|tau| {o['tau_change']:.1e}, |ds| "
          f"{o['s_change']:.1e}; W-independence {w_ind:.1e}")
    print(f"ur5_spring_plate -> {plot_plate_003(late, same, out / 'plate_003.png', sampled)}")

    plane = task_module("panda_rigid_plane")
    late = de.plane_press(*plane, duration=3.0)
    same = de.plane_press(*plane, duration=0.1, sensor="same")
    _print_press("panda_rigid_plane", late, same)
    equality = de.equality_with_000(load(root / "generated" / "panda_plane"), late)
    print(f"panda_rigid_plane (000): |tau_003 - tau_000| / |tau| max {equality.max():.1e} over "
          f"{equality.size} ticks (decoupled_control of panda_plane, N = Y_R, T = T_K)")
    print(f"panda_rigid_plane -> {plot_plane_003(late, same, equality, out / 'plane_003.png')}")


def _print_press(name: str, late, same) -> None:
    f, p = late.figures, late.predicted
    same_error = max(abs(same.figures["e_F_first"]), same.figures["e_F_after_1_tick"])
    print(f"{name} (force_control): late sensor e[k]/e[k-1] = {f['force_ratio_mean']:.6f} "
          f"(predicted {p['force_ratio']:.6f}; spread {f['force_ratio_spread']:.1e} over "
          f"{int(f['ratio_ticks'])} ticks); e(0) = {f['e_F_first']:.6f} N (predicted "
          f"{p['e_F_first']:.6f} N); |e| after 20 ticks {f['e_F_after_20_ticks']:.1e} N; "
          f"same-tick |e| from the first tick {same_error:.1e} N "
          f"(predicted 0); e_K(0.3 s)/e_K(0) = {f['e_K_ratio']:.5f} (predicted "
          f"{p['e_K_ratio']:.5f}); fit not converged {int(f['not_converged'])} ticks")


def _surface_demos(root: Path, out: Path) -> None:
    """Paper 001's three examples: Theorem 3's control law on the surface plant."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load
    from hybridgen.runtime.scenarios.common import second_order_decay
    from hybridgen.runtime.scenarios.plots import plot_cole, plot_hand
    from hybridgen.runtime.scenarios.surfaces import (
        cole_scenario,
        figure8_trajectory,
        hand_scenario,
        peg_trajectory,
        pen_figure8,
        sphere_trajectory,
    )

    plane_u = np.array([0.396548, 0.251272, 1.570796, -0.2, 2.741593])
    # (task, trajectory, start offset in u, integrator start); each starts from the task's
    # robot.q_reference (the peg's Cartesian robot declares none: q = 0)
    examples = {
        "Example 1, peg in hole": ("cartesian3_peg", peg_trajectory,
                                   np.array([0.02]), np.array([0.1, -0.1])),
        "Example 2, sphere": ("ur5_sphere", sphere_trajectory,
                              np.array([0.05, -0.05, 0.05]), np.array([0.1, 0.05, -0.2])),
        "Example 3, figure 8": ("ur5_figure8", figure8_trajectory(plane_u),
                                np.array([0.01, -0.01, 0.02, 0.02, -0.02]), np.array([-0.2])),
    }
    k_p, k_v, k_f = 100.0, 20.0, 5.0
    logs = {}
    for label, (name, trajectory, offset, z0) in examples.items():
        task = load_task(root / "tasks" / f"{name}.toml")
        q_ref = (np.zeros(task.robot.nq) if task.q_reference is None
                 else np.array(task.q_reference))
        log = cole_scenario(load(root / "generated" / name), task, trajectory, q_ref, offset, z0,
                            k_p, k_v, k_f, duration=2.0)
        logs[label] = (log, k_p, k_v, k_f)
        t, e_r, e_f = log["t"], log["e_r"], log["e_f"]
        j = int(np.argmax(np.abs(e_r[0])))
        pred = second_order_decay(t, e_r[0, j], log["e_rd"][0][j], k_p, k_v)
        k = int(round(0.3 / (t[1] - t[0])))
        print(f"{name}: e_r(0.3 s)/e_r(0) = {e_r[k, j] / e_r[0, j]:.4f} (predicted "
              f"{pred[k] / pred[0]:.4f}); e_f(0.3 s)/e_f(0) = "
              f"{np.abs(e_f[k]).max() / np.abs(e_f[1]).max():.4f} (predicted "
              f"{np.exp(-k_f * (t[k] - t[1])):.4f}); |e_r| after 1 s "
              f"{np.abs(e_r[t > 1.0]).max():.1e}; identities (19) "
              f"{log['motion_identity'].max():.1e}, (23) {log['force_identity'].max():.1e}")
    components = {  # the components of u and lambda of each task's [surface], with units
        "Example 1, peg in hole": (["z [m]"], ["λ_x [N]", "λ_y [N]"]),
        "Example 2, sphere": (["α [rad]", "θ [rad]", "ψ [rad]"],
                              ["λ_1 (couple) [N m]", "λ_2 (couple) [N m]", "λ_3 (normal) [N]"]),
        "Example 3, figure 8": (["x [m]", "z [m]", "roll [rad]", "pitch [rad]", "yaw [rad]"],
                                ["λ (normal) [N]"]),
    }
    print(f"constraint surfaces -> {plot_cole(logs, out / 'cole_001.png', components)}")
    task = load_task(root / "tasks" / "hand_pen.toml")
    trajectory = pen_figure8()
    log = hand_scenario(load(root / "generated" / "hand_pen"), task, trajectory,
                        np.array([0.005, -0.005, 0.05, -0.05, 0.05]), np.array([0.04]),
                        k_p, k_v, k_f, duration=3.0)
    t = log["t"]
    late = t > 1.0
    print(f"hand_pen: |e_r| after 1 s {np.abs(log['e_r'][late]).max():.1e}; |lambda - 0.5 N| "
          f"after 1 s {np.abs(log['lam'][late] - 0.5).max():.1e} N; friction margin min "
          f"{log['margins'].min():.3f} N (target 0.2 N), squeeze {log['squeeze'].min():.2f}-"
          f"{log['squeeze'].max():.2f} N -> "
          f"{plot_hand(log, trajectory, out / 'hand_001.png', k_p, k_v)}")


def _contact_demos(root: Path, out: Path) -> None:
    """Papers 000 (the rod of Fig. 1) and 004 (pushing on an unknown plate, with the rigid
    robot of Fig. 3(a) and the compliant wrist of Fig. 3(b))."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load
    from hybridgen.runtime.scenarios.contact import push_scenario, rod_scenario
    from hybridgen.runtime.scenarios.plots import plot_push, plot_rod
    from hybridgen.runtime.simulation import TranslatingEnvironment

    task = load_task(root / "tasks" / "panda_rod.toml")
    module = load(root / "generated" / "panda_rod")
    moving = TranslatingEnvironment(2.0, 400.0, 5.0, [1.0, 0.0, 0.3],
                                    force=lambda t: 10.0 * np.sin(6.0 * t))
    logs = {"fixed faces": rod_scenario(module, task, duration=2.0),
            "moving fixture": rod_scenario(module, task, moving, duration=2.0),
            "second face withdrawn at 1 s": rod_scenario(module, task, duration=1.25,
                                                         release_time=1.0)}
    path = plot_rod(logs, out / "panda_rod_000.png", "Fig. 1 rod",
                    withdrawn={"second face withdrawn at 1 s": 1.0})
    for label, log in logs.items():
        late = log["t"] > 0.5
        held = log["t"] < 1.0 if "withdrawn" in label else log["t"] >= 0.0
        print(f"panda_rod ({label}): residuals (24) {log['motion_residual'][held].max():.1e}, "
              f"(25) {log['force_residual'][held].max():.1e}; position error after 0.5 s "
              f"{log['pose_error'][late].max():.1e} m; |alpha - alpha_d| "
              f"{np.abs(log['alpha'] - log['alpha_d'])[late & held].max():.2e} N; "
              f"|projected power| {np.abs(log['power_projected'][held]).max():.1e} W "
              f"(raw {np.abs(log['power'][held]).max():.1e} W)")
    print(f"panda_rod -> {path}")
    task = load_task(root / "tasks" / "panda_push.toml")
    module = load(root / "generated" / "panda_push")
    plates = {"light soft plate": TranslatingEnvironment(1.0, 2000.0, 60.0, [0.0, 0.0, -1.0]),
              "heavy stiff shaken plate": TranslatingEnvironment(
                  5.0, 20000.0, 300.0, [0.0, 0.0, -1.0], force=lambda t: 20.0 * np.sin(8.0 * t))}
    logs = {label: push_scenario(module, task, env) for label, env in plates.items()}
    path = plot_push(logs, out / "panda_push_004.png",
                     "the Panda pushes on plates of unknown dynamics")
    for label, log in logs.items():
        late = log["t"] > 0.6
        print(f"panda_push ({label}): residuals (14) {log['motion_residual'].max():.1e}, "
              f"(15) {log['force_residual'].max():.1e}; motion channel after 0.6 s "
              f"{log['motion_channel_error'][late].max():.1e}; |alpha - 15 N| "
              f"{np.abs(log['alpha'][late] - 15.0).max():.2f} N")
    print(f"panda_push -> {path}")
    from hybridgen.runtime.scenarios import wrist

    wrist.demo(root, out)  # 004 Fig. 3(b) against Fig. 3(a)


def _simulate(args: argparse.Namespace) -> int:
    from hybridgen.derive.task import TaskError
    from hybridgen.runtime import load
    from hybridgen.runtime.core.build import BuildError
    from hybridgen.runtime.scenarios.closed_loop import NotSimulable, controls_of, simulate_task

    if not (args.dt > 0 and args.duration > 0):
        print(f"hybridgen simulate: error: --dt and --duration must be positive, got "
              f"{args.dt}, {args.duration}", file=sys.stderr)
        return 2
    try:
        task = _load_task_file(args.task)
    except TaskError as exc:
        print(f"hybridgen simulate: error: {exc}", file=sys.stderr)
        return 2
    folder = Path(args.generated) / task.name
    try:
        controls_of(task)
        if not (folder / "manifest.json").is_file():
            print(f"hybridgen simulate: error: no generated code in {folder}; run `hybridgen "
                  f"codegen {args.task}` first", file=sys.stderr)
            return 2
        _check_manifest(folder, task.name)
        _writable_folder(Path(args.out), "--out")
        try:
            module = load(folder)
        except (BuildError, OSError, KeyError, TypeError, ValueError) as exc:
            raise UsageError(f"cannot load the generated code in {folder} ({_one_line(exc)}); "
                             f"regenerate it with `hybridgen codegen {args.task}`") from exc
        summaries = simulate_task(task, module, args.out, args.dt, args.duration)
    except NotSimulable as exc:
        print(f"hybridgen simulate: {exc}", file=sys.stderr)
        return 2
    except UsageError as exc:
        print(f"hybridgen simulate: error: {exc}", file=sys.stderr)
        return 2
    for summary in summaries:
        print(summary.text())
        print(f"  -> {Path(args.out) / f'{task.name}_{summary.function}'}.png, .json")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hybridgen", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version",
                        version=f"hybridgen {importlib.metadata.version('hybridgen')}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    cg = sub.add_parser("codegen", help="generate C for task files or a URDF")
    cg.epilog_from = _functions_epilog
    cg.add_argument("tasks", nargs="*", help="task files (tasks/*.toml)")
    cg.add_argument("--out", default="generated", help="parent folder (default: generated)")
    cg.add_argument("--task", action="append", metavar="NAME",
                    help="a task file shipped with hybridgen, by name (repeatable; "
                         "`hybridgen tasks` lists them)")
    cg.add_argument("--urdf", help="URDF file (instead of task files)")
    cg.add_argument("--example-robot-data", metavar="ROBOT",
                    help="an example-robot-data robot by name (instead of --urdf; "
                         "--list-robots names them)")
    cg.add_argument("--frame", help="operational frame (with --urdf)")
    cg.add_argument("--lock", help="comma-separated joints to lock at neutral (with --urdf; a "
                    "joint whose neutral is outside its limits needs a task file's "
                    "lock_positions)")
    cg.add_argument("--name", help="task name, the C prefix (with --urdf)")
    cg.add_argument("--functions", default="dynamics",
                    help="comma-separated functions (with --urdf; default: dynamics; listed "
                         "below)")
    cg.add_argument("--list-functions", action="store_true",
                    help="print every function a task can generate, with its module, and exit")
    cg.add_argument("--list-robots", action="store_true",
                    help="print every example-robot-data robot name with its URDF, and exit")
    sc = sub.add_parser("schema", help="every key of a task file: type, unit, default, meaning")
    sc.add_argument("--markdown", action="store_true",
                    help="print docs/tasks.md (the reference and the guide) instead")
    demo = sub.add_parser("demo", help="closed-loop simulations of generated code, with plots")
    demo.add_argument("--out", default="demo", help="folder for the plots (default: demo)")
    demo.add_argument("--root", help="a checkout's root (tasks/, generated/); default: the "
                      "current folder when it is one, else the shipped tasks generated into "
                      "the cache")
    demo.add_argument("--cache", metavar="BASE", help="folder for the shipped tasks' generated "
                      "code outside a checkout (BASE/demo/<version>-<digest>; default: "
                      "$HYBRIDGEN_CACHE or ~/.cache/hybridgen)")
    demo.add_argument("--only", action="append", metavar="PART",
                      help=f"run only these parts (comma-separated or repeated): "
                           f"{', '.join(DEMO_PARTS)}")
    tk = sub.add_parser("tasks", help="list the task files shipped with hybridgen")
    tk.add_argument("--path", action="store_true", help="print the folder that holds them")
    sim = sub.add_parser("simulate", help="close the loop of a task's control function and "
                         "compare the error decay with the predicted one")
    sim.add_argument("task", help="task file (tasks/*.toml)")
    sim.add_argument("--out", default="simulate", help="folder for the plot and summary "
                     "(default: simulate)")
    sim.add_argument("--duration", type=float, default=1.0, help="simulated time [s] (default 1)")
    sim.add_argument("--dt", type=float, default=1e-3, help="sample time [s] (default 0.001)")
    sim.add_argument("--generated", default="generated",
                     help="parent folder of the generated code (default: generated)")
    from hybridgen import view

    view.add_parser(sub)
    sweep_cli.add_parser(sub)
    args = parser.parse_args(argv)
    # A warning (a <mimic> ignored on a fixed joint, ...) is one line, not a source excerpt.
    previous = warnings.formatwarning
    warnings.formatwarning = lambda message, *_args, **_kw: f"hybridgen: warning: {message}\n"
    try:
        if args.command == "codegen":
            return _codegen(args)
        if args.command == "schema":
            return _schema(args)
        if args.command == "tasks":
            return _tasks(args)
        if args.command == "demo":
            return _demo(args)
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "view":
            return view.main(args)
        if args.command == "sweep":
            return sweep_cli.command(args)
        return 2  # pragma: no cover - argparse rejects unknown commands
    except BrokenPipeError:
        # The reader left (`hybridgen codegen --list-robots | head`): no traceback; stdout goes
        # to /dev/null so that the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    finally:
        warnings.formatwarning = previous


if __name__ == "__main__":
    sys.exit(main())
