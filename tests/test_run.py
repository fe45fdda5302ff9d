"""`flipbench run`: a real run of a small dam break, read back; folder, exit-code and check rules."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import ClassVar

import meshio
import numpy as np
import pandas as pd
import pytest
from conftest import DAM_BREAK_2D, SMALL_DAM, CrashingSolver, FakeSolver, fake_factory
from flipbench import checks, runner, simulation, vocabulary
from flipbench.cases import load_case
from flipbench.cli import main
from flipbench.output import read_image_vti, read_pvd

SMALL_ARGS = [a for item in SMALL_DAM for a in ("--set", item)]
CONTRACT_COLUMNS = ["time", "step", "particles", "particles_outside", "volume", "volume_drift", "rho_mean", "fluid_cells", "div_l2", "div_linf", "rho_p50", "rho_p95", "rho_p99", "rho_max", "frac_rho_over_1p1", "kinetic_energy", "potential_energy", "front_x", "front_x_particles", "column_height", "density_correction_steps", "wall_ms_median"]
SUMMARY_KEYS = ("case_hash", "case_files", "overrides", "solver", "seed", "provenance", "wall_time_s",
                "final_metrics", "checks", "checks_passed", "status")


@pytest.fixture(scope="module")
def python_run(tmp_path_factory):
    """One real NumPy-solver run of the small dam break, through the CLI."""
    out = tmp_path_factory.mktemp("runs")
    code = main(["run", str(DAM_BREAK_2D), "--solver", "python", "--out", str(out), *SMALL_ARGS])
    return code, out / "dam_break_2d" / "python"


def test_run_of_small_dam_break_exits_zero(python_run):
    code, folder = python_run
    assert code == 0, (folder / "summary.json").read_text()


def test_particle_files_read_back_with_meshio(python_run):
    _, folder = python_run
    table = pd.read_csv(folder / "metrics.csv")
    for index, row in table.iterrows():
        mesh = meshio.read(folder / f"particles_{index:05d}.vtu")
        assert len(mesh.points) == row["particles"] == 1600
        assert mesh.point_data["velocity"].shape == (1600, 3)
        assert np.all(np.isfinite(mesh.points))
    last = meshio.read(folder / f"particles_{len(table) - 1:05d}.vtu")
    assert np.abs(last.point_data["velocity"]).max() > 0  # the column has started to fall


def test_grid_files_hold_the_cell_fields_and_match_metrics(python_run):
    _, folder = python_run
    table = pd.read_csv(folder / "metrics.csv")
    fields, spacing, _ = read_image_vti(folder / f"grid_{len(table) - 1:05d}.vti")
    assert {"density_ratio", "cell_type", "pressure", "divergence"} <= set(fields)
    assert fields["density_ratio"].shape == (40, 40, 1) and spacing == pytest.approx(0.0146)
    fluid = fields["cell_type"] == 1
    assert np.abs(fields["divergence"][fluid]).max() == pytest.approx(table["div_linf"].iloc[-1], rel=1e-6)
    assert fields["pressure"].max() > 0  # hydrostatic pressure under the column


def test_initial_grid_marks_the_seeded_column_as_fluid(python_run):
    _, folder = python_run
    fields, _, _ = read_image_vti(folder / "grid_00000.vti")
    expected = np.zeros((40, 40, 1), dtype=np.uint8)
    expected[:10, :20] = 1  # the 0.146 x 0.292 m column on a 0.0146 m grid
    np.testing.assert_array_equal(fields["cell_type"], expected)


def test_grid_files_open_in_pyvista_as_paraview_would(python_run):
    pv = pytest.importorskip("pyvista", reason="pyvista is the optional `render` extra")
    _, folder = python_run
    series = pv.read(folder / "series.pvd")
    assert series.n_blocks == 1 and list(series[0].keys()) == ["particles", "grid"]  # the last output time
    particles, grid_last = series[0]["particles"], series[0]["grid"]
    assert {"velocity", "speed", "density_ratio", "id"} <= set(particles.point_data)
    speed = np.linalg.norm(np.asarray(particles.point_data["velocity"]), axis=1)
    np.testing.assert_allclose(particles.point_data["speed"], speed, rtol=1e-6)
    fluid = np.asarray(grid_last.cell_data["cell_type"]) == 1
    divergence = np.asarray(grid_last.cell_data["divergence"])
    assert np.isnan(divergence[~fluid]).all() and np.isfinite(divergence[fluid]).all()
    nx, ny, _ = grid_last.dimensions[0] - 1, grid_last.dimensions[1] - 1, grid_last.dimensions[2] - 1
    cell = np.floor(np.asarray(particles.points) / grid_last.spacing[0]).astype(int)
    flat = cell[:, 0] + nx * (cell[:, 1] + ny * cell[:, 2])
    same = np.asarray(grid_last.cell_data["density_ratio"])[flat] == particles.point_data["density_ratio"]
    assert same.mean() > 0.99  # float32 points on a cell face may floor into the neighbour
    grid = pv.read(folder / "grid_00000.vti")
    ours, _, _ = read_image_vti(folder / "grid_00000.vti")
    theirs = np.asarray(grid.cell_data["density_ratio"]).reshape(ours["density_ratio"].shape, order="F")
    np.testing.assert_array_equal(theirs, ours["density_ratio"])


def test_series_pvd_lists_every_output_time(python_run):
    _, folder = python_run
    times = pd.read_csv(folder / "metrics.csv")["time"].to_numpy()
    entries = read_pvd(folder / "series.pvd")
    assert sorted({t for t, _, _ in entries}) == pytest.approx(list(times))
    assert all((folder / name).is_file() for _, _, name in entries)
    np.testing.assert_allclose(times, np.arange(6) * 0.01, atol=1e-12)


def test_metrics_csv_has_the_contract_columns(python_run):
    _, folder = python_run
    table = pd.read_csv(folder / "metrics.csv")
    assert set(CONTRACT_COLUMNS) <= set(table.columns)
    assert table["particles_outside"].eq(0).all() and table["particles"].eq(1600).all()
    h = 0.584 / 40  # the seeded column a = 0.146 m, n^2 a = 0.292 m, measured within h/2
    for column, seeded in (("front_x", 0.146), ("front_x_particles", 0.146), ("column_height", 0.292)):
        assert abs(table[column].iloc[0] - seeded) <= h / 2, column
    assert math.isnan(table["div_linf"].iloc[0]) and table["div_linf"].iloc[1:].notna().all()


def test_steps_csv_has_one_row_per_step_with_stage_times(python_run):
    _, folder = python_run
    steps = pd.read_csv(folder / "steps.csv")
    table = pd.read_csv(folder / "metrics.csv")
    assert list(steps["step"]) == list(range(1, int(table["step"].iloc[-1]) + 1))
    for column in ("time", "dt", "ms_p2g", "ms_pressure", "pressure_iterations", "pressure_residual",
                   "dc_triggered", "dc_cells_over", "dc_solve_cells"):
        assert column in steps.columns
    assert steps["ms_pressure"].gt(0).all() and steps["ms_density_correction"].isna().all()
    assert steps["dt"].sum() == pytest.approx(0.05)


def test_density_histogram_counts_every_fluid_cell_at_each_output(python_run):
    _, folder = python_run
    hist = pd.read_csv(folder / "density_histogram.csv")
    table = pd.read_csv(folder / "metrics.csv")
    per_time = hist.groupby("time")["count"].sum().to_numpy()
    np.testing.assert_array_equal(per_time, table["fluid_cells"].to_numpy())


def test_summary_json_has_provenance_and_check_results(python_run):
    _, folder = python_run
    summary = json.loads((folder / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary["solver"]["name"] == "python" and summary["solver"]["version"]
    assert summary["status"] == "completed" and summary["checks_passed"] is True
    assert summary["case_hash"] == load_case(DAM_BREAK_2D, SMALL_DAM).hash
    assert {c["name"] for c in summary["checks"]} >= {"particle_count", "volume_drift_max"}
    assert summary["final_metrics"]["time"] == pytest.approx(0.05)
    for key in ("git", "machine", "compiler", "libraries", "python", "timestamp"):
        assert key in summary["provenance"]
    assert summary["provenance"]["machine"]["cores"] >= 1


def test_no_temporary_file_is_left_behind(python_run):
    _, folder = python_run
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


# --------------------------------------------------------------------------- folder and exit rules


def run_cli(tmp_path, *extra, solver="python"):
    return main(["run", str(DAM_BREAK_2D), "--solver", solver, "--out", str(tmp_path), *SMALL_ARGS,
                 "--set", "time.end=0.01", *extra])


def test_existing_run_folder_is_never_overwritten_without_the_flag(tmp_path, capsys):
    assert run_cli(tmp_path) == 0
    summary = tmp_path / "dam_break_2d" / "python" / "summary.json"
    before = summary.read_bytes()
    capsys.readouterr()
    assert run_cli(tmp_path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0]
    assert summary.read_bytes() == before
    assert run_cli(tmp_path, "--overwrite") == 0
    assert summary.read_bytes() != before  # a new timestamp and wall time


def test_overwrite_removes_files_of_the_old_run(tmp_path):
    assert run_cli(tmp_path, "--set", "time.end=0.03") == 0
    folder = tmp_path / "dam_break_2d" / "python"
    assert (folder / "grid_00003.vti").is_file()
    assert run_cli(tmp_path, "--overwrite") == 0
    assert not (folder / "grid_00003.vti").exists()


def test_bad_override_exits_two_with_one_line_and_writes_nothing(tmp_path, capsys):
    assert run_cli(tmp_path, "--set", "time.cfl=-1") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "time.cfl" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "dam_break_2d").exists()


def test_bad_thread_count_exits_two(tmp_path, capsys):
    assert run_cli(tmp_path, "--threads", "0") == 2
    assert "--threads" in capsys.readouterr().err


def test_failed_check_exits_one_and_is_recorded(tmp_path, capsys):
    assert run_cli(tmp_path, "--set", "checks.volume_drift_max=1e-12") == 1
    printed = capsys.readouterr().out
    assert "volume_drift_max" in printed and "FAIL" in printed
    summary = json.loads((tmp_path / "dam_break_2d" / "python" / "summary.json").read_text())
    assert summary["checks_passed"] is False and summary["status"] == "completed"


def test_non_tty_run_prints_one_line_per_solver(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert run_cli(tmp_path) == 0
    out = capsys.readouterr().out
    assert out.count("dam_break_2d / python: completed") == 1


# --------------------------------------------------------------------------- runner with fake solvers


def test_crashed_run_exits_two_and_keeps_what_was_written(tmp_path, small_dam):
    factory = lambda name, case, particles, threads=None: CrashingSolver(case, particles, threads)
    result = runner.run_case(small_dam, "fake", tmp_path, solver_factory=factory)
    assert result.status == "crashed" and result.exit_code == 2 and "below dt_min" in result.error
    assert len(pd.read_csv(result.folder / "metrics.csv")) == 1  # the t = 0 output
    assert len(pd.read_csv(result.folder / "steps.csv")) == 2  # the steps before the crash
    summary = json.loads((result.folder / "summary.json").read_text())
    assert summary["status"] == "crashed" and "RuntimeError" in summary["error"]
    assert "Traceback" in (result.folder / "error.txt").read_text()
    assert meshio.read(result.folder / "particles_00000.vtu").points.shape == (1600, 3)


class InterruptedSolver(FakeSolver):
    """Ctrl-C arrives during step 7."""

    def step(self):
        if self._steps == 6:
            raise KeyboardInterrupt
        return super().step()


def test_ctrl_c_stops_cleanly_and_keeps_complete_files(tmp_path, small_dam):
    factory = lambda name, case, particles, threads=None: InterruptedSolver(case, particles, threads)
    result = runner.run_case(small_dam, "fake", tmp_path, solver_factory=factory)
    assert result.status == "interrupted" and result.exit_code == 2
    table = pd.read_csv(result.folder / "metrics.csv")
    assert list(table["step"]) == [0, 5]  # dt_max = 2 ms: 5 steps to t = 0.01
    assert len(pd.read_csv(result.folder / "steps.csv")) == 6
    assert [t for t, part, _ in read_pvd(result.folder / "series.pvd") if part == 0] == pytest.approx([0, 0.01])
    assert not [p for p in result.folder.iterdir() if p.name.startswith(".")]


def test_max_steps_ends_the_run_early_with_a_final_output(tmp_path):
    loaded = load_case(DAM_BREAK_2D, [*SMALL_DAM, "time.max_steps=7"])
    result = runner.run_case(loaded, "fake", tmp_path, solver_factory=fake_factory)
    table = pd.read_csv(result.folder / "metrics.csv")
    assert result.status == "completed" and list(table["step"]) == [0, 5, 7]
    assert table["time"].iloc[-1] == pytest.approx(0.014)


def test_gauges_add_level_columns(tmp_path):
    loaded = load_case(DAM_BREAK_2D, [*SMALL_DAM, "measurements.gauges=[0.05,0.3]"])
    result = runner.run_case(loaded, "fake", tmp_path, solver_factory=fake_factory)
    table = pd.read_csv(result.folder / "metrics.csv")
    assert abs(table["level_0.05"].iloc[0] - 0.292) <= 0.584 / 40 / 2  # inside the column, within h/2
    assert table["level_0.3"].iloc[0] == 0.0  # dry floor


def test_output_switches_drop_the_vtk_files(tmp_path):
    loaded = load_case(DAM_BREAK_2D, [*SMALL_DAM, "output.particles=false", "output.grid=false"])
    result = runner.run_case(loaded, "fake", tmp_path, solver_factory=fake_factory)
    assert not list(result.folder.glob("*.vt?")) and (result.folder / "metrics.csv").is_file()


def test_output_times_end_exactly_at_the_end_time(small_dam):
    assert simulation.output_times(small_dam.case) == pytest.approx([0.01, 0.02, 0.03, 0.04, 0.05])
    odd = load_case(DAM_BREAK_2D, [*SMALL_DAM, "time.end=0.025"]).case
    assert simulation.output_times(odd) == pytest.approx([0.01, 0.02, 0.025])


def test_unavailable_solver_is_refused_before_anything_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(vocabulary.SOLVERS, "cpp", "flipbench.no_such_module:Nope")
    assert run_cli(tmp_path, solver="cpp") == 2
    assert "not available" in capsys.readouterr().err
    assert not (tmp_path / "dam_break_2d").exists()


# --------------------------------------------------------------------------- checks


def frame(**columns):
    base = {"time": [0.0, 0.1], "step": [0, 10], "particles": [10, 10], "particles_outside": [0, 0],
            "volume_drift": [0.0, 0.01], "div_linf_norm": [math.nan, 1e-4], "rho_max": [1.0, 1.2],
            "speed_max": [0.0, 0.5], "kinetic_energy": [0.0, 1.0], "potential_energy": [10.0, 8.0]}
    base.update(columns)
    return pd.DataFrame(base)


def results_by_name(overrides, **columns):
    case = load_case(DAM_BREAK_2D, [*SMALL_DAM, *overrides]).case
    return {r.name: r for r in checks.evaluate_checks(case, frame(**columns))}


def test_each_configured_check_passes_within_and_fails_beyond_its_limit():
    limits = ["checks.volume_drift_max=0.02", "checks.divergence_linf_max=1e-3", "checks.density_max=1.3",
              "checks.velocity_max=1.0", "checks.energy_growth_max=0.01"]
    within = results_by_name(limits)
    assert all(r.passed for r in within.values()), within
    beyond = results_by_name(limits, volume_drift=[0.0, -0.03], div_linf_norm=[math.nan, 2e-3],
                             rho_max=[1.0, 1.4], speed_max=[0.0, 2.0], kinetic_energy=[0.0, 3.0])
    assert {n for n, r in beyond.items() if r.passed is False} == {
        "volume_drift_max", "divergence_linf_max", "density_max", "velocity_max", "energy_growth_max"}


def test_particle_count_fails_on_a_lost_or_escaped_particle():
    assert results_by_name([], particles=[10, 9])["particle_count"].passed is False
    assert results_by_name([], particles_outside=[0, 1])["particle_count"].passed is False
    assert results_by_name([])["particle_count"].passed is True


def test_a_nan_metric_fails_its_check():
    result = results_by_name(["checks.volume_drift_max=0.5"], volume_drift=[0.0, math.nan])
    assert result["volume_drift_max"].passed is False


def test_reference_checks_use_the_registry_and_are_reported_when_unregistered(monkeypatch):
    monkeypatch.setattr(checks, "load_reference_evaluators", lambda: None)
    monkeypatch.setattr(checks, "REFERENCE_CHECKS", {})
    overrides = ["checks.references={ritter_front: {rms_max: 0.5}, martin_moyce_1952_front: {rms_max: 0.3}}"]
    results = results_by_name(overrides)
    assert results["reference:ritter_front"].passed is None  # no evaluator yet: not a failure

    @checks.register_reference("ritter_front")
    def _ritter(ctx, spec):
        return checks.CheckResult("reference:ritter_front", False, 0.9, spec.rms_max, "rms 0.9")

    results = results_by_name(overrides)
    assert results["reference:ritter_front"].passed is False
    assert results["reference:martin_moyce_1952_front"].passed is None
    assert not checks.all_passed(list(results.values()))


# --------------------------------------------------------------------------- output, provenance


def test_a_failed_write_leaves_the_previous_file_intact(tmp_path):
    from flipbench import output

    target = tmp_path / "table.csv"
    output.write_text(target, "old\n")
    with pytest.raises(RuntimeError), output.atomic_path(target) as tmp:
        tmp.write_text("half of the new")
        raise RuntimeError("disk full")
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_vti_round_trip_keeps_axis_order_and_dtypes(tmp_path):
    from flipbench import output

    field = np.arange(24, dtype=np.float32).reshape(2, 3, 4)  # value = 12 i + 4 j + k
    kinds = np.zeros((2, 3, 4), dtype=np.uint8)
    kinds[1, 2, 3] = 2
    vectors = np.stack([field, -field, 2 * field], axis=-1)
    output.write_image_vti(tmp_path / "g.vti", {"f": field, "t": kinds, "v": vectors}, 0.5, (1.0, 0.0, 0.0))
    back, spacing, origin = output.read_image_vti(tmp_path / "g.vti")
    np.testing.assert_array_equal(back["f"], field)
    np.testing.assert_array_equal(back["t"], kinds)
    np.testing.assert_array_equal(back["v"], vectors)
    assert back["t"].dtype == np.uint8 and spacing == 0.5 and origin == (1.0, 0.0, 0.0)


def test_json_output_writes_nan_as_null(tmp_path):
    from flipbench import output

    output.write_json(tmp_path / "s.json", {"a": math.nan, "b": [np.float64(1.5), math.inf], "c": np.int64(3)})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": None, "b": [1.5, None], "c": 3}


def test_provenance_names_this_commit_and_machine():
    from flipbench import provenance

    record = provenance.collect(threads=2)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                          text=True, check=True).stdout.strip()
    assert record["git"]["commit"] == head and isinstance(record["git"]["dirty"], bool)
    assert record["machine"]["threads"] == 2 and record["machine"]["cores"] >= 1
    assert len(record["machine"]["load_average"]) == 3 and min(record["machine"]["load_average"]) >= 0
    assert record["machine"]["omp_wait_policy"] == os.environ.get("OMP_WAIT_POLICY")
    assert record["libraries"]["numpy"] == np.__version__
    assert "available" in record["compiler"]  # build_info() or the reason it is missing


class SpyingSolver(FakeSolver):
    """Records what summary.json says at its 8th step, in the middle of the run."""

    seen: ClassVar[dict] = {}

    def step(self):
        if self._steps == 7:
            folder = Path(self.case_folder)
            SpyingSolver.seen = json.loads((folder / "summary.json").read_text())
        return super().step()


def test_summary_reads_running_during_the_run_and_completed_after(tmp_path, small_dam):
    def factory(name, case, particles, threads=None):
        solver = SpyingSolver(case, particles, threads)
        solver.case_folder = runner.run_folder(tmp_path, case, name)
        return solver

    result = runner.run_case(small_dam, "fake", tmp_path, solver_factory=factory)
    assert SpyingSolver.seen["status"] == "running" and SpyingSolver.seen["final_metrics"]["step"] == 5
    assert result.summary["status"] == "completed"


def test_compiler_flags_fall_back_to_the_cmake_cache_of_the_newest_build(tmp_path):
    from flipbench import provenance

    build = tmp_path / "build" / "cp311-test"
    (build / "CMakeFiles" / "3.25.1").mkdir(parents=True)
    (build / "_core.cpython-311.so").write_bytes(b"")
    (build / "CMakeCache.txt").write_text(
        "CMAKE_BUILD_TYPE:STRING=Release\nCMAKE_CXX_COMPILER:FILEPATH=/usr/bin/g++\n"
        "CMAKE_CXX_FLAGS:STRING=-march=native\nCMAKE_CXX_FLAGS_RELEASE:STRING=-O3 -DNDEBUG\n")
    (build / "CMakeFiles" / "3.25.1" / "CMakeCXXCompiler.cmake").write_text(
        'set(CMAKE_CXX_COMPILER_ID "GNU")\nset(CMAKE_CXX_COMPILER_VERSION "12.2.0")\n')
    info = provenance.cmake_build_info(tmp_path)
    assert info["compiler"] == "/usr/bin/g++" and info["flags"] == "-march=native -O3 -DNDEBUG"
    assert info["compiler_id"] == "GNU" and info["compiler_version"] == "12.2.0"
    assert provenance.cmake_build_info(tmp_path / "nowhere") is None


def test_sigint_to_a_real_run_exits_two_and_keeps_readable_files(tmp_path, ctrl_c_reaches_children):
    """Ctrl-C, as a terminal sends it, to a `flipbench run` subprocess."""
    command = [sys.executable, "-m", "flipbench.cli", "run", str(DAM_BREAK_2D), "--solver", "python",
               "--out", str(tmp_path), *SMALL_ARGS, "--set", "time.end=5"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "CI": "true"})
    table = tmp_path / "dam_break_2d" / "python" / "metrics.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not table.is_file() or len(table.read_text().splitlines()) < 3):
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 2, err
    assert "interrupted" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "dam_break_2d" / "python" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    rows = pd.read_csv(table)
    assert len(rows) >= 2 and rows["time"].iloc[-1] < 5
    last = meshio.read(table.parent / f"particles_{len(rows) - 1:05d}.vtu")
    assert len(last.points) == 1600
