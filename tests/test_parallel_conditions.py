"""Paper 002: the gain checks of the generated controllers against the conditions derived in
derive/proofs/siciliano.py, on seeded random gains drawn around each boundary: the generated
function refuses (INVALID_INPUT, tau_safe kept) exactly where the derived condition fails.

- ``parallel_inverse_dynamics``: ``inverse_dynamics_for_every_k`` (N&S for (27) Hurwitz at
  every stiffness k > 0: k_D k_F >= m_d k_I; the generated check is strict, so the boundary
  itself, measure zero, is refused);
- ``parallel_passivity``: ``passivity_hurwitz`` (k_D, lambda_1, lambda_2 > 0, N&S for any k);
- ``parallel_output_feedback``: ``output_feedback_necessary`` (the input-only part of the
  certificate (80): necessary for it, whatever B and k).
The PID laws (48), (66) have no input-only condition (every derived one involves k or lambda_M
of B): their gains are only checked positive."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.proofs import siciliano
from hybridgen.runtime import InputError, load

ROOT = Path(__file__).resolve().parents[1]
Q = np.array([0.3, -1.2, 1.6])  # the UR5 (wrist locked) away from its singularities


@pytest.fixture(scope="module")
def ur5():
    return load(ROOT / "generated" / "ur5_parallel")


def call(fn, gains: dict[str, float]) -> tuple[int, np.ndarray | None]:
    """(status, tau_safe on a refusal) at rest at Q, f_meas = 0, dt = 1 ms."""
    base = {"q": Q, "q_dot": np.zeros(3), "x_d": np.zeros(3), "x_d_dot": np.zeros(3),
            "x_d_ddot": np.zeros(3), "f_d": np.array([0.0, 0.0, 10.0]), "f_meas": np.zeros(3),
            "dt": np.array([1e-3])}
    inputs = {p.name: (np.array([gains[p.name]]) if p.name in gains else base.get(p.name))
              for p in fn.inputs}
    inputs["z"] = np.zeros(next(p.size for p in fn.inputs if p.name == "z"))
    try:
        fn(**inputs)
    except InputError as err:
        return fn.last_status, err.kept["tau_safe"]
    return fn.last_status, None


def test_inverse_dynamics_margin_is_the_condition_for_every_stiffness(ur5):
    fn = ur5["parallel_inverse_dynamics"]
    rng = np.random.default_rng(2)
    verdicts = set()
    for _ in range(60):
        g = {"m_d": rng.uniform(0.5, 2.0), "k_P": rng.uniform(100, 1000),
             "k_D": rng.uniform(10, 100), "k_F": rng.uniform(0.01, 0.2)}
        boundary = g["k_D"] * g["k_F"] / g["m_d"]
        g["k_I"] = boundary * rng.choice([rng.uniform(0.5, 0.999), rng.uniform(1.001, 2.0)])
        derived = siciliano.holds(siciliano.inverse_dynamics_for_every_k(g))
        status, safe = call(fn, g)
        assert (status >= 0) == derived, (g, status)
        if not derived:
            assert status == -6 and safe is not None and np.isfinite(safe).all()
        verdicts.add(derived)
    assert verdicts == {True, False}


def test_passivity_gains_are_the_hurwitz_condition(ur5):
    fn = ur5["parallel_passivity"]
    rng = np.random.default_rng(3)
    verdicts = set()
    for _ in range(40):
        g = {"k_D": rng.uniform(-10, 60), "lambda_1": rng.uniform(-5, 15),
             "lambda_2": rng.uniform(-0.01, 0.02)}
        derived = siciliano.holds(siciliano.passivity_hurwitz(g, 1e4))
        status, _ = call(fn, g)
        assert (status >= 0) == derived, (g, status)
        verdicts.add(derived)
    assert verdicts == {True, False}


def test_output_feedback_margin_is_the_necessary_part_of_the_certificate(ur5):
    fn = ur5["parallel_output_feedback"]
    rng = np.random.default_rng(4)
    verdicts = set()
    for _ in range(60):
        g = {"k_P": rng.uniform(200, 2000), "k_D": rng.uniform(20, 200),
             "k_F": rng.uniform(0.1, 2.0), "k_I": rng.uniform(0.5, 40.0),
             "alpha": rng.uniform(10, 100), "beta": rng.uniform(10, 200)}
        paper = {k: v for k, v in g.items() if k not in ("alpha", "beta")}
        derived = siciliano.holds(siciliano.output_feedback_necessary(paper, g["alpha"],
                                                                      g["beta"]))
        status, _ = call(fn, g)
        assert (status >= 0) == derived, (g, status)
        verdicts.add(derived)
    assert verdicts == {True, False}
