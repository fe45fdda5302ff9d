"""The density-correction stage as its authors run it (issue 11), on both solvers.

Each test names the invariant it asserts; every one of them failed on the
first implementation (unbounded compress-only error, folded weights at walls
and nothing at obstacles, particles clamped 1e-3 h from walls, no
resampling, no diagnostics):

1. bounded error: a 4.4x blob never gets denser than it started;
2. two-sided: an under-dense interior cell is filled, an under-dense cell
   touching air is left out of the solve;
3. walls: a resting lattice reads 1 next to 1, 2 and 3 walls and next to an
   obstacle at 4, 8 and 27 particles per cell, a wall row lifted inside the
   wall's half cell still reads 1 and is not pushed (walls mirror the particles;
   fails on the fixed ghost density of the second version), and every particle
   stays half a particle spacing from walls and obstacle faces;
4. resampling: particles stacked on one spot are spread over their cell,
   deterministically, count unchanged, velocities from the grid;
5. diagnostics: dc_max_displacement, dc_resampled_cells and rho_p01;
6. passes: one linearized pass removes only about half of a one-cell excess,
   next to a wall as inside (so dense_blob's late-time band next to the walls
   is no wall artefact of the correction); the default passes remove it
   (fails on one pass per step).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from flipbench import metrics, runner
from flipbench.cases import load_case
from flipbench.seeding import Particles, seed_particles, wall_margin
from flipbench.solver_api import make_solver
from scenes import CASES, NEEDS_CPP, SMALL_BLOB, SOLVERS, at_rest, input_order, lattice_points

ALWAYS = ["density_correction.mode=always", "effects=[gravity, pressure, density_correction]"]


def build(solver: str, name: str, overrides=(), particles: Particles | None = None):
    case = load_case(CASES / name, list(overrides)).case
    return case, make_solver(solver, case, particles if particles is not None else seed_particles(case), threads=1)


def max_density(case, solver) -> float:
    return float(metrics.density_ratio(np.asarray(solver.positions, dtype=np.float64), case).max())


# --------------------------------------------------------------------------- 1. bounded error


@pytest.mark.parametrize("solver", SOLVERS)
def test_packed_blob_never_gets_denser_than_it_started(solver):
    """The unbounded compress-only error asked a 4.4x cell for a ~10x volume change in one step
    (first version, the correction at the start of step 1 on the old seeding: dense_blob
    4.42 -> 7.25); clamped to 0.5 it relaxes over a few steps."""
    case, s = build(solver, "dense_blob", SMALL_BLOB + ALWAYS)
    start = max_density(case, s)
    assert start > 4.0
    for _ in range(15):
        s.step()
        assert max_density(case, s) <= start * 1.01
    assert max_density(case, s) < 0.75 * start


# --------------------------------------------------------------------------- 2. two-sided


def _box_with_thin_cell(case, ppc_axis: int, thin_cell: tuple[int, int, int]) -> Particles:
    """A full closed box on a lattice, with half the particles of one interior cell removed."""
    x = lattice_points(case, ppc_axis)
    cell = np.floor(x / case.cell_size).astype(int)
    inside = np.all(cell == np.asarray(thin_cell), axis=1)
    drop = np.flatnonzero(inside)[::2]
    return at_rest(np.delete(x, drop, axis=0))


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("sides", ["two_sided", "compress_only"])
def test_two_sided_correction_fills_an_under_dense_interior_cell(solver, sides):
    overrides = ["domain.size=[0.06,0.06,0.06]", "domain.cells=[6,6,6]", "particles_per_cell=8", "physics.gravity=[0,0,0]",
                 "fluid=[{box: {min: [0, 0, 0], max: [0.06, 0.06, 0.06]}}]", f"density_correction.sides={sides}",
                 "density_correction.tolerance=1e-8", *ALWAYS]
    case = load_case(CASES / "hydrostatic_tank", overrides).case
    particles = _box_with_thin_cell(case, 2, (3, 3, 3))
    s = make_solver(solver, case, particles, threads=1)
    before = metrics.density_ratio(particles.positions.astype(np.float64), case)[3, 3, 3]
    assert before < 0.8
    for _ in range(5):
        s.step()
    after = metrics.density_ratio(np.asarray(s.positions, dtype=np.float64), case)[3, 3, 3]
    if sides == "two_sided":
        assert after > 0.95, f"{before:.3f} -> {after:.3f}"
    else:
        assert after == pytest.approx(before, abs=1e-6)  # no over-dense cell: nothing moves


@pytest.mark.parametrize("solver", SOLVERS)
def test_under_dense_cells_touching_air_are_left_out_of_the_solve(solver):
    """A still tank's top row reads 1 - kappa (air above) and is not pulled together."""
    _, s = build(solver, "hydrostatic_tank", ALWAYS + ["jitter=0"])
    stats = s.step()
    fluid = np.asarray(s.cell_type) == 1
    top_row = fluid[:, 7, :].sum()
    assert top_row == 16 * 2
    assert stats["dc_solve_cells"] == fluid.sum() - top_row


