"""`hybridgen simulate` (runtime/scenarios/closed_loop.py) for any robot: the Kinova Jaco
(nq = 9, nv = 6, three continuous joints) and the UR5, computed torque and 000's decoupled
control, measured against the error decay the scheme predicts; and 000's rod on the Jaco."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.__main__ import main
from hybridgen.derive.codegen import generate
from hybridgen.derive.task import load_task
from hybridgen.runtime import StatusError, load
from hybridgen.runtime.scenarios.closed_loop import (
    K_P,
    K_V,
    NotSimulable,
    StatusTally,
    simulate_task,
    unknown_env_loop,
)
from hybridgen.runtime.scenarios.common import reference_configuration, start_configuration
from hybridgen.runtime.scenarios.contact import rod_scenario

from conftest import record_error

ROOT = Path(__file__).resolve().parents[1]
DT, DURATION = 1e-3, 0.6


def test_jaco_task_has_continuous_joints():
    robot = load_task(ROOT / "tasks" / "jaco_plane.toml").robot
    assert (robot.nq, robot.nv) == (9, 6)
    continuous = [robot.model.names[j] for j in range(1, robot.model.njoints)
                  if robot.model.joints[j].nq == 2]
    assert continuous == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]


def _gravity_stiffness(name: str, operational: bool) -> tuple[float, int]:
    """||M^-1 dg/dq|| (s^-2) at the start configuration, in joint space or mapped to the
    operational frame (J M^-1 dg/dq J^+), and the error's dimension."""
    robot = load_task(ROOT / "tasks" / f"{name}.toml").robot
    model, data = robot.model, robot.model.createData()
    q = reference_configuration(model, robot.frame_id)
    M = pin.crba(model, data, q)
    K = np.linalg.solve(np.triu(M) + np.triu(M, 1).T,
                        pin.computeGeneralizedGravityDerivatives(model, data, q))
    if not operational:
        return float(np.linalg.norm(K, 2)), model.nv
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    return float(np.linalg.norm(J @ K @ np.linalg.pinv(J), 2)), 6


@pytest.mark.parametrize("name, function", [("jaco_plane", "inverse_dynamics"),
                                            ("jaco_plane", "decoupled_control"),
                                            ("ur5", "inverse_dynamics"),
                                            ("ur5_edge", "decoupled_control")])
