"""Task files: the shipped ones load, and every malformed field is named in the error."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from hybridgen.derive.schemes import DERIVATIONS, check_task
from hybridgen.derive.task import TaskError, load_task

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", sorted((ROOT / "tasks").glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_tasks_load(path):
    task = load_task(path)
    assert task.name == path.stem
    assert "dynamics" in task.functions or task.workcell is not None  # a workcell: its own
    assert [d.name for d in check_task(task)] == list(task.functions)


GOOD_ROBOT = '[robot]\nexample_robot_data = "ur5"\nframe = "tool0"\n'
PAYLOAD = ("[robot.payload]\nmass = 0.4\ncom = [0.0, 0.0, 0.0]\n"
           "inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]\n")


def _assert_task_error(tmp_path, text: str, message: str) -> None:
    """check_task(load_task) of ``text`` written to tmp_path/task.toml raises a TaskError
    whose message holds ``message`` and the file's path."""
    path = tmp_path / "task.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as err:
        check_task(load_task(path))
    assert message in str(err.value)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "x"\n' + GOOD_ROBOT + "extra = 1\n", "unknown field 'robot.extra'"),
        ('name = "x"\ncolour = 1\n' + GOOD_ROBOT, "unknown field 'colour'"),
        (GOOD_ROBOT, "missing field 'name'"),
        ('name = "x"\n', "missing field 'robot'"),
        ('name = "Bad-Name"\n' + GOOD_ROBOT, "field 'name': 'Bad-Name' is not a valid name"),
        ('name = 3\n' + GOOD_ROBOT, "field 'name' must be a str, got int"),
        ('name = "x"\n[robot]\nexample_robot_data = "ur5"\n', "missing field 'robot.frame'"),
        ('name = "x"\n[robot]\nframe = "tool0"\n', "exactly one of 'robot.example_robot_data'"),
        ('name = "x"\n[robot]\nurdf = "a.urdf"\nexample_robot_data = "ur5"\nframe = "t"\n',
         "exactly one of"),
        ('name = "x"\n' + GOOD_ROBOT + 'lock = "elbow_joint"\n',
         "field 'robot.lock' must be a list"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "fly"]\n',
         "unknown function 'fly'"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "dynamics"]\n',
         "list each function once"),
        ('name = "x"\n[robot]\nurdf = "nowhere.urdf"\nframe = "t"\n', "URDF file not found"),
        ('name = "x"\n' + GOOD_ROBOT.replace("tool0", "flange"), "robot: no frame named"),
        ("name = \n", "not valid TOML"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.4", "-1.0"),
         "payload.mass must be positive"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.0, 0.0]\ninertia", "0.0]\ninertia"),
         "field 'robot.payload.com' must be a list of 3 numbers"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.01, 0.01, 0.01", "0.01, 0.01, 0.1"),
         "payload.inertia is not physical"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD + "colour = 1\n",
         "unknown field 'robot.payload.colour'"),
        ('name = "x"\n' + GOOD_ROBOT + "[contact]\nrank = 7\n", "contact.rank"),
        ('name = "x"\n' + GOOD_ROBOT + '[contact]\nnormals = [[1, 0, 0, 0, 0, 0]]\n'
         'frame = "wrist_1_link"\n', "contact.frame"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "force_loop"]\n',
         "'force_loop' needs a [contact] table"),
        ('name = "x"\n' + GOOD_ROBOT + '[contact]\nrank = 2\n[codegen]\n'
         'functions = ["dynamics", "contact"]\n', "N is a run-time input"),
        ('name = "x"\n' + GOOD_ROBOT + "[safety]\nresidual_tolerance = 0.0\n",
         "field 'safety.residual_tolerance' must be > 0 and finite, got 0.0"),
        ('name = "x"\n' + GOOD_ROBOT + "[safety]\nresidual_tolerance = inf\n",
         "field 'safety.residual_tolerance' must be > 0 and finite"),
        ('name = "x"\n' + GOOD_ROBOT + "[safety]\nforce_loop_z_max = 0.0\n",
         "field 'safety.force_loop_z_max' must be > 0 and finite, got 0.0"),
        ('name = "x"\n' + GOOD_ROBOT + "[safety]\nforce_loop_z_max = inf\n",
         "field 'safety.force_loop_z_max' must be > 0 and finite"),
        ('name = "x"\n' + GOOD_ROBOT + '[safety]\nresidual_tolerance = "1e-3"\n',
         "field 'safety.residual_tolerance' must be a number"),
        ('name = "x"\n' + GOOD_ROBOT + "[safety]\nresidual = 1e-3\n",
         "unknown field 'safety.residual'"),
        ('name = "x"\n' + GOOD_ROBOT + "safety = 1\n", "unknown field 'robot.safety'"),
    ],
)
def test_task_errors_name_the_field(tmp_path, text, message):
    """Parse errors come from load_task, function-list errors (names, preconditions) from the
    registry's check_task: either way the message names the file and the field."""
    _assert_task_error(tmp_path, text, message)


