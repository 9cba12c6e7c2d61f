"""hybridgen.runtime: compile, load, call and simulate generated C from Python.

Three layers (docs/foundation.md):

- ``hybridgen.runtime.core`` -- build (cc, cache), load (manifest), call and batch; reads
  manifests only and imports neither casadi, sympy nor ``hybridgen.derive``. Importing it
  compiles nothing: a task library is built by ``load``, the compiled call path on first use.
- ``hybridgen.runtime.simulation`` -- one integrator and the Pinocchio plants, for any robot.
- ``hybridgen.runtime.scenarios`` -- closed loops of a task's generated controllers on those
  plants, plots and summaries; the only runtime code that imports ``hybridgen.derive``.

This package re-exports the core: ``load(folder)`` returns a ``GeneratedModule``;
``module["dynamics"](q=..., q_dot=...)`` evaluates one input, ``.batch(...)`` K stacked inputs
with the loop in C.
"""

from .core import (
    BuildError,
    GeneratedFunction,
    GeneratedModule,
    InputError,
    StatusError,
    build,
    load,
)

__all__ = [
    "BuildError",
    "GeneratedFunction",
    "GeneratedModule",
    "InputError",
    "StatusError",
    "build",
    "load",
]
