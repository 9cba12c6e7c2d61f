"""tick_000_real (derive/schemes/real_contact.py, docs/real-contact.md) on generated/panda_plane:
at zero gain it is tick_000; against Pinocchio and numpy, the law's new terms, the friction
compensation on a frictional plant, the filter with no held object; refusals of the new
inputs; and the sympy proofs of derive/proofs/real_contact.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from hybridgen.derive.contact import ContactError, parse_contact
from hybridgen.derive.proofs import real_contact as proof
from hybridgen.derive.proofs.closed_loop import vanishes_on
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, StatusError, load

from reference import PANDA_READY, random_spd, random_spsd, rel_err

ROOT = Path(__file__).resolve().parents[1]
STATES = 16
R = 3


@pytest.fixture(scope="module")
def panda_plane():
    return load_task(ROOT / "tasks" / "panda_plane.toml"), load(ROOT / "generated" / "panda_plane")


def _inputs(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Valid tick_000 inputs (as tests/test_ticks.py) and zero-gain new ones."""
    return {
        "q": PANDA_READY + 0.3 * rng.standard_normal(7), "q_dot": rng.standard_normal(7),
        "v_e": 0.1 * rng.standard_normal(6), "f_meas": 10.0 * rng.standard_normal(6),
        "Lambda_0o": random_spd(rng, cond=10.0), "alpha_d": rng.uniform(1.0, 10.0, R),
        "z": 0.1 * rng.standard_normal(R), "k_p": rng.uniform(-0.5, 0.5, R),
        "k_i": rng.uniform(0.0, 10.0, R), "dt": np.array([1e-3]),
        "Phi_e": random_spsd(rng, 3), "b_e": rng.standard_normal(6),
        "A": random_spd(rng, cond=10.0), "B": random_spd(rng, cond=10.0),
        "theta_dot_prime_u": rng.standard_normal(6), "tau_0": rng.standard_normal(7),
        "e_x": rng.standard_normal(6), "d_f": np.zeros(R), "k_f": np.zeros(R),
        "z_max": np.full(R, 1e300), "k_t": np.zeros(1), "held": np.ones(R)}


TICK_000 = ("q", "q_dot", "v_e", "f_meas", "Lambda_0o", "alpha_d", "z", "k_p", "k_i", "dt",
            "Phi_e", "b_e", "A", "B", "theta_dot_prime_u", "tau_0")


def test_zero_gains_are_tick_000(panda_plane):
    """d_f = k_f = 0, k_t = 0, held = 1 and an integrator bound never reached: every output
    of tick_000 equals tick_000's on the compiled C, bit for bit (16 seeded states; the new
    terms add exact zeros), whatever e_x is; ``stability`` is min(tick_000's, 1) there (the
    stiffness terms are 1 at k_f = 0), so it accepts the same gains."""
    _, module = panda_plane
    rng = np.random.default_rng(0)
    for _ in range(STATES):
        x = _inputs(rng)
        real = module["tick_000_real"](**x)
        paper = module["tick_000"](**{k: x[k] for k in TICK_000})
        for name, value in paper.items():
            if name == "stability":
                assert real[name] == min(value, 1.0)
            else:
                assert np.array_equal(real[name], value), name


def _pinocchio(task, q, v):
    """M, h, J (LWA), J_dot q_dot (classical, LWA) from Pinocchio numerics."""
    model = task.robot.model
    data = model.createData()
    pin.computeAllTerms(model, data, q, v)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    fid = task.robot.frame_id
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    a0 = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
    M = np.triu(data.M) + np.triu(data.M, 1).T
    return M, data.nle.copy(), J, a0


def _omega_f(N: np.ndarray, W_inv: np.ndarray) -> np.ndarray:
    """Omega_f(W) = N (N^T W^-1 N)^-1 N^T W^-1, from W^-1."""
    return N @ np.linalg.solve(N.T @ W_inv @ N, N.T @ W_inv)


