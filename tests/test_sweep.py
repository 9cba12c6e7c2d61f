"""hybridgen.runtime.scenarios.sweep and ``hybridgen sweep``: Monte-Carlo closed loops through
Dask. Bounded: a few runs of 0.3-0.5 s, one worker (threads for the API, one worker process for
the CLI)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hybridgen.__main__ import main
from hybridgen.derive.task import load_task
from hybridgen.runtime.scenarios.sweep import (
    PARAMETERS,
    SweepError,
    SweepSpec,
    check_scenario,
    load_spec,
    parameters_markdown,
    run_sweep,
)

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"


def spec_file(tmp_path: Path, task: str, function: str, body: str, samples: int = 4,
              duration: float = 0.5) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(f'task = "{ROOT / "tasks" / task}"\nfunction = "{function}"\n'
                    f"samples = {samples}\nseed = 3\nduration = {duration}\n{body}")
    return path


@pytest.fixture(scope="module")
def payload_sweep(tmp_path_factory):
    """Computed torque on the Panda with an unmodelled payload of 0-2 kg, 6 runs of 1.5 s (the
    late window t > 0.9 s: (1 + w t) e^{-w t} 0.1 rad = 1.2e-4 rad with the exact model)."""
    path = spec_file(tmp_path_factory.mktemp("sweep"), "panda.toml", "inverse_dynamics",
                     "[parameters]\npayload_mass = { uniform = [0.0, 2.0] }\n", samples=6,
                     duration=1.5)
    spec = load_spec(path)
    return spec, run_sweep(spec, GENERATED, processes=False)


def test_table_has_one_row_per_sample_with_every_column(payload_sweep, tmp_path):
    spec, result = payload_sweep
    assert [r["sample"] for r in result.rows] == list(range(6))
    assert all(set(r) == set(result.columns) for r in result.rows)
    drawn = [s["parameters"]["payload_mass"] for s in spec.draw(7)]
    assert [r["payload_mass"] for r in result.rows] == drawn
    assert all(r["omega"] == PARAMETERS["inverse_dynamics"]["omega"].default
               for r in result.rows)
    paths = result.write(tmp_path)
    with paths["csv"].open() as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == 6 and list(table[0]) == result.columns
    saved = json.loads(paths["json"].read_text())
    assert saved["outcomes"] == result.outcomes() and len(saved["rows"]) == 6
    assert sum(b["runs"] for b in saved["bins"]["payload_mass"]) == 6
    assert paths["png"].stat().st_size > 20_000
    assert "payload_mass [kg] (uniform(0, 2))" in result.summary()


def test_payload_really_changes_the_outcome(payload_sweep):
    """The unmodelled payload acts on the plant only: the late joint error grows with its mass
    (strictly, in the order of the drawn masses), from below the tolerance (exact model) to
    above it."""
    spec, result = payload_sweep
    rows = sorted(result.rows, key=lambda r: r["payload_mass"])
    errors = [r["joint_error"] for r in rows]
    assert all(b > a for a, b in zip(errors, errors[1:], strict=False))
    assert errors[-1] > 3 * errors[0] and errors[-1] > spec.tolerances["joint_error"]
    assert {r["outcome"] for r in rows} <= {"converged", "not_converged"}
    nominal = run_sweep(SweepSpec(spec.task, "inverse_dynamics", samples=1, duration=1.5),
                        GENERATED, processes=False)
    assert nominal.rows[0]["outcome"] == "converged"
    assert nominal.rows[0]["joint_error"] < errors[0]


def test_same_seed_same_table_other_seed_other_draws(payload_sweep):
    spec, result = payload_sweep
    again = run_sweep(spec, GENERATED, processes=False)

    def measured(rows):
        return [{k: v for k, v in r.items() if k not in ("seconds", "cpu_seconds")} for r in rows]

    assert measured(again.rows) == measured(result.rows)
    reseeded = SweepSpec(spec.task, spec.function, spec.samples, seed=4,
                         parameters=spec.parameters)
    assert reseeded.draw(7) != spec.draw(7) and spec.draw(7) == spec.draw(7)
    longer = SweepSpec(spec.task, spec.function, 9, seed=spec.seed, parameters=spec.parameters)
    assert longer.draw(7)[:6] == spec.draw(7)  # a longer campaign extends this one


def test_plate_changes_the_run_not_the_identities(tmp_path):
    """004 on the Panda: two plates (stiffness drawn over two decades) give different contact
    forces, while the closed loop (14), (15) holds on both to rounding (the paper's claim); an
    unmodelled payload breaks it, which a [criteria] tolerance on the residual then reports."""
    body = ("[parameters]\nplate_stiffness = { loguniform = [500.0, 50000.0] }\n"
            "plate_mass = { uniform = [0.5, 5.0] }\n")
    result = run_sweep(load_spec(spec_file(tmp_path, "panda_push.toml", "unknown_env_control",
                                           body, samples=2, duration=0.3)),
                       GENERATED, processes=False)
    a, b = result.rows
    assert abs(a["plate_stiffness"] - b["plate_stiffness"]) > 1000.0
    assert abs(a["force_error"] - b["force_error"]) > 1e-3
    assert max(a["identity_residual"], b["identity_residual"]) < 1e-8
    loaded = run_sweep(load_spec(spec_file(tmp_path, "panda_push.toml", "unknown_env_control",
                                           "[parameters]\npayload_mass = 0.3\n"
                                           "[criteria]\nidentity_residual = 1e-6\n", samples=1,
                                           duration=0.3)), GENERATED, processes=False)
    assert loaded.rows[0]["identity_residual"] > 1e-3
    assert loaded.rows[0]["outcome"] == "not_converged"
    assert "identity_residual" in loaded.rows[0]["detail"]


def test_rod_sweep_runs_the_fused_tick(tmp_path):
    """000's rod on a sprung fixture (examples/sweep/panda_rod_000.toml's draws), two 0.3 s
    runs: rod_scenario's one tick_000_pd_lambda call a sample through the sweep's monitored
    module (which lists the module's functions), contacts kept, the position error within
    the spec's 1 mm, the degraded calls counted under the tick's name (none here)."""
    body = ("[parameters]\nfixture_mass = { uniform = [0.5, 10.0] }\n"
            "fixture_stiffness = { loguniform = [50.0, 5e4] }\n")
    result = run_sweep(load_spec(spec_file(tmp_path, "panda_rod.toml", "decoupled_control",
                                           body, samples=2, duration=0.3)),
                       GENERATED, processes=False)
    for row in result.rows:
        assert row["outcome"] == "converged" and not row["contact_lost"], row
        assert row["position_error"] < 1e-3 and row["degraded"] == 0, row


def test_a_refusal_is_measured_not_raised(tmp_path):
    """omega = 2000 rad/s is unstable at dt = 1 ms: the state diverges until the generated
    inverse_dynamics refuses a non-finite q; the run is 'refused', the campaign goes on."""
    result = run_sweep(load_spec(spec_file(tmp_path, "panda.toml", "inverse_dynamics",
                                           "[parameters]\nomega = 2000.0\n", samples=1)),
                       GENERATED, processes=False)
    (row,) = result.rows
    assert row["outcome"] == "refused" and "not finite" in row["detail"]
    assert np.isnan(row["joint_error"])
    assert result.outcomes()["refused"] == 1


@pytest.mark.parametrize(("body", "named"), [
    ("[parameters]\nplate_stifness = 1.0\n", "plate_stifness"),
    ("[parameters]\nk_p = { gaussian = [1.0, 2.0] }\n", "gaussian"),
    ("[parameters]\nk_p = { uniform = [5.0, 1.0] }\n", "parameters.k_p.uniform"),
    ("[parameters]\nk_p = { loguniform = [0.0, 1.0] }\n", "parameters.k_p.loguniform"),
    ("[parameters]\nk_p = { uniform = [1.0] }\n", "parameters.k_p.uniform"),
    ("[parameters]\nk_p = \"fast\"\n", "parameters.k_p"),
    ("[criteria]\njoint_error = 1e-3\n", "criteria.joint_error"),
    ("[criteria]\nforce_error = -1.0\n", "criteria.force_error"),
    ("workers = 3\n", "workers"),
])
def test_bad_spec_names_the_key(tmp_path, body, named):
    path = spec_file(tmp_path, "panda_push.toml", "unknown_env_control", body)
    with pytest.raises(SweepError, match=named.replace(".", r"\.")):
        load_spec(path)


def test_bad_draws_and_functions_are_named(tmp_path):
    spec = load_spec(spec_file(tmp_path, "panda_push.toml", "unknown_env_control",
                               "[parameters]\nk_p = { normal = [10.0, 50.0] }\n"))
    with pytest.raises(SweepError, match=r"parameters\.k_p: normal\(10, 50\) gives -"):
        spec.draw(7)
    with pytest.raises(SweepError, match="'hand_control' cannot be swept"):
        load_spec(spec_file(tmp_path, "hand_pen.toml", "hand_control", ""))
    with pytest.raises(SweepError, match="does not generate 'decoupled_control'"):
        run_sweep(load_spec(spec_file(tmp_path, "panda_push.toml", "decoupled_control", "")),
                  GENERATED, processes=False)
    with pytest.raises(SweepError, match="decoupled_control sweeps need two face-vertex "
                       "contacts and \\[robot.payload\\].*'panda_plane' has not"):
        run_sweep(load_spec(spec_file(tmp_path, "panda_plane.toml", "decoupled_control", "")),
                  GENERATED, processes=False)


def test_cli_runs_a_local_cluster_and_reports_errors(tmp_path, capsys):
    """``hybridgen sweep`` end to end on a LocalCluster of one worker process: exit 0, the
    summary, the table and the plot; a misspelt parameter: exit 2, one line naming it."""
    path = spec_file(tmp_path, "panda.toml", "inverse_dynamics",
                     "[parameters]\ninitial_error = { uniform = [0.05, 0.2] }\n", samples=3,
                     duration=0.3)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--generated", str(GENERATED),
                 "--no-progress", "--samples", "2"]) == 0
    printed = capsys.readouterr().out
    assert "2 runs of 0.3 s" in printed and "runs/s" in printed
    table = list(csv.DictReader((out / "panda_inverse_dynamics_sweep.csv").open()))
    assert len(table) == 2 and table[0]["initial_error"] != table[1]["initial_error"]
    assert (out / "panda_inverse_dynamics_sweep.png").is_file()
    path.write_text(path.read_text().replace("initial_error", "initial_eror"))
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown parameter 'initial_eror'" in err[0]
    assert "initial_error" in err[0]  # the known ones are listed


def test_docs_list_the_parameters_the_code_has():
    """docs/sweeps.md's tables are ``parameters_markdown()`` verbatim, and every example spec
    loads."""
    assert parameters_markdown() in (ROOT / "docs" / "sweeps.md").read_text()
    for path in sorted((ROOT / "examples" / "sweep").glob("*.toml")):
        spec = load_spec(path)
        assert (ROOT / spec.task).is_file() and spec.swept, path


def test_scheduler_address_runs_on_that_cluster(tmp_path, capsys):
    """``--scheduler ADDRESS``: the runs go to the cluster already running there (two
    single-threaded workers here, in-process), whose size the summary reports; the cluster is
    the caller's and stays up."""
    from distributed import Client, LocalCluster

    path = spec_file(tmp_path, "panda.toml", "inverse_dynamics",
                     "[parameters]\nomega = { uniform = [20.0, 40.0] }\n", samples=4,
                     duration=0.3)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        assert main(["sweep", str(path), "--scheduler", cluster.scheduler_address, "--out",
                     str(tmp_path / "out"), "--generated", str(GENERATED),
                     "--no-progress"]) == 0
        with Client(cluster.scheduler_address) as client:
            assert len(client.scheduler_info()["workers"]) == 2
    printed = capsys.readouterr().out
    assert "4 runs of 0.3 s" in printed and "on 2 worker(s)" in printed


def _edge_push(folder: Path, functions: str) -> Path:
    """tasks/ur5_edge.toml (two vertices on one plane, r = 2) as a 004 task with ``functions``."""
    text = (ROOT / "tasks" / "ur5_edge.toml").read_text().replace('name = "ur5_edge"',
                                                                    'name = "ur5_edge_push"')
    folder.mkdir(exist_ok=True)
    path = folder / "ur5_edge_push.toml"
    path.write_text(text[:text.index("functions")] + f"functions = {functions}\n")
    return path


def test_push_sweeps_an_edge_of_two_vertices(tmp_path):
    """004's sweep ran only r = 1 (a SweepError for anything but one vertex) while
    push_scenario drives r vertices: on the UR5's edge (r = 2, u_f one entry per vertex) two
    plates run to the end, (14) and (15) hold to 1e-8 (measured 1.6e-12) and the contact
    force error is measured (6.6 and 7.9 N at 0.3 s: the force integral still rising); the
    same task without tick_004 is refused naming it."""
    path = _edge_push(tmp_path / "fused",
                      '["dynamics", "contact", "unknown_env_control", "tick_004"]')
    gen = tmp_path / "gen"
    assert main(["codegen", str(path), "--out", str(gen)]) == 0
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'task = "{path}"\nfunction = "unknown_env_control"\nsamples = 2\nseed = 3\n'
                    "duration = 0.3\n[parameters]\n"
                    "plate_stiffness = { loguniform = [500.0, 50000.0] }\n")
    result = run_sweep(load_spec(spec), gen, processes=False)
    for row in result.rows:
        assert row["outcome"] in ("converged", "not_converged"), row["detail"]
        assert row["identity_residual"] < 1e-8 and np.isfinite(row["force_error"])
    bare = _edge_push(tmp_path / "bare", '["dynamics", "contact", "unknown_env_control"]')
    spec.write_text(spec.read_text().replace(str(path), str(bare)))
    with pytest.raises(SweepError, match="'ur5_edge_push' does not generate 'tick_004'"):
        run_sweep(load_spec(spec), gen, processes=False)


def test_push_sweep_refuses_vertices_on_two_planes(tmp_path):
    """The sweep moves one plate along -normals[0]: a 004 task whose second vertex has another
    normal (the edge's second normal turned about x) would have run that plant silently; it is
    a SweepError naming contact.normals[1]."""
    path = _edge_push(tmp_path / "tilted",
                      '["dynamics", "contact", "unknown_env_control", "tick_004"]')
    text = path.read_text()
    first = text.index("normal = [", text.index("position = [0.05"))
    end = text.index("]", first)
    path.write_text(text[:first] + "normal = [0.0, 0.0, 1.0" + text[end:])
    with pytest.raises(SweepError, match=r"contact.normals\[1\]: .* not parallel"):
        check_scenario(load_task(path), "unknown_env_control")
