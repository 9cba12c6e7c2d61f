"""hybridgen.derive.spatial against pinocchio.SE3 / Motion / Force / Inertia on random values."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridgen.derive import spatial as S


def num(x) -> np.ndarray:
    return np.asarray(cs.evalf(x), dtype=float).squeeze()


def motion(m: pin.Motion) -> S.Motion:
    return S.sx(m.linear.reshape(3, 1)), S.sx(m.angular.reshape(3, 1))


def vec6(pair) -> np.ndarray:
    return np.concatenate([num(pair[0]), num(pair[1])])


# Exact algebra on O(1) values (pin's Random: unit-scale SE3, motions, forces, inertias): each
# entry is a short sum of products, so the rounding is a few ulps of the operands' scale;
# 1e-12 relative to max(||ref||_F, 1) (an absolute 1e-12 for a zero reference) leaves a factor
# ~5e3 over double precision's 2.2e-16 and fails for any wrong sign, axis or term.
EXACT = 1e-12


def assert_close(ours: np.ndarray, ref: np.ndarray, tol: float = EXACT) -> None:
    """||ours - ref||_F <= tol max(||ref||_F, 1); no numpy default rtol."""
    ours, ref = np.asarray(ours, dtype=float), np.asarray(ref, dtype=float)
    err = float(np.linalg.norm(ours - ref))
    assert err <= tol * max(float(np.linalg.norm(ref)), 1.0), (err, ours, ref)


@pytest.fixture(params=range(20))
def sample(request):
    pin.seed(request.param)
    return pin.SE3.Random(), pin.Motion.Random(), pin.Motion.Random(), pin.Force.Random(), \
        pin.Inertia.Random()


def test_placement_maps_motions_and_forces(sample):
    M, m, _, f, _ = sample
    X = S.Placement.from_se3(M)
    fs = S.sx(f.linear.reshape(3, 1)), S.sx(f.angular.reshape(3, 1))
    assert_close(vec6(X.act_motion(motion(m))), M.act(m).vector)
    assert_close(vec6(X.inv_act_motion(motion(m))), M.actInv(m).vector)
    assert_close(vec6(X.act_force(fs)), M.act(f).vector)
    assert_close(vec6(X.inv_act_force(fs)), M.actInv(f).vector)
    assert_close(num(X.homogeneous()), M.homogeneous)
    Y = S.Placement.from_se3(M.inverse())
    composed = X * Y
    assert_close(num(composed.R), np.eye(3))
    assert_close(num(composed.p), np.zeros(3))


def test_cross_products(sample):
    _, a, b, f, _ = sample
    fs = S.sx(f.linear.reshape(3, 1)), S.sx(f.angular.reshape(3, 1))
    assert_close(vec6(S.motion_cross_motion(motion(a), motion(b))), a.cross(b).vector)
    assert_close(vec6(S.motion_cross_force(motion(a), fs)), a.cross(f).vector)


def test_inertia_times_motion_and_transform(sample):
    M, m, _, _, inertia = sample
    I = S.Inertia.from_pinocchio(inertia)
    assert_close(vec6(I.times(motion(m))), (inertia * m).vector)
    moved = I.transformed(S.Placement.from_se3(M))
    assert_close(vec6(moved.times(motion(m))), (M.act(inertia) * m).vector)
    pi = S.sx(inertia.toDynamicParameters().reshape(10, 1))
    J = S.Inertia.from_dynamic_parameters(pi)
    assert_close(vec6(J.times(motion(m))), (inertia * m).vector)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, -1, 0), (0, 0, 1), (0.6, 0, 0.8)])
def test_rotation_about_axis(axis):
    angle = 0.83
    R = num(S.rotation_about_axis(np.array(axis, float), cs.cos(angle), cs.sin(angle)))
    assert_close(R, pin.AngleAxis(angle, np.array(axis, float)).matrix())


def test_skew_and_cross():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -4.0])
    assert_close(num(S.skew(S.sx(a.reshape(3, 1)))) @ b, np.cross(a, b))
    assert_close(num(S.cross(S.sx(a.reshape(3, 1)), S.sx(b.reshape(3, 1)))), np.cross(a, b))


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec = st.lists(finite, min_size=3, max_size=3).map(np.array)


@settings(max_examples=60, deadline=None)
@given(v=vec, w=vec, f=vec, n=vec, rpy=vec, p=vec)
def test_force_transform_is_the_dual_of_the_motion_transform(v, w, f, n, rpy, p):
    """<X_m m, X_f f> = <m, f> (X_f = X_m^-T, 000 Sec. 2): power is frame-invariant."""
    X = S.Placement(S.sx(pin.rpy.rpyToMatrix(rpy)), S.sx(p.reshape(3, 1)))
    m = (S.sx(v.reshape(3, 1)), S.sx(w.reshape(3, 1)))
    force = (S.sx(f.reshape(3, 1)), S.sx(n.reshape(3, 1)))
    am, af = X.act_motion(m), X.act_force(force)
    power = float(num(cs.dot(am[0], af[0]) + cs.dot(am[1], af[1])))
    # Entries up to 10: X m has terms p x (R w) up to ~|p||w|, so the rounding of the power
    # and of X^-1 X m is a few ulps of that scale, not of the (possibly cancelling) result.
    scale = 1.0 + (np.linalg.norm(v) + np.linalg.norm(p) * np.linalg.norm(w)) * (
        np.linalg.norm(f) + np.linalg.norm(n) + np.linalg.norm(p) * np.linalg.norm(f))
    assert abs(power - float(v @ f + w @ n)) <= EXACT * scale
    back = vec6(X.inv_act_motion(am))
    m_ref = np.concatenate([v, w])
    assert np.linalg.norm(back - m_ref) <= EXACT * (
        1.0 + np.linalg.norm(m_ref) + np.linalg.norm(p) * np.linalg.norm(w))
