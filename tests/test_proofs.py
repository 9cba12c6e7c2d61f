"""derive/proofs: the sympy proofs run as tests."""

from __future__ import annotations

import pytest

from hybridgen.derive.proofs.cole import circle, generic_2, planar_2r, theorem3

CASES = {"any 2-DoF robot and curve": generic_2,
         "planar 2R arm on a circle": lambda: (planar_2r(), circle())}


@pytest.fixture(scope="module", params=list(CASES))
def residuals(request):
    return theorem3(*CASES[request.param]())


@pytest.mark.parametrize("equation", ["(19)", "(23)", "(17)", "(18)"])
def test_theorem_3_control_law_gives_the_error_dynamics(residuals, equation):
    """(24) in (15): e_r'' + k_v e_r' + k_p e_r = 0 and e_f + k_f int e_f = 0, identically."""
    assert all(x == 0 for x in residuals[equation]), residuals[equation]


def test_erratum_sign_of_17(residuals):
    """The printed right-hand side tau_n - J^T B lambda has the wrong sign (docs/errata.md)."""
    assert any(x != 0 for x in residuals["(17) as printed"])
