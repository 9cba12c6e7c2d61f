"""derive/proofs: the sympy proofs run as tests.

Theorem 3 is checked on a plant derived on its own (Lagrange's equations with a multiplier,
derive/proofs/cole.py), not on the law's (15): the residuals vanish identically for the law
(24) and do not vanish when one of its signs is flipped, so the proof can fail.
"""

from __future__ import annotations

import functools

import pytest
import sympy as sp

from hybridgen.derive.proofs.cole import (
    circle,
    consistency,
    generic_2,
    kkt_matrix,
    line,
    planar_2r,
    theorem3,
)


@functools.cache
def _case(name: str):
    if name == "any 2-DoF robot and curve":
        return generic_2()
    return planar_2r(), {"planar 2R arm on a circle": circle,
                         "planar 2R arm on a line": line}[name]()


CASES = ["any 2-DoF robot and curve", "planar 2R arm on a circle", "planar 2R arm on a line"]


@pytest.mark.parametrize("case", CASES)
def test_theorem_3_law_24_on_the_lagrange_plant_gives_19_and_23(case):
    """tau of (24) on the plant M q'' + N = tau - J^T mu, J_r^T mu = 0, X'' = phi'': the
    claimed solution u'' = u_d'' + k_v e_r' + k_p e_r (19), mu = B (lambda_d + k_f int e_f)
    (23) satisfies every row identically (exact symbolic remainder 0)."""
    residuals = theorem3(*_case(case))
    for rows, values in residuals.items():
        assert all(x == 0 for x in values), (rows, values)


@pytest.mark.parametrize("case", CASES)
def test_the_plant_solution_is_unique(case):
    """det of the plant's linear system in (q'', u'', mu) is not identically zero (nonzero at
    a generic point), so the rows above fix (u'', lambda): (19) and (23) follow."""
    A = kkt_matrix(*_case(case))
    point = {s: sp.Rational(3 + i, 7 + 2 * i) for i, s in enumerate(sorted(A.free_symbols,
                                                                          key=str))}
    assert sp.simplify(A.subs(point).det()) != 0


@pytest.mark.parametrize(("case", "perturb"), [
    ("any 2-DoF robot and curve", "k_v"), ("any 2-DoF robot and curve", "tau_n"),
    ("any 2-DoF robot and curve", "N_cal"), ("planar 2R arm on a circle", "k_v")])
def test_theorem_3_proof_fails_for_a_wrong_sign_in_the_law(case, perturb):
    """Flipping the sign of k_v e_r', of tau_n or of N inside N_cal leaves the robot rows of the
    plant nonzero: the proof above is not true by construction."""
    residuals = theorem3(*_case(case), perturb=perturb)
    assert any(x != 0 for x in residuals["robot"])


@pytest.mark.parametrize("equation", ["(17)", "(18)"])
def test_consistency_check_17_18_of_the_laws_own_algebra(equation):
    """Consistency checks, true by construction of the law's algebra (not a proof): (17) with
    the corrected sign and (18) H^T J^T B = 0 for any 2-DoF robot and curve."""
    values = consistency(*_case("any 2-DoF robot and curve"))[equation]
    assert all(x == 0 for x in values), values


def test_erratum_sign_of_17():
    """The printed right-hand side tau_n - J^T B lambda has the wrong sign (docs/errata.md)."""
    values = consistency(*_case("any 2-DoF robot and curve"))["(17) as printed"]
    assert any(x != 0 for x in values)
