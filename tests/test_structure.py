"""Task-declared structure (derive/structure.py, [codegen.structure]): ``tick_000_special``
equals ``tick_000`` with the declared inputs passed, on the generated C of panda_rod and, for
the declarations panda_rod does not make, on the CasADi functions (1e-12 relative, seeded
states); it has fewer SX operations; a bad declaration is a TaskError naming its key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_ticks import _inputs_000

from hybridgen.derive.errors import TaskError
from hybridgen.derive.schemes import DERIVATIONS, check_task
from hybridgen.derive.structure import parse_structure
from hybridgen.derive.task import load_task
from hybridgen.runtime import load

from conftest import status_call
from reference import rel_err

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tasks" / "panda_rod.toml"
STATES = 16
FOLDED = ("v_e", "Lambda_0o", "k_p", "k_i", "dt", "Phi_e", "b_e", "A", "B")


@pytest.fixture(scope="module")
def task():
    return load_task(TASK)


def _payload_inertia(task, q):
    """Lambda_0o of the rod at q from Pinocchio: its spatial inertia moved to world axes at the
    operational frame's origin (Inertia.se3Action on SE3(R, 0))."""
    model = task.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    R = data.oMf[model.getFrameId(task.robot.frame)].rotation
    p = task.robot.payload
    inertia = pin.Inertia(p.mass, np.asarray(p.com), np.asarray(p.inertia))
    return inertia.se3Action(pin.SE3(R, np.zeros(3))).matrix()


def _lambda_rel(task, x):
    """Lambda_rel = (Lambda_0^-1 + Phi_e)^-1 at x from ``contact_dynamics`` (its N, T, f do not
    enter Lambda_rel)."""
    fn = DERIVATIONS["contact_dynamics"].build(task).fn
    r = task.contact.rank
    out = fn.call({"q": x["q"], "q_dot": x["q_dot"], "f": np.zeros(6), "N": np.eye(6)[:, :r],
                   "T": np.eye(6)[:, r:], "T_dot_beta": np.zeros(6), "Phi_e": x["Phi_e"],
                   "b_e": np.zeros(6)})
    return np.array(out["Lambda_rel"])


def _declared(task, structure, x):
    """The inputs of tick_000 that ``structure`` declares, as numbers at the state x."""
    values = {}
    for name, value in structure.values.items():
        values[name] = value if not isinstance(value, str) else None
    if structure.word("Phi_e") == "rigid":
        values["Phi_e"] = np.zeros((6, 6))
    state = {**x, **{k: v for k, v in values.items() if v is not None}}
    if structure.word("A") == "Lambda_rel":
        values["A"] = _lambda_rel(task, state)
    if structure.word("B") == "identity":
        values["B"] = np.eye(6)
    elif structure.word("B") == "Lambda_rel_inv":
        values["B"] = np.linalg.inv(_lambda_rel(task, state))
    if structure.word("Lambda_0o") == "payload":
        values["Lambda_0o"] = _payload_inertia(task, x["q"])
    return {k: np.asarray(v, dtype=float).reshape(np.shape(x[k])) for k, v in values.items()}


def test_generated_special_tick_equals_tick_000(task):
    """panda_rod's tick_000_special (C) against its tick_000 (C) with the declared constants
    and Lambda_0o = the rod's inertia at R(q) (Pinocchio) passed: every output, 1e-12 relative
    (power_projected: relative to |theta| |f_meas|), and the same status, on 16 seeded
    states."""
    module = load(ROOT / "generated" / "panda_rod")
    special, general = module["tick_000_special"], module["tick_000"]
    assert {p.name for p in special.inputs} == {p.name for p in general.inputs} - set(
        task.structure.values)
    rng = np.random.default_rng(183)
    worst, statuses = 0.0, []
    for _ in range(STATES):
        x = _inputs_000(task, rng)
        full = {**x, **_declared(task, task.structure, x)}
        status, ref = status_call(general, full)
        s_status, out = status_call(special, {p.name: x[p.name] for p in special.inputs})
        assert s_status == status >= 0
        statuses.append(status)
        for key, value in out.items():
            if key == "power_projected":  # theta^T N alpha_meas, ~0 while the contacts hold:
                # against the scale of its factors (a cancellation, not a relative quantity)
                scale = np.linalg.norm(ref["theta"]) * np.linalg.norm(x["f_meas"])
                worst = max(worst, abs(float(value[0] - ref[key][0])) / scale)
            else:
                worst = max(worst, rel_err(value, ref[key]))
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4


