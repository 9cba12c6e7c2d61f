"""derive/contact.py: the [contact] table, validation, reciprocal coordinates, Raibert-Craig."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.contact import (
    ContactError,
    check_contact,
    force_transform,
    motion_transform,
    parse_contact,
    reciprocal_complement,
    rotation_twist,
    unit_force,
)

from reference import null_space, random_contact, rel_err

FRAME = "tcp"
FIG1 = {"vertices": [{"position": [0.0, 0.25, 0.0], "normal": [0.0, 0.3, -1.0]},
                     {"position": [0.0, -0.25, 0.0], "normal": [1.0, -0.2, 0.3]}]}


def test_force_and_motion_transforms_are_pinocchios_inverse_action():
    """motion_transform(R, p), force_transform(R, p) (A -> B, B = SE3(R, p) in A) equal
    Pinocchio's action and dual action matrices of SE3(R, p)^-1 and its actInv on a Motion
    and a Force; the power is invariant. Exact algebra on O(1) entries: 1e-14 relative."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = pin.exp3(rng.standard_normal(3))
        p = rng.standard_normal(3)
        M = pin.SE3(R, p)
        Xm, Xf = motion_transform(R, p), force_transform(R, p)
        assert rel_err(Xm, M.inverse().toActionMatrix()) <= 1e-14
        assert rel_err(Xf, M.inverse().toDualActionMatrix()) <= 1e-14
        m, f = rng.standard_normal(6), rng.standard_normal(6)
        assert rel_err(Xm @ m, M.actInv(pin.Motion(m)).vector) <= 1e-14
        assert rel_err(Xf @ f, M.actInv(pin.Force(f)).vector) <= 1e-14
        scale = np.linalg.norm(Xf @ f) * np.linalg.norm(Xm @ m)
        assert abs((Xf @ f) @ (Xm @ m) - f @ m) <= 1e-14 * scale  # the power is invariant