# --------------------------------------------------------------------------- 3. walls and obstacles


def _corner_layer(ppc_axis: tuple[int, int, int], ppc: int, obstacle: bool):
    """A lattice layer 3 cells deep filling the lower corner of a 6^3 box (against an obstacle)."""
    obstacles = "obstacles=[{min: [0.04, 0, 0], max: [0.06, 0.06, 0.06]}]" if obstacle else "obstacles=[]"
    case = load_case(CASES / "hydrostatic_tank", ["domain.size=[0.06,0.06,0.06]", "domain.cells=[6,6,6]",
                                                  "fluid=[{box: {min: [0, 0, 0], max: [0.04, 0.03, 0.06]}}]",
                                                  f"particles_per_cell={ppc}", obstacles]).case
    h = case.cell_size
    x = lattice_points(case, ppc_axis)
    x = x[(x[:, 1] < 3 * h) & (x[:, 0] < (4 if obstacle else 6) * h)]
    return case, at_rest(x)


LATTICES = {8: (2, 2, 2), 27: (3, 3, 3)}  # the rest lattices the ghost density continues into solids


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("ppc", sorted(LATTICES))
@pytest.mark.parametrize("obstacle", [False, True])
def test_resting_layer_reads_one_next_to_one_two_and_three_walls(solver, ppc, obstacle):
    """Floor cells (1 wall), edges (2), corners (3), and cells against an obstacle read 1."""
    case, particles = _corner_layer(LATTICES[ppc], ppc, obstacle)
    s = make_solver(solver, case, particles, threads=1)
    s.step()  # the step's closing stage 1 sets the density view (particles at rest barely move in one step)
    density = np.asarray(s.density)
    buried = np.zeros(case.cells, dtype=bool)
    buried[: (4 if obstacle else 6), :2, :] = True  # the top row of the layer touches air
    np.testing.assert_allclose(density[buried], 1.0, atol=1e-5)
    np.testing.assert_allclose(metrics.density_ratio(particles.positions.astype(np.float64), case)[buried],
                               1.0, atol=1e-5)  # float32 positions


@pytest.mark.parametrize("solver", SOLVERS)
def test_lifted_floor_row_still_reads_one_and_is_not_pushed(solver):
    """The floor row of a resting 8-per-cell layer lifted from d/2 = h/4 to 0.45 h (inside the
    floor's half cell): the wall mirrors the particles, so the floor cells still read 1 and the
    correction leaves the row there. The fixed ghost density with the wall weight dropped read
    1.075-1.09 there, more the farther the row left the wall, so the solve pushed wall rows inward
    (dam_break_2d: the wall column's depth 0.161 instead of 0.172, residual-height RMS 0.049)."""
    _, particles = _corner_layer(LATTICES[8], 8, obstacle=False)
    case = load_case(CASES / "hydrostatic_tank", ["domain.size=[0.06,0.06,0.06]", "domain.cells=[6,6,6]",
                                                  "fluid=[{box: {min: [0, 0, 0], max: [0.06, 0.03, 0.06]}}]",
                                                  "physics.gravity=[0,0,0]", *ALWAYS]).case
    h = case.cell_size
    x = particles.positions.copy()
    lifted = np.float32(0.45 * h)
    x[x[:, 1] < 0.5 * h, 1] = lifted
    s = make_solver(solver, case, Particles(positions=x, velocities=particles.velocities), threads=1)
    s.step()
    np.testing.assert_allclose(np.asarray(s.density)[:, 0, :], 1.0, atol=1e-5)
    np.testing.assert_allclose(metrics.density_ratio(x.astype(np.float64), case)[:, 0, :], 1.0, atol=1e-5)
    for _ in range(4):
        s.step()
    y = np.asarray(s.positions)[:, 1]
    assert y[y < 0.5 * h].max() <= lifted + 1e-3 * h


