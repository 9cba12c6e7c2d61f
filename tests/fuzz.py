"""The fuzz campaign over the generated C (issue 13): every function of a task, compiled with
AddressSanitizer and UndefinedBehaviorSanitizer (``-fno-sanitize-recover=all``: the first
report aborts), called with valid, random, extreme and structured inputs.

    python tests/fuzz.py [--samples N] [TASK ...]     # make fuzz: every task, 20000 per class

A driver (C, written here from the manifest) reads the flat input rows of one function from a
file, calls ``<task>_<fn>_eval`` on each and writes the status and the flat outputs; Python
checks the contract on every row:

- the process exits 0 with no sanitizer report (no out-of-bounds access, no UB);
- status 0 or a positive (degraded) status: every output finite;
- a negative status (refused): every output zero, except the ports the contract lists as kept
  on a refusal (``REFUSAL_KEEPS``: the safe fallback torque), which stay finite;
- an accepted torque command (a port with the check ``saturate``) within its effort limits
  (with a ``limit_offset``, gravity_in_torque = false: the total with g), tau_safe too;
- a status the contract does not define never appears.

Input classes (per port, from the manifest's checks): ``valid`` (what the status tests accept:
SPD for symmetric/psd/spd/identity_plus_spd inputs, [0.5, 2] for positive ones, the range of
a range input, [0, 1] for nonnegative ones, [-1, 1] else; q with unit (cos, sin) pairs),
``random`` (signed log-uniform magnitudes 1e-3..1e3), ``extreme`` (entries drawn from 0, -0,
+-1e-310 (subnormal), +-1e300, +-Inf, NaN, mixed into valid rows) and ``structured`` (matrices
of rank one less than full, repeated or zero columns, SPD with one eigenvalue 1e-14, huge
condition numbers; vectors scaled by 1e8).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybridgen.runtime.core.contract import DT_RANGE

ROOT = Path(__file__).resolve().parents[1]
# Generated folders besides ROOT/generated (os.pathsep-separated), each written by
# ``hybridgen codegen FOLDER/../tasks/*.toml --out FOLDER``: a user's own tasks, checked by
# tests/test_status.py without adding them to tasks/ (its docstring).
EXTRA_GENERATED = [Path(p) for p in os.environ.get("HYBRIDGEN_EXTRA_GENERATED", "").split(
    os.pathsep) if p]


def task_folder(task: str) -> Path:
    """The generated folder of task ``task``: FOLDER/<task> for the first folder of
    EXTRA_GENERATED that holds it, else generated/<task>."""
    for folder in EXTRA_GENERATED:
        if (folder / task / "manifest.json").is_file():
            return folder / task
    return ROOT / "generated" / task


def task_file(task: str) -> Path:
    """The task file of generated task ``task``: tasks/<task>.toml, else <folder>/../tasks/
    <task>.toml for the first folder of EXTRA_GENERATED that holds generated/<task>."""
    folder = task_folder(task)
    if folder.parent != ROOT / "generated":
        return folder.parent.parent / "tasks" / f"{task}.toml"
    return ROOT / "tasks" / f"{task}.toml"
SANITIZE = ("-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")
CLASSES = ("valid", "random", "extreme", "structured")
REFUSAL_KEEPS: frozenset[str] = frozenset({"tau_safe"})
"""Outputs a refused call keeps: tau_safe, the documented safe torque (docs/safety.md)."""

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{task}.h"
{functions}
int main(int argc, char** argv) {{
  FILE* fi = fopen(argv[2], "rb");
  FILE* fo = fopen(argv[3], "wb");
  long n = atol(argv[4]);
  int which = atoi(argv[1]);
  if (!fi || !fo) return 3;
{dispatch}
  return 5;
}}
"""
FUNCTION = r"""
static int fuzz_{index}(FILE* fi, FILE* fo, long n) {{
  {fn}_in in;
  {fn}_out out;
  {fn}_workspace work;
  long k;
  for (k = 0; k < n; ++k) {{
    double s;
    if (fread(&in, sizeof in, 1, fi) != 1) return 4;
    memset(&out, 0x7f, sizeof out);  /* a pattern no output equals: unwritten entries show */
    s = {fn}_eval(&in, &out, &work);
    fwrite(&s, sizeof s, 1, fo);
    fwrite(&out, sizeof out, 1, fo);
  }}
  fclose(fi);
  fclose(fo);
  return 0;
}}
"""


