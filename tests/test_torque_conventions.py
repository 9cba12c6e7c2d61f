"""The conventions of torque-controlled arms (docs/integration.md): torques without gravity
(``[robot] gravity_in_torque = false``, libfranka's), the payload quantities generated from
``[robot.payload]``, and the libfranka-shaped C++ callback closed against the Pinocchio plant.

panda_rod_franka is panda_rod (same robot, rod and contacts) with gravity_in_torque = false, so
its torques plus g(q) must be panda_rod's, saturation included.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.models import Payload
from hybridgen.derive.ports import Signature
from hybridgen.derive.robot import PORT_TAU, effort_limits, joint_damping, payload_inertia
from hybridgen.derive.schemes import check_task
from hybridgen.derive.task import TaskError, load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL

from reference import random_configuration

ROOT = Path(__file__).resolve().parents[1]
CODE = {s.label: s.code for s in STATUS_BY_LABEL.values()}
EXAMPLE = ROOT / "examples" / "libfranka_callback"


@pytest.fixture(scope="module")
def franka():
    task = load_task(ROOT / "tasks" / "panda_rod_franka.toml")
    return task, load(ROOT / "generated" / "panda_rod_franka")


@pytest.fixture(scope="module")
def default():
    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    return task, load(ROOT / "generated" / "panda_rod")


def _control_inputs(module, rng, q, scale):
    """decoupled_control's inputs at q: N, T from the task's contact, random commands (their
    size ``scale`` decides whether the torque saturates)."""
    v = rng.uniform(-1.0, 1.0, 7)
    c = module["contact"](q=q, q_dot=v, v_e=np.zeros(6))
    return {"q": q, "q_dot": v, "N": c["N"], "T": c["T"], "T_dot_beta": c["T_dot_beta"],
            "Phi_e": np.zeros((6, 6)), "b_e": np.zeros(6), "A": np.eye(6), "B": np.eye(6),
            "theta_dot_prime_u": scale * rng.standard_normal(6),
            "f_c_u": 10.0 * scale * rng.standard_normal(6), "tau_0": -5.0 * v}


# --- torques without gravity ----------------------------------------------------------------


def test_tau_plus_g_equals_the_default_tasks_tau(franka, default):
    """200 seeded states, half of them saturating: tau + g(q) of the no-gravity task equals the
    default task's tau (1e-12 relative), the same for tau_unsaturated, with the same status;
    g equals Pinocchio's computeGeneralizedGravity and dynamics' g; tau_safe = -D q_dot
    clipped to -L - g .. L - g (tau_safe + g within the limits: the robot adds g)."""
    task, module = franka
    base_task, base = default
    model = task.robot.model
    data = model.createData()
    D = np.array(joint_damping(task))
    assert joint_damping(base_task) == tuple(D)
    rng = np.random.default_rng(15)
    saturated = 0
    for k in range(200):
        q = random_configuration(task.robot, rng)
        values = _control_inputs(module, rng, q, 1.0 if k % 2 else 200.0)
        out = module["decoupled_control"](**values)
        status = module["decoupled_control"].last_status
        ref = base["decoupled_control"](**values)
        assert status == base["decoupled_control"].last_status
        saturated += status == CODE["SATURATED"]
        g = pin.computeGeneralizedGravity(model, data, q)
        scale = np.abs(ref["tau_unsaturated"]).max()
        assert np.abs(out["g"] - g).max() <= 1e-12 * np.abs(g).max()
        assert np.abs(out["tau"] + out["g"] - ref["tau"]).max() <= 1e-12 * scale
        assert np.abs(out["tau_unsaturated"] + out["g"] - ref["tau_unsaturated"]).max() \
            <= 1e-12 * scale
        L = np.array(effort_limits(task))
        assert np.abs(out["tau_safe"] - np.clip(-D * values["q_dot"], -L - out["g"],
                                                L - out["g"])).max() <= 1e-15
        dyn = module["dynamics"](q=q, q_dot=values["q_dot"])
        assert np.abs(dyn["g"] - out["g"]).max() <= 1e-12 * np.abs(g).max()
    assert 50 <= saturated <= 100  # the large commands saturate, the small ones do not


def test_saturation_bounds_the_total_torque(franka):
    """libfranka limits the total torque: a saturated tau is clip(tau_unsaturated + g, -L, L)
    - g, so |tau + g| <= L, and tau itself may exceed L by |g| (joint 2 holds the arm)."""
    task, module = franka
    L = np.array(effort_limits(task))
    rng = np.random.default_rng(7)
    q = random_configuration(task.robot, rng)
    out = module["decoupled_control"](**_control_inputs(module, rng, q, 500.0))
    assert module["decoupled_control"].last_status == CODE["SATURATED"]
    total = out["tau"] + out["g"]
    expected = np.clip(out["tau_unsaturated"] + out["g"], -L, L)
    assert np.abs(total - expected).max() <= 1e-12 * L.max()
    assert (np.abs(total) <= L * (1 + 1e-15)).all() and np.isclose(np.abs(total), L).any()
    # clipping the command itself to +-L (the rule without gravity) would differ
    assert np.abs(out["tau"] - np.clip(out["tau_unsaturated"], -L, L)).max() > 1.0


def test_safe_torque_plus_g_is_within_the_limits(franka):
    """The robot adds g(q) to tau_safe too: on 200 seeded states with q_dot up to 1e3 (damping
    far beyond the limits, of the sign of g on half of them) |tau_safe + g| <= L, on accepted
    calls (tau_safe beside tau) and on refusals (a non-finite theta_dot_prime_u: tau_safe
    alone, g zeroed, compared with the accepted call's g), and tau_safe = -D q_dot wherever that
    total is within L. Clipped to +-L alone (the rule with gravity, before 2026-12-15) the total
    passed L on joint 2 already at |q_dot| <= 1 rad/s (D = 59.2 N m s/rad) and reached 1.69 L
    at the Panda's velocity limits."""
    task, module = franka
    fn = module["decoupled_control"]
    L = np.array(effort_limits(task))
    D = np.array(joint_damping(task))
    rng = np.random.default_rng(21)
    beyond = 0
    for k in range(200):
        q = random_configuration(task.robot, rng)
        values = _control_inputs(module, rng, q, 1.0)
        g = fn(**values)["g"]
        sign = np.sign(g) if k % 2 else -np.sign(g)
        values["q_dot"] = -sign * rng.uniform(0.0, 1e3, 7)  # -D q_dot along +-g
        out = fn(**values)
        with pytest.raises(InputError) as refused:
            fn(**{**values, "theta_dot_prime_u": np.full(6, np.nan)})
        assert fn.last_status == CODE["NONFINITE_INPUT"]
        for safe in (out["tau_safe"], refused.value.kept["tau_safe"]):
            assert (np.abs(safe + g) <= L * (1 + 1e-15)).all(), (safe + g) / L
            inside = np.abs(-D * values["q_dot"] + g) <= L
            assert np.array_equal(safe[inside], -D[inside] * values["q_dot"][inside])
            beyond += int((~inside).any())
    assert beyond >= 200  # the clip was reached on most states


def test_manifest_and_header_say_which_convention(franka, default):
    """The no-gravity task's tau port says WITHOUT gravity, names the offset g and bounds
    tau + g; the default task's does not."""
    _, module = franka
    _, base = default
    ports = {p["name"]: p for p in module["decoupled_control"].spec["outputs"]}
    assert "WITHOUT gravity" in ports["tau"]["description"]
    assert ports["tau"]["limit_offset"] == "g" and ports["tau_safe"]["equation"].startswith(
        "τ_safe = − D q̇")
    assert ports["g"]["symbol"] == "g(q)"
    base_tau = base["decoupled_control"].spec["outputs"][0]
    assert "limit_offset" not in base_tau and "WITHOUT" not in base_tau["description"]
    assert "g" not in {p["name"] for p in base["decoupled_control"].spec["outputs"]}
    header = (module.folder / "panda_rod_franka.h").read_text()
    assert "effort limits on tau + g (the total torque): 87.0, 87.0" in header
    assert "WITHOUT gravity (gravity_in_torque = false)" in header
    assert "This task has [robot] gravity_in_torque = false" in header
    assert "This task has" not in (base.folder / "panda_rod.h").read_text()
    source = (module.folder / "panda_rod_franka.c").read_text()
    assert "if (v < -limit[k] - out->g[k]) v = -limit[k] - out->g[k];" in source


@pytest.mark.parametrize(("line", "message"), [
    ("gravity_in_torque = 0", "'robot.gravity_in_torque' must be a bool"),
    ('gravity_in_torque = "false"', "'robot.gravity_in_torque' must be a bool"),
])
def test_gravity_in_torque_must_be_a_bool(tmp_path, line, message):
    text = (ROOT / "tasks" / "panda_rod.toml").read_text()
    path = tmp_path / "t.toml"
    path.write_text(text.replace('frame = "panda_hand_tcp"\n',
                                 f'frame = "panda_hand_tcp"\n{line}\n', 1))
    with pytest.raises(TaskError, match=message):
        load_task(path)
    assert load_task(ROOT / "tasks" / "panda_rod.toml").gravity_in_torque is True


# --- payload quantities -------------------------------------------------------------------


def test_payload_matches_pinocchio(franka):
    """payload(q) on 100 seeded states: Lambda_0o equals Pinocchio's inertia of the rod
    expressed at the TCP in world axes (Inertia.se3Action(SE3(R, 0))), w_gravity equals that
    inertia times the gravity acceleration (Inertia * Motion(g, 0)), 1e-12 relative."""
    task, module = franka
    model = task.robot.model
    data = model.createData()
    payload = task.robot.payload
    assert payload is not None
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = random_configuration(task.robot, rng)
        out = module["payload"](q=q)
        pin.framesForwardKinematics(model, data, q)
        inertia = payload.spatial_inertia().se3Action(
            pin.SE3(data.oMf[task.robot.frame_id].rotation, np.zeros(3)))
        L = inertia.matrix()
        w = (inertia * pin.Motion(model.gravity.linear, np.zeros(3))).vector
        assert np.abs(out["Lambda_0o"] - L).max() <= 1e-12 * np.abs(L).max()
        assert np.abs(out["w_gravity"] - w).max() <= 1e-12 * np.abs(w).max()


def test_payload_inertia_off_centre_against_pinocchio():
    """payload_inertia for 50 seeded bodies with an off-centre com and a full inertia, at random
    rotations: the coupling blocks -m [c]x, m [c]x and the parallel-axis term, 1e-12."""
    rng = np.random.default_rng(11)
    R_sym = cs.SX.sym("R", 3, 3)
    for _ in range(50):
        A = rng.standard_normal((3, 3))
        I_c = 0.01 * (A @ A.T + np.trace(A @ A.T) * np.eye(3))  # physical: triangle holds
        body = Payload(float(rng.uniform(0.1, 2.0)), tuple(rng.uniform(-0.2, 0.2, 3)),
                       tuple(map(tuple, I_c)))
        fn = cs.Function("L", [R_sym], [payload_inertia(body, R_sym)])
        R = pin.exp3(rng.standard_normal(3))
        expected = body.spatial_inertia().se3Action(pin.SE3(R, np.zeros(3))).matrix()
        assert np.abs(np.array(fn(R)) - expected).max() <= 1e-12 * np.abs(expected).max()


def test_payload_needs_a_payload_table(tmp_path):
    text = (ROOT / "tasks" / "panda_plane.toml").read_text()
    path = tmp_path / "t.toml"
    assert 'functions = ["dynamics"' in text
    path.write_text(text.replace('functions = ["dynamics"', 'functions = ["dynamics", "payload"'))
    with pytest.raises(TaskError, match=r"'payload' needs a \[robot.payload\] table"):
        check_task(load_task(path))


# --- the libfranka-shaped C++ callback --------------------------------------------------------


@pytest.mark.skipif(shutil.which("c++") is None or shutil.which("cc") is None,
                    reason="needs a C and a C++ compiler")
def test_libfranka_callback_matches_the_python_runtime(franka, tmp_path, monkeypatch):
    """main.cpp built with c++ -std=c++17 (the generated C as C99, strict warnings), driven
    300 ticks at 1 kHz against the Pinocchio plant (gravity added by the 'robot'): its torques
    equal the Python runtime's to 1e-12, every status is OK, and the contact forces follow
    alpha_d = (10, 8) N within 1 % after 0.1 s, alpha_meas (from O_F_ext_hat_K) within 1e-3 N
    of the plant's (one sample late)."""
    task, module = franka
    gen = ROOT / "generated" / "panda_rod_franka"
    obj = tmp_path / "task.o"
    binary = tmp_path / "libfranka_callback"
    warnings = ["-O2", "-pedantic", "-Wall", "-Wextra", "-Werror"]
    subprocess.run(["cc", "-std=c99", *warnings, f"-I{gen}", "-c",
                    str(gen / "panda_rod_franka.c"), "-o", str(obj)], check=True)
    subprocess.run(["c++", "-std=c++17", *warnings, f"-I{EXAMPLE}", f"-I{gen}",
                    str(EXAMPLE / "main.cpp"), str(obj), "-o", str(binary), "-lm"], check=True)
    spec = importlib.util.spec_from_file_location("plant_loop", EXAMPLE / "plant_loop.py")
    assert spec is not None and spec.loader is not None
    plant_loop = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "plant_loop", plant_loop)  # its dataclass looks itself up
    spec.loader.exec_module(plant_loop)
    log = plant_loop.run(300, binary=binary, task=task, module=module)
    scale = np.abs(log["tau_py"]).max()
    assert np.abs(log["tau_cpp"] - log["tau_py"]).max() <= 1e-12 * scale
    assert (log["status"] == CODE["OK"]).all()
    alpha_d = plant_loop.ALPHA_D
    assert np.abs(log["alpha"][100:] - alpha_d).max() <= 0.01 * alpha_d.max()
    assert np.abs(log["alpha_meas"][1:] - log["alpha"][:-1]).max() <= 1e-3


def test_a_limit_offset_must_name_an_output_of_its_shape():
    """Signature refuses a limit_offset that names no output, one of another shape, or one on
    a port that is not a saturate output."""

    limited = dataclasses.replace(PORT_TAU, checks=("saturate",), limits=(1.0, 1.0),
                                  limit_offset="g")
    for offset in (None, cs.SX.zeros(3)):
        sig = Signature("probe")
        x = sig.input("x", 2, PORT_TAU)
        sig.output("tau", x, limited)
        if offset is not None:
            sig.output("g", offset, PORT_TAU)
        with pytest.raises(ValueError, match="limit_offset 'g' of 'tau' must be an output"):
            sig.function()
    sig = Signature("probe")
    x = sig.input("x", 2, PORT_TAU)
    sig.output("tau", x, dataclasses.replace(PORT_TAU, limit_offset="g"))
    sig.output("g", x, PORT_TAU)
    with pytest.raises(ValueError, match="on a saturate output"):
        sig.function()
    ok = Signature("probe")
    x = ok.input("x", 2, PORT_TAU)
    ok.output("tau", x, limited)
    ok.output("g", 2 * x, PORT_TAU)
    assert ok.function().fn.name_out() == ["tau", "g"]
