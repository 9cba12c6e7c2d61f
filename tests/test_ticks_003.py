"""Paper 003's fused ticks (derive/schemes/tick_003.py) on the generated C: ``tick_003_force``
equals ``environment_coordinates`` -> ``filter_measures`` -> ``force_control`` and
``tick_003_motion`` the same with ``motion_control``, to 1e-12 relative on 16 seeded states
per task (the robot on its environment, a perturbed guess of s, a wrench and a twist off the
model, random SPD W, gains and references), with the same status codes (OK, NOT_CONVERGED or
OFF_MODEL from the crank's antipodal guesses, SATURATED), the refusing stage's code for one
refusal per stage and its tau_safe, and fewer SX operations than the three kernels together."""

from __future__ import annotations

import numpy as np
import pytest
from test_dynamic_environment import CASES, states_on_environment

from hybridgen.derive.codegen import sx_operation_count
from hybridgen.derive.schemes import DERIVATIONS

from conftest import record_error, status_call
from reference import rel_err

TASKS = tuple(CASES)  # the tasks and modules fixtures' (conftest), test_dynamic_environment's
TICKS = [("ur5_crank", "force"), ("ur5_crank", "motion"), ("ur5_spring_plate", "force"),
         ("ur5_spring_plate", "motion"), ("panda_rigid_plane", "force")]
LAW = {"force": "force_control", "motion": "motion_control"}
STATES = 16


@pytest.fixture(scope="module")
def states(tasks):
    """{task: [(q, q_dot, s)]}: seeded states on the constraint (9), joint rates consistent
    (tests/test_dynamic_environment.py's tasks and states)."""
    return {name: [(x.q, x.v, x.y) for x in states_on_environment(task, 18, STATES, 0.2)[1]]
            for name, task in tasks.items()}


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T / n + np.eye(n))


def _inputs(task, rng: np.random.Generator, state, law: str, k: int) -> dict:
    """Valid tick inputs at a state: s_guess near s (every fourth state of the crank from near
    its antipode, where ten Gauss-Newton steps may stop short), positive A, a wrench and SPD W, the
    law's references and SPD gains (the force gains also SPD, so 1 + K_F is)."""
    q, q_dot, s = state
    spec = task.environment
    d, kk, r = spec.d, spec.k, spec.n_reactions
    guess = s + 0.02 * rng.standard_normal(spec.e)
    if task.name == "ur5_crank" and k % 4 == 3:
        guess = s + np.array([3.13, 0.0])
    x = {"q": q, "q_dot": q_dot, "s_guess": guess, "A": rng.uniform(0.5, 2.0, 6),
         "F_m": 2.0 * rng.standard_normal(6), "W": _spd(rng, 6, 1.0),
         "tau_0": 0.1 * rng.standard_normal(task.robot.nv)}
    if spec.params:
        x["env_params"] = np.array(spec.defaults) * rng.uniform(0.5, 2.0, len(spec.params))
    if kk:
        x.update(s_K_des=s[d:] + 0.01 * rng.standard_normal(kk),
                 s_dot_K_des=0.1 * rng.standard_normal(kk),
                 s_ddot_K_des=0.1 * rng.standard_normal(kk),
                 K_P=_spd(rng, kk, 100.0), K_V=_spd(rng, kk, 20.0))
    if r:
        x.update(lambda_R_des=rng.standard_normal(r), K_FR=_spd(rng, r, 0.5))
    if law == "motion":
        x.update(s_D_des=s[:d] + 0.01 * rng.standard_normal(d),
                 s_dot_D_des=0.1 * rng.standard_normal(d),
                 s_ddot_D_des=0.1 * rng.standard_normal(d),
                 K_PD=_spd(rng, d, 100.0), K_VD=_spd(rng, d, 20.0))
    elif d:
        x.update(lambda_A_des=rng.standard_normal(d), K_FA=_spd(rng, d, 0.5),
                 z_A=rng.standard_normal(d), K_IA=_spd(rng, d, 5.0), z_A_max=np.full(d, 2.0),
                 dt=np.array([1e-3]))
    return x


def _three_calls(module, law: str, x: dict):
    """The 003 tick as the scenario ran it: each stage fed the previous stages' outputs; the
    tick's status the first refusal, else the largest code; pivot_ratio the smallest."""
    status, ec = status_call(module["environment_coordinates"],
                             {k: x[k] for k in ("q", "q_dot", "s_guess", "A")})
    if status < 0:
        return status, {}
    s_fm, fm = status_call(module["filter_measures"], {"s": ec["s"], "v_m": ec["v"],
                                                       "F_m": x["F_m"], "W": x["W"]})
    if s_fm < 0:
        return s_fm, {}
    fn = module[LAW[law]]
    rest = {k: v for k, v in x.items() if k in {p.name for p in fn.inputs}}
    s_law, out = status_call(fn, {**rest, "s": ec["s"], "s_dot": fm["s_dot"],
                                  "lambda_m": fm["lambda"]})
    if s_law < 0:
        return s_law, out
    pivot = min(ec["pivot_ratio"].item(), fm["pivot_ratio"].item(), out["pivot_ratio"].item())
    return max(status, s_fm, s_law), {**ec, **fm, **out, "pivot_ratio": np.array([pivot])}


