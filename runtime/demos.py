"""Demonstrations run by ``make demo`` (``python -m hybridgen demo``): closed-loop simulations of
generated code against Pinocchio plants, saved as plots.

``computed_torque``: joint-space computed-torque tracking with the generated
``inverse_dynamics``, tau = ID(q, q_dot, qdd_d + K_d (qd_d - q_dot) + K_p (q_d - q)). With an exact
model the error obeys e'' + K_d e' + K_p e = 0 per joint; with K_p = w^2, K_d = 2 w (critical
damping) it decays as (1 + w t) e^{-w t}, which the demo compares with the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .core import GeneratedModule
from .simulate import PinocchioPlant, SimulationResult, simulate


@dataclass(frozen=True)
class TrackingDemo:
    result: SimulationResult
    error: np.ndarray  # (N+1, nv) q_d - q
    predicted: np.ndarray  # (N+1,) predicted |e|/|e0| envelope
    omega: float


def computed_torque(module: GeneratedModule, plant: PinocchioPlant, omega: float = 10.0,
                    dt: float = 1e-3, duration: float = 1.5,
                    initial_error: float = 0.1) -> TrackingDemo:
    """Track q_d(t) = q_0 + 0.3 sin(t + i) (joint i) from q(0) = q_d(0) - initial_error."""
    nv = plant.model.nv
    if plant.model.nq != nv:
        raise ValueError("computed_torque demo expects nq == nv (no continuous joints)")
    inverse_dynamics = module["inverse_dynamics"]
    phase = np.arange(nv, dtype=float)
    q_mid = 0.5 * (plant.model.lowerPositionLimit + plant.model.upperPositionLimit)
    q_mid = np.where(np.isfinite(q_mid), q_mid, 0.0)

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, c = np.sin(t + phase), np.cos(t + phase)
        return q_mid + 0.3 * s, 0.3 * c, -0.3 * s

    kp, kd = omega**2, 2.0 * omega

    def controller(t: float, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
        q_d, qd_d, qdd_d = reference(t)
        q_ddot = qdd_d + kd * (qd_d - q_dot) + kp * (q_d - q)
        return inverse_dynamics(q=q, q_dot=q_dot, q_ddot=q_ddot)["tau"]

    q_d0, qd_d0, _ = reference(0.0)
    result = simulate(plant, controller, q_d0 - initial_error, qd_d0, dt, duration)
    error = np.array([reference(t)[0] for t in result.t]) - result.q
    predicted = (1.0 + omega * result.t) * np.exp(-omega * result.t)
    return TrackingDemo(result, error, predicted, omega)


def plot_tracking(demo: TrackingDemo, path: str | Path, title: str) -> Path:
    """Tracking error per joint against the predicted envelope, and the torques."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = demo.result
    fig, (ax_e, ax_t) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    e0 = np.abs(demo.error[0])
    ax_e.semilogy(res.t, np.abs(demo.error) + 1e-16, lw=1)
    ax_e.semilogy(res.t, demo.predicted * e0.max(), "k--", lw=2,
                  label=f"predicted (1 + ωt)e^(−ωt), ω = {demo.omega:g} rad/s")
    ax_e.set_ylabel("|q_d − q| [rad]")
    ax_e.set_ylim(1e-9, 1.0)
    ax_e.legend(loc="upper right")
    ax_e.set_title(title)
    ax_t.plot(res.t, res.tau, lw=1)
    ax_t.set_ylabel("τ [N m]")
    ax_t.set_xlabel("t [s]")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
