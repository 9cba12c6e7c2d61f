"""hybridgen.runtime: compile, load and call generated C from Python.

``load(folder)`` builds a task folder with the system C compiler (cached by the sources' hash)
and returns a ``GeneratedModule``; ``module["dynamics"](q=..., q_dot=...)`` evaluates one input,
``.batch(...)`` K stacked inputs with the loop in C.
"""

from .build import BuildError, build
from .module import GeneratedFunction, GeneratedModule, InputError, StatusError, load

__all__ = [
    "BuildError",
    "GeneratedFunction",
    "GeneratedModule",
    "InputError",
    "StatusError",
    "build",
    "load",
]
