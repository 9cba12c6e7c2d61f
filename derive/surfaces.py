"""Constraint surfaces of paper 001 (Cole): X = phi(u), J_r, the normal matrix B.

A task's ``[surface]`` table gives phi as sympy-parsable expressions in the surface parameters
u (r of them) and named constants. X is the operational frame's pose in the foundation's
convention, X = [x; gamma] with roll-pitch-yaw gamma (``space = "pose"``, m = 6), or its
position only (``space = "position"``, m = 3, for a robot without orientation freedoms such as
the Cartesian robot of 001 Example 1). Configuration time (sympy):

- J_r = dphi/du (m x r), checked to have full column rank r on sampled points of ``domain``;
- B (m x (m - r)) with J_r^T B = 0 and unit columns: given in the task (``normals``, verified
  symbolically) or sympy's null space of J_r^T, normalised; where that closed form is not
  finite on the whole domain (sympy's pivots divide by, e.g., sin u), or with
  ``normals = "numeric"``, B is left to the generated code (Householder complement of J_r,
  ``linalg.householder_complement``);
- the inverse u(X) in closed form when every parameter appears alone and affinely in some
  component of phi (u_j = (X_i - c) / a), otherwise a fixed-iteration Gauss-Newton solve in the
  generated code;
- ``unilateral``: which columns of B are one-sided contacts (the tool presses on a plane or a
  sphere and cannot pull): ``true`` (every column), ``false`` (none, the default: Cole's
  constraint X = phi(u) is bilateral, as the peg in its hole of Example 1) or one boolean per
  column. Sign convention: f_c = B lambda is the force the robot applies to the surface (001
  (8)), so a unilateral column of B points where the tool presses (into the surface) and
  lambda_d >= 0 on it; the laws refuse lambda_d < 0 there. It needs explicit ``normals``:
  the sign of a computed column (sympy's null space, a Householder complement) is arbitrary.

``to_casadi`` turns the sympy expressions into SX.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as cs
import numpy as np
import sympy as sp

from .schema import REQUIRED, Key

SPACES = {"pose": 6, "position": 3}
RANK_TOLERANCE = 1e-8
DOMAIN_SAMPLES = 200
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# The [surface] table (docs/tasks.md is generated from it, derive/schema.py).
KEYS = {
    "space": Key('"pose" or "position"', "", REQUIRED,
                 "X = [x; gamma] (m = 6, roll-pitch-yaw) or x (m = 3); nv must equal m"),
    "parameters": Key("list of identifiers", "", REQUIRED,
                      "the surface parameters u (r of them, 1 <= r <= m - 1)"),
    "constants": Key("table {name = number}", "", "{}",
                     "numbers substituted into phi and normals at configuration time"),
    "phi": Key("list of m expressions (sympy)", "m, rad", REQUIRED,
               "X = phi(u), in the parameters and constants"),
    "normals": Key('list of m - r columns of m expressions, or "numeric"', "", "sympy",
                   "B (J_r^T B = 0, verified symbolically); default: sympy's null space of "
                   "J_r^T, or the generated Householder complement where it is not finite"),
    "domain": Key("table {parameter = [low, high]}", "as u", "[-1, 1]",
                  "where the rank of J_r (and B) is checked on sampled points"),
    "inverse": Key('"auto", "closed_form" or "gauss_newton"', "", '"auto"',
                   "u(X): closed form where every parameter is affine in a component of phi, "
                   "else Gauss-Newton in the generated code"),
    "unilateral": Key("boolean or list of m - r booleans", "", "false",
                      "columns of B that only push (lambda_d >= 0); needs explicit normals"),
}
_CASADI = {"sin": cs.sin, "cos": cs.cos, "tan": cs.tan, "asin": cs.asin, "acos": cs.acos,
           "atan": cs.atan, "atan2": cs.atan2, "sinh": cs.sinh, "cosh": cs.cosh,
           "tanh": cs.tanh, "exp": cs.exp, "log": cs.log, "sqrt": cs.sqrt, "Abs": cs.fabs}


class SurfaceError(ValueError):
    """A constraint surface that cannot be used; the message names the field."""


@dataclass(frozen=True)
class SurfaceSpec:
    """A validated constraint surface (see the module docstring).

    ``u``: the parameter symbols; ``phi`` (m x 1), ``J_r`` (m x r), ``B`` (m x (m - r), unit
    columns, or None for "numeric"): sympy matrices with the constants substituted;
    ``inverse``: sympy expressions of u in the symbols ``X`` (closed form) or None;
    ``unilateral``: per column of B, whether lambda_k >= 0 is required (the module docstring).
    """

    space: str
    u: tuple[sp.Symbol, ...]
    X: tuple[sp.Symbol, ...]
    phi: sp.Matrix
    J_r: sp.Matrix
    B: sp.Matrix | None
    inverse: tuple[sp.Expr, ...] | None
    domain: tuple[tuple[float, float], ...]
    source: Mapping[str, Any]
    unilateral: tuple[bool, ...] = ()

    @property
    def m(self) -> int:
        return SPACES[self.space]

    @property
    def r(self) -> int:
        return len(self.u)

    @property
    def angle_rows(self) -> tuple[int, ...]:
        """The rows of X that are angles (roll, pitch, yaw of a pose; none for a position)."""
        return (3, 4, 5) if self.space == "pose" else ()

    @property
    def angle_parameters(self) -> tuple[bool, ...]:
        """Per parameter: whether it enters an angle row of phi, so that phi is 2 pi periodic
        in it as a pose and a difference u_d - u is taken modulo 2 pi."""
        return tuple(any(uj in self.phi[i].free_symbols for i in self.angle_rows)
                     for uj in self.u)


def parse_expression(text: Any, symbols: Mapping[str, sp.Symbol], where: str,
                     error: type[ValueError] | None = None) -> sp.Expr:
    """A number or a sympy-parsable string in ``symbols`` (only), with the functions CasADi
    can evaluate; ``error`` (default SurfaceError) with ``where`` in the message otherwise."""
    error = error or SurfaceError
    if isinstance(text, int | float) and not isinstance(text, bool):
        return sp.Float(text) if isinstance(text, float) else sp.Integer(text)
    if not isinstance(text, str):
        raise error(f"{where}: an expression (string or number) expected, got {text!r}")
    try:
        expr = sp.sympify(text, locals=dict(symbols), convert_xor=True)
    except (sp.SympifyError, SyntaxError, TypeError) as exc:
        raise error(f"{where}: cannot parse '{text}': {exc}") from exc
    unknown = {s.name for s in expr.free_symbols} - set(symbols)
    if unknown:
        raise error(f"{where}: unknown name(s) {sorted(unknown)} in '{text}' "
                           f"(parameters and constants: {sorted(symbols)})")
    for fn in expr.atoms(sp.Function):
        if type(fn).__name__ not in _CASADI:
            raise error(f"{where}: function '{type(fn).__name__}' is not supported "
                               f"(supported: {sorted(_CASADI)})")
    return expr


def _affine_inverse(phi: sp.Matrix, u: tuple[sp.Symbol, ...], X: tuple[sp.Symbol, ...]
                    ) -> tuple[sp.Expr, ...] | None:
    """u_j = (X_i - c) / a for a component phi_i = a u_j + c with a, c free of u; None if some
    parameter has no such component."""
    result = []
    for uj in u:
        found = None
        for i, expr in enumerate(phi):
            a = sp.diff(expr, uj)
            rest = sp.simplify(expr - a * uj)
            if a.free_symbols & set(u) or rest.free_symbols & set(u) or a == 0:
                continue
            found = (X[i] - rest) / a
            break
        if found is None:
            return None
        result.append(found)
    return tuple(result)


def _unit_columns(B: sp.Matrix) -> sp.Matrix:
    cols = []
    for k in range(B.shape[1]):
        b = B[:, k]
        norm = sp.sqrt(sp.simplify(sum(x**2 for x in b)))
        cols.append((b / norm).applyfunc(sp.simplify))
    return sp.Matrix.hstack(*cols)


def parse_surface(table: Mapping[str, Any], where: str = "surface") -> SurfaceSpec:
    """Read and validate a task file's ``[surface]`` table."""
    unknown = set(table) - KEYS.keys()
    if unknown:
        raise SurfaceError(f"unknown field '{where}.{sorted(unknown)[0]}' "
                           f"(allowed: {sorted(KEYS)})")
    for key in ("space", "parameters", "phi"):
        if key not in table:
            raise SurfaceError(f"missing field '{where}.{key}'")
    space = table["space"]
    if space not in SPACES:
        raise SurfaceError(f"{where}.space: 'pose' or 'position' expected, got {space!r}")
    m = SPACES[space]
    names = table["parameters"]
    if (not isinstance(names, list) or not all(isinstance(n, str) and _NAME.match(n)
                                               for n in names) or len(set(names)) != len(names)):
        raise SurfaceError(f"{where}.parameters: a list of distinct identifiers expected")
    r = len(names)
    if not 1 <= r <= m - 1:
        raise SurfaceError(f"{where}.parameters: r = {r} parameters, 1..{m - 1} expected for "
                           f"space '{space}'")
    constants = table.get("constants", {})
    if not isinstance(constants, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in constants.values()):
        raise SurfaceError(f"{where}.constants: a table of numbers expected")
    clash = set(constants) & set(names)
    if clash:
        raise SurfaceError(f"{where}.constants: {sorted(clash)} are also parameters")
    u = tuple(sp.Symbol(n, real=True) for n in names)
    symbols = {s.name: s for s in u}
    symbols.update({k: sp.Symbol(k, real=True) for k in constants})
    values = {symbols[k]: sp.Float(v) if isinstance(v, float) else sp.Integer(v)
              for k, v in constants.items()}
    phi_src = table["phi"]
    if not isinstance(phi_src, list) or len(phi_src) != m:
        raise SurfaceError(f"{where}.phi: {m} expressions expected for space '{space}'")
    # symbolic in the constants while sympy works (floats defeat simplification), numbers after
    phi = sp.Matrix([parse_expression(e, symbols, f"{where}.phi[{i}]")
                     for i, e in enumerate(phi_src)])
    J_r = phi.jacobian(sp.Matrix(u))
    domain = _domain(table.get("domain", {}), names, where)
    normals = table.get("normals")
    if normals == "numeric":
        B = None
    elif normals is None:
        basis = J_r.T.nullspace(simplify=True)
        if len(basis) != m - r:
            raise SurfaceError(f"{where}: sympy's null space of J_r^T has {len(basis)} columns, "
                               f"{m - r} expected; give 'normals' or normals = \"numeric\"")
        B = _unit_columns(sp.Matrix.hstack(*basis))
    else:
        if not isinstance(normals, list) or len(normals) != m - r or not all(
                isinstance(col, list) and len(col) == m for col in normals):
            raise SurfaceError(f"{where}.normals: {m - r} columns of {m} expressions, or "
                               "\"numeric\", expected")
        B = sp.Matrix.hstack(*[sp.Matrix([parse_expression(e, symbols, f"{where}.normals[{k}][{i}]")
                                          for i, e in enumerate(col)])
                               for k, col in enumerate(normals)])
        residual = (J_r.T * B).applyfunc(sp.simplify)
        if residual != sp.zeros(r, m - r):
            raise SurfaceError(f"{where}.normals: J_r^T B = 0 does not hold symbolically "
                               f"(J_r^T B = {residual.tolist()})")
        B = _unit_columns(B)
    phi, J_r = phi.subs(values), J_r.subs(values)
    if B is not None:
        B = B.subs(values)
    X = tuple(sp.Symbol(f"X{i}", real=True) for i in range(m))
    inverse_mode = table.get("inverse", "auto")
    if inverse_mode not in ("auto", "closed_form", "gauss_newton"):
        raise SurfaceError(f"{where}.inverse: 'closed_form' or 'gauss_newton' expected")
    inverse = None if inverse_mode == "gauss_newton" else _affine_inverse(phi, u, X)
    if inverse_mode == "closed_form" and inverse is None:
        raise SurfaceError(f"{where}.inverse: no closed form (a parameter does not appear alone "
                           "and affinely in a component of phi); use 'gauss_newton'")
    unilateral = _unilateral(table, m - r, normals, where)
    spec = SurfaceSpec(space, u, X, phi, J_r, B, inverse, domain, dict(table), unilateral)
    try:
        _check_domain(spec, where)
    except _NormalsFailed:
        if normals is not None:
            raise
        # sympy's null space divides by something that vanishes in the domain: leave B to
        # the generated code (Householder complement of J_r)
        spec = SurfaceSpec(space, u, X, phi, J_r, None, inverse, domain, dict(table),
                           unilateral)
        _check_domain(spec, where)
    return spec