SURFACE = ('[surface]\nspace = "position"\nparameters = ["x"]\nphi = ["x", "0", "0"]\n')


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["surface"]\n',
         "field 'codegen.functions': 'surface' needs a [surface] table"),
        ('name = "x"\n' + GOOD_ROBOT + SURFACE + '[codegen]\nfunctions = ["cole_control"]\n',
         "'cole_control' needs a square J: the robot has nv = 6 joints, the surface's space "
         "'position' has m = 3"),
        ('name = "x"\n' + GOOD_ROBOT + SURFACE + '[codegen]\nfunctions = ["grasp"]\n',
         "'grasp' needs a [grasp] table and a [surface] with space = \"pose\""),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = []\n',
         "list each function once, at least one"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", 3]\n',
         "field 'codegen.functions': function names are strings"),
    ],
)
def test_preconditions_name_the_function_and_the_field(tmp_path, text, message):
    _assert_task_error(tmp_path, text, message)


FIVE_DOF = ('[robot]\nexample_robot_data = "so101"\nframe = "gripper_frame_link"\n'
            'lock = ["gripper"]\n')
WRIST = ('[robot.wrist]\nmass = 0.4\ncom = [0.0, 0.0, 0.02]\n'
         'inertia = [4e-4, 4e-4, 2e-4, 0.0, 0.0, 0.0]\n'
         'stiffness = [4e3, 4e3, 4e3, 40.0, 40.0, 40.0]\n'
         'damping = [4.0, 4.0, 4.0, 0.01, 0.01, 0.01]\n')


@pytest.mark.parametrize("fn", ["contact_dynamics", "decoupled_control", "tick_000",
                                "tick_000_real", "tick_000_pd", "tick_000_pd_lambda",
                                "unknown_env_control",
                                "wrist_tick"])
def test_functions_of_lambda_0_need_six_joints(tmp_path, fn):
    """A 5-DoF arm (so101, gripper locked) with a point contact: J M^-1 J^T (6 x 6) has rank 5
    at every q, so every function that factorises it returned STATUS_SINGULAR on every call
    (decoupled_control and tick_000: 200 of 200 random states); refused at configuration time
    instead, naming the function and nv (003's functions already were)."""
    path = tmp_path / "task.toml"
    path.write_text('name = "x"\n' + FIVE_DOF + (WRIST if fn == "wrist_tick" else "")
                    + '[contact]\nvertices = [{ position = [0.0, 0.0, 0.0], '
                    f'normal = [0.0, 0.0, -1.0] }}]\n[codegen]\nfunctions = ["{fn}"]\n')
    with pytest.raises(TaskError) as err:
        check_task(load_task(path))
    assert (f"field 'codegen.functions': '{fn}' needs nv >= 6 joints (J M^-1 J^T, 6 x 6, must "
            "be invertible); the robot has nv = 5") in str(err.value)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(("robot", "frame", "moving", "nv"), [
    ("ur5", "base_link", 0, 6),                 # on the fixed base: J = 0
    ("allegro_right_hand", "link_3.0_tip", 4, 16),  # one finger of a 16-joint hand
])
def test_functions_of_lambda_0_need_six_joints_moving_the_frame(tmp_path, robot, frame, moving,
                                                                 nv):
    """nv >= 6 is not enough: J's rank is at most the degrees of freedom on the frame's own
    chain, so a frame on the fixed base (a hold-out task: tick_000 generated, SINGULAR on every
    call) or on one finger of a hand is refused at configuration time, naming the frame."""
    path = tmp_path / "task.toml"
    path.write_text(f'name = "x"\n[robot]\nexample_robot_data = "{robot}"\nframe = "{frame}"\n'
                    '[contact]\nvertices = [{ position = [0.0, 0.0, 0.0], '
                    'normal = [0.0, 0.0, -1.0] }]\n[codegen]\nfunctions = ["tick_000"]\n')
    with pytest.raises(TaskError) as err:
        check_task(load_task(path))
    assert (f"field 'codegen.functions': 'tick_000' needs 6 degrees of freedom moving the "
            f"operational frame '{frame}' (J M^-1 J^T, 6 x 6, must be invertible); {moving} of "
            f"the robot's nv = {nv} move it") in str(err.value)


