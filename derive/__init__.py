"""hybridgen.derive: symbolic derivations (CasADi SX, sympy) returning casadi.Function objects.

Modules: ``spatial`` (6D algebra), ``models`` (numeric Pinocchio models from URDF),
``robot`` (symbolic dynamics and kinematics), ``ports`` (Port, Signature, Derivation),
``schemes`` (one module per paper; the registry ``DERIVATIONS`` and ``check_task``), ``task``
(task files, a pure parser), ``errors`` (TaskError), ``codegen`` (writes C).
"""