def _touches_air(fluid: np.ndarray) -> np.ndarray:
    air = ~fluid
    touching = np.zeros_like(fluid)
    for axis in range(3):
        n = fluid.shape[axis]
        lower, upper = [slice(None)] * 3, [slice(None)] * 3
        lower[axis], upper[axis] = slice(0, n - 1), slice(1, n)
        touching[tuple(lower)] |= air[tuple(upper)]
        touching[tuple(upper)] |= air[tuple(lower)]
    return fluid & touching


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("ppc", [4, 8, 27])
def test_still_tank_stays_still_at_rest_density_with_the_correction_always(solver, ppc):
    """hydrostatic_tank, correction every step: |v| <= 1e-3 m/s and rho/rho0 in [0.95, 1.05] in
    every fluid cell below the free surface, the floor and wall layers included (at 4 per
    cell lattice.py seeds 1 x 2 x 2 rows per cell, which read 1 unjittered; the jitter's noise
    is what the correction evens out)."""
    case, s = build(solver, "hydrostatic_tank", [f"particles_per_cell={ppc}", *ALWAYS])
    for t in (0.25, 0.5):
        s.advance_to(t)
        x = np.asarray(s.positions, dtype=np.float64)
        assert metrics.max_speed(np.asarray(s.velocities)) <= 1e-3
        fluid = metrics.fluid_mask(x, case)
        below_surface = fluid & ~_touches_air(fluid)
        ratio = metrics.density_ratio(x, case)[below_surface]
        assert 0.95 <= ratio.min() and ratio.max() <= 1.05, (ratio.min(), ratio.max())


@pytest.mark.parametrize("solver", SOLVERS)
def test_particles_keep_half_a_spacing_from_walls_and_obstacle_faces(solver):
    """The dam-break surge piled particles 1e-3 h above the floor; now no closer than d/2."""
    obstacle = {"min": [0.292, 0.0, 0.0], "max": [0.316, 0.048, 0.0146]}
    case, s = build(solver, "dam_break_2d", ["domain.cells=[40,40,1]", *ALWAYS,
                                             f"obstacles=[{{min: {obstacle['min']}, max: {obstacle['max']}}}]"])
    m = wall_margin(case)
    size = np.asarray(case.domain.size)
    slack = 1e-6 * size.max()  # float32 positions
    lo, hi = np.asarray(obstacle["min"]), np.asarray(obstacle["max"])
    for _ in range(60):
        s.step()
        x = np.asarray(s.positions, dtype=np.float64)
        assert (x >= m - slack).all() and (x <= size - m + slack).all()
        near_obstacle = np.all((x > lo - m + slack) & (x < hi + m - slack), axis=1)
        assert not near_obstacle.any(), x[near_obstacle][:3]


# --------------------------------------------------------------------------- 4. resampling


def _stacked_cell(case, count: int) -> Particles:
    """`count` particles on the centre of cell (4, 4, 4), the rest of the domain empty."""
    return at_rest(np.full((count, 3), 4.5 * case.cell_size))


@pytest.mark.parametrize("solver", SOLVERS)
def test_particles_stacked_on_one_spot_are_spread_over_their_cell(solver):
    overrides = [*SMALL_BLOB, *ALWAYS, "physics.gravity=[0,0,0]"]
    case = load_case(CASES / "dense_blob", overrides).case
    particles = _stacked_cell(case, 40)
    s = make_solver(solver, case, particles, threads=1)
    stats = s.step()
    assert stats["dc_resampled_cells"] == 1
    x = np.asarray(s.positions, dtype=np.float64)
    assert len(x) == 40
    gaps = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1) + np.eye(40)
    assert gaps.min() > 0.05 * case.cell_size  # no two particles left on one spot
    spread = x.max(axis=0) - x.min(axis=0)
    assert (spread > 0.5 * case.cell_size).all()
    centre = x.mean(axis=0) / case.cell_size  # the cell's centre of mass is kept (then moved by the solve)
    np.testing.assert_allclose(centre, 4.5, atol=0.1)


@pytest.mark.parametrize("solver", SOLVERS)
def test_resampling_is_deterministic_and_off_when_null(solver):
    overrides = [*SMALL_BLOB, *ALWAYS, "physics.gravity=[0,0,0]"]
    case = load_case(CASES / "dense_blob", overrides).case
    runs = []
    for extra in ([], [], ["density_correction.resample_above=null"]):
        c = load_case(CASES / "dense_blob", overrides + extra).case
        s = make_solver(solver, c, _stacked_cell(case, 40), threads=1)
        runs.append((s.step(), np.asarray(s.positions, dtype=np.float64).copy()))
    (_, x1), (_, x2), (off, x_off) = runs
    np.testing.assert_array_equal(x1, x2)
    assert off["dc_resampled_cells"] == 0
    assert np.ptp(x_off, axis=0).max() < 1e-6  # without resampling no displacement field separates them


