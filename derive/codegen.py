"""The one place that writes files: C99 sources, headers and manifest of a task.

Pattern (acados' GenerateContext): derivations only return ``casadi.Function`` objects with
their ports; ``CodegenContext.add`` registers them; ``finalize`` writes into one folder:

- ``<name>.c``         CasADi's CodeGenerator output (post-processed by derive/c_text.py, each
                       step checking that it applied) followed by the typed interface;
- ``<name>.h``         the typed interface an embedder uses: status codes and thresholds (from
                       ``hybridgen.runtime.core.contract``), size macros, the joint table,
                       ``<name>_q_from_angles``, and per function a doc block (each port's
                       shape, storage, unit, frame, paper symbol, equation, checks), port-length
                       macros, the ``_in``/``_out``/``_workspace`` structs and::

    int <name>_<fn>_eval(const <name>_<fn>_in* in, <name>_<fn>_out* out,
                         <name>_<fn>_workspace* work);
    int <name>_<fn>_eval_batch(long n, const <name>_<fn>_in* in, <name>_<fn>_out* out,
                               <name>_<fn>_workspace* work, int* status);

- ``<name>_casadi.h``  CasADi's raw API (``<name>_<fn>(arg, res, iw, w, mem)``, sparsities);
- ``<name>_<fn>.casadi``  each function serialized by ``casadi.Function.save`` (the SX
                       expression the C is generated from, same name, ports and order), for
                       ``casadi.Function.load`` in an OCP (Opti, acados); the raw kernel, so
                       without the typed wrapper's input checks, status codes and clipping
                       (its tau is the law's value before the effort and rate limits);
- ``manifest.json``    every port (shape, storage, unit, frame, symbol, equation, checks), the
                       contract, the joints with their limits, stack use, tool versions, and
                       the sha256 of the three C files and of every export ("files");
- ``manifest.sha256``  the manifest's own sha256 (``runtime.core.integrity``; ``load`` checks
                       both and refuses a mismatch).

The folder is written into a temporary sibling and renamed into place once complete and
checked, so a failed or killed generation leaves the previous one untouched.

Header and typed C come from the jinja2 templates in derive/templates/. The caller owns every
buffer, nothing is allocated; on an error status every output is zero.
"""

from __future__ import annotations

import ctypes
import errno
import importlib.metadata
import json
import math
import os
import secrets
import shutil
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as cs
import jinja2

from hybridgen.runtime.core import contract, integrity
from hybridgen.runtime.core.contract import (
    DT_RANGE,
    NEAR_SINGULAR_THRESHOLD,
    NEAR_SINGULAR_THRESHOLD_SINGLE,
    PIVOT_FLOOR,
    PIVOT_FLOOR_SINGLE,
    PIVOT_THRESHOLD,
    PSD_TOLERANCE,
    SINGULAR_THRESHOLD,
    STATUSES,
    SYMMETRY_TOLERANCE,
    TINY_INPUT,
    TINY_INPUT_SINGLE,
    UNIT_NORM_TOLERANCE,
)

from . import c_text, stack_usage
from . import environment as environment_table
from . import structure as structure_table
from .models import Robot
from .ports import Port
from .schemes import DERIVATIONS
from .surfaces import describe
from .task import Task

TOOLS = ("hybridgen", "casadi", "sympy", "pin", "example-robot-data")
TEMPLATES = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).with_name("templates")),
    undefined=jinja2.StrictUndefined, keep_trailing_newline=True, autoescape=False,
)


def c_comment(text: str) -> str:
    """``text`` safe inside a C block comment: no comment delimiters (``*/``, ``/*``), no
    trigraph (``??/`` splices a line under -std=c99), no line break, ASCII only (a character
    beyond it as its ``\\uXXXX`` name). A URDF's link and joint names and a task's paths are any
    XML or TOML string (a frame named ``tip */ ...`` ended the banner's comment: the generated
    C did not compile, hold-out pass 3)."""
    text = "".join(" " if ord(c) < 32 or ord(c) == 127 else c if ord(c) < 128
                   else f"\\u{ord(c):04x}" for c in text)
    for old, new in (("*/", "* /"), ("/*", "/ *"), ("??", "? ?")):
        while old in text:
            text = text.replace(old, new)
    return text