@dataclass(frozen=True)
class PortInfo:
    name: str
    shape: tuple[int, ...]
    checks: tuple[str, ...]
    limits: object = None
    bounds: tuple[float, float] | None = None  # a range input's closed range

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def square(self) -> bool:
        """A square matrix (a 1 x 1 one has the manifest shape (1,))."""
        return (len(self.shape) == 2 and self.shape[0] == self.shape[1]) or (
            self.size == 1 and self.definite)

    @property
    def n(self) -> int:
        return int(round(np.sqrt(self.size)))

    @property
    def definite(self) -> bool:
        return bool({"symmetric", "psd", "spd", "identity_plus_spd"} & set(self.checks))


def ports(entries: list[dict]) -> list[PortInfo]:
    return [PortInfo(e["name"], tuple(int(x) for x in e["shape"]), tuple(e["checks"]),
                     e.get("limits"), tuple(e["bounds"]) if "bounds" in e else None)
            for e in entries]


def _effort(port: PortInfo) -> np.ndarray | None:
    """The effort limits of a saturated torque port (inf where a joint has none)."""
    if "saturate" not in port.checks or not port.limits:
        return None
    effort = port.limits.get("effort") if isinstance(port.limits, dict) else port.limits
    return np.array([np.inf if e is None else float(e) for e in effort])


def _flat(port: PortInfo, value: np.ndarray) -> np.ndarray:
    """Column-major flattening (the C structs' layout)."""
    return np.asarray(value, float).reshape(port.shape).reshape(-1, order="F")


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


def _valid(port: PortInfo, rng: np.random.Generator) -> np.ndarray:
    if port.definite and port.square:
        return _spd(rng, port.n).reshape(port.shape)
    if "positive" in port.checks:
        return rng.uniform(0.5, 2.0, port.shape)
    if port.bounds is not None:
        return rng.uniform(*port.bounds, port.shape)
    if "nonnegative" in port.checks:
        return rng.uniform(0.0, 1.0, port.shape)
    return rng.uniform(-1.0, 1.0, port.shape)


def _unit_pairs(q: np.ndarray, pairs: tuple[int, ...]) -> np.ndarray:
    """q with the (cos, sin) pair at each index in ``pairs`` scaled to unit norm (a valid
    configuration of a robot with continuous joints)."""
    q = np.array(q, dtype=float).reshape(-1)
    for i in pairs:
        norm = np.hypot(q[i], q[i + 1])
        q[i : i + 2] = q[i : i + 2] / norm if norm > 0 else (1.0, 0.0)
    return q


def _random(port: PortInfo, rng: np.random.Generator) -> np.ndarray:
    magnitude = 10.0 ** rng.uniform(-3, 3, port.shape)
    value = rng.choice([-1.0, 1.0], port.shape) * magnitude
    if port.definite and port.square and rng.random() < 0.5:
        M = value.reshape(port.n, port.n)
        value = (M @ M.T).reshape(port.shape)
    return value


EXTREMES = np.array([0.0, -0.0, 1e-310, -1e-310, 1e300, -1e300, np.inf, -np.inf, np.nan])


def _extreme(port: PortInfo, rng: np.random.Generator) -> np.ndarray:
    value = _valid(port, rng).reshape(-1)
    hits = rng.random(value.size) < max(1.0 / value.size, 0.3)
    value[hits] = rng.choice(EXTREMES, hits.sum())
    return value.reshape(port.shape)


def _structured(port: PortInfo, rng: np.random.Generator) -> np.ndarray:
    value = _valid(port, rng)
    if len(port.shape) == 2 and min(port.shape) > 1:
        rows, cols = port.shape
        kind = rng.integers(4)
        if kind == 0:  # zero column
            value[:, rng.integers(cols)] = 0.0
        elif kind == 1:  # repeated column
            j, k = rng.choice(cols, 2, replace=False)
            value[:, k] = value[:, j]
        elif kind == 2 and port.square:  # SPD with one eigenvalue 1e-14
            Q, _ = np.linalg.qr(rng.standard_normal((rows, rows)))
            eig = rng.uniform(0.5, 2.0, rows)
            eig[0] = 1e-14
            value = (Q * eig) @ Q.T
        else:  # rank deficient by one
            U, s, Vt = np.linalg.svd(value)
            s[-1] = 0.0
            value = (U[:, :len(s)] * s) @ Vt[:len(s)]
    else:
        value = value * (1e8 if rng.random() < 0.5 else 1e-8)
    return value