@NEEDS_CPP
@pytest.mark.parametrize("variant", [
    ["transfer.scheme=pic", "advection=euler"],
    # FLIP keeps 95 % of the resampled velocity, which near the no-slip walls carries their ramp.
    ["transfer.scheme=flip", "advection=euler", "boundary.walls=no_slip"],
], ids=["pic_free_slip", "flip_no_slip"])
def test_both_solvers_resample_to_the_same_positions_and_grid_velocities(variant):
    overrides = [*SMALL_BLOB, *ALWAYS, *variant, "density_correction.tolerance=1e-8",
                 "density_correction.max_iterations=2000", "pressure.tolerance=1e-8"]
    case = load_case(CASES / "dense_blob", overrides).case
    particles = seed_particles(case)
    solvers = [make_solver(name, case, particles, threads=1) for name in ("cpp", "python")]
    resampled = 0
    for _ in range(3):
        stats = [s.step() for s in solvers]
        assert stats[0]["dc_resampled_cells"] == stats[1]["dc_resampled_cells"]
        resampled += stats[0]["dc_resampled_cells"]
    assert resampled > 0  # the packed blob is above resample_above: the comparison covers resampling
    x = [input_order(s, s.positions) for s in solvers]
    v = [input_order(s, s.velocities) for s in solvers]
    assert np.abs(x[0] - x[1]).max() <= 1e-4 * max(case.domain.size)
    assert np.abs(v[0] - v[1]).max() <= 1e-4 * max(np.abs(v[1]).max(), 1e-12)  # as the cross-solver tests


# --------------------------------------------------------------------------- 5. diagnostics


@pytest.mark.parametrize("solver", SOLVERS)
def test_steps_and_metrics_tables_carry_the_correction_diagnostics(solver, tmp_path):
    loaded = load_case(CASES / "dense_blob", [*SMALL_BLOB, *ALWAYS, "time.end=0.01", "time.output_every=0.005",
                                              "output.particles=false", "output.grid=false"])
    result = runner.run_case(loaded, solver, out_root=tmp_path)
    steps = pd.read_csv(result.folder / "steps.csv")
    table = pd.read_csv(result.folder / "metrics.csv")
    assert {"dc_max_displacement", "dc_resampled_cells"} <= set(steps.columns)
    assert steps["dc_max_displacement"].iloc[0] > 0 and steps["dc_resampled_cells"].iloc[0] > 0
    assert "rho_p01" in table.columns
    assert (table["rho_p01"] <= table["rho_p50"]).all()


# --------------------------------------------------------------------------- 6. passes


def _pool_with_one_packed_cell(case, packed: tuple[int, int, int]) -> Particles:
    """A resting pool six cells deep (a 2 x 2 x 2 lattice per cell) whose cell `packed` holds three
    lattice rows along x instead of two (rho/rho0 ~1.23)."""
    h = case.cell_size
    nx, _, nz = case.cells
    rows = []
    for i, j, k in np.ndindex(nx, 6, nz):
        along_x = (np.arange(3) + 0.5) / 3 if (i, j, k) == packed else np.array([0.25, 0.75])
        rows.append(np.stack(np.meshgrid(i + along_x, j + np.array([0.25, 0.75]), k + np.array([0.25, 0.75]),
                                         indexing="ij"), axis=-1).reshape(-1, 3))
    return at_rest(np.concatenate(rows) * h)


def _one_cell_excess_after_a_step(solver: str, cell_x: int, passes: int) -> tuple[float, float]:
    """(before, after) rho/rho0 of the packed cell (cell_x, 2, 5) around one step of a 10^3 pool."""
    overrides = ["domain.cells=[10,10,10]", "particles_per_cell=8", *ALWAYS, f"density_correction.passes={passes}"]
    case = load_case(CASES / "dense_blob", overrides).case
    cell = (cell_x, 2, 5)
    particles = _pool_with_one_packed_cell(case, cell)
    before = metrics.density_ratio(particles.positions.astype(np.float64), case)[cell]
    s = make_solver(solver, case, particles, threads=1)
    s.step()
    return float(before), float(metrics.density_ratio(np.asarray(s.positions, dtype=np.float64), case)[cell])


@pytest.mark.parametrize("solver", SOLVERS)
def test_one_pass_removes_about_half_of_a_one_cell_excess_next_to_a_wall_as_inside(solver):
    """The dense_blob band (max rho/rho0 1.1-1.3 at late times, often in the second cell from a wall)
    is no wall artefact of the correction: one linearized pass removes the same share of a one-cell
    excess in the second cell from the +x wall as inside (about 45 %: the splat spreads a cell's
    volume change over its neighbours, its own share (3/4)^3), and leaves the cell above 1.1."""
    before, inside = _one_cell_excess_after_a_step(solver, 4, passes=1)
    _, second = _one_cell_excess_after_a_step(solver, 8, passes=1)
    assert before > 1.2
    assert inside > 1.1
    assert abs(second - inside) < 0.01


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("cell_x", [4, 8, 9])
def test_three_passes_remove_a_one_cell_excess(solver, cell_x):
    """Each pass starts from a fresh density estimate; three take a 1.23 cell below 1.07
    (one pass: 1.13), inside, in the second cell from the wall and in the wall cell."""
    before, after = _one_cell_excess_after_a_step(solver, cell_x, passes=3)
    assert before > 1.2
    assert after < 1.07
