"""Post-processing of CasADi's C text: each step checks that it applied.

Four edits only, each of which raises ``CasadiTextError`` if CasADi's output no longer has the
shape it expects (so that a CasADi upgrade fails ``make codegen`` loudly instead of silently
changing the generated code):

- ``void_unused_parameters``: ``(void)p;`` for parameters a C function never uses, so that the
  file compiles under ``-Wall -Wextra -Werror`` (CasADi leaves ``mem``, ``iw``, ... unused);
  every entry point of the task must be among the definitions it parsed.
- ``inline_min_max``: CasADi's ``casadi_fmax``/``casadi_fmin`` bodies as comparisons with C99's
  NaN rule instead of libm's fmax/fmin, which compilers inline only under
  -ffinite-math-only (about 70 calls in ``decoupled_control``, 6 % of its time;
  docs/performance.md); where a helper is defined its body must be the one replaced.
- ``single_precision_hook``: ``-DHYBRIDGEN_SINGLE_PRECISION`` makes casadi_real float, the
  math calls their float forms and the contract's constants in the kernels (PIVOT_FLOOR 1e-300,
  0 in float; ORTHOGONALITY_TOLERANCE 1e-9, below float's rounding) macros with float values;
  double stays the default (examples/cortex_m7, docs/performance.md).
- ``hoist_io_pointers``: in each SX kernel ``casadi_f<k>``, CasADi reads an input entry as
  ``arg[i]? arg[i][j] : 0`` and writes an output entry as ``if (res[i]!=0) res[i][j]=...``, so
  that the compiler reloads and tests ``arg[i]`` / ``res[i]`` at every entry (the stores may
  alias the pointer arrays): about 200 tests and branches in a tick. They become one pointer per
  input, read once at the top (``arg[i]``, or a static array of zeros where it is NULL: the same
  values as CasADi's 0), and one per output (``if (hg_res<i>) hg_res<i>[j]=...``: a NULL output
  is still skipped). Every ``arg[``/``res[`` of a kernel must be of these two forms.
- ``ascii``: the paper symbols and equations of the manifest, transliterated for C comments.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable


class CasadiTextError(RuntimeError):
    """CasADi's generated text does not have the shape a post-processing step expects."""


_FUNC_DEF = re.compile(
    r"^(?:static |CASADI_SYMBOL_EXPORT )?[\w \*]*?\b(\w+)\(([^;(){}]*)\)\s*\{\s*$")


def void_unused_parameters(code: str, entry_points: Iterable[str]) -> str:
    """Insert ``(void)p;`` at the top of each C function body for parameters it never uses.
    Raises CasadiTextError if a name in ``entry_points`` is not among the parsed definitions."""
    lines = code.split("\n")
    out: list[str] = []
    seen: set[str] = set()
    i = 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        match = _FUNC_DEF.match(line)
        i += 1
        if not match:
            continue
        seen.add(match.group(1))
        params = match.group(2).strip()
        if params in ("", "void"):
            continue
        depth, j = 1, i
        while j < len(lines) and depth > 0:
            depth += lines[j].count("{") - lines[j].count("}")
            j += 1
        body = "\n".join(lines[i:j])
        names = [re.findall(r"\w+", p)[-1] for p in params.split(",")]
        unused = [n for n in names if not re.search(rf"\b{n}\b", body)]
        if unused:
            out.append("  " + " ".join(f"(void){n};" for n in unused))
    missing = sorted(set(entry_points) - seen)
    if missing:
        raise CasadiTextError(f"void_unused_parameters: the definitions of {missing} were not "
                              "recognised in CasADi's output (has its format changed?)")
    return "\n".join(out)


_MIN_MAX = {
    "casadi_fmax": ("  return fmax(x, y);",
                    "  return (x > y || y != y) ? x : y; /* fmax: a NaN argument loses */"),
    "casadi_fmin": ("  return fmin(x, y);",
                    "  return (x < y || y != y) ? x : y; /* fmin: a NaN argument loses */"),
}


def inline_min_max(code: str) -> str:
    """CasADi's casadi_fmax/casadi_fmin bodies without the libm call (same results: C99
    fmax/fmin return the other argument when one is NaN)."""
    for helper, (call, inline) in _MIN_MAX.items():
        head = f"casadi_real {helper}(casadi_real x, casadi_real y) {{\n"
        start = code.find(head)
        if start < 0:
            if re.search(rf"{helper}\(", code):
                raise CasadiTextError(f"inline_min_max: {helper} is called but its definition "
                                      f"'{head.strip()}' is not in CasADi's output")
            continue
        end = code.index("\n}\n", start)
        body = code[start:end]
        if body.count(call + "\n") != 1:
            raise CasadiTextError(f"inline_min_max: the body of {helper} does not contain "
                                  f"'{call.strip()}' once (has CasADi's output changed?)")
        code = code[:start] + body.replace(call + "\n", inline + "\n") + code[end:]
    return code


_KERNEL_HEAD = re.compile(
    r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
    r"casadi_int\* iw, casadi_real\* w, int mem\) \{$", re.M)
_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=")
_ZEROS = "hybridgen_zeros"