GENERATORS = {"valid": _valid, "random": _random, "extreme": _extreme,
              "structured": _structured}


def _complement(basis: str, other: str) -> Callable[[dict, np.random.Generator], dict]:
    """``other`` replaced by a basis of null(basis^T) (the N^T T = 0, S1^T T2 = 0 of the
    functions' ``orthogonality`` condition)."""
    def recipe(values: dict, rng: np.random.Generator) -> dict:
        X = np.asarray(values[basis], dtype=float).reshape(6, -1)
        if not np.isfinite(X).all():  # an extreme basis: nothing to be orthogonal to
            return values
        _, _, Vt = np.linalg.svd(X.T)
        Y = Vt[X.shape[1]:].T * rng.uniform(0.5, 2.0)
        return {**values, other: Y.reshape(np.shape(values[other]))}
    return recipe


def _rotation(port: str) -> Callable[[dict, np.random.Generator], dict]:
    """``port`` replaced by a random rotation matrix (QR of a Gaussian, det +1: the
    ``rotation`` condition of wrist_control)."""
    def recipe(values: dict, rng: np.random.Generator) -> dict:
        Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
        Q = Q * np.sign(np.diag(R))
        if np.linalg.det(Q) < 0:
            Q[:, 0] = -Q[:, 0]
        return {**values, port: Q.reshape(np.shape(values[port]))}
    return recipe


def _all(*recipes: Callable[[dict, np.random.Generator], dict]
         ) -> Callable[[dict, np.random.Generator], dict]:
    """The recipes applied in turn."""
    def recipe(values: dict, rng: np.random.Generator) -> dict:
        for r in recipes:
            values = r(values, rng)
        return values
    return recipe


def _stable_force_gains(values: dict, rng: np.random.Generator) -> dict:
    """k_p in [0, 0.5]: inside the force loop's region -1 < k_p < 1 - k_i dt / 2 (its
    ``stability`` condition) for every k_i in [0, 1] and dt in DT_RANGE. Where a task folds
    some of the gains into tick_000_special ([codegen.structure]; they are no inputs then),
    the remaining ones are drawn inside the region of every value the structure check admits
    (derive/structure.py: -1 < k_p < 1, k_i >= 0): k_p folded, k_i = 0 (2 - 2 k_p > 0); k_i
    folded, dt (where an input) at DT_RANGE's lower end and k_p in [-0.5, 0] (k_i dt < 1 for
    k_i < 1e6); both folded, dt at the lower end."""
    values = dict(values)
    if "k_p" in values and "k_i" in values:
        values["k_p"] = rng.uniform(0.0, 0.5, np.shape(values["k_p"]))
    elif "k_i" in values:
        values["k_i"] = np.zeros(np.shape(values["k_i"]))
    elif "k_p" in values:
        values["k_p"] = rng.uniform(-0.5, 0.0, np.shape(values["k_p"]))
        if "dt" in values:
            values["dt"] = np.full(np.shape(values["dt"]), DT_RANGE[0])
    elif "dt" in values:  # both gains folded: the shortest step, the widest region
        values["dt"] = np.full(np.shape(values["dt"]), DT_RANGE[0])
    return values


def _stable_real_gains(values: dict, rng: np.random.Generator) -> dict:
    """tick_000_real: the force loop's gains as ``_stable_force_gains`` and damping d_f in
    [0, 0.01] with stiffness k_f = u d_f / dt, u in [0, 1]: inside its sampled region
    phi d dt < 2 (for phi < 2000 at dt <= 0.1) and k_f dt < 2 d_f."""
    values = _stable_force_gains(values, rng)
    d_f = rng.uniform(0.0, 0.01, np.shape(values["d_f"]))
    dt = float(np.asarray(values["dt"]).reshape(-1)[0])
    k_f = d_f * rng.uniform(0.0, 1.0, d_f.shape) / dt if np.isfinite(dt) and dt > 0 else d_f
    return {**values, "d_f": d_f, "k_f": k_f}


@functools.cache
def _operational_frame(task: str) -> tuple:
    """The robot of ``task_file(task)`` and its operational frame (model, data, frame id)."""
    from hybridgen.derive.task import load_task

    robot = load_task(task_file(task)).robot
    return robot.model, robot.model.createData(), robot.frame_id