PLANE = ('[surface]\nspace = "pose"\nparameters = ["x", "y", "roll", "pitch", "yaw"]\n'
         'phi = ["x", "y", "0", "roll", "pitch", "yaw"]\nnormals = [[0, 0, 1, 0, 0, 0]]\n')


@pytest.mark.parametrize(("robot", "frame", "extra", "fn", "message"), [
    ("allegro_right_hand", "link_1.0", "", "parallel_pid",
     "'parallel_pid' needs 3 degrees of freedom moving the operational frame 'link_1.0' (J_A "
     "of rank 3); 2 of the robot's nv = 16 move it"),
    ("ur5", "forearm_link", PLANE, "cole_control",
     "'cole_control' needs a J of rank m = 6: only 3 of the robot's nv = 6 joints move the "
     "operational frame 'forearm_link'"),
])
def test_task_space_laws_need_the_joints_on_the_frames_chain(tmp_path, robot, frame, extra, fn,
                                                             message):
    """002's translational laws (J_A, 3 rows) and 001's square J likewise: fewer joints on the
    frame's chain than the task space's dimension is a rank-deficient J at every q."""
    path = tmp_path / "task.toml"
    path.write_text(f'name = "x"\n[robot]\nexample_robot_data = "{robot}"\nframe = "{frame}"\n'
                    f'{extra}[codegen]\nfunctions = ["{fn}"]\n')
    with pytest.raises(TaskError, match="field 'codegen.functions': ") as err:
        check_task(load_task(path))
    assert message in str(err.value)


def test_the_parser_does_not_check_the_registry(tmp_path):
    """load_task only parses: an unknown function passes it, check_task (and the registry's
    lookup in codegen) refuses it."""
    path = tmp_path / "task.toml"
    path.write_text('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["fly"]\n')
    task = load_task(path)
    assert task.functions == ("fly",)
    with pytest.raises(TaskError, match="unknown function 'fly'"):
        check_task(task)
    with pytest.raises(TaskError, match="field 'codegen.functions': unknown function 'fly'"):
        DERIVATIONS["fly"]


def test_generate_refuses_an_unchecked_task_before_deriving(tmp_path):
    """codegen.generate on a task that skipped check_task: an unknown name is a TaskError
    naming 'codegen.functions', a failed precondition the precondition's TaskError, and no
    folder is written."""
    import dataclasses

    from hybridgen.derive.codegen import generate

    task = load_task(ROOT / "tasks" / "ur5.toml")
    for functions, message in ((("dynamics", "fly"), "unknown function 'fly'"),
                               (("dynamics", "force_loop"), "'force_loop' needs a [contact]")):
        with pytest.raises(TaskError, match=re.escape(message)) as err:
            generate(dataclasses.replace(task, functions=functions), tmp_path / "out")
        assert "'codegen.functions'" in str(err.value)
    assert not (tmp_path / "out").exists()


