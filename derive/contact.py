"""Contact descriptions of paper 000: normals N in F6 and tangents T in M6.

Coordinates follow the foundation (docs/foundation.md): 6D vectors linear part first, expressed
LOCAL_WORLD_ALIGNED at the operational frame's origin o (world axes). A motion [v; w] is the
velocity v of the point at o and the angular velocity w; a force [f; n] is a force f whose line
passes through o plus a couple n. The pairing f^T v + n^T w is the power, so these coordinates
are reciprocal (000, Sec. 3).

A task's contact is one of (``ContactSpec.kind``):

- ``vertices``: frictionless face-vertex contacts (000, Fig. 1): a vertex fixed to the robot
  (``position`` in operational-frame coordinates) touching a face of the environment whose unit
  ``normal`` is fixed in world axes (the environment body may translate). Column i of N is the
  unit force along the normal through the vertex, N_i = [n_i; (R r_i) x n_i].
- ``normals``: r constant force vectors written in ``frame`` ("world" coordinates about the
  world origin, or the operational frame's own coordinates, moving with it).
- ``tangents``: 6 - r constant motion vectors, same frames (000, Fig. 2: the cone in a groove).
- ``runtime``: only r is fixed; N and T are inputs of the generated controller every tick.

``unilateral`` (a bool, default true for ``vertices`` and false for the other kinds): the
contact can only push, so the desired contact force magnitudes alpha_d of the force loop
(f_c = N alpha, the force the robot applies to the environment) must be >= 0. Sign convention:
column i of N points the way the robot pushes (a vertex's ``normal`` is the face normal
pointing into the environment), so alpha_i > 0 pushes and alpha_i < 0 pulls. Not allowed for
``tangents``: there N is the Householder complement of T, whose column signs are arbitrary.

Configuration-time checks (``check_contact``): 1 <= r <= 5, full column rank, N^T T = 0 to a
relative tolerance. ``reciprocal_complement`` gives T from N and back. ``motion_transform`` /
``force_transform`` change reciprocal coordinates (X_f = X_m^-T, 004 Sec. 3.2).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as cs
import numpy as np
import pinocchio as pin

from .linalg import householder_complement
from .schema import Key
from .spatial import skew

RANK_TOLERANCE = 1e-9
RECIPROCITY_TOLERANCE = 1e-9


class ContactError(ValueError):
    """A contact description that cannot be used; the message names the field."""


# --- reciprocal coordinates (numpy, configuration time and tests) ------------------------------


def motion_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """X_m (6 x 6): motion coordinates at frame A -> at frame B, where B has origin p and axes
    R (columns) in A's coordinates: w_B = R^T w_A, v_B = R^T (v_A - p x w_A)."""
    Rt = np.asarray(R, dtype=float).T
    X = np.zeros((6, 6))
    X[:3, :3] = Rt
    X[:3, 3:] = -Rt @ pin.skew(np.asarray(p, dtype=float))
    X[3:, 3:] = Rt
    return X


def force_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """X_f = X_m^-T (6 x 6): f_B = R^T f_A, n_B = R^T (n_A - p x f_A)."""
    Rt = np.asarray(R, dtype=float).T
    X = np.zeros((6, 6))
    X[:3, :3] = Rt
    X[3:, :3] = -Rt @ pin.skew(np.asarray(p, dtype=float))
    X[3:, 3:] = Rt
    return X