def test_new_terms_against_numpy(panda_plane):
    """Random gains, bounds, held and k_t: z+ = clamp(z + dt held e, +-z_max), w = N^T theta,
    f_t = k_t (f_meas - N alpha_meas) and f_c_cmd = N alpha_cmd + Omega_f(Lambda_rel) f_t,
    alpha_cmd = alpha_d + k_p held e + k_i z+ - d_f w + k_f N^T e_x, with Lambda_rel^-1 =
    J M^-1 J^T + Phi_e from Pinocchio and alpha_meas by numpy: to 1e-9 relative (measured
    ~1e-14) on 16 seeded states."""
    task, module = panda_plane
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(STATES):
        x = _inputs(rng)
        x.update(d_f=rng.uniform(0.0, 5.0, R), k_f=rng.uniform(0.0, 100.0, R),
                 z_max=rng.uniform(0.0, 0.2, R), k_t=rng.uniform(0.0, 1.0, 1),
                 held=rng.integers(0, 2, R).astype(float))
        out = module["tick_000_real"](**x)
        N = out["N"]
        L_inv = np.linalg.inv(x["Lambda_0o"])
        alpha_meas = np.linalg.solve(N.T @ L_inv @ N, N.T @ L_inv @ x["f_meas"])
        e = x["alpha_d"] - alpha_meas
        z_next = np.clip(x["z"] + x["dt"] * x["held"] * e, -x["z_max"], x["z_max"])
        M, _, J, _ = _pinocchio(task, x["q"], x["q_dot"])
        theta = J @ x["q_dot"] - x["v_e"]
        w = N.T @ theta
        alpha_cmd = (x["alpha_d"] + x["k_p"] * x["held"] * e + x["k_i"] * z_next
                     - x["d_f"] * w + x["k_f"] * (N.T @ x["e_x"]))
        f_t = x["k_t"] * (x["f_meas"] - N @ alpha_meas)
        f_c_ff = _omega_f(N, J @ np.linalg.solve(M, J.T) + x["Phi_e"]) @ f_t
        for name, ref in (("z_next", z_next), ("w", w), ("f_t", f_t), ("f_c_ff", f_c_ff),
                          ("f_c_cmd", N @ alpha_cmd + f_c_ff), ("alpha_meas", alpha_meas)):
            worst = max(worst, rel_err(out[name], ref))
            assert rel_err(out[name], ref) < 1e-9, (name, out[name], ref)
        assert np.all(np.abs(out["z_next"]) <= x["z_max"])
    print(f"worst relative error {worst:.1e}")


def test_friction_compensation_restores_the_force_and_leaves_the_motion(panda_plane):
    """The frictional plant M q_ddot + h = tau - J^T (N alpha + f_fr), N^T (J q_ddot + J_dot
    q_dot - T_dot_beta) = 0, f_fr a tangential wrench in range T (friction at the pad's
    centre), solved with Pinocchio numerics under tick_000_real's tau; no held object
    (Lambda_0o = 0), f_meas = N alpha_0 + f_fr. With k_t = 1: N alpha = Omega_f(A) f_c_u =
    f_c_cmd - f_c_ff (R3a) and thetadot' = thetadot'_comm - Lambda_0^-1 Omega_f_bar(Lambda_0)
    f_fr (R3b), to 1e-8 relative; with k_t = 0 (paper 000's law) the force error is
    -Omega_f(Lambda_0) f_fr, more than 0.05 N m of couple per N of friction."""
    task, module = panda_plane
    rng = np.random.default_rng(2)
    for _ in range(8):
        x = _inputs(rng)
        x.update(Lambda_0o=np.zeros((6, 6)), Phi_e=np.zeros((6, 6)), b_e=np.zeros(6),
                 v_e=np.zeros(6), q_dot=0.3 * rng.standard_normal(7), A=np.eye(6),
                 B=np.eye(6), tau_0=np.zeros(7))
        N0 = module["contact"](q=x["q"], q_dot=x["q_dot"], v_e=x["v_e"])
        N, T = N0["N"], N0["T"]
        f_fr = T @ rng.uniform(-3.0, 3.0, 6 - R)
        x["f_meas"] = N @ rng.uniform(5.0, 10.0, R) + f_fr
        M, h, J, Jdqd = _pinocchio(task, x["q"], x["q_dot"])
        Lam_inv = J @ np.linalg.solve(M, J.T)
        errors = {}
        for k_t in (1.0, 0.0):
            out = module["tick_000_real"](**{**x, "k_t": np.array([k_t])})
            KKT = np.block([[M, J.T @ N], [N.T @ J, np.zeros((R, R))]])
            rhs = np.concatenate([out["tau_unsaturated"] - h - J.T @ f_fr,
                                  N.T @ (out["T_dot_beta"] - Jdqd)])
            sol = np.linalg.solve(KKT, rhs)
            alpha = sol[7:]
            theta_dot_prime = J @ sol[:7] + Jdqd - out["T_dot_beta"]
            Ofb = np.eye(6) - _omega_f(N, Lam_inv)  # Omega_f_bar(Lambda_0)
            motion = out["theta_dot_prime_cmd"] - Lam_inv @ Ofb @ f_fr
            assert rel_err(theta_dot_prime, motion) < 1e-8, k_t
            errors[k_t] = N @ alpha - (out["f_c_cmd"] - out["f_c_ff"])
        assert np.linalg.norm(errors[1.0]) < 1e-8 * np.linalg.norm(x["f_meas"])
        uncompensated = -_omega_f(N, Lam_inv) @ f_fr
        assert rel_err(errors[0.0], uncompensated) < 1e-8
        assert np.linalg.norm(uncompensated[3:]) > 0.05 * np.linalg.norm(f_fr[:3])