def _pose_reference(task: str) -> Callable[[dict, np.random.Generator], dict]:
    """The recipe: p_d, R_d within 0.1 m and 1 rad of ``task``'s operational frame pose at q
    (Pinocchio), so that the rotation error stays clear of pi (ROTATION_ERROR_MARGIN: a
    uniform random R_d is refused in about 6 % of draws); a q that is not finite (a fuzzed
    q) keeps p_d, R_d."""
    def recipe(values: dict, rng: np.random.Generator) -> dict:
        import pinocchio as pin

        q = np.asarray(values["q"], dtype=float)
        if not np.isfinite(q).all():
            return values
        model, data, frame = _operational_frame(task)
        pin.framesForwardKinematics(model, data, q)
        oMf = data.oMf[frame]
        axis = rng.standard_normal(3)
        R_d = pin.exp3(rng.uniform(0.0, 1.0) * axis / np.linalg.norm(axis)) @ oMf.rotation
        return {**values, "p_d": oMf.translation + rng.uniform(-0.1, 0.1, 3),
                "R_d": R_d.reshape(np.shape(values["R_d"]))}
    return recipe


def _stable_integral(values: dict, rng: np.random.Generator) -> dict:
    """force_control's K_IA, where dt lambda_max(K_IA) >= 1, scaled to dt lambda_max = u, u
    in [0, 0.9]: inside its ``K_IA_stability`` condition (dt lambda_max < 1, the late-sensor
    loop's region); a K_IA inside it (most draws), not finite, or not PSD, or a dt not finite,
    is left as drawn (its own check refuses the latter)."""
    if "K_IA" not in values:
        return values
    K, dt = np.asarray(values["K_IA"], float), np.asarray(values["dt"], float).reshape(-1)
    if not (np.isfinite(K).all() and np.isfinite(dt).all()) or dt[0] <= 0:
        return values
    n = int(round(np.sqrt(K.size)))  # d x d, or flat (bench/run.py's pools)
    top = np.linalg.eigvalsh(0.5 * (K.reshape(n, n) + K.reshape(n, n).T)).max()
    if top <= 0 or dt[0] * top < 1:
        return values
    return {**values, "K_IA": K * rng.uniform(0.0, 0.9) / (dt[0] * top)}


def _pushing(values: dict, rng: np.random.Generator) -> dict:
    """lambda_d >= 0 (the lambda_d_unilateral condition of a surface with unilateral columns;
    harmless on bilateral ones)."""
    return {**values, "lambda_d": np.abs(values["lambda_d"])}


PRECONDITIONS: dict[str, Callable[[dict, np.random.Generator], dict]] = {
    **dict.fromkeys(("projections", "projections_general", "contact_dynamics",
                     "decoupled_control"), _complement("N", "T")),
    **dict.fromkeys(("special_basis", "unknown_env_contact", "unknown_env_control"),
                    _complement("S1", "T2")),
    **dict.fromkeys(("wrist_control", "wrist_tick"), _all(_complement("S1", "T2"),
                                                          _rotation("R_e"))),
    "force_loop": _stable_force_gains,
    "tick_000": _stable_force_gains,  # paper 000's fused tick carries force_loop's gains
    "tick_000_special": _stable_force_gains,  # tick_000 with the task's constants folded in
    "tick_000_real": _stable_real_gains,  # and its real-contact tick the damping's region
    # and a reachable pose error, on the Panda of panda_rod unless a task is named
    # (TASK_PRECONDITIONS)
    "tick_000_pd": _all(_stable_force_gains, _pose_reference("panda_rod")),
    "tick_000_pd_lambda": _all(_stable_force_gains, _pose_reference("panda_rod")),  # A = Lambda_0
    "tick_004": _pose_reference("panda_push"),  # 004's push tick: R_d a rotation near the frame's
    "force_control": _stable_integral,  # paper 003's force integral, and its fused tick
    "tick_003_force": _stable_integral,
    "cole_control": _pushing,
    "tick_001": _pushing,  # paper 001's fused tick is cole_control's law
}
"""Function kind -> the change that makes an input set satisfy its ``condition`` outputs (a
precondition the kernel evaluates, which independent random inputs break)."""


TASK_PRECONDITIONS: dict[str, Callable[[str], Callable[[dict, np.random.Generator], dict]]] = {
    "tick_000_pd": lambda task: _all(_stable_force_gains, _pose_reference(task)),
    "tick_000_pd_lambda": lambda task: _all(_stable_force_gains, _pose_reference(task)),
    "tick_004": _pose_reference,
}
"""Function kind -> its PRECONDITIONS recipe for the robot of a named task (tick_000_pd's pose
reference is the operational frame's pose at q: on the Panda's model a UR10's q was refused by
Pinocchio, 'wrong argument size', and the campaign stopped)."""


