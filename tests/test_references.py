"""Reference comparisons on synthetic runs (no solver, no jax, no OpenFOAM needed).

Each test builds a metrics table whose error against a data set is known by
construction and asserts the table reports exactly that.
"""

from __future__ import annotations

import json
import math
import typing
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from flipbench import checks
from flipbench.cases import load_case
from flipbench.cli import main
from flipbench.metrics import front_x, gauge_column, solid_mask
from flipbench.references import (
    EVALUATORS,
    dam_break,
    data,
    errors,
    evaluate_reference,
    evaluate_reference_checks,
    evaluate_references,
    hydrostatic,
    judge_reference,
    openfoam,
    read_reference_csv,
    reference_dir,
    taylor_green,
)
from flipbench.schema import ReferenceCheck, ReferenceName

ROOT = Path(__file__).resolve().parents[1]

A, HEIGHT, G, TANK = 0.146, 0.292, 9.81, 0.584
N = math.sqrt(HEIGHT / A)
TO_T = N * math.sqrt(G / A)  # Martin & Moyce T per second
TO_TAU = math.sqrt(G / A)


@pytest.fixture(scope="module")
def dam_case():
    return load_case(ROOT / "cases" / "dam_break_2d").case


def dam_run(front_Z, height_H=lambda tau: np.ones_like(tau), t_end=0.3, dt=0.001):
    """metrics columns of a run whose front is Z(T) and residual height H(tau).

    The output times include every data time, so a run through the data points is exact there.
    """
    data_times = np.concatenate([data.martin_moyce_front()["T"] / TO_T, data.martin_moyce_height()["tau"] / TO_TAU])
    t = np.arange(0.0, t_end + dt / 2, dt)
    t = np.unique(np.concatenate([t, data_times[data_times <= t[-1]]]))
    front = np.minimum(front_Z(t * TO_T) * A, TANK)
    return pd.DataFrame({"time": t, "front_x": front, "column_height": height_H(t * TO_TAU) * HEIGHT})


def through(table, x, y):
    """The piecewise-linear curve through a data set's points (exact at every data time)."""
    xs, ys = table[x].to_numpy(), table[y].to_numpy()
    return lambda s: np.interp(s, xs, ys)


# --------------------------------------------------------------------------- data files


@pytest.mark.parametrize("name, rows, columns, citation", [
    ("martin_moyce_1952_front.csv", 15, ["T", "Z"], "doi:10.1098/rsta.1952.0006"),
    ("martin_moyce_1952_height.csv", 17, ["tau", "H"], "doi:10.1098/rsta.1952.0006"),
    ("lobovsky_2014_water_levels.csv", 590, ["T", "h_H1_2", "h_H2_3", "h_H3_3", "h_H4_4"],
     "doi:10.1016/j.jfluidstructs.2014.03.009"),
])
def test_reference_files_keep_their_provenance_and_rows(name, rows, columns, citation):
    stored = read_reference_csv(reference_dir() / name)
    assert any(citation in line for line in stored.header)
    assert any("Found in" in line for line in stored.header)
    assert len(stored.table) == rows
    assert set(columns) <= set(stored.table.columns)


def test_missing_reference_file_is_reported_not_raised(dam_case, monkeypatch, tmp_path):
    run = dam_run(lambda T: 1 + T)
    monkeypatch.setenv("FLIPBENCH_REFERENCE_DIR", str(tmp_path))
    rows = evaluate_reference("martin_moyce_1952_front", dam_case, run)
    assert rows[0].points == 0 and "not found" in rows[0].metric


# --------------------------------------------------------------------------- Martin & Moyce


def test_run_through_martin_moyce_points_has_zero_front_and_height_error(dam_case):
    front = through(data.martin_moyce_front(), "T", "Z")
    height = through(data.martin_moyce_height(), "tau", "H")
    run = dam_run(front, height)
    for name in ("martin_moyce_1952_front", "martin_moyce_1952_height"):
        (row,) = evaluate_reference(name, dam_case, run)
        assert row.points > 5
        assert row.rms < 1e-9 and row.max < 1e-9


def test_front_offset_shows_as_rms_max_and_bias_in_Z(dam_case):
    front = through(data.martin_moyce_front(), "T", "Z")
    (row,) = dam_break.martin_moyce_front(dam_case, dam_run(lambda T: front(T) + 0.1))
    assert row.rms == pytest.approx(0.1, abs=1e-9)
    assert row.max == pytest.approx(0.1, abs=1e-9)
    assert row.bias == pytest.approx(0.1, abs=1e-9)