def test_no_held_object_is_accepted(panda_plane):
    """Lambda_0o = 0 (no held object): force_loop, tick_000 and tick_000_real return OK with
    alpha_meas = (N^T N)^-1 N^T f_meas (the filter Omega_f(1)); a nonzero singular Lambda_0o
    is still refused as SINGULAR."""
    _, module = panda_plane
    rng = np.random.default_rng(3)
    x = _inputs(rng)
    x["Lambda_0o"] = np.zeros((6, 6))
    c = module["contact"](q=x["q"], q_dot=x["q_dot"], v_e=x["v_e"])
    fl = module["force_loop"](**{k: x[k] for k in ("f_meas", "Lambda_0o", "alpha_d", "z",
                                                    "k_p", "k_i", "dt")},
                              theta=c["theta"], N=c["N"])
    N = c["N"]
    expected = np.linalg.lstsq(N, x["f_meas"], rcond=None)[0]
    assert rel_err(fl["alpha_meas"], expected) < 1e-12
    for fn, args in (("tick_000", {k: x[k] for k in TICK_000}), ("tick_000_real", x)):
        assert rel_err(module[fn](**args)["alpha_meas"], expected) < 1e-12
        with pytest.raises(StatusError, match="SINGULAR"):
            module[fn](**{**args, "Lambda_0o": np.diag([1.0] * 5 + [0.0])})


@pytest.mark.parametrize("change", [
    pytest.param({"d_f": np.array([-1.0, 0.0, 0.0])}, id="d_f < 0"),
    pytest.param({"k_f": np.array([0.0, -1.0, 0.0])}, id="k_f < 0"),
    pytest.param({"z_max": np.array([0.0, 0.0, -1e-3])}, id="z_max < 0"),
    pytest.param({"k_t": np.array([1.5])}, id="k_t > 1"),
    pytest.param({"held": np.array([1.0, 2.0, 1.0])}, id="held > 1"),
    pytest.param({"d_f": np.array([1e5, 0.0, 0.0])}, id="phi d dt > 2"),
    pytest.param({"d_f": np.array([0.0, 0.1, 0.0]), "k_f": np.array([0.0, 1000.0, 0.0])},
                 id="k dt > 2 d"),
])
def test_bad_gains_are_refused(panda_plane, change):
    """Each new input outside its check, and damping or stiffness outside the sampled region
    (derive/proofs/real_contact.py): INVALID_INPUT (an InputError naming the port for a port
    check, a StatusError for the stability condition); the same inputs with zero new gains
    pass."""
    _, module = panda_plane
    fn = module["tick_000_real"]
    x = _inputs(np.random.default_rng(4))
    fn(**x)
    with pytest.raises((InputError, StatusError)) as err:
        fn(**{**x, **change})
    assert fn.last_status == -6
    assert any(name in str(err.value) for name in (*change, "stability")), err.value