def test_simulate_matches_the_predicted_decay(name, function, tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", str(ROOT / "tasks" / f"{name}.toml"), "--out", str(out),
                 "--duration", str(DURATION), "--dt", str(DT),
                 "--generated", str(ROOT / "generated")]) == 0
    assert f"{name} {function}" in capsys.readouterr().out
    assert (out / f"{name}_{function}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / f"{name}_{function}.json").read_text())
    (gap,) = summary["gap"].values()
    # Predicted: e = e0 (1 + w t) e^{-w t}, w = 10 rad/s (k_p = 100, k_v = 20, from rest). The
    # torque is held over dt, which perturbs e'' + k_v e' + k_p e = 0 by two forcings of mean
    # lag dt/2: (dt/2)(k_v e'' + k_p e') (the PD's change over the sample) and
    # (dt/2) M^-1 dg/dq e' (gravity's change; K its norm, in the frame's coordinates for 000).
    # Through the impulse response t e^{-w t} they give |e - e_pred| / |e0| <=
    # (dt/2) (0.38 w + 0.224 sqrt(n) K / w) (max_x |x^2 - x^3/6| e^{-x} = 0.38,
    # max_x x^3 e^{-x} / 6 = 0.224, sqrt(n) from max-norm to 2-norm); velocity products are
    # O(e0) = 5 % of it and O((w dt)^2) terms 1e-4: covered by the factor 1.2.
    w = np.sqrt(K_P)
    assert K_V == 2 * w
    K, n = _gravity_stiffness(name, function == "decoupled_control")
    bound = 1.2 * DT / 2 * (0.38 * w + 0.224 * np.sqrt(n) * K / w)
    record_error(name, f"simulate {function}: decay gap / bound", gap / bound, int(DURATION / DT))
    assert gap < bound
    checkpoint = summary["decay"][next(iter(summary["decay"]))][2]  # t = 0.3 s
    assert checkpoint["measured"] == pytest.approx(checkpoint["predicted"], abs=bound)
    for label, residual in summary["identities"].items():  # (24), (25) at every sample
        assert residual <= 1e-9, label


@pytest.mark.parametrize("name, function", [("ur5_crank", "force_control"),
                                            ("ur5_crank", "motion_control"),
                                            ("ur5_spring_plate", "motion_control"),
                                            ("panda_rigid_plane", "force_control")])
def test_simulate_closes_paper_003s_laws(name, function, tmp_path, capsys):
    """`hybridgen simulate` on an [environment] task: the robot placed at the domain's centre
    plus 0.01 per controlled coordinate, the laws of 003 at 1 kHz with a one-tick-late wrench;
    the position errors within 5 % of e0 of the exact ZOH response of e'' + K_V e' + K_P e = 0
    (the issue's criterion; what is left is the environment's own motion under the held
    torque within each tick), and (21)/(23) and s_ddot_K = a_K,ref on the plant to 1e-9."""
    out = tmp_path / "sim"
    assert main(["simulate", str(ROOT / "tasks" / f"{name}.toml"), "--out", str(out),
                 "--duration", "0.4", "--dt", str(DT), "--generated",
                 str(ROOT / "generated")]) == 0
    assert f"{name} {function}" in capsys.readouterr().out
    summary = json.loads((out / f"{name}_{function}.json").read_text())
    for label, gap in summary["gap"].items():
        record_error(name, f"simulate {function}: {label[:3]} gap", gap, 400)
        assert gap < 0.05, label
    for label, residual in summary["identities"].items():
        assert residual <= 1e-9, label


def test_simulate_refuses_a_task_without_a_scheme(tmp_path, capsys):
    path = tmp_path / "arm.toml"
    path.write_text('name = "arm"\ndescription = "x"\n[robot]\nexample_robot_data = "ur5"\n'
                    'frame = "tool0"\n[codegen]\nfunctions = ["dynamics"]\n')
    assert main(["simulate", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    for function in ("inverse_dynamics", "decoupled_control", "unknown_env_control",
                     "cole_control", "hand_control"):
        assert function in err


def test_rod_scenario_runs_on_the_jaco(tmp_path):
    """000's Fig. 1 rod (the panda_rod task's payload and contact geometry) held by the Jaco,
    from its reference configuration: decoupled at every sample, contacts kept."""
    rod = (ROOT / "tasks" / "panda_rod.toml").read_text()
    rod_tables = rod[rod.index("[robot.payload]"):]
    path = tmp_path / "jaco_rod.toml"
    path.write_text('name = "jaco_rod"\ndescription = "the rod of 000 Fig. 1 on the Jaco"\n'
                    '[robot]\nexample_robot_data = "kinova_description/robots/kinova.urdf"\n'
                    'frame = "j2s6s200_end_effector"\n' + rod_tables.replace(
                        rod_tables[rod_tables.index("\nfunctions") + 1:],
                        'functions = ["dynamics", "contact", "contact_dynamics", '
                        '"decoupled_control", "force_loop"]\n'))
    task = load_task(path)
    assert task.robot.nq == 9 and task.contact.kind == "vertices"
    module = load(generate(task, tmp_path / task.name))
    log = rod_scenario(module, task, duration=0.5)
    record_error("jaco_rod", "closed loop (24) residual", float(log["motion_residual"].max()),
                 len(log["t"]))
    assert log["motion_residual"].max() <= 1e-9
    assert log["force_residual"].max() <= 1e-9
    assert log["gap"].max() < 1e-9  # m
    assert np.abs(log["power_projected"]).max() < 1e-6  # Figs. 6-7: round-off while held


def test_simulate_pushes_an_edge_on_the_unknown_plate(tmp_path, capsys):
    """004 on two vertices (ur5_edge's edge, r = 2, its task with unknown_env_control):
    push_scenario sent u_f of one entry whatever r (InputError: 'u_f' must have shape (2,)
    on the TALOS arm and the UR10 with an edge); now one per vertex, and (14), (15) hold on
    the plant at every sample (2.3e-10 and 2.8e-14 on the UR10), through tick_004 on r = 2."""
    text = (ROOT / "tasks" / "ur5_edge.toml").read_text().replace('name = "ur5_edge"',
                                                                    'name = "ur5_edge_push"')
    text = text[:text.index("functions")] + (
        'functions = ["dynamics", "contact", "unknown_env_control", "tick_004"]\n')
    path, gen, out = tmp_path / "ur5_edge_push.toml", tmp_path / "gen", tmp_path / "sim"
    path.write_text(text)
    assert main(["codegen", str(path), "--out", str(gen)]) == 0
    assert main(["simulate", str(path), "--out", str(out), "--duration", str(DURATION),
                 "--generated", str(gen)]) == 0
    assert "ur5_edge_push unknown_env_control" in capsys.readouterr().out
    summary = json.loads((out / "ur5_edge_push_unknown_env_control.json").read_text())
    for label, residual in summary["identities"].items():
        record_error("ur5_edge_push", f"simulate push (r = 2) {label[:4]}", residual,
                     int(DURATION / DT))
        assert residual <= 1e-9, label
    assert not any("returned" in note for note in summary["notes"])  # status 0 throughout


def test_push_without_its_fused_tick_is_not_simulable():
    """A 004 task whose functions lack tick_004 (generated/ur5_edge: contact and
    decoupled_control) gets NotSimulable naming the function, not a KeyError mid-loop."""
    task = load_task(ROOT / "tasks" / "ur5_edge.toml")
    with pytest.raises(NotSimulable, match="tick_004"):
        unknown_env_loop(task, load(ROOT / "generated" / "ur5_edge"), DT, DURATION)


def test_simulate_notes_the_statuses_other_than_ok():
    """StatusTally (the module every simulate loop calls through): a saturated torque is not
    the law's, so the summary says how often each function was degraded (the TALOS arm's
    1 s loop saturated on 585 of 1000 ticks while (24) missed by 2.0, with nothing saying so)."""
    module = load(ROOT / "generated" / "ur5_edge")
    tally = StatusTally(module)
    fn = tally["decoupled_control"]
    assert fn.inputs is module["decoupled_control"].inputs  # attributes are the function's
    T = np.linalg.svd(np.eye(6)[:, :2].T)[2][2:].T
    values = {"q": np.array([0.3, -1.0, 1.2, 0.4, 0.5, 0.7]), "q_dot": np.zeros(6),
              "N": np.eye(6)[:, :2], "T": T, "T_dot_beta": np.zeros(6),
              "Phi_e": np.zeros((6, 6)), "b_e": np.zeros(6), "A": np.eye(6), "B": np.eye(6),
              "theta_dot_prime_u": np.zeros(6), "f_c_u": np.zeros(6), "tau_0": np.zeros(6)}
    fn(**values)
    assert tally.notes() == []
    fn(**{**values, "f_c_u": np.full(6, 1e4)})  # 10 kN: beyond every effort limit
    assert tally.notes() == ["decoupled_control returned SATURATED (+3) 1 of 2 calls: the "
                             "prediction and the identities hold for status 0 (a saturated "
                             "tau is not the law's)"]


def test_simulate_starts_at_the_tasks_q_reference():
    """A task's robot.q_reference is where its surface holds (docs/tasks.md) and the start of
    its scenarios: surface_loop searched a regular configuration instead, whose surface point
    on jaco_sphere's sphere (u = [-2.19, 1.11, 2.80], domain +-0.5) Newton did not reach
    (NotSimulable). From q_reference e_r decays as predicted (gap 3.8e-3 of e0 over 1 s) and
    Theorem 3's identities hold on the plant, continuous joints and all."""
    from hybridgen.runtime.scenarios import closed_loop

    task = load_task(ROOT / "tasks" / "jaco_sphere.toml")
    assert np.array_equal(start_configuration(task), task.q_reference)
    summary = closed_loop.surface_loop(task, load(ROOT / "generated" / "jaco_sphere"), DT,
                                       DURATION)
    assert summary.gap["e_r = u_d - u"] < 0.01
    for label, residual in summary.identities.items():
        assert float(np.max(residual)) < 1e-9, label


@pytest.mark.parametrize("name", ["ur5_parallel", "panda_parallel"])
def test_simulate_regulates_paper_002s_pid_to_the_equilibrium(name, tmp_path, capsys):
    """`hybridgen simulate` on a 002 task (it had no loop: NotSimulable): one parallel_pid
    call a sample on a compliant plane (1e4 N/m, f_d = 10 N, x_d 2 cm along and 2 cm behind
    it). epsilon = x_e - x, x_e the equilibrium (44), follows exp(F t) z(0) of the
    linearisation (57) there within 3 % of epsilon(0) (measured 4.7e-3 UR5, 1.1e-2 Panda: the
    offset's second order, the hold and the Panda's null-space motion), |epsilon| at 0.5 s
    below 3 % of epsilon(0) (1.7e-2 UR5, 1.4e-2 Panda), and the force error |Delta f_n| from
    10 N to < 1 N at 1 s (0.84, 0.83: the slow mode of (57) at -2.40 1/s), with every call
    status 0."""
    out = tmp_path / "sim"
    assert main(["simulate", str(ROOT / "tasks" / f"{name}.toml"), "--out", str(out),
                 "--duration", "1.0", "--dt", str(DT),
                 "--generated", str(ROOT / "generated")]) == 0
    assert f"{name} parallel_pid" in capsys.readouterr().out
    summary = json.loads((out / f"{name}_parallel_pid.json").read_text())
    (gap,) = summary["gap"].values()
    record_error(name, "simulate parallel_pid: gap to (57)", gap, 1000)
    assert gap < 0.03
    (decay,) = summary["decay"].values()
    assert decay[-1]["t"] == pytest.approx(0.5) and decay[-1]["measured"] < 0.03
    note = summary["notes"][0]
    delta_f = float(note.split("|Delta f_n| ")[1].split(" N")[0])
    assert delta_f < 1.0, note
    assert "0 refused ticks" in note
    assert not any("returned" in n for n in summary["notes"])  # status 0 throughout


def test_simulate_closes_004s_wrist_tick(tmp_path, capsys):
    """`hybridgen simulate tasks/panda_wrist_push.toml` (it had no loop for wrist_tick): the
    push of Fig. 3(b) through the compliant wrist, one wrist_tick call a sample. (14), (15)
    hold on the plant with the realised f^r to 1e-11 (measured 7.2e-14, 9.5e-16) and the
    inner loop tracks the law's f^r_cmd within 0.02 N, N m after 0.6 s (4.0e-3), the
    controlled force f2 + Phi22^-1 a2 within 1e-3 N of u_f (6.1e-5) and the motion channel
    within 1e-3 (1.8e-4)."""
    out = tmp_path / "sim"
    assert main(["simulate", str(ROOT / "tasks" / "panda_wrist_push.toml"), "--out", str(out),
                 "--duration", "1.0", "--dt", str(DT),
                 "--generated", str(ROOT / "generated")]) == 0
    assert "panda_wrist_push wrist_control" in capsys.readouterr().out
    summary = json.loads((out / "panda_wrist_push_wrist_control.json").read_text())
    assert len(summary["identities"]) == 2
    for label, residual in summary["identities"].items():
        record_error("panda_wrist_push", f"simulate wrist {label[:4]}", residual, 1000)
        assert residual < 1e-11, label
    note = summary["notes"][0]
    inner, force, channel = (float(note.split(key)[1].split()[0].rstrip(";")) for key in
                             ("|f^r - f^r_cmd| ", "- u_f| ", "|S1^T e| "))
    assert inner < 0.02 and force < 1e-3 and channel < 1e-3, note
    assert not any("returned" in n for n in summary["notes"])


def test_wrist_push_without_its_fused_tick_is_not_simulable(tmp_path):
    """A [robot.wrist] task generating wrist_control but not wrist_tick: NotSimulable naming
    the function (as the rigid push without tick_004)."""
    from hybridgen.runtime.scenarios.closed_loop import wrist_loop

    text = (ROOT / "tasks" / "panda_wrist_push.toml").read_text().replace(
        '"wrist_control", "wrist_tick"]', '"wrist_control"]')
    path = tmp_path / "panda_wrist_push.toml"
    path.write_text(text)
    with pytest.raises(NotSimulable, match="wrist_tick"):
        wrist_loop(load_task(path), {}, DT, DURATION)  # type: ignore[arg-type]


class _RefusingAt:
    """generated/double_pendulum whose inverse_dynamics returns SINGULAR (-5) from its third
    call on (a plant that walked into a configuration the generated code refuses)."""

    def __init__(self, module, refuse_from: int = 3):
        self.module, self.calls, self.refuse_from = module, 0, refuse_from

    def __contains__(self, name: object) -> bool:
        return name in self.module

    def __getitem__(self, name: str):
        fn, outer = self.module[name], self

        class Refusing:
            last_status = 0

            def __call__(self, **inputs):
                outer.calls += 1
                if outer.calls >= outer.refuse_from:
                    self.last_status = -5
                    raise StatusError(f"double_pendulum.{name}: status -5 (SINGULAR)", -5)
                self.last_status = 0
                return fn(**inputs)

            def __getattr__(self, attribute):
                return getattr(fn, attribute)

        return Refusing()


def test_simulate_names_a_refusal_mid_loop(tmp_path, capsys):
    """A generated call refused inside the loop is NotSimulable naming the function, its status
    and the call (hybridgen simulate printed a 25-line StatusError traceback on a hold-out arm
    whose tick_000_pd went SINGULAR after 157 ticks; `simulate` exits 2 on NotSimulable)."""
    task = load_task(ROOT / "tasks" / "double_pendulum.toml")
    module = _RefusingAt(load(ROOT / "generated" / "double_pendulum"))
    with pytest.raises(NotSimulable, match=r"the inverse_dynamics loop stopped at generated "
                       r"call 3: double_pendulum.inverse_dynamics: status -5 \(SINGULAR\); "
                       r"start it elsewhere \(robot.q_reference\)"):
        simulate_task(task, module, tmp_path, DT, DURATION)