def hoist_io_pointers(code: str) -> str:
    """CasADi's per-entry NULL tests of ``arg[i]`` and ``res[i]`` in every SX kernel
    ``casadi_f<k>`` as one pointer per input and output read at the top (module docstring).
    Raises CasadiTextError where no kernel is found or a kernel uses ``arg[``/``res[`` in
    another form."""
    heads = list(_KERNEL_HEAD.finditer(code))
    if not heads:
        raise CasadiTextError("hoist_io_pointers: no SX kernel 'static int casadi_f<k>(const "
                              "casadi_real** arg, ...' in CasADi's output")
    pieces, last, longest = [], 0, 0
    for head in heads:
        end = code.index("\n}\n", head.end())
        body = code[head.end():end]
        reads = {int(i): 0 for i, _ in _READ.findall(body)}
        for i, j in _READ.findall(body):
            reads[int(i)] = max(reads[int(i)], int(j) + 1)
        writes = sorted({int(i) for i, _ in _WRITE.findall(body)})
        body = _READ.sub(lambda m: f"hg_arg{m[1]}[{m[2]}]", body)
        body = _WRITE.sub(lambda m: f"if (hg_res{m[1]}) hg_res{m[1]}[{m[2]}]=", body)
        if re.search(r"\b(arg|res)\[", body):
            raise CasadiTextError(f"hoist_io_pointers: {head[1]} uses arg[ or res[ in a form "
                                  "other than CasADi's entry read and write (has its output "
                                  "changed?)")
        longest = max([longest, *reads.values()])
        hoisted = "".join(f"\n  const casadi_real* hg_arg{i} = arg[{i}] ? arg[{i}] : {_ZEROS};"
                          for i in sorted(reads))
        hoisted += "".join(f"\n  casadi_real* hg_res{i} = res[{i}];" for i in writes)
        pieces += [code[last:head.end()], hoisted, body]
        last = end
    pieces.append(code[last:])
    first = heads[0].start()
    zeros = (f"/* What CasADi reads for an input passed as NULL (hoist_io_pointers). */\n"
             f"static const casadi_real {_ZEROS}[{max(longest, 1)}] = {{0}};\n\n")
    text = "".join(pieces)
    return text[:first] + zeros + text[first:]


_MATH_CALLS = ("sqrt", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
               "asinh", "acosh", "atanh", "exp", "log", "log10", "log1p", "expm1", "pow", "fabs",
               "floor", "ceil", "fmod", "erf", "copysign", "hypot")
"""The C99 <math.h> functions CasADi's SX code and the typed interface may call (each has an
``f`` form)."""
_REAL_DEFAULT = "#ifndef casadi_real\n#define casadi_real double\n#endif\n"


def single_precision_hook(code: str, constants: dict[str, tuple[float, float]]) -> str:
    """The compile-time switch to float before CasADi's ``casadi_real`` default, and each
    literal of ``constants`` (macro name -> (double value, float value)) in the kernels as
    ``HYBRIDGEN_<name>``, the float value in a float build. A constant's double value must be
    one no other SX expression of derive/ uses (tests/test_contract.py checks the counts)."""
    if code.count(_REAL_DEFAULT) != 1:
        raise CasadiTextError("single_precision_hook: CasADi's '#ifndef casadi_real' default "
                              "is not in its output once")
    calls = "".join(f"#define {name}(...) {name}f(__VA_ARGS__)\n" for name in _MATH_CALLS)
    hook = ("/* -DHYBRIDGEN_SINGLE_PRECISION (with -fsingle-precision-constant): casadi_real is "
            "float, the\n   C99 math calls their float forms (sqrt -> sqrtf; <tgmath.h> needs "
            "complex functions\n   newlib lacks) and the contract's constants float values "
            "(docs/performance.md). */\n"
            "#if defined(HYBRIDGEN_SINGLE_PRECISION) && !defined(casadi_real)\n"
            f"#define casadi_real float\n{calls}"
            + "".join(f"#define HYBRIDGEN_{name} {single!r}\n"
                      for name, (_, single) in constants.items())
            + "#else\n"
            + "".join(f"#define HYBRIDGEN_{name} {double!r}\n"
                      for name, (double, _) in constants.items())
            + "#endif\n")
    code = code.replace(_REAL_DEFAULT, hook + _REAL_DEFAULT)
    for name, (double, _) in constants.items():
        code = code.replace(f"={double:.16e};", f"=HYBRIDGEN_{name};")
    return code


_ASCII = {
    "\u0307": "_dot", "\u0308": "_ddot", "\u0304": "_bar", "\u1d40": "^T", "\u207b": "^-",
    "\u00b9": "1", "\u2070": "^0", "\u207a": "^+", "\u2212": "-", "\u222b": "int ",
    "\u22a5": "^perp", "\u2202": "d", "\u2264": "<=", "\u2265": ">=",
    "\U0001d4a9": "N_cal", "\u03d1": "vartheta", "\u0302": "_hat",
}


def ascii(text: str) -> str:
    """``text`` in ASCII for a C comment: Greek letters by name, combining dots as _dot/_ddot,
    superscripts as ^. Raises CasadiTextError naming an unmapped character."""
    out = []
    for ch in unicodedata.normalize("NFD", text):
        if ch.isascii():
            out.append(ch)
        elif ch in _ASCII:
            out.append(_ASCII[ch])
        elif unicodedata.name(ch, "").startswith("SUBSCRIPT "):
            out.append("_" + unicodedata.normalize("NFKC", ch))
        elif unicodedata.name(ch, "").startswith("SUPERSCRIPT "):
            out.append("^" + unicodedata.normalize("NFKC", ch))
        elif unicodedata.name(ch, "").startswith("GREEK "):
            name = unicodedata.name(ch).split()[-1].lower().replace("lamda", "lambda")
            out.append(name.capitalize() if "CAPITAL" in unicodedata.name(ch) else name)
        else:
            raise CasadiTextError(f"no ASCII form for {ch!r} ({unicodedata.name(ch, '?')}) in "
                                  f"{text!r}: add it to derive/c_text.py")
    return "".join(out)
