"""hybridgen: symbolic derivation and C99 code generation for hybrid force/motion control.

``hybridgen.derive`` derives (CasADi, sympy); ``hybridgen.runtime`` compiles, loads and runs the
generated C. ``python -m hybridgen`` is the command line (see ``hybridgen.__main__``).
"""

__version__ = "0.1.0"
