"""Closed-loop scenarios of paper 003 (De Luca–Manes) on the generated C, against the KKT plant
``CoupledPlant`` of (8)–(9) with the task's own [environment] expressions (``SpecEnvironment``).

Every 1 ms tick runs what a user would run: one call of the law's fused tick
(``tick_003_force`` or ``tick_003_motion``, derive/schemes/tick_003.py), which does

    environment_coordinates(q, q̇, s_prev, A = 1)  -> s_m, v_m          (18)–(19)
    filter_measures(s_m, v_m, F_m, W)              -> ṡ_m, λ_m          (17)
    force_control (20), (24)–(25) | motion_control (22), (24), (26)  -> u

in one generated function (the three separate calls where an off-model twist is added to
v_m), and the plant integrates with u held over the tick (zero-order hold, RK4, optional sub-steps).
F_m is the wrench the robot exerts on the environment as a sensor gives it: ``sensor="late"``
(default) is the plant's exact (unstabilised) wrench at the start of the previous tick, under
the previous torque (one sample late); ``sensor="sampled"`` reads it at this tick's start,
still under the previous torque (the sensor sampled just before the new torque acts: one
sample late in the torque, with the tick's drift in it); ``sensor="same"`` is the exact
same-tick wrench, the
fixed point F = F_plant(x, u(F)) of the affine loop measurement → law → plant, solved exactly
from e + 1 evaluations (7 for the 6 wrench entries).

Predicted error dynamics (derived; the tests compare the measurements with them):

- positions (24), (26): the law gives s̈ = a_ref at each tick's start and the torque is held,
  so with the plant's acceleration constant over the tick the error e = s_des − s follows the
  exact zero-order-hold solution of ë + K_V ė + K_P e = 0 (``zoh_prediction``), forced by the
  desired trajectory's Taylor remainder over the tick (zero for a line at constant speed);
- forces (25), (24): the closed loop (21) gives λ = λ_ref = λ_des + K_F (λ_des − λ_m) at the
  tick's start. With the same-tick λ_m = λ this is (I + K_F) e_λ = 0: e_λ = 0 from the first
  tick. With the one-sample-late λ_m[k] = λ[k−1] (and Y constant) it is
  e[k] = −K_F (e[k−1] + λ_des[k] − λ_des[k−1]): for a constant λ_des and K_F = 0.5 the error
  halves and flips sign every tick;
- the environment (21): under force control s_D moves by its own dynamics
  B_E s̈_D + n_E = T_Dᵀ Y_A λ_A,ref (= λ_A,ref, the W_alpha rule) (``own_dynamics``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ...derive.task import Task
from ..core import GeneratedModule
from ..simulation import CoupledPlant, State, rk4_step
from .common import Log, relative
from .environments import SpecEnvironment, robot_on_environment

References = Callable[[float], dict[str, np.ndarray]]
OffModel = Callable[[int, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

PLANE_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
PLATE_S0 = np.array([0.0, 0.421, 0.245, 0.0])
PLANE_S0 = np.array([0.48, 0.0, 0.0])


@dataclass(frozen=True)
class Gains:
    """Scalar gains, applied as multiples of the identity: K_P, K_V on s_K (24), K_PD, K_VD on
    s_D (26), K_FA on λ_A (25), K_FR on λ_R (24); K_IA (1/s) the force integral on λ_A and
    z_A_max (N s) its bound (force_control; K_IA = 0: (25) as printed). ω = 10 rad/s,
    critically damped."""

    K_P: float = 100.0
    K_V: float = 20.0
    K_PD: float = 100.0
    K_VD: float = 20.0
    K_FA: float = 0.5
    K_FR: float = 0.5
    K_IA: float = 0.0
    z_A_max: float = 0.0


@dataclass
class Setup:
    """A task's generated module, the plant on the task's environment and its runtime
    parameters (``env_params``, empty dict when the task has none)."""

    task: Task
    module: GeneratedModule
    plant: CoupledPlant
    params: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def d(self) -> int:
        return self.plant.d

    @property
    def k(self) -> int:
        return self.plant.k

    @property
    def n_reactions(self) -> int:
        return 6 - self.plant.e

    def Y(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(self.module["environment"](s=s, s_dot=np.zeros_like(s),
                                                     **self.params)["Y"])

    def state_at(self, s: np.ndarray, q_guess: np.ndarray) -> State:
        """At rest with the frame at Γ(s)."""
        q = robot_on_environment(self.plant, s, q_guess)
        return State(q, np.zeros(self.task.robot.nv), np.asarray(s, float).copy(),
                     np.zeros(s.size))


def reference_q(task: Task) -> np.ndarray:
    """The task's robot.q_reference (nq): where its environment is met at s = 0; the start
    (and the first guess of the coordinates' solve) of the crank and spring-plate runs."""
    if task.q_reference is None:
        raise ValueError(f"task '{task.name}': the scenario starts from robot.q_reference, "
                         "which the task does not declare")
    return np.array(task.q_reference)


def setup(module: GeneratedModule, task: Task, params: np.ndarray | None = None) -> Setup:
    spec = task.environment
    if spec is None:
        raise ValueError(f"task '{task.name}' has no [environment] table")
    env = SpecEnvironment(spec, None if params is None else [float(p) for p in params])
    plant = CoupledPlant(task.robot.model, env, task.robot.frame)
    extra = {"env_params": env.params.copy()} if spec.params else {}
    return Setup(task, module, plant, extra)


def _gain_inputs(st: Setup, law: str, g: Gains) -> dict[str, np.ndarray]:
    d, k, r = st.d, st.k, st.n_reactions
    out: dict[str, np.ndarray] = {}
    if k:
        out.update(K_P=g.K_P * np.eye(k), K_V=g.K_V * np.eye(k))
    if r:
        out["K_FR"] = g.K_FR * np.eye(r)
    if d and law == "force_control":
        out.update(K_FA=g.K_FA * np.eye(d), K_IA=g.K_IA * np.eye(d),
                   z_A_max=np.full(d, g.z_A_max))
    if d and law == "motion_control":
        out.update(K_PD=g.K_PD * np.eye(d), K_VD=g.K_VD * np.eye(d))
    return out


def _integral_inputs(st: Setup, law: str, z_A: np.ndarray | None, dt: float
                     ) -> dict[str, np.ndarray]:
    """force_control's force integral state z_A (N s; None: 0) and sample time dt (s); none
    for motion_control or d = 0."""
    if not (st.d and law == "force_control"):
        return {}
    return {"z_A": np.zeros(st.d) if z_A is None else z_A, "dt": np.array([dt])}


def plant_lambda(st: Setup, x: State, F: np.ndarray) -> np.ndarray:
    """λ = Y⁺ F on the plant's own s."""
    return np.linalg.lstsq(st.Y(x.y), F, rcond=None)[0]


TICKS = {"force_control": "tick_003_force", "motion_control": "tick_003_motion"}
"""The fused tick of each law (derive/schemes/tick_003.py)."""
MEASURES = ("s", "v", "s_dot", "lambda", "residual_v", "residual_F", "converged", "iterations")
"""The fused tick's outputs from its fit (18)-(19) and filter (17) stages."""


def run(st: Setup, law: str, state0: State, references: References, duration: float,
        dt: float = 1e-3, gains: Gains = Gains(), sensor: str = "late",
        F_start: np.ndarray | None = None, W: np.ndarray | None = None,
        off_model: OffModel | None = None, substeps: int = 1) -> Log:
    """The sampled loop of the module docstring with ``law`` ("force_control" or
    "motion_control"), each tick one call of its fused tick (``TICKS``: fit, filter and law
    in one generated function); ``references(t)`` gives the law's desired inputs (s_K_des,
    ..., lambda_R_des), ``gains`` the gains, W the filter's metric (default 1). ``F_start``:
    the late sensor's reading at the first tick (default: the plant's wrench under the first
    tick's law with the force gains zero, i.e. already at the desired force). ``off_model(k,
    T, Y, W) -> (v_off, F_off)`` is added to the measured twist and wrench each tick; the
    fused tick measures the twist J q̇ itself, so those runs call the three separate
    functions (``environment_coordinates``, ``filter_measures``, the law) instead.

    Logged per tick k (at its start, the plant's state x_k): t, the plant's s, ṡ, s̈ and
    λ = Y⁺F (exact, unstabilised, under the tick's torque), F; the measurements s_m, v_m,
    ṡ_m, λ_m, F_m, the filter's residuals, the fit's converged / iterations; the law's
    outputs (tau, a_K_ref, lambda_A_ref, s_ddot_D, lambda_R_ref, e_K, a_D_ref, lambda_A,
    e_D; pivot_ratio the tick's) and the references; and the plant state (q, v, y, y_dot)."""
    if sensor not in ("late", "sampled", "same"):
        raise ValueError(f"sensor must be 'late', 'sampled' or 'same', got {sensor!r}")
    plant = st.plant
    W = np.eye(6) if W is None else np.asarray(W, float)
    fixed = _gain_inputs(st, law, gains)
    log = Log()
    x, s_prev = state0, state0.y.copy()
    steps = int(round(duration / dt))
    F_prev = None if F_start is None else np.asarray(F_start, float)
    tau_prev: np.ndarray | None = None
    z_A = None  # the force integral's state (force_control with d >= 1), 0 at the start

    for k in range(steps):
        t = k * dt
        refs = references(t)
        inputs = {**refs, **fixed, **_integral_inputs(st, law, z_A, dt)}
        if off_model is None:
            control = partial(_fused_tick, st, law, x, s_prev, W, inputs)
        else:
            control = partial(_separate_tick, st, law, x, s_prev, W, inputs,
                              partial(off_model, k))
        if sensor == "same":
            F_m = _same_tick_wrench(plant, x, control)
        elif sensor == "sampled" and tau_prev is not None:
            F_m = plant.solve(x, tau_prev, stabilize=False).F
        else:
            if F_prev is None:  # before t = 0: already at the desired forces
                zero = {n: np.zeros_like(v) for n, v in fixed.items() if n.startswith("K_F")}
                _, out0 = _fused_tick(st, law, x, s_prev, np.eye(6), {**inputs, **zero},
                                      np.zeros(6))
                F_prev = plant.solve(x, out0["tau"], stabilize=False).F
            F_m = F_prev
        m, out = control(F_m)
        tau = out["tau"]
        dyn = plant.solve(x, tau, stabilize=False)
        lam = plant_lambda(st, x, dyn.F)
        log.add(t=t, s=x.y.copy(), s_dot=x.y_dot.copy(), s_ddot=dyn.s_ddot, F=dyn.F,
                **{"lambda": lam}, s_m=m["s"], v_m=m["v"], s_dot_m=m["s_dot"],
                lambda_m=m["lambda"], F_m=F_m, residual_v=m["residual_v"].item(),
                residual_F=m["residual_F"].item(), converged=m["converged"].item(),
                iterations=m["iterations"].item(), q=x.q.copy(), v=x.v.copy(),
                v_off=m["v_off"], F_off=m["F_off"],
                **{f"out_{n}": np.asarray(v).copy() for n, v in out.items()},
                **{f"ref_{n}": np.asarray(v).copy() for n, v in refs.items()})
        F_prev, tau_prev = dyn.F, tau
        s_prev = m["s"]
        if "z_A_next" in out:
            z_A = np.asarray(out["z_A_next"], float).copy()
        h = dt / substeps
        for j in range(substeps):
            x = rk4_step(plant, t + j * h, x, tau, h)
    return log


def _fused_tick(st: Setup, law: str, x: State, s_prev: np.ndarray, W: np.ndarray,
                inputs: dict, F_m: np.ndarray) -> tuple[dict, dict]:
    """(the fit's and filter's outputs, the law's outputs) of one call of the law's fused
    tick from the measured wrench F_m, the previous tick's s as the fit's guess (A = 1); the
    null-space torque τ_0 = −5 q̇ damps the self-motion of a redundant arm."""
    tick = st.module[TICKS[law]]
    out = tick(q=x.q, q_dot=x.v, s_guess=s_prev, A=np.ones(6), F_m=F_m, W=W, **st.params,
               **inputs, tau_0=-5.0 * x.v)
    measures = {n: out.pop(n) for n in MEASURES}
    for n in ("p", "residual"):
        out.pop(n)
    return {**measures, "v_off": np.zeros(6), "F_off": np.zeros(6)}, out


def _separate_tick(st: Setup, law: str, x: State, s_prev: np.ndarray, W: np.ndarray,
                   inputs: dict, off_model: Callable[..., tuple[np.ndarray, np.ndarray]],
                   F_m: np.ndarray) -> tuple[dict, dict]:
    """``_fused_tick`` as the three separate calls, with ``off_model(T, Y, W) -> (v_off,
    F_off)`` added to the fit's twist and to F_m before the filter."""
    mod = st.module
    ec = mod["environment_coordinates"](q=x.q, q_dot=x.v, s_guess=s_prev, A=np.ones(6))
    s_m = ec["s"]
    env = mod["environment"](s=s_m, s_dot=np.zeros_like(s_m), **st.params)
    v_off, F_off = off_model(env["T"], env["Y"], W)
    fm = mod["filter_measures"](s=s_m, v_m=ec["v"] + v_off, F_m=F_m + F_off, W=W)
    out = mod[law](q=x.q, q_dot=x.v, s=s_m, s_dot=fm["s_dot"], lambda_m=fm["lambda"],
                   **st.params, **inputs, tau_0=-5.0 * x.v)
    return {**fm, "s": s_m, "v": ec["v"], "converged": ec["converged"],
            "iterations": ec["iterations"], "v_off": v_off, "F_off": F_off}, out


def held_wrench(st: Setup, law: str, x: State, refs: dict, gains: Gains) -> np.ndarray:
    """The plant's wrench at x under the fused tick with its force gains zero and a model
    measurement (F_m = 0, W = 1, the fit from x's own s): the torque that holds the desired
    forces exactly, i.e. the late sensor's reading before the first tick (z_A = 0)."""
    fixed = {**_gain_inputs(st, law, gains), **_integral_inputs(st, law, None, 1e-3)}
    zero = {n: np.zeros_like(v) for n, v in fixed.items() if n.startswith("K_F")}
    _, out = _fused_tick(st, law, x, x.y, np.eye(6), {**refs, **fixed, **zero}, np.zeros(6))
    return st.plant.solve(x, out["tau"], stabilize=False).F


def _same_tick_wrench(plant: CoupledPlant, x: State,
                      control: Callable[[np.ndarray], tuple[dict, dict]]) -> np.ndarray:
    """F with F = F_plant(x, u(F)): the map is affine (the filter is linear in F_m, the law
    affine in λ_m, the plant's wrench affine in u), h(F) = h0 + H F from 7 evaluations, then
    (1 − H) F = h0."""
    def h(F: np.ndarray) -> np.ndarray:
        return plant.solve(x, control(F)[1]["tau"], stabilize=False).F

    h0 = h(np.zeros(6))
    H = np.column_stack([h(e) - h0 for e in np.eye(6)])
    return np.linalg.solve(np.eye(6) - H, h0)


# --- predictions ------------------------------------------------------------------------------


def zoh_prediction(e0: float, de0: float, k_p: float, k_v: float, dt: float, steps: int,
                   desired: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                   ) -> np.ndarray:
    """e_k (steps) of ë + K_V ė + K_P e = 0 sampled with the command held over each tick:
    x+ = A x with A = [[1, dt], [0, 1]] − [dt²/2, dt] [k_p, k_v] (the double integrator's exact
    zero-order hold). ``desired`` = (s_des, ṡ_des, s̈_des) at the ticks (steps + 1) adds the
    reference's own motion over the tick that the held feedforward s̈_des(t_k) misses: the
    Taylor remainders r_e = s_des,k+1 − (s_des + dt ṡ_des + dt²/2 s̈_des)_k and
    r_v = ṡ_des,k+1 − (ṡ_des + dt s̈_des)_k."""
    A = np.array([[1.0 - k_p * dt * dt / 2, dt - k_v * dt * dt / 2],
                  [-k_p * dt, 1.0 - k_v * dt]])
    x = np.array([e0, de0], float)
    out = np.zeros(steps)
    for k in range(steps):
        out[k] = x[0]
        x = A @ x
        if desired is not None:
            p, v, a = desired
            x = x + np.array([p[k + 1] - p[k] - dt * v[k] - dt * dt / 2 * a[k],
                              v[k + 1] - v[k] - dt * a[k]])
    return out


def late_force_prediction(e_start: np.ndarray, K_F: float, steps: int,
                          lambda_des: np.ndarray | None = None) -> np.ndarray:
    """e[k] = −K_F (e[k−1] + λ_des[k] − λ_des[k−1]) (steps x n) from e[−1] = ``e_start`` (the
    force error of the reading before the first tick)."""
    e = np.asarray(e_start, float).copy()
    out = np.zeros((steps, e.size))
    for k in range(steps):
        step = 0.0 if lambda_des is None or k == 0 else lambda_des[k] - lambda_des[k - 1]
        e = -K_F * (e + step)
        out[k] = e
    return out


def own_dynamics(env: SpecEnvironment, s_D0: np.ndarray, s_D_dot0: np.ndarray,
                 lambda_A: np.ndarray, dt: float, rates: np.ndarray | None = None,
                 substeps: int = 10) -> np.ndarray:
    """s_D at the ticks (len(lambda_A) + 1) of B_E s̈_D + n_E = λ_A (T_Dᵀ Y_A = 1) with
    λ_A[k] + rates[k] τ over tick k (τ from 0 to dt; ``rates`` default 0: λ_A held): RK4
    with ``substeps`` per tick on the task's own B_E, n_E (the environment left in (21))."""
    s, v = np.asarray(s_D0, float).copy(), np.asarray(s_D_dot0, float).copy()
    out = [s.copy()]
    h = dt / substeps
    lams = np.asarray(lambda_A, float).reshape(len(lambda_A), -1)
    slopes = np.zeros_like(lams) if rates is None else np.asarray(rates, float).reshape(
        lams.shape)

    def acc(sk: np.ndarray, vk: np.ndarray, lam: np.ndarray) -> np.ndarray:
        return np.linalg.solve(env.B_E(sk), lam - env.n_E(sk, vk))

    for lam0, slope in zip(lams, slopes, strict=True):
        for j in range(substeps):
            a, m, b = (lam0 + slope * (j + f) * h for f in (0.0, 0.5, 1.0))
            k1v, k1a = v, acc(s, v, a)
            k2v, k2a = v + h / 2 * k1a, acc(s + h / 2 * k1v, v + h / 2 * k1a, m)
            k3v, k3a = v + h / 2 * k2a, acc(s + h / 2 * k2v, v + h / 2 * k2a, m)
            k4v, k4a = v + h * k3a, acc(s + h * k3v, v + h * k3a, b)
            s = s + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            v = v + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        out.append(s.copy())
    return np.array(out)


def held_lambda_rates(st: Setup, log: Log, h: float = 1e-6) -> np.ndarray:
    """dλ_A/dt (ticks x d) on the plant under each tick's held torque, at the tick's start: a
    forward difference of step h (s) along the plant's exact flow. Under the hold λ_A leaves
    λ_A,ref at this rate, which the environment integrates (its mean over the tick is
    λ_A,ref + rate dt / 2)."""
    plant, d = st.plant, st.d
    rows = []
    for k in range(len(log["t"])):
        x = State(log["q"][k], log["v"][k], log["s"][k], log["s_dot"][k])
        tau = log["out_tau"][k]
        dyn = plant.solve(x, tau, stabilize=False)
        moved = State(_integrate(plant, x.q, h * x.v), x.v + h * dyn.q_ddot,
                      x.y + h * x.y_dot, x.y_dot + h * dyn.s_ddot)
        later = plant.solve(moved, tau, stabilize=False)
        rows.append((plant_lambda(st, moved, later.F)[:d]
                     - plant_lambda(st, x, dyn.F)[:d]) / h)
    return np.array(rows)


def _integrate(plant: CoupledPlant, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.integrate(plant.model, q, dq))


def sampled_drift(log: Log, index: int = 0) -> np.ndarray:
    """δ_k = λ_m[k] − λ[k−1] (ticks − 1) of a run with ``sensor="sampled"``: how far the
    wrench moved over tick k−1 under its held torque. With it the law gives
    e[k] = −K_F (e[k−1] − δ_k), so a drift that persists leaves e ≈ K_F δ / (1 + K_F)."""
    return log["lambda_m"][1:, index] - log["lambda"][:-1, index]


def late_force_ratio(e: np.ndarray, floor: float) -> np.ndarray:
    """e[k] / e[k−1] for the ticks with |e[k−1]| > ``floor`` (the first component)."""
    e = np.asarray(e, float).reshape(len(e), -1)[:, 0]
    keep = np.abs(e[:-1]) > floor
    return e[1:][keep] / e[:-1][keep]


# --- reference profiles -----------------------------------------------------------------------


def quintic(t: float, t0: float, duration: float, height: float
            ) -> tuple[float, float, float]:
    """A rest-to-rest quintic rise of ``height`` over [t0, t0 + duration]: value, rate,
    acceleration."""
    tau = min(max((t - t0) / duration, 0.0), 1.0)
    inside = 0.0 < tau < 1.0
    p = height * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    v = height * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration if inside else 0.0
    a = height * (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2 if inside else 0.0
    return p, v, a


def pulse(t: float, height: float, rise: tuple[float, float], fall: tuple[float, float]
          ) -> float:
    """0 -> ``height`` by a quintic over ``rise`` (start, length), back to 0 over ``fall``."""
    return quintic(t, *rise, height)[0] - quintic(t, *fall, height)[0]


def line(t: float, start: np.ndarray, velocity: np.ndarray, stop: float
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """start + velocity min(t, stop): value, rate, acceleration (zero)."""
    tt = min(t, stop)
    return start + velocity * tt, velocity * (1.0 if t < stop else 0.0), np.zeros_like(start)


def _v(x: float) -> np.ndarray:
    return np.array([float(x)])


# --- the scenarios ----------------------------------------------------------------------------


@dataclass
class Result:
    """A scenario's log, its setup and the figures measured on it (``figures``) next to the
    derived predictions (``predicted``); per-tick predictions in ``curves``."""

    log: Log
    setup: Setup
    figures: dict[str, float]
    predicted: dict[str, float]
    curves: dict[str, np.ndarray]


CRANK_RISE = (0.0, 2.0, 1.5)  # quintic start (s), length (s), height (rad)


def crank_motion(module: GeneratedModule, task: Task, duration: float = 2.5,
                 dt: float = 1e-3, theta_error: float = 0.05, psi_error: float = 0.03,
                 gains: Gains = Gains(), checkpoint: float = 0.3) -> Result:
    """1 (a): motion_control turns the crank along θ_des = quintic rise of 1.5 rad in 2 s then
    hold, ψ_des = 0, λ_R,des = 0, from θ(0) = θ_des(0) + ``theta_error``, ψ(0) = ``psi_error``
    at rest. Figures: e_D and e_K at ``checkpoint`` over their start, with the ZOH prediction
    (with the quintic's remainder), the tracking error after 1 s and the force error λ_R."""
    st = setup(module, task)
    t0, T_rise, height = CRANK_RISE
    s0 = np.array([quintic(0.0, t0, T_rise, height)[0] + theta_error, psi_error])
    x0 = st.state_at(s0, reference_q(task))
    r = st.n_reactions

    def refs(t: float) -> dict[str, np.ndarray]:
        p, v, a = quintic(t, t0, T_rise, height)
        return dict(s_D_des=_v(p), s_dot_D_des=_v(v), s_ddot_D_des=_v(a), s_K_des=_v(0.0),
                    s_dot_K_des=_v(0.0), s_ddot_K_des=_v(0.0), lambda_R_des=np.zeros(r))

    log = run(st, "motion_control", x0, refs, duration, dt, gains)
    t = log["t"]
    n = len(t)
    des = np.array([quintic(tk, t0, T_rise, height) for tk in np.append(t, n * dt)])
    e_D = des[:n, 0] - log["s"][:, 0]
    e_K = -log["s"][:, 1]
    pred_D = zoh_prediction(e_D[0], 0.0, gains.K_PD, gains.K_VD, dt, n,
                            (des[:, 0], des[:, 1], des[:, 2]))
    pred_K = zoh_prediction(e_K[0], 0.0, gains.K_P, gains.K_V, dt, n)
    c = int(round(checkpoint / dt))
    late = t >= min(1.0, t[-1])
    figures = {"e_D_ratio": e_D[c] / e_D[0], "e_K_ratio": e_K[c] / e_K[0],
               "e_D_late": float(np.abs(e_D[late]).max()),
               "lambda_R_max": float(np.abs(log["lambda"][:, st.d:]).max()),
               "not_converged": float(np.sum(log["converged"] != 1))}
    predicted = {"e_D_ratio": pred_D[c] / pred_D[0], "e_K_ratio": pred_K[c] / pred_K[0]}
    return Result(log, st, figures, predicted,
                  {"theta_des": des[:n, 0], "e_D": e_D, "e_D_pred": pred_D, "e_K": e_K,
                   "e_K_pred": pred_K})


CRANK_PULSE = (0.3, (0.1, 0.2), (1.2, 0.2))  # N m, rise (start, length), fall (start, length)


def crank_force(module: GeneratedModule, task: Task, duration: float = 2.0, dt: float = 1e-3,
                gains: Gains = Gains(), sensor: str = "late") -> Result:
    """1 (b): force_control drives the crank by λ_A,des(t) = a smooth 0 -> 0.3 N m pulse and
    back (ψ_des = 0, λ_R,des = 0), from rest at θ = ψ = 0. Figures: the largest |θ − θ_own|
    (θ_own: the crank's own dynamics I_c θ̈ + b_c θ̇ = λ_A,ref integrated under the logged
    λ_A,ref) against the travel, and |λ_A − λ_A,ref| on the plant."""
    st = setup(module, task)
    x0 = st.state_at(np.zeros(2), reference_q(task))
    height, rise, fall = CRANK_PULSE
    r = st.n_reactions

    def refs(t: float) -> dict[str, np.ndarray]:
        return dict(lambda_A_des=_v(pulse(t, height, rise, fall)), s_K_des=_v(0.0),
                    s_dot_K_des=_v(0.0), s_ddot_K_des=_v(0.0), lambda_R_des=np.zeros(r))

    log = run(st, "force_control", x0, refs, duration, dt, gains, sensor=sensor)
    lam_ref = log["out_lambda_A_ref"][:, 0]
    env = st.plant.env
    assert isinstance(env, SpecEnvironment)
    theta_own = own_dynamics(env, x0.y[:1], x0.y_dot[:1], lam_ref[:, None], dt)[:-1, 0]
    rates = held_lambda_rates(st, log)
    theta_drift = own_dynamics(env, x0.y[:1], x0.y_dot[:1], lam_ref[:, None], dt,
                               rates)[:-1, 0]
    theta = log["s"][:, 0]
    travel = float(np.abs(theta - theta[0]).max())
    figures = {"own_dynamics_error": float(np.abs(theta - theta_own).max()),
               "own_dynamics_drift_error": float(np.abs(theta - theta_drift).max()),
               "held_rate_max": float(np.abs(rates).max()),
               "travel": travel,
               "lambda_A_vs_ref": float(np.abs(log["lambda"][:, 0] - lam_ref).max()),
               "s_ddot_D_vs_plant": float(np.abs(log["out_s_ddot_D"][:, 0]
                                                 - log["s_ddot"][:, 0]).max()),
               "not_converged": float(np.sum(log["converged"] != 1))}
    return Result(log, st, figures, {}, {"theta_own": theta_own, "theta_drift": theta_drift,
                                         "lambda_A_ref": lam_ref})


PLATE_PATH = (np.array([0.6, 0.8, 0.0]) * 0.02, 2.5)  # velocity (m/s, m/s, rad/s), stop (s)


def plate_press(module: GeneratedModule, task: Task, duration: float = 3.0, dt: float = 1e-3,
                gains: Gains = Gains(), sensor: str = "late", press: float = 10.0,
                start_press: float = 6.0, offset: np.ndarray | None = None,
                off_model: OffModel | None = None, W: np.ndarray | None = None) -> Result:
    """2: force_control presses the spring plate with λ_A,des = ``press`` (N) while sliding a
    5 cm line at 2 cm/s in (x, y), φ_des = 0, λ_R,des = 0, from the plate at rest under the
    lighter ``start_press`` (w0 = start_press / k_p, and the late sensor's first reading is
    the plant's wrench holding it) and an s_K error ``offset`` (default 5 mm, −3 mm, 0.02
    rad). Figures: the late-sensor force ratio e[k]/e[k−1] (e = λ_A,des − λ_A on the plant),
    |e| after the first tick (same-tick sensor), e_K at 0.3 s with its ZOH prediction, the
    plate's travel against its own dynamics."""
    st = setup(module, task)
    k_p = float(st.plant.env.params[2]) if isinstance(st.plant.env, SpecEnvironment) else 0.0
    offset = np.array([0.005, -0.003, 0.02]) if offset is None else offset
    s_K0 = PLATE_S0[1:]
    x0 = st.state_at(np.concatenate([[start_press / k_p], s_K0 + offset]),
                    reference_q(task))
    velocity, stop = PLATE_PATH
    r = st.n_reactions

    def refs(t: float) -> dict[str, np.ndarray]:
        p, v, a = line(t, s_K0, velocity, stop)
        return dict(s_K_des=p, s_dot_K_des=v, s_ddot_K_des=a, lambda_A_des=_v(press),
                    lambda_R_des=np.zeros(r))

    F_start = None
    if sensor != "same":  # the robot held start_press before t = 0
        held = dict(refs(0.0), lambda_A_des=_v(start_press), s_dot_K_des=np.zeros(3))
        F_start = held_wrench(st, "force_control", x0, held, gains)
    log = run(st, "force_control", x0, refs, duration, dt, gains, sensor=sensor,
              F_start=F_start, off_model=off_model, W=W)
    return _press_result(st, log, dt, gains, press, start_press, s_K0, velocity, stop,
                         d_index=0)


PLATE_PRELOAD = 2.0  # N: plate_preload's force on the plate that the task's n_E lacks


def plate_preload(module: GeneratedModule, task: Task, K_IA: float, duration: float = 0.6,
                  dt: float = 1e-3, gains: Gains = Gains(), press: float = 10.0,
                  preload: float = PLATE_PRELOAD, sensor: str = "same") -> Result:
    """The force integral against a constant model error: the plant's plate carries a
    ``preload`` (N, pushing back on the tool) that the task's n_E, hence the law's m, lacks;
    force_control holds λ_A,des = ``press`` at s_K = PLATE_S0's with K_IA (1/s), z_A_max =
    press / K_IA, the force measured by ``sensor`` ("same" tick or one tick "late", ``run``),
    from rest where the plate is in equilibrium under it. (21) becomes λ_A = λ_A,ref + Δ, Δ
    constant: the proportional law keeps e_A = λ_A,des − λ_A = −Δ / (1 + K_FA); with the
    integral, same tick, e_A[k+1] = (1 − K_IA dt) e_A[k]; late, e_A[k] = −(1 + K_FA) K_IA
    z_A[k] − K_FA e_A[k−1] − Δ, z_A[k+1] = z_A[k] + dt e_A[k−1] (docs/003-dynamic-
    environments.md, "The force integral"). Figures: e_A at the first tick and the last,
    Δ = λ_A − λ_A,ref (mean, and its spread over the run), and the ratio e_A[last] / e_A[1]
    against its prediction (1 − K_IA dt)^(n − 2) (same tick); curves e_A, Δ and e_model,
    the recurrence of ``sensor`` from the first measured error with z_A = 0 and the mean Δ."""
    import dataclasses

    import sympy as sp

    if sensor not in ("same", "late"):  # the recurrence below models these two only
        raise ValueError(f"sensor must be 'same' or 'late' for plate_preload, got {sensor!r}")
    spec = task.environment
    if spec is None or spec.d != 1:
        raise ValueError(f"task '{task.name}': plate_preload needs one dynamic coordinate")
    loaded = dataclasses.replace(spec, n_E=spec.n_E + sp.Matrix([preload]))
    st = Setup(task, module, CoupledPlant(task.robot.model, SpecEnvironment(loaded),
                                          task.robot.frame),
               {"env_params": np.array(spec.defaults, dtype=float)} if spec.params else {})
    k_p = SpecEnvironment(spec).params[2]
    s_K0 = PLATE_S0[1:]
    x0 = st.state_at(np.concatenate([[(press - preload) / k_p], s_K0]), reference_q(task))
    r = st.n_reactions

    def refs(t: float) -> dict[str, np.ndarray]:
        return dict(s_K_des=s_K0, s_dot_K_des=np.zeros(3), s_ddot_K_des=np.zeros(3),
                    lambda_A_des=_v(press), lambda_R_des=np.zeros(r))

    bound = press / K_IA if K_IA else 0.0
    log = run(st, "force_control", x0, refs, duration, dt,
              dataclasses.replace(gains, K_IA=K_IA, z_A_max=bound), sensor=sensor)
    e = press - log["lambda"][:, 0]
    delta = log["lambda"][:, 0] - log["out_lambda_A_ref"][:, 0]
    n = len(e)
    model, z, e_m = np.zeros(n), 0.0, press - log["lambda_m"][0, 0]
    for k in range(n):  # (21) + Δ with (25) on λ_A,des + K_IA z_A, solved for e_A[k]
        model[k] = (-(1 + gains.K_FA) * K_IA * z - gains.K_FA * e_m - delta.mean() if
                    sensor == "late" else -K_IA * z - delta.mean() / (1 + gains.K_FA))
        e_m = model[k] if sensor == "same" else e_m
        z = float(np.clip(z + dt * e_m, -bound, bound))
        e_m = model[k]
    figures = {"e_first": float(e[0]), "e_last": float(e[-1]),
               "delta": float(delta.mean()), "delta_spread": float(np.ptp(delta)),
               "ratio": float(e[-1] / e[1])}
    predicted = {"e_proportional": float(-delta.mean() / (1 + gains.K_FA)),
                 "ratio": float((1 - K_IA * dt) ** (n - 2))}
    return Result(log, st, figures, predicted, {"e_A": e, "delta": delta, "e_model": model})


def _press_result(st: Setup, log: Log, dt: float, gains: Gains, press: float,
                  start_press: float, s_K0: np.ndarray, velocity: np.ndarray, stop: float,
                  d_index: int, checkpoint: float = 0.3) -> Result:
    t = log["t"]
    n = len(t)
    d = st.d
    lam = log["lambda"][:, d_index]
    e_F = press - lam
    K_F = gains.K_FA if d else gains.K_FR
    e_start = press - start_press
    pred_F = late_force_prediction(np.array([e_start]), K_F, n)[:, 0]
    ratios = late_force_ratio(np.concatenate([[e_start], e_F]), 1e-6 * abs(press))
    des = np.array([line(tk, s_K0, velocity, stop)[0] for tk in t])
    e_K = des - log["s"][:, d:]
    c = min(int(round(checkpoint / dt)), n - 1)
    j = int(np.argmax(np.abs(e_K[0])))
    pred_K = zoh_prediction(e_K[0, j], velocity[j], gains.K_P, gains.K_V, dt, n)
    figures = {"force_ratio_mean": float(np.mean(ratios[:10])) if ratios.size else np.nan,
               "force_ratio_spread": float(np.ptp(ratios[:10])) if ratios.size else np.nan,
               "ratio_ticks": float(min(ratios.size, 10)),
               "e_F_first": float(e_F[0]), "e_F_after_1_tick": float(np.abs(e_F[1:]).max()
                                                                     if n > 1 else 0.0),
               "e_F_after_20_ticks": float(np.abs(e_F[20:]).max()) if n > 20 else 0.0,
               "e_K_ratio": float(e_K[c, j] / e_K[0, j]),
               "e_K_index": float(j),
               "not_converged": float(np.sum(log["converged"] != 1))}
    predicted = {"force_ratio": -K_F, "e_F_first": float(pred_F[0]),
                 "e_K_ratio": float(pred_K[c] / pred_K[0])}
    curves = {"e_F": e_F, "e_F_pred": pred_F, "e_K": e_K, "e_K_pred": pred_K, "s_K_des": des}
    if d:
        env = st.plant.env
        assert isinstance(env, SpecEnvironment)
        lam_ref = log["out_lambda_A_ref"][:, 0]
        w_own = own_dynamics(env, log["s"][0, :d], log["s_dot"][0, :d], lam_ref[:, None],
                             dt)[:-1, 0]
        rates = held_lambda_rates(st, log)
        w_drift = own_dynamics(env, log["s"][0, :d], log["s_dot"][0, :d], lam_ref[:, None],
                               dt, rates)[:-1, 0]
        w = log["s"][:, 0]
        figures["own_dynamics_error"] = float(np.abs(w - w_own).max())
        figures["own_dynamics_drift_error"] = float(np.abs(w - w_drift).max())
        figures["held_rate_max"] = float(np.abs(rates).max())
        figures["travel"] = float(np.abs(w - w[0]).max())
        curves.update(w_own=w_own, w_drift=w_drift)
    return Result(log, st, figures, predicted, curves)


PLANE_PATH = (np.array([0.0, 0.02, 0.0]), 2.5)


def plane_press(module: GeneratedModule, task: Task, duration: float = 3.0, dt: float = 1e-3,
                gains: Gains = Gains(), sensor: str = "late", press: float = -10.0,
                start_press: float = -6.0, offset: np.ndarray | None = None,
                off_model: OffModel | None = None, W: np.ndarray | None = None) -> Result:
    """3: force_control (d = 0) presses the rigid plane with λ_R,des = (``press``, 0, 0) (N,
    N m; negative presses down) while sliding 5 cm along y at 2 cm/s, yaw_des = 0, from a
    lighter ``start_press`` and an s_K error ``offset`` (default 5 mm, −3 mm, 0.02 rad).
    Figures as ``plate_press`` (on λ_R[0]), without an environment to move."""
    st = setup(module, task)
    offset = np.array([0.005, -0.003, 0.02]) if offset is None else offset
    s_K0 = PLANE_S0
    x0 = st.state_at(s_K0 + offset, PLANE_Q)
    velocity, stop = PLANE_PATH
    r = st.n_reactions

    def lambda_R(p: float) -> np.ndarray:
        out = np.zeros(r)
        out[0] = p
        return out

    def refs(t: float) -> dict[str, np.ndarray]:
        p, v, a = line(t, s_K0, velocity, stop)
        return dict(s_K_des=p, s_dot_K_des=v, s_ddot_K_des=a, lambda_R_des=lambda_R(press))

    F_start = None
    if sensor != "same":
        held = dict(refs(0.0), lambda_R_des=lambda_R(start_press), s_dot_K_des=np.zeros(3))
        F_start = held_wrench(st, "force_control", x0, held, gains)
    log = run(st, "force_control", x0, refs, duration, dt, gains, sensor=sensor,
              F_start=F_start, off_model=off_model, W=W)
    return _press_result(st, log, dt, gains, press, start_press, s_K0, velocity, stop,
                         d_index=0)


# --- paper 000 on the same states ---------------------------------------------------------------


def decoupled_control_000(module_000: GeneratedModule, st: Setup, log: Log, k: int
                          ) -> np.ndarray:
    """Paper 000's decoupled_control (21) at tick k of a d = 0 run, given N = Y_R, T = T_K,
    Φ_e = 0, b_e = 0, Ṫβ = Ṫṡ, A = B = 1, θ̇'_u = T_K a_K,ref, f_c_u = Y_R λ_R,ref and the same
    τ_0: 003's (20) with (J B⁻¹)* = Jᵀ Λ_0 is then 000's (21)."""
    s, s_dot = log["s_m"][k], log["s_dot_m"][k]
    env = st.module["environment"](s=s, s_dot=s_dot, **st.params)
    T_K, Y_R = env["T"][:, st.d:], env["Y"][:, st.d:]
    q, v = log["q"][k], log["v"][k]
    out = module_000["decoupled_control"](
        q=q, q_dot=v, N=Y_R, T=T_K, T_dot_beta=env["T_dot_s_dot"], Phi_e=np.zeros((6, 6)),
        b_e=np.zeros(6), A=np.eye(6), B=np.eye(6),
        theta_dot_prime_u=T_K @ log["out_a_K_ref"][k], f_c_u=Y_R @ log["out_lambda_R_ref"][k],
        tau_0=-5.0 * v)
    return np.asarray(out["tau"])


def equality_with_000(module_000: GeneratedModule, result: Result, ticks: int = 50
                      ) -> np.ndarray:
    """|τ_000 − τ_003| / max(|τ_000|, |τ_003|) at ``ticks`` ticks spread over the run."""
    log = result.log
    n = len(log["t"])
    picks = np.linspace(0, n - 1, min(ticks, n)).astype(int)
    return np.array([relative(decoupled_control_000(module_000, result.setup, log, k),
                              log["out_tau"][k]) for k in picks])


# --- off-model measurement components -----------------------------------------------------------


def off_model_components(velocity: float = 0.01, force: float = 2.0, rate: float = 7.0
                         ) -> OffModel:
    """A twist W⁻¹ Y_R c (W-orthogonal to span T: Tᵀ W v = Tᵀ Y_R c = 0) and a wrench W T_K c'
    (W⁻¹-orthogonal to span Y: Yᵀ W⁻¹ F = Yᵀ T_K c' = 0), of sizes ``velocity`` (m/s) and
    ``force`` (N) varying as sin(rate t): the measured components the model has no place for
    (a normal velocity into a rigid plane, a friction force along the slide). The filter
    (17) drops them for the W it is given, so the law does not see them."""
    def components(k: int, T: np.ndarray, Y: np.ndarray, W: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        d = Y.shape[1] - (6 - T.shape[1])
        Y_R, T_K = Y[:, d:], T[:, d:]
        phase = np.sin(rate * k * 1e-3 + 0.3)
        v = np.linalg.solve(W, Y_R @ np.ones(Y_R.shape[1])) if Y_R.shape[1] else np.zeros(6)
        F = W @ T_K @ np.ones(T_K.shape[1]) if T_K.shape[1] else np.zeros(6)
        v = velocity * phase * v / max(np.linalg.norm(v), 1e-300)
        F = force * phase * F / max(np.linalg.norm(F), 1e-300)
        return v, F
    return components


def off_model_figures(clean: Result, noisy: Result) -> dict[str, float]:
    """The residual outputs with the off-model components and the control's change: max
    |Δτ| / |τ| and max |Δs| between the runs (both should be at rounding)."""
    a, b = clean.log, noisy.log
    return {"residual_v_max": float(b["residual_v"].max()),
            "residual_F_max": float(b["residual_F"].max()),
            "residual_v_clean": float(a["residual_v"].max()),
            "residual_F_clean": float(a["residual_F"].max()),
            "tau_change": max(relative(x, y) for x, y in zip(a["out_tau"], b["out_tau"],
                                                             strict=True)),
            "s_change": float(np.abs(a["s"] - b["s"]).max())}


def w_independence(st: Setup, log: Log, law: str, metrics: list[np.ndarray],
                   gains: Gains = Gains(), ticks: int = 20) -> float:
    """max |τ(W) − τ(1)| / |τ(1)| over ``metrics`` at ``ticks`` logged ticks with the model
    measurements v_m = J q̇ ∈ span T and F_m = the logged wrench ∈ span Y: W plays no role
    (z_A = 0)."""
    mod, fn = st.module, st.module[law]
    fixed = {**_gain_inputs(st, law, gains), **_integral_inputs(st, law, None, 1e-3)}
    n = len(log["t"])
    worst = 0.0
    for k in np.linspace(0, n - 1, min(ticks, n)).astype(int):
        q, v, s_m = log["q"][k], log["v"][k], log["s_m"][k]
        taus = []
        for W in [np.eye(6), *metrics]:
            fm = mod["filter_measures"](s=s_m, v_m=log["v_m"][k], F_m=log["F_m"][k], W=W)
            out = fn(q=q, q_dot=v, s=s_m, s_dot=fm["s_dot"], lambda_m=fm["lambda"],
                     **st.params, **_logged_refs(log, k), **fixed, tau_0=-5.0 * v)
            taus.append(out["tau"])
        worst = max(worst, *(relative(tau, taus[0]) for tau in taus[1:]))
    return worst


def _logged_refs(log: Log, k: int) -> dict[str, np.ndarray]:
    return {name[4:]: log[name][k] for name in log.rows if name.startswith("ref_")}


__all__ = ["Gains", "Result", "Setup", "crank_force", "crank_motion", "decoupled_control_000",
           "equality_with_000", "late_force_prediction", "off_model_components",
           "off_model_figures", "own_dynamics", "plane_press", "plate_preload", "plate_press",
           "run", "setup",
           "w_independence", "zoh_prediction"]
