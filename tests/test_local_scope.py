"""The density correction's local scope: a window of `margin` cells around the triggered cells.

Outside the window q = 0, as in air. Where the triggered cells form a body of
their own (a blob in the air) the window is that body and the correction is
the global one's; where the blob sits in a tank, the window covers a few
cells of the tank and reproduces the global correction inside it within a
small tolerance, with a small share of the global solve's cells. Both
solvers, and against each other.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flipbench import metrics
from flipbench.cases import load_case
from flipbench.seeding import seed_particles
from flipbench.solver_api import make_solver
from scenes import NEEDS_CPP, SOLVERS, input_order

BLOB = Path(__file__).resolve().parents[1] / "cases" / "small_blob"
#: 24 x 16 x 2 cells of 2 cm: a 6-cell pool, a 2 x 2 x 2-cell blob 4 cells above it. One correction
#: pass per step: the tests compare one window with one global solve.
SMALL = ["domain.refine=0.5", "density_correction.tolerance=1e-10", "density_correction.max_iterations=2000",
         "density_correction.passes=1", "pressure.tolerance=1e-8", "pressure.max_iterations=2000"]
#: the blob lowered into the pool's surface: one component.
TOUCHING = ["fluid.1.box={min: [0.22, 0.10, 0], max: [0.26, 0.14, 0.04]}"]


def dilate(cells: np.ndarray, margin: int) -> np.ndarray:
    """`cells` grown by a box of `margin` cells, clipped at the domain: written out cell by cell
    here, independently of the solvers' window code."""
    out = np.zeros(cells.shape, dtype=bool)
    for index in zip(*np.nonzero(cells)):
        box = tuple(slice(max(i - margin, 0), i + margin + 1) for i in index)
        out[box] = True
    return out


def _step(solver_name: str, scope: str, extra=()):
    case = load_case(BLOB, SMALL + list(extra) + [f"density_correction.scope={scope}"]).case
    particles = seed_particles(case)
    solver = make_solver(solver_name, case, particles)
    stats = solver.step()
    return particles, stats, input_order(solver, solver.positions)


@pytest.mark.parametrize("solver", SOLVERS)
def test_local_scope_solves_only_the_blob_and_moves_it_as_the_global_solve_does(solver):
    particles, local, x_local = _step(solver, "local")
    _, global_, x_global = _step(solver, "global")
    assert local["dc_triggered"] and global_["dc_triggered"]
    assert 8 <= local["dc_solve_cells"] < global_["dc_solve_cells"] / 4  # the blob's cells, not the pool
    in_blob = particles.positions[:, 1] > 0.15
    size = np.asarray(load_case(BLOB, SMALL).case.domain.size)
    moved = np.abs(x_local[in_blob] - particles.positions[in_blob]).max()
    assert moved > 1e-3 * size.max()  # the correction acted on the blob
    assert np.abs(x_local[in_blob] - x_global[in_blob]).max() <= 1e-5 * size.max()


#: Only the correction moves particles (no velocities, no pressure), and no resampling.
CORRECTION_ONLY = ["effects=[density_correction]", "density_correction.resample_above=null"]


def _corrected_density(solver_name: str, scope: str, margin: int):
    case = load_case(BLOB, SMALL + TOUCHING + CORRECTION_ONLY + [f"density_correction.scope={scope}",
                                                                  f"density_correction.margin={margin}"]).case
    particles = seed_particles(case)
    solver = make_solver(solver_name, case, particles)
    held = input_order(solver, solver.positions)
    stats = solver.step()
    x = input_order(solver, solver.positions)
    return case, held, stats, x, metrics.density_ratio(x, case)  # held: the start as the solver stores it


@pytest.mark.parametrize("solver", SOLVERS)
def test_local_window_reproduces_the_global_correction_inside_it_with_fewer_solve_cells(solver):
    case, start, global_, _x_global, rho_global = _corrected_density(solver, "global", 2)
    _, local_start, local, x_local, rho_local = _corrected_density(solver, "local", 2)
    before = metrics.density_ratio(start, case)
    triggered = (before > case.density_correction.alpha) & metrics.fluid_mask(start, case)
    window = dilate(triggered, 2)
    assert local["dc_triggered"] and global_["dc_triggered"]
    assert triggered.sum() <= local["dc_solve_cells"] <= window.sum()
    assert local["dc_solve_cells"] < global_["dc_solve_cells"] / 4
    assert np.abs(rho_global - before)[triggered].max() > 0.3  # the correction is large ...
    assert np.abs(rho_local - rho_global)[window].max() <= 0.02  # ... and the window reproduces it
    # Particles farther than one cell from the window do not move (grad q = 0 there; NumPy's
    # keep-inside rounds a particle on the wall margin by ~1e-10 m).
    shape = np.asarray(window.shape)
    cells = np.minimum(np.floor(start / (np.asarray(case.domain.size) / shape)).astype(int), shape - 1)
    far = ~dilate(window, 1)[cells[:, 0], cells[:, 1], cells[:, 2]]
    assert far.sum() > len(far) / 2
    assert np.abs(x_local[far] - local_start[far]).max() <= 1e-9


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_window_without_margin_misses_the_global_correction(solver):
    """The margin matters: margin 0 (only the triggered cells) leaves a larger error than margin 2."""
    _, _, _, _, rho_global = _corrected_density(solver, "global", 0)
    case, start, _, _, rho_0 = _corrected_density(solver, "local", 0)
    *_, rho_2 = _corrected_density(solver, "local", 2)
    before = metrics.density_ratio(start, case)
    window = dilate((before > case.density_correction.alpha) & metrics.fluid_mask(start, case), 2)
    assert np.abs(rho_0 - rho_global)[window].max() > 2 * np.abs(rho_2 - rho_global)[window].max()


@NEEDS_CPP
@pytest.mark.parametrize("where", [[], TOUCHING + ["density_correction.margin=1"], TOUCHING],
                         ids=["blob_apart", "in_tank_margin_1", "in_tank_margin_2"])
def test_both_solvers_select_the_same_local_cells_and_agree_after_10_steps(where):
    case = load_case(BLOB, SMALL + where + ["transfer.scheme=pic", "advection=euler"]).case
    particles = seed_particles(case)
    cpp, python = make_solver("cpp", case, particles), make_solver("python", case, particles)
    for _ in range(10):
        a, b = cpp.step(), python.step()
        assert (a["dc_triggered"], a["dc_solve_cells"]) == (b["dc_triggered"], b["dc_solve_cells"])
    x = [input_order(s, s.positions) for s in (cpp, python)]
    assert float((np.abs(x[0] - x[1]) / np.asarray(case.domain.size)).max()) <= 1e-4
