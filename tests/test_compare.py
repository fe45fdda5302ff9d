"""`flipbench compare`: alignment by time, tolerances, NaN rules, exit codes, cpp vs python."""

from __future__ import annotations

import json
import math
import shutil

import meshio
import pandas as pd
import pytest
from conftest import DAM_BREAK_2D, SMALL_DAM, fake_factory
from flipbench import run_comparison, runner
from flipbench.cases import load_case
from flipbench.cli import main


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory):
    """A fake-solver run of the small dam break (case tolerances: checks.compare of the case)."""
    out = tmp_path_factory.mktemp("runs")
    return runner.run_case(load_case(DAM_BREAK_2D, SMALL_DAM), "fake", out, solver_factory=fake_factory).folder


@pytest.fixture
def twin(fake_run, tmp_path):
    """A copy of the fake run whose metrics.csv a test may edit."""
    folder = tmp_path / "twin"
    shutil.copytree(fake_run, folder)
    return folder


def value_at(folder, column, row):
    return float(pd.read_csv(folder / "metrics.csv").loc[row, column])


def edit_metrics(folder, column, row, value):
    table = pd.read_csv(folder / "metrics.csv")
    table.loc[row, column] = value
    table.to_csv(folder / "metrics.csv", index=False)


def test_identical_runs_differ_by_zero_and_pass(fake_run, twin, tmp_path):
    result = run_comparison.compare_runs(fake_run, twin)
    assert result.passed and result.times == 6 and result.only_a == result.only_b == 0
    assert all(d.max_abs_diff == 0.0 for d in result.diffs)
    assert "wall_ms_median" not in {d.metric for d in result.diffs}  # timings are not compared
    assert main(["compare", str(fake_run), str(twin), "--out", str(tmp_path)]) == 0


def test_a_difference_beyond_the_case_tolerance_exits_one(fake_run, twin, tmp_path, capsys):
    edit_metrics(twin, "front_x", 3, value_at(twin, "front_x", 3) + 0.05)  # the case allows 0.03
    assert main(["compare", str(fake_run), str(twin), "--out", str(tmp_path)]) == 1
    report = json.loads((tmp_path / "compare.json").read_text())
    front = report["metrics"]["front_x"]
    assert front["passed"] is False and front["max_abs_diff"] == pytest.approx(0.05)
    assert front["time_of_max"] == pytest.approx(0.03) and front["tolerance"] == 0.03
    assert "FAIL" in capsys.readouterr().out


def test_a_difference_within_the_tolerance_passes(fake_run, twin):
    edit_metrics(twin, "front_x", 3, value_at(twin, "front_x", 3) + 0.02)
    assert run_comparison.compare_runs(fake_run, twin).passed


def test_tol_option_overrides_the_case_tolerance(fake_run, twin, tmp_path):
    edit_metrics(twin, "front_x", 3, value_at(twin, "front_x", 3) + 0.02)
    assert main(["compare", str(fake_run), str(twin), "--tol", "front_x=0.01", "--out", str(tmp_path)]) == 1
    edit_metrics(twin, "kinetic_energy", 2, 123.0)  # no tolerance: reported, cannot fail
    result = run_comparison.compare_runs(fake_run, twin, {"front_x": 0.05})
    kinetic = next(d for d in result.diffs if d.metric == "kinetic_energy")
    assert result.passed and kinetic.passed is None and kinetic.max_abs_diff > 100


def test_rows_are_aligned_by_time_not_by_position(fake_run, twin):
    table = pd.read_csv(twin / "metrics.csv")
    extra = table.iloc[[2]].assign(time=0.025, front_x=9.0)  # an extra time only B has
    pd.concat([table.iloc[::-1], extra]).to_csv(twin / "metrics.csv", index=False)
    summary = json.loads((twin / "summary.json").read_text())  # the run's commit record agrees
    summary["outputs"] = summary["tables"]["metrics.csv"]["rows"] = 7
    (twin / "summary.json").write_text(json.dumps(summary))
    result = run_comparison.compare_runs(fake_run, twin)
    assert result.times == 6 and result.only_b == 1 and result.passed
    assert next(d for d in result.diffs if d.metric == "front_x").max_abs_diff == 0.0


