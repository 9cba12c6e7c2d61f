"""derive/surfaces.py: the [surface] table, closed forms, and the errata of paper 001's examples
(shown symbolically with sympy)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from hybridgen.derive.surfaces import SurfaceError, parse_surface
from hybridgen.runtime.scenarios.surfaces import figure8_trajectory

SPHERE = {
    "space": "pose", "parameters": ["alpha", "theta", "psi"], "constants": {"r": 0.15},
    "phi": ["r*cos(theta)*sin(alpha)", "r*cos(theta)*cos(alpha)", "r*sin(theta)",
            "alpha", "theta", "psi"],
    "domain": {"alpha": [-1.0, 1.0], "theta": [-1.0, 1.0], "psi": [-1.0, 1.0]},
}
PLANE = {"space": "pose", "parameters": ["x", "z", "al", "th", "ps"],
         "constants": {"a": 0.3, "b": 0.2, "c": 0.5},
         "phi": ["x", "a*x + b*z + c", "z", "al", "th", "ps"]}


def test_peg_closed_forms():
    spec = parse_surface({"space": "position", "parameters": ["z"],
                          "constants": {"x0": 0.1, "y0": 0.2}, "phi": ["x0", "y0", "z"]})
    assert spec.J_r == sp.Matrix([0, 0, 1])
    assert spec.B == sp.Matrix([[1, 0], [0, 1], [0, 0]])  # 001 Example 1
    assert spec.inverse == (spec.X[2],)


def test_plane_normal_from_the_null_space():
    spec = parse_surface(PLANE)
    a, b = 0.3, 0.2
    B = np.array(spec.B, dtype=float).ravel()
    n = np.array([-a, 1, -b, 0, 0, 0]) / np.sqrt(1 + a * a + b * b)
    # +-n: sympy's exact null space in floats (the sign is sympy's choice)
    assert min(np.abs(B - n).max(), np.abs(B + n).max()) <= 1e-15
    assert [str(e) for e in spec.inverse] == ["X0", "X2", "X3", "X4", "X5"]


def test_sphere_null_space_falls_back_to_the_generated_complement():
    """sympy's own null space of the sphere's J_r^T divides by tan(theta), infinite at u = 0:
    B is then computed in the generated code; explicit normals that fail are an error."""
    assert parse_surface(SPHERE).B is None
    bad = {**SPHERE, "normals": [["cos(theta)*sin(alpha)", "cos(theta)*cos(alpha)",
                                  "sin(theta)", 0, 0, 0],
                                 ["cos(alpha)/tan(theta)", "-sin(alpha)/tan(theta)", 0, 0,
                                  0, 0],
                                 [0, 0, 0, 0, 0, 1]]}
    with pytest.raises(SurfaceError):
        parse_surface(bad)


@pytest.mark.parametrize(("unilateral", "flags"), [(None, (False,)), (True, (True,)),
                                                  (False, (False,)), ([True], (True,))])
def test_unilateral_columns(unilateral, flags):
    """``unilateral``: one flag per column of B (the plane has one); default bilateral."""
    table = {**PLANE, "normals": [["-a", 1, "-b", 0, 0, 0]]}
    if unilateral is not None:
        table["unilateral"] = unilateral
    assert parse_surface(table).unilateral == flags


@pytest.mark.parametrize(("table", "message"), [
    ({**PLANE, "normals": [["-a", 1, "-b", 0, 0, 0]], "unilateral": [True, False]},
     r"surface.unilateral: true, false or 1 booleans \(one per column of B\) expected"),
    ({**PLANE, "normals": [["-a", 1, "-b", 0, 0, 0]], "unilateral": "yes"},
     "surface.unilateral: true, false or 1 booleans"),
    ({**PLANE, "unilateral": True}, "surface.unilateral: needs explicit 'surface.normals'"),
    ({**SPHERE, "normals": "numeric", "unilateral": [False, False, True]},
     "surface.unilateral: needs explicit 'surface.normals'"),
])
def test_unilateral_errors_name_the_field(table, message):
    """A wrong length or type, and any unilateral column without explicit normals (sympy's
    null space or the Householder complement pick the column's sign, so lambda >= 0 would
    mean nothing) are SurfaceErrors naming the field."""
    with pytest.raises(SurfaceError, match=message):
        parse_surface(table)


# --- errata, proved symbolically -----------------------------------------------------------


def _sphere_symbols():
    al, th, r = sp.symbols("alpha theta r", positive=True)
    phi = sp.Matrix([r * sp.cos(th) * sp.sin(al), r * sp.cos(th) * sp.cos(al), r * sp.sin(th),
                     al, th, sp.Symbol("psi")])
    J_r = phi.jacobian(sp.Matrix([al, th, sp.Symbol("psi")]))
    return al, th, r, J_r


def test_erratum_sphere_B_printed_is_not_normal_and_the_corrected_one_is():
    al, th, r, J_r = _sphere_symbols()
    c, s = sp.cos, sp.sin
    printed = sp.Matrix([[r * c(th) * s(al), c(al) / (r * c(th)), 0],
                         [r * c(th) * c(al), s(al) / (r * c(th)), 0],
                         [s(th), 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0]])
    assert (J_r.T * printed).applyfunc(sp.simplify) != sp.zeros(3, 3)
    corrected = sp.Matrix([[-c(al) / (r * c(th)), s(th) * s(al) / r, -c(th) * s(al)],
                           [s(al) / (r * c(th)), s(th) * c(al) / r, -c(th) * c(al)],
                           [0, -c(th) / r, -s(th)], [1, 0, 0], [0, 1, 0], [0, 0, 0]])
    assert (J_r.T * corrected).applyfunc(sp.simplify) == sp.zeros(3, 3)
    # the printed normaliser diag(r, sqrt(1 + r^2 cos(theta)), ...) does not give unit columns
    col2 = corrected[:, 0]
    assert sp.simplify(sum(x**2 for x in col2) - (1 + 1 / (r * c(th)) ** 2)) == 0


def test_erratum_plane_printed_J_r_and_B_describe_the_mirrored_plane():
    x, z, a, b = sp.symbols("x z a b", real=True)
    angles = sp.symbols("al th ps", real=True)
    u = sp.Matrix([x, z, *angles])
    phi = sp.Matrix([x, a * x + b * z, z, *angles])  # the printed y = a x + b z + const
    J_r = phi.jacobian(u)
    printed_J_r = sp.Matrix([[1, 0, 0, 0, 0], [-a, -b, 0, 0, 0], [0, 1, 0, 0, 0],
                             [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]])
    printed_B = sp.Matrix([a, 1, b, 0, 0, 0])
    assert J_r != printed_J_r and J_r.T * printed_B != sp.zeros(5, 1)
    assert printed_J_r.T * printed_B == sp.zeros(5, 1)  # consistent with y = -a x - b z
    assert J_r.T * sp.Matrix([-a, 1, -b, 0, 0, 0]) == sp.zeros(5, 1)


def _crossings(x: np.ndarray, y: np.ndarray) -> int:
    """Number of self-intersections of a closed polyline (proper segment crossings)."""
    P = np.column_stack([x, y])
    n = len(P) - 1
    count = 0
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            p, r_ = P[i], P[i + 1] - P[i]
            q, s_ = P[j], P[j + 1] - P[j]
            den = r_[0] * s_[1] - r_[1] * s_[0]
            if abs(den) < 1e-15:
                continue
            t = ((q - p)[0] * s_[1] - (q - p)[1] * s_[0]) / den
            w = ((q - p)[0] * r_[1] - (q - p)[1] * r_[0]) / den
            count += 0 < t < 1 and 0 < w < 1
    return count


def test_erratum_printed_figure_8_is_an_ellipse():
    """The printed u_d (cos t / 2, sin t) is a simple closed curve; the scenario's
    ``figure8_trajectory`` crosses itself once (a figure 8) and its u_d', u_d'' are the
    derivatives of its u_d (central differences, step 1e-5: error 1e-10 x |u_d'''| plus
    roundoff 1e-16 / 1e-5; bound 1e-8 relative)."""
    t = np.linspace(0.001, 2 * np.pi + 0.001, 700)
    assert _crossings(np.cos(t) / 2, np.sin(t)) == 0  # printed u_d: a simple closed curve
    u_ref = np.array([0.4, 0.25, 1.5, -0.2, 2.7])
    traj = figure8_trajectory(u_ref, size=0.1, omega=1.0)
    u = np.array([traj(float(tk))[0] for tk in t])
    assert _crossings(u[:, 0], u[:, 1]) == 1
    assert np.array_equal(u[:, 2:], np.broadcast_to(u_ref[2:], (len(t), 3)))  # angles held
    eps = 1e-5
    for tk in (0.3, 1.7, 4.0):
        _, ud, udd, lam = traj(tk)
        up, um = traj(tk + eps), traj(tk - eps)
        assert np.linalg.norm((up[0] - um[0]) / (2 * eps) - ud) <= 1e-8 * np.linalg.norm(ud)
        assert np.linalg.norm((up[1] - um[1]) / (2 * eps) - udd) <= 1e-8 * np.linalg.norm(udd)
        assert np.array_equal(lam, [1.0])


# --- configuration errors ------------------------------------------------------------------


@pytest.mark.parametrize(("change", "message"), [
    ({"space": "plane"}, "surface.space"),
    ({"parameters": []}, "r = 0"),
    ({"parameters": ["x", "x", "a1", "a2", "a3"]}, "distinct identifiers"),
    ({"phi": ["x", "y", "z"]}, "6 expressions"),
    ({"phi": ["x", "w*x", "z", "al", "th", "ps"]}, r"unknown name\(s\) \['w'\]"),
    ({"phi": ["x", "gamma(x)", "z", "al", "th", "ps"]}, "not supported"),
    ({"phi": ["x", "a*x +", "z", "al", "th", "ps"]}, "cannot parse"),
    ({"phi": ["x**3", "z", "b*z", "al", "th", "ps"]}, "loses rank"),
    ({"normals": [[1, 0, 0, 0, 0, 0]]}, "does not hold symbolically"),
    ({"normals": [[1, 0, 0]]}, "columns of 6 expressions"),
    ({"inverse": "newton"}, "surface.inverse"),
    ({"domain": {"x": [1.0, 0.0]}}, "low < high"),
    ({"colour": 1}, "unknown field 'surface.colour'"),
    ({"constants": {"x": 1.0}}, "also parameters"),
])
def test_surface_errors_name_the_field(change, message):
    table = {**PLANE, **change}
    with pytest.raises(SurfaceError, match=message):
        parse_surface(table)


def test_closed_form_inverse_refused_where_none_exists():
    table = {"space": "position", "parameters": ["s"],
             "phi": ["cos(s)", "sin(s)", "0"], "inverse": "closed_form",
             "domain": {"s": [-1.0, 1.0]}}
    with pytest.raises(SurfaceError, match="no closed form"):
        parse_surface(table)
    del table["inverse"]
    assert parse_surface(table).inverse is None  # Gauss-Newton in the generated code