@pytest.mark.parametrize("r", [1, 2])
def test_friction_closed_loop_proof(r):
    """(R3a), (R3b) hold on 000's plant (13)-(16) with a tangential wrench f_fr for any Phi_e,
    A, B, commands and f_t; the law without the compensation misses (25)."""
    result = vanishes_on(*proof.friction_closed_loop(r), points=2)
    assert result == {"(R3a)": True, "(R3b)": True, "(25) without f_t": False}


@pytest.mark.parametrize("r, m", [(1, 2), (2, 2), (2, 4), (3, 3)])
def test_friction_metric_proof(r, m):
    """(R3c) for generic N (6 x r) and F (6 x m), r + m <= 6: W = X X^T + (1 - X X^+) is SPD,
    N^T W^-1 F = 0 and its filter is the N part of the least-squares fit on X = [N F]; W = 1
    does not ignore F. r + m > 6 is refused."""
    result = vanishes_on(*proof.friction_metric(r, m), points=2)
    assert result == {"(R3c) N^T W^-1 F": True, "(R3c) least squares": True, "W SPD": True,
                      "W = 1 ignores F": False}
    with pytest.raises(ValueError, match="r \\+ m = 7"):
        proof.friction_metric(r, 7 - r)


def test_vertex_friction_rank_proof():
    """(R3d): two vertices with two friction tangents each give a singular [N F] for every
    geometry; one tangent each along a common slip gives rank 4, and rank 3 when the slip is
    along the axis p_1 - p_2."""
    assert vanishes_on(*proof.vertex_friction_rank("two"), points=3) == {
        "(R3d) det [N F]": True}
    assert vanishes_on(*proof.vertex_friction_rank("slip"), points=3) == {
        "rank 4": True, "axial slip": True}


def test_compliant_force_loop_needs_damping():
    """The compliant loop's polynomial is s^3 + phi (d + (1 + k_p) b_e) s^2 + phi ((1 + k_p)
    k_e + k + k_i b_e) s + phi k_i k_e; without any damping (d = b_e = 0) its second Hurwitz
    determinant is -phi k_e k_i < 0 (Fig. 5 on an undamped spring is unstable for every
    k_i > 0), and d > 0 makes it positive for small k_i."""
    s = sp.Symbol("s")
    poly, conditions = proof.compliant_force_loop()
    p = proof
    stated = (s**3 + p.phi * (p.d + (1 + p.k_p) * p.b_e) * s**2
              + p.phi * ((1 + p.k_p) * p.k_e + p.k + p.k_i * p.b_e) * s
              + p.phi * p.k_i * p.k_e)
    assert sp.expand(poly - stated) == 0
    undamped = sp.factor(conditions[2].subs({p.d: 0, p.b_e: 0}))
    assert sp.expand(undamped + p.phi * p.k_e * p.k_i) == 0
    point = {p.phi: 0.3, p.k_e: 1e5, p.k_p: 0.2, p.k_i: 5.0, p.k: 0.0, p.b_e: 0.0, p.d: 200.0}
    assert all(float(c.subs(point)) > 0 for c in conditions)


def test_sampled_damping_conditions_match_the_spectral_radius():
    """The Schur conditions of the free direction under d, k (zero-order hold) are
    phi d dt < 2 and k dt < 2 d; on 200 seeded (phi, d, k, dt) they agree with the spectral
    radius of the loop matrix (numpy) and with the generated condition's formula."""
    A, _, conditions = proof.sampled_damping()
    p = proof
    rng = np.random.default_rng(5)
    for _ in range(200):
        point = {p.phi: rng.uniform(0.1, 100.0), p.d: rng.uniform(0.0, 50.0),
                 p.k: rng.uniform(0.1, 5000.0), p.dt: 1e-3}
        radius = max(abs(np.linalg.eigvals(np.array(A.subs(point), dtype=float))))
        inside = all(float(c.subs(point)) > 0 for c in conditions)
        phi, d, k, dt = (point[s] for s in (p.phi, p.d, p.k, p.dt))
        assert inside == (radius < 1 - 1e-12) == (phi * d * dt < 2 and k * dt < 2 * d)


