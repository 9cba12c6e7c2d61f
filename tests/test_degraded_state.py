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
import safety_probe
import test_status as ts

from hybridgen.runtime.core import contract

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
    near = ts.near_threshold(task, fn_name)
    held = 0
    for seed in range(3):
        base = ts.valid_inputs(fn, seed)[0]
        target = ts.pivot_recipe(task, fn_name)(base)
        samples = [{k: (1 - t) * np.asarray(base[k], float) + t * np.asarray(target[k], float)
                    for k in base} for t in 1 - 10.0 ** -np.arange(0, 13, 0.05)]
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


def _effort(fn) -> np.ndarray:
    return np.array(next(p for p in fn.spec["outputs"] if p["name"] == "tau")["limits"], float)


@pytest.mark.parametrize("fn_name", ["tick_000", "tick_000_special", "tick_000_pd",
                                     "tick_000_pd_lambda"])
def test_force_integral_is_held_at_the_effort_bound(fn_name):
    """Anti-windup of 000's fused ticks (derive.robot.integral_hold): z_i takes its step
    z + dt e while the integral's own torque c_i z_i, c_i = J^T (N_i + Lambda_0 Phi_e N_i) k_i
    (general_contact.contact_force_torque), is within every effort limit, bit for bit the separate
    force_loop's z_next; just beyond the bound a step that grows |z_i| is held (z_next = z),
    one that shrinks it is taken. Before 2026-12-15 panda_rod's z wound without bound (the
    valid sample fed back 20000 ticks: |k_i z| 56 N and held now, 0.82 -> 55 N s in 2000
    ticks of force_loop, status 0)."""
    task = "panda_rod"
    fn = ts.function(task, fn_name)
    base = ts.valid_inputs(fn)[0]
    status, out = ts.c_batch(task, fn, [base])
    assert status[0] >= 0
    N = _block(fn, out, "N")[0].reshape(6, -1, order="F")
    e = np.asarray(base["alpha_d"], float) - _block(fn, out, "alpha_meas")[0]
    dt, k_i = float(np.ravel(base["dt"])[0]), np.asarray(base["k_i"], float)
    z0 = np.asarray(base["z"], float)
    assert np.array_equal(_block(fn, out, "z_next")[0], z0 + dt * e)
    loop = ts.function(task, "force_loop")
    values = {**base, "N": N, "theta": _block(fn, out, "theta")[0]}
    if all(p.name in values for p in loop.inputs):  # tick_000_special folds Lambda_0o
        _, lout = ts.c_batch(task, loop, [values])
        assert np.array_equal(_block(loop, lout, "z_next")[0], _block(fn, out, "z_next")[0])
    # the integral's torque per unit z_i, from the tick itself (linear in z inside the bound:
    # one unit step per entry); on panda_rod's compliant sample J^T (N + Lambda_0 Phi_e N) k_i,
    # 20-60 times the J^T N k_i of a rigid environment
    tau0 = _block(fn, out, "tau_unsaturated")[0]
    steps = [{**base, "z": z0 + np.eye(z0.size)[i]} for i in range(z0.size)]
    _, sout = ts.c_batch(task, fn, steps)
    column = (_block(fn, sout, "tau_unsaturated") - tau0).T  # nv x r
    if fn_name != "tick_000_special":  # its Phi_e is folded: the task's rigid environment
        dyn = ts.function(task, "dynamics")
        _, dout = ts.c_batch(task, dyn, [{"q": base["q"], "q_dot": base["q_dot"]}])
        J = _block(dyn, dout, "J")[0].reshape(6, -1, order="F")
        assert np.abs(column).max() > 5 * np.abs(J.T @ N * k_i).max()  # Phi_e matters
    z_max = (_effort(fn)[:, None] / np.abs(column)).min(axis=0)
    for scale, held in ((1 - 1e-6, False), (1 + 1e-6, True)):
        # z at the bound, minus the step, so that z + dt e lands at scale * z_max
        z = np.sign(e) * scale * z_max - dt * e
        status, out = ts.c_batch(task, fn, [{**base, "z": z}, {**base, "z": -z}])
        assert (status >= 0).all(), status
        z_next = _block(fn, out, "z_next")
        assert np.array_equal(z_next[0], z if held else z + dt * e), (scale, z_next[0], z)
        assert np.array_equal(z_next[1], -z + dt * e)  # unwinding is never held


