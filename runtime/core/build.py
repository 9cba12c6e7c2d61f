"""Compile a generated task folder into a shared library, cached by the sources' hash.

The cache lives in ``$HYBRIDGEN_CACHE`` (default ``~/.cache/hybridgen``); each entry is named by
the sha256 of the C source, the header, the compiler and the flags, so an edited or regenerated
folder is rebuilt and an unchanged one is reused across processes. Builds are written to a
temporary name and renamed into place, so concurrent builds never load a half-written library.
``compile_cached`` is that mechanism; ``runtime.fastcall`` builds its extension with it too.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
STRICT_FLAGS = ("-pedantic", "-Wall", "-Wextra", "-Werror")


class BuildError(RuntimeError):
    """The generated C did not compile; the message carries the compiler's output."""


def compiler() -> str:
    """The system C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` from PATH."""
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return candidate
    raise BuildError("no C compiler found (set CC, or install gcc)")


def cache_dir() -> Path:
    """``$HYBRIDGEN_CACHE``, else ``~/.cache/hybridgen``, else a folder in the temp dir."""
    if "HYBRIDGEN_CACHE" in os.environ:
        return Path(os.environ["HYBRIDGEN_CACHE"])
    try:
        return Path.home() / ".cache" / "hybridgen"
    except RuntimeError:  # no home directory (some CI and service accounts)
        return Path(tempfile.gettempdir()) / "hybridgen-cache"


def compile_cached(sources: list[Path], flags: tuple[str, ...], name: str,
                   depends: tuple[Path, ...] = (), key: str = "") -> Path:
    """``cc flags sources -o <cache>/<digest>/name`` unless already cached; returns the path.

    The digest covers the sources, ``depends`` (headers), the compiler, the flags and ``key``
    (e.g. the Python version); the output is written to a temporary name and renamed."""
    cc = compiler()
    digest = hashlib.sha256()
    for part in [f.read_bytes() for f in (*sources, *depends)] + [cc.encode(),
                                                                   " ".join(flags).encode(),
                                                                   key.encode()]:
        digest.update(hashlib.sha256(part).digest())
    target = cache_dir() / digest.hexdigest()[:32] / name
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        tmp_out = Path(tmp) / name
        cmd = [cc, *flags, *(str(f) for f in sources), "-o", str(tmp_out), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise BuildError(f"compiling {', '.join(str(f) for f in sources)} failed:\n"
                             f"{' '.join(cmd)}\n{proc.stderr}")
        os.replace(tmp_out, target)
    return target


def build(folder: str | Path, name: str, extra_flags: tuple[str, ...] = ()) -> Path:
    """Shared library for ``folder/<name>.c`` (built if not cached); returns its path."""
    folder = Path(folder)
    flags = CFLAGS + STRICT_FLAGS + tuple(extra_flags) + (f"-I{folder}",)
    return compile_cached([folder / f"{name}.c"], flags, f"lib{name}.so",
                          depends=(folder / f"{name}.h",))