def test_unit_force_and_rotation_twist_are_pinocchios_placed_vectors():
    """[d; p x d] and [p x a; a] are a unit force and a unit rotation placed at p: Pinocchio's
    SE3(1, p).act of Force(d, 0) and Motion(0, a) (exact algebra: 1e-14 relative)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        p, d = rng.standard_normal(3), rng.standard_normal(3)
        place = pin.SE3(np.eye(3), p)
        unit = d / np.linalg.norm(d)
        assert rel_err(unit_force(p, d), place.act(pin.Force(unit, np.zeros(3))).vector) <= 1e-14
        assert rel_err(rotation_twist(p, d),
                       place.act(pin.Motion(np.zeros(3), unit)).vector) <= 1e-14


def test_unit_force_and_rotation_twist_are_reciprocal_when_the_lines_meet():
    """A pure force and a pure rotation whose lines intersect do no work on each other."""
    p, d, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, 0.5]), np.array([0.0, 1.0, 1.0])
    assert abs(unit_force(p, d) @ rotation_twist(p, a)) < 1e-15
    assert abs(unit_force(p, d) @ rotation_twist(p + [0.0, 0.0, 0.1], a)) > 1e-3


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5])
def test_reciprocal_complement_both_ways(r):
    rng = np.random.default_rng(r)
    N, _ = random_contact(rng, r)
    T = reciprocal_complement(N)
    assert T.shape == (6, 6 - r) and np.abs(N.T @ T).max() < 1e-14
    N2 = reciprocal_complement(T)
    assert np.linalg.matrix_rank(np.hstack([N, N2])) == r  # the same subspace back


@pytest.mark.parametrize(("N", "T", "message"), [
    (np.zeros((6, 0)), None, "r = 0 outside 1..5"),
    (np.eye(6), None, "r = 6 outside 1..5"),
    (np.ones((5, 2)), None, "6 x r"),
    (np.column_stack([np.eye(6)[:, 0], 2 * np.eye(6)[:, 0]]), None, "linearly dependent"),
    (np.eye(6)[:, :2], np.eye(6)[:, 1:5], "N^T T = 0 violated"),
    (np.eye(6)[:, :2], np.eye(6)[:, 2:5], "T must be 6 x 4"),
])
def test_check_contact_errors(N, T, message):
    with pytest.raises(ContactError, match=message.replace("^", r"\^")):
        check_contact(N, T)


def test_parse_vertices_builds_unit_force_columns():
    spec = parse_contact(FIG1, FRAME)
    assert spec.kind == "vertices" and spec.rank == 2
    assert spec.normals is not None
    assert np.abs(np.linalg.norm(spec.normals, axis=1) - 1.0).max() <= 1e-15  # normalised


@pytest.mark.parametrize(("table", "message"), [
    ({}, "exactly one of"),
    ({"rank": 2, "normals": [[1, 0, 0, 0, 0, 0]]}, "exactly one of"),
    ({"rank": 0}, "contact.rank"),
    ({"rank": True}, "contact.rank"),
    ({"rank": 2, "frame": "world"}, "contact.frame"),
    ({"normals": [[1, 0, 0, 0, 0, 0]], "frame": "elbow"}, "contact.frame"),
    ({"normals": [[1, 0, 0, 0, 0]]}, "contact.normals"),
    ({"normals": [[1, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0]]}, "linearly dependent"),
    ({"tangents": [[1, 0, 0, 0, 0, 0]] * 6}, "contact.tangents"),
    ({"vertices": [{"position": [0, 0, 0]}]}, r"contact.vertices\[0\]"),
    ({"vertices": [{"position": [0, 0, 0], "normal": [0, 0, 0]}]}, "zero vector"),
    ({"vertices": [{"position": [0, 0, "a"], "normal": [0, 0, 1]}]}, "position"),
    ({"vertices": [{"position": [0, 0, 0], "normal": [0, 0, 1]}] * 2}, "linearly dependent"),
    ({"normal": [[1, 0, 0, 0, 0, 0]]}, "unknown field 'contact.normal'"),
    ({"rank": 2, "unilateral": 1}, "contact.unilateral: true or false"),
    ({"tangents": [[1, 0, 0, 0, 0, 0]], "unilateral": True}, "contact.unilateral: N is the"),
])
def test_parse_contact_errors_name_the_field(table, message):
    with pytest.raises(ContactError, match=message):
        parse_contact(table, FRAME)


@pytest.mark.parametrize(("table", "unilateral"), [
    (FIG1, True),                                                  # a vertex only pushes
    ({**FIG1, "unilateral": False}, False),
    ({"normals": [[0, 0, 1, 0, 0, 0]]}, False),                    # normals: bilateral
    ({"normals": [[0, 0, 1, 0, 0, 0]], "unilateral": True}, True),
    ({"rank": 3}, False),
    ({"tangents": [[1, 0, 0, 0, 0, 0]]}, False),
])
def test_parse_contact_unilateral_defaults(table, unilateral):
    """``[contact] unilateral``: true by default for vertices (000 Fig. 1: a vertex touching a
    face can only push), false for normals, rank and tangents, overridable except for
    tangents (N is then a complement with arbitrary column signs: refused above)."""
    assert parse_contact(table, FRAME).unilateral is unilateral


def test_parse_tangents_of_the_cone_in_a_groove():
    """000 Fig. 2: rotation about the cone's axis and translation along the groove (neither
    parallel nor perpendicular) leave r = 4."""
    t1 = rotation_twist([0.1, 0.0, 0.2], [0.0, 0.0, 1.0])
    t2 = np.concatenate([[1.0, 0.0, 1.0], np.zeros(3)])
    spec = parse_contact({"tangents": [t1.tolist(), t2.tolist()]}, FRAME)
    assert spec.kind == "tangents" and spec.rank == 4


# --- Raibert-Craig: no constraint frame with a 0/1 selection spans the Fig. 1 normals ---------


def _klein(S: np.ndarray) -> np.ndarray:
    """S^T Pi S with Pi = [[0, 1], [1, 0]]: the reciprocal product of wrenches with themselves
    (twice the moment about their own line), invariant under rigid frame changes."""
    return S[:3].T @ S[3:] + S[3:].T @ S[:3]


def _invariants(S: np.ndarray) -> tuple[int, int, int]:
    """Frame-independent invariants of range(S) (force vectors): signature of the Klein form
    (Sylvester's law of inertia: congruence S -> S C keeps it) and the dimension of the pure
    couples it contains."""
    ev = np.linalg.eigvalsh(_klein(S))
    tol = 1e-9 * max(1.0, np.abs(ev).max())
    couples = S.shape[1] - np.linalg.matrix_rank(S[:3], tol=1e-9)
    return int((ev > tol).sum()), int((ev < -tol).sum()), couples


def raibert_craig_spans(N: np.ndarray) -> list[tuple[int, ...]]:
    """Selections of r of a constraint frame's six unit forces/couples whose invariants match
    range(N); an empty list proves that no frame, anywhere, with any 0/1 selection spans N."""
    r = N.shape[1]
    target = _invariants(N)
    return [sel for sel in itertools.combinations(range(6), r)
            if _invariants(np.eye(6)[:, sel]) == target]


def test_no_raibert_craig_frame_spans_the_two_skew_contacts():
    spec = parse_contact(FIG1, FRAME)
    assert spec.positions is not None and spec.normals is not None
    N = np.column_stack([unit_force(p, n) for p, n in zip(spec.positions, spec.normals,
                                                          strict=True)])
    assert raibert_craig_spans(N) == []


def test_raibert_craig_check_accepts_what_a_frame_can_describe():
    """A face on a plane (force along z, couples about x, y) is a 0/1 selection, wherever the
    frame is: the check must not reject it."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        frame = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3))
        plane = frame.toDualActionMatrix() @ np.eye(6)[:, [2, 3, 4]]  # frame -> world
        assert raibert_craig_spans(plane) != []
    assert null_space(np.eye(6)[:, [2, 3, 4]]).shape == (6, 3)