def satisfy_preconditions(fn: str, values: dict, rng: np.random.Generator,
                          keep: tuple[str, ...] = (), task: str | None = None) -> dict:
    """``values`` changed by PRECONDITIONS[fn] (TASK_PRECONDITIONS[fn] for the robot of
    tasks/<task>.toml, where ``task`` is named), except the ports in ``keep`` (a fuzzed port
    stays as drawn: a random N still gets an orthogonal T, a random T is not repaired)."""
    recipe = (TASK_PRECONDITIONS[fn](task) if task is not None and fn in TASK_PRECONDITIONS
              else PRECONDITIONS.get(fn, lambda v, g: v))
    repaired = recipe(values, rng)
    return {name: values[name] if name in keep else repaired[name] for name in values}


def inputs(fn_ports: list[PortInfo], kind: str, count: int, seed: int,
           pairs: tuple[int, ...] = (), fn: str = "", task: str | None = None) -> np.ndarray:
    """count flat input rows of class ``kind``: in every row one port (``random``,
    ``extreme``, ``structured``) or every port (``valid``) is drawn from the class, the others
    valid (a valid q with unit (cos, sin) pairs at ``pairs``, the continuous joints; the
    preconditions of function kind ``fn`` met, ``satisfy_preconditions`` on the robot of
    ``task``, but by the port drawn from another class)."""
    rng = np.random.default_rng(seed)
    rows = np.empty((count, sum(p.size for p in fn_ports)))
    for r in range(count):
        target = rng.integers(len(fn_ports))
        values = {}
        for i, port in enumerate(fn_ports):
            draw = GENERATORS[kind] if (kind == "valid" or i == target) else _valid
            value = draw(port, rng)
            if port.name == "q" and draw is _valid:
                value = _unit_pairs(value, pairs)
            values[port.name] = value
        keep = () if kind == "valid" else (fn_ports[target].name,)
        values = satisfy_preconditions(fn, values, rng, keep, task)
        rows[r] = np.concatenate([_flat(port, values[port.name]) for port in fn_ports])
    return rows


@dataclass
class Result:
    task: str
    function: str
    kind: str
    calls: int
    statuses: dict[int, int]
    failures: list[str]


def driver(task_dir: Path, build_dir: Path) -> Path:
    """The sanitized driver of a task: argv = function index (manifest order), input file,
    output file, row count; built once per source digest."""
    import hashlib

    task = task_dir.name
    manifest = json.loads((task_dir / "manifest.json").read_text())
    names = [spec["c_function"].removesuffix("_eval") for spec in manifest["functions"].values()]
    source = DRIVER.format(
        task=task, functions="".join(FUNCTION.format(index=i, fn=fn) for i, fn in enumerate(names)),
        dispatch="".join(f"  if (which == {i}) return fuzz_{i}(fi, fo, n);\n"
                         for i in range(len(names))))
    digest = hashlib.sha256((source + (task_dir / f"{task}.c").read_text()
                             + " ".join(SANITIZE)).encode()).hexdigest()[:16]
    binary = build_dir / f"fuzz_{task}_{digest}"
    if not binary.exists():
        build_dir.mkdir(parents=True, exist_ok=True)
        c_path = build_dir / f"fuzz_{task}.c"
        c_path.write_text(source)
        subprocess.run(["cc", "-std=c99", *SANITIZE, f"-I{task_dir}", str(c_path),
                        str(task_dir / f"{task}.c"), "-o", str(binary), "-lm"], check=True)
    return binary


