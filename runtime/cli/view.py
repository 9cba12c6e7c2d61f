"""``hybridgen view TASK.toml``: the task's scene as one HTML file that works offline.

The robot at a configuration q, with what the task file says about its contact geometry, so
that a frame, a vertex or a normal can be checked by eye before any code is generated:

- the operational frame: an axes triad (x red, y green, z blue);
- ``[contact]`` (000): each vertex (a sphere at R r_i + o) with its face normal n_i (an arrow
  from the vertex, world axes) and a square of the face it touches; ``normals``: each column of
  N drawn as its wrench: a force along its central axis (single head) or a pure couple at o
  (double head); ``tangents``: each column of T as its twist (an arrow along the translation,
  or a double-headed arrow along the rotation axis);
- ``[surface]`` (001): the locus of the frame's position, phi_x(u) over ``domain`` (a patch for
  two moving parameters, a curve for one), and the force columns of B (those with no angular
  part) at the surface point nearest the frame;
- ``[environment]`` (003): the locus of Γ_x(s) over ``domain`` in the same way (the plane, the
  plate, the crank's circle);
- ``[grasp]`` (001 Sec. 5): a sphere at each fingertip frame.

The scene is meshcat's (the viewer of ``pinocchio.visualize.MeshcatVisualizer``): the robot's
URDF visual meshes (example-robot-data ships them), or, for a URDF without ``<visual>``,
capsules along its links. meshcat's static export writes the page with its three.js viewer
inlined and every mesh as base64 data, so the file needs no network and no server. The export
runs in-process: the commands go to meshcat's own scene tree and static-page writer (the
handlers of its zmq server) without starting that server or opening a port.
"""

from __future__ import annotations

import argparse
import html
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # imported where used: `hybridgen --help` loads no Pinocchio
    import pinocchio as pin

COLORS = {"x": 0xE53935, "y": 0x43A047, "z": 0x1E88E5, "contact": 0xFB8C00, "couple": 0x8E24AA,
          "tangent": 0x00897B, "surface": 0x26C6DA, "environment": 0xFFCA28}


class ViewError(ValueError):
    """A task or configuration the viewer cannot draw; the message names the field."""


@dataclass(frozen=True)
class Scene:
    """The written page: ``html`` and what it shows (``legend``, one line an item)."""

    html: str
    legend: tuple[str, ...]


class _Reply:
    """The reply end of meshcat's zmq socket: keeps what the scene tree answers."""

    data = b""

    def send(self, data: bytes) -> None:
        self.data = data


