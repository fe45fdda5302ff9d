"""Hard cases stay numerically stable (docs/method.md "Stability").

The stress library under cases/stress is the list of docs/method.md "Stability", each case
says what it stresses, and every case run on every solver keeps the
invariants of stability.py at every step: finite state, exact particle
count, every particle inside, energy growth within 1 %, volume drift within
the case's bound, dt never above the CFL limit. The invariants themselves are
tested on synthetic tables first, so a silent checker cannot pass a run.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from flipbench import metrics, stability
from flipbench.cases import find_cases, load_case
from flipbench.seeding import seed_particles
from flipbench.solver_api import make_solver

ROOT = Path(__file__).resolve().parents[1]
STRESS = ROOT / "cases" / "stress"
STRESS_CASES = {p.parent.name: p for p in find_cases(STRESS)}
DESIGNED = {"packed_8x", "jet_into_wall", "dt_above_cfl", "one_cell", "single_particle", "empty_domain",
            "full_box", "tiny_grid", "anisotropic_x", "anisotropic_y"}


def _case(name: str):
    return load_case(STRESS_CASES[name]).case


# --------------------------------------------------------------------------- the library


def test_stress_library_is_the_designed_set():
    assert set(STRESS_CASES) == DESIGNED


def test_every_stress_case_passes_flipbench_check():
    result = subprocess.run([sys.executable, "-m", "flipbench.cli", "check", str(STRESS)],
                            check=False, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert len(result.stdout.splitlines()) == len(DESIGNED)


@pytest.mark.parametrize("name", sorted(DESIGNED))
def test_stress_case_runs_a_fixed_number_of_steps_with_the_stability_checks(name):
    case = _case(name)
    assert case.time.max_steps is not None
    assert case.checks.particle_count == "exact"
    assert case.checks.energy_growth_max == 0.01
    assert case.checks.volume_drift_max is not None
    assert (STRESS_CASES[name].parent / "README.md").is_file()


def _cell_counts(case) -> np.ndarray:
    return metrics.particle_counts(seed_particles(case).positions, case)


def test_packed_blob_starts_8x_over_rest_density():
    case = _case("packed_8x")
    counts = _cell_counts(case)
    assert set(np.unique(counts[counts > 0])) == {8 * case.particles_per_cell}


def test_one_cell_case_puts_every_particle_in_one_cell():
    counts = _cell_counts(_case("one_cell"))
    assert np.count_nonzero(counts) == 1 and counts.max() > 1


def test_single_particle_and_empty_domain_seed_one_and_zero_particles():
    assert seed_particles(_case("single_particle")).count == 1
    assert seed_particles(_case("empty_domain")).count == 0


def test_full_box_fluid_touches_every_wall():
    case = _case("full_box")
    (shape,) = case.fluid
    assert shape.box.min == (0.0, 0.0, 0.0) and shape.box.max == case.domain.size
    counts = _cell_counts(case)
    assert np.all(counts == case.particles_per_cell)


def test_tiny_and_anisotropic_grids_are_tiny_and_anisotropic():
    assert math.prod(_case("tiny_grid").cells) <= 4
    for name in ("anisotropic_x", "anisotropic_y"):
        cells = _case(name).cells
        assert max(cells) / min(cells) >= 32


def test_dt_case_allows_a_step_far_above_the_cfl_limit():
    case = _case("dt_above_cfl")
    speed = metrics.max_speed(seed_particles(case).velocities)
    cfl_dt = case.time.cfl * case.cell_size / speed
    assert case.time.dt_max >= 100 * cfl_dt
    assert case.time.output_every >= case.time.dt_max  # so only the CFL condition limits dt


def test_jet_is_fast_and_hits_a_solid_wall_within_its_steps():
    case = _case("jet_into_wall")
    (shape,), (wall,) = case.fluid, case.obstacles
    assert shape.velocity[0] * case.time.dt_max > case.cell_size  # dt_max alone would skip cells
    assert shape.box.min[1] < wall.max[1] and wall.min[1] < shape.box.max[1]  # the wall is in its path
    gap_cells = (wall.min[0] - shape.box.max[0]) / case.cell_size  # one cell per CFL step
    assert gap_cells < case.time.max_steps / 2


# --------------------------------------------------------------------------- the checker itself


def _clean_tables(case, n: int = 3):
    """A run that keeps every invariant: still particles, constant energy and volume."""
    count = seed_particles(case).count
    states = pd.DataFrame({
        "time": [0.01 * i for i in range(n)], "step": list(range(n)), "particles": count,
        "particles_outside": 0, "volume": 1e-4, "volume_drift": 0.0, "speed_max": 0.5,
        "kinetic_energy": 1.0, "potential_energy": 2.0,
    })
    steps = pd.DataFrame({"step": range(1, n), "time": [0.01 * i for i in range(1, n)],
                          "dt": 0.01, "cfl_dt": 0.02})
    return states, steps


def test_checker_passes_a_clean_run():
    case = _case("tiny_grid")
    assert stability.check_run(case, *_clean_tables(case)) == []


@pytest.mark.parametrize("column, value, check", [
    ("kinetic_energy", math.nan, "finite"),
    ("speed_max", math.inf, "finite"),
    ("particles", 15, "particle_count"),
    ("particles_outside", 1, "inside"),
    ("kinetic_energy", 1.05, "energy_growth"),  # E0 = 3: +0.05 J is 1.7 %
    ("volume_drift", -0.11, "volume_drift"),  # tiny_grid allows |drift| <= 0.1
])
def test_checker_flags_each_broken_invariant(column, value, check):
    case = _case("tiny_grid")
    states, steps = _clean_tables(case)
    states.loc[2, column] = value
    found = stability.check_run(case, states, steps)
    assert [v.check for v in found] == [check]
    assert found[0].step == 2


def test_checker_allows_energy_growth_up_to_one_percent():
    case = _case("tiny_grid")
    states, steps = _clean_tables(case)
    states.loc[2, "kinetic_energy"] = 1.0 + 0.0099 * 3.0
    assert stability.check_run(case, states, steps) == []


@pytest.mark.parametrize("dt, cfl_dt", [(0.021, 0.02), (math.nan, 0.02), (0.0, 0.02), (0.01, math.nan)])
def test_checker_flags_a_step_above_the_cfl_limit_or_not_a_number(dt, cfl_dt):
    case = _case("tiny_grid")
    states, steps = _clean_tables(case)
    steps.loc[1, ["dt", "cfl_dt"]] = [dt, cfl_dt]
    assert [v.check for v in stability.check_run(case, states, steps)] == ["cfl"]


def test_checker_recomputes_the_cfl_limit_instead_of_trusting_the_solver():
    case = _case("tiny_grid")  # h = 1 cm, cfl = 1: at 1 m/s the limit is 10 ms
    states, steps = _clean_tables(case)
    steps["max_speed"] = 1.0
    steps.loc[1, ["dt", "cfl_dt"]] = [0.015, 0.02]  # the solver claims 20 ms is allowed
    found = stability.check_run(case, states, steps)
    assert [v.check for v in found] == ["cfl"] and found[0].limit == pytest.approx(0.01)


def test_checker_accepts_dt_equal_to_an_infinite_cfl_limit():
    case = _case("empty_domain")
    states, steps = _clean_tables(case)
    states[["speed_max", "kinetic_energy", "potential_energy", "volume"]] = 0.0
    steps["cfl_dt"] = math.inf
    assert stability.check_run(case, states, steps) == []


# --------------------------------------------------------------------------- every case, every solver


#: Known solver bugs the stress cases found; strict, so a fix turns them into a failure to remove.
KNOWN_UNSTABLE: dict[tuple[str, str], str] = {}


#: C++ also on two threads: the threaded stages (tiles, bands, slabs) keep the invariants too.
SOLVER_THREADS = (("cpp", 1), ("cpp", 2), ("python", 1))


def _solver_case_params():
    for solver, threads in SOLVER_THREADS:
        for name in sorted(DESIGNED):
            reason = KNOWN_UNSTABLE.get((solver, name))
            marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
            yield pytest.param(solver, threads, name, marks=marks, id=f"{solver}-t{threads}-{name}")


@pytest.mark.parametrize("solver, threads, name", list(_solver_case_params()))
def test_stress_case_keeps_every_invariant_at_every_step(solver, threads, name):
    _assert_stable_at_every_step(solver, _case(name), threads)


def _assert_stable_at_every_step(solver: str, case, threads: int = 1) -> None:
    particles = seed_particles(case)
    watched = stability.watch(make_solver(solver, case, particles, threads=threads), case,
                              case.time.max_steps, particles.count)
    assert len(watched.steps) == case.time.max_steps
    assert watched.violations == [], "\n".join(map(str, watched.violations[:10]))


#: Stress cases with other methods switched on (the scenes of the C++ stress_test.cpp that the
#: library has no file for): the same invariants, asserted here once for both solvers.
VARIANTS = {
    "packed_8x_apic_local": ("packed_8x", ["transfer.scheme=apic", "density_correction.scope=local"]),
    "jet_into_wall_explicit_viscosity": ("jet_into_wall", [
        "effects=[gravity, pressure, viscosity]", "physics.viscosity=0.01",
        "viscosity_solver.method=explicit"]),
}


@pytest.mark.parametrize("solver, threads", SOLVER_THREADS)
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_stress_variant_keeps_every_invariant_at_every_step(solver, threads, variant):
    name, overrides = VARIANTS[variant]
    _assert_stable_at_every_step(solver, load_case(STRESS_CASES[name], overrides).case, threads)


@pytest.mark.parametrize("solver", ["cpp", "python"])
def test_dt_far_above_cfl_is_clamped_to_exactly_the_cfl_step(solver):
    case = _case("dt_above_cfl")
    particles = seed_particles(case)
    watched = stability.watch(make_solver(solver, case, particles, threads=1), case, 10, particles.count)
    limits = [stability.cfl_limit(case, speed) for speed in watched.steps["max_speed"]]
    assert np.allclose(watched.steps["dt"], limits, rtol=1e-5), "the step is not the CFL step"
    assert watched.steps["dt"].max() < case.time.dt_max / 100


@pytest.mark.parametrize("solver", ["cpp", "python"])
def test_full_box_stays_near_rest_density(solver):
    case = _case("full_box")
    particles = seed_particles(case)
    watched = stability.watch(make_solver(solver, case, particles, threads=1), case, 10, particles.count)
    assert watched.metrics["rho_max"].max() <= case.checks.density_max


@pytest.mark.parametrize("solver", ["cpp", "python"])
def test_density_correction_in_a_full_closed_box_never_concentrates_particles(solver):
    # docs/method.md, closed containers: the rhs loses its mean, so the pinned cell is no sink (it
    # was: cell (0, 0, 0) gathered ~115 of 4096 particles in 5 steps) and over-dense cells spread out.
    case = load_case(STRESS_CASES["full_box"], ["density_correction.mode=always"]).case
    particles = seed_particles(case)
    sim = make_solver(solver, case, particles, threads=1)
    sim.step()
    first_max = float(np.max(sim.density))
    assert first_max > case.density_correction.alpha  # the jittered seeding leaves cells to correct
    for _ in range(10):
        stats = sim.step()
        assert stats["dc_triggered"] and stats["dc_solve_cells"] == math.prod(case.domain.cells)
        counts = metrics.particle_counts(np.asarray(sim.positions), case)
        assert counts.max() <= 2 * case.particles_per_cell
        assert np.max(sim.density) <= first_max
    assert np.max(sim.density) < case.density_correction.alpha


def test_tube_column_really_falls_and_lands():
    case = _case("anisotropic_y")
    particles = seed_particles(case)
    solver = make_solver("cpp", case, particles, threads=1)
    watched = stability.watch(solver, case, case.time.max_steps, particles.count)
    assert watched.metrics["speed_max"].max() > 2.0  # free fall through 0.40 m reaches 2.8 m/s
    assert np.asarray(solver.positions)[:, 1].max() < 0.2  # the 0.16 m column now rests on the floor