def test_a_run_late_in_time_keeps_its_raw_error_and_reports_the_shift_that_removes_it(dam_case):
    """The run is the Martin & Moyce curve 0.175 late in T: the judged RMS is the raw one; the
    reported best shift is +0.175 (data times moved later) with an RMS of ~0 after it."""
    front = through(data.martin_moyce_front(), "T", "Z")
    raw_front = lambda T: front(T - 0.175)
    (row,) = dam_break.martin_moyce_front(dam_case, dam_run(raw_front))
    (aligned,) = dam_break.martin_moyce_front(dam_case, dam_run(front))
    assert row.rms > 0.05 and aligned.rms < 1e-9
    assert row.best_shift == pytest.approx(0.175, abs=0.0026)  # the search step is 0.0025
    assert row.rms_shifted < 0.01 * row.rms


def test_best_shift_never_moves_data_outside_the_run():
    t, y = np.array([0.5, 1.0]), np.array([1.0, 2.0])
    shift, rms = errors.best_time_shift(t, y, np.array([0.0, 1.2]), np.array([0.0, 2.4]))
    assert -0.5 <= shift <= 0.2 and math.isfinite(rms)
    assert all(map(math.isnan, errors.best_time_shift(t, y, np.array([0.6, 0.7]), np.array([1.0, 1.0]))))


def test_front_uses_no_data_beyond_the_far_wall(dam_case):
    """Z = 4.11 (T = 3.33) lies beyond this tank's far wall (Z = 4): it is never compared."""
    slow = dam_run(lambda T: 1 + 0.5 * T, t_end=0.3)
    (row,) = dam_break.martin_moyce_front(dam_case, slow)
    table = data.martin_moyce_front()
    assert row.points == int((table["Z"] < TANK / A).sum()) == 14
    assert row.window_end == pytest.approx(3.11)


def test_front_window_ends_when_the_run_front_reaches_the_far_wall(dam_case):
    fast = dam_run(lambda T: 1 + 2 * T)  # Ritter: reaches Z = 4 at T = 1.5
    (row,) = dam_break.martin_moyce_front(dam_case, fast)
    table = data.martin_moyce_front()
    assert row.points == int((table["T"] < 1.5).sum())
    assert row.window_end < 1.5


def test_run_is_never_extrapolated_past_its_end(dam_case):
    short = dam_run(lambda T: 1 + T, t_end=0.1)  # T_end = 1.16
    (row,) = dam_break.martin_moyce_front(dam_case, short)
    assert row.points == int((data.martin_moyce_front()["T"] <= 0.1 * TO_T).sum()) == 2


def test_height_uses_tau_without_n_and_H_over_n2a(dam_case):
    """A residual height equal to the data in tau = t sqrt(g/a) is exact; in T it would not be."""
    height = through(data.martin_moyce_height(), "tau", "H")
    exact = dam_run(lambda T: 1 + T, height)
    in_T = dam_run(lambda T: 1 + T, lambda tau: height(tau * N))
    assert dam_break.martin_moyce_height(dam_case, exact)[0].rms < 1e-9
    assert dam_break.martin_moyce_height(dam_case, in_T)[0].rms > 0.05


def test_ritter_front_is_exact_for_1_plus_2T_inside_the_tank(dam_case):
    (row,) = dam_break.ritter_front(dam_case, dam_run(lambda T: 1 + 2 * T))
    assert row.rms < 1e-9 and row.points > 10
    assert row.window_end < (TANK / A - 1) / 2


def test_ritter_bias_is_negative_for_a_slower_front(dam_case):
    (row,) = dam_break.ritter_front(dam_case, dam_run(lambda T: 1 + 1.5 * T))
    assert row.bias < 0 and row.max == pytest.approx(0.5 * row.window_end, rel=1e-6)


def test_dam_references_do_not_apply_with_an_obstacle():
    case = load_case(ROOT / "cases" / "dam_break_obstacle").case
    run = dam_run(lambda T: 1 + T)
    assert dam_break.martin_moyce_front(case, run) == []
    assert dam_break.ritter_front(case, run) == []


# --------------------------------------------------------------------------- Lobovsky