class _SceneWindow:
    """A ``meshcat.visualizer.ViewerWindow`` without its server: every command goes to
    meshcat's own scene tree (``ZMQWebSocketBridge.handle_zmq``) in-process, and
    ``get_scene`` returns its static page (three.js viewer inlined, commands as base64)."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        # Only the scene tree of the bridge is used: no port, no ioloop, no websocket.
        self.bridge = ZMQWebSocketBridge.__new__(ZMQWebSocketBridge)
        self.bridge.tree = SceneTree()
        self.bridge.websocket_pool = set()
        self.bridge.zmq_socket = _Reply()

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        self.bridge.handle_zmq([data["type"].encode(), data["path"].encode(),
                                umsgpack.packb(data)])
        if self.bridge.zmq_socket.data != b"ok":
            raise RuntimeError(f"meshcat refused {data['type']} {data['path']}: "
                               f"{self.bridge.zmq_socket.data.decode()}")

    def get_scene(self) -> str:
        self.bridge.handle_zmq([b"get_scene"])
        return self.bridge.zmq_socket.data.decode("utf-8")


# --- the robot ----------------------------------------------------------------------------------


def default_configuration(model: pin.Model) -> np.ndarray:
    """q (nq) at the middle of each one-coordinate joint's limits where both are finite, the
    neutral value elsewhere (a continuous joint's cos, sin = 1, 0)."""
    import pinocchio as pin

    q = pin.neutral(model)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for joint in list(model.joints)[1:]:
        i = joint.idx_q
        if joint.nq == 1 and np.isfinite(lo[i]) and np.isfinite(hi[i]) and hi[i] - lo[i] < 1e10:
            q[i] = 0.5 * (lo[i] + hi[i])
    return q


def parse_configuration(values: Sequence[float] | None, model: pin.Model, where: str = "--q",
                        reference: Sequence[float] | None = None) -> np.ndarray:
    """q (nq) from ``values``; None: the task's ``reference`` (robot.q_reference, already
    validated) or, without one, ``default_configuration``. ``ViewError`` naming ``where`` for
    a wrong count or a non-finite value."""
    if values is None:
        if reference is not None:
            return np.asarray(reference, dtype=float)
        return default_configuration(model)
    q = np.asarray(values, dtype=float)
    if q.shape != (model.nq,):
        joints = ", ".join(model.names[1:])
        raise ViewError(f"{where}: expected {model.nq} numbers (nq of the task's model, joints "
                        f"{joints}), got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ViewError(f"{where}: every value must be finite, got {list(values)}")
    return q


def _urdf_of(task: Any) -> tuple[Path, list[str]]:
    """The task's URDF and the folders its ``package://`` mesh paths resolve in."""
    from hybridgen.derive.models import example_robot_urdf

    kind, _, name = task.robot_source.partition(":")
    if kind == "example-robot-data":
        urdf = example_robot_urdf(name)
        # .../share/example-robot-data/robots/<robot>/...: package://example-robot-data/...
        share = next(p for p in urdf.parents if p.name == "example-robot-data").parent
        return urdf, [str(share)]
    urdf = Path(task.path).parent / name
    return urdf, [str(urdf.parent)]


GEOMETRIES = ("visual", "collision")  # the URDF's <visual> or <collision> meshes


def robot_geometry(task: Any, geometry: str = "visual") -> tuple[pin.GeometryModel, str]:
    """The URDF's ``<visual>`` (or ``<collision>``) geometry carried onto the task's model
    (locked joints removed) and a phrase saying so; capsules along the links (``skeleton``)
    where the URDF has none or its meshes do not load."""
    import pinocchio as pin

    model = task.robot.model
    urdf, package_dirs = _urdf_of(task)
    try:
        full = pin.buildModelFromUrdf(str(urdf))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            full_geometry = pin.buildGeomFromUrdf(
                full, str(urdf), pin.GeometryType.names[geometry.upper()],
                package_dirs=package_dirs)
    except (RuntimeError, ValueError, OSError):
        return skeleton(model), f"capsules along the links: its {geometry} meshes do not load"
    if full_geometry.ngeoms == 0:
        return skeleton(model), f"capsules along the links: the URDF has no <{geometry}>"
    result = pin.GeometryModel()
    for obj in full_geometry.geometryObjects:
        # Geometry placements are relative to the parent joint; the frame of the body they
        # belong to exists in both models (buildReducedModel keeps every frame).
        body = full.frames[obj.parentFrame]
        if not model.existFrame(body.name):
            continue
        fid = model.getFrameId(body.name)
        frame = model.frames[fid]
        obj = obj.copy()
        obj.parentJoint = frame.parentJoint
        obj.parentFrame = fid
        obj.placement = frame.placement * body.placement.inverse() * obj.placement
        if obj.meshPath.lower().endswith(".stl"):
            # STL facet normals may be zero (ur_description's are: the mesh renders black):
            # send coal's triangles instead (scaled at loading), the viewer computes normals.
            obj.meshPath, obj.meshScale = "", np.ones(3)
        result.addGeometryObject(obj)
    return result, f"the URDF's {geometry} meshes"


def skeleton(model: pin.Model) -> pin.GeometryModel:
    """Capsules from each joint to its child joints and to the frames of its body, and a
    sphere at each joint: the links of a URDF without ``<visual>``. Radius: 8 % of the median
    segment length, within 3 mm .. 30 mm."""
    import coal
    import pinocchio as pin

    segments: list[tuple[int, np.ndarray, str]] = []
    for j in range(1, model.njoints):
        if model.parents[j] > 0:
            segments.append((model.parents[j], model.jointPlacements[j].translation,
                             model.names[j]))
    for frame in model.frames:
        if frame.parentJoint > 0 and frame.type in (pin.FrameType.BODY,
                                                    pin.FrameType.FIXED_JOINT):
            segments.append((frame.parentJoint, frame.placement.translation, frame.name))
    lengths = [float(np.linalg.norm(p)) for _, p, _ in segments if np.linalg.norm(p) > 1e-6]
    radius = float(np.clip(0.08 * np.median(lengths), 3e-3, 3e-2)) if lengths else 0.02
    geometry = pin.GeometryModel()
    for j in range(1, model.njoints):
        geometry.addGeometryObject(pin.GeometryObject(
            f"joint_{model.names[j]}", j, pin.SE3.Identity(), coal.Sphere(1.6 * radius)))
    for k, (joint, p, name) in enumerate(segments):
        length = float(np.linalg.norm(p))
        if length < 1e-6:
            continue
        # coal's capsule lies along its z axis, centred: rotate z onto p, move to p / 2.
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), p / length).matrix()
        geometry.addGeometryObject(pin.GeometryObject(
            f"link_{k}_{name}", joint, pin.SE3(R, 0.5 * p), coal.Capsule(radius, 0.5 * length)))
    for obj in geometry.geometryObjects:
        obj.meshColor = np.array([0.56, 0.64, 0.68, 1.0])  # blue-grey
    return geometry