def c_string(text: str) -> str:
    """``text`` as the body of a C99 string literal: backslash, quote and ``?`` (trigraphs)
    escaped, every byte outside printable ASCII as a three-digit octal escape of its UTF-8
    encoding (the literal's bytes are the name's)."""
    out = []
    for byte in text.encode():
        c = chr(byte)
        if c in '\\"?':
            out.append("\\" + c)
        elif 32 <= byte < 127:
            out.append(c)
        else:
            out.append(f"\\{byte:03o}")
    return "".join(out)


TEMPLATES.filters["c_comment"] = c_comment
TEMPLATES.filters["c_string"] = c_string


def sx_operation_count(fn: cs.Function) -> int:
    """Number of arithmetic operations in an SX function's algorithm (inputs, outputs and
    constants excluded)."""
    skip = {cs.OP_INPUT, cs.OP_OUTPUT, cs.OP_CONST, cs.OP_PARAMETER}
    return sum(1 for k in range(fn.n_instructions()) if fn.instruction_id(k) not in skip)


def tool_versions() -> dict[str, str]:
    return {tool: importlib.metadata.version(tool) for tool in TOOLS}


def _shape(sp: cs.Sparsity, matrix: bool = False) -> list[int]:
    """Manifest shape: [n] for a column vector, [rows, cols] otherwise and for a ``matrix``
    port (``Port.matrix``: N is 6 x r also for r = 1)."""
    return [sp.size1()] if sp.size2() == 1 and not matrix else [sp.size1(), sp.size2()]


def _c_limit(x: float | None, unbounded: str) -> str:
    """A limit as a C99 constant expression; None (no limit) as ``unbounded`` (+-INFINITY)."""
    return unbounded if x is None else repr(float(x))


@dataclass(frozen=True)
class Registered:
    fn: cs.Function  # renamed to "<task>_<fn>"
    short: str
    ports: Mapping[str, Port]
    module: str
    safe: cs.Function | None = None  # "<task>_<fn>_safe"(q, q_dot) -> tau_safe, for refusals


def _safe_kernel(fn: cs.Function, ports: Mapping[str, Port]) -> cs.Function | None:
    """The sub-kernel (q, q_dot) -> the ``safe`` output of ``fn`` (the same expression; it
    depends on q and q_dot only, which Signature checked), evaluated by the wrapper on a
    refusal so that ``tau_safe`` is filled even where the main kernel cannot run. Where a
    torque command is rate-limited and its limits bound the total with an offset (a
    torque_rate_limit with gravity_in_torque = false), the offset g(q) too: the wrapper clips
    tau_safe to tau_prev +- r dt, then to -L - g .. L - g again (a tau_prev beyond that box
    pulled tau_safe out of it: 942 N m on a 30 N m joint, hold-out pass 3)."""
    safe = [k for k in range(fn.n_out()) if ports[fn.name_out(k)].safe]
    if not safe:
        return None
    ins = fn.sx_in()
    outs = fn.call(ins)
    iq, iv = fn.index_in("q"), fn.index_in("q_dot")
    chosen = [safe[0]] + [fn.index_out(p.limit_offset) for p in ports.values()
                          if p.saturate and p.rate_limit is not None and p.limit_offset][:1]
    return cs.Function(f"{fn.name()}_safe", [ins[iq], ins[iv]], [outs[k] for k in chosen],
                       ["q", "q_dot"], [fn.name_out(k) for k in chosen], {"cse": True})


