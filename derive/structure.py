"""Task-declared structure (issue 18 item 3): the [codegen.structure] table.

A task declares which inputs of paper 000's fused tick ``tick_000`` are constant or special;
``tick_000_special`` (derive/schemes/ticks.py) is then ``tick_000`` with those inputs replaced
in the SX graph before code generation, so that CasADi folds them, and takes only the remaining
inputs. The general functions stay. Each key is one input of ``tick_000``:

- ``A``: "Lambda_rel" (Λ_rel = (Λ_0^-1 + Φ_e)^-1 (17), 000, computed in the kernel; Λ_0 itself
  where Φ_e = "rigid") or a constant SPD 6 x 6 matrix;
- ``B``: "identity", "Lambda_rel_inv" (Λ_0^-1 + Φ_e) or a constant SPD 6 x 6 matrix;
- ``Phi_e``: "rigid" (Φ_e = 0, (14), 000) or a constant symmetric PSD 6 x 6 matrix;
- ``b_e``, ``v_e``: 6 numbers (0: a fixed environment);
- ``Lambda_0o``: "payload" (the [robot.payload]'s spatial inertia at the operational frame,
  world axes: ``robot.payload_inertia`` on R(q), as the ``payload`` function) or a constant
  SPD 6 x 6 matrix, or zeros (no held object);
- ``k_p``, ``k_i``: r numbers each (k_i >= 0, -1 < k_p < 1), ``dt``: a number in DT_RANGE.

Checks here, at generation (the wrapper no longer sees these inputs): shapes, symmetry to 1e-12
relative, definiteness by eigenvalues, the gains' region where k_p, k_i and dt are all given;
a ``StructureError`` names the key.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridgen.runtime.core.contract import DT_RANGE

from .schema import Key

_MATRIX = "list of 6 rows of 6 numbers"
KEYS = {
    "A": Key(f'"Lambda_rel" or {_MATRIX}', "kg, kg m^2", "run-time input",
             "N' = A T of (24), (25): Lambda_rel (17), 000 computed in the tick, or constant SPD"),
    "B": Key(f'"identity", "Lambda_rel_inv" or {_MATRIX}', "1/kg, 1/(kg m^2)", "run-time input",
             "T' = B N of (24): the identity, Lambda_rel^-1, or constant SPD"),
    "Phi_e": Key(f'"rigid" or {_MATRIX}', "1/kg, 1/(kg m^2)", "run-time input",
                 "environment inverse inertia (14), 000: rigid (0) or constant PSD"),
    "b_e": Key("6 numbers", "m/s^2, rad/s^2", "run-time input",
               "environment bias acceleration (14), 000"),
    "v_e": Key("6 numbers", "m/s, rad/s", "run-time input",
               "environment velocity (0: a fixed environment)"),
    "Lambda_0o": Key(f'"payload" or {_MATRIX}', "kg, kg m^2", "run-time input",
                     "held object's inertia of Fig. 5: [robot.payload]'s at R(q), or constant "
                     "SPD, or 0 (no held object)"),
    "k_p": Key("r numbers", "1", "run-time input", "proportional force gains, -1 < k_p < 1"),
    "k_i": Key("r numbers", "1/s", "run-time input", "integral force gains, >= 0"),
    "dt": Key("number", "s", "run-time input", f"sample time in [{DT_RANGE[0]:g}, "
              f"{DT_RANGE[1]:g}]"),
}
WORDS = {"A": ("Lambda_rel",), "B": ("identity", "Lambda_rel_inv"), "Phi_e": ("rigid",),
         "Lambda_0o": ("payload",)}
MATRICES = ("A", "B", "Phi_e", "Lambda_0o")
SYMMETRY_TOLERANCE = 1e-12


class StructureError(ValueError):
    """A [codegen.structure] declaration that cannot be used; the message names the key."""


@dataclass(frozen=True)
class Structure:
    """The declared inputs of ``tick_000``: name -> a word of ``WORDS`` or a constant array
    (6 x 6, 6, r or 1)."""

    values: Mapping[str, str | np.ndarray]

    def word(self, name: str) -> str | None:
        """The declared word of ``name`` ("rigid", ...), None where a constant or undeclared."""
        value = self.values.get(name)
        return value if isinstance(value, str) else None

    def constant(self, name: str) -> np.ndarray | None:
        value = self.values.get(name)
        return value if isinstance(value, np.ndarray) else None


def _array(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StructureError(f"field '{where}' must be numbers of shape {shape}") from exc
    if isinstance(value, bool) or arr.shape != shape or not np.all(np.isfinite(arr)):
        got = (f"shape {arr.shape}" if arr.shape != shape else  # NaN/Inf: said so, not the
               f"{value!r}")                                        # (right) shape
        raise StructureError(f"field '{where}' must be finite numbers of shape {shape}, "
                             f"got {got}")
    return arr


def _matrix(name: str, value: Any, where: str) -> np.ndarray:
    """A constant 6 x 6: symmetric; A, B SPD; Phi_e PSD; Lambda_0o SPD or zero."""
    M = _array(value, (6, 6), where)
    scale = max(float(np.max(np.abs(M))), 1.0)
    if np.max(np.abs(M - M.T)) > SYMMETRY_TOLERANCE * scale:
        raise StructureError(f"field '{where}' must be symmetric")
    smallest = float(np.min(np.linalg.eigvalsh(M)))
    if name == "Phi_e":
        if smallest < -SYMMETRY_TOLERANCE * scale:
            raise StructureError(f"field '{where}' must be positive semi-definite "
                                 f"(smallest eigenvalue {smallest:g})")
    elif not (smallest > 0 or (name == "Lambda_0o" and not M.any())):
        raise StructureError(f"field '{where}' must be positive definite"
                             f"{' (or 0: no held object)' if name == 'Lambda_0o' else ''} "
                             f"(smallest eigenvalue {smallest:g})")
    return M


def parse_structure(table: Any, rank: int | None, has_payload: bool,
                    where: str = "codegen.structure") -> Structure:
    """Validate [codegen.structure] for a task of contact rank ``rank`` (None: no [contact])."""
    if not isinstance(table, dict):
        raise StructureError(f"field '{where}' must be a table")
    unknown = set(table) - KEYS.keys()
    if unknown:
        raise StructureError(f"unknown field '{where}.{sorted(unknown)[0]}' "
                             f"(allowed: {sorted(KEYS)})")
    if not table:
        raise StructureError(f"field '{where}' declares nothing")
    if rank is None:
        raise StructureError(f"field '{where}': the structure of tick_000 needs a [contact] "
                             "table")
    values: dict[str, str | np.ndarray] = {}
    for name, value in table.items():
        field = f"{where}.{name}"
        if isinstance(value, str):
            if value not in WORDS.get(name, ()):
                raise StructureError(f"field '{field}': unknown value {value!r} (allowed: "
                                     f"{list(WORDS.get(name, ()))} or numbers)")
            values[name] = value
        elif name in MATRICES:
            values[name] = _matrix(name, value, field)
        elif name == "dt":
            step = _array(value, (), field)
            if not DT_RANGE[0] <= step <= DT_RANGE[1]:
                raise StructureError(f"field '{field}' must be in [{DT_RANGE[0]:g}, "
                                     f"{DT_RANGE[1]:g}], got {float(step):g}")
            values[name] = step.reshape(1)
        else:
            values[name] = _array(value, (rank,) if name in ("k_p", "k_i") else (6,), field)
    if Structure(values).word("Lambda_0o") == "payload" and not has_payload:
        raise StructureError(f"field '{where}.Lambda_0o' = \"payload\" needs a "
                             "[robot.payload] table")
    k_p, k_i, dt = (Structure(values).constant(k) for k in ("k_p", "k_i", "dt"))
    if k_i is not None and np.any(k_i < 0):
        raise StructureError(f"field '{where}.k_i' must be >= 0")
    if k_p is not None and np.any((1 + k_p <= 0) | (k_p >= 1)):
        raise StructureError(f"field '{where}.k_p' must be in (-1, 1) (the force loop's "
                             "region -1 < k_p < 1 - k_i dt / 2 with k_i >= 0)")
    if (k_p is not None and k_i is not None and dt is not None
            and np.any(2 - 2 * k_p - k_i * dt <= 0)):
        raise StructureError(f"field '{where}.k_p': outside the force loop's region "
                             "2 - 2 k_p - k_i dt > 0 (derive/proofs/force_loop_000.py)")
    return Structure(values)


def describe(structure: Structure) -> dict[str, Any]:
    """The manifest's "structure" entry: the function that folds the declaration, each folded
    input of tick_000 with its word or value (rows of a matrix, as the task file writes them)
    and the sha256 of that table as canonical JSON (sorted keys, repr floats), so that a
    caller can check which constants a generated tick_000_special was folded with."""
    folded = {name: value if isinstance(value, str) else value.tolist()
              for name, value in sorted(structure.values.items())}
    text = json.dumps(folded, sort_keys=True, separators=(",", ":"))
    return {"function": "tick_000_special", "folded": folded,
            "sha256": hashlib.sha256(text.encode("ascii")).hexdigest()}


__all__ = ["KEYS", "Structure", "StructureError", "describe", "parse_structure"]