def test_lambda_0_output_and_n_shape(panda_plane):
    """tick_000_real's and decoupled_control's output Lambda_0 is (J M^-1 J^T)^-1 from
    Pinocchio (4 seeded states, to 1e-9 relative; measured ~1e-14), symmetric; N is 6 x r in
    the manifest and the outputs, also for panda_push's r = 1 (shape (6, 1), not (6,))."""
    task, module = panda_plane
    rng = np.random.default_rng(3)
    for _ in range(4):
        x = _inputs(rng)
        M, _, J, _ = _pinocchio(task, x["q"], x["q_dot"])
        expected = np.linalg.inv(J @ np.linalg.solve(M, J.T))
        real = module["tick_000_real"](**x)
        c = module["contact"](q=x["q"], q_dot=x["q_dot"], v_e=x["v_e"])
        dec = module["decoupled_control"](
            q=x["q"], q_dot=x["q_dot"], N=c["N"], T=c["T"], T_dot_beta=c["T_dot_beta"],
            **{k: x[k] for k in ("Phi_e", "b_e", "A", "B", "theta_dot_prime_u", "tau_0")},
            f_c_u=c["N"] @ x["alpha_d"])
        for out in (real, dec):
            assert rel_err(out["Lambda_0"], expected) < 1e-9
            assert np.array_equal(out["Lambda_0"], out["Lambda_0"].T)
    push = load(ROOT / "generated" / "panda_push")
    assert [p["shape"] for p in push.manifest["functions"]["contact"]["outputs"]
            if p["name"] == "N"] == [[6, 1]]
    q = np.zeros(push.manifest["robot"]["nq"])
    assert push["contact"](q=q, q_dot=np.zeros(q.size), v_e=np.zeros(6))["N"].shape == (6, 1)


# --- the friction metric at the rod's vertices (panda_rod, [contact] friction_metric = "slip")


@pytest.fixture(scope="module")
def panda_rod():
    return load_task(ROOT / "tasks" / "panda_rod.toml"), load(ROOT / "generated" / "panda_rod")