def test_a_step_across_zero_beyond_the_bound_holds_at_zero():
    """An impulsive error (one step dt e larger than |z| plus the bound, e.g. an impact spike on
    f_meas) that carries z across zero and beyond the bound holds z_next at 0, not at the old z
    of the other sign (integral_hold; before, z = -1 with z + dt e = +5 beyond a bound of 2.5
    came back -1)."""
    task, fn = "panda_rod", ts.function("panda_rod", "tick_000")
    base = ts.valid_inputs(fn)[0]
    _, out = ts.c_batch(task, fn, [base])
    e = np.asarray(base["alpha_d"], float) - _block(fn, out, "alpha_meas")[0]
    dt = float(np.ravel(base["dt"])[0])
    z = -np.sign(e) * 1e-3  # small, against the error: the step crosses zero
    spike = {**base, "z": z, "alpha_d": np.asarray(base["alpha_d"], float) + 1e6 * np.sign(e)}
    status, out = ts.c_batch(task, fn, [spike])
    assert status[0] >= 0, status
    assert dt * np.abs(spike["alpha_d"] - base["alpha_d"]).min() > 1e3  # far beyond any bound
    z_next = _block(fn, out, "z_next")[0]
    assert np.array_equal(z_next, np.zeros_like(z)), z_next


@pytest.mark.parametrize("fn_name", ["cole_control", "tick_001"])
def test_cole_force_integral_does_not_wind_up(fn_name):
    """001's z (e_f + k_f int e_f = 0, (23)) is held by the same rule (the integral's torque
    J^T B k_f z within the effort limits): ur5_figure8's valid sample fed back (dt = 0.093 s)
    holds |k_f z| at 310 N (z = 169 N s) from about tick 2060 on (before: 0.05 -> 163 N s in
    2000 ticks and growing). The test starts 150 N s along the error and feeds back 600
    ticks; the first tick from the sample's own z is z + dt e_f exactly."""
    task = "ur5_figure8"
    fn = ts.function(task, fn_name)
    base = ts.valid_inputs(fn)[0]
    dt = float(np.ravel(base["dt"])[0])
    _, out = ts.c_batch(task, fn, [base])
    e_f = _block(fn, out, "e_f")[0]
    assert np.array_equal(_block(fn, out, "z_next")[0], base["z"] + dt * e_f)
    z = np.asarray(base["z"], float) + 150 * np.sign(e_f)
    history = []
    for _ in range(600):
        status, out = ts.c_batch(task, fn, [{**base, "z": z}])
        assert status[0] >= 0
        z = _block(fn, out, "z_next")[0]
        history.append(z)
    assert np.array_equal(history[-1], history[-100]), (history[-100], history[-1])
    assert np.abs(history[-1]).max() < 200, history[-1]


def test_a_pose_error_near_pi_is_refused_in_the_003_fit():
    """003's environment_coordinates wraps the pose error of each Gauss-Newton step to
    (-pi, pi]; a guess of ur5_crank's handle yaw psi (s_K) pi - 0.05 off converged to psi, one
    pi + 0.05 off to psi + 2 pi (status >= 0 both: e_K of the laws then jumps by 2 pi). Now a
    step whose wrapped angle is within ROTATION_ERROR_MARGIN of pi is SINGULAR; pi - 0.2 off
    is accepted and converges to psi."""
    task = "ur5_crank"
    fn = ts.function(task, "environment_coordinates")
    margin = ts.MANIFESTS[task]["contract"]["tolerances"]["rotation_error_margin"]
    base = ts.valid_inputs(fn)[0]
    _, out = ts.c_batch(task, fn, [base])
    s = _block(fn, out, "s")[0]
    samples = []
    for offset in (np.pi - 2 * margin, np.pi - margin / 2, np.pi + margin / 2):
        guess = s.copy()
        guess[1] += offset
        samples.append({**base, "s_guess": guess})
    status, out = ts.c_batch(task, fn, samples)
    assert status[0] >= 0 and status[1] == status[2] == ts.CODE["SINGULAR"], status
    assert _block(fn, out, "s")[0, 1] == pytest.approx(s[1], abs=1e-9)
    assert not _block(fn, out, "s")[1:].any()


