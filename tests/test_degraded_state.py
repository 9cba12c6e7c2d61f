"""What a degraded or refused call hands back (docs/safety.md, "Near-singular commands beyond
the limits", "State and safe torque of degraded and refused calls"): the state z_next a caller
feeds into the next tick, the torque near a singularity, tau_safe on joints without an effort
limit.

- An adaptive law's estimate (paper 002: π̂ of parallel_passivity_adaptive (41), θ̂ of
  parallel_pid_adaptive_gravity (66)) is held on a tick whose pivot ratio is below
  NEAR_SINGULAR_THRESHOLD or whose torque saturates (derive.robot.adaptation_gate): its rate
  grows like 1/ratio near a singularity, and one such tick carried back to a regular state made
  the law ask 400 times its torque there (4.4e3 against 11 N m, ur5_parallel).
- A near-singular law beyond the effort limits is refused (SINGULAR), not clipped (SATURATED).
- A passive joint (scara_rod's gripper hinges) has tau_safe = 0: no damping term there, whose
  effort limit is none (it was -7e299 N m at q_dot = 1e300 rad/s).

The C is called through tests/test_status.py's ctypes path (c_batch).
"""

from __future__ import annotations

import numpy as np
import pytest
import test_status as ts

# (task, function, first index of the estimate in z): z = (integral of the force error (3),
# the estimate).
ADAPTIVE = [("ur5_parallel", "parallel_passivity_adaptive", 3),
            ("ur5_parallel", "parallel_pid_adaptive_gravity", 3),
            ("panda_parallel", "parallel_pid_adaptive_gravity", 3)]


def _block(fn, out: np.ndarray, name: str) -> np.ndarray:
    port = next(p for p in fn.outputs if p.name == name)
    return out[:, port.offset:port.offset + port.size]


@pytest.mark.parametrize(("task", "fn_name", "start"), ADAPTIVE)
def test_adaptive_estimate_is_held_near_a_singularity(task, fn_name, start):
    """From a valid sample (t = 0) toward its singular recipe (t = 1), t = 1 - 10^-k: every
    accepted call with pivot ratio < NEAR_SINGULAR_THRESHOLD or status SATURATED returns the
    estimate of z unchanged, and the same z_next carried back to the valid state gives the law
    the fresh state gives up to the integral's own step (within 1 %); a regular unsaturated call
    (t = 0) does adapt."""
    fn = ts.function(task, fn_name)
    near = ts.MANIFESTS[task]["contract"]["tolerances"]["near_singular_threshold"]
    held = 0
    for seed in range(3):
        base = ts.valid_inputs(fn, seed)[0]
        target = ts.pivot_recipe(task, fn_name)(base)
        samples = [{k: (1 - t) * np.asarray(base[k], float) + t * np.asarray(target[k], float)
                    for k in base} for t in 1 - 10.0 ** -np.arange(0, 13, 0.5)]
        status, out = ts.c_batch(task, fn, samples)
        pivot = _block(fn, out, "pivot_ratio")[:, 0]
        z_next = _block(fn, out, "z_next")
        if status[0] == ts.CODE["OK"]:
            assert not np.array_equal(z_next[0, start:], base["z"][start:]), "no adaptation"
        degraded = (status >= 0) & ((pivot < near) | (status == ts.CODE["SATURATED"]))
        assert degraded.any(), (status, pivot)
        for k in np.flatnonzero(degraded):
            assert np.array_equal(z_next[k, start:], base["z"][start:]), (k, pivot[k])
        back = [{**base, "z": z} for z in z_next[degraded]]
        status_back, out_back = ts.c_batch(task, fn, back + [base])
        law = np.abs(_block(fn, out_back, "tau_unsaturated")).max(axis=1)
        assert (law[:-1] <= 1.01 * law[-1] + 1.0).all(), (law, status_back)
        held += int(degraded.sum())
    assert held > 0


