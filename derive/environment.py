"""Dynamic environments of paper 003 (De Luca–Manes): p = Γ(s), T, Y, B_E, n_E.

A task's ``[environment]`` table gives the operational frame's pose p = (position, roll-pitch-
yaw γ, R = Rz(γ3) Ry(γ2) Rx(γ1), the convention of 001's X) as sympy-parsable expressions Γ(s)
in the environment coordinates s = (s_D, s_K), dynamic first, d + k = e <= 6 (003 Eq. 4):

    [environment]
    dynamic = ["theta"]                   # s_D (d): coordinates with their own dynamics
    kinematic = ["psi"]                   # s_K (k): massless, frictionless coordinates
    constants = { rho = 0.1, cx = 0.5 }   # numbers substituted at configuration time
    parameters = { I_c = 0.02, b_c = 0.1 }   # physical parameters (defaults) of B_E and n_E
    runtime = ["b_c"]                     # optional: parameters the generated code takes as
                                          #   the input env_params (in this order), each > 0
    pose = ["cx + rho*cos(theta)", ..., "g3 + psi"]          # Γ(s), 6 expressions
    inertia = [["I_c"]]                   # B_E(s_D), d x d, symmetric positive definite
    bias = ["b_c*theta_dot"]              # n_E(s_D, s_D_dot), d; rates are <name>_dot
    reactions = [[...], ...]              # optional: Y_R, 6 - e columns of 6 (T^T Y_R = 0)
    active_forces = [[...]]               # optional: Y_A, d columns of 6 (T_K^T Y_A = 0)
    alpha = 1.0                           # optional: W_alpha = diag(1, 1, 1, a^2, a^2, a^2), m
    domain = { theta = [-3.2, 3.2] }      # optional, per coordinate (default [-1, 1])

Derived at configuration time (sympy), Eqs. (5)–(7), ordered [T_D T_K] as in (7):

- T(s) = G(Γ(s)) ∂Γ/∂s (6 x e), G = diag(1, E(γ)), E the roll-pitch-yaw rate matrix
  (ω = E γ̇); checked to have full column rank on sampled points of ``domain``;
- Y_R (6 x (6 - e)) with T^T Y_R = 0: given (``reactions``, verified symbolically) or sympy's
  null space of T^T where it is finite on the domain, otherwise left to the generated code
  (Householder complement of T, ``linalg.householder_complement``);
- Y_A (6 x d): given (``active_forces``, T_K^T Y_A = 0 verified symbolically) or, by default,
  left to the generated code as Y_A = W T_D' (T_D'^T W T_D')^-1 with T_D' = T_D - T_K
  (T_K^T W T_K)^-1 T_K^T W T_D and W = W_alpha: the W^-1-orthogonal complement of Y_R inside
  null(T_K^T), normalised so that T_D^T Y_A = 1 — λ_A is then the generalised force on s_D and
  (8b) reads B_E s̈_D + n_E = λ_A;
- B_E, n_E with the constants and the non-runtime parameters substituted; B_E symmetric
  (symbolically) and positive definite at sampled points.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from .schema import REQUIRED, Key
from .surfaces import parse_expression

POSE_SIZE = 6
RANK_TOLERANCE = 1e-8
DOMAIN_SAMPLES = 200
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# The [environment] table (docs/tasks.md is generated from it, derive/schema.py).
KEYS = {
    "dynamic": Key("list of identifiers", "", "[]",
                   "s_D (d): coordinates with their own dynamics; rates are <name>_dot"),
    "kinematic": Key("list of identifiers", "", "[]",
                     "s_K (k): massless, frictionless coordinates; 1 <= d + k <= 6, k <= 5"),
    "constants": Key("table {name = number}", "", "{}",
                     "numbers substituted at configuration time"),
    "parameters": Key("table {name = number}", "", "{}",
                      "physical parameters of B_E and n_E (their values, or the defaults of "
                      "runtime ones)"),
    "runtime": Key("list of parameter names", "", "[]",
                   "parameters the generated code takes as the input env_params, each > 0"),
    "pose": Key("6 expressions (sympy)", "m, rad", REQUIRED,
                "Gamma(s): the operational frame's position and roll-pitch-yaw"),
    "inertia": Key("d x d expressions (rows)", "SI of s_D", "required if d > 0",
                   "B_E(s_D), symmetric positive definite"),
    "bias": Key("d expressions", "SI of s_D", "required if d > 0", "n_E(s_D, s_D_dot)"),
    "reactions": Key("6 - e columns of 6 expressions", "", "sympy or numeric",
                     "Y_R with T^T Y_R = 0 (verified symbolically); default: sympy's null "
                     "space of T^T, or the generated Householder complement"),
    "active_forces": Key("d columns of 6 expressions", "", "the W_alpha rule",
                         "Y_A with T_K^T Y_A = 0 (verified symbolically)"),
    "alpha": Key("number > 0", "m", "1.0", "W_alpha = diag(1, 1, 1, a^2, a^2, a^2) of (15)"),
    "domain": Key("table {coordinate = [low, high]}", "as s", "[-1, 1]",
                  "where the rank of T (and Y_R) is checked on sampled points"),
}


class EnvironmentTableError(ValueError):
    """An [environment] table that cannot be used; the message names the field."""


@dataclass(frozen=True)
class EnvironmentSpec:
    """A validated dynamic environment (see the module docstring).

    ``s_D`` (d), ``s_K`` (k), ``s_D_dot`` (d): symbols; ``params``: the runtime parameter
    symbols (the input env_params), with ``defaults`` their values; ``Gamma`` (6 x 1), ``T``
    (6 x e), ``B_E`` (d x d), ``n_E`` (d x 1), ``Y_R`` (6 x (6 - e) or None: numeric), ``Y_A``
    (6 x d or None: the W_alpha rule): sympy matrices, constants and fixed parameters
    substituted.
    """

    s_D: tuple[sp.Symbol, ...]
    s_K: tuple[sp.Symbol, ...]
    s_D_dot: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]
    defaults: tuple[float, ...]
    Gamma: sp.Matrix
    T: sp.Matrix
    B_E: sp.Matrix
    n_E: sp.Matrix
    Y_R: sp.Matrix | None
    Y_A: sp.Matrix | None
    alpha: float
    domain: tuple[tuple[float, float], ...]
    source: Mapping[str, Any]

    @property
    def d(self) -> int:
        return len(self.s_D)

    @property
    def k(self) -> int:
        return len(self.s_K)

    @property
    def e(self) -> int:
        return self.d + self.k

    @property
    def s(self) -> tuple[sp.Symbol, ...]:
        return self.s_D + self.s_K

    @property
    def n_reactions(self) -> int:
        """6 - e, the columns of Y_R."""
        return POSE_SIZE - self.e

    @property
    def n_forces(self) -> int:
        """6 - k, the columns of Y = [Y_A Y_R] (the transcription prints 6 - e)."""
        return POSE_SIZE - self.k

    @property
    def W(self) -> np.ndarray:
        """W_alpha (15): the metric of the default Y_A rule."""
        return np.diag([1.0, 1.0, 1.0] + [self.alpha**2] * 3)


def rpy_rate_matrix(gamma: sp.Matrix) -> sp.Matrix:
    """E(γ) with ω = E γ̇ (world axes), the sympy twin of derive.robot.rpy_rate_matrix."""
    cp, spitch = sp.cos(gamma[1]), sp.sin(gamma[1])
    cy, sy = sp.cos(gamma[2]), sp.sin(gamma[2])
    return sp.Matrix([[cp * cy, -sy, 0], [cp * sy, cy, 0], [-spitch, 0, 1]])


def _names(table: Mapping[str, Any], key: str, where: str) -> list[str]:
    names = table.get(key, [])
    if (not isinstance(names, list) or not all(isinstance(n, str) and _NAME.match(n)
                                               for n in names) or len(set(names)) != len(names)):
        raise EnvironmentTableError(f"{where}.{key}: a list of distinct identifiers expected")
    return names


def _numbers(table: Mapping[str, Any], key: str, where: str) -> dict[str, float]:
    values = table.get(key, {})
    if not isinstance(values, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values.values()):
        raise EnvironmentTableError(f"{where}.{key}: a table of numbers expected")
    for name in values:
        if not _NAME.match(name):
            raise EnvironmentTableError(f"{where}.{key}: '{name}' is not an identifier")
    return {k: float(v) for k, v in values.items()}


def _matrix(src: Any, rows: int, cols: int, symbols: Mapping[str, sp.Symbol], where: str,
            by_columns: bool) -> sp.Matrix:
    """rows x cols from a TOML list of lists (rows of the matrix, or its columns)."""
    outer, inner = (cols, rows) if by_columns else (rows, cols)
    if (not isinstance(src, list) or len(src) != outer
            or not all(isinstance(x, list) and len(x) == inner for x in src)):
        what = "columns" if by_columns else "rows"
        raise EnvironmentTableError(f"{where}: {outer} {what} of {inner} expressions expected")
    M = sp.Matrix([[parse_expression(x, symbols, f"{where}[{i}][{j}]", EnvironmentTableError)
                    for j, x in enumerate(line)] for i, line in enumerate(src)])
    return M.T if by_columns else M


def parse_environment(table: Mapping[str, Any], where: str = "environment") -> EnvironmentSpec:
    """Read and validate a task file's ``[environment]`` table (module docstring)."""
    unknown = set(table) - KEYS.keys()
    if unknown:
        raise EnvironmentTableError(f"unknown field '{where}.{sorted(unknown)[0]}' "
                                    f"(allowed: {sorted(KEYS)})")
    if "pose" not in table:
        raise EnvironmentTableError(f"missing field '{where}.pose'")
    dyn, kin = _names(table, "dynamic", where), _names(table, "kinematic", where)
    d, k = len(dyn), len(kin)
    if not 1 <= d + k <= POSE_SIZE or k > POSE_SIZE - 1:
        raise EnvironmentTableError(
            f"{where}: d = {d} dynamic and k = {k} kinematic coordinates; 1 <= d + k <= 6 and "
            "k <= 5 expected (k = 6 leaves no contact force)")
    rates = [f"{n}_dot" for n in dyn]
    constants = _numbers(table, "constants", where)
    parameters = _numbers(table, "parameters", where)
    runtime = _names(table, "runtime", where)
    taken: dict[str, str] = {}
    for kind, names in (("dynamic", dyn), ("kinematic", kin), ("rate", rates),
                        ("constants", list(constants)), ("parameters", list(parameters))):
        for n in names:
            if n in taken:
                raise EnvironmentTableError(f"{where}: '{n}' is both a {taken[n]} name and a "
                                            f"{kind} name")
            taken[n] = kind
    for n in runtime:
        if n not in parameters:
            raise EnvironmentTableError(f"{where}.runtime: '{n}' is not in {where}.parameters")
        if not parameters[n] > 0:
            raise EnvironmentTableError(f"{where}.runtime: '{n}' = {parameters[n]} must be > 0 "
                                        "(run-time parameters are checked positive; keep one "
                                        "that may be zero a fixed parameter)")
    if d == 0 and (parameters or "inertia" in table or "bias" in table):
        raise EnvironmentTableError(f"{where}: inertia, bias and parameters need dynamic "
                                    "coordinates (d = 0 here)")
    if d > 0:
        for key in ("inertia", "bias"):
            if key not in table:
                raise EnvironmentTableError(f"missing field '{where}.{key}' (d = {d})")

    sym = {n: sp.Symbol(n, real=True) for n in [*dyn, *kin, *rates, *constants, *parameters]}
    s_D = tuple(sym[n] for n in dyn)
    s_K = tuple(sym[n] for n in kin)
    s_D_dot = tuple(sym[n] for n in rates)
    s = s_D + s_K
    fixed = {sym[n]: sp.Float(v) for n, v in constants.items()}
    fixed.update({sym[n]: sp.Float(v) for n, v in parameters.items() if n not in runtime})

    pose_src = table["pose"]
    if not isinstance(pose_src, list) or len(pose_src) != POSE_SIZE:
        raise EnvironmentTableError(f"{where}.pose: 6 expressions expected (position, then "
                                    "roll, pitch, yaw)")
    geometric = {n: sym[n] for n in [*dyn, *kin, *constants]}
    Gamma = sp.Matrix([parse_expression(x, geometric, f"{where}.pose[{i}]",
                                        EnvironmentTableError) for i, x in enumerate(pose_src)])
    dGamma = Gamma.jacobian(sp.Matrix(s))
    for j, sj in enumerate(s):
        if all(sp.simplify(x) == 0 for x in dGamma[:, j]):
            raise EnvironmentTableError(f"{where}.pose: Γ does not depend on '{sj}' (every "
                                        "coordinate must move the frame)")
    G = sp.diag(sp.eye(3), rpy_rate_matrix(Gamma[3:, 0]))
    T = G * dGamma

    if d > 0:
        inertial = {n: sym[n] for n in [*dyn, *constants, *parameters]}
        B_E = _matrix(table["inertia"], d, d, inertial, f"{where}.inertia", by_columns=False)
        if (B_E - B_E.T).applyfunc(sp.simplify) != sp.zeros(d, d):
            raise EnvironmentTableError(f"{where}.inertia: B_E must be symmetric")
        bias_src = table["bias"]
        if not isinstance(bias_src, list) or len(bias_src) != d:
            raise EnvironmentTableError(f"{where}.bias: {d} expressions expected")
        biased = dict(inertial, **{n: sym[n] for n in rates})
        n_E = sp.Matrix([parse_expression(x, biased, f"{where}.bias[{i}]", EnvironmentTableError)
                         for i, x in enumerate(bias_src)])
    else:
        B_E, n_E = sp.zeros(0, 0), sp.zeros(0, 1)

    Y_R = _reactions(table, T, geometric, d, k, where)
    Y_A = None
    if "active_forces" in table:
        if d == 0:
            raise EnvironmentTableError(f"{where}.active_forces: no dynamic coordinates")
        Y_A = _matrix(table["active_forces"], POSE_SIZE, d, geometric, f"{where}.active_forces",
                      by_columns=True)
        residual = (T[:, d:].T * Y_A).applyfunc(sp.simplify)
        if residual != sp.zeros(k, d):
            raise EnvironmentTableError(f"{where}.active_forces: T_K^T Y_A = 0 does not hold "
                                        f"symbolically (T_K^T Y_A = {residual.tolist()})")
    alpha = table.get("alpha", 1.0)
    if not isinstance(alpha, int | float) or isinstance(alpha, bool) or not alpha > 0:
        raise EnvironmentTableError(f"{where}.alpha: a positive number (m) expected")
    domain = _domain(table.get("domain", {}), [*dyn, *kin], where)
    params = tuple(sym[n] for n in runtime)
    spec = EnvironmentSpec(
        s_D, s_K, s_D_dot, params, tuple(parameters[n] for n in runtime),
        Gamma.subs(fixed), T.subs(fixed), B_E.subs(fixed), n_E.subs(fixed),
        None if Y_R is None else Y_R.subs(fixed), None if Y_A is None else Y_A.subs(fixed),
        float(alpha), domain, dict(table))
    try:
        _check_domain(spec, where)
    except _ReactionsFailed:
        if "reactions" in table:
            raise
        spec = dataclasses.replace(spec, Y_R=None)
        _check_domain(spec, where)
    return spec