# (task, function, entries of z that integrate the force error, the error output): the laws
# whose integral enters the torque through a known map (derive.robot.integral_hold), and 002's
# passivity laws, whose integral enters r (42) and is held on a clipped tick
# (derive.robot.saturation_hold; it wound freely before 2026-12-15, the test failed there).
HELD_INTEGRALS = [("ur5_figure8", "cole_control", slice(None), "e_f"),
                  ("hand_pen", "hand_control", slice(None), "e_f"),
                  ("ur5_parallel", "parallel_pid", slice(0, 3), "delta_f"),
                  ("panda_parallel", "parallel_pid_adaptive_gravity", slice(0, 3), "delta_f"),
                  ("ur5_parallel", "parallel_output_feedback", slice(0, 3), "delta_f"),
                  ("panda_parallel", "parallel_inverse_dynamics", slice(None), "delta_f"),
                  ("ur5_parallel", "parallel_passivity", slice(None), "delta_f"),
                  ("panda_parallel", "parallel_passivity", slice(None), "delta_f"),
                  ("ur5_parallel", "parallel_passivity_adaptive", slice(0, 3), "delta_f")]


@pytest.mark.parametrize(("task", "fn_name", "entries", "error"), HELD_INTEGRALS)
def test_a_wound_up_integral_is_held_and_unwinds(task, fn_name, entries, error):
    """An integral 1e6 N s along its error (its torque far beyond the effort limits) is held,
    z_next = z on those entries, status >= 0; the opposite one (the step shrinks |z|) takes
    its step z + dt e exactly. Before 2026-12-15 both took the step (the wound-up one grew)."""
    fn = ts.function(task, fn_name)
    base = ts.valid_inputs(fn)[0]
    dt = float(np.ravel(base["dt"])[0])
    _, out = ts.c_batch(task, fn, [base])
    e = _block(fn, out, error)[0]
    assert (e != 0).all()
    z = np.array(base["z"], float)
    wound, unwound = z.copy(), z.copy()
    wound[entries] = 1e6 * np.sign(e)
    unwound[entries] = -1e6 * np.sign(e)
    status, out = ts.c_batch(task, fn, [{**base, "z": wound}, {**base, "z": unwound}])
    assert (status >= 0).all(), status
    z_next = _block(fn, out, "z_next")
    assert np.array_equal(z_next[0, entries], wound[entries])
    assert np.array_equal(z_next[1, entries], unwound[entries] + dt * e)


def test_force_loop_z_max_bounds_the_separate_integrator(tmp_path):
    """The separate force_loop has no J to hold against; with the task's [safety]
    force_loop_z_max it clamps z_next to +-z_max (anti-windup). panda_rod's valid sample fed
    back 2000 ticks (the same measurement: an unreachable force reference) wound |z| 0.82 ->
    55 N s at status 0; with z_max = 5 N s every entry stays within 5 N s, and inside the
    bound z_next is the committed force_loop's z + dt e bit for bit."""
    from pathlib import Path

    from hybridgen.derive.codegen import generate
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load

    root = Path(__file__).resolve().parents[1]
    text = (root / "tasks" / "panda_rod.toml").read_text().replace(
        'name = "panda_rod"', 'name = "panda_rod_zmax"')
    path = tmp_path / "panda_rod_zmax.toml"
    path.write_text(text + "\n[safety]\nforce_loop_z_max = 5.0\n")
    task = load_task(path)
    assert task.force_loop_z_max == 5.0
    bounded = load(generate(task, tmp_path / "panda_rod_zmax"))["force_loop"]
    free = load(root / "generated" / "panda_rod")["force_loop"]
    values = ts.valid_inputs(ts.function("panda_rod", "force_loop"))[0]
    assert np.array_equal(bounded(**values)["z_next"], free(**values)["z_next"])
    z_free = z = np.asarray(values["z"], float)
    for _ in range(2000):
        z_free = free(**{**values, "z": z_free})["z_next"]
        z = bounded(**{**values, "z": z})["z_next"]
        assert bounded.last_status >= 0
    assert np.abs(z_free).max() > 50.0 and np.abs(z).max() == 5.0


