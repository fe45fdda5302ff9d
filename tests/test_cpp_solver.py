"""The nanobind binding of the C++ solver: views, input checks, GIL, determinism."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from conftest import DAM_BREAK_2D, SMALL_DAM
from flipbench import _core
from flipbench.cases import load_case
from flipbench.cpp_solver import CppSolver, case_config
from flipbench.schema import Case
from flipbench.seeding import seed_particles
from flipbench.solver_api import OPTIONAL_STAGES, STAGES, StepStats
from flipbench.vocabulary import ALL_STAGES, STEP_STATS_KEYS


@pytest.fixture
def small_case(small_dam):
    return small_dam.case


@pytest.fixture
def solver(small_case):
    return CppSolver(small_case, seed_particles(small_case), threads=2)


def data_pointer(array: np.ndarray) -> int:
    return array.__array_interface__["data"][0]


VIEWS = ("positions", "velocities", "particle_ids", "density", "cell_type", "u", "v", "w", "pressure")


def test_views_have_the_staggered_shapes_and_dtypes(solver, small_case):
    nx, ny, nz = small_case.cells
    n = len(seed_particles(small_case).positions)
    solver.step()
    expected = {
        "positions": ((n, 3), np.float32), "velocities": ((n, 3), np.float32),
        "particle_ids": ((n,), np.uint32), "density": ((nx, ny, nz), np.float32),
        "cell_type": ((nx, ny, nz), np.uint8), "pressure": ((nx, ny, nz), np.float32),
        "u": ((nx + 1, ny, nz), np.float32), "v": ((nx, ny + 1, nz), np.float32),
        "w": ((nx, ny, nz + 1), np.float32),
    }
    for name, (shape, dtype) in expected.items():
        view = getattr(solver, name)
        assert view.shape == shape, name
        assert view.dtype == dtype, name


def test_views_are_read_only(solver):
    for name in VIEWS:
        view = getattr(solver, name)
        assert not view.flags.writeable, name
        with pytest.raises(ValueError):
            view[0] = 0


def test_views_are_zero_copy_and_follow_the_state(solver):
    before = {name: data_pointer(getattr(solver, name)) for name in VIEWS}
    kept = solver.positions
    first = kept.copy()
    solver.advance_to(0.02)
    for name in VIEWS:
        assert data_pointer(getattr(solver, name)) == before[name], f"{name} moved"
    assert not np.array_equal(kept, first), "a kept view shows the current positions"
    assert np.shares_memory(kept, solver.positions)


def test_a_view_keeps_the_solver_alive(small_case):
    s = CppSolver(small_case, seed_particles(small_case), threads=1)
    s.step()
    positions, expected = s.positions, s.positions.copy()
    del s
    assert np.array_equal(positions, expected)


def test_grid_views_are_indexed_i_j_k(solver, small_case):
    """cell_type[i, j, k] is the cell at x = (i + 0.5) h: the dam column fills the low-x, low-y corner."""
    solver.step()
    h = small_case.cell_size
    column = small_case.fluid[0].box
    types = solver.cell_type
    i_inside, j_inside = int(0.5 * column.max[0] / h), int(0.5 * column.max[1] / h)
    assert types[i_inside, j_inside, 0] == 1
    assert types[types.shape[0] - 1, types.shape[1] - 1, 0] == 0


def _bad(case, positions, velocities, match):
    with pytest.raises(ValueError, match=match):
        _core.Solver(case_config(case), positions, velocities, 1)


def test_bad_arrays_are_refused_with_a_clear_value_error(small_case):
    p = seed_particles(small_case)
    x, v = p.positions, p.velocities
    _bad(small_case, x.astype(np.float64), v, "positions must have dtype float32")
    _bad(small_case, x, v.astype(np.float16), "velocities must have dtype float32")
    _bad(small_case, x[:, :2].copy(), v, r"positions must have shape \(N, 3\)")
    _bad(small_case, x.reshape(-1), v, r"positions must have shape \(N, 3\)")
    _bad(small_case, x, v[:-1], "same number of rows")
    _bad(small_case, x.tolist(), v, "positions must be a NumPy array")
    nan_v = v.copy()
    nan_v[3, 1] = np.nan
    _bad(small_case, x, nan_v, "non-finite")
    inf_x = x.copy()
    inf_x[0, 0] = np.inf
    _bad(small_case, inf_x, v, "non-finite")
    outside = x.copy()
    outside[5, 1] = 2.0
    _bad(small_case, outside, v, "outside the domain")


def test_bad_config_is_refused_with_a_clear_value_error(small_case):
    p = seed_particles(small_case)
    config = case_config(small_case)
    del config["h"]
    with pytest.raises(ValueError, match="missing 'h'"):
        _core.Solver(config, p.positions, p.velocities, 1)
    config = case_config(small_case) | {"transfer": {"scheme": "sph", "flip_ratio": 0.95}}
    with pytest.raises(ValueError, match="unknown Transfer 'sph'"):
        _core.Solver(config, p.positions, p.velocities, 1)


def test_core_stages_and_stats_are_the_vocabulary():
    """stage_list.hpp's order and names, stats.hpp's keys: the ones of flipbench.vocabulary."""
    assert tuple(_core.stage_names()) == ALL_STAGES
    case = load_case(DAM_BREAK_2D, SMALL_DAM).case
    p = seed_particles(case)
    stats = _core.Solver(case_config(case), p.positions, p.velocities, 1).step()
    assert tuple(stats) == ("stage_ns", *(k for k in STEP_STATS_KEYS if k != "stage_ns"))


def test_core_defaults_are_the_schema_defaults():
    """Config{}'s defaults (config.hpp) agree with the case schema's, section by section."""
    case = Case.model_validate({"schema": 1, "name": "defaults", "domain": {"size": [1, 1, 1], "cells": [4, 4, 4]}})
    expected = case_config(case)
    for key in ("cells", "h", "obstacles"):
        del expected[key]
    del expected["time"]["max_steps"]  # the harness's stop rule, not the core's
    assert _core.default_config() == expected


def test_strided_input_arrays_are_read_correctly(small_case):
    p = seed_particles(small_case)
    fortran = np.asfortranarray(p.positions)
    a = CppSolver(small_case, p, threads=1)
    b = _core.Solver(case_config(small_case), fortran, p.velocities, 1)
    assert np.array_equal(a.positions, b.positions)


def test_step_returns_every_step_stats_key(solver):
    stats = solver.step()
    assert set(stats) == set(StepStats.__annotations__)
    assert set(stats["stage_ns"]) <= set(STAGES) | set(OPTIONAL_STAGES)
    assert "density_correction" not in stats["stage_ns"]  # not in the case's effects
    assert all(isinstance(ns, int) and ns >= 0 for ns in stats["stage_ns"].values())
    assert stats["step"] == 1 and stats["time"] == pytest.approx(stats["dt"])


def test_advance_to_lands_exactly_on_the_target(solver):
    taken = solver.advance_to(0.0137)
    assert solver.time == 0.0137
    assert taken[-1]["time"] == 0.0137
    assert solver.steps == len(taken)


def test_run_stage_reruns_one_stage_and_refuses_unknown_or_absent_ones(solver):
    solver.step()
    for name in ("p2g", "g2p", "pressure", "density_estimate", "advect"):
        assert solver.run_stage(name) > 0
    with pytest.raises(ValueError, match="unknown stage"):
        solver.run_stage("render")
    with pytest.raises(ValueError, match="not enabled"):
        solver.run_stage("density_correction")


def test_particles_are_a_permutation_of_the_input_after_steps(solver, small_case):
    solver.advance_to(0.02)
    ids = np.asarray(solver.particle_ids)
    assert np.array_equal(np.sort(ids), np.arange(len(seed_particles(small_case).positions)))


def test_gil_is_released_during_steps(small_case):
    s = CppSolver(small_case, seed_particles(small_case), threads=1)
    window = {}

    def work():
        window["start"] = time.perf_counter()
        s.advance_to(0.05)
        window["end"] = time.perf_counter()

    worker = threading.Thread(target=work)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    inside = [t for t in ticks if window["start"] < t < window["end"]]
    assert window["end"] - window["start"] > 0.01
    assert len(inside) > 100, "the main thread never ran while the solver stepped"


def test_a_second_thread_cannot_step_a_solver_that_is_running(small_case):
    s = CppSolver(small_case, seed_particles(small_case), threads=1)
    started, errors = threading.Event(), []

    def work():
        started.set()
        try:
            s.advance_to(2.0)  # ~1000 steps: far longer than the main thread's 50 ms wait
        except RuntimeError as exc:  # only if the main thread got in first
            errors.append(exc)

    worker = threading.Thread(target=work)
    worker.start()
    started.wait()
    time.sleep(0.05)
    with pytest.raises(RuntimeError, match="already running in another thread"):
        s.step()
    worker.join()
    assert not errors and s.time == 2.0


def _run(case, threads, steps):
    s = CppSolver(case, seed_particles(case), threads=threads)
    for _ in range(steps):
        s.step()
    return [np.array(getattr(s, name)) for name in VIEWS]


def test_fixed_thread_count_gives_bit_identical_results(small_case):
    for a, b in zip(_run(small_case, 2, 15), _run(small_case, 2, 15)):
        assert np.array_equal(a, b)


def test_one_and_two_threads_give_bit_identical_results(small_case):
    for a, b in zip(_run(small_case, 1, 15), _run(small_case, 2, 15)):
        assert np.array_equal(a, b)


def test_unstable_step_raises_instead_of_blowing_up(small_case):
    case = load_case(DAM_BREAK_2D, SMALL_DAM + ["time.dt_min=0.001", "fluid.0.velocity=[80, 0, 0]"]).case
    s = CppSolver(case, seed_particles(case), threads=1)
    with pytest.raises(RuntimeError, match="below dt_min"):
        s.step()
    assert s.steps == 0


def test_threads_setting_is_honoured_and_checked(solver):
    solver.threads = 1
    assert solver.threads == 1
    with pytest.raises(ValueError):
        solver.threads = 0


BENCH_KEYS = {"case", "solver", "threads", "steps", "particles", "median_ms", "min_ms", "max_ms", "stages",
              "iqr_ms", "std_ms", "stage_stats",
              "machine", "commit"}


def test_bench_prints_and_writes_one_json_object(tmp_path, capsys):
    from flipbench.cli import main

    out = tmp_path / "bench.json"
    overrides = [a for item in SMALL_DAM for a in ("--set", item)]
    code = main(["bench", str(DAM_BREAK_2D), "--solver", "cpp", "--steps", "4", "--warmup", "1",
                 "--threads", "2", *overrides, "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())
    assert BENCH_KEYS <= set(result)
    assert result["steps"] == 4 and result["threads"] == 2 and result["solver"] == "cpp"
    assert result["min_ms"] <= result["median_ms"] <= result["max_ms"]
    assert set(result["stages"]) == {"density_estimate", "p2g", "forces", "pressure", "extrapolate", "g2p",
                                     "advect"}
    assert result["machine"]["cores"] >= 1 and result["machine"]["cpu"]
    assert "median" in capsys.readouterr().out


def test_bench_refuses_bad_input_with_one_line(tmp_path, capsys):
    from flipbench.cli import main

    assert main(["bench", str(DAM_BREAK_2D), "--steps", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--steps" in err[0]
    assert main(["bench", str(DAM_BREAK_2D), "--set", "domain.cells=[0,1,1]"]) == 2


DENSE_BLOB = DAM_BREAK_2D.parents[1] / "dense_blob" / "case.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["off", "always", "adaptive"])
def test_dense_blob_runs_two_seconds_in_every_density_mode(mode):
    """No NaN, exact particle count; with the correction on, the density ends under checks.density_max."""
    case = load_case(DENSE_BLOB, [f"density_correction.mode={mode}"]).case
    particles = seed_particles(case)
    s = CppSolver(case, particles, threads=2)
    taken = s.advance_to(2.0)
    assert s.time == 2.0
    assert len(s.positions) == particles.count
    assert np.array_equal(np.sort(s.particle_ids), np.arange(particles.count))
    assert np.isfinite(s.positions).all() and np.isfinite(s.velocities).all()
    size = np.asarray(case.domain.size, dtype=np.float32)
    assert (s.positions > 0).all() and (s.positions < size).all()
    s.run_stage("density_estimate")  # the density of the final positions
    final_max = float(s.density.max())
    print(f"{mode}: {len(taken)} steps, correction ran in {sum(t['dc_triggered'] for t in taken)}, "
          f"final max rho/rho0 {final_max:.3f}")
    if mode != "off":
        assert final_max < case.checks.density_max
