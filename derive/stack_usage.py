"""Stack use of each generated ``*_eval``, measured with the compiler's -fstack-usage.

The generated C has no recursion and no VLAs, so each call's stack is bounded by the frames
along its call chains: ``<task>_<fn>_eval`` -> the CasADi entry point ``<task>_<fn>`` -> its
kernel ``casadi_f<k>`` -> the largest static helper, or (the checks and a refusal)
``_eval`` -> the typed helpers (input checks, ``_refuse``) -> the safe kernel
``<task>_<fn>_safe`` -> its ``casadi_f<m>`` -> the largest static helper. The bound reported is
the ``_eval`` frame plus the larger of the two chains, each the sum of its frames as the
compiler (gcc or clang, -O2) states them in its .su file (the typed helpers all summed): the
generated code's frames only; libm's are LIBM_STACK_MARGIN more;
frames of functions it inlined are already part of their callers'. The .su file names a
function by its symbol: a kernel ``casadi_f<k>`` is ``<task>__f<k>`` (CASADI_PREFIX), and a
clone the compiler made (``.constprop``, ``.isra``, ``.part``) counts with its largest frame.
A frame marked "dynamic" is an error.

The -O2 compile this takes (about 1-3 s for a contact task) is cached in the build cache
(``runtime.core.build.cache_dir``) under the sha256 of the source, the compiler and the flags,
so regenerating an unchanged task does not pay it again.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from hybridgen.runtime.core.build import BuildError, cache_dir, compiler

FLAGS = ("-std=c99", "-O2", "-fstack-usage", "-c")
TYPED_HELPERS = ("_finite", "_scan", "_scan1", "_flush", "_unit_pairs", "_positive", "_nonnegative",
                 "_in_range", "_symmetric", "_spd", "_psd", "_q_valid")
"""Suffixes of the typed interface's static helpers shared by a task's functions (called from
an ``_eval``, or from one another: their frames are summed, an upper bound on any chain)."""
LIBM_STACK_MARGIN = 192
"""Bytes to add to a bound for libm's frames, which the .su file of the generated code does not
hold: the deepest call of the functions the generated code calls (sin, cos, atan2, sqrt, exp,
fabs and their float forms), measured by bench/libm_stack.c, is 168 B on glibc 2.36 x86-64
(cos; sin 152, atan2 88) and 92 B on newlib for the Cortex-M7 (the measured stack less the
target's bound, docs/performance.md); rounded up to a multiple of 64. Each libm call is a leaf
of a kernel frame, so bound + margin covers a call."""
OWN_HELPERS = ("zero", "clip_safe", "refuse")
"""The per-function helpers ``<task>_<fn>_<name>`` (the refusal path calls the safe kernel)."""


@dataclass(frozen=True)
class StackUsage:
    compiler: str  # e.g. "gcc 12.2.0 -O2"
    bytes: dict[str, int]  # C eval name -> upper bound in bytes


def _compiler_ident(cc: str) -> str:
    text = subprocess.run([cc, "--version"], capture_output=True, text=True,
                          check=False).stdout
    version = re.search(r"(\d+\.\d+\.\d+)", text.split("\n")[0])
    kind = "clang" if "clang" in text else "gcc" if "Free Software Foundation" in text else cc
    return f"{kind} {version.group(1) if version else '?'} -O2"


def measure(c_file: Path, include_dir: Path, entry_points: dict[str, str]) -> StackUsage | None:
    """Bound per function: ``entry_points`` maps each ``<task>_<fn>`` to its ``_eval``. None
    where no C compiler is available (the header then says so)."""
    try:
        cc = compiler()
    except BuildError:
        return None
    code = c_file.read_text()
    header = c_file.with_suffix(".h")
    ident = _compiler_ident(cc)
    digest = hashlib.sha256()
    for part in (code.encode(), header.read_bytes() if header.is_file() else b"",
                 ident.encode(), " ".join(FLAGS).encode(),
                 json.dumps(sorted(entry_points.items())).encode()):
        digest.update(hashlib.sha256(part).digest())
    cached = cache_dir() / "stack" / f"{digest.hexdigest()[:32]}.json"
    if cached.is_file():
        entry = json.loads(cached.read_text())
        return StackUsage(entry["compiler"], entry["bytes"])
    usage = StackUsage(ident, _measure(cc, code, c_file, include_dir, entry_points))
    cached.parent.mkdir(parents=True, exist_ok=True)
    tmp_file = cached.with_suffix(f".{os.getpid()}.tmp")
    tmp_file.write_text(json.dumps({"compiler": usage.compiler, "bytes": usage.bytes}))
    os.replace(tmp_file, cached)
    return usage


def _measure(cc: str, code: str, c_file: Path, include_dir: Path,
             entry_points: dict[str, str]) -> dict[str, int]:
    with tempfile.TemporaryDirectory() as tmp:
        obj = Path(tmp) / "task.o"
        proc = subprocess.run([cc, *FLAGS, f"-I{include_dir.resolve()}", str(c_file.resolve()),
                               "-o", str(obj)],
                              capture_output=True, text=True, check=False, cwd=tmp)
        if proc.returncode != 0:
            kept = _keep_failed(c_file, include_dir)
            stderr = proc.stderr
            for source in (c_file, *include_dir.glob("*.h")):
                stderr = stderr.replace(str(source.resolve()), str(kept / source.name))
            raise BuildError(f"stack-usage build of {c_file.name} failed (the sources are kept "
                             f"in {kept}):\n{cc} {' '.join(FLAGS)} {kept / c_file.name}\n"
                             f"{stderr}")
        return bound((Path(tmp) / "task.su").read_text(), code, entry_points,
                     str(c_file))


def _keep_failed(c_file: Path, include_dir: Path) -> Path:
    """A copy of ``c_file`` and the headers beside it in the build cache (``failed/<sha256>``):
    codegen writes them into a temporary folder that it removes when the build fails, so the
    error must name files the user can still open."""
    code = c_file.read_bytes()
    kept = cache_dir() / "failed" / hashlib.sha256(code).hexdigest()[:32]
    kept.mkdir(parents=True, exist_ok=True)
    for header in sorted(include_dir.glob("*.h")):
        (kept / header.name).write_bytes(header.read_bytes())
    (kept / c_file.name).write_bytes(code)
    return kept


def bound(su_text: str, code: str, entry_points: dict[str, str], where: str = "the C file"
          ) -> dict[str, int]:
    """The bound per ``_eval`` (bytes) from the compiler's .su text of ``code`` (the generated
    C): any compiler, any target (bench/cortex_m7.py applies it to arm-none-eabi-gcc's)."""
    frames: dict[str, int] = {}
    for line in su_text.splitlines():
        site, size, kind = line.rsplit("\t", 2)
        name = site.rsplit(":", 1)[-1].split(".")[0]  # panda_rod__f9.constprop: its clone
        if "dynamic" in kind:
            raise BuildError(f"{where}: {name} has a dynamic stack frame ({kind})")
        frames[name] = max(frames.get(name, 0), int(size))
    prefix = re.search(r"#define CASADI_PREFIX\(ID\) (\w+) ## ID", code)
    if prefix is None:
        raise BuildError(f"{where}: no CASADI_PREFIX definition found")
    kernels = {entry: prefix.group(1) + kernel for entry, kernel in re.findall(
        r"CASADI_SYMBOL_EXPORT int (\w+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
        r"casadi_int\* iw, casadi_real\* w, int mem\)\{\n  return casadi_(f\d+)\(", code)}
    helpers = max((size for name, size in frames.items() if name.startswith(prefix.group(1))
                   and not re.fullmatch(rf"{prefix.group(1)}f\d+", name)), default=0)
    shared = sum(size for name, size in frames.items() if name.endswith(TYPED_HELPERS))

    def chain(entry: str) -> int:
        return frames.get(entry, 0) + frames.get(kernels[entry], 0) + helpers

    result = {}
    for entry, eval_name in entry_points.items():
        if entry not in kernels:
            raise BuildError(f"{where}: no CasADi entry point {entry} -> casadi_f<k> found")
        own = sum(frames.get(f"{entry}_{name}", 0) for name in OWN_HELPERS)
        safe = chain(f"{entry}_safe") if f"{entry}_safe" in kernels else 0
        result[eval_name] = frames.get(eval_name, 0) + max(chain(entry), shared + own + safe)
    return result