DECLARATIONS = {
    "Lambda_rel, rigid": {"A": "Lambda_rel", "B": "Lambda_rel_inv", "Phi_e": "rigid"},
    "Lambda_rel, constant Phi_e": {"A": "Lambda_rel", "B": "identity",
                                   "Phi_e": np.diag([1e-3] * 3 + [0.0] * 3).tolist()},
    "constant gains": {"k_p": [0.2, -0.1], "k_i": [5.0, 0.0], "dt": 2e-3,
                       "v_e": [0.01] * 6, "b_e": [0.1, 0.0, -9.81, 0.0, 0.0, 0.0]},
}


@pytest.mark.parametrize("label", list(DECLARATIONS))
def test_declarations_fold_to_tick_000(label, task):
    """The CasADi tick_000_special of each declaration against tick_000 with the declared
    inputs passed (Lambda_rel from contact_dynamics, numpy's inverse for Lambda_rel^-1), 1e-12
    relative on 8 seeded states."""
    structure = parse_structure(DECLARATIONS[label], task.contact.rank, True)
    t = dataclasses.replace(task, structure=structure)
    special = DERIVATIONS["tick_000_special"].build(t).fn
    general = DERIVATIONS["tick_000"].build(t).fn
    rng = np.random.default_rng(184)
    worst = 0.0
    for _ in range(8):
        x = _inputs_000(task, rng)
        ref = general.call({**x, **_declared(t, structure, x)})
        out = special.call({n: x[n] for n in special.name_in()})
        worst = max(worst, *(rel_err(np.array(out[k]), np.array(ref[k])) for k in ref))
    assert worst < 1e-12, worst


_ROD = TASK.read_text()
BAD = {  # [codegen.structure] body -> the field the error must name, and what it says
    "A = [[1.0, 0, 0, 0, 0, 0]]": ("codegen.structure.A", "shape (6, 6)"),
    "A = " + str((-np.eye(6)).tolist()): ("codegen.structure.A", "positive definite"),
    "B = " + str(np.diag([1.0] * 5 + [0.0]).tolist()): ("codegen.structure.B",
                                                        "positive definite"),
    "Phi_e = " + str((np.eye(6) + np.eye(6, k=1)).tolist()): ("codegen.structure.Phi_e",
                                                             "symmetric"),
    "Phi_e = " + str(np.diag([1.0] * 5 + [-1.0]).tolist()): ("codegen.structure.Phi_e",
                                                            "semi-definite"),
    'A = "Lambda_0"': ("codegen.structure.A", "unknown value"),
    'B = "rigid"': ("codegen.structure.B", "unknown value"),
    'v_e = "rigid"': ("codegen.structure.v_e", "unknown value"),
    "b_e = [0.0, 0.0]": ("codegen.structure.b_e", "shape (6,)"),
    # a NaN of the right shape: the message said "got shape (6,)" (hold-out pass 3)
    "b_e = [nan, 0.0, 0.0, 0.0, 0.0, 0.0]": ("codegen.structure.b_e", "got [nan, 0.0"),
    "k_p = [0.1, 0.1, 0.1]": ("codegen.structure.k_p", "shape (2,)"),
    "k_p = [-1.0, 0.0]": ("codegen.structure.k_p", "must be in (-1, 1)"),
    "k_p = [1.0, 0.0]": ("codegen.structure.k_p", "must be in (-1, 1)"),  # no k_i >= 0 fits
    "k_i = [1.0, -1.0]": ("codegen.structure.k_i", ">= 0"),
    "k_p = [0.9, 0.0]\nk_i = [100.0, 0.0]\ndt = 0.01": ("codegen.structure.k_p", "region"),
    "dt = 1.0": ("codegen.structure.dt", "must be in"),
    "C = 1.0": ("codegen.structure.C", "unknown field"),
    "": ("codegen.structure", "declares nothing"),
}


@pytest.mark.parametrize("body", list(BAD))
def test_bad_declaration_names_its_key(body, tmp_path):
    """Each bad [codegen.structure] of panda_rod: a TaskError naming the file and the key."""
    text = _ROD[:_ROD.index("[codegen.structure]")] + "[codegen.structure]\n" + body + "\n"
    path = tmp_path / "panda_rod.toml"
    path.write_text(text)
    field, words = BAD[body]
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert str(path) in str(err.value) and f"'{field}'" in str(err.value), err.value
    assert words in str(err.value), err.value


