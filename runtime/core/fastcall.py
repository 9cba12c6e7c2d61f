"""The compiled single-call path of ``GeneratedFunction`` (runtime/core/_fastcall.c).

ctypes and numpy's Python layer cost 0.1-0.3 us per step, about 3 us per call of a function
with a few ports; this small CPython extension, the base class of ``GeneratedFunction``, does
the same steps (look up each keyword, check dtype and shape, copy into the ``_in`` struct,
call ``<task>_<fn>_eval``, build the output arrays, for a status >= 0: a degraded, positive
one included) in C, as the object's own call slot, and keeps the status in the slot
``last_status``.
It is compiled once per Python and numpy version into the build cache
(``runtime.build.cache_dir``) with the Python and numpy headers. Where it cannot be built
(no Python headers), ``extension()`` returns None and the Python path does the same work.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import sysconfig
import warnings
from functools import cache
from pathlib import Path
from types import ModuleType

import numpy as np

from .build import CFLAGS, BuildError, compile_cached

SOURCE = Path(__file__).with_name("_fastcall.c")
MODULE = "hybridgen_fastcall"


def _build() -> Path:
    includes = [sysconfig.get_paths()["include"], np.get_include()]
    flags = CFLAGS + tuple(f"-I{i}" for i in includes)
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return compile_cached([SOURCE], flags, MODULE + suffix,
                          key=f"{sys.version} numpy {np.__version__}")


@cache
def extension() -> ModuleType | None:
    """The compiled module (built on first use), or None where it cannot be built or
    ``HYBRIDGEN_PURE_PYTHON`` is set."""
    if os.environ.get("HYBRIDGEN_PURE_PYTHON"):
        return None
    try:
        path = _build()
        spec = importlib.util.spec_from_file_location(MODULE, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (BuildError, OSError, ImportError) as exc:
        warnings.warn(f"hybridgen: the compiled call path is unavailable, using Python "
                      f"(about 3 us more per call): {exc}", RuntimeWarning, stacklevel=2)
        return None
    return module
