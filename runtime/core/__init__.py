"""hybridgen.runtime.core: build, load and call generated task folders.

Reads manifests only; imports neither casadi, sympy nor ``hybridgen.derive`` (a test asserts
it), and compiles nothing at import. ``contract`` is the one definition of status codes,
tolerances and port checks, shared with the generator.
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