def lobovsky_run(case, shift=None):
    table = data.lobovsky_levels()
    t = np.arange(0.0, case.time.end + 1e-9, 0.005)
    T = t * math.sqrt(G / case.measurements.dam.height)
    run = {"time": t, "front_x": np.full_like(t, 0.6), "column_height": np.full_like(t, 0.3)}
    for x, column in dam_break.lobovsky_gauges(case):
        level = np.interp(T, table["T"], table[column])
        run[gauge_column(x)] = (level + (shift or {}).get(column, 0.0)) * case.measurements.dam.height
    return pd.DataFrame(run)


def test_each_lobovsky_gauge_gets_its_own_row_and_error():
    case = load_case(ROOT / "cases" / "dam_break_lobovsky").case
    assert len(dam_break.lobovsky_gauges(case)) == 4
    rows = dam_break.lobovsky_levels(case, lobovsky_run(case, {"h_H3_3": 0.05}))
    assert len(rows) == 4
    by_column = {r.metric.split("(")[-1].rstrip(")"): r for r in rows}
    # Interpolating the run (5 ms apart) back onto the data leaves a small error where the data are curved.
    for column in ("h_H1_2", "h_H2_3", "h_H4_4"):
        assert by_column[column].rms < 0.01
    assert by_column["h_H3_3"].rms == pytest.approx(0.05, abs=0.01)
    assert all(r.window_end <= case.time.end * math.sqrt(G / 0.3) for r in rows)


# --------------------------------------------------------------------------- Taylor-Green


@pytest.fixture(scope="module")
def tg_case():
    return load_case(ROOT / "cases" / "taylor_green_box").case


def tg_run(case, ratio):
    t = np.arange(0.0, case.time.end + 1e-9, case.time.output_every)
    return pd.DataFrame({"time": t, "kinetic_energy": 123.0 * ratio(t)})


def test_analytic_decay_has_zero_energy_error(tg_case):
    nu = tg_case.physics.viscosity
    (row,) = taylor_green.taylor_green_energy(tg_case, tg_run(tg_case, lambda t: np.exp(-4 * nu * t)))
    assert row.rms < 1e-12 and row.points == 41


def test_half_the_decay_rate_gives_the_known_energy_error(tg_case):
    nu, end = tg_case.physics.viscosity, tg_case.time.end
    (row,) = taylor_green.taylor_green_energy(tg_case, tg_run(tg_case, lambda t: np.exp(-2 * nu * t)))
    assert row.max == pytest.approx(math.exp(-2 * nu * end) - math.exp(-4 * nu * end), rel=1e-9)
    assert row.bias > 0


def test_stored_jaxcfd_curve_follows_the_analytic_decay(tg_case):
    nu = tg_case.physics.viscosity
    (row,) = taylor_green.jaxcfd_taylor_green_energy(tg_case, tg_run(tg_case, lambda t: np.exp(-4 * nu * t)))
    assert row.points == 41
    assert row.max < 1e-4  # jax-cfd with linear convection is within 5e-5 of exp(-4 nu t)


def test_jaxcfd_provenance_names_versions_and_command(tg_case):
    stored = json.loads((reference_dir() / "jaxcfd" / f"{tg_case.name}.json").read_text())
    assert stored["versions"]["jax-cfd"] == "0.2.1" and stored["versions"]["jax"] == "0.5.3"
    assert stored["command"].startswith("flipbench reference jaxcfd")
    assert stored["cells"] == [2 * tg_case.cells[0]] * 2


# --------------------------------------------------------------------------- hydrostatic


@pytest.fixture(scope="module")
def tank_case():
    return load_case(ROOT / "cases" / "hydrostatic_tank").case


def still_tank(case, surface_cells):
    """cell_type and pressure of 8 fluid rows under air, p zero `surface_cells` above the top."""
    nx, ny, nz = case.cells
    h, rho_g = case.cell_size, case.physics.density * 9.81
    cell_type = np.zeros((nx, ny, nz), dtype=np.uint8)
    cell_type[:, :8, :] = 1
    y = (np.arange(ny) + 0.5) * h
    pressure = np.where(cell_type == 1, rho_g * ((8 - 1 + surface_cells) * h - y)[None, :, None], 0.0)
    return pressure, cell_type


def test_method_surface_pressure_is_exact_and_physical_surface_is_half_a_cell_off(tank_case):
    checked, info = hydrostatic.hydrostatic_rows(tank_case, *still_tank(tank_case, 1.5))
    assert checked.checked and not info.checked
    assert checked.rms < 1e-12
    assert info.rms == pytest.approx(0.5 / 8, rel=1e-9)  # (h/2) / D with D = 8 cells


