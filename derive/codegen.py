"""The one place that writes files: C99 sources, header and manifest of a task.

Pattern (acados' GenerateContext): derivations only return ``casadi.Function`` objects;
``CodegenContext.add`` registers them with their port documentation; ``finalize`` writes
``<name>.c``, ``<name>.h`` and ``manifest.json`` into one folder.

The C consists of CasADi's CodeGenerator output (entry points ``<name>_<fn>``, ``_work``,
``_sparsity_*``...) and, on top, a typed interface per function written here::

    int <name>_<fn>_eval(const <name>_<fn>_in* in, <name>_<fn>_out* out,
                         <name>_<fn>_workspace* work);
    int <name>_<fn>_eval_batch(long n, const <name>_<fn>_in* in, <name>_<fn>_out* out,
                               <name>_<fn>_workspace* work, int* status);

``_in``/``_out`` are structs of fixed-size dense column-major arrays, ``_workspace`` holds CasADi's
work vectors, sized at generation time: the caller owns every buffer, nothing is allocated.
Status: 0 ok, < 0 error (``hybridgen.runtime.core.contract``); on error every output is zero.

CasADi's output is post-processed in three ways only: a banner naming the task and the derive
modules; ``(void)`` casts for the parameters CasADi leaves unused, so that the file compiles
under ``-std=c99 -pedantic -Wall -Wextra -Werror``; and CasADi's ``casadi_fmax``/``casadi_fmin``
helpers written as comparisons with C99's NaN rule instead of calls to libm's fmax/fmin, which
compilers inline only under -ffinite-math-only (the pivot guards use one or two per Cholesky
pivot: about 70 calls in ``decoupled_control``, 6 % of its time; docs/performance.md).
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as cs

from hybridgen.runtime.core import contract
from hybridgen.runtime.core.contract import PIVOT_THRESHOLD, STATUSES, SYMMETRY_TOLERANCE

from .ports import Port
from .schemes import DERIVATIONS
from .surfaces import describe
from .task import Task

TOOLS = ("hybridgen", "casadi", "sympy", "pin", "example-robot-data")


def sx_operation_count(fn: cs.Function) -> int:
    """Number of arithmetic operations in an SX function's algorithm (inputs, outputs and
    constants excluded)."""
    skip = {cs.OP_INPUT, cs.OP_OUTPUT, cs.OP_CONST, cs.OP_PARAMETER}
    return sum(1 for k in range(fn.n_instructions()) if fn.instruction_id(k) not in skip)


def tool_versions() -> dict[str, str]:
    return {tool: importlib.metadata.version(tool) for tool in TOOLS}


def _shape(sp: cs.Sparsity) -> list[int]:
    """Manifest shape: [n] for a column vector, [rows, cols] otherwise."""
    return [sp.size1()] if sp.size2() == 1 else [sp.size1(), sp.size2()]


@dataclass(frozen=True)
class Registered:
    fn: cs.Function  # renamed to "<task>_<fn>"
    short: str
    ports: Mapping[str, Port]
    module: str


_FUNC_DEF = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[\w \*]*?\b\w+\(([^;(){}]*)\)\s*\{\s*$")


_LIBM_MINMAX = {
    "  return fmax(x, y);": "  return (x > y || y != y) ? x : y; /* fmax: a NaN argument loses */",
    "  return fmin(x, y);": "  return (x < y || y != y) ? x : y; /* fmin: a NaN argument loses */",
}


def _inline_min_max(code: str) -> str:
    """CasADi's casadi_fmax/casadi_fmin bodies without the libm call (same results: C99
    fmax/fmin return the other argument when one is NaN)."""
    for call, inline in _LIBM_MINMAX.items():
        code = code.replace(call, inline)
    return code


def _void_unused_parameters(code: str) -> str:
    """Insert ``(void)p;`` at the top of each C function body for parameters it never uses."""
    lines = code.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        match = _FUNC_DEF.match(line)
        i += 1
        if not match or match.group(1).strip() in ("", "void"):
            continue
        depth, j = 1, i
        while j < len(lines) and depth > 0:
            depth += lines[j].count("{") - lines[j].count("}")
            j += 1
        body = "\n".join(lines[i:j])
        names = [re.findall(r"\w+", p)[-1] for p in match.group(1).split(",")]
        unused = [n for n in names if not re.search(rf"\b{n}\b", body)]
        if unused:
            out.append("  " + " ".join(f"(void){n};" for n in unused))
    return "\n".join(out)


class CodegenContext:
    """Collects the functions of one task and writes them (``finalize``)."""

    def __init__(self, name: str, banner: str, manifest_header: Mapping[str, object]):
        self.name = name
        self.banner = banner
        self.manifest_header = dict(manifest_header)
        self.functions: list[Registered] = []

    def add(self, fn: cs.Function, ports: Mapping[str, Port], module: str) -> None:
        """Register ``fn`` (named after its content, e.g. "dynamics") as ``<task>_<fn>``."""
        for port in list(fn.name_in()) + list(fn.name_out()):
            if port not in ports:
                raise KeyError(f"{fn.name()}: port '{port}' has no documentation")
        ins = fn.sx_in()
        renamed = cs.Function(
            f"{self.name}_{fn.name()}", ins, fn.call(ins), fn.name_in(), fn.name_out(),
            {"cse": True},
        )
        self.functions.append(Registered(renamed, fn.name(), ports, module))

    # --- writing ----------------------------------------------------------------------------

    def finalize(self, out_dir: str | Path) -> Path:
        """Write ``<out_dir>/<name>.c``, ``.h`` and ``manifest.json``; returns ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        c_code, h_code = self._casadi_sources()
        (out / f"{self.name}.c").write_text(self._c_file(c_code))
        (out / f"{self.name}.h").write_text(self._h_file(h_code))
        manifest = json.dumps(self.manifest(), indent=2, ensure_ascii=False)
        (out / "manifest.json").write_text(manifest + "\n")
        return out

    def _casadi_sources(self) -> tuple[str, str]:
        gen = cs.CodeGenerator(
            self.name, {"with_header": True, "prefix": f"{self.name}_", "verbose": False}
        )
        for reg in self.functions:
            gen.add(reg.fn)
        with tempfile.TemporaryDirectory() as tmp:
            gen.generate(tmp + "/")
            c_code = Path(tmp, f"{self.name}.c").read_text()
            h_code = Path(tmp, f"{self.name}.h").read_text()
        return c_code, h_code

    def _comment_banner(self) -> str:
        return "/* " + "\n * ".join(self.banner.split("\n")) + "\n */\n"

    def _c_file(self, casadi_c: str) -> str:
        typed = [
            f'#include "{self.name}.h"', "",
            "/* ---- hybridgen typed interface ---- */",
            "#ifdef __FAST_MATH__",
            '#error "-ffast-math breaks isfinite(), on which the NaN/Inf guards below rely"',
            "#endif", "",
            "/* 1 if x[0..n) are all finite: x * 0 is 0 for a finite x and NaN for Inf or NaN;",
            "   two branch-free sums instead of one test and branch per entry. */",
            f"static int {self.name}_finite(const casadi_real* x, int n) {{",
            "  int k;",
            "  casadi_real s0 = 0, s1 = 0;",
            "  for (k = 0; k + 1 < n; k += 2) { s0 += x[k] * 0; s1 += x[k + 1] * 0; }",
            "  if (k < n) s0 += x[k] * 0;",
            "  return s0 + s1 == 0;",
            "}", "",
        ]
        ports = [port for reg in self.functions for _, _, port in self._ports(reg, True)]
        if any(port.positive for port in ports):
            typed += [
                "/* 1 if x[0..n) are all > 0 (NaN is not). */",
                f"static int {self.name}_positive(const casadi_real* x, int n) {{",
                "  int k, ok = 1;",
                "  for (k = 0; k < n; ++k) ok &= x[k] > 0;",
                "  return ok;",
                "}", "",
            ]
        if any(port.symmetric for port in ports):
            typed += [
                f"/* 1 if the n x n column-major a is symmetric: relative "
                f"{SYMMETRY_TOLERANCE!r} per entry pair. */",
                f"static int {self.name}_symmetric(const casadi_real* a, int n) {{",
                "  int i, j, ok = 1;",
                "  for (j = 0; j < n; ++j)",
                "    for (i = j + 1; i < n; ++i)",
                f"      ok &= fabs(a[i + n * j] - a[j + n * i]) <= {SYMMETRY_TOLERANCE!r} * "
                "(fabs(a[i + n * j]) + fabs(a[j + n * i]));",
                "  return ok;",
                "}", "",
            ]
        for reg in self.functions:
            typed.append(self._typed_definitions(reg))
        return (
            self._comment_banner()
            + _inline_min_max(_void_unused_parameters(casadi_c))
            + "\n"
            + "\n".join(typed)
        )

    def _h_file(self, casadi_h: str) -> str:
        guard = f"{self.name.upper()}_H"
        decl = [f"#ifndef {guard}", f"#define {guard}", "", "#include <stddef.h>", ""]
        decl.append(casadi_h)
        decl.append("#ifdef __cplusplus\nextern \"C\" {\n#endif\n")
        decl.append("/* ---- hybridgen typed interface ---- */")
        decl.append("/* Status codes of every *_eval function (< 0: error, outputs zero). */")
        for status in STATUSES:
            decl.append(f"#define {self.name.upper()}_STATUS_{status.label} ({status.code})"
                        f"  /* {status.meaning} */")
        decl.append("")
        for reg in self.functions:
            decl.append(self._typed_declarations(reg))
        decl.append("#ifdef __cplusplus\n} /* extern \"C\" */\n#endif\n")
        decl.append(f"#endif /* {guard} */")
        return self._comment_banner() + "\n".join(decl) + "\n"

    @staticmethod
    def _ports(reg: Registered, inputs: bool) -> list[tuple[str, cs.Sparsity, Port]]:
        """(name, sparsity, documentation) of each input or output, in call order."""
        fn = reg.fn
        if inputs:
            return [(fn.name_in(k), fn.sparsity_in(k), reg.ports[fn.name_in(k)])
                    for k in range(fn.n_in())]
        return [(fn.name_out(k), fn.sparsity_out(k), reg.ports[fn.name_out(k)])
                for k in range(fn.n_out())]

    def _members(self, reg: Registered, inputs: bool) -> list[tuple[str, int, str]]:
        """(name, number of elements, C comment) of each struct member."""
        result = []
        for name, sp, port in self._ports(reg, inputs):
            shape = "x".join(str(s) for s in _shape(sp))
            result.append((name, sp.numel(), f"{name}[{shape}] {port.description} [{port.unit}]"))
        return result

    def _typed_declarations(self, reg: Registered) -> str:
        f = reg.fn.name()
        signature = f"({', '.join(reg.fn.name_in())}) -> ({', '.join(reg.fn.name_out())})"
        lines = [f"/* {f}{signature}; derived in {reg.module}."]
        lines.append("   Arrays are dense, column-major. */")
        for kind, inputs in (("in", True), ("out", False)):
            lines.append("typedef struct {")
            for name, numel, doc in self._members(reg, inputs):
                lines.append(f"  casadi_real {name}[{numel}];  /* {doc} */")
            lines.append(f"}} {f}_{kind};")
        lines += [
            "typedef struct {",
            f"  const casadi_real* arg[{f}_SZ_ARG];",
            f"  casadi_real* res[{f}_SZ_RES];",
            f"  casadi_int iw[{f}_SZ_IW + 1];",
            f"  casadi_real w[{f}_SZ_W + 1];",
            f"}} {f}_workspace;",
            f"/* Evaluate {f}; returns a {self.name.upper()}_STATUS_* code. */",
            f"int {f}_eval(const {f}_in* in, {f}_out* out, {f}_workspace* work);",
            "/* Evaluate n stacked inputs; status[k] (if status != NULL) per input; returns the",
            "   most negative status. */",
            f"int {f}_eval_batch(long n, const {f}_in* in, {f}_out* out, {f}_workspace* work,"
            " int* status);",
            f"/* sizeof of {f}_in (which = 0), {f}_out (1), {f}_workspace (2); 0 otherwise. */",
            f"size_t {f}_sizeof(int which);",
            "",
        ]
        return "\n".join(lines)

    def _typed_definitions(self, reg: Registered) -> str:
        f = reg.fn.name()
        ins = self._members(reg, True)
        outs = self._members(reg, False)
        st = self.name.upper() + "_STATUS_"
        lines = [f"static void {f}_zero({f}_out* out) {{", "  int k;"]
        for name, numel, _ in outs:
            lines.append(f"  for (k = 0; k < {numel}; ++k) out->{name}[k] = 0;")
        lines += ["}", ""]
        lines += [
            f"int {f}_eval(const {f}_in* in, {f}_out* out, {f}_workspace* work) {{",
            "  if (!out) return " + st + "NULL_POINTER;",
            f"  if (!in || !work) {{ {f}_zero(out); return {st}NULL_POINTER; }}",
        ]
        fin = f"{self.name}_finite"
        finite_in = " || ".join(f"!{fin}(in->{name}, {numel})" for name, numel, _ in ins)
        lines.append(f"  if ({finite_in}) {{ {f}_zero(out); return {st}NONFINITE_INPUT; }}")
        for name, sp, port in self._ports(reg, True):
            if port.positive:
                lines.append(f"  if (!{self.name}_positive(in->{name}, {sp.numel()})) "
                             f"{{ {f}_zero(out); return {st}INVALID_INPUT; }}")
            if port.symmetric:
                lines.append(f"  if (!{self.name}_symmetric(in->{name}, {sp.size1()})) "
                             f"{{ {f}_zero(out); return {st}INVALID_INPUT; }}")
        for k, (name, _, _) in enumerate(ins):
            lines.append(f"  work->arg[{k}] = in->{name};")
        for k, (name, _, _) in enumerate(outs):
            lines.append(f"  work->res[{k}] = out->{name};")
        lines.append(f"  if ({f}(work->arg, work->res, work->iw, work->w, 0)) "
                     f"{{ {f}_zero(out); return {st}EVAL_FAILED; }}")
        for name, _, port in self._ports(reg, False):
            if port.pivot:
                lines.append(f"  if (!(out->{name}[0] >= {PIVOT_THRESHOLD!r})) "
                             f"{{ {f}_zero(out); return {st}SINGULAR; }}")
        finite_out = " || ".join(f"!{fin}(out->{name}, {numel})" for name, numel, _ in outs)
        lines.append(f"  if ({finite_out}) {{ {f}_zero(out); return {st}NONFINITE_OUTPUT; }}")
        lines += [f"  return {st}OK;", "}", ""]
        lines += [
            f"int {f}_eval_batch(long n, const {f}_in* in, {f}_out* out, {f}_workspace* work,"
            " int* status) {",
            "  long k;",
            "  int s, worst = 0;",
            "  if (n > 0 && (!in || !out)) return " + st + "NULL_POINTER;",
            "  for (k = 0; k < n; ++k) {",
            f"    s = {f}_eval(&in[k], &out[k], work);",
            "    if (status) status[k] = s;",
            "    if (s < worst) worst = s;",
            "  }",
            "  return worst;",
            "}",
            "",
            f"size_t {f}_sizeof(int which) {{",
            "  switch (which) {",
            f"    case 0: return sizeof({f}_in);",
            f"    case 1: return sizeof({f}_out);",
            f"    case 2: return sizeof({f}_workspace);",
            "    default: return 0;",
            "  }",
            "}",
            "",
        ]
        return "\n".join(lines)

    # --- manifest ---------------------------------------------------------------------------

    def _port_entries(self, reg: Registered, inputs: bool) -> list[dict[str, Any]]:
        return [
            {
                "name": name,
                "shape": _shape(sp),
                "storage": "column-major",
                "unit": port.unit,
                "symbol": port.symbol,
                "equation": port.equation,
                "description": port.description,
                "frame": port.frame,
                "checks": list(port.checks),
            }
            for name, sp, port in self._ports(reg, inputs)
        ]

    def manifest(self) -> dict[str, object]:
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
                "inputs": self._port_entries(reg, True),
                "outputs": self._port_entries(reg, False),
            }
        return {
            **self.manifest_header,
            "tools": tool_versions(),
            "contract": contract.manifest_entry(),
            "functions": functions,
        }