def _reactions(table: Mapping[str, Any], T: sp.Matrix, symbols: Mapping[str, sp.Symbol],
               d: int, k: int, where: str) -> sp.Matrix | None:
    """Y_R given in the task (verified), or sympy's null space of T^T (None if e = 6 gives no
    column or sympy gives the wrong count)."""
    e = d + k
    if "reactions" in table:
        if e == POSE_SIZE:
            raise EnvironmentTableError(f"{where}.reactions: e = 6 leaves no reaction force")
        Y_R = _matrix(table["reactions"], POSE_SIZE, POSE_SIZE - e, symbols, f"{where}.reactions",
                      by_columns=True)
        residual = (T.T * Y_R).applyfunc(sp.simplify)
        if residual != sp.zeros(e, POSE_SIZE - e):
            raise EnvironmentTableError(f"{where}.reactions: T^T Y_R = 0 does not hold "
                                        f"symbolically (T^T Y_R = {residual.tolist()})")
        return Y_R
    if e == POSE_SIZE:
        return sp.zeros(POSE_SIZE, 0)
    basis = T.T.nullspace(simplify=True)
    if len(basis) != POSE_SIZE - e:
        return None
    return sp.Matrix.hstack(*basis)


class _ReactionsFailed(EnvironmentTableError):
    """sympy's Y_R is not finite or not of full rank somewhere in the domain."""