def test_task_module_does_not_import_the_derivations():
    """No import cycle: the task parser imports nothing of derive/schemes."""
    code = ("import sys, hybridgen.derive.task; "
            "assert not [m for m in sys.modules if m.startswith('hybridgen.derive.schemes')], "
            "sorted(m for m in sys.modules if m.startswith('hybridgen'))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "tasks").glob("*.toml")), ids=lambda p: p.stem)
def test_every_port_has_its_equation_unit_and_frame(path):
    """Each port of each function a shipped task generates states its equation and a unit (per
    block where it differs, never "various"); a 6D or Cartesian quantity (a unit given per
    linear, angular block, or 6 rows that are not joint space) states its frame."""
    task = load_task(path)
    for d in check_task(task):
        derived = d.build(task)
        fn = derived.fn
        assert sorted(derived.ports) == sorted(list(fn.name_in()) + list(fn.name_out()))
        shapes = {n: fn.size_in(k) for k, n in enumerate(fn.name_in())}
        shapes |= {n: fn.size_out(k) for k, n in enumerate(fn.name_out())}
        for name, port in derived.ports.items():
            where = f"{d.name}.{name}"
            assert port.equation, where
            assert port.unit and "various" not in port.unit, where
            rows = shapes[name][0]
            if ", " in port.unit or (rows == 6 and rows not in (task.robot.nq, task.robot.nv)):
                assert port.frame, where


def _codegen_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hybridgen", "codegen", *args], cwd=ROOT,
                          capture_output=True, text=True, check=False)


def test_codegen_cli_checks_the_functions_at_configuration_time(tmp_path):
    """The CLI runs check_task right after loading: a function the registry does not know, or
    whose precondition fails, exits with status 2 and nothing is written."""
    from hybridgen.derive.models import example_robot_urdf

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["force_loop"]\n')
    out = tmp_path / "out"
    proc = _codegen_cli(str(bad), "--out", str(out))
    assert proc.returncode == 2
    assert f"{bad}: field 'codegen.functions': 'force_loop' needs a [contact] table" in proc.stderr
    assert not out.exists()
    proc = _codegen_cli("--urdf", str(example_robot_urdf("ur5")), "--frame", "tool0", "--name",
                        "x", "--functions", "dynamics,fly", "--out", str(out))
    assert proc.returncode == 2
    assert "--functions: unknown function 'fly'" in proc.stderr
    assert not out.exists()


def test_safety_residual_tolerance_is_read(tmp_path):
    """``[safety] residual_tolerance`` reaches the task (None without the table: the contract's
    RESIDUAL_TOLERANCE applies, derive/schemes/constraint_surface.residual_tolerance)."""
    from hybridgen.derive.schemes.constraint_surface import residual_tolerance
    from hybridgen.runtime.core.contract import RESIDUAL_TOLERANCE

    path = tmp_path / "task.toml"
    path.write_text('name = "x"\n' + GOOD_ROBOT + "[safety]\nresidual_tolerance = 0.02\n")
    assert load_task(path).residual_tolerance == 0.02
    assert residual_tolerance(load_task(path)) == 0.02
    path.write_text('name = "x"\n' + GOOD_ROBOT)
    assert load_task(path).residual_tolerance is None
    assert residual_tolerance(load_task(path)) == RESIDUAL_TOLERANCE


@pytest.mark.parametrize(("value", "message"), [
    ("[0.0, -1.2]", r"'robot.q_reference' needs 6 numbers .*got 2"),
    ('[0.0, -1.2, 1.5, -0.3, 1.57, "a"]', "'robot.q_reference' must be a list of numbers"),
    ("[0.0, -1.2, 1.5, -0.3, 1.57, nan]", r"'robot.q_reference\[5\]' must be finite"),
    ("[0.0, -1.2, 1.5, -0.3, 1.57, 7.0]", r"'robot.q_reference\[5\]' = 7 is outside the joint "
                                          r"limits \[-6.28\d*, 6.28\d*\]"),
    ("0.0", "'robot.q_reference' must be a list of numbers"),
])
def test_q_reference_errors_name_the_field(tmp_path, value, message):
    path = tmp_path / "task.toml"
    path.write_text('name = "x"\n' + GOOD_ROBOT + f"q_reference = {value}\n")
    with pytest.raises(TaskError, match=message):
        load_task(path)


JACO = '[robot]\nexample_robot_data = "kinova"\nframe = "j2s6s200_end_effector"\n'


