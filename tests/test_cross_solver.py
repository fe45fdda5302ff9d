"""The C++ and the NumPy solver agree (issue 4, item 4).

Both start from the harness's identical float32 particles. The C++ solver
stores float32 (float64 reductions), the NumPy solver float64, so agreement is
limited by float32 round-off, well below the tolerances here.

- pic transfer, euler advection, tight solver tolerances: after 1 and after 10
  steps, positions (matched row by row through `particle_ids`), cell densities
  (the `density` views) and pressures agree to 1e-4, each measured as
  max|a - b| / max|b| over the array (relative to the field's scale, so cells
  where a field is ~0 do not divide by ~0).
- flip with density correction `always`: after 10 steps the volume and the
  maximum density (flipbench.metrics, from the positions) agree to 1e-3
  relative, and the post-projection divergence (Linf over fluid cells, in
  units of U/h) to 1e-3 absolute: it is ~0 in both, so a relative difference
  would be meaningless; in a still scene (speeds at round-off, where U/h means
  nothing) the divergence in 1/s to 1e-3 relative.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flipbench import metrics, runner
from flipbench.cases import load_case
from flipbench.seeding import seed_particles
from flipbench.solver_api import make_solver
from scenes import input_order

CASES = Path(__file__).resolve().parents[1] / "cases"
CPP_PROBLEM = runner.solver_problem("cpp")
pytestmark = pytest.mark.skipif(CPP_PROBLEM is not None, reason=str(CPP_PROBLEM))

SCENES = {
    "hydrostatic_tank": ("hydrostatic_tank", []),
    "small_dam_break": ("dam_break_2d", ["domain.cells=[40,40,1]"]),
    "small_dense_blob": ("dense_blob", ["domain.cells=[10,10,10]", "time.dt_max=0.002"]),
}
TIGHT = ["pressure.tolerance=1e-8", "pressure.max_iterations=2000",
         "density_correction.tolerance=1e-8", "density_correction.max_iterations=2000"]
PIC_EULER = ["transfer.scheme=pic", "advection=euler"] + TIGHT
FLIP_ALWAYS = ["transfer.scheme=flip", "density_correction.mode=always", "effects=[gravity, pressure, density_correction]"]
#: The pressure CG from 0 (the default starts from the last step's pressure). In the still tank the
#: divergence left after projection is the CG's truncation, which both solvers reach by the same
#: iterations only from the same start; the warm start's agreement is tested on its own below.
COLD_START = ["pressure.warm_start=false"]


def both_solvers(scene: str, overrides: list[str]):
    name, scene_overrides = SCENES[scene]
    case = load_case(CASES / name, scene_overrides + overrides).case
    particles = seed_particles(case)
    return case, make_solver("cpp", case, particles), make_solver("python", case, particles)


def relative_error(a, b) -> float:
    """max|a - b| / max|b| (0 when both are 0)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    scale = np.abs(b).max() if b.size else 0.0
    difference = np.abs(a - b).max() if b.size else 0.0
    return float(difference / scale) if scale > 0 else float(difference)


def assert_states_agree(case, cpp, python) -> None:
    """Positions (relative to the domain), velocities and pressures (relative to each field's
    scale) agree to 1e-4."""
    size = np.asarray(case.domain.size)
    x_cpp, x_py = input_order(cpp, cpp.positions), input_order(python, python.positions)
    errors = {
        "positions": float((np.abs(x_cpp - x_py) / size).max()),
        "velocities": relative_error(input_order(cpp, cpp.velocities), input_order(python, python.velocities)),
        "pressure": relative_error(cpp.pressure, python.pressure),
    }
    assert max(errors.values()) <= 1e-4, errors


def advance(solvers, steps: int) -> None:
    for _ in range(steps):
        for solver in solvers:
            solver.step()


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_pic_euler_positions_densities_and_pressures_agree_after_1_and_10_steps(scene):
    case, cpp, python = both_solvers(scene, PIC_EULER)
    size = np.asarray(case.domain.size)
    for done, steps in ((1, 1), (10, 9)):
        advance((cpp, python), steps)
        assert cpp.time == pytest.approx(python.time, rel=1e-6), f"after {done} steps"
        x_cpp, x_py = input_order(cpp, cpp.positions), input_order(python, python.positions)
        position_error = float((np.abs(x_cpp - x_py) / size).max())  # relative to the domain
        errors = {
            "positions": position_error,
            "density": relative_error(cpp.density, python.density),
            "pressure": relative_error(cpp.pressure, python.pressure),
        }
        assert max(errors.values()) <= 1e-4, f"after {done} steps: {errors}"


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_flip_with_density_correction_always_agrees_on_volume_density_and_divergence(scene):
    case, cpp, python = both_solvers(scene, FLIP_ALWAYS + TIGHT + COLD_START)
    advance((cpp, python), 10)
    rows = {s.name: metrics.measure(case, metrics.Views.of(s)).row for s in (cpp, python)}
    cpp_row, python_row = rows["cpp"], rows["python"]
    assert cpp_row["volume"] == pytest.approx(python_row["volume"], rel=1e-3)
    assert cpp_row["rho_max"] == pytest.approx(python_row["rho_max"], rel=1e-3)
    assert_divergences_agree(cpp_row, python_row)


