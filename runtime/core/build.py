"""Compile a generated task folder into a shared library, cached by the sources' hash.

The cache lives in ``$HYBRIDGEN_CACHE``, else ``~/.cache/hybridgen``, else (no home directory)
``hybridgen-cache-<uid>`` in the temp dir: one per user, never a folder shared by all. The
cache folder and its entries are created with mode 0700, and a cache folder, entry or library
that is not owned by the current user or is writable by group or others is refused
(``UntrustedCacheError``): whoever could write it could make this process map their code.

Each entry is a folder named by the sha256 of the sources, the headers, the compiler, the
flags and a key; it holds the library and ``<library>.sha256`` (its digest, as a ``sha256sum``
line). The sources are compiled from copies of the bytes that were hashed (and, for a task,
checked against the manifest), in a temporary folder next to the entry that holds the library
and its digest and is renamed to the entry's name in one step: a concurrent build never sees a
half-written library, and of two builds racing for an entry the first rename wins and the other
uses it. Before a cached library is returned its sha256 is checked: a damaged (for instance
truncated) library is rebuilt, never mapped (mapping a truncated ELF file kills the process
with SIGBUS). ``compile_cached`` is that mechanism; ``runtime.fastcall`` builds its extension
with it too.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path

from .integrity import IntegrityError

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
STRICT_FLAGS = ("-pedantic", "-Wall", "-Wextra", "-Werror")


class BuildError(RuntimeError):
    """The generated C did not compile; the message carries the compiler's output."""


class UntrustedCacheError(BuildError):
    """A cache folder, entry or library owned by another user or writable by group or others:
    refused, never loaded (the message names the path and says why)."""


def compiler() -> str:
    """The system C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` from PATH."""
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return candidate
    raise BuildError("no C compiler found (set CC, or install gcc)")


def cache_dir() -> Path:
    """``$HYBRIDGEN_CACHE``, else ``~/.cache/hybridgen``, else ``hybridgen-cache-<uid>`` in the
    temp dir (per user). Only names the folder; ``compile_cached`` creates and checks it."""
    if "HYBRIDGEN_CACHE" in os.environ:
        return Path(os.environ["HYBRIDGEN_CACHE"])
    try:
        return Path.home() / ".cache" / "hybridgen"
    except RuntimeError:  # no home directory (some CI and service accounts)
        return Path(tempfile.gettempdir()) / f"hybridgen-cache-{os.getuid()}"


def check_trusted(path: Path) -> None:
    """Refuse (``UntrustedCacheError``) a cache path that is a symbolic link, is not owned by
    the current user or is writable by group or others."""
    info = os.lstat(path)
    if stat.S_ISLNK(info.st_mode):
        raise UntrustedCacheError(f"{path}: a symbolic link in the build cache, refused")
    if info.st_uid != os.getuid():
        raise UntrustedCacheError(f"{path}: owned by uid {info.st_uid}, not by the current user "
                                  f"(uid {os.getuid()}); refusing to use it (set "
                                  "HYBRIDGEN_CACHE to a folder of your own)")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UntrustedCacheError(f"{path}: writable by group or others (mode "
                                  f"{stat.S_IMODE(info.st_mode):04o}); refusing to use it "
                                  "(chmod go-w it or remove it)")


def trusted_cache_dir() -> Path:
    """``cache_dir()``, created with mode 0700 where missing and checked (``check_trusted``)."""
    root = cache_dir()
    root.parent.mkdir(parents=True, exist_ok=True)
    try:
        root.mkdir(mode=0o700)
    except FileExistsError:
        pass
    check_trusted(root)
    return root


def _digest_line(data: bytes, name: str) -> str:
    return f"{hashlib.sha256(data).hexdigest()}  {name}\n"


def _valid_entry(entry: Path, name: str) -> bool:
    """Whether the entry's library matches its recorded sha256 (after ``check_trusted`` of the
    entry and the library, which raises for a foreign or writable one); False for an entry
    that is incomplete or was just moved aside by a concurrent build."""
    library, digest = entry / name, entry / f"{name}.sha256"
    try:
        check_trusted(entry)
        if not (library.is_file() and digest.is_file()):
            return False
        check_trusted(library)
        return digest.read_text(errors="replace") == _digest_line(library.read_bytes(), name)
    except FileNotFoundError:
        return False


