"""Closed-loop scenarios of paper 001 on the generated C: ``cole_scenario`` (Theorem 3's
control law (24), ``cole_control``, on ``SurfacePlant``) and ``hand_scenario`` (Theorem 4,
``hand_control``, on ``HandPlant``).

``cole_scenario`` runs one of the paper's examples: a desired trajectory (u_d, lambda_d) on the
task's surface, an initial position error on the surface and an initial force-integrator state,
so that the decays of Theorems 1-2 can be compared with e'' + k_v e' + k_p e = 0 (19) and
e_f + k_f int e_f = 0 (23). ``numeric_surface`` turns the task's sympy surface into the
plant's numeric ``Surface``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp

from ...derive.surfaces import SurfaceSpec
from ...derive.task import Task
from ..core import GeneratedModule
from ..simulation import HandPlant, State, Surface, SurfacePlant, simulate
from .common import Log

Sample = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # u_d, u_d', u_d'', lambda_d
Trajectory = Callable[[float], Sample]


def _affine_inverse(phi: sp.Matrix, u: tuple[sp.Symbol, ...], X: tuple[sp.Symbol, ...]
                    ) -> list[sp.Expr] | None:
    """u_j = (X_i - c) / a where a component phi_i = a u_j + c has a, c free of u."""
    out = []
    for uj in u:
        for i, expr in enumerate(phi):
            a = sp.diff(expr, uj)
            rest = sp.expand(expr - a * uj)
            if a != 0 and not (a.free_symbols | rest.free_symbols) & set(u):
                out.append((X[i] - rest) / a)
                break
        else:
            return None
    return out


def numeric_surface(spec: SurfaceSpec) -> Surface:
    """The plant's surface from the task file's own ``[surface]`` table (``spec.source``), not
    from derive's results: phi parsed by sympy with the constants substituted, J_r and
    J_r_dot u_dot by sympy differentiation here, B the task's normals normalised in numpy (or
    None: the plant's SVD null space of J_r^T) and the closed-form inverse where each parameter
    appears alone and affinely in a component of phi."""
    table = spec.source
    names = list(table["parameters"])
    u = tuple(sp.Symbol(n, real=True) for n in names)
    values = {k: sp.Float(v) for k, v in dict(table.get("constants", {})).items()}
    local = {n: s for n, s in zip(names, u, strict=True)}

    def parse(text: Any) -> sp.Expr:
        return sp.sympify(text, locals=local, convert_xor=True).subs(values)

    phi_expr = sp.Matrix([parse(e) for e in table["phi"]])
    J_r_expr = phi_expr.jacobian(sp.Matrix(u))
    ud = tuple(sp.Symbol(f"ud_{n}", real=True) for n in names)
    J_r_dot_u_dot = (J_r_expr * sp.Matrix(ud)).jacobian(sp.Matrix(u)) * sp.Matrix(ud)
    m, r = phi_expr.shape[0], len(u)
    X = tuple(sp.Symbol(f"X{i}", real=True) for i in range(m))
    phi = sp.lambdify(u, phi_expr, "numpy")
    J_r = sp.lambdify(u, J_r_expr, "numpy")
    Jr_dot_ud = sp.lambdify(u + ud, J_r_dot_u_dot, "numpy")
    normals = table.get("normals")
    B = None
    if isinstance(normals, list):
        B = sp.lambdify(u, sp.Matrix([[parse(e) for e in col] for col in normals]).T, "numpy")
    inverse_expr = _affine_inverse(phi_expr, u, X)
    inverse = sp.lambdify(X, sp.Matrix(inverse_expr), "numpy") if inverse_expr else None

    def vector(f: Callable[..., Any]) -> Callable[..., np.ndarray]:
        return lambda *args: np.asarray(f(*np.concatenate(args)), dtype=float).reshape(-1)

    def unit_B(x: np.ndarray) -> np.ndarray:
        assert B is not None
        b = np.asarray(B(*x), dtype=float).reshape(m, -1)
        return b / np.linalg.norm(b, axis=0)

    return Surface(
        spec.space, m, r, vector(phi),
        lambda x: np.asarray(J_r(*x), dtype=float).reshape(m, r), vector(Jr_dot_ud),
        None if B is None else unit_B, None if inverse is None else vector(inverse))


def peg_trajectory(t: float) -> Sample:
    """001 Example 1: u_d = z0 cos t + offset (z0 = 5 cm, offset 0.2 m), lambda_d = [1, 0]."""
    return (np.array([0.05 * np.cos(t) + 0.2]), np.array([-0.05 * np.sin(t)]),
            np.array([-0.05 * np.cos(t)]), np.array([1.0, 0.0]))


def sphere_trajectory(t: float, c: float = 0.3) -> Sample:
    """001 Example 2: u_d = [c t, 0, 0], lambda_d = [0, 0, 2] (2 N along the inward normal)."""
    return (np.array([c * t, 0.0, 0.0]), np.array([c, 0.0, 0.0]), np.zeros(3),
            np.array([0.0, 0.0, 2.0]))


def figure8_trajectory(u_ref: np.ndarray, size: float = 0.1, omega: float = 1.0
                       ) -> Trajectory:
    """001 Example 3 with the erratum fixed: (x, z) = (x0 + size sin(2 w t) / 2,
    z0 + size sin(w t)) traces a figure 8 (the printed cos(w t)/2, sin(w t) is an ellipse);
    orientation fixed at the reference angles; lambda_d = 1."""
    def trajectory(t: float) -> Sample:
        s1, c1 = np.sin(omega * t), np.cos(omega * t)
        s2, c2 = np.sin(2 * omega * t), np.cos(2 * omega * t)
        u = u_ref.copy()
        ud, udd = np.zeros(5), np.zeros(5)
        u[0] += size * s2 / 2
        ud[0], udd[0] = size * omega * c2, -2 * size * omega**2 * s2
        u[1] += size * s1
        ud[1], udd[1] = size * omega * c1, -size * omega**2 * s1
        return u, ud, udd, np.array([1.0])
    return trajectory


def cole_scenario(module: GeneratedModule, task: Task, trajectory: Trajectory,
                  q_ref: np.ndarray, u_offset: np.ndarray, z0: np.ndarray,
                  k_p: float = 100.0, k_v: float = 20.0, k_f: float = 5.0,
                  duration: float = 2.0, dt: float = 1e-3) -> Log:
    """Start on the surface at u_d(0) + ``u_offset`` at rest, with the integrator at ``z0``;
    track (u_d, lambda_d) with ``cole_control``. Logged per sample: e_r, e_f (the controller's
    values from the measured state and wrench), e_r_true, e_rd_true, e_f_true (from the plant's
    u, u', lambda), sensor_gap (|lambda from the previous sample's wrench in this sample's
    basis - the previous plant lambda|: the delayed sensor on a moving surface), the plant's
    lambda, the surface error
    |X - phi(u)| of the plant and the instantaneous identities of Theorems 1-2 on the plant's
    exact dynamics: |u'' - (u_d'' + k_v e_r' + k_p e_r)| and |lambda - (lambda_d + k_f z+)|."""
    assert task.surface is not None
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    u0 = trajectory(0.0)[0] + u_offset
    q0 = plant.place(u0, q_ref)
    state0 = State(q0, np.zeros(task.robot.nv), u0, np.zeros(task.surface.r))
    fn, surface_fn = module["cole_control"], module["surface"]
    gauss_newton = "u_guess" in [p.name for p in fn.inputs]
    log = Log()
    z = np.asarray(z0, dtype=float).copy()
    last: dict[str, Any] = {}
    u_prev = u0.copy()
    z0 = z.copy()

    def controller(t: float, x: State) -> np.ndarray:
        nonlocal z, u_prev
        u_d, u_dot_d, u_ddot_d, lambda_d = trajectory(t)
        if "wrench" in last:  # the sensor reads the previous sample's wrench
            f_meas = last["wrench"]
        else:  # at rest before t = 0, holding lambda_d + k_f z0
            _, _, _, P_T = plant.kinematics(x.q, x.v)
            B_0 = surface_fn(u=x.y, u_dot=x.y_dot)["B"].reshape(len(P_T), -1)
            f_meas = np.linalg.solve(P_T, B_0 @ (lambda_d + k_f * z))
        extra = {"u_guess": u_prev} if gauss_newton else {}
        out = fn(q=x.q, q_dot=x.v, **extra, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                 lambda_d=lambda_d,
                 f_meas=f_meas, z=z, k_p=np.array([k_p]), k_v=np.array([k_v]),
                 k_f=np.array([k_f]), dt=np.array([dt]))
        z, u_prev = out["z_next"], out["u"]
        dyn = plant.solve(x, out["tau"], stabilize=False)
        last["wrench"] = dyn.wrench
        # lambda in the controller's basis (the generated surface's B); the plant's is its own
        B_c = surface_fn(u=x.y, u_dot=x.y_dot)["B"].reshape(len(dyn.mu), -1)
        lam = np.linalg.lstsq(B_c, dyn.mu, rcond=None)[0]
        e_rd = u_dot_d - out["u_dot"]
        commanded = u_ddot_d + k_v * e_rd + k_p * out["e_r"]
        sensor_gap = float(np.linalg.norm(out["lambda"] - last.get("lam", lambda_d + k_f * z0)))
        last["lam"] = lam
        log.add(t=t, e_r=out["e_r"], e_rd=e_rd, e_f=out["e_f"], lam=lam, lambda_d=lambda_d,
                e_f_true=lambda_d - lam, sensor_gap=sensor_gap,
                normal_gap=float(np.linalg.norm(B_c @ lam - dyn.mu)
                                 / max(1.0, float(np.linalg.norm(dyn.mu)))),
                e_r_true=u_d - x.y, e_rd_true=u_dot_d - x.y_dot,
                surface_error=float(np.linalg.norm(plant.error(x))),
                u_true=x.y, u_meas=out["u"], residual=out["residual"].item(),
                motion_identity=float(np.linalg.norm(dyn.u_ddot - commanded)
                                      / max(1.0, float(np.linalg.norm(commanded)))),
                force_identity=float(np.linalg.norm(lam - (lambda_d + k_f * z))
                                     / max(1.0, float(np.linalg.norm(lambda_d)))))
        return out["tau"]

    simulate(plant, controller, state0, dt, duration)
    return log


HAND_REFERENCE_Q = np.array([0.067937, 0.310082, -0.620164] * 3)


def pen_figure8(size: float = 0.02, omega: float = 2.0, force: float = 0.5) -> Trajectory:
    """The pen tip's figure 8 on the plane: (x, y) = (size sin(2 w t) / 2, size sin(w t)),
    the pen's angles held at 0, lambda_d = ``force`` N."""
    base = figure8_trajectory(np.zeros(5), size, omega)

    def trajectory(t: float) -> Sample:
        u, ud, udd, _ = base(t)
        return u, ud, udd, np.array([force])
    return trajectory


def hand_scenario(module: GeneratedModule, task: Task, trajectory: Trajectory,
                  u_offset: np.ndarray, z0: np.ndarray, k_p: float = 100.0, k_v: float = 20.0,
                  k_f: float = 5.0, mu: float = 0.8, margin: float = 0.2, s_max: float = 20.0,
                  duration: float = 1.5, dt: float = 1e-3,
                  plant_task: Task | None = None) -> Log:
    """Theorem 4 on ``HandPlant``: the hand of ``task`` moves the grasped object so that its tool
    point follows (u_d, lambda_d) on the plane. ``plant_task`` (default ``task``) gives the
    plant's object, e.g. the real pen while the controller was derived for a massless one.
    Logged: e_r, e_f, e_r_true and e_rd_true (from the plant's object pose), the plant's lambda,
    commanded and actual friction margins, the squeeze,
    the identities (19), (23) on the plant's exact dynamics, and the surface error."""
    assert task.surface is not None and task.grasp is not None
    real = plant_task or task
    assert real.grasp is not None
    spec = task.surface
    surface = numeric_surface(spec)
    shape = SurfacePlant(real.robot.model, real.robot.frame, surface)  # phi, J_r, B
    u_zero = np.zeros(spec.r)
    normal = shape.B(u_zero)[:3, 0]
    plant = HandPlant(real.robot.model, real.grasp, normal, shape.phi(u_zero)[:3])
    tool = SurfacePlant(plant.obj, "tool", surface)  # the tool frame's X, J_A from Pinocchio
    u0 = trajectory(0.0)[0] + u_offset
    # u_d(0) first, then the offset start from there: Newton from HAND_REFERENCE_Q straight to
    # an offset pose can end in another basin (2 mm off for pen_figure8's test offset)
    q_d0, _ = plant.place(shape.phi(trajectory(0.0)[0]), HAND_REFERENCE_Q)
    q0, qo0 = plant.place(shape.phi(u0), q_d0)
    state0 = State(q0, np.zeros(real.robot.nv), qo0, np.zeros(6))
    fn = module["hand_control"]
    gauss_newton = "u_guess" in [p.name for p in fn.inputs]
    last_u = [u0.copy()]
    log = Log()
    z = np.asarray(z0, dtype=float).copy()
    last: dict[str, float] = {}

    def controller(t: float, x: State) -> np.ndarray:
        nonlocal z
        u_d, u_dot_d, u_ddot_d, lambda_d = trajectory(t)
        f_s = last.get("f_s", float((lambda_d + k_f * z)[0]))
        f_meas = np.concatenate([plant.n * f_s, np.zeros(3)])
        extra = {"u_guess": last_u[0]} if gauss_newton else {}
        out = fn(q=x.q, q_dot=x.v, **extra, u_d=u_d, u_dot_d=u_dot_d, u_ddot_d=u_ddot_d,
                 lambda_d=lambda_d,
                 f_meas=f_meas, z=z, k_p=np.array([k_p]), k_v=np.array([k_v]),
                 k_f=np.array([k_f]), dt=np.array([dt]), mu=np.array([mu]),
                 margin=np.array([margin]), s_max=np.array([s_max]),
                 k_t=np.array([1.0]))  # the plant's reading has no f_T: k_t has no effect
        z, last_u[0] = out["z_next"], out["u"]
        dyn = plant.solve(x, out["tau"], stabilize=False)
        last["f_s"] = dyn.f_s
        X, J_A, JAdot_vo, _ = tool.kinematics(x.y, x.y_dot)
        u_exact = tool.coordinates(X)
        u_true = out["u"] if u_exact is None else u_exact
        J_r = tool.J_r(u_true)
        ud_true = np.linalg.lstsq(J_r, J_A @ x.y_dot, rcond=None)[0]
        J_r_dot_u_dot = tool.J_r_dot_u_dot(u_true, ud_true)
        udd_true = np.linalg.lstsq(J_r, J_A @ dyn.v_dot_o + JAdot_vo - J_r_dot_u_dot, rcond=None)[0]
        commanded = u_ddot_d + k_v * (u_dot_d - out["u_dot"]) + k_p * out["e_r"]
        p_h, J_h, _ = plant.points(plant.hand, plant.hd, x.q, x.v, plant.tips)
        p_c, J_oc, _ = plant.points(plant.obj, plant.od, x.y, x.y_dot, plant.contacts)
        log.add(t=t, e_r=out["e_r"], e_rd=u_dot_d - out["u_dot"], e_f=out["e_f"], lam=dyn.f_s,
                e_r_true=u_d - u_true, e_rd_true=u_dot_d - ud_true,
                grasp_drift=float(np.abs(J_h @ x.v - J_oc @ x.y_dot).max()),
                lambda_d=lambda_d[0], u_true=u_true, u_meas=out["u"],
                margins=plant.friction_margins(x, dyn.f_c, mu), margins_commanded=out["margins"],
                squeeze=out["squeeze"].item(), grasp_residual=out["grasp_residual"].item(),
                f_c_gap=float(np.linalg.norm(dyn.f_c - out["f_c"])),
                motion_identity=float(np.linalg.norm(udd_true - commanded)
                                      / max(1.0, float(np.linalg.norm(commanded)))),
                force_identity=abs(dyn.f_s - float((lambda_d + k_f * z)[0]))
                / max(1.0, float(abs(lambda_d[0]))))
        return out["tau"]

    simulate(plant, controller, state0, dt, duration)
    return log