def assert_divergences_agree(cpp_row, python_row) -> None:
    """Linf divergence in units of U/h to 1e-3 absolute; in a still scene (U at round-off, so
    U/h means nothing) the divergence in 1/s to 1e-3 relative instead."""
    if max(cpp_row["speed_max"], python_row["speed_max"]) < STILL:
        assert cpp_row["div_linf"] == pytest.approx(python_row["div_linf"], rel=1e-3, abs=1e-12)
    else:
        assert abs(cpp_row["div_linf_norm"] - python_row["div_linf_norm"]) <= 1e-3


STILL = 1e-6  # m/s: speeds below this are round-off


#: Beyond issue 4's list: the other transfer/advection options, obstacles, the local density solve.
OPTION_VARIANTS = {
    "dam_break_apic_rk2": ("small_dam_break", ["transfer.scheme=apic", "advection=rk2"] + TIGHT),
    "dam_break_flip_rk2": ("small_dam_break", ["transfer.scheme=flip", "advection=rk2"] + TIGHT),
    "obstacle_pic_euler": ("small_dam_break", PIC_EULER + ["obstacles=[{min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146]}]"]),
    "blob_local_correction": ("small_dense_blob", PIC_EULER + ["density_correction.scope=local"]),
    # The density correction's options (defaults: two_sided, max_error 0.5, resample_above 2).
    "blob_compress_only_no_resampling": ("small_dense_blob", PIC_EULER + [
        "density_correction.sides=compress_only", "density_correction.max_error=0.25",
        "density_correction.resample_above=null", "density_correction.mode=always"]),
    "blob_two_sided_resampling_local": ("small_dense_blob", PIC_EULER + [
        "density_correction.resample_above=1.5", "density_correction.scope=local", "density_correction.mode=always"]),
    "obstacle_dam_correction_always": ("small_dam_break", PIC_EULER + [
        "obstacles=[{min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146]}]", "density_correction.mode=always",
        "effects=[gravity, pressure, density_correction]"]),
}


@pytest.mark.parametrize("variant", sorted(OPTION_VARIANTS))
def test_other_options_agree_on_positions_velocities_and_pressures_after_10_steps(variant):
    scene, overrides = OPTION_VARIANTS[variant]
    case, cpp, python = both_solvers(scene, overrides)
    advance((cpp, python), 10)
    assert_states_agree(case, cpp, python)


#: pressure.warm_start: both solvers start each pressure CG from the best multiple of the last
#: step's float32 pressure (docs/method.md stage 5).
WARM_START = ["pressure.warm_start=true"]
WARM_VARIANTS = {
    "dam_break_pic_euler": ("small_dam_break", PIC_EULER + WARM_START),
    "dam_break_flip_rk2": ("small_dam_break", ["transfer.scheme=flip", "advection=rk2"] + TIGHT + WARM_START),
    "blob_correction_always": ("small_dense_blob", PIC_EULER + WARM_START + ["density_correction.mode=always"]),
}


def pressure_iterations(solver, steps: int) -> list[int]:
    return [solver.step()["pressure_iterations"] for _ in range(steps)]


@pytest.mark.parametrize("variant", sorted(WARM_VARIANTS))
def test_warm_started_pressure_agrees_and_saves_iterations_in_both_solvers(variant):
    """Both warm-started solvers agree as the cold ones do (positions, velocities, pressures to
    1e-4 after 10 steps) and take the same pressure iterations step by step (the same start);
    each needs fewer over the 10 steps than its own cold start, and the first step (guess 0)
    is the cold start's."""
    scene, overrides = WARM_VARIANTS[variant]
    case, cpp, python = both_solvers(scene, overrides)
    warm = {s.name: pressure_iterations(s, 10) for s in (cpp, python)}
    assert_states_agree(case, cpp, python)
    assert warm["cpp"] == warm["python"]
    cold_overrides = [o for o in overrides if o not in WARM_START] + COLD_START
    _, cpp_cold, python_cold = both_solvers(scene, cold_overrides)
    for solver in (cpp_cold, python_cold):
        cold = pressure_iterations(solver, 10)
        assert warm[solver.name][0] == cold[0], (solver.name, warm[solver.name], cold)
        assert sum(warm[solver.name]) < sum(cold), (solver.name, warm[solver.name], cold)


#: The pressure and density-correction CGs preconditioned by MIC(0) on two fixed y bands.
BLOCKS = ["pressure.preconditioner=mic0_blocks", "density_correction.preconditioner=mic0_blocks"]
BLOCK_VARIANTS = {
    "blob_correction_always": ("small_dense_blob", PIC_EULER + ["density_correction.mode=always"]),
    "dam_break_flip_rk2": ("small_dam_break", ["transfer.scheme=flip", "advection=rk2"] + TIGHT),
}


def solve_iterations(solver, steps: int) -> list[tuple[int, int]]:
    return [(row["pressure_iterations"], row["dc_iterations"]) for row in (solver.step() for _ in range(steps))]


@pytest.mark.parametrize("variant", sorted(BLOCK_VARIANTS))
def test_mic0_blocks_takes_the_same_iterations_in_both_solvers(variant):
    """With mic0_blocks both solvers take the same pressure and density-correction iterations
    step by step (the same preconditioner) and agree as with mic0; the iterations differ from
    mic0's in some step (the preconditioner is another one)."""
    scene, overrides = BLOCK_VARIANTS[variant]
    case, cpp, python = both_solvers(scene, overrides + BLOCKS)
    blocks = {s.name: solve_iterations(s, 10) for s in (cpp, python)}
    assert blocks["cpp"] == blocks["python"]
    assert_states_agree(case, cpp, python)
    _, cpp_mic0, _ = both_solvers(scene, overrides)
    assert solve_iterations(cpp_mic0, 10) != blocks["cpp"]