def test_hydrostatic_pressure_against_the_physical_level_fails_the_method_row(tank_case):
    checked, _ = hydrostatic.hydrostatic_rows(tank_case, *still_tank(tank_case, 1.0))
    assert checked.rms == pytest.approx(0.5 / 8, rel=1e-9)


# --------------------------------------------------------------------------- checks


def test_every_reference_name_has_an_evaluator_registered_with_the_checks():
    names = set(typing.get_args(ReferenceName))
    assert names == set(EVALUATORS)
    assert names <= set(checks.REFERENCE_CHECKS)


def test_judge_fails_on_rms_on_max_and_on_no_points(dam_case):
    front = through(data.martin_moyce_front(), "T", "Z")
    rows = dam_break.martin_moyce_front(dam_case, dam_run(lambda T: front(T) + 0.1))
    assert judge_reference("martin_moyce_1952_front", rows, ReferenceCheck(rms_max=0.11)).passed is True
    assert judge_reference("martin_moyce_1952_front", rows, ReferenceCheck(rms_max=0.09)).passed is False
    assert judge_reference("martin_moyce_1952_front", rows, ReferenceCheck(rms_max=0.2, max_max=0.05)).passed is False
    empty = dam_break.martin_moyce_front(dam_case, dam_run(lambda T: 1 + T, t_end=0.01))
    assert empty[0].points == 0
    assert judge_reference("martin_moyce_1952_front", empty, ReferenceCheck(rms_max=1.0)).passed is False


def test_reference_that_does_not_apply_is_not_evaluated_rather_than_passed():
    case = load_case(ROOT / "cases" / "dam_break_obstacle").case
    rows = evaluate_reference("martin_moyce_1952_front", case, dam_run(lambda T: 1 + T))
    assert judge_reference("martin_moyce_1952_front", rows, ReferenceCheck(rms_max=1.0)).passed is None


def test_reference_checks_read_a_run_folder(dam_case, tmp_path):
    case = dam_case.model_copy(update={"checks": dam_case.checks.model_copy(update={"references": {
        "martin_moyce_1952_front": ReferenceCheck(rms_max=0.15),
        "martin_moyce_1952_height": ReferenceCheck(rms_max=0.05)}})})
    (tmp_path / "case.json").write_text(json.dumps(case.model_dump(mode="json", by_alias=True)))
    front = through(data.martin_moyce_front(), "T", "Z")
    dam_run(lambda T: front(T) + 0.1).to_csv(tmp_path / "metrics.csv", index=False)
    results = {r.name: r for r in evaluate_reference_checks(tmp_path)}
    assert results["reference:martin_moyce_1952_front"].passed is True
    assert results["reference:martin_moyce_1952_height"].passed is False  # H stays 1


def test_error_table_has_one_row_per_applicable_reference(dam_case):
    table = evaluate_references(dam_case, dam_run(lambda T: 1 + T))
    assert list(table["reference"]) == ["martin_moyce_1952_front", "martin_moyce_1952_height", "ritter_front"]
    assert {"rms", "max", "points", "window_start", "window_end"} <= set(table.columns)


# --------------------------------------------------------------------------- OpenFOAM case writer


def test_openfoam_grid_cuts_out_the_harness_solid_cells():
    case = load_case(ROOT / "cases" / "dam_break_obstacle").case
    grid = openfoam.foam_grid(case, case.cells[0])
    assert grid.solid.sum() > 0
    assert np.array_equal(grid.solid, solid_mask(case)[:, :, 0])
    xs, ys, kept = openfoam.blocks(grid)
    covered = np.zeros_like(grid.solid)
    for a, b in kept:
        covered[xs[a]:xs[a + 1], ys[b]:ys[b + 1]] = True
    assert np.array_equal(covered, ~grid.solid)


def test_openfoam_default_mesh_is_the_measured_7744_cells(dam_case):
    assert openfoam.default_cells_x(dam_case) == 88


def test_openfoam_fields_are_read_uniform_and_nonuniform(tmp_path):
    path = tmp_path / "alpha.water"
    path.write_text("FoamFile {}\ninternalField   nonuniform List<scalar> \n3\n(\n1\n0.5\n0\n)\n;\n")
    assert openfoam.read_internal_field(path, 3).tolist() == [1.0, 0.5, 0.0]
    path.write_text("internalField   nonuniform List<vector> 2((0 1 2) (3 4 5));\n")
    assert openfoam.read_internal_field(path, 2).tolist() == [[0, 1, 2], [3, 4, 5]]
    path.write_text("internalField   uniform 0;\n")
    assert openfoam.read_internal_field(path, 4).tolist() == [0.0] * 4