def run(task_dir: Path, fn: str, kind: str, count: int, build_dir: Path,
        seed: int = 0) -> Result:
    """Fuzz one function of one generated task with ``count`` rows of class ``kind``."""
    manifest = json.loads((task_dir / "manifest.json").read_text())
    spec = manifest["functions"][fn]
    codes = {int(c) for c in manifest["contract"]["status_codes"]}
    fn_in, fn_out = ports(spec["inputs"]), ports(spec["outputs"])
    pairs = tuple(j["idx_q"] for j in manifest["robot"]["joints"] if j["kind"] == "continuous")
    task = Path(manifest["task"]["file"]).stem
    rows = inputs(fn_in, kind, count, seed, pairs, fn,
                  task if task_file(task).is_file() else None)
    binary = driver(task_dir, build_dir)
    which = list(manifest["functions"]).index(fn)
    src = build_dir / f"{task_dir.name}_{fn}_{kind}.in"
    dst = src.with_suffix(".out")
    rows.tofile(src)
    proc = subprocess.run([str(binary), str(which), str(src), str(dst), str(count)],
                          capture_output=True, text=True, check=False)
    failures = []
    if proc.returncode != 0 or proc.stderr.strip():
        failures.append(f"exit {proc.returncode}: {proc.stderr.strip()[:2000]}")
        return Result(task_dir.name, fn, kind, count, {}, failures)
    width = 1 + sum(p.size for p in fn_out)
    data = np.fromfile(dst).reshape(count, width)
    status, out = data[:, 0].astype(int), data[:, 1:]
    offsets = np.cumsum([0] + [p.size for p in fn_out])
    kept = np.zeros(out.shape[1], bool)
    for p, a in zip(fn_out, offsets, strict=False):
        kept[a:a + p.size] = p.name in REFUSAL_KEEPS
    unknown = sorted(set(status) - codes)
    if unknown:
        failures.append(f"statuses outside the contract: {unknown}")
    accepted = status >= 0
    bad = accepted & ~np.isfinite(out).all(axis=1)
    if bad.any():
        failures.append(f"{bad.sum()} accepted calls with a non-finite output (first row "
                        f"{int(np.flatnonzero(bad)[0])})")
    refused = status < 0
    not_zero = refused & (out[:, ~kept] != 0).any(axis=1)
    if not_zero.any():
        failures.append(f"{not_zero.sum()} refused calls with a nonzero output")
    if (refused[:, None] & ~np.isfinite(out[:, kept])).any():
        failures.append("a refused call with a non-finite kept output")
    columns = {p.name: out[:, a:a + p.size] for p, a in zip(fn_out, offsets, strict=False)}
    entries = {e["name"]: e for e in spec["outputs"]}
    for p in fn_out:
        effort = _effort(p)
        if effort is None:
            continue
        # gravity_in_torque = false: the limits bound the total with the gravity the robot adds
        offset_name = entries[p.name].get("limit_offset")
        offset = columns[offset_name] if offset_name else 0.0
        over = accepted & (np.abs(columns[p.name] + offset) > effort * (1 + 1e-12)).any(axis=1)
        if over.any():
            failures.append(f"{over.sum()} accepted calls with '{p.name}' beyond its effort "
                            "limits")
        # tau_safe likewise (a refusal zeroes g: there tau_safe alone only without an offset)
        rows = accepted if offset_name else np.ones(len(status), bool)
        safe = columns.get("tau_safe")
        if safe is not None and (rows & (np.abs(safe + offset) > effort * (1 + 1e-12)).any(
                axis=1)).any():
            failures.append("'tau_safe' beyond the effort limits")
    values, counts = np.unique(status, return_counts=True)
    return Result(task_dir.name, fn, kind, count,
                  {int(v): int(c) for v, c in zip(values, counts, strict=True)}, failures)


def campaign(tasks: list[str], samples: int, build_dir: Path) -> list[Result]:
    results = []
    for task in tasks:
        task_dir = task_folder(task)  # a user's own task under EXTRA_GENERATED too
        manifest = json.loads((task_dir / "manifest.json").read_text())
        for fn in manifest["functions"]:
            for i, kind in enumerate(CLASSES):
                results.append(run(task_dir, fn, kind, samples, build_dir, seed=i))
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tasks", nargs="*", help="generated task names (default: all)")
    parser.add_argument("--samples", type=int, default=20000, help="rows per function and "
                        "input class")
    parser.add_argument("--build", default=str(ROOT / "build" / "fuzz"))
    args = parser.parse_args(argv)
    tasks = args.tasks or sorted(p.parent.name
                                 for p in (ROOT / "generated").glob("*/manifest.json"))
    results = campaign(tasks, args.samples, Path(args.build))
    calls = sum(r.calls for r in results)
    failed = [r for r in results if r.failures]
    for r in results:
        line = f"{r.task}.{r.function} [{r.kind}] {r.calls} calls, statuses {r.statuses}"
        print(line + ("" if not r.failures else "  FAILED: " + "; ".join(r.failures)))
    print(f"{calls} calls over {len(tasks)} tasks, {len(failed)} failing function/class pairs")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
