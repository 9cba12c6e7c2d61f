"""The CMake package of a folder of generated tasks: ``<out>/CMakeLists.txt``.

``hybridgen codegen ... --out DIR`` writes it next to the task folders it generates (and
``make codegen`` into generated/). It is the same file for any set of tasks: at configure time
it takes every sub-folder with a manifest.json (or the ``HYBRIDGEN_TASKS`` list) and makes
each the C99 library target ``hybridgen::<task>``, installed with a ``find_package(hybridgen
COMPONENTS <task>)`` config and a relocatable pkg-config file ``hybridgen_<task>.pc``
(derive/templates/CMakeLists.txt.j2; examples/cmake_consumer is a consumer, built by
tests/test_cmake_package.py). Hand-written CMake because no library writes packages of C
sources; it uses only CMake's own modules (GNUInstallDirs, CMakePackageConfigHelpers).
"""

from __future__ import annotations

import os
from pathlib import Path

from hybridgen import __version__

from .codegen import TEMPLATES

FILE = "CMakeLists.txt"


def cmake_package_text() -> str:
    """The package file's text (depends only on the hybridgen version)."""
    return TEMPLATES.get_template(f"{FILE}.j2").render(version=__version__)


def write_cmake_package(out: Path) -> Path:
    """Write ``out/CMakeLists.txt`` (atomically: a temporary sibling, then a rename)."""
    path = out / FILE
    tmp = out / f".{FILE}.{os.getpid()}.tmp"
    tmp.write_text(cmake_package_text(), encoding="utf-8")
    os.replace(tmp, path)
    return path


__all__ = ["FILE", "cmake_package_text", "write_cmake_package"]