def _domain(table: Any, names: list[str], where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(table, dict) or set(table) - set(names):
        raise EnvironmentTableError(f"{where}.domain: a table of [low, high] per coordinate "
                                    "expected")
    out = []
    for n in names:
        bounds = table.get(n, [-1.0, 1.0])
        if (not isinstance(bounds, list) or len(bounds) != 2
                or not all(isinstance(x, int | float) for x in bounds)
                or not bounds[0] < bounds[1]):
            raise EnvironmentTableError(f"{where}.domain.{n}: [low, high] with low < high "
                                        "expected")
        out.append((float(bounds[0]), float(bounds[1])))
    return tuple(out)


def sample_points(spec: EnvironmentSpec, count: int = DOMAIN_SAMPLES, seed: int = 0
                  ) -> np.ndarray:
    """Points of the domain (count + 4 x e): zero (clipped), the centre, both corners and
    ``count`` seeded uniform samples."""
    lo, hi = np.array(spec.domain).T
    rng = np.random.default_rng(seed)
    special = [np.clip(np.zeros(spec.e), lo, hi), (lo + hi) / 2, lo, hi]
    return np.vstack([*special, rng.uniform(lo, hi, (count, spec.e))])


def _check_domain(spec: EnvironmentSpec, where: str) -> None:
    """On sampled points: T of full column rank; Y = [Y_A Y_R] of full column rank with
    T_D^T Y_A nonsingular (where given); B_E positive definite (defaults for the runtime
    parameters; s_D from the domain)."""
    values = dict(zip(spec.params, spec.defaults, strict=True))
    f_T = sp.lambdify(spec.s, spec.T, "numpy")
    f_YR = sp.lambdify(spec.s, spec.Y_R, "numpy") if spec.Y_R is not None else None
    f_YA = sp.lambdify(spec.s, spec.Y_A, "numpy") if spec.Y_A is not None else None
    f_BE = sp.lambdify(spec.s_D, spec.B_E.subs(values), "numpy") if spec.d else None
    for point in sample_points(spec):
        at = point.round(4).tolist()
        with np.errstate(all="ignore"):
            T = np.asarray(f_T(*point), dtype=float)
        sv = np.linalg.svd(T, compute_uv=False)
        if not np.all(np.isfinite(T)) or sv[-1] < RANK_TOLERANCE * max(sv[0], 1e-300):
            raise EnvironmentTableError(f"{where}.pose: T = G dΓ/ds loses rank at s = {at} in "
                                        "the domain (the parameterisation is not minimal there)")
        if f_YR is not None and spec.n_reactions:
            with np.errstate(all="ignore"):
                Y_R = np.asarray(f_YR(*point), dtype=float).reshape(6, spec.n_reactions)
            ok = np.all(np.isfinite(Y_R))
            if ok:
                sr = np.linalg.svd(Y_R, compute_uv=False)
                ok = sr[-1] >= RANK_TOLERANCE * max(sr[0], 1e-300)
            if not ok:
                raise _ReactionsFailed(f"{where}.reactions: Y_R is not finite or loses rank at "
                                       f"s = {at}")
        if f_YA is not None:
            Y_A = np.asarray(f_YA(*point), dtype=float).reshape(6, spec.d)
            sv = np.linalg.svd(T[:, :spec.d].T @ Y_A, compute_uv=False)
            if not np.all(np.isfinite(sv)) or sv[-1] < RANK_TOLERANCE * max(sv[0], 1e-300):
                raise EnvironmentTableError(f"{where}.active_forces: T_D^T Y_A is singular at "
                                            f"s = {at} (7)")
        if f_BE is not None:
            B_E = np.asarray(f_BE(*point[:spec.d]), dtype=float).reshape(spec.d, spec.d)
            if not np.all(np.isfinite(B_E)) or np.linalg.eigvalsh(B_E).min() <= 0:
                raise EnvironmentTableError(f"{where}.inertia: B_E is not positive definite at "
                                            f"s_D = {at[:spec.d]} (parameters at their "
                                            "defaults)")


def describe(spec: EnvironmentSpec) -> dict[str, Any]:
    """The environment for the manifest: expressions as strings."""
    def strings(M: sp.Matrix) -> list[list[str]]:
        return [[str(x) for x in row] for row in M.tolist()]
    return {
        "dynamic": [str(x) for x in spec.s_D], "kinematic": [str(x) for x in spec.s_K],
        "env_params": dict(zip([str(p) for p in spec.params], spec.defaults, strict=True)),
        "pose": [str(x) for x in spec.Gamma], "T": strings(spec.T),
        "B_E": strings(spec.B_E), "n_E": [str(x) for x in spec.n_E],
        "Y_R": "numeric (Householder complement of T)" if spec.Y_R is None else strings(spec.Y_R),
        "Y_A": "W_alpha rule: W T_D' (T_D'^T W T_D')^-1" if spec.Y_A is None
               else strings(spec.Y_A),
        "alpha": spec.alpha, "domain": [list(x) for x in spec.domain],
    }


__all__ = ["EnvironmentSpec", "EnvironmentTableError", "describe", "parse_environment",
           "rpy_rate_matrix", "sample_points"]
