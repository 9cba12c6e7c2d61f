"""The contract between the generated C and its callers, defined once.

Status codes, tolerances and thresholds, and the check each kind of port gets. The header
(``<TASK>_STATUS_*`` macros, the doc blocks), the manifest (``"contract"``) and the Python
runtime all take them from here: derive/codegen.py writes them, runtime/core/module.py reads
them back from the manifest, and tests/test_contract.py fails if any copy drifts.

Pure Python (no numpy, casadi or sympy), so that the runtime core and an embedder's tooling can
import it without the derivation stack.

Status codes: 0 success; negative: refused, every output zero except ``tau_safe`` (below);
positive: usable but degraded (the outputs are kept, finite, and a documented limit acted):
+1 NOT_CONVERGED (a fixed-iteration solve did not reach its tolerance; the outputs are its last
iterate), +2 NEAR_SINGULAR (the scale-aware pivot ratio is below the function's
near_singular_threshold(p), NEAR_SINGULAR_THRESHOLD for p = 1/2, but not below
SINGULAR_THRESHOLD: the outputs are the law's, ill-conditioned; a torque command the
wrapper would clip there is refused, SINGULAR), +3 SATURATED (a torque command was clipped to
its effort or rate limit; the law's value is in ``<port>_unsaturated``), +4 OFF_MODEL (a
residual of the measured state against the task's model is above its tolerance: the arm off its
surface, the pen off its plane; the outputs are the law's at the measured state), +5
MARGIN_NOT_REACHED (a requested margin, e.g. the friction margin of a grasp, could not be met;
the outputs are the law's best). A caller must treat any positive code as "usable with care"
and log it.

Ordering when several apply (docs/safety.md): the first refusal in the check order decides (a
refusal always takes precedence over a degraded code); among degraded codes the largest wins
(MARGIN_NOT_REACHED > OFF_MODEL > SATURATED > NEAR_SINGULAR > NOT_CONVERGED), which is also the
batch rule ("most negative, else the largest"). Each degraded condition stays readable from its
own output: ``converged``, ``pivot_ratio`` against NEAR_SINGULAR_THRESHOLD, ``tau`` against
``tau_unsaturated``, a ``residual`` output against its tolerance, a ``margin`` output against 0.

Safe torque: a torque-producing function (one with a ``saturate`` output) also has the output
``tau_safe`` = g(q) - D q_dot (gravity compensation and joint damping, derived per task). It is
the one output a refusal does not zero: whenever q and q_dot are finite it holds the safe
torque, computed by a second small kernel of (q, q_dot) on a refusal; it is zero only where q
or q_dot is not finite (NONFINITE_INPUT on those) or a pointer is NULL.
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
"""Smallest LDL^T pivot of an ``spd`` / ``identity_plus_spd`` input accepted, relative to its
own diagonal entry (d_j >= 1e-12 a_jj)."""
SINGULAR_THRESHOLD = 1e-12
"""Smallest scale-aware pivot ratio accepted (derive/linalg.py: min_k d_k / max_j |A_jj| over
every factorised matrix): below it a function with a ``pivot`` output returns SINGULAR. The
issue's near-singular states give 3.3e-21 (UR5 at the wrist singularity + 1e-9 rad) and
2.2e-24 (Panda at q = 1e-12); 1000 uniform random configurations give >= 1.7e-11 (UR5),
3.2e-8 (Jaco), 2.1e-5 (Panda) (docs/safety.md)."""
NEAR_SINGULAR_THRESHOLD = 1e-6
"""Below it (and not below SINGULAR_THRESHOLD) a function with a ``pivot`` output returns the
degraded NEAR_SINGULAR, outputs kept: the torque amplification grows like 1/sqrt(ratio) (like
1/ratio for the laws that invert J twice: 001, 002's passivity laws, 003 on the UR5), so 1e-6
marks a thousandfold (to millionfold) amplification over a well-conditioned state; a torque
command the wrapper would clip below it is refused (SINGULAR); the committed scenarios stay
above it (docs/safety.md gives each one's minimum)."""
AMPLIFICATION_BOUND = 1e3
"""Largest torque amplification over a well-conditioned state that a call accepts without a
degraded code: a law whose |tau| grows like pivot_ratio^-p near a singularity (its
``amplification_exponent`` p, in the manifest per pivot output) returns NEAR_SINGULAR below
``near_singular_threshold(p)`` = AMPLIFICATION_BOUND^(-1/p), where the amplification reaches
1e3, and a torque it would clip there is refused. p = 1/2 (000's laws, the ticks, 004, the hand,
the workcell, 002's inverse dynamics): 1e-6, NEAR_SINGULAR_THRESHOLD; p = 1 (the laws that
invert J twice: 001's cole_control and tick_001 and 003's laws on a 6-joint arm, 002's
passivity laws): 1e-3. Measured p: tests/safety_probe.py --exponents (docs/safety.md)."""


def near_singular_threshold(exponent: float) -> float:
    """The pivot ratio where a law with |tau| ~ pivot_ratio^-exponent reaches AMPLIFICATION_BOUND
    (3 significant digits: 1e-06 for 1/2, 0.001 for 1)."""
    return float(f"{AMPLIFICATION_BOUND ** (-1.0 / exponent):.3g}")


def near_singular_threshold_single(exponent: float) -> float:
    """The same in the single-precision build: not below NEAR_SINGULAR_THRESHOLD_SINGLE (float's
    rounding)."""
    return max(near_singular_threshold(exponent), NEAR_SINGULAR_THRESHOLD_SINGLE)


PIVOT_FLOOR = 1e-300
"""Pivots are clamped to this positive value inside the factorisations, so that the outputs
stay finite while the guard decides."""
UNIT_NORM_TOLERANCE = 1e-6
"""|c^2 + s^2 - 1| accepted for the (cos, sin) pair of a continuous joint in q before the safe
torque is computed from it on a refusal (tau_safe stays zero otherwise)."""
SYMMETRY_TOLERANCE = 1e-9
"""Tolerance against the matrix's scale, |a_ij - a_ji| <= tol max_kl |a_kl|, for inputs that
must be symmetric: a relative test per entry pair refused R I R^T built in floating point for
an off-diagonal gap of 7.9e-19 (issue 13); the maximum, unlike a sum, cannot overflow."""
PSD_TOLERANCE = 1e-9
"""A ``psd`` input passes when shift I + A is positive definite for shift = tol max_j |a_jj|
(positive semi-definite up to rounding at the matrix's scale; the zero matrix passes)."""
DT_RANGE = (1e-6, 0.1)
"""Sample times accepted by a ``range``-checked ``dt`` input, s: 1 MHz to 10 Hz. The sampled
laws and their gain conditions are derived for a 1 kHz tick; dt = 1000 s was accepted before
(issue 13)."""
ORTHOGONALITY_TOLERANCE = 1e-9
"""Largest |N^T T| accepted relative to |N| |T| (max-abs entry over the product of the
columns' norms) where a law requires N^T T = 0 (paper 000 (3)); a ``condition`` output."""
RESIDUAL_TOLERANCE = 1e-3
"""Default tolerance of a ``residual`` output (m for positions, rad for angles, N for a force
balance): above it the positive OFF_MODEL; a task overrides it with ``[safety]
residual_tolerance``."""
EULER_PITCH_MARGIN = 1e-2
"""Smallest |cos(pitch)| accepted where a law inverts the roll-pitch-yaw rate map (its
determinant is cos(pitch)): below it the call is refused (SINGULAR) before the torque grows
like 1 / cos(pitch)."""
ROTATION_ERROR_MARGIN = 0.1
"""Smallest pi - |log(R_d R^T)| accepted (rad) where a law forms the rotation vector of an
orientation error (``tick_000_pd``): log3 jumps by 2 pi across a rotation angle of pi and
divides by sin(angle) near it, so an error within 0.1 rad (5.7 deg) of pi is refused (SINGULAR)
before a wrapped angle turns the command around. The same margin bounds the wrapped angle
entries of 001's e_r = u_d - u (``cole_control``, ``tick_001``, ``hand_control``), which flip
sign across pi."""
TINY_INPUT = 1e-100
"""Input entries with |x| < TINY_INPUT are read as 0 (flushed in a copy in the workspace): a
subnormal input slowed a tick 7x (1.9 -> 14 us, issue 13), and no SI quantity of a robot is
that small; 1e-100 keeps the products of the kernels (at most cubic in any input) normal."""
PIVOT_FLOOR_SINGLE = 1e-30
"""PIVOT_FLOOR of the single-precision build (-DHYBRIDGEN_SINGLE_PRECISION: casadi_real =
float, whose smallest normal is 1.2e-38, so 1e-300 would be 0): its reciprocal, 1e30, stays
below FLT_MAX (3.4e38)."""
ORTHOGONALITY_TOLERANCE_SINGLE = 1e-5
"""ORTHOGONALITY_TOLERANCE of the single-precision build: N and T rounded to float and their
product summed in float move the cosines by up to about 6 x 6e-8 (float's unit roundoff) = 4e-7;
1e-9 would refuse every call (measured: INVALID_INPUT on all 256 bench records of tick_000)."""
NEAR_SINGULAR_THRESHOLD_SINGLE = 1e-3
"""NEAR_SINGULAR_THRESHOLD of the single-precision build: float's rounding of the torque grows
like 1 / pivot_ratio, measured up to 1.0e-6 / pivot_ratio (relative to the torque's scale; the
fused ticks on the bench's 256 records, docs/performance.md "Cortex-M7"). With double's 1e-6
the float build returned OK with a tau more than 1e-3 off double's on 17 of those records (up to
3.5e-3: panda_rod tick_000_special at pivot_ratio 6.3e-5, all of them below pivot_ratio 1e-3);
at 1e-3 an OK (status 0) float tau stays within 3.3e-4 of double's (the largest over the ticks:
ur5_parallel parallel_inverse_dynamics), and the records below are NEAR_SINGULAR (degraded,
outputs kept). The refusals (SINGULAR, a clipped torque below NEAR_SINGULAR_THRESHOLD) are
double's."""
TINY_INPUT_SINGLE = 1e-12
"""TINY_INPUT of the single-precision build: the same rule in float, a cube of 1e-12 (1e-36)
is still normal."""

STATUSES: tuple[Status, ...] = (
    Status(0, "OK", "success"),
    Status(-1, "NULL_POINTER", "an argument pointer is NULL"),
    Status(-2, "NONFINITE_INPUT", "an input holds NaN or Inf; outputs are zero"),
    Status(-3, "NONFINITE_OUTPUT", "the result is not finite (singular configuration?); "
                                   "outputs are zero"),
    Status(-4, "EVAL_FAILED", "the CasADi kernel returned an error; outputs are zero (never "
                              "returned by the SX kernels generated here, whose only return "
                              "is 0: kept for kernels that can fail)"),
    Status(-5, "SINGULAR", f"the pivot ratio (smallest Cholesky pivot over the largest "
                           f"diagonal entry) is below {SINGULAR_THRESHOLD!r} (singular "
                           "configuration or ill-conditioned input), or below the "
                           f"function's near-singular threshold ({NEAR_SINGULAR_THRESHOLD!r}; "
                           "0.001 for a law whose torque grows like 1 / pivot_ratio) with a "
                           "torque command beyond its limits; outputs are zero"),
    Status(-6, "INVALID_INPUT", "an input fails its declared check (symmetric, positive, "
                                "nonnegative, within its range, (semi-)definite, unit (cos, "
                                "sin) pairs in q) or a precondition the kernel evaluates (a "
                                "'condition' output) does not hold; outputs are zero"),
    Status(1, "NOT_CONVERGED", "degraded: the fixed-iteration solve did not reach its "
                               "tolerance; outputs are the last iterate, finite, and usable "
                               "with care"),
    Status(2, "NEAR_SINGULAR", f"degraded: the pivot ratio is below the function's "
                               f"near-singular threshold ({NEAR_SINGULAR_THRESHOLD!r}; 0.001 "
                               "for a law whose torque grows like 1 / pivot_ratio: the "
                               "amplification 1e3 at either) (near a singular configuration); "
                               "outputs kept, ill-conditioned: use with care (a torque "
                               "command beyond its limits there is refused: SINGULAR)"),
    Status(3, "SATURATED", "degraded: a torque command was clipped to its effort (or rate) "
                           "limit; outputs kept, the law's value in <port>_unsaturated"),
    Status(4, "OFF_MODEL", "degraded: a residual of the measured state against the task's model "
                           "(off its surface, off its plane) is above its tolerance; outputs "
                           "kept, the residual in its output"),
    Status(5, "MARGIN_NOT_REACHED", "degraded: a requested margin (e.g. the friction margin of "
                                    "a grasp) could not be met; outputs kept, the shortfall in "
                                    "its margin output"),
)
STATUS_BY_LABEL = {s.label: s for s in STATUSES}
STATUS_BY_CODE = {s.code: s for s in STATUSES}


@dataclass(frozen=True)
class Check:
    """A check the generated wrapper applies to a port of a given kind, in the order of
    ``CHECKS``: every input is checked for finiteness first, then each input check, then the
    kernel runs, then each output guard, then every output is checked for finiteness, and last
    each degraded check (``near_singular``, ``converged``, ``saturate``, ``residual``,
    ``margin``), whose status is
    positive: the outputs are kept, and the largest degraded code wins. Every refusal (negative
    status, outputs zero but ``tau_safe``) therefore takes precedence over a degraded code."""

    name: str  # what a Port lists in ``checks``
    applies_to: str  # "input" or "output"
    status: str  # the label returned when the check fails
    rule: str  # one ASCII line: what passes


CHECKS: tuple[Check, ...] = (
    Check("finite", "input", "NONFINITE_INPUT", "every entry of every input is finite"),
    Check("unit_pairs", "input", "INVALID_INPUT",
          f"the input q (every function, robots with continuous joints): each (cos, sin) pair "
          f"has |c^2 + s^2 - 1| <= {UNIT_NORM_TOLERANCE!r}"),
    Check("positive", "input", "INVALID_INPUT", "every entry > 0 (NaN is not)"),
    Check("nonnegative", "input", "INVALID_INPUT", "every entry >= 0 (NaN is not)"),
    Check("range", "input", "INVALID_INPUT",
          "every entry within the port's closed range [lower, upper] (a dt: "
          f"[{DT_RANGE[0]!r}, {DT_RANGE[1]!r}] s)"),
    Check("symmetric", "input", "INVALID_INPUT",
          f"square, |a_ij - a_ji| <= {SYMMETRY_TOLERANCE!r} max_kl |a_kl| for i > j"),
    Check("psd", "input", "INVALID_INPUT",
          f"square, symmetric as above, and shift I + A positive definite (every LDL^T pivot "
          f"> 0) for shift = {PSD_TOLERANCE!r} max_j |a_jj| (positive semi-definite)"),
    Check("spd", "input", "INVALID_INPUT",
          "square, symmetric as above, and every LDL^T pivot d_j of A is > 0 and >= "
          f"{PIVOT_THRESHOLD!r} a_jj (symmetric positive definite; NaN is not)"),
    Check("identity_plus_spd", "input", "INVALID_INPUT",
          "square, symmetric as above, and every LDL^T pivot d_j of I + K is > 0 and >= "
          f"{PIVOT_THRESHOLD!r} (1 + k_jj) (I + K positive definite; K = 0 passes)"),
    Check("condition", "output", "INVALID_INPUT",
          "the scalar output is > 0 (a precondition the kernel evaluates on the inputs holds, "
          "e.g. N^T T = 0 or a gain inside its derived region; NaN is not)"),
    Check("pivot", "output", "SINGULAR",
          f"the scalar output is not < {SINGULAR_THRESHOLD!r} (the smallest Cholesky pivot "
          "over the largest diagonal entry; NaN, from an overflow, is the finite check's)"),
    Check("finite_output", "output", "NONFINITE_OUTPUT", "every entry of every output is "
                                                         "finite"),
    Check("near_singular", "output", "NEAR_SINGULAR",
          f"the pivot output is >= its near_singular_threshold ({NEAR_SINGULAR_THRESHOLD!r} "
          "for a law whose torque grows like pivot_ratio^-1/2, 0.001 like pivot_ratio^-1: "
          f"the amplification {AMPLIFICATION_BOUND!r} either way, the port's "
          "amplification_exponent); else the outputs are kept (degraded)"),
    Check("converged", "output", "NOT_CONVERGED",
          "the scalar output is 1 (the fixed-iteration solve reached its tolerance); else the "
          "outputs are kept (degraded)"),
    Check("residual", "output", "OFF_MODEL",
          "the scalar output is <= the port's tolerance (a residual of the measured state "
          "against the model); else the outputs are kept (degraded)"),
    Check("margin", "output", "MARGIN_NOT_REACHED",
          "the scalar output is >= 0 (a requested margin was met); else the outputs are kept "
          "(degraded)"),
    Check("saturate", "output", "SATURATED",
          "each entry within its effort limit (and, with a torque_rate_limit, within "
          "rate * dt of tau_prev); else clipped there, the law's value in <port>_unsaturated, "
          "the outputs kept (degraded), unless the pivot ratio is below its "
          "near_singular_threshold: a near-singular law beyond the limits is refused "
          "(SINGULAR). A task with no finite effort limit (none in the URDF, none given, no "
          "rate limit) never clips: never SATURATED, no near-singular refusal (any law between "
          "the two thresholds returns NEAR_SINGULAR) and no anti-windup (force integrals and "
          "adaptive estimates are held only against finite limits)"),
)
CHECK_BY_NAME = {c.name: c for c in CHECKS}
PORT_CHECKS = {"input": ("symmetric", "positive", "nonnegative", "range", "psd", "spd",
                         "identity_plus_spd"),
               "output": ("condition", "pivot", "converged", "saturate", "residual", "margin",
                          "safe")}
"""The checks a Port may declare (``finite`` and ``finite_output`` apply to every port;
``unit_pairs`` to every input named q; ``near_singular`` to every ``pivot`` output). ``safe``
marks ``tau_safe``, the output a refusal keeps (module docstring); it is not a check that can
fail."""


def manifest_entry() -> dict[str, object]:
    """The contract as written into every manifest (``"contract"``), read back by the runtime."""
    return {
        "status_codes": {str(s.code): s.label for s in STATUSES},
        "status_meaning": {s.label: s.meaning for s in STATUSES},
        "tolerances": {"pivot_threshold": PIVOT_THRESHOLD, "pivot_floor": PIVOT_FLOOR,
                       "singular_threshold": SINGULAR_THRESHOLD,
                       "near_singular_threshold": NEAR_SINGULAR_THRESHOLD,
                       "amplification_bound": AMPLIFICATION_BOUND,
                       "unit_norm_tolerance": UNIT_NORM_TOLERANCE,
                       "symmetry_tolerance": SYMMETRY_TOLERANCE,
                       "psd_tolerance": PSD_TOLERANCE, "dt_range": list(DT_RANGE),
                       "tiny_input": TINY_INPUT,
                       "single_precision": {
                           "pivot_floor": PIVOT_FLOOR_SINGLE, "tiny_input": TINY_INPUT_SINGLE,
                           "orthogonality_tolerance": ORTHOGONALITY_TOLERANCE_SINGLE,
                           "near_singular_threshold": NEAR_SINGULAR_THRESHOLD_SINGLE},
                       "orthogonality_tolerance": ORTHOGONALITY_TOLERANCE,
                       "residual_tolerance": RESIDUAL_TOLERANCE,
                       "euler_pitch_margin": EULER_PITCH_MARGIN,
                       "rotation_error_margin": ROTATION_ERROR_MARGIN},
        "degraded_order": "the largest degraded code wins; any refusal first",
        "kept_on_refusal": ["tau_safe"],
        "checks": {c.name: {"applies_to": c.applies_to, "status": c.status, "rule": c.rule}
                   for c in CHECKS},
    }


__all__ = [
    "AMPLIFICATION_BOUND", "CHECKS", "CHECK_BY_NAME", "DT_RANGE", "EULER_PITCH_MARGIN",
    "NEAR_SINGULAR_THRESHOLD",
    "NEAR_SINGULAR_THRESHOLD_SINGLE",
    "ORTHOGONALITY_TOLERANCE", "PSD_TOLERANCE", "RESIDUAL_TOLERANCE", "PIVOT_FLOOR",
    "ROTATION_ERROR_MARGIN",
    "PIVOT_FLOOR_SINGLE", "PIVOT_THRESHOLD", "TINY_INPUT_SINGLE", "ORTHOGONALITY_TOLERANCE_SINGLE",
    "PORT_CHECKS", "SINGULAR_THRESHOLD", "STATUSES", "UNIT_NORM_TOLERANCE",
    "STATUS_BY_CODE", "STATUS_BY_LABEL", "SYMMETRY_TOLERANCE", "TINY_INPUT", "Check", "Status",
    "manifest_entry", "near_singular_threshold", "near_singular_threshold_single",
]