def test_nan_in_both_runs_is_equal_and_nan_in_one_is_a_failure(fake_run, twin):
    edit_metrics(twin, "column_height", 1, math.nan)
    column = next(d for d in run_comparison.compare_runs(fake_run, twin).diffs if d.metric == "column_height")
    assert column.max_abs_diff == math.inf and column.passed is False
    div = next(d for d in run_comparison.compare_runs(fake_run, fake_run).diffs if d.metric == "div_linf")
    assert div.max_abs_diff == 0.0  # NaN at t = 0 in both


def test_compare_csv_is_a_long_table_of_both_values(fake_run, twin, tmp_path):
    edit_metrics(twin, "volume", 5, 1.0)
    main(["compare", str(fake_run), str(twin), "--out", str(tmp_path)])
    table = pd.read_csv(tmp_path / "compare.csv")
    assert list(table.columns) == ["time", "metric", "a", "b", "diff"]
    row = table[(table["metric"] == "volume") & (table["time"] == 0.05)].iloc[0]
    assert row["b"] == 1.0 and row["diff"] == pytest.approx(abs(row["a"] - 1.0))


@pytest.mark.parametrize("args, message", [
    (["--tol", "front_x"], "expected column=value"),
    (["--tol", "front_x=-1"], "expected column=value"),
    (["--tol", "no_such_metric=1"], "no such metric"),
])
def test_bad_tolerances_exit_two_with_one_line(fake_run, twin, tmp_path, capsys, args, message):
    assert main(["compare", str(fake_run), str(twin), *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_a_folder_that_is_not_a_run_exits_two(fake_run, tmp_path, capsys):
    assert main(["compare", str(fake_run), str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_runs_without_a_common_time_exit_two(fake_run, twin, capsys):
    table = pd.read_csv(twin / "metrics.csv")
    table.assign(time=table["time"] + 0.005).to_csv(twin / "metrics.csv", index=False)
    assert main(["compare", str(fake_run), str(twin), "--out", str(twin)]) == 2
    assert "share no output time" in capsys.readouterr().err


@pytest.mark.skipif(runner.solver_problem("cpp") is not None, reason=f"{runner.solver_problem('cpp')}")
def test_cpp_and_python_agree_on_the_small_dam_break(tmp_path, capsys):
    args = ["--set", "domain.cells=[40,40,1]", "--set", "time.end=0.1", "--set", "checks.references={}"]
    assert main(["run", str(DAM_BREAK_2D), "--solver", "all", "--out", str(tmp_path), *args]) == 0
    runs = tmp_path / "dam_break_2d"
    code = main(["compare", str(runs / "cpp"), str(runs / "python"), "--out", str(tmp_path)])
    report = json.loads((tmp_path / "compare.json").read_text())
    assert code == 0, capsys.readouterr().out
    assert report["times_compared"] == 11 and report["passed"] is True
    assert report["metrics"]["particles"]["max_abs_diff"] == 0
    assert report["metrics"]["fluid_cells"]["max_abs_diff"] <= 2  # same cells, up to a few ties
    cpp_last = meshio.read(runs / "cpp" / "particles_00010.vtu")  # the C++ solver sorts by cell
    assert sorted(cpp_last.point_data["id"]) == list(range(1600))


@pytest.mark.slow
@pytest.mark.skipif(runner.solver_problem("cpp") is not None, reason=f"{runner.solver_problem('cpp')}")
def test_issue_command_runs_both_solvers_at_full_resolution_and_they_agree(tmp_path):
    """The issue's "done when": `flipbench run cases/dam_break_2d/case.yaml --solver all --set time.end=0.1`."""
    assert main(["run", str(DAM_BREAK_2D), "--solver", "all", "--set", "time.end=0.1",
                 "--out", str(tmp_path)]) == 0
    runs = tmp_path / "dam_break_2d"
    for solver in ("cpp", "python"):
        table = pd.read_csv(runs / solver / "metrics.csv")
        mesh = meshio.read(runs / solver / f"particles_{len(table) - 1:05d}.vtu")
        assert len(mesh.points) == table["particles"].iloc[-1] == 102400
    assert main(["compare", str(runs / "cpp"), str(runs / "python"), "--out", str(tmp_path)]) == 0
