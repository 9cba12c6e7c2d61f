"""Digests of a generated task folder: the one definition of where they live and how they are
checked (the writer, ``derive/codegen.py``, and the loader, ``module.load``, both use it).

A task folder holds ``<task>.c``, ``<task>.h``, ``<task>_casadi.h``, per function ``fn`` the
serialized CasADi Function ``<task>_<fn>.casadi`` (``casadi.Function.load``), ``manifest.json``
and ``manifest.sha256``:

- the manifest's ``"files"`` entry names each of the three C files and each CasADi export with
  the sha256 of its bytes (``{"source": {"name": "panda.c", "sha256": "..."}, "header": ...,
  "casadi_header": ..., "casadi_dynamics": {"name": "panda_dynamics.casadi", ...}}``);
- ``manifest.sha256`` holds the sha256 of ``manifest.json``'s bytes, as one ``sha256sum`` line
  (``<64 hex>  manifest.json``), so ``sha256sum -c manifest.sha256`` checks it on any machine.

The manifest's digest seals the files' digests: an edited C file or export, an edited manifest or a
folder mixing two generations is refused, with an ``IntegrityError`` naming the file. This is
protection against accidents (a hand edit, a half-copied folder, a merge that took one side),
not a signature: whoever can write the folder can rewrite the digests too.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"
MANIFEST_DIGEST = "manifest.sha256"
# role in the manifest's "files" entry -> file name for a task named t
FILE_ROLES = {"source": "{}.c", "header": "{}.h", "casadi_header": "{}_casadi.h"}
# file of the CasADi export of function fn of task t, and its role ("casadi_<fn>")
CASADI_EXPORT = "{}_{}.casadi"
_DIGEST_LINE = re.compile(r"([0-9a-f]{64})  manifest\.json\n")


class IntegrityError(ValueError):
    """A task folder whose files do not match their recorded sha256 (the message names the
    file), or whose digests are missing or malformed."""


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def digest_line(manifest_bytes: bytes) -> str:
    """The content of ``manifest.sha256`` for these manifest bytes."""
    return f"{sha256_hex(manifest_bytes)}  {MANIFEST}\n"


def file_names(task: str, functions: Iterable[str]) -> dict[str, str]:
    """Role -> file name of every file the manifest seals: the three C files, then the CasADi
    export of each function (role ``casadi_<fn>``), in the manifest's function order."""
    names = {role: pattern.format(task) for role, pattern in FILE_ROLES.items()}
    names.update({f"casadi_{fn}": CASADI_EXPORT.format(task, fn) for fn in functions})
    return names


def files_entry(task: str, folder: Path, functions: Iterable[str]) -> dict[str, dict[str, str]]:
    """The manifest's ``"files"`` entry for the files already written in ``folder``."""
    return {role: {"name": name, "sha256": sha256_hex((folder / name).read_bytes())}
            for role, name in file_names(task, functions).items()}


def verified_manifest(folder: str | Path) -> dict[str, Any]:
    """The parsed manifest of ``folder`` after checking ``manifest.sha256`` against
    ``manifest.json`` and every file of the ``"files"`` entry against its sha256; an
    ``IntegrityError`` naming the file otherwise (FileNotFoundError for a folder without a
    manifest)."""
    folder = Path(folder)
    manifest_path = folder / MANIFEST
    if not manifest_path.is_file():
        raise FileNotFoundError(f"{manifest_path} not found: is {folder} a task folder written "
                                "by `make codegen`?")
    data = manifest_path.read_bytes()  # read once: the bytes checked are the bytes parsed
    digest_path = folder / MANIFEST_DIGEST
    try:
        recorded = _DIGEST_LINE.fullmatch(digest_path.read_text(encoding="ascii"))
    except FileNotFoundError:
        raise IntegrityError(f"{digest_path} is missing: the folder's files cannot be checked; "
                             "regenerate it with `make codegen`") from None
    except UnicodeDecodeError:
        recorded = None
    if recorded is None:
        raise IntegrityError(f"{digest_path} is not one line '<sha256>  {MANIFEST}'")
    if recorded.group(1) != sha256_hex(data):
        raise IntegrityError(f"{manifest_path} does not match its sha256 in {MANIFEST_DIGEST} "
                             "(edited or replaced after generation): regenerate the folder "
                             "with `make codegen`")
    try:
        manifest = json.loads(data)
        task = str(manifest["task"]["name"])
        files = manifest["files"]
        roles = file_names(task, manifest["functions"])
    except (ValueError, KeyError, TypeError) as exc:
        raise IntegrityError(f"{manifest_path}: not a task manifest ({exc})") from None
    for role, name in roles.items():
        entry = files.get(role) if isinstance(files, dict) else None
        if not (isinstance(entry, dict) and entry.get("name") == name
                and isinstance(entry.get("sha256"), str)):
            raise IntegrityError(f"{manifest_path}: the 'files' entry has no sha256 for {role} "
                                 f"{name}")
        path = folder / name
        try:
            actual = sha256_hex(path.read_bytes())
        except FileNotFoundError:
            raise IntegrityError(f"{path} is missing (listed in {MANIFEST})") from None
        if actual != entry["sha256"]:
            raise IntegrityError(f"{path} does not match its sha256 in {MANIFEST} (edited or "
                                 "from another generation): regenerate the folder with "
                                 "`make codegen`")
    return manifest