class CodegenContext:
    """Collects the functions of one task and writes them (``finalize``).

    ``robot`` (the manifest's "robot" entry: nq, nv, joints with limits) and ``contact_rank``
    size the header's macros and joint table."""

    def __init__(self, name: str, banner: str, manifest_header: Mapping[str, Any]):
        self.name = name
        self.banner = banner
        self.manifest_header = dict(manifest_header)
        self.functions: list[Registered] = []

    def add(self, fn: cs.Function, ports: Mapping[str, Port], module: str) -> None:
        """Register ``fn`` (named after its content, e.g. "dynamics") as ``<task>_<fn>``."""
        for kind, names in (("input", fn.name_in()), ("output", fn.name_out())):
            for port in names:
                if port not in ports:
                    raise KeyError(f"{fn.name()}: port '{port}' has no documentation")
                wrong = set(ports[port].checks) - set(contract.PORT_CHECKS[kind])
                if wrong:
                    raise ValueError(f"{fn.name()}: {kind} '{port}' cannot have the checks "
                                     f"{sorted(wrong)}")
        ins = fn.sx_in()
        renamed = cs.Function(
            f"{self.name}_{fn.name()}", ins, fn.call(ins), fn.name_in(), fn.name_out(),
            {"cse": True},
        )
        self.functions.append(Registered(renamed, fn.name(), ports, module,
                                         _safe_kernel(renamed, ports)))

    # --- writing ----------------------------------------------------------------------------

    def finalize(self, out_dir: str | Path) -> Path:
        """Write the task folder ``out_dir`` (``<name>.c``, ``.h``, ``_casadi.h``,
        ``<name>_<fn>.casadi``, ``manifest.json`` with their sha256 and ``manifest.sha256``,
        see ``runtime.core.integrity``) as one step: everything is written into a temporary
        sibling folder, checked (every file there, the manifest parses, the digests match) and
        only then put in place of ``out_dir`` by a rename (an atomic exchange where the system
        has one). A failure or a kill at any point before leaves the old folder as it was."""
        out = Path(out_dir)
        if out.is_symlink():
            out = out.resolve()  # replace the folder the link names, keep the link
        _check_replaceable(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh_sibling(out, "tmp")
        try:
            self._write_folder(tmp)
            integrity.verified_manifest(tmp)
            _fsync(tmp)
            _replace_folder(tmp, out)
        finally:
            if tmp.exists():  # the failed new folder, or the old one after an exchange
                shutil.rmtree(tmp)
        return out

    def _write_folder(self, out: Path) -> None:
        """Write the task's files into ``out`` (a fresh, empty folder)."""
        casadi_c, casadi_h = self._casadi_sources()
        entry_points = [reg.fn.name() for reg in self.functions]
        casadi_c = c_text.single_precision_hook(
            c_text.hoist_io_pointers(c_text.inline_min_max(
                c_text.void_unused_parameters(casadi_c, entry_points))),
            {"FLOOR": (PIVOT_FLOOR, PIVOT_FLOOR_SINGLE),
             "ORTHOGONALITY_TOLERANCE": (contract.ORTHOGONALITY_TOLERANCE,
                                         contract.ORTHOGONALITY_TOLERANCE_SINGLE),
             **({"STEP_TOLERANCE": (step["double"], step["single"])} if (
                 step := self.manifest_header.get("environment", {}).get(
                     "gauss_newton_step_tolerance")) else {})})
        context = self._context()
        c_code = self._comment_banner() + casadi_c + "\n" + self._render("task_typed.c.j2",
                                                                          context)
        _write_synced(out / f"{self.name}.c", c_code)
        _write_synced(out / f"{self.name}_casadi.h",
                      self._render("task_casadi.h.j2", {**context, "casadi_header": casadi_h}))
        (out / f"{self.name}.h").write_text(self._render("task.h.j2", context))
        stack = stack_usage.measure(out / f"{self.name}.c", out,
                                    {reg.fn.name(): f"{reg.fn.name()}_eval"
                                     for reg in self.functions})
        context = self._context(stack)
        _write_synced(out / f"{self.name}.h", self._render("task.h.j2", context))
        for reg in self.functions:
            path = out / integrity.CASADI_EXPORT.format(self.name, reg.short)
            reg.fn.save(str(path))
            _fsync(path)
        manifest = self.manifest(stack, integrity.files_entry(
            self.name, out, [reg.short for reg in self.functions]))
        text = json.dumps(manifest, indent=2, ensure_ascii=False) + "\n"
        _write_synced(out / integrity.MANIFEST, text)
        _write_synced(out / integrity.MANIFEST_DIGEST,
                      integrity.digest_line(text.encode("utf-8")))

    def _render(self, template: str, context: Mapping[str, Any]) -> str:
        return TEMPLATES.get_template(template).render(**context)

    def _casadi_sources(self) -> tuple[str, str]:
        gen = cs.CodeGenerator(
            self.name, {"with_header": True, "prefix": f"{self.name}_", "verbose": False}
        )
        for reg in self.functions:
            gen.add(reg.fn)
            if reg.safe is not None:
                gen.add(reg.safe)
        with tempfile.TemporaryDirectory() as tmp:
            gen.generate(tmp + "/")
            c_code = Path(tmp, f"{self.name}.c").read_text()
            h_code = Path(tmp, f"{self.name}.h").read_text()
        return c_code, h_code

    def _comment_banner(self) -> str:
        return "/* " + "\n * ".join(c_comment(line) for line in self.banner.split("\n")) + "\n */\n"

    @staticmethod
    def _ports(reg: Registered, inputs: bool) -> list[tuple[str, cs.Sparsity, Port]]:
        """(name, sparsity, documentation) of each input or output, in call order."""
        fn = reg.fn
        if inputs:
            return [(fn.name_in(k), fn.sparsity_in(k), reg.ports[fn.name_in(k)])
                    for k in range(fn.n_in())]
        return [(fn.name_out(k), fn.sparsity_out(k), reg.ports[fn.name_out(k)])
                for k in range(fn.n_out())]

    def _continuous(self) -> bool:
        """Whether the robot has a continuous joint (q then holds (cos, sin) pairs)."""
        joints = self.manifest_header.get("robot", {}).get("joints", [])
        return any(j["kind"] == "continuous" for j in joints)

    def _port_context(self, reg: Registered, inputs: bool) -> list[dict[str, Any]]:
        result = []
        macros: set[str] = set()
        for name, sp, port in self._ports(reg, inputs):
            macro = f"{reg.fn.name()}_{'IN' if inputs else 'OUT'}_{name}".upper()
            if macro in macros:
                raise ValueError(f"{reg.fn.name()}: ports collide in the macro {macro}")
            macros.add(macro)
            shape = _shape(sp, port.matrix)
            result.append({
                "name": name, "numel": sp.numel(), "rows": sp.size1(),
                "cols": sp.size2() if len(shape) == 2 else None,
                "shape_text": "x".join(str(s) for s in shape) + (
                    ", column-major" if len(shape) == 2 else ""),
                "macro": macro,
                "unit": port.unit, "frame": port.frame,
                "symbol": c_text.ascii(port.symbol), "equation": c_text.ascii(port.equation),
                "description": port.description, "checks": ", ".join(port.checks),
                "symmetric": port.symmetric, "positive": port.positive, "pivot": port.pivot,
                "nonnegative": port.nonnegative, "range": port.range, "psd": port.psd,
                "lower": repr(float(port.bounds[0])) if port.bounds else None,
                "upper": repr(float(port.bounds[1])) if port.bounds else None,
                "unit_pairs": inputs and name == "q" and self._continuous(),
                "spd": port.spd, "identity_plus_spd": port.identity_plus_spd,
                "condition": port.condition, "residual": port.residual,
                "tolerance": repr(float(port.tolerance)) if port.tolerance is not None else None,
                "margin": port.margin,
                "converged": port.converged, "saturate": port.saturate, "safe": port.safe,
                "limits": [_c_limit(None if x == float("inf") else x, "INFINITY")
                           for x in port.limits],
                "rate_limit": None if port.rate_limit is None else repr(port.rate_limit),
                "limit_offset": port.limit_offset,
                "exponent": repr(port.exponent),
                "near_singular": repr(contract.near_singular_threshold(port.exponent)),
                "near_singular_single": repr(
                    contract.near_singular_threshold_single(port.exponent)),
            })
        return result

    def _context(self, stack: stack_usage.StackUsage | None = None) -> dict[str, Any]:
        if "robot" not in self.manifest_header:
            raise ValueError(f"{self.name}: the manifest header needs a 'robot' entry "
                             "(codegen.robot_entry): the header's sizes and joints come from it")
        robot = self.manifest_header["robot"]
        functions: list[dict[str, Any]] = []
        for reg in self.functions:
            fn = reg.fn
            c_eval = f"{fn.name()}_eval"
            bytes_ = stack.bytes[c_eval] if stack is not None else None
            outputs = self._port_context(reg, False)
            inputs = self._port_context(reg, True)
            safe = reg.safe
            kernels = [fn] + ([safe] if safe is not None else [])
            functions.append({
                "name": reg.short, "c_name": fn.name(), "c_eval": c_eval, "module": reg.module,
                "signature": f"({', '.join(fn.name_in())}) -> ({', '.join(fn.name_out())})",
                "inputs": inputs,
                "outputs": outputs,
                # a positive (degraded) status is possible: the batch returns the largest code
                # where none is negative (the same rule; the loop is simpler where it is not)
                "degrades": any(p["converged"] or p["pivot"] or p["saturate"] or p["residual"]
                                or p["margin"] for p in outputs),
                "safe": None if safe is None else {
                    "c_name": safe.name(),
                    "output": next(p["name"] for p in outputs if p["safe"]),
                    "q": next(p for p in inputs if p["name"] == "q"),
                    "q_dot": next(p for p in inputs if p["name"] == "q_dot"),
                    # the rate limit of the torque command: tau_safe is clipped to it too
                    "rate_limit": next((p["rate_limit"] for p in outputs if p["rate_limit"]),
                                       None),
                    "dt": next((p for p in inputs if p["name"] == "dt"), None),
                    # the offset the safe kernel also returns (``_safe_kernel``), or None
                    "offset": safe.name_out(1) if safe.n_out() > 1 else None},
                # one workspace serves both kernels
                "sz_arg": max(int(k.sz_arg()) for k in kernels),
                "sz_res": max(int(k.sz_res()) for k in kernels),
                "sz_iw": max(int(k.sz_iw()) for k in kernels),
                "sz_w": max(int(k.sz_w()) for k in kernels),
                "stack_text": f"<= {bytes_} bytes" if bytes_ is not None else "not measured",
            })
        ports = [p for f in functions for p in f["inputs"]]
        return {
            "task": self.name, "TASK": self.name.upper(), "banner": self._comment_banner(),
            "functions": functions, "statuses": STATUSES, "checks": contract.CHECKS,
            "pivot_threshold": repr(PIVOT_THRESHOLD),
            "singular_threshold": repr(SINGULAR_THRESHOLD),
            "near_singular_threshold": repr(NEAR_SINGULAR_THRESHOLD),
            "near_singular_threshold_single": repr(NEAR_SINGULAR_THRESHOLD_SINGLE),
            "unit_norm_tolerance": repr(UNIT_NORM_TOLERANCE),
            "uses_safe": any(f["safe"] is not None for f in functions),
            "symmetry_tolerance": repr(SYMMETRY_TOLERANCE),
            "uses_positive": any(p["positive"] for p in ports),
            "uses_nonnegative": any(p["nonnegative"] for p in ports),
            "uses_range": any(p["range"] for p in ports),
            "uses_psd": any(p["psd"] for p in ports),
            "uses_unit_pairs": any(p["unit_pairs"] for p in ports),
            "psd_tolerance": repr(PSD_TOLERANCE), "tiny_input": repr(TINY_INPUT),
            "tiny_input_single": repr(TINY_INPUT_SINGLE),
            "dt_min": repr(DT_RANGE[0]), "dt_max": repr(DT_RANGE[1]),
            "uses_symmetric": any(p["symmetric"] for p in ports),
            "uses_spd": any(p["spd"] or p["identity_plus_spd"] or p["psd"] for p in ports),
            "nq": robot["nq"], "nv": robot["nv"],
            "frame": robot["frame"], "robot_source": robot["source"],
            "joints": [{**j, "lower": _c_limit(j["limits"]["lower"], "-INFINITY"),
                        "upper": _c_limit(j["limits"]["upper"], "INFINITY"),
                        "velocity": _c_limit(j["limits"]["velocity"], "INFINITY"),
                        "effort": _c_limit(j["limits"]["effort"], "INFINITY")}
                       for j in robot["joints"]],
            "contact_rank": self.manifest_header.get("contact", {}).get("rank"),
            "stack": {"compiler": stack.compiler if stack else "no compiler (not measured)",
                      "chain": "_eval -> <task>_<fn> -> casadi_f<k> -> helper, or _eval -> "
                               "checks, _refuse -> <task>_<fn>_safe -> casadi_f<m> -> helper",
                      "libm_margin": stack_usage.LIBM_STACK_MARGIN},
        }

    # --- manifest ---------------------------------------------------------------------------

    def _port_entries(self, reg: Registered, inputs: bool) -> list[dict[str, Any]]:
        return [
            {
                "name": name,
                "shape": _shape(sp, port.matrix),
                "storage": "column-major",
                "unit": port.unit,
                "symbol": port.symbol,
                "equation": port.equation,
                "description": port.description,
                "frame": port.frame,
                "checks": list(port.checks),
                **({"limits": [x if x != float("inf") else None for x in port.limits],
                    "rate_limit": port.rate_limit} if port.saturate else {}),
                **({"limit_offset": port.limit_offset} if port.limit_offset else {}),
                **({"bounds": list(port.bounds)} if port.bounds else {}),
                **({"tolerance": port.tolerance} if port.residual else {}),
                **({"amplification_exponent": port.exponent,
                    "near_singular_threshold": contract.near_singular_threshold(port.exponent),
                    "near_singular_threshold_single":
                        contract.near_singular_threshold_single(port.exponent)}
                   if port.pivot else {}),
            }
            for name, sp, port in self._ports(reg, inputs)
        ]

    def manifest(self, stack: stack_usage.StackUsage | None = None,
                 files: Mapping[str, Mapping[str, str]] | None = None) -> dict[str, object]:
        """The manifest; ``files`` is its "files" entry with the sha256 of each C file and
        CasADi export (``integrity.files_entry``), names only where not given."""
        functions: dict[str, object] = {}
        for reg in self.functions:
            fn = reg.fn
            sizes = (fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())
            functions[reg.short] = {
                "c_function": f"{fn.name()}_eval",
                "casadi_function": fn.name(),
                "derived_in": reg.module,
                "sx_operations": sx_operation_count(fn),
                "casadi_work": dict(zip(("sz_arg", "sz_res", "sz_iw", "sz_w"),
                                        (int(s) for s in sizes), strict=True)),
                "stack_bytes": stack.bytes[f"{fn.name()}_eval"] if stack else None,
                "inputs": self._port_entries(reg, True),
                "outputs": self._port_entries(reg, False),
            }
        return {
            **self.manifest_header,
            "tools": tool_versions(),
            "contract": contract.manifest_entry(),
            "files": dict(files) if files is not None else {
                role: {"name": name} for role, name in integrity.file_names(
                    self.name, [reg.short for reg in self.functions]).items()},
            "stack_usage": {"compiler": stack.compiler if stack else None,
                            "method": "the _eval frame plus the larger of two sums of "
                                      "-fstack-usage frames: <task>_<fn> -> casadi_f<k> -> "
                                      "largest helper, and every typed helper + _refuse -> "
                                      "<task>_<fn>_safe -> casadi_f<m> -> largest helper",
                            "covers": "the generated code's frames (stack_bytes per "
                                      "function); not libm's (sin, cos, atan2, sqrt, exp): "
                                      "add libm_margin_bytes",
                            "libm_margin_bytes": stack_usage.LIBM_STACK_MARGIN},
            "functions": functions,
        }


def _limits(model: Any, joint: Any) -> dict[str, float | None]:
    """The URDF's limits of one joint as Pinocchio holds them; None where there is none: the
    position of a continuous joint (its q entries are cos and sin), a position range with
    lower >= upper, a velocity or effort limit of 0 (URDFs written without limits) and any
    infinite one (Pinocchio's for a joint without a <limit> tag, which the C joint table
    printed as the undeclared identifier ``inf``)."""
    lower: float | None = float(model.lowerPositionLimit[joint.idx_q])
    upper: float | None = float(model.upperPositionLimit[joint.idx_q])
    if (joint.kind == "continuous" or not lower < upper  # type: ignore[operator]
            or not (math.isfinite(lower) and math.isfinite(upper))):  # type: ignore[arg-type]
        lower = upper = None
    velocity = float(model.velocityLimit[joint.idx_v])
    effort = float(model.effortLimit[joint.idx_v])
    return {"lower": lower, "upper": upper,
            "velocity": velocity if 0 < velocity < math.inf else None,
            "effort": effort if 0 < effort < math.inf else None}


def robot_entry(robot: Robot, source: str) -> dict[str, Any]:
    """The manifest's "robot" entry, from which the header's sizes and joint table come."""
    return {
        "source": source,
        "model_sha256": robot.model_hash,
        "frame": robot.frame,
        "nq": robot.nq,
        "nv": robot.nv,
        "gravity": [float(x) for x in robot.model.gravity.linear],
        "joints": [
            {"name": j.name, "kind": j.kind, "axis": list(j.axis), "idx_q": j.idx_q,
             "idx_v": j.idx_v, "unit": j.unit, "limits": _limits(robot.model, j)}
            for j in robot.joints
        ],
    }


# --- replacing a task folder (finalize) ---------------------------------------------------------


def _check_replaceable(out: Path) -> None:
    """Refuse to replace anything but a task folder: a file, or a non-empty folder without a
    manifest (``--out .`` must not delete a working directory)."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} exists and is not a folder: refusing to replace it")
    if out.is_dir() and not (out / integrity.MANIFEST).is_file() and any(out.iterdir()):
        raise FileExistsError(f"{out} is a non-empty folder without {integrity.MANIFEST}, not a "
                              "task folder: refusing to replace it")


def _fresh_sibling(out: Path, kind: str) -> Path:
    """A new, empty folder ``.<name>.<kind>-<random>`` next to ``out`` (same file system, so a
    rename moves it; created with the usual mode, unlike mkdtemp's 0700)."""
    while True:
        path = out.parent / f".{out.name}.{kind}-{secrets.token_hex(4)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue


def _write_synced(path: Path, text: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _fsync(path: Path) -> None:
    """Flush a file, or a folder's entries (its files are flushed as they are written)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where the system or
    the file system has no such call (nothing moved then)."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _replace_folder(new: Path, target: Path) -> None:
    """Put the folder ``new`` at ``target``. Where ``target`` exists: exchange the two (after
    which ``new`` holds the old folder, for the caller to remove), else move the old folder
    aside, rename the new one in and only then delete the old one (moved back if the rename
    fails)."""
    if not target.exists():
        os.rename(new, target)
        _fsync(target.parent)
        return
    if _exchange(new, target):
        _fsync(target.parent)
        return
    aside = _fresh_sibling(target, "old")
    os.rename(target, aside / target.name)
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(aside / target.name, target)
        aside.rmdir()
        raise
    _fsync(target.parent)
    shutil.rmtree(aside)


def generate(task: Task, out_dir: str | Path) -> Path:
    """Derive every function the task lists and write the task folder ``out_dir`` (replaced as
    one step by ``CodegenContext.finalize``: a failure leaves the old folder untouched)."""
    robot = task.robot
    derivations = [DERIVATIONS[short] for short in task.functions]
    modules = sorted({d.module for d in derivations})
    banner = (
        f"{task.name}: generated by hybridgen {importlib.metadata.version('hybridgen')} from "
        f"{task.file_name or 'the command line'} "
        f"(robot {task.robot_source}, frame {robot.frame}).\n"
        f"Derived in {', '.join(modules)}; emitted by CasADi "
        f"{importlib.metadata.version('casadi')}.\n"
        "Do not edit: regenerate with `make codegen`."
    )
    header = {
        "task": {
            "name": task.name,
            "file": task.file_name,
            "description": task.description,
            "sha256": task.digest,
        },
        "robot": robot_entry(robot, task.robot_source),
    }
    if task.contact is not None:
        c = task.contact
        entry: dict[str, Any] = {"kind": c.kind, "rank": c.rank,
                                 "coordinates": "LOCAL_WORLD_ALIGNED at the operational frame, "
                                                "linear first"}
        if c.kind == "vertices":
            if c.positions is None or c.normals is None:
                raise ValueError(f"{task.name}: a vertex contact without positions or normals")
            entry["vertices"] = [{"position": [float(x) for x in p], "normal":
                                  [float(x) for x in n]}
                                 for p, n in zip(c.positions, c.normals, strict=True)]
        elif c.vectors is not None:
            entry["frame"] = c.frame
            entry[c.kind] = [[float(x) for x in col] for col in c.vectors.T]
        header["contact"] = entry
    if task.surface is not None:
        header["surface"] = describe(task.surface)
    if task.environment is not None:
        from .schemes.dynamic_environment import (
            GAUSS_NEWTON_TOLERANCE,
            STEP_ROUNDINGS,
            step_tolerance_single,
        )

        header["environment"] = {
            **environment_table.describe(task.environment),
            "gauss_newton_step_tolerance": {
                "double": GAUSS_NEWTON_TOLERANCE,
                "single": step_tolerance_single(task.environment),
                "rule": f"single: {STEP_ROUNDINGS} FLT_EPSILON max over the domain of (|s| + "
                        "|Gamma(s)| / sigma_min(Gamma_s)), the float fit's rounding floor"}}
    if task.grasp is not None:
        g = task.grasp
        header["grasp"] = {
            "fingertips": list(g.fingertips),
            "contacts": g.contacts.tolist(), "normals": g.normals.tolist(),
            "tool": g.tool.tolist(), "mass": g.mass, "inertia": g.inertia.tolist(),
            "frame": "object frame at the centre of mass",
        }
    if task.workcell is not None:
        header["workcell"] = task.workcell.describe()
    if task.structure is not None:
        header["structure"] = structure_table.describe(task.structure)
    ctx = CodegenContext(task.name, banner, header)
    for d in derivations:
        d.requires(task)
    for d in derivations:
        derived = d.build(task)
        ctx.add(derived.fn, derived.ports, d.module)
    return ctx.finalize(out_dir)
