"""hybridgen.derive: symbolic derivations (CasADi SX, sympy) returning casadi.Function objects.

Modules: ``spatial`` (6D algebra), ``models`` (numeric Pinocchio models from URDF),
``robot`` (symbolic dynamics and kinematics), ``ports`` (Port, Signature, Derivation),
``schemes`` (one module per paper; the registry ``DERIVATIONS`` and ``check_task``), ``task``
(task files, a pure parser), ``errors`` (TaskError), ``codegen`` (writes C), ``schema`` and
``docs_tables`` (docs/tasks.md and the docs' manifest tables, written from their sources).

Docstrings cite the papers by number and equation (``Eq. (17), 000``): 000 Featherstone, Sonck
Thiebaut & Khatib 1999; 001 Cole 1989; 002 Siciliano 1996; 003 De Luca & Manes 1991;
004 Featherstone 2003 (full citations: docs/references.md).
"""