@pytest.mark.parametrize(("name", "law"), TICKS)
def test_fused_tick_equals_the_separate_calls(name, law, tasks, modules, states):
    """Every output of the fused tick against the same output of the stage that computes it
    (pivot_ratio: the smallest of the three), 1e-12 relative, and the same status on 16
    states; the crank's antipodal guesses stop short in both, with a degraded code, never OK."""
    task, module = tasks[name], modules[name]
    tick = module[f"tick_003_{law}"]
    rng = np.random.default_rng(3)
    worst, statuses, short = 0.0, [], []
    for k, state in enumerate(states[name]):
        x = _inputs(task, rng, state, law, k)
        status, ref = _three_calls(module, law, x)
        fused_status, out = status_call(tick, x)
        assert fused_status == status >= 0, (k, fused_status, status)
        statuses.append(status)
        if out["converged"].item() == 0:
            short.append(status)
        assert set(out) == {p.name for p in tick.outputs} and len(out) >= 15
        for key, value in out.items():
            worst = max(worst, rel_err(value, ref[key]))
    record_error(name, f"tick_003_{law} against the three calls", worst, STATES)
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4, statuses
    # a fit stopping short is never OK: NOT_CONVERGED (1), or a larger code that outranks it
    # (SATURATED 3 where the far fit saturates tau, OFF_MODEL 4 where it stays off Γ)
    assert all(code >= 1 for code in short), (short, statuses)
    if name == "ur5_crank":  # the antipodal guesses do stop short
        assert short, statuses


def _refusals(task, law: str) -> list[tuple[str, dict]]:
    """(what, change to valid inputs): each makes one of the three calls refuse."""
    spec = task.environment
    cases = [("NaN in q_dot (environment_coordinates)", {"q_dot": np.full(task.robot.nv,
                                                                         np.nan)}),
             ("A not positive (environment_coordinates)", {"A": -np.ones(6)}),
             ("W not SPD (filter_measures)", {"W": -np.eye(6)}),
             ("NaN in F_m (filter_measures)", {"F_m": np.full(6, np.nan)}),
             ("J M^-1 J^T singular at q = 0 (the law)", {"q": np.zeros(task.robot.nq)}),
             ("1 + K_FR not positive definite (the law)",
              {"K_FR": -2.0 * np.eye(spec.n_reactions)})]
    if spec.k:
        cases.append(("K_P not SPD (the law)", {"K_P": -np.eye(spec.k)}))
    if spec.params:
        cases.append(("env_params not positive (the law)",
                      {"env_params": -np.ones(len(spec.params))}))
    if law == "motion":
        cases.append(("K_VD not SPD (the law)", {"K_VD": np.zeros((spec.d, spec.d))}))
    return cases


@pytest.mark.parametrize(("name", "law"), TICKS)
def test_fused_tick_refuses_what_the_separate_calls_refuse(name, law, tasks, modules, states):
    """The refusal code of the fused tick is the refusing stage's, and the law's tau_safe is
    kept where the law is the refusing stage."""
    task, module = tasks[name], modules[name]
    tick = module[f"tick_003_{law}"]
    rng = np.random.default_rng(7)
    for what, change in _refusals(task, law):
        x = {**_inputs(task, rng, states[name][0], law, 0), **change}
        status, ref = _three_calls(module, law, x)
        fused_status, out = status_call(tick, x)
        assert status < 0, what
        assert fused_status == status, (what, fused_status, status)
        if "tau_safe" in ref:
            assert rel_err(out["tau_safe"], ref["tau_safe"]) < 1e-12, what


@pytest.mark.parametrize(("name", "law"), [("ur5_crank", "motion"),
                                           ("panda_rigid_plane", "force")])
def test_fused_tick_has_fewer_operations_than_the_separate_calls(name, law, tasks):
    """sx_operation_count of the fused kernel below the sum of the three kernels' (the robot
    model, its pose and Jacobian and the environment's T, Y evaluated once)."""
    task = tasks[name]
    fused = sx_operation_count(DERIVATIONS[f"tick_003_{law}"].build(task).fn)
    separate = sum(sx_operation_count(DERIVATIONS[f].build(task).fn)
                   for f in ("environment_coordinates", "filter_measures", LAW[law]))
    assert fused < separate, (fused, separate)