def _unilateral(table: Mapping[str, Any], k: int, normals: Any, where: str
                ) -> tuple[bool, ...]:
    """``unilateral``: a boolean, or one per column of B (k = m - r); explicit normals needed
    for any true entry."""
    value = table.get("unilateral", False)
    if isinstance(value, bool):
        flags = (value,) * k
    elif isinstance(value, list) and len(value) == k and all(isinstance(x, bool) for x in value):
        flags = tuple(value)
    else:
        raise SurfaceError(f"{where}.unilateral: true, false or {k} booleans (one per column "
                           f"of B) expected, got {value!r}")
    if any(flags) and not isinstance(normals, list):
        raise SurfaceError(f"{where}.unilateral: needs explicit '{where}.normals' (the sign of "
                           "a computed column of B is arbitrary, so lambda >= 0 would mean "
                           "nothing)")
    return flags


class _NormalsFailed(SurfaceError):
    """B is not finite, normal and unit somewhere in the domain."""


def _domain(table: Any, names: list[str], where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(table, dict) or set(table) - set(names):
        raise SurfaceError(f"{where}.domain: a table of [low, high] per parameter expected")
    out = []
    for n in names:
        lo, hi = table.get(n, [-1.0, 1.0])
        if not lo < hi:
            raise SurfaceError(f"{where}.domain.{n}: low < high expected")
        out.append((float(lo), float(hi)))
    return tuple(out)


def _check_domain(spec: SurfaceSpec, where: str) -> None:
    """J_r of full column rank (and B finite, unit, J_r^T B = 0) at sampled domain points."""
    f_Jr = sp.lambdify(spec.u, spec.J_r, "numpy")
    f_B = sp.lambdify(spec.u, spec.B, "numpy") if spec.B is not None else None
    rng = np.random.default_rng(0)
    lo, hi = np.array(spec.domain).T
    special = [np.clip(np.zeros(spec.r), lo, hi), (lo + hi) / 2, lo, hi]
    for point in [*special, *rng.uniform(lo, hi, (DOMAIN_SAMPLES, spec.r))]:
        with np.errstate(all="ignore"):
            Jr = np.asarray(f_Jr(*point), dtype=float)
        s = np.linalg.svd(Jr, compute_uv=False)
        if not np.all(np.isfinite(Jr)) or s[-1] < RANK_TOLERANCE * max(s[0], 1e-300):
            raise SurfaceError(f"{where}: J_r loses rank at u = {point.round(4).tolist()} in the "
                               "domain (the parameterisation is not minimal there)")
        if f_B is not None:
            with np.errstate(all="ignore"):
                B = np.asarray(f_B(*point), dtype=float)
            if (not np.all(np.isfinite(B)) or np.abs(Jr.T @ B).max() > 1e-9
                    or np.abs(np.linalg.norm(B, axis=0) - 1).max() > 1e-9):
                raise _NormalsFailed(f"{where}: B is not finite, normal and unit at u = "
                                   f"{point.round(4).tolist()}")


def to_casadi(expr: sp.Expr, symbols: tuple[sp.Symbol, ...], values: cs.SX) -> cs.SX:
    """The sympy expression evaluated on SX ``values`` (one per symbol)."""
    fn = sp.lambdify(symbols, expr, modules=[_CASADI, "math"])
    return cs.SX(fn(*[values[k] for k in range(len(symbols))]))


def matrix_to_casadi(M: sp.Matrix, symbols: tuple[sp.Symbol, ...], values: cs.SX) -> cs.SX:
    out = cs.SX.zeros(M.shape[0], M.shape[1])
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            out[i, j] = to_casadi(M[i, j], symbols, values)
    return out


def describe(spec: SurfaceSpec) -> dict[str, Any]:
    """The surface for the manifest: expressions as strings."""
    return {
        "space": spec.space, "parameters": [s.name for s in spec.u],
        "phi": [str(e) for e in spec.phi],
        "J_r": [[str(e) for e in row] for row in spec.J_r.tolist()],
        "B": "numeric (Householder complement of J_r)" if spec.B is None else
             [[str(e) for e in row] for row in spec.B.tolist()],
        "inverse": "gauss_newton" if spec.inverse is None else [str(e) for e in spec.inverse],
        "domain": [list(d) for d in spec.domain],
        "unilateral": list(spec.unilateral),
    }


__all__ = ["SurfaceError", "SurfaceSpec", "describe", "matrix_to_casadi", "parse_expression",
           "parse_surface", "to_casadi"]