# --- markers ------------------------------------------------------------------------------------


def _material(color: int, opacity: float = 1.0) -> Any:
    import meshcat.geometry as mg

    if opacity < 1.0:
        return mg.MeshPhongMaterial(color=color, transparent=True, opacity=opacity,
                                    side=2)  # THREE.DoubleSide: a patch seen from below
    return mg.MeshPhongMaterial(color=color)


def _along(direction: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The 4 x 4 pose whose y axis (three.js cylinders lie along y) is ``direction`` (unit),
    at ``origin``."""
    import pinocchio as pin

    T = np.eye(4)
    T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), direction).matrix()
    T[:3, 3] = origin
    return T


def _arrow(vis: Any, start: np.ndarray, vector: np.ndarray, color: int, width: float,
           heads: int = 1) -> None:
    """An arrow from ``start`` along ``vector`` (m): a shaft and ``heads`` cones at its tip (2:
    a couple or a rotation, the double-headed arrow of mechanics)."""
    import meshcat.geometry as mg

    length = float(np.linalg.norm(vector))
    d = vector / length
    head = min(4.0 * width, 0.4 * length)
    shaft = length - heads * head
    vis["shaft"].set_object(mg.Cylinder(shaft, width), _material(color))
    vis["shaft"].set_transform(_along(d, start + 0.5 * shaft * d))
    for k in range(heads):
        cone = mg.Cylinder(head, radiusTop=0.0, radiusBottom=2.5 * width)
        vis[f"head{k}"].set_object(cone, _material(color))
        vis[f"head{k}"].set_transform(_along(d, start + (shaft + (k + 0.5) * head) * d))


def _sphere(vis: Any, centre: np.ndarray, radius: float, color: int) -> None:
    import meshcat.geometry as mg
    import meshcat.transformations as tf

    vis.set_object(mg.Sphere(radius), _material(color))
    vis.set_transform(tf.translation_matrix(centre))


def _square(vis: Any, centre: np.ndarray, normal: np.ndarray, side: float, color: int) -> None:
    """A thin translucent square of ``side`` (m) at ``centre``, perpendicular to ``normal``."""
    import meshcat.geometry as mg

    vis.set_object(mg.Box([side, 0.02 * side, side]), _material(color, 0.45))
    vis.set_transform(_along(normal, centre))


def _patch(vis: Any, points: np.ndarray, color: int) -> None:
    """A translucent surface through the grid ``points`` (a x b x 3, m)."""
    import meshcat.geometry as mg

    a, b, _ = points.shape
    index = np.arange(a * b).reshape(a, b)
    quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]], -1)
    faces = np.concatenate([quads[..., [0, 1, 2]].reshape(-1, 3),
                            quads[..., [0, 2, 3]].reshape(-1, 3)])
    vis.set_object(mg.TriangularMeshGeometry(points.reshape(-1, 3), faces),
                   _material(color, 0.55))


def _curve(vis: Any, points: np.ndarray, color: int, width: float) -> None:
    """A tube of cylinders through ``points`` (n x 3, m)."""
    import meshcat.geometry as mg

    for k in range(len(points) - 1):
        step = points[k + 1] - points[k]
        length = float(np.linalg.norm(step))
        if length < 1e-9:
            continue
        vis[f"piece{k}"].set_object(mg.Cylinder(length, width), _material(color, 0.8))
        vis[f"piece{k}"].set_transform(_along(step / length, points[k] + 0.5 * step))


def _wrench_line(w: np.ndarray, o: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """(point, unit direction, is_couple) of a force vector w = [f; n] about o: a point of
    its central axis, o + f x n / |f|^2, and f; or o and n for a pure couple (000 Sec. 3)."""
    f, n = w[:3], w[3:]
    if np.linalg.norm(f) > 1e-9 * max(float(np.linalg.norm(n)), 1.0):
        return o + np.cross(f, n) / f.dot(f), f / np.linalg.norm(f), False
    return o, n / np.linalg.norm(n), True


def _twist_line(t: np.ndarray, o: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """(point, unit direction, is_rotation) of a motion vector t = [v; w] about o: a point of
    its screw axis, o + w x v / |w|^2, and w; or o and v for a pure translation."""
    v, w = t[:3], t[3:]
    if np.linalg.norm(w) > 1e-9 * max(float(np.linalg.norm(v)), 1.0):
        return o + np.cross(w, v) / w.dot(w), w / np.linalg.norm(w), True
    return o, v / np.linalg.norm(v), False


def _contact_markers(vis: Any, spec: Any, R: np.ndarray, o: np.ndarray, size: float,
                     legend: list[str]) -> None:
    """[contact]: vertices with their normals and faces, or the columns of N or T."""
    width = 0.025 * size
    if spec.kind == "vertices":
        for i, (r, n) in enumerate(zip(spec.positions, spec.normals, strict=True)):
            p = o + R @ r
            _sphere(vis[f"contact/vertex{i}"], p, 2.5 * width, COLORS["contact"])
            _arrow(vis[f"contact/normal{i}"], p, size * n, COLORS["contact"], width)
            _square(vis[f"contact/face{i}"], p, n, 0.8 * size, COLORS["contact"])
        legend.append(f"contact (000): {spec.rank} vertices (orange spheres), face normals "
                      "n_i into the environment (arrows) and the faces (squares)")
        return
    if spec.kind == "runtime":
        legend.append(f"contact (000): r = {spec.rank}, N and T are run-time inputs: nothing "
                      "to draw")
        return
    V = np.asarray(spec.vectors, dtype=float)
    if spec.frame == "operational":
        V = np.vstack([R @ V[:3], R @ V[3:]])
    else:  # world coordinates about the world origin -> about o
        V = (np.vstack([V[:3], V[3:] - np.cross(o, V[:3].T).T]) if spec.kind == "normals"
             else np.vstack([V[:3] - np.cross(o, V[3:].T).T, V[3:]]))
    for i, column in enumerate(V.T):
        if spec.kind == "normals":
            point, d, double = _wrench_line(column, o)
            color = COLORS["couple"] if double else COLORS["contact"]
        else:
            point, d, double = _twist_line(column, o)
            color = COLORS["tangent"]
        _arrow(vis[f"contact/{spec.kind}{i}"], point, size * d, color, width, 2 if double else 1)
    if spec.kind == "normals":
        legend.append(f"contact (000): the {spec.rank} columns of N as wrenches: forces along "
                      "their central axes (orange), couples (purple, double head)")
    else:
        legend.append(f"contact (000): the {6 - spec.rank} columns of T as twists: "
                      "translations (teal), rotations about their axes (teal, double head)")


def _locus(phi_x: Any, names: Sequence[Any], domain: Sequence[tuple[float, float]],
           order: Sequence[int]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The position part phi_x (3 sympy expressions in ``names``) sampled over ``domain``:
    on an a x b grid of the first two parameters of ``order`` that move it (a x 1 for one,
    1 x 1 for none), the others held at their domain's middle. Returns the points
    (a x b x 3, m), the parameters there (a x b x len(names)) and the moving ones' indices."""
    import sympy as sp

    moving = [j for j in order if any(names[j] in e.free_symbols for e in phi_x)][:2]
    count = 41 if len(moving) == 1 else 25
    axes = [np.linspace(domain[j][0], domain[j][1], count) for j in moving] + [np.zeros(1)]
    grid = np.meshgrid(*axes[:2], indexing="ij")
    params = np.empty(grid[0].shape + (len(names),))
    params[...] = [0.5 * (lo + hi) for lo, hi in domain]
    for j, values in zip(moving, grid, strict=False):
        params[..., j] = values
    f = sp.lambdify(list(names), list(phi_x), "numpy")
    xyz = np.stack([np.broadcast_to(np.asarray(c, dtype=float), grid[0].shape)
                    for c in f(*np.moveaxis(params, -1, 0))], -1)
    return xyz, params, moving


def _draw_locus(vis: Any, grid: np.ndarray, color: int, size: float) -> None:
    if grid.shape[0] > 1 and grid.shape[1] > 1:
        _patch(vis, grid, color)
    elif grid.shape[0] > 1:
        _curve(vis, grid[:, 0], color, 0.02 * size)
    else:
        _sphere(vis, grid[0, 0], 0.06 * size, color)


def _surface_markers(vis: Any, spec: Any, o: np.ndarray, size: float, legend: list[str]
                     ) -> np.ndarray:
    """[surface]: phi_x(u) over the domain and B's force columns at the point nearest o;
    returns the locus's points (n x 3)."""
    grid, params, moving = _locus(spec.phi[:3, 0], spec.u, spec.domain, range(spec.r))
    _draw_locus(vis["surface/locus"], grid, COLORS["surface"], size)
    names = ", ".join(str(spec.u[j]) for j in moving) or "none"
    legend.append(f"surface (001): the frame's position phi_x(u) over the domain of {names} "
                  "(cyan)")
    flat = grid.reshape(-1, 3)
    if spec.B is None:
        return flat
    import sympy as sp

    k = int(np.argmin(np.linalg.norm(flat - o, axis=1)))
    u = params.reshape(-1, spec.r)[k]
    B = np.array(sp.lambdify(list(spec.u), spec.B, "numpy")(*u), dtype=float)
    drawn = 0
    for i, column in enumerate(B.T):
        if spec.space == "pose" and np.linalg.norm(column[3:]) > 1e-12:
            continue  # the dual of roll-pitch-yaw rates: no direction in space
        f = column[:3]
        if np.linalg.norm(f) < 1e-12:
            continue
        _arrow(vis[f"surface/B{i}"], flat[k], size * f / np.linalg.norm(f), COLORS["contact"],
               0.025 * size)
        drawn += 1
    if drawn:
        legend.append(f"surface (001): {drawn} force column(s) of B at the surface point "
                      "nearest the frame (orange arrows)")
    return flat


def _environment_markers(vis: Any, spec: Any, size: float, legend: list[str]) -> np.ndarray:
    """[environment]: Γ_x(s) over the domain, kinematic coordinates first (the surface the
    tool slides on), dynamic ones at their domain's middle; returns the locus's points."""
    names = spec.s
    order = list(range(spec.d, len(names))) + list(range(spec.d))
    grid, _, moving = _locus(spec.Gamma[:3, 0], names, spec.domain, order)
    _draw_locus(vis["environment/locus"], grid, COLORS["environment"], size)
    legend.append("environment (003): the frame's position Gamma_x(s) over the domain of "
                  f"{', '.join(str(names[j]) for j in moving) or 'none'} (yellow)")
    return grid.reshape(-1, 3)


def _grasp_markers(vis: Any, spec: Any, data: pin.Data, size: float, legend: list[str]
                   ) -> None:
    for i, fid in enumerate(spec.frame_ids):
        _sphere(vis[f"grasp/fingertip{i}"], data.oMf[fid].translation, 0.1 * size,
                COLORS["contact"])
    legend.append(f"grasp (001 Sec. 5): the {spec.fingers} fingertip frames (orange spheres)")


def _triad(vis: Any, R: np.ndarray, o: np.ndarray, size: float) -> None:
    for k, axis in enumerate("xyz"):
        _arrow(vis[f"frame/{axis}"], o, size * R[:, k], COLORS[axis], 0.03 * size)


def _scene_size(model: pin.Model, data: pin.Data) -> float:
    """A length for the markers (m): a quarter of the largest distance of a joint's or a
    frame's origin from their mean, 1 cm at least."""
    points = _origins(model, data)
    return max(0.25 * float(np.max(np.linalg.norm(points - points.mean(0), axis=1))), 0.01)


def _origins(model: pin.Model, data: pin.Data) -> np.ndarray:
    return np.array([M.translation for M in list(data.oMi)[1:] + list(data.oMf)])


def _camera(vis: Any, centre: np.ndarray, distance: float) -> None:
    """Look at ``centre`` from the front-right, a little above. meshcat 0.3.2's orbit controls
    turn about the origin and cannot be retargeted, so the scene (robot, markers, grid, world
    axes) is moved by -centre instead; the camera sits in three.js's y-up axes under meshcat's
    z-up world (world (x, y, z) is (x, z, -y) there)."""
    import meshcat.transformations as tf

    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(tf.translation_matrix(-centre))
    eye = distance * np.array([1.0, 0.6, 0.8]) / np.linalg.norm([1.0, 0.6, 0.8])
    vis["/Cameras/default/rotated/<object>"].set_property("position", eye.tolist())


def render(task: Any, q: np.ndarray, geometry: str = "visual") -> Scene:
    """The scene of ``task`` at ``q`` (nq) as a self-contained HTML page; the robot drawn with
    its URDF's ``geometry`` ("visual" or "collision") meshes."""
    import meshcat
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    model = task.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    shapes, kind = robot_geometry(task, geometry)
    vis = meshcat.Visualizer(window=_SceneWindow())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no get_image": a static page takes no screenshot
        viz = MeshcatVisualizer(model, shapes, shapes)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel("robot")
    viz.display(q)
    size = _scene_size(model, data)
    fid = task.robot.frame_id
    R, o = data.oMf[fid].rotation, data.oMf[fid].translation
    legend = [f"robot: {task.robot_source} at q = [{', '.join(f'{v:.4g}' for v in q)}] "
              f"({kind})",
              f"operational frame {task.robot.frame}: x red, y green, z blue "
              f"({size:.3g} m arrows)"]
    markers = vis["markers"]
    _triad(markers, R, o, size)
    if task.contact is not None:
        _contact_markers(markers, task.contact, R, o, size, legend)
    loci = []
    if task.surface is not None:
        loci.append(_surface_markers(markers, task.surface, o, size, legend))
    if task.environment is not None:
        loci.append(_environment_markers(markers, task.environment, size, legend))
    if task.grasp is not None:
        _grasp_markers(markers, task.grasp, data, size, legend)
    # Look at the operational frame, from far enough to see the robot and the loci.
    seen = np.vstack([_origins(model, data)] + loci)
    _camera(vis, o, max(1.15 * float(np.max(np.linalg.norm(seen - o, axis=1))), 8.0 * size))
    page = vis.static_html()
    return Scene(_with_legend(page, task, legend), tuple(legend))


def _with_legend(page: str, task: Any, legend: Sequence[str]) -> str:
    """meshcat's page with a title and a legend box over the scene (plain HTML, no script)."""
    title = html.escape(f"hybridgen view: {task.name}")
    items = "".join(f"<li>{html.escape(line)}</li>" for line in legend)
    box = (f'<div id="hybridgen-legend" style="position:absolute;left:8px;top:8px;'
           f'max-width:42em;padding:4px 8px;background:rgba(255,255,255,0.8);'
           f'font:12px sans-serif;border-radius:4px"><b>{title}</b> '
           f'{html.escape(task.description)}<ul style="margin:4px 0 0 0;padding-left:18px">'
           f"{items}</ul></div>")
    page = page.replace("<title>MeshCat</title>", f"<title>{title}</title>", 1)
    return page.replace("</body>", box + "\n</body>", 1)


# --- command line -------------------------------------------------------------------------------


def add_parser(sub: Any) -> None:
    """Register ``hybridgen view`` on the CLI's subparsers."""
    view = sub.add_parser("view", help="the task's robot, frame and contact geometry as one "
                          "offline HTML page (meshcat)")
    view.add_argument("task", help="task file (tasks/*.toml)")
    view.add_argument("--q", type=float, nargs="+", metavar="Q",
                      help="configuration, nq numbers in the model's joint order (default: "
                           "the task's robot.q_reference, else the middle of each joint's "
                           "limits)")
    view.add_argument("--out", help="HTML file (default: <task name>.html)")
    view.add_argument("--geometry", choices=GEOMETRIES, default="visual",
                      help="the URDF's meshes to draw (default: visual; collision meshes make "
                           "a far smaller file)")


def main(args: argparse.Namespace) -> int:
    """``hybridgen view``: write the page, print its path and legend; exit 2 on bad input."""
    from hybridgen.__main__ import _load_task_file
    from hybridgen.derive.task import TaskError

    try:
        task = _load_task_file(args.task)
        q = parse_configuration(args.q, task.robot.model, reference=task.q_reference)
        out = Path(args.out) if args.out else Path(f"{task.name}.html")
        if out.is_dir():
            raise ViewError(f"--out {out}: a folder, not a file name")
        scene = render(task, q, args.geometry)
        out.write_text(scene.html, encoding="utf-8")
    except ModuleNotFoundError as exc:
        if exc.name != "meshcat":
            raise
        print("hybridgen view: error: needs meshcat: pip install 'hybridgen[view]'",
              file=sys.stderr)
        return 2
    except (TaskError, ViewError) as exc:
        print(f"hybridgen view: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"hybridgen view: error: --out {args.out}: cannot write "
              f"({exc.strerror or exc})", file=sys.stderr)
        return 2
    print(f"{task.name} -> {out} ({len(scene.html) / 1e6:.1f} MB)")
    for line in scene.legend:
        print(f"  {line}")
    return 0


__all__ = ["Scene", "ViewError", "default_configuration", "parse_configuration", "render",
           "robot_geometry", "skeleton"]

