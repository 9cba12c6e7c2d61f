"""derive/contact.py: the [contact] table, validation, reciprocal coordinates, Raibert-Craig."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import null_space as scipy_null_space
from scipy.linalg import orth, subspace_angles
from scipy.optimize import least_squares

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


# --- Raibert-Craig: Fig. 2, and a search over every frame for Figs. 1 and 2 --------------------

# Fig. 2 as the task ur5_cone_groove gives it at the identity pose: the cone's axis is the tool's
# z axis through the origin, the groove runs along [1, 0, 0.3] (73 degrees to the axis); T is the
# turn about the axis and the slide along the groove, N the four vertex forces of the task file.
GROOVE = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
FIG2_T = np.column_stack([rotation_twist([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
                          np.concatenate([GROOVE, np.zeros(3)])])
FIG2_N = np.column_stack([unit_force(p, n) for p in ([0.0, 0.0, 0.0], [0.0, 0.0, 0.1])
                          for n in ([0.0, 1.0, 0.0], [-0.3, 0.0, 1.0])])


def _axis_cosines(S: np.ndarray, kind: str) -> np.ndarray:
    """Cosines of the principal angles between the rotational parts of range(S) (omega of a
    motion, f of a force) and its pure translations (pure couples). A frame change X_m = [[R,
    0], [p^R, R]] (X_f dually) turns both by R, so the cosines are frame invariants; for a 0/1
    selection both are coordinate subspaces of R^3 and every cosine is 0 or 1."""
    turn, free = (S[3:], S[:3]) if kind == "motion" else (S[:3], S[3:])
    axes, pure = orth(turn), orth(free @ scipy_null_space(turn))
    if axes.shape[1] == 0 or pure.shape[1] == 0:
        return np.zeros(0)
    return np.linalg.svd(axes.T @ pure, compute_uv=False)


def _placed(x: np.ndarray, kind: str) -> np.ndarray:
    """The 6 x 6 coordinate change of a constraint frame at SE3(exp(x[:3]), x[3:]): the frame's
    unit twists (kind "motion") or unit wrenches ("force") in the task's coordinates."""
    frame = pin.SE3(pin.exp3(x[:3]), x[3:])
    return frame.toActionMatrix() if kind == "motion" else frame.toDualActionMatrix()


def closest_raibert_craig_frame(S: np.ndarray, kind: str, starts: int, seed: int
                                ) -> tuple[float, tuple[int, ...]]:
    """min over the selections of k = rank S of a frame's six unit vectors and over the frame's
    pose (Levenberg-Marquardt from ``starts`` random poses each) of sin(largest principal angle)
    between range(S) and the selection's span: 0 iff some constraint frame describes S (the
    search stops at the first frame within 1e-12)."""
    rng = np.random.default_rng(seed)
    Q = orth(S)
    best: tuple[float, tuple[int, ...]] = (np.inf, ())
    for sel in itertools.combinations(range(6), S.shape[1]):
        E = np.eye(6)[:, sel]

        def residual(x: np.ndarray, E: np.ndarray = E) -> np.ndarray:
            P = np.linalg.qr(_placed(x, kind) @ E)[0]
            return (P - Q @ (Q.T @ P)).ravel()

        for _ in range(starts):
            x0 = np.concatenate([np.pi * rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)])
            x = least_squares(residual, x0, method="lm", max_nfev=300).x
            gap = float(np.sin(subspace_angles(_placed(x, kind) @ E, S).max()))
            best = min(best, (gap, sel))
            if gap < 1e-12:
                return best
    return best


def test_fig2_cone_in_a_groove_is_outside_raibert_craig():
    """000 Fig. 2: T = [t1 t2] has the same Klein-form invariants as a frame's {v_x, omega_x}
    (one pure translation, indefinite), so the check above cannot reject it; but its rotation
    axis and its translation make 73 degrees, an angle no frame's selection has (cosines 0 or 1,
    ``_axis_cosines``). The task's four vertex forces span the reciprocal complement of T, with
    the same angle between their forces and their couple."""
    assert np.abs(FIG2_N.T @ FIG2_T).max() < 1e-15
    assert np.sin(subspace_angles(reciprocal_complement(FIG2_N), FIG2_T).max()) < 1e-12
    assert raibert_craig_spans(np.vstack([FIG2_T[3:], FIG2_T[:3]])) != []  # invariants blind
    for S, kind in ((FIG2_T, "motion"), (FIG2_N, "force")):
        cos = _axis_cosines(S, kind)
        assert np.isclose(cos.min(), GROOVE[2]), kind  # cos 73 deg = 0.287
        for k in range(1, 6):
            for sel in itertools.combinations(range(6), k):
                c = _axis_cosines(np.eye(6)[:, sel], kind)
                assert np.all(np.minimum(np.abs(c), np.abs(c - 1)) < 1e-12), sel


@pytest.mark.parametrize(("name", "kind", "floor"), [("fig1 N", "force", 0.3),
                                                      ("fig2 T", "motion", 0.1)])
def test_no_constraint_frame_comes_near_figs_1_and_2(name, kind, floor):
    """A search over every selection and every frame pose (3 starts each) stays at least
    ``floor`` away (sin of the largest principal angle; measured 0.316 for Fig. 1, 0.145 for
    Fig. 2; Fig. 2's N is the complementary selection of its T, same gap) from the paper's two
    contacts, while from the same starts it finds a selection hidden in a random frame to
    1e-10: the search has the power to find a frame where there is one."""
    S = {"fig1 N": np.column_stack([unit_force(v["position"], v["normal"])
                                    for v in FIG1["vertices"]]), "fig2 T": FIG2_T}[name]
    gap, _ = closest_raibert_craig_frame(S, kind, 3, seed=1)
    assert gap > floor, gap
    rng = np.random.default_rng(2)
    hidden = _placed(np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)]), kind)
    found, _ = closest_raibert_craig_frame(hidden @ np.eye(6)[:, [2, 3]], kind, 3, seed=1)
    assert found < 1e-10, found