def _fresh_folder(root: Path, prefix: str) -> Path:
    while True:
        path = root / f"{prefix}-{secrets.token_hex(6)}"
        try:
            path.mkdir(mode=0o700)
            return path
        except FileExistsError:
            continue


def compile_cached(sources: list[Path], flags: tuple[str, ...], name: str,
                   depends: tuple[Path, ...] = (), key: str = "",
                   expected: Mapping[str, str] | None = None) -> Path:
    """``cc flags sources -o <cache>/<digest>/name`` unless a valid entry is cached; returns the
    library's path.

    The digest covers the sources, ``depends`` (headers), the compiler, the flags and ``key``
    (e.g. the Python version). Sources and headers are read once and compiled from copies of
    those bytes in one folder (so a header included with quotes is the copy); ``expected`` maps
    file names to the sha256 their bytes must have (an ``IntegrityError`` naming the file
    otherwise)."""
    cc = compiler()
    files = [Path(f) for f in (*sources, *depends)]
    if len({f.name for f in files}) != len(files):
        raise BuildError(f"two sources or headers share a file name: {[str(f) for f in files]}")
    contents = {f: f.read_bytes() for f in files}
    for f, data in contents.items():
        want = (expected or {}).get(f.name)
        if want is not None and hashlib.sha256(data).hexdigest() != want:
            raise IntegrityError(f"{f} does not match its sha256 in the manifest (changed "
                                 "while loading)")
    digest = hashlib.sha256()
    for part in list(contents.values()) + [cc.encode(), " ".join(flags).encode(), key.encode()]:
        digest.update(hashlib.sha256(part).digest())
    root = trusted_cache_dir()
    entry_name = digest.hexdigest()[:32]
    entry = root / entry_name
    if entry.is_dir() or entry.is_symlink():
        if _valid_entry(entry, name):
            return entry / name
    new = _fresh_folder(root, f".{entry_name}.tmp")
    try:
        with tempfile.TemporaryDirectory(dir=root, prefix=".src-") as src:
            for f, data in contents.items():
                (Path(src) / f.name).write_bytes(data)
            library = new / name
            cmd = [cc, *flags, *(str(Path(src) / f.name) for f in sources), "-o", str(library),
                   "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:  # name the caller's files: the copies are removed
                shown, stderr = " ".join(cmd), proc.stderr
                for f in files:
                    copy = str(Path(src) / f.name)
                    shown, stderr = shown.replace(copy, str(f)), stderr.replace(copy, str(f))
                raise BuildError(f"compiling {', '.join(str(f) for f in sources)} failed:\n"
                                 f"{shown}\n{stderr}")
        with open(library, "rb+") as lib_file:
            os.fsync(lib_file.fileno())
        (new / f"{name}.sha256").write_text(_digest_line(library.read_bytes(), name))
        _install(new, entry, name)
    finally:
        if new.exists():
            shutil.rmtree(new)
    return entry / name


def _install(new: Path, entry: Path, name: str) -> None:
    """Rename the built folder ``new`` to ``entry``. Where another build got there first its
    entry is kept if valid; a damaged entry is moved aside (in one rename) and replaced."""
    for _ in range(3):
        try:
            os.rename(new, entry)
            return
        except OSError:
            if not (entry.is_dir() or entry.is_symlink()):
                raise
        if _valid_entry(entry, name):
            return  # a concurrent build's entry; ``new`` is removed by the caller
        aside = entry.with_name(f".{entry.name}.bad-{secrets.token_hex(6)}")
        try:
            os.rename(entry, aside)
        except FileNotFoundError:
            continue
        shutil.rmtree(aside, ignore_errors=True)
    raise BuildError(f"{entry}: could not install the built library (replaced concurrently)")


def build(folder: str | Path, name: str, extra_flags: tuple[str, ...] = (),
          digests: Mapping[str, str] | None = None) -> Path:
    """Shared library for ``folder/<name>.c`` and ``<name>.h`` (built if not cached); returns
    its path. ``digests`` (file name -> sha256, from a verified manifest) are checked against
    the bytes compiled."""
    folder = Path(folder)
    flags = CFLAGS + STRICT_FLAGS + tuple(extra_flags)
    return compile_cached([folder / f"{name}.c"], flags, f"lib{name}.so",
                          depends=(folder / f"{name}.h",), expected=digests)
