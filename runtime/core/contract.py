"""The contract between the generated C and its callers, defined once.

Status codes, tolerances and thresholds, and the check each kind of port gets. The header
(``<TASK>_STATUS_*`` macros, the doc blocks), the manifest (``"contract"``) and the Python
runtime all take them from here: derive/codegen.py writes them, runtime/core/module.py reads
them back from the manifest, and tests/test_contract.py fails if any copy drifts.

Pure Python (no numpy, casadi or sympy), so that the runtime core and an embedder's tooling can
import it without the derivation stack.

Status codes: 0 success; negative: refused, every output zero; positive: usable but degraded
(the outputs are kept, finite, and a documented limit acted). One positive code is defined:
+1 NOT_CONVERGED, returned by a function with a ``converged`` output when its fixed-iteration
solve did not reach its tolerance (the outputs are its last iterate). A caller must treat any
positive code as "usable with care" and log it; a refusal (negative) always takes precedence
over a degraded code.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Status:
    """One status code of every ``<task>_<fn>_eval``."""

    code: int
    label: str  # <TASK>_STATUS_<label> in C, StatusError.label in Python
    meaning: str  # one ASCII line for the header and the manifest

    @property
    def refused(self) -> bool:
        return self.code < 0

    @property
    def degraded(self) -> bool:
        return self.code > 0


# Thresholds, written into the generated C as literals (repr of the float, exact round trip).
PIVOT_THRESHOLD = 1e-12
"""Smallest relative Cholesky pivot (pivot / diagonal entry) accepted: below it a function with
a pivot guard returns SINGULAR."""
PIVOT_FLOOR = 1e-300
"""Pivots are clamped to this positive value inside the factorisations, so that the outputs
stay finite while the guard decides."""
SYMMETRY_TOLERANCE = 1e-9
"""Relative tolerance per entry pair, |a_ij - a_ji| <= tol (|a_ij| + |a_ji|), for inputs that
must be symmetric."""

STATUSES: tuple[Status, ...] = (
    Status(0, "OK", "success"),
    Status(-1, "NULL_POINTER", "an argument pointer is NULL"),
    Status(-2, "NONFINITE_INPUT", "an input holds NaN or Inf; outputs are zero"),
    Status(-3, "NONFINITE_OUTPUT", "the result is not finite (singular configuration?); "
                                   "outputs are zero"),
    Status(-4, "EVAL_FAILED", "the CasADi kernel returned an error; outputs are zero (never "
                              "returned by the SX kernels generated here, whose only return "
                              "is 0: kept for kernels that can fail)"),
    Status(-5, "SINGULAR", f"a Cholesky pivot ratio is below {PIVOT_THRESHOLD!r} (singular "
                           "configuration or ill-conditioned input); outputs are zero"),
    Status(-6, "INVALID_INPUT", f"an input that must be symmetric is not (relative "
                                f"{SYMMETRY_TOLERANCE!r} per entry pair), one that must be "
                                "positive is not, or one that must be symmetric positive "
                                "definite (or K with I + K positive definite) is not; outputs "
                                "are zero"),
    Status(1, "NOT_CONVERGED", "degraded: the fixed-iteration solve did not reach its "
                               "tolerance; outputs are the last iterate, finite, and usable "
                               "with care"),
)
STATUS_BY_LABEL = {s.label: s for s in STATUSES}
STATUS_BY_CODE = {s.code: s for s in STATUSES}


@dataclass(frozen=True)
class Check:
    """A check the generated wrapper applies to a port of a given kind, in the order of
    ``CHECKS``: every input is checked for finiteness first, then each input check, then the
    kernel runs, then each output guard, then every output is checked for finiteness, and last
    each degraded flag (``converged``), whose status is positive: the outputs are kept. Every
    refusal (negative status, outputs zero) therefore takes precedence over a degraded code."""

    name: str  # what a Port lists in ``checks``
    applies_to: str  # "input" or "output"
    status: str  # the label returned when the check fails
    rule: str  # one ASCII line: what passes


CHECKS: tuple[Check, ...] = (
    Check("finite", "input", "NONFINITE_INPUT", "every entry of every input is finite"),
    Check("symmetric", "input", "INVALID_INPUT",
          f"square, |a_ij - a_ji| <= {SYMMETRY_TOLERANCE!r} (|a_ij| + |a_ji|) for i > j"),
    Check("positive", "input", "INVALID_INPUT", "every entry > 0 (NaN is not)"),
    Check("spd", "input", "INVALID_INPUT",
          "square, symmetric as above, and every LDL^T pivot d_j of A is > 0 and >= "
          f"{PIVOT_THRESHOLD!r} a_jj (symmetric positive definite; NaN is not)"),
    Check("identity_plus_spd", "input", "INVALID_INPUT",
          "square, symmetric as above, and every LDL^T pivot d_j of I + K is > 0 and >= "
          f"{PIVOT_THRESHOLD!r} (1 + k_jj) (I + K positive definite; K = 0 passes)"),
    Check("pivot", "output", "SINGULAR",
          f"the scalar output is >= {PIVOT_THRESHOLD!r} (the smallest relative pivot)"),
    Check("finite_output", "output", "NONFINITE_OUTPUT", "every entry of every output is "
                                                         "finite"),
    Check("converged", "output", "NOT_CONVERGED",
          "the scalar output is 1 (the fixed-iteration solve reached its tolerance); else the "
          "outputs are kept (checked last)"),
)
CHECK_BY_NAME = {c.name: c for c in CHECKS}
PORT_CHECKS = {"input": ("symmetric", "positive", "spd", "identity_plus_spd"),
               "output": ("pivot", "converged")}
"""The checks a Port may declare (``finite`` and ``finite_output`` apply to every port)."""


def manifest_entry() -> dict[str, object]:
    """The contract as written into every manifest (``"contract"``), read back by the runtime."""
    return {
        "status_codes": {str(s.code): s.label for s in STATUSES},
        "status_meaning": {s.label: s.meaning for s in STATUSES},
        "tolerances": {"pivot_threshold": PIVOT_THRESHOLD, "pivot_floor": PIVOT_FLOOR,
                       "symmetry_tolerance": SYMMETRY_TOLERANCE},
        "checks": {c.name: {"applies_to": c.applies_to, "status": c.status, "rule": c.rule}
                   for c in CHECKS},
    }


__all__ = [
    "CHECKS", "CHECK_BY_NAME", "PIVOT_FLOOR", "PIVOT_THRESHOLD", "PORT_CHECKS", "STATUSES",
    "STATUS_BY_CODE", "STATUS_BY_LABEL", "SYMMETRY_TOLERANCE", "Check", "Status",
    "manifest_entry",
]