def _rod_inputs(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Valid tick_000_real inputs for panda_rod (r = 2): no held object, no environment
    motion or compliance, unit metrics, k_t = 1."""
    x = _inputs(rng)
    x.update(q=PANDA_READY + 0.2 * rng.standard_normal(7), Lambda_0o=np.zeros((6, 6)),
             Phi_e=np.zeros((6, 6)), b_e=np.zeros(6), v_e=np.zeros(6), A=np.eye(6),
             B=np.eye(6), tau_0=np.zeros(7), alpha_d=rng.uniform(1.0, 10.0, 2),
             z=0.1 * rng.standard_normal(2), k_p=rng.uniform(-0.5, 0.5, 2),
             k_i=rng.uniform(0.0, 10.0, 2), d_f=np.zeros(2), k_f=np.zeros(2),
             z_max=np.full(2, 1e300), k_t=np.ones(1), held=np.ones(2))
    return x


def _slip_wrenches(task, q, theta):
    """F (6 x r): the unit friction wrench [t_i; a_i x t_i] of each vertex along its slip
    t_i = v_t,i / |v_t,i| (Pinocchio's frame rotation, numpy), and the slip speeds."""
    model = task.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    R_o = data.oMf[task.robot.frame_id].rotation
    cols, speeds = [], []
    for p, n in zip(task.contact.positions, task.contact.normals, strict=True):
        a = R_o @ p
        v = theta[:3] + np.cross(theta[3:], a)
        v_t = v - n * (n @ v)
        t = v_t / np.linalg.norm(v_t)
        cols.append(np.concatenate([t, np.cross(a, t)]))
        speeds.append(np.linalg.norm(v_t))
    return np.column_stack(cols), np.array(speeds)


def _sliding_state(task, module, rng):
    """Inputs with the rod's ends slipping at 5-50 cm/s (q_dot random), the vertices'
    friction f_fr = F phi (phi in [1, 3] N, along each end's slip, the direction Coulomb
    friction takes) and f_meas = N alpha_0 + f_fr."""
    x = _rod_inputs(rng)
    x["q_dot"] = 0.3 * rng.standard_normal(7)
    c = module["contact"](q=x["q"], q_dot=x["q_dot"], v_e=x["v_e"])
    F, speeds = _slip_wrenches(task, x["q"], c["theta"])
    assert np.all(speeds > 10 * task.contact.slip_speed), speeds
    f_fr = F @ rng.uniform(1.0, 3.0, 2)
    alpha_0 = rng.uniform(5.0, 10.0, 2)
    x["f_meas"] = c["N"] @ alpha_0 + f_fr
    return x, c["N"], F, f_fr, alpha_0


@pytest.mark.parametrize("table, field", [
    ({"normals": [[0, 0, 1, 0, 0, 0]], "friction_metric": "slip"}, "friction_metric"),
    ({"vertices": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "friction_metric": "all"},
     "friction_metric"),
    ({"vertices": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "friction_metric": "slip",
      "slip_speed": 0.0}, "slip_speed"),
    ({"vertices": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "slip_speed": 1e-3},
     "slip_speed"),
])
def test_friction_metric_keys_are_checked(table, field):
    """[contact] friction_metric: "none" or "slip", vertices only; slip_speed > 0 and only
    with "slip": a ContactError naming the field."""
    with pytest.raises(ContactError, match=f"contact.{field}"):
        parse_contact(table, "tool")


def test_slip_metric_against_numpy(panda_rod):
    """The metric of (R3c) on the rod (8 seeded sliding states): X = [N F] has full column
    rank 4 = r + m, W = X X^T + (1 - X X^+) is SPD with N^T W^-1 F = 0 (numpy, to 1e-12), and
    the generated alpha_meas at Lambda_0o = 0 is that filter's: alpha_0 exactly (1e-9
    relative) from f_meas = N alpha_0 + F phi, and f_t = k_t F phi; Lambda_0o = 1 (W = 1,
    the default) reads (N^T N)^-1 N^T F phi more. At rest (q_dot = 0) the metric is W = 1's."""
    task, module = panda_rod
    rng = np.random.default_rng(6)
    fn = module["tick_000_real"]
    for _ in range(8):
        x, N, F, f_fr, alpha_0 = _sliding_state(task, module, rng)
        X = np.column_stack([N, F])
        assert np.linalg.matrix_rank(X) == 4
        W = X @ X.T + np.eye(6) - X @ np.linalg.pinv(X)
        assert np.all(np.linalg.eigvalsh(W) > 0)
        assert np.abs(N.T @ np.linalg.solve(W, F)).max() < 1e-12
        out = fn(**x)
        assert rel_err(out["alpha_meas"], alpha_0) < 1e-9
        assert rel_err(out["alpha_meas"], np.linalg.solve(
            N.T @ np.linalg.solve(W, N), N.T @ np.linalg.solve(W, x["f_meas"]))) < 1e-9
        assert rel_err(out["f_t"], f_fr) < 1e-9
        unit = fn(**{**x, "Lambda_0o": np.eye(6)})
        leak = np.linalg.solve(N.T @ N, N.T @ f_fr)
        assert rel_err(unit["alpha_meas"], alpha_0 + leak) < 1e-9
    rest = {**x, "q_dot": np.zeros(7)}
    assert rel_err(fn(**rest)["alpha_meas"], fn(**{**rest, "Lambda_0o": np.eye(6)})[
        "alpha_meas"]) < 1e-12


def test_slip_metric_refuses_axial_slip(panda_rod):
    """The rod sliding along its own axis u (theta = [0.01 u; 0], u = a_1 - a_2): both ends'
    friction planes span(N_i, F_i) hold the axial force, [N F] has rank 3 < 4 (derive/proofs
    (R3d)) and the tick returns SINGULAR (the axial friction cannot be told from a normal
    force); 10 degrees off the axis it is accepted."""
    task, module = panda_rod
    x = _rod_inputs(np.random.default_rng(7))
    model = task.robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, x["q"])
    pin.framesForwardKinematics(model, data, x["q"])
    R_o = data.oMf[task.robot.frame_id].rotation
    J = pin.getFrameJacobian(model, data, task.robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    u = R_o @ (task.contact.positions[0] - task.contact.positions[1])
    u /= np.linalg.norm(u)
    side = np.cross(u, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    for angle, singular in ((0.0, True), (np.radians(10.0), False)):
        d = np.cos(angle) * u + np.sin(angle) * side
        x["q_dot"] = np.linalg.pinv(J) @ np.concatenate([0.01 * d, np.zeros(3)])
        if singular:
            with pytest.raises(StatusError, match="SINGULAR"):
                module["tick_000_real"](**x)
        else:
            module["tick_000_real"](**x)


def test_friction_at_the_rods_vertices_on_pinocchio(panda_rod):
    """The frictional plant M q_ddot + h = tau - J^T (N alpha + f_fr), N^T (J q_ddot + J_dot
    q_dot - T_dot_beta) = 0 with Coulomb friction f_fr = F phi at the rod's two ends along
    their slip (Pinocchio numerics, 8 seeded states), under tick_000_real's tau, k_t = 1. With
    the slip metric (Lambda_0o = 0): N alpha = f_c_cmd - f_c_ff (R3a with f_t = f_fr) and
    thetadot' = thetadot'_comm - Lambda_0^-1 Omega_f_bar(Lambda_0) f_fr (R3b), to 1e-8
    relative. With W = 1 (Lambda_0o = 1, the default filter) the force error is the predicted
    leak -N (N^T N)^-1 N^T f_fr, to 1e-8 relative (more than 0.1 N per N of friction)."""
    task, module = panda_rod
    rng = np.random.default_rng(8)
    r = 2
    worst_leak = 0.0
    for _ in range(8):
        x, N, _, f_fr, _ = _sliding_state(task, module, rng)
        M, h, J, Jdqd = _pinocchio(task, x["q"], x["q_dot"])
        Lam_inv = J @ np.linalg.solve(M, J.T)
        errors = {}
        for name, L0o in (("slip", np.zeros((6, 6))), ("W = 1", np.eye(6))):
            out = module["tick_000_real"](**{**x, "Lambda_0o": L0o})
            KKT = np.block([[M, J.T @ N], [N.T @ J, np.zeros((r, r))]])
            rhs = np.concatenate([out["tau_unsaturated"] - h - J.T @ f_fr,
                                  N.T @ (out["T_dot_beta"] - Jdqd)])
            sol = np.linalg.solve(KKT, rhs)
            theta_dot_prime = J @ sol[:7] + Jdqd - out["T_dot_beta"]
            Ofb = np.eye(6) - _omega_f(N, Lam_inv)
            motion = out["theta_dot_prime_cmd"] - Lam_inv @ Ofb @ f_fr
            assert rel_err(theta_dot_prime, motion) < 1e-8, name
            errors[name] = N @ sol[7:] - (out["f_c_cmd"] - out["f_c_ff"])
        assert np.linalg.norm(errors["slip"]) < 1e-8 * np.linalg.norm(x["f_meas"])
        leak = -N @ np.linalg.solve(N.T @ N, N.T @ f_fr)
        assert rel_err(errors["W = 1"], leak) < 1e-8
        worst_leak = max(worst_leak, np.linalg.norm(leak[:3]) / np.linalg.norm(f_fr[:3]))
        assert np.linalg.norm(leak) > 0.1 * np.linalg.norm(f_fr[:3])
    print(f"W = 1 leak: up to {worst_leak:.2f} N per N of friction")


def test_rod_with_friction_on_mujoco(panda_rod):
    """runtime/scenarios/mujoco_rod.py, short horizons: at mu = 0 the slip metric's tick holds
    the true normal forces at both ends (MuJoCo's contact forces) within 0.05 N (20 ms means,
    mean over 0.5-1.0 s; measured 0.007 N, the W = 1 tick's 0.006 N), as the W = 1 tick; at
    mu = 0.3 it runs 1 s of the slide without a refusal (near-axial slips are accepted) and its
    true force error is reported next to the W = 1 tick's (docs/real-contact.md, R3: MuJoCo's
    friction is not along the slip, the metric reads no better there)."""
    pytest.importorskip("mujoco")
    from hybridgen.runtime.scenarios import mujoco_rod

    task, module = panda_rod
    f = {c: mujoco_rod.rod_real(module, task, c, 0.0, False, 1.0).figures
         for c in ("generated_slip", "generated_unit")}
    for c in f:
        assert f[c]["true_force_error_mean"] < 0.05, (c, f[c])
    slid = mujoco_rod.rod_real(module, task, "generated_slip", 0.3, False, 1.5).figures
    assert slid["time"] == pytest.approx(1.5) and slid["refusals"] == 0, slid
    assert np.isfinite(slid["true_force_error_mean"]), slid
    with pytest.raises(ValueError, match="controller"):
        mujoco_rod.rod_real(module, task, "real")