def generate(task: Task, out_dir: str | Path) -> Path:
    """Derive every function the task lists and write the task folder ``out_dir``."""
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
        "robot": {
            "source": task.robot_source,
            "model_sha256": robot.model_hash,
            "frame": robot.frame,
            "nq": robot.nq,
            "nv": robot.nv,
            "gravity": [float(x) for x in robot.model.gravity.linear],
            "joints": [
                {"name": j.name, "kind": j.kind, "axis": list(j.axis), "idx_q": j.idx_q,
                 "idx_v": j.idx_v, "unit": j.unit}
                for j in robot.joints
            ],
        },
    }
    if task.contact is not None:
        c = task.contact
        entry: dict[str, Any] = {"kind": c.kind, "rank": c.rank,
                                 "coordinates": "LOCAL_WORLD_ALIGNED at the operational frame, "
                                                "linear first"}
        if c.kind == "vertices":
            assert c.positions is not None and c.normals is not None
            entry["vertices"] = [{"position": [float(x) for x in p], "normal":
                                  [float(x) for x in n]}
                                 for p, n in zip(c.positions, c.normals, strict=True)]
        elif c.vectors is not None:
            entry["frame"] = c.frame
            entry[c.kind] = [[float(x) for x in col] for col in c.vectors.T]
        header["contact"] = entry
    if task.surface is not None:
        header["surface"] = describe(task.surface)
    if task.grasp is not None:
        g = task.grasp
        header["grasp"] = {
            "fingertips": list(g.fingertips),
            "contacts": g.contacts.tolist(), "normals": g.normals.tolist(),
            "tool": g.tool.tolist(), "mass": g.mass, "inertia": g.inertia.tolist(),
            "frame": "object frame at the centre of mass",
        }
    ctx = CodegenContext(task.name, banner, header)
    for d in derivations:
        d.requires(task)
    for d in derivations:
        derived = d.build(task)
        ctx.add(derived.fn, derived.ports, d.module)
    return ctx.finalize(out_dir)
