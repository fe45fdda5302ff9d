"""The step ends with the density correction, as the IDP authors' loop does (docs/method.md, "Stages").

A step runs stages 3-8 (P2G .. advection) on the estimate the previous step ended with, then
stage 1 on the moved particles and stage 2: what a step returns is the corrected state. The
sequence of operations is the same cycle as before, when a step began with stages 1 and 2, so
without the correction a step is unchanged (the NumPy solver here; gtest `StepOrder.*` for C++).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SMALL_DAM
from flipbench import metrics
from flipbench.cases import load_case
from flipbench.seeding import Particles, seed_particles
from flipbench.solver_api import CELL_FLUID, make_solver
from flipbench_numpy import NumpySolver
from scenes import CASES, SMALL_BLOB, SOLVERS

# A resting 8-per-cell lattice six cells deep in 10^3 cells, no pressure and no gravity, so that the
# particles move as they are told: a 3^3-cell block converges on the centre of cell (4, 2, 4).
CONVERGING = ["domain.cells=[10,10,10]", "particles_per_cell=8", "effects=[density_correction]",
              "transfer.scheme=pic", "advection=euler", "time.dt_max=0.01"]


def _converging_pool(case, centre=(4.5, 2.5, 4.5), rate=10.0) -> Particles:
    """The lattice at rest density everywhere (nothing to correct), with v = -rate (x - centre) [1/s]
    inside the block |x - centre| < 1.5 cells: one 0.01 s step packs its centre cell to ~1.22."""
    nx, _, nz = case.cells
    axes = [(np.arange(2 * n) + 0.5) / 2 for n in (nx, 6, nz)]
    cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)  # in cells
    offset = cells - np.asarray(centre)
    inside = (np.abs(offset) < 1.5).all(axis=1)
    velocities = np.where(inside[:, None], -rate * offset * case.cell_size, 0.0)
    return Particles(positions=(cells * case.cell_size).astype(np.float32), velocities=velocities.astype(np.float32))


def _one_step(solver: str, mode: str):
    case = load_case(CASES / "dense_blob", [*CONVERGING, f"density_correction.mode={mode}"]).case
    particles = _converging_pool(case)
    start = metrics.density_ratio(particles.positions.astype(np.float64), case)
    s = make_solver(solver, case, particles, threads=1)
    stats = s.step()
    return case, s, stats, start


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_step_returns_the_state_its_own_correction_left(solver):
    """The step's motion packs cell (4, 2, 4); its closing correction has already relaxed it in the
    positions the step returns. With the correction at the start of the step (the order before)
    the initial lattice had nothing to correct and the returned cell read as packed as without it."""
    cell = (4, 2, 4)
    case, off, _, start = _one_step(solver, "off")
    moved = metrics.density_ratio(np.asarray(off.positions, dtype=np.float64), case)
    _, on, stats, _ = _one_step(solver, "always")
    corrected = metrics.density_ratio(np.asarray(on.positions, dtype=np.float64), case)
    assert abs(start[cell] - 1.0) < 1e-5 and moved[cell] > 1.15  # the excess is the step's own
    assert stats["dc_triggered"] and stats["dc_iterations"] > 0 and stats["dc_max_displacement"] > 0
    assert corrected[cell] - 1.0 < 0.5 * (moved[cell] - 1.0)
    # The density view is the closing stage 1's: the moved particles, before the correction moved them.
    np.testing.assert_allclose(np.asarray(on.density), moved, atol=1e-5)


class _CorrectionFirst(NumpySolver):
    """The order before: stages 1 and 2 at the start of a step, then 3 to 8."""

    def _enabled_stages(self):
        stages = super()._enabled_stages()
        first = [stage for stage in stages if stage[0] in ("density_estimate", "density_correction")]
        return first + [stage for stage in stages if stage not in first]


def _state(solver) -> list[np.ndarray]:
    return [np.asarray(a) for a in (solver.positions, solver.velocities, solver.u, solver.v, solver.w,
                                    solver.pressure)]


@pytest.mark.parametrize(("name", "overrides"), [
    ("dam_break_2d", SMALL_DAM),
    ("dense_blob", [*SMALL_BLOB, "density_correction.mode=off", "transfer.scheme=apic"]),
    ("dam_break_obstacle", ["domain.refine=0.25", "boundary.walls=no_slip", "effects=[gravity,pressure,viscosity]",
                            "physics.viscosity=1e-3"]),
])
def test_without_the_correction_a_step_is_the_step_of_the_order_before(name, overrides):
    """Bit for bit, at every step: stage 1 at the end of step n sees the positions stage 1 at the
    start of step n + 1 saw, and nothing between them reads or moves the particles."""
    case = load_case(CASES / name, overrides).case
    particles = seed_particles(case)
    now, before = NumpySolver(case, particles), _CorrectionFirst(case, particles)
    for step in range(1, 7):
        now_stats, before_stats = now.step(), before.step()
        assert now_stats["dt"] == before_stats["dt"], f"step {step}"
        for a, b in zip(_state(now), _state(before)):
            assert np.array_equal(a, b), f"step {step}"
    assert now.time == before.time


def test_with_the_correction_the_order_matters():
    """The same comparison with the correction on differs from the first step (the reference above
    could not tell the orders apart otherwise)."""
    case = load_case(CASES / "dense_blob", [*CONVERGING, "density_correction.mode=always"]).case
    particles = _converging_pool(case)
    now, before = NumpySolver(case, particles), _CorrectionFirst(case, particles)
    now.step(), before.step()
    assert not np.array_equal(np.asarray(now.positions), np.asarray(before.positions))


def _fluid_cells(case, solver) -> np.ndarray:
    return metrics.fluid_mask(np.asarray(solver.positions, dtype=np.float64), case)


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_step_after_run_stage_moved_the_particles_starts_with_a_fresh_estimate(solver):
    """run_stage("advect") between steps moves the particles after the closing estimate; the next
    step re-estimates first, so its projection uses the cell types of the particles it moves."""
    case = load_case(CASES / "dam_break_2d", SMALL_DAM).case
    s = make_solver(solver, case, seed_particles(case), threads=1)
    for _ in range(10):
        s.step()  # the surge runs at ~1 m/s
    estimated = _fluid_cells(case, s)
    for _ in range(5):
        s.run_stage("advect")
    moved = _fluid_cells(case, s)
    assert (moved != estimated).any()
    s.step()
    assert np.array_equal(np.asarray(s.cell_type) == CELL_FLUID, moved)
