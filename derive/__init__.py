"""hybridgen.derive: symbolic derivations (CasADi SX, sympy) returning casadi.Function objects.

Modules: ``spatial`` (6D algebra), ``models`` (numeric Pinocchio models from URDF),
``robot`` (symbolic dynamics and kinematics), ``task`` (task files), ``codegen`` (writes C).
"""
