"""The task files that ship with hybridgen, and the demo's folder outside a checkout.

The repository's ``tasks/`` (task files and ``tasks/robots/*.urdf``) is mapped into the wheel as
``hybridgen/tasks/`` (pyproject's package-dir and package-data), so an installed copy can list
them (``hybridgen tasks``), generate one by name (``hybridgen codegen --task NAME``) and run the
demo. In a checkout (an editable install) the package is ``runtime/cli/`` and the same files are
the repository's ``tasks/``.

Outside a checkout ``hybridgen demo`` works in a cache root ``<cache>/demo/<version>-<digest>``
(``<cache>``: the build cache's folder, ``$HYBRIDGEN_CACHE`` else ``~/.cache/hybridgen``): the
shipped task files are copied to its ``tasks/`` and the tasks the demo needs are generated into
its ``generated/`` once; ``<digest>`` covers the task files and the derivations' sources, so a
changed derivation never reuses stale code.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import shutil
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def tasks_folder() -> Path:
    """The shipped ``tasks/``: ``hybridgen/tasks`` of an installed wheel, else the checkout's."""
    installed = _PACKAGE / "tasks"
    return installed if installed.is_dir() else _PACKAGE.parents[1] / "tasks"


def task_names() -> list[str]:
    """The names of the shipped task files (``tasks/<name>.toml``), sorted."""
    return sorted(path.stem for path in tasks_folder().glob("*.toml"))


def task_file(name: str) -> Path:
    """The shipped task file ``name`` (``tasks/<name>.toml``); ``KeyError`` naming the known
    ones when there is none."""
    path = tasks_folder() / f"{name}.toml"
    if not path.is_file():
        raise KeyError(f"no shipped task '{name}' (hybridgen tasks lists them: "
                       f"{', '.join(task_names())})")
    return path


def _digest() -> str:
    """sha256 (12 hex digits) of the shipped task files and of the derivations' sources and
    templates (``hybridgen.derive``): what shapes the generated code besides the pinned tools."""
    from hybridgen import derive

    derive_folder = Path(derive.__file__).resolve().parent
    digest = hashlib.sha256()
    for base, suffixes in ((tasks_folder(), (".toml", ".urdf")), (derive_folder, (".py", ".j2"))):
        for path in sorted(p for p in base.rglob("*") if p.suffix in suffixes and p.is_file()):
            digest.update(path.relative_to(base).as_posix().encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:12]


def demo_cache(base: Path | None = None) -> Path:
    """``base`` (default the build cache's folder) ``/ demo / <version>-<digest>``: the root
    ``prepare_root`` fills."""
    from hybridgen.runtime.core.build import cache_dir

    version = importlib.metadata.version("hybridgen")
    return (base if base is not None else cache_dir()) / "demo" / f"{version}-{_digest()}"


def prepare_root(root: Path, names: tuple[str, ...]) -> Path:
    """Make ``root`` a demo root: ``tasks/`` a copy of the shipped task files and
    ``generated/<name>/`` written by ``hybridgen.derive.codegen.generate`` for each of
    ``names`` that has no manifest yet (one line printed per task generated)."""
    import tempfile
    import time

    from hybridgen.derive.codegen import generate
    from hybridgen.derive.task import load_task

    tasks = root / "tasks"
    (root / "generated").mkdir(parents=True, exist_ok=True)
    if not tasks.is_dir():  # copied whole, then renamed: a concurrent demo sees all or none
        with tempfile.TemporaryDirectory(dir=root, prefix=".tasks-") as staging:
            shutil.copytree(tasks_folder(), Path(staging) / "tasks",
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            try:
                (Path(staging) / "tasks").rename(tasks)
            except OSError:
                if not tasks.is_dir():
                    raise
    for name in names:
        folder = root / "generated" / name
        if (folder / "manifest.json").is_file():
            continue
        start = time.perf_counter()
        generate(load_task(tasks / f"{name}.toml"), folder)
        print(f"{name}: generated into {folder} ({time.perf_counter() - start:.1f} s)")
    return root