@pytest.mark.parametrize(("robot", "message"), [
    # the Jaco's first joint is continuous: q holds its (cos, sin), norm 0.95 here
    (JACO + "q_reference = [0.9, 0.3, 3.0, 1.5, 1.0, 0.0, 2.5, 1.0, 0.0]\n",
     r"field 'robot.q_reference\[0:2\]': the \(cos, sin\) of the continuous joint "
     r"'j2s6s200_joint_1', \(0.9, 0.3\), must have unit norm"),
    (JACO + 'lock = ["j2s6s200_joint_1"]\nlock_positions = { j2s6s200_joint_1 = [0.9, 0.3] }\n',
     r"lock_positions.j2s6s200_joint_1: a continuous joint's \(cos, sin\) = \(0.9, 0.3\) "
     "must have unit norm"),
    (JACO + 'lock = ["j2s6s200_joint_1"]\nlock_positions = { j2s6s200_joint_1 = [2.0, 0.0] }\n',
     r"lock_positions.j2s6s200_joint_1: 2 is outside the joint limits \[-1.01, 1.01\]"),
    ('[robot]\nexample_robot_data = "so101"\nframe = "gripper_frame_link"\n'
     'lock = ["wrist_flex"]\nlock_positions = { wrist_flex = [10.0] }\n',
     r"lock_positions.wrist_flex: 10 is outside the joint limits \[-1.65806, 1.65806\]"),
    # locked without a position: Pinocchio's neutral 0 is below the joint's 0.82 rad limit
    (JACO + 'lock = ["j2s6s200_joint_2"]\n',
     r"robot: lock_positions.j2s6s200_joint_2: the joint is locked without a position, and "
     r"its neutral 0 is outside the joint limits \[0.820305, 5.46288\]; .* "
     r"lock_positions = \{ j2s6s200_joint_2 = \[3.142\] \}"),
])
def test_positions_that_are_no_configuration_are_refused(tmp_path, robot, message):
    """A continuous joint's (cos, sin) off the unit circle, a locked joint beyond its limits
    (given, or Pinocchio's neutral where lock_positions does not name it): all were accepted;
    the Jaco's first joint locked at (2, 0) baked a rotation scaled by 2 into the model
    (det oMf.R = 16: every generated function silently wrong), and the Jaco's joint 2 locked
    at its neutral 0 left an arm its own limits exclude; a q_reference off the circle is
    refused by every generated function's unit_pairs check at run time."""
    path = tmp_path / "task.toml"
    path.write_text('name = "x"\n' + robot + '[codegen]\nfunctions = ["dynamics"]\n')
    with pytest.raises(TaskError, match=message):
        load_task(path)


# A residual output of the task's coordinates function at robot.q_reference: the declared
# configuration is on the surface or the environment (residuals measured 2.5e-7 to 5.8e-7: the
# tasks' q carry 1.57 for pi/2; the residual tolerance is 1e-3).
ON_MODEL = {"ur5_sphere": "surface_coordinates", "ur5_figure8": "surface_coordinates",
            "ur5_crank": "environment_coordinates", "ur5_spring_plate": "environment_coordinates",
            "jaco_sphere": "surface_coordinates"}


@pytest.mark.parametrize("name", ON_MODEL)
def test_q_reference_is_on_the_tasks_model(name):
    import numpy as np
    import pinocchio as pin

    from hybridgen.runtime.core.module import load

    task = load_task(ROOT / "tasks" / f"{name}.toml")
    assert task.q_reference is not None
    fn = load(ROOT / "generated" / name)[ON_MODEL[name]]
    args = {p.name: np.zeros(p.size) for p in fn.inputs}
    args["q"] = np.array(task.q_reference)
    if "A" in args:
        args["A"] = np.ones(args["A"].size)
    out = fn(**args)
    assert fn.last_status == 0
    assert out["residual"][0] < 1e-6
    # 0.3 rad away on every joint (continuous ones along their circle) is far off it.
    args["q"] = pin.integrate(task.robot.model, args["q"], np.full(task.robot.nv, 0.3))
    assert fn(**args)["residual"][0] > 1e-2