def test_openfoam_front_uses_the_harness_definition(dam_case):
    grid = openfoam.foam_grid(dam_case, 8)
    h = grid.h
    centres = np.array([[(i + 0.5) * h, (j + 0.5) * h, 0] for j in range(8) for i in range(8)])
    alpha = np.where((centres[:, 0] < 3 * h) & (centres[:, 1] < h), 1.0, 0.0)
    alpha[5] = 0.6  # a wet cell beyond a dry one: not part of the contiguous front
    on_grid = openfoam.alpha_on_grid(alpha, centres, grid)
    assert front_x(on_grid, openfoam.grid_case(dam_case, grid)) == pytest.approx(3 * h)
    alpha[3:5], alpha[5] = 0.25, 0.0  # a layer a quarter of a cell deep (alpha >= 0.5 ended at 3 h)
    on_grid = openfoam.alpha_on_grid(alpha, centres, grid)
    assert front_x(on_grid, openfoam.grid_case(dam_case, grid)) == pytest.approx(5 * h)


def test_openfoam_missing_is_one_line_exit_2(monkeypatch, capsys):
    monkeypatch.setenv("PATH", "/nonexistent")
    assert main(["reference", "openfoam", "dam_break_2d"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "OpenFOAM not found" in err[0]


def test_jaxcfd_missing_is_one_line_exit_2(monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "jax_cfd", None)
    monkeypatch.setitem(sys.modules, "jax_cfd.base", None)
    assert main(["reference", "jaxcfd", "taylor_green_box", "--out", "/nonexistent"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "jax-cfd is not installed" in err[0]


def test_interfoam_rows_are_info_only_and_zero_for_the_same_series(dam_case):
    foam = dam_run(lambda T: 1 + 1.2 * T)
    rows = dam_break.interfoam_rows(dam_case, foam, foam)
    assert [r.checked for r in rows] == [False, False]
    assert all(r.rms < 1e-12 and r.points > 10 for r in rows)
    ahead = dam_break.interfoam_rows(dam_case, dam_run(lambda T: 1.05 + 1.2 * T), foam)
    assert ahead[0].bias == pytest.approx(0.05, abs=1e-9)


# --------------------------------------------------------------------------- flipbench validate


def _run_folder(tmp_path, case, metrics):
    """A completed run folder holding `metrics` (the other columns empty) and its summary's commit."""
    from flipbench.cases import case_hash
    from flipbench.runner import METRICS_COLUMNS, STEPS_COLUMNS

    folder = tmp_path / case.name / "python"
    folder.mkdir(parents=True)
    (folder / "case.json").write_text(json.dumps(case.model_dump(mode="json", by_alias=True)))
    metrics = metrics.assign(step=range(len(metrics)))
    for column in METRICS_COLUMNS:
        if column not in metrics:
            metrics[column] = float("nan")
    metrics.to_csv(folder / "metrics.csv", index=False)
    (folder / "steps.csv").write_text(",".join(STEPS_COLUMNS) + "\n")
    (folder / "summary.json").write_text(json.dumps({
        "status": "completed", "case_hash": case_hash(case), "outputs": len(metrics), "steps": 0,
        "tables": {"metrics.csv": {"rows": len(metrics)}, "steps.csv": {"rows": 0}}}))
    return folder


def test_validate_exit_codes_follow_the_case_tolerances(dam_case, tmp_path, capsys):
    front = through(data.martin_moyce_front(), "T", "Z")
    height = through(data.martin_moyce_height(), "tau", "H")
    good = _run_folder(tmp_path / "good", dam_case, dam_run(lambda T: front(T) + 0.1, height))
    bad = _run_folder(tmp_path / "bad", dam_case, dam_run(lambda T: front(T) + 0.5, height))
    case_file = str(ROOT / "cases" / "dam_break_2d")
    assert main(["validate", case_file, "--solver", "python", "--run", str(good)]) == 0
    assert (good / "validation.json").is_file() and (good / "validation.png").is_file()
    stored = json.loads((good / "validation.json").read_text())
    assert stored["passed"] is True and stored["time_shift"] is None
    assert main(["validate", case_file, "--solver", "python", "--run", str(tmp_path / "bad")]) == 1
    assert json.loads((bad / "validation.json").read_text())["passed"] is False
    capsys.readouterr()
    assert main(["validate", case_file, "--solver", "python", "--run", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no run folder" in err[0]