def test_passive_hinge_takes_no_safe_torque():
    """scara_rod: a refused call (NaN in the force input) at q_dot = 1e300 on every joint gives
    tau_safe within the effort limits on the arms' joints and exactly 0 on both hinges (no
    effort limit: INFINITY), as the law's tau is; at a finite q_dot the hinges' tau_safe is 0
    on an accepted call too."""
    joints = ts.MANIFESTS["scara_rod"]["robot"]["joints"]
    hinges = [j["idx_v"] for j in joints if j["name"].endswith("_hinge")]
    assert len(hinges) == 2
    for fn_name in ("workcell_distribute", "workcell_control"):
        fn = ts.function("scara_rod", fn_name)
        limits = np.array([np.inf if x is None else x for x in next(
            p for p in fn.spec["outputs"] if p["name"] == "tau")["limits"]])
        assert np.isinf(limits[hinges]).all()
        base = ts.valid_inputs(fn)[0]
        force = "f" if fn_name == "workcell_distribute" else "f_sensor_left"
        refused = {**base, "q_dot": np.full(10, 1e300), force: np.full(6, np.nan)}
        fast = {**base, "q_dot": np.full(10, 3.0)}
        status, out = ts.c_batch("scara_rod", fn, [refused, fast])
        assert status[0] == ts.CODE["NONFINITE_INPUT"] and status[1] >= 0, status
        safe = _block(fn, out, "tau_safe")
        assert np.isfinite(safe).all()
        assert (np.abs(safe[0]) <= np.where(np.isinf(limits), 0.0, limits)).all(), safe[0]
        assert not safe[:, hinges].any(), safe[:, hinges]
        assert not _block(fn, out, "tau")[1, hinges].any()


@pytest.mark.parametrize(("task", "fn_name"), [("ur5_figure8", "cole_control"),
                                               ("panda_parallel", "parallel_passivity"),
                                               ("ur5_crank", "force_control"),
                                               ("panda_plane", "tick_000_pd")])
def test_no_law_beyond_the_limits_is_accepted_near_a_singularity(task, fn_name):
    """tests/safety_probe.py's walk to the singular recipe (one seed, 321 calls): below
    NEAR_SINGULAR_THRESHOLD no call with a status >= 0 carries a law |tau_unsaturated| beyond
    the effort limits (before 2026-12-15: 1.4e11, 2.6e12, 4.9e10 and 2.1e5 N m, SATURATED), and
    status 0 never occurs there."""
    import safety_probe

    fn = ts.function(task, fn_name)
    limit = max(next(p for p in fn.spec["outputs"] if p["name"] == "tau")["limits"])
    worst = safety_probe.walk(task, fn_name, seeds=1)
    assert worst["band accepted"] <= limit and worst["band ok"] == 0.0, worst


# (task, function, index of an angle parameter of u: a roll-pitch-yaw entry of phi)
ANGLE_LAWS = [("ur5_figure8", "cole_control", 4), ("ur5_figure8", "tick_001", 4),
              ("ur5_sphere", "cole_control", 0), ("hand_pen", "hand_control", 4)]


@pytest.mark.parametrize(("task", "fn_name", "angle"), ANGLE_LAWS)
def test_an_angle_error_near_pi_is_refused(task, fn_name, angle):
    """001's e_r = u_d - u is wrapped to (-pi, pi] on the angle parameters, so an error of
    pi - 0.05 and one of pi + 0.05 (read as -pi + 0.05) ask for opposite commands; within
    ROTATION_ERROR_MARGIN (0.1 rad) of pi the call is refused (SINGULAR, tau_safe kept), at
    pi - 0.2 it is accepted with e_r = pi - 0.2 (before 2026-12-15 both sides were accepted:
    ur5_figure8's wrist torques 0.51 -> -0.49 N m for pi -+ 0.01)."""
    fn = ts.function(task, fn_name)
    margin = ts.MANIFESTS[task]["contract"]["tolerances"]["rotation_error_margin"]
    base = ts.valid_inputs(fn)[0]
    _, out = ts.c_batch(task, fn, [base])
    u = _block(fn, out, "u")[0]
    samples = []
    for offset in (np.pi - 2 * margin, np.pi - margin / 2, np.pi + margin / 2):
        u_d = np.array(base["u_d"], float)
        u_d[angle] = u[angle] + offset
        samples.append({**base, "u_d": u_d})
    status, out = ts.c_batch(task, fn, samples)
    assert status[0] >= 0 and status[1] == status[2] == ts.CODE["SINGULAR"], status
    assert _block(fn, out, "e_r")[0, angle] == pytest.approx(np.pi - 2 * margin, abs=1e-9)
    safe = _block(fn, out, "tau_safe")
    assert np.isfinite(safe).all() and safe[1:].any()
    assert not _block(fn, out, "tau")[1:].any()