@pytest.mark.parametrize(("task", "fn_name"), safety_probe.EXPONENT_CASES,
                         ids=[".".join(c) for c in safety_probe.EXPONENT_CASES])
def test_the_declared_exponent_is_the_measured_one(task, fn_name):
    """The manifest's amplification_exponent p of each law (derive.robot.TWICE_INVERTED where
    it inverts J twice, else 1/2) is the slope of log |tau_unsaturated| against log
    pivot_ratio along the walk of its first valid sample to its singular recipe
    (tests/safety_probe.py exponent, on the kernel, 81 steps): within 0.15, so that its
    NEAR_SINGULAR threshold is where its amplification reaches AMPLIFICATION_BOUND."""
    declared = next(p["amplification_exponent"] for p in
                    ts.MANIFESTS[task]["functions"][fn_name]["outputs"] if "pivot" in p["checks"])
    measured, _ = safety_probe.exponent(task, fn_name, 0, safety_probe.STEPS[::4])
    assert abs(declared - measured) <= 0.15, (declared, measured)


# The laws with |tau| ~ 1/ratio, on each kind of derivation (001, 002, 003).
TWICE_INVERTED = [("ur5_parallel", "parallel_passivity"), ("panda_parallel", "parallel_passivity"),
                  ("ur5_figure8", "cole_control"), ("ur5_crank", "force_control")]


@pytest.mark.parametrize(("task", "fn_name"), TWICE_INVERTED,
                         ids=[".".join(c) for c in TWICE_INVERTED])
def test_a_one_over_ratio_law_is_degraded_at_its_own_threshold(task, fn_name):
    """A law whose torque grows like 1/ratio reaches a thousandfold amplification at ratio 1e-3,
    not 1e-6: its NEAR_SINGULAR threshold is 1e-3 (contract.near_singular_threshold(1)), so
    along the walk to its singular recipe no call returns SATURATED (the clip sent) or OK below
    1e-3, and a clipped law there is refused. Before, with the uniform 1e-6, the walks returned
    SATURATED at ratios in [1e-6, 1e-3) with laws up to 2.6e6 N m (panda_parallel)."""
    fn = ts.function(task, fn_name)
    near = ts.near_threshold(task, fn_name)
    assert near == contract.near_singular_threshold(1.0) == 1e-3
    outs = {p.name: p for p in fn.outputs}
    samples = safety_probe.samples_toward_singular(task, fn_name, 0, safety_probe.STEPS[::2])
    status, out = ts.c_batch(task, fn, samples)
    kernel = [ts._kernel(task, fn_name)(**values) for values in samples]
    ratio = np.array([float(k["pivot_ratio"]) for k in kernel])
    band = (ratio >= contract.SINGULAR_THRESHOLD) & (ratio < near)
    assert band.any()
    assert not np.isin(status[band], [ts.CODE["OK"], ts.CODE["SATURATED"]]).any(), status[band]
    clipped = [k for k in np.flatnonzero(band) if ts._clipped(fn, kernel[k], samples[k])]
    assert clipped and (status[clipped] == ts.CODE["SINGULAR"]).all()
    accepted = status >= 0
    law = np.abs(out[:, outs["tau_unsaturated"].offset:outs["tau_unsaturated"].offset
                     + outs["tau_unsaturated"].size]).max(axis=1)
    limits = next(p["limits"] for p in fn.spec["outputs"] if p["name"] == "tau")
    limit = max(np.inf if x is None else x for x in limits)
    assert law[accepted & (status == ts.CODE["SATURATED"])].max(initial=0) <= 1e3 * limit