def test_payload_needs_robot_payload_and_special_needs_structure(tmp_path):
    """Lambda_0o = "payload" without [robot.payload], and tick_000_special without
    [codegen.structure]: TaskErrors naming the key."""
    head = _ROD[:_ROD.index("[codegen.structure]")]
    no_payload = (head[:head.index("[robot.payload]")]
                  + head[head.index("# Two face-vertex contacts"):])
    path = tmp_path / "rod.toml"
    path.write_text(no_payload + '[codegen.structure]\nLambda_0o = "payload"\n')
    with pytest.raises(TaskError, match="'codegen.structure.Lambda_0o'.*robot.payload"):
        load_task(path)
    path.write_text(no_payload)
    with pytest.raises(TaskError, match="codegen.functions.*tick_000_special.*codegen.structure"):
        check_task(load_task(path))


def test_special_tick_has_fewer_operations(task):
    """panda_rod's manifest: tick_000_special's SX operations below tick_000's."""
    import json
    manifest = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text())
    ops = {fn: manifest["functions"][fn]["sx_operations"]
           for fn in ("tick_000", "tick_000_special")}
    assert ops["tick_000_special"] < 0.9 * ops["tick_000"], ops


def test_folded_inputs_are_tick_000s():
    """Every key of [codegen.structure] is an input of tick_000 (the table cannot name an input
    the tick does not have)."""
    from hybridgen.derive.structure import KEYS
    assert set(KEYS) == set(FOLDED)
    t = load_task(TASK)
    assert set(KEYS) <= set(DERIVATIONS["tick_000"].build(t).fn.name_in())


def test_manifest_lists_the_folded_inputs_and_their_digest(task):
    """generated/panda_rod's manifest: the "structure" entry names tick_000_special, lists
    exactly the inputs of tick_000 that tick_000_special lacks, each with its word or value
    as the task file declares it, and the sha256 of that table (canonical JSON), which
    changes with any value."""
    import hashlib
    import json

    from hybridgen.derive.structure import describe
    manifest = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text())
    entry = manifest["structure"]
    assert entry == describe(task.structure)
    names = {fn: [p["name"] for p in manifest["functions"][fn]["inputs"]]
             for fn in ("tick_000", "tick_000_special")}
    assert set(entry["folded"]) == set(names["tick_000"]) - set(names["tick_000_special"])
    assert entry["function"] == "tick_000_special"
    for name, value in entry["folded"].items():
        declared = task.structure.values[name]
        assert value == declared if isinstance(declared, str) else np.array_equal(value, declared)
    text = json.dumps(entry["folded"], sort_keys=True, separators=(",", ":"))
    assert entry["sha256"] == hashlib.sha256(text.encode("ascii")).hexdigest()
    changed = dict(task.structure.values, A=np.diag([1.0, 1, 1, 0.01, 0.01, 0.02]))
    assert describe(dataclasses.replace(task.structure, values=changed))["sha256"] != entry[
        "sha256"]


@pytest.mark.parametrize("folded", [(), ("k_p",), ("k_i",), ("k_p", "k_i"), ("k_p", "dt"),
                                    ("k_i", "dt"), ("k_p", "k_i", "dt")])
def test_fuzz_gain_recipe_works_when_the_task_folds_gains(folded):
    """tests/fuzz.py's recipe for tick_000_special takes the inputs that are left: no KeyError
    for folded gains, and the gains it draws keep the force loop's region 2 - 2 k_p - k_i dt
    > 0 for the extreme values the structure check admits for the folded ones (k_p up to
    0.999, k_i up to 1e5, dt up to DT_RANGE's upper end)."""
    import fuzz

    from hybridgen.runtime.core.contract import DT_RANGE
    rng = np.random.default_rng(2)
    for _ in range(50):
        values = {"q": np.zeros(7), "k_p": rng.uniform(-5, 5, 2), "k_i": rng.uniform(0, 1, 2),
                  "dt": rng.uniform(*DT_RANGE, 1)}
        for name in folded:
            del values[name]
        out = fuzz.satisfy_preconditions("tick_000_special", values, rng)
        assert set(out) == set(values)
        for k_p_folded in (-0.999, 0.999):
            k_p = out.get("k_p", np.full(2, k_p_folded))
            k_i = out.get("k_i", np.full(2, 1e5))
            dt = out.get("dt", np.array([DT_RANGE[1]]))
            if "k_p" in folded and "k_i" in folded:  # only dt left: the shortest step
                assert "dt" in folded or out["dt"][0] == DT_RANGE[0]
                continue
            if "k_i" in folded and "dt" in folded:
                continue  # nothing left to choose but k_p: the codegen check's region
            assert np.all(1 + k_p > 0) and np.all(2 - 2 * k_p - k_i * dt[0] > 0), out