def unit_force(point: Sequence[float], direction: Sequence[float]) -> np.ndarray:
    """The force vector of a unit force along ``direction`` through ``point``: [d; p x d]."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    return np.concatenate([d, np.cross(np.asarray(point, dtype=float), d)])


def rotation_twist(point: Sequence[float], axis: Sequence[float]) -> np.ndarray:
    """Motion vector of a unit rotation about the line through ``point`` along ``axis``:
    [p x a; a] (the origin's velocity is w x (0 - p))."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return np.concatenate([np.cross(np.asarray(point, dtype=float), a), a])


def reciprocal_complement(X: np.ndarray) -> np.ndarray:
    """A basis (6 x (6 - k)) of the reciprocal complement of range(X) (6 x k): every column
    Y_j satisfies X^T Y_j = 0. T from N or N from T (000, Sec. 3; 004, Sec. 3.3)."""
    X = np.asarray(X, dtype=float)
    _, _, Vt = np.linalg.svd(X.T)
    return Vt[X.shape[1] :].T.copy()


def _rank_ratio(X: np.ndarray) -> float:
    s = np.linalg.svd(X, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def check_contact(N: np.ndarray, T: np.ndarray | None = None, where: str = "contact"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Validate N (6 x r) and T (6 x (6 - r)); T defaults to the reciprocal complement of N.
    Raises ContactError naming ``where`` for r outside 1..5, rank deficiency or N^T T != 0."""
    N = np.asarray(N, dtype=float)
    if N.ndim != 2 or N.shape[0] != 6:
        raise ContactError(f"{where}: N must be 6 x r, got shape {N.shape}")
    r = N.shape[1]
    if not 1 <= r <= 5:
        raise ContactError(f"{where}: degree of constraint r = {r} outside 1..5")
    if not np.all(np.isfinite(N)):
        raise ContactError(f"{where}: N holds NaN or Inf")
    if _rank_ratio(N) < RANK_TOLERANCE:
        raise ContactError(f"{where}: the {r} contact normals are linearly dependent "
                           f"(N not of full column rank)")
    if T is None:
        T = reciprocal_complement(N)
    T = np.asarray(T, dtype=float)
    if T.shape != (6, 6 - r):
        raise ContactError(f"{where}: T must be 6 x {6 - r}, got shape {T.shape}")
    if not np.all(np.isfinite(T)) or _rank_ratio(T) < RANK_TOLERANCE:
        raise ContactError(f"{where}: the {6 - r} tangents are linearly dependent or not finite")
    scale = np.linalg.norm(N) * np.linalg.norm(T)
    if np.linalg.norm(N.T @ T) > RECIPROCITY_TOLERANCE * scale:
        raise ContactError(f"{where}: N^T T = 0 violated (|N^T T| = "
                           f"{np.linalg.norm(N.T @ T):.3g}, relative "
                           f"{np.linalg.norm(N.T @ T) / scale:.3g})")
    return N, T


# --- the task file's [contact] table ------------------------------------------------------------


@dataclass(frozen=True)
class ContactSpec:
    """A validated contact description (see the module docstring).

    ``kind``: "vertices", "normals", "tangents" or "runtime"; ``rank``: r; ``frame``: "world" or
    "operational" for normals/tangents; ``vectors``: N (6 x r) or T (6 x (6 - r)) as written;
    ``positions``/``normals``: vertex positions (op-frame coordinates) and unit face normals
    (world axes, pointing into the environment), r x 3 each, for "vertices"; ``unilateral``:
    the contact can only push (alpha_d >= 0 in the force loop; module docstring).
    """

    kind: str
    rank: int
    frame: str = "world"
    vectors: np.ndarray | None = None
    positions: np.ndarray | None = None
    normals: np.ndarray | None = None
    unilateral: bool = False
    friction_metric: str = "none"
    slip_speed: float = 1e-3


# The [contact] table (docs/tasks.md is generated from it, derive/schema.py).
_ONE_OF = "exactly one of vertices, normals, tangents, rank"
KEYS = {
    "vertices": Key("list of tables {position = [3 numbers], normal = [3 numbers]}", "m", _ONE_OF,
                    "face-vertex contacts (000 Fig. 1): vertex in operational-frame "
                    "coordinates, unit face normal in world axes pointing into the environment"),
    "normals": Key("list of 6-vectors [f; n]", "", _ONE_OF,
                   "r constant force directions, the columns of N (in `frame`)"),
    "tangents": Key("list of 6-vectors [v; w]", "", _ONE_OF,
                    "6 - r constant motion directions, the columns of T (in `frame`)"),
    "rank": Key("integer 1..5", "", _ONE_OF,
                "only r is fixed: N and T are inputs of the generated code every tick"),
    "frame": Key("string", "", '"world"',
                 "coordinates of normals/tangents: \"world\" or the operational frame's name"),
    "unilateral": Key("boolean", "", "true for vertices, else false",
                      "the contact only pushes: desired magnitudes alpha_d must be >= 0"),
    "friction_metric": Key("string", "", '"none"',
                           "tick_000_real's filter at Lambda_0o = 0 (vertices only): \"none\" "
                           "W = 1, \"slip\" also removes friction along each vertex's slip "
                           "(docs/real-contact.md, R3)"),
    "slip_speed": Key("number > 0", "m/s", "0.001",
                      "friction_metric = \"slip\": below this tangential speed a vertex's "
                      "friction direction is blended out"),
}


def _matrix(value: Any, width: int, where: str) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ContactError(f"{where}: a list of {width}-vectors of numbers expected") from exc
    if M.ndim != 2 or M.shape[1] != width or M.shape[0] == 0:
        raise ContactError(f"{where}: a non-empty list of {width}-vectors expected, got "
                           f"shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ContactError(f"{where}: NaN or Inf")
    return M


def parse_contact(table: Mapping[str, Any], operational_frame: str, where: str = "contact"
                  ) -> ContactSpec:
    """Read a task file's ``[contact]`` table; errors name ``where.<field>``."""
    unknown = set(table) - KEYS.keys()
    if unknown:
        raise ContactError(f"unknown field '{where}.{sorted(unknown)[0]}' "
                           f"(allowed: {sorted(KEYS)})")
    kinds = [k for k in ("vertices", "normals", "tangents", "rank") if k in table]
    if len(kinds) != 1:
        raise ContactError(f"{where}: give exactly one of 'vertices', 'normals', 'tangents', "
                           f"'rank' (got {kinds or 'none'})")
    kind = kinds[0]
    frame = table.get("frame", "world")
    if kind in ("vertices", "rank") and "frame" in table:
        raise ContactError(f"{where}.frame: only meaningful with 'normals' or 'tangents'")
    if frame not in ("world", operational_frame):
        raise ContactError(f"{where}.frame: '{frame}' must be 'world' or the operational frame "
                           f"'{operational_frame}'")
    frame_kind = "world" if frame == "world" else "operational"
    unilateral = table.get("unilateral", kind == "vertices")
    if not isinstance(unilateral, bool):
        raise ContactError(f"{where}.unilateral: true or false expected, got {unilateral!r}")
    if unilateral and kind == "tangents":
        raise ContactError(f"{where}.unilateral: N is the complement of the tangents, its "
                           "column signs are arbitrary: give 'normals' (the push directions) "
                           "for a unilateral contact")
    metric = table.get("friction_metric", "none")
    if metric not in ("none", "slip"):
        raise ContactError(f"{where}.friction_metric: 'none' or 'slip' expected, got {metric!r}")
    if metric != "none" and kind != "vertices":
        raise ContactError(f"{where}.friction_metric: needs 'vertices' (the friction wrenches "
                           "act through the vertices)")
    slip_speed = table.get("slip_speed", 1e-3)
    if isinstance(slip_speed, bool) or not isinstance(slip_speed, int | float) \
            or not 0 < slip_speed < float("inf"):
        raise ContactError(f"{where}.slip_speed: a number > 0 expected, got {slip_speed!r}")
    if "slip_speed" in table and metric != "slip":
        raise ContactError(f"{where}.slip_speed: only meaningful with friction_metric = 'slip'")
    if kind == "rank":
        r = table["rank"]
        if not isinstance(r, int) or isinstance(r, bool) or not 1 <= r <= 5:
            raise ContactError(f"{where}.rank: an integer in 1..5 expected, got {r!r}")
        return ContactSpec("runtime", r, unilateral=unilateral)
    if kind == "vertices":
        entries = table["vertices"]
        if not isinstance(entries, list) or not entries:
            raise ContactError(f"{where}.vertices: a non-empty list of tables expected")
        positions, normals = [], []
        for i, entry in enumerate(entries):
            w = f"{where}.vertices[{i}]"
            if not isinstance(entry, dict) or set(entry) != {"position", "normal"}:
                raise ContactError(f"{w}: a table with exactly 'position' and 'normal'")
            p = _matrix([entry["position"]], 3, f"{w}.position")[0]
            n = _matrix([entry["normal"]], 3, f"{w}.normal")[0]
            if np.linalg.norm(n) < 1e-12:
                raise ContactError(f"{w}.normal: zero vector")
            positions.append(p)
            normals.append(n / np.linalg.norm(n))
        P, Nn = np.array(positions), np.array(normals)
        N0 = np.column_stack([unit_force(p, n) for p, n in zip(P, Nn, strict=True)])
        check_contact(N0, where=f"{where}.vertices")
        return ContactSpec("vertices", len(entries), positions=P, normals=Nn,
                           unilateral=unilateral, friction_metric=metric,
                           slip_speed=float(slip_speed))
    vectors = _matrix(table[kind], 6, f"{where}.{kind}").T
    if kind == "normals":
        check_contact(vectors, where=f"{where}.normals")
        r = vectors.shape[1]
    else:
        k = vectors.shape[1]
        if not 1 <= k <= 5:
            raise ContactError(f"{where}.tangents: {k} tangents, 1..5 expected")
        check_contact(reciprocal_complement(vectors), vectors, where=f"{where}.tangents")
        r = 6 - k
    return ContactSpec(kind, r, frame_kind, vectors=vectors, unilateral=unilateral)


# --- symbolic contact geometry (generated code) -------------------------------------------------


def contact_normals(spec: ContactSpec, R: cs.SX, o: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(N, T) at the configuration with operational-frame pose (R, o), LWA coordinates at o.

    The matrix not given by the spec is its Householder complement (orthonormal columns)."""
    Rb = cs.diagcat(R, R)
    if spec.kind == "vertices":
        if spec.positions is None or spec.normals is None:
            raise ValueError("a contact of kind 'vertices' needs its positions and normals")
        cols = []
        for p, n in zip(spec.positions, spec.normals, strict=True):
            n_sx = cs.DM(n)
            arm = cs.mtimes(R, cs.DM(p))
            cols.append(cs.vertcat(n_sx, cs.cross(arm, n_sx)))
        N = cs.horzcat(*cols)
        return N, householder_complement(N)
    if spec.vectors is None:
        raise ValueError(f"a contact of kind '{spec.kind}' gives no normals or tangents: N is a "
                         "run-time input and cannot be derived from the geometry")
    V = cs.SX(cs.DM(spec.vectors))
    if spec.frame == "operational":
        V = cs.mtimes(Rb, V)
    elif spec.kind == "normals":  # world coordinates about the world origin -> about o
        V = cs.mtimes(cs.blockcat([[cs.SX.eye(3), cs.SX.zeros(3, 3)],
                                   [-skew(o), cs.SX.eye(3)]]), V)
    else:
        V = cs.mtimes(cs.blockcat([[cs.SX.eye(3), -skew(o)],
                                   [cs.SX.zeros(3, 3), cs.SX.eye(3)]]), V)
    if spec.kind == "normals":
        return V, householder_complement(V)
    return householder_complement(V), V


__all__ = [
    "ContactError", "ContactSpec", "check_contact", "contact_normals", "force_transform",
    "motion_transform", "parse_contact", "reciprocal_complement", "rotation_twist",
    "unit_force",
]
