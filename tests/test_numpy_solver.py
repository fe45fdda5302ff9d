"""Unit tests of the NumPy solver, each named for the invariant it asserts.

The solver follows docs/method.md in float64; metrics come from
flipbench.metrics (defined once, in the harness).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flipbench import metrics
from flipbench.cases import load_case
from flipbench.schema import DensityCorrection, Solve
from flipbench.seeding import Particles, seed_particles
from flipbench.solver_api import CELL_FLUID, STAGES, SolverProtocol
from flipbench_numpy import NumpySolver, UnstableStepError, density, pcg, poisson, transfer
from flipbench_numpy.grid import Grid
from flipbench_numpy.poisson import PoissonSolver
from flipbench_numpy.pressure import divergence, project

CASES = Path(__file__).resolve().parents[1] / "cases"
SMALL_DAM = ["domain.cells=[40,40,1]", "pressure.tolerance=1e-10"]
SMALL_BLOB = ["domain.cells=[8,8,8]", "time.dt_max=0.002"]
TANK = ["pressure.tolerance=1e-10"]


def taylor_green(cells: int, extra=()):
    """taylor_green_box overrides for `cells` x `cells` x 1 cubes."""
    h = np.pi / cells
    return [f"domain.size=[{np.pi!r},{np.pi!r},{h!r}]", f"domain.cells=[{cells},{cells},1]",
            f"fluid=[{{box: {{min: [0, 0, 0], max: [{np.pi!r}, {np.pi!r}, {h!r}]}}}}]", *extra]


def build(name: str, overrides=()):
    case = load_case(CASES / name, list(overrides)).case
    return case, NumpySolver(case, seed_particles(case))


def cloud(case, count: int, rng, margin: float = 0.0) -> np.ndarray:
    """(count, 3) random points inside the domain, `margin` metres from the walls."""
    size = np.asarray(case.domain.size)
    return margin + rng.random((count, 3)) * (size - 2 * margin)


def test_numpy_solver_implements_the_solver_protocol():
    _, solver = build("hydrostatic_tank")
    assert isinstance(solver, SolverProtocol)
    stats = solver.step()
    assert set(stats["stage_ns"]) == {"density_estimate", "p2g", "forces", "pressure", "extrapolate", "g2p", "advect"}
    assert solver.u.shape == (17, 16, 2) and solver.v.shape == (16, 17, 2) and solver.w.shape == (16, 16, 3)
    with pytest.raises(ValueError):
        solver.positions[0, 0] = 1.0  # read-only view


@pytest.mark.parametrize("bad", ["two_columns", "complex", "nan_velocity", "one_row_short"])
def test_bad_particle_arrays_are_refused_with_one_clear_error(bad):
    case = load_case(CASES / "hydrostatic_tank").case
    good = seed_particles(case)
    velocities_nan = good.velocities.copy()
    velocities_nan[3, 1] = np.nan
    particles = {
        "two_columns": Particles(np.ascontiguousarray(good.positions[:, :2]), good.velocities),
        "complex": Particles(good.positions.astype(np.complex64), good.velocities),
        "nan_velocity": Particles(good.positions, velocities_nan),
        "one_row_short": Particles(good.positions, good.velocities[:-1].copy()),
    }[bad]
    with pytest.raises((ValueError, TypeError), match="particle (positions|velocities)"):
        NumpySolver(case, particles)


def test_stages_whose_effect_is_absent_are_not_run():
    _, solver = build("dam_break_2d", SMALL_DAM + ["effects=[]"])
    stats = solver.step()
    assert set(stats["stage_ns"]) == set(STAGES) - {"density_correction", "forces", "pressure"}
    assert stats["pressure_iterations"] == 0 and not stats["dc_triggered"]


def test_density_correction_mode_off_is_not_run_even_when_listed():
    _, solver = build("dense_blob", SMALL_BLOB + ["density_correction.mode=off"])
    assert "density_correction" not in solver.step()["stage_ns"]


def test_projection_leaves_fluid_cells_divergence_free():
    case, solver = build("dam_break_2d", SMALL_DAM)
    for _ in range(5):
        stats = solver.step()
    fluid = solver.cell_type == CELL_FLUID
    div = metrics.divergence(solver.u, solver.v, solver.w, case.cell_size)
    speed = metrics.max_speed(solver.velocities)
    assert stats["pressure_residual"] <= 1e-10
    assert metrics.divergence_stats(div, fluid, case.cell_size, speed)["div_linf_norm"] < 1e-8


def test_projection_of_a_random_field_is_divergence_free_and_matches_its_residual():
    case = load_case(CASES / "dense_blob", SMALL_BLOB).case
    grid = Grid(case)
    rng = np.random.default_rng(3)
    cell_type = np.where(rng.random(grid.cells) < 0.7, CELL_FLUID, 0).astype(np.uint8)
    faces = [rng.standard_normal(shape) for shape in grid.face_shapes]
    fluid_faces = grid.fluid_adjacent_faces(cell_type)
    _, result = project(PoissonSolver(grid), faces, cell_type, fluid_faces, 0.01, 1000.0, Solve(tolerance=1e-12))
    assert result.residual <= 1e-12
    assert np.abs(divergence(grid, faces)[cell_type == CELL_FLUID]).max() < 1e-9
    assert all(np.all(face[solid] == 0) for face, solid in zip(faces, grid.solid_faces))


@pytest.mark.parametrize("preconditioner", ["mic0", "ic0", "none"])
def test_pcg_meets_the_relative_residual_of_every_preconditioner(preconditioner):
    case = load_case(CASES / "dense_blob", SMALL_BLOB).case
    grid = Grid(case)
    rng = np.random.default_rng(4)
    fluid = rng.random(grid.cells) < 0.8
    rhs = rng.standard_normal(grid.cells)
    x, result = poisson.solve_poisson(grid, fluid, rhs, Solve(tolerance=1e-9, preconditioner=preconditioner))
    matrix = poisson.poisson_matrix(grid, fluid)
    cells = matrix.unknown_cells()
    b = grid.h**2 * rhs.ravel(order="F")[cells]
    true_residual = np.linalg.norm(b - matrix.to_csr(cells) @ x.ravel(order="F")[cells]) / np.linalg.norm(b)
    assert result.residual == pytest.approx(true_residual, rel=1e-6, abs=1e-15)
    assert true_residual <= 1e-9
    assert np.all(x[~fluid] == 0)


def sequential_mic0(matrix, tau: float, sigma: float = 0.25) -> np.ndarray:
    """Bridson's MIC(0) loop, cell by cell in lexicographic (x fastest) order."""
    diag, (ax, ay, az) = matrix.diag, matrix.off
    precon = np.zeros(matrix.shape)
    nx, ny, nz = matrix.shape
    at = lambda a, i, j, k: a[i, j, k] if min(i, j, k) >= 0 else 0.0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if not matrix.unknown[i, j, k]:
                    continue
                e = diag[i, j, k]
                pi, pj, pk = at(precon, i - 1, j, k), at(precon, i, j - 1, k), at(precon, i, j, k - 1)
                xi, xj, xk = at(ax, i - 1, j, k), at(ay, i, j - 1, k), at(az, i, j, k - 1)
                e -= (xi * pi) ** 2 + (xj * pj) ** 2 + (xk * pk) ** 2
                e -= tau * (xi * (at(ay, i - 1, j, k) + at(az, i - 1, j, k)) * pi**2
                            + xj * (at(ax, i, j - 1, k) + at(az, i, j - 1, k)) * pj**2
                            + xk * (at(ax, i, j, k - 1) + at(ay, i, j, k - 1)) * pk**2)
                if e < sigma * diag[i, j, k]:
                    e = diag[i, j, k]
                precon[i, j, k] = 1.0 / np.sqrt(e)
    return precon


@pytest.mark.parametrize("tau", [0.97, 0.0])
def test_hyperplane_mic0_factor_equals_the_sequential_recurrence(tau):
    case = load_case(CASES / "dense_blob", ["domain.cells=[6,6,6]"]).case
    grid = Grid(case)
    fluid = np.random.default_rng(9).random(grid.cells) < 0.75
    matrix = poisson.poisson_matrix(grid, fluid)
    fast = pcg.mic0_inverse_diagonal(matrix, tau).reshape(grid.cells, order="F")
    np.testing.assert_allclose(fast, sequential_mic0(matrix, tau), rtol=1e-13, atol=0)


def test_mic0_needs_fewer_iterations_than_plain_cg():
    case = load_case(CASES / "dense_blob", ["domain.cells=[16,16,16]"]).case
    grid = Grid(case)
    fluid = np.ones(grid.cells, dtype=bool)
    fluid[:, -2:, :] = False  # air on top
    rhs = np.random.default_rng(5).standard_normal(grid.cells)
    iterations = {
        kind: poisson.solve_poisson(grid, fluid, rhs, Solve(tolerance=1e-8, preconditioner=kind))[1].iterations
        for kind in ("mic0", "none")
    }
    assert iterations["mic0"] < 0.6 * iterations["none"]


def test_closed_full_container_pins_one_cell_and_solves_exactly():
    case = load_case(CASES / "taylor_green_box", taylor_green(12)).case
    grid = Grid(case)
    fluid = np.ones(grid.cells, dtype=bool)
    rhs = np.random.default_rng(6).standard_normal(grid.cells)
    rhs -= rhs.mean()  # zero net flux, as a divergence with closed walls has
    x, result = poisson.solve_poisson(grid, fluid, rhs, Solve(tolerance=1e-12))
    assert x.ravel(order="F")[0] == 0.0
    assert result.residual <= 1e-12
    # the dropped equation holds too: the full (singular) operator reproduces the rhs everywhere
    laplacian = poisson.open_face_counts(grid) * x
    for axis in range(3):
        for shift in (1, -1):
            neighbour = np.roll(x, shift, axis=axis)
            edge = [slice(None)] * 3
            edge[axis] = 0 if shift == 1 else -1
            neighbour[tuple(edge)] = 0.0
            laplacian -= neighbour
    np.testing.assert_allclose(laplacian, grid.h**2 * rhs, atol=1e-9 * np.abs(grid.h**2 * rhs).max())


def test_still_tank_stays_still():
    case, solver = build("hydrostatic_tank", TANK)
    start = np.array(solver.positions)
    for _ in range(20):
        solver.step()
    assert metrics.max_speed(solver.velocities) < 1e-6
    assert np.abs(np.asarray(solver.positions) - start).max() < 1e-7
    # hydrostatic pressure: rho g (depth of the cell centre + h/2), p = 0 in the air cell above
    h, rho, g = case.cell_size, case.physics.density, 9.81
    column = solver.pressure[3, :, 0]
    depth = (8 - np.arange(8)) * h
    np.testing.assert_allclose(column[:8], rho * g * depth, rtol=1e-6)


def test_p2g_then_g2p_reproduces_uniform_flow():
    case = load_case(CASES / "dense_blob", SMALL_BLOB).case
    grid = Grid(case)
    rng = np.random.default_rng(7)
    points = cloud(case, 3000, rng).T.copy()
    flow = np.array([1.5, -2.0, 0.25])
    velocities = np.repeat(flow[:, None], points.shape[1], axis=1)
    stencils = transfer.Sampler(points, grid).faces()
    faces, _ = transfer.particles_to_grid(stencils, points, velocities)
    back, _ = transfer.grid_to_particles(stencils, faces, faces, velocities, "flip", 0.95)
    np.testing.assert_allclose(back, velocities, rtol=0, atol=1e-13)
    np.testing.assert_allclose(transfer.grid_to_particles(stencils, faces, faces, velocities, "pic", 0)[0],
                               velocities, rtol=0, atol=1e-13)


def test_apic_keeps_linear_and_angular_momentum_of_a_rigid_rotation():
    case = load_case(CASES / "dense_blob", SMALL_BLOB).case
    grid = Grid(case)
    rng = np.random.default_rng(8)
    points = cloud(case, 4000, rng, margin=1.5 * grid.h).T.copy()  # away from the clamped wall rows
    centre = grid.size[:, None] / 2
    omega = np.array([0.3, -1.0, 0.6])
    rotation = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    velocities = rotation @ (points - centre) + np.array([[0.2], [0.0], [-0.1]])
    affine = np.repeat(rotation[:, :, None], points.shape[1], axis=2)
    stencils = transfer.Sampler(points, grid).faces()
    faces, _ = transfer.particles_to_grid(stencils, points, velocities, affine)
    back, _ = transfer.grid_to_particles(stencils, faces, faces, velocities, "apic", 0)
    back_affine = transfer.apic_affine(stencils, faces)
    momentum = lambda v: v.sum(axis=1)
    angular = lambda v: np.cross(points - centre, v, axis=0).sum(axis=1)
    np.testing.assert_allclose(momentum(back), momentum(velocities), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(angular(back), angular(velocities), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back_affine, affine, atol=1e-10)


def test_density_estimate_is_one_in_uniformly_seeded_cells_and_matches_the_metric():
    case, solver = build("hydrostatic_tank", ["jitter=0"])
    start = seed_particles(case).positions  # the constructor's stage 1 estimates the initial particles
    np.testing.assert_allclose(solver.density, metrics.density_ratio(start, case), rtol=1e-12, atol=1e-12)
    solver.step()
    # below the surface row; float32 input positions limit the agreement
    np.testing.assert_allclose(solver.density[:, :7, :], 1.0, rtol=1e-6)
    # the step ends with stage 1 on the positions it leaves
    np.testing.assert_allclose(solver.density, metrics.density_ratio(np.asarray(solver.positions), case),
                               rtol=1e-12, atol=1e-12)


def _positions_the_closing_estimate_sees(solver: NumpySolver) -> list[np.ndarray]:
    """Records, each step, the positions its closing stage 1 estimates (moved, not yet corrected)."""
    seen = []

    def recorded(stage):
        def run(ctx):
            seen.append(np.array(solver.positions))
            stage(ctx)
        return run

    solver._stages = [(name, recorded(stage) if name == "density_estimate" else stage)
                      for name, stage in solver._stages]
    return seen


@pytest.mark.parametrize("alpha, beta", [(1.05, 0.0), (1.2, 0.5), (0.9, 1.0)])
def test_threshold_fires_exactly_when_a_cell_exceeds_alpha_plus_beta_count_ratio(alpha, beta):
    overrides = SMALL_BLOB + [f"density_correction.alpha={alpha}", f"density_correction.beta={beta}"]
    case, solver = build("dense_blob", overrides)
    seen = _positions_the_closing_estimate_sees(solver)
    for _ in range(4):
        stats = solver.step()  # its correction ends it, from the estimate of the moved particles
        before = seen[-1]
        ratio = metrics.density_ratio(before, case)
        counts = metrics.particle_counts(before, case)
        fluid = metrics.fluid_mask(before, case)
        over = fluid & (ratio > alpha + beta * counts / case.particles_per_cell)
        assert stats["dc_cells_over"] == int(over.sum())
        assert stats["dc_triggered"] == bool(over.any())


def test_threshold_boundary_is_strict():
    cells = (2, 1, 1)
    estimate = density.DensityEstimate(ratio=np.array([1.25, 1.2500001]).reshape(cells),
                                       counts=np.array([5, 5]).reshape(cells))
    fluid = np.full(cells, CELL_FLUID, dtype=np.uint8)
    settings = DensityCorrection(alpha=1.0, beta=0.5)
    triggered = density.over_threshold(estimate, fluid, settings, particles_per_cell=10)
    assert triggered.ravel().tolist() == [False, True]


def test_density_correction_lowers_max_density_of_an_over_packed_blob():
    overrides = SMALL_BLOB + ["effects=[density_correction]", "density_correction.mode=always"]
    case, solver = build("dense_blob", overrides)
    start = metrics.density_ratio(seed_particles(case).positions, case).max()
    stats = solver.step()
    after = metrics.density_ratio(solver.positions, case).max()
    assert stats["dc_triggered"] and stats["dc_solve_cells"] > 0
    assert start > 3.0 and after < 0.8 * start
    assert np.abs(solver.velocities).max() == 0.0  # the correction moves positions only


def test_local_scope_solves_a_separate_blob_on_fewer_cells_than_global():
    solved = {}
    for scope in ("global", "local"):
        blob_over_a_pool = "fluid=[{box: {min: [0, 0.15, 0], max: [0.06, 0.21, 0.06]}, density_ratio: 4}, " \
                         "{box: {min: [0, 0, 0], max: [0.25, 0.1, 0.25]}}]"
        _, solver = build("dense_blob", ["domain.cells=[12,12,12]", blob_over_a_pool,
                                         f"density_correction.scope={scope}", "density_correction.margin=1"])
        solved[scope] = solver.step()["dc_solve_cells"]
    assert 0 < solved["local"] < solved["global"]


def test_cfl_step_lands_on_output_times_and_stays_below_the_cfl_limit():
    case, solver = build("dam_break_2d", SMALL_DAM)
    every = case.time.output_every
    for _ in range(15):
        stats = solver.step()
        assert stats["dt"] <= min(stats["cfl_dt"], case.time.dt_max) * (1 + 1e-12)
    records = solver.advance_to(3 * every)
    assert solver.time == pytest.approx(3 * every, abs=1e-15)
    assert all(r["dt"] > 0 for r in records)


def test_step_below_dt_min_raises_unstable_error():
    case = load_case(CASES / "dam_break_2d", SMALL_DAM + ["time.dt_min=1e-3", "time.dt_max=2e-3"]).case
    particles = seed_particles(case)
    fast = Particles(particles.positions, np.full_like(particles.velocities, 50.0))
    solver = NumpySolver(case, fast)
    with pytest.raises(UnstableStepError, match="below dt_min"):
        solver.step()


def test_viscosity_dissipates_taylor_green_energy_alike_implicit_and_explicit():
    energies = {}
    for method in ("implicit", "explicit"):
        case, solver = build("taylor_green_box", taylor_green(16, [f"viscosity_solver.method={method}"]))
        start = metrics.kinetic_energy(solver.velocities, case)
        for _ in range(5):
            solver.step()
        energies[method] = metrics.kinetic_energy(solver.velocities, case) / start
    assert energies["implicit"] < 1.0 and energies["explicit"] < 1.0
    assert energies["implicit"] == pytest.approx(energies["explicit"], rel=1e-3)


def test_run_stage_reruns_one_stage_and_times_it():
    _, solver = build("hydrostatic_tank")
    with pytest.raises(ValueError):
        solver.run_stage("p2g")  # nothing to re-run before the first step
    solver.step()
    for stage in ("density_estimate", "p2g", "forces", "pressure", "extrapolate", "g2p", "advect", "g2p"):
        assert solver.run_stage(stage) > 0
    with pytest.raises(ValueError):
        solver.run_stage("density_correction")  # not enabled in this case


HARD_SCENES = {
    "blob_8x": ("dense_blob", SMALL_BLOB + ["fluid.0.density_ratio=8", "density_correction.mode=always"]),
    "jet_into_wall": ("dam_break_2d", SMALL_DAM + ["fluid.0.velocity=[6,0,0]", "transfer.scheme=apic"]),
    "dt_far_above_cfl": ("dam_break_2d", SMALL_DAM + ["time.cfl=8", "time.dt_max=0.05"]),
    "one_cell": ("dense_blob", SMALL_BLOB + ["fluid=[{box: {min: [0.1, 0.1, 0.1], max: [0.13, 0.13, 0.13]}}]"]),
    "single_particle": ("dense_blob", SMALL_BLOB + ["particles_per_cell=1",
                                                    "fluid=[{box: {min: [0.1, 0.1, 0.1], max: [0.131, 0.131, 0.131]}}]"]),
    "empty_domain": ("dense_blob", SMALL_BLOB + ["fluid=[]"]),
    "fluid_touching_every_wall": ("taylor_green_box", taylor_green(12, ["physics.gravity=[0,-9.81,0]"])),
    "obstacle": ("dam_break_obstacle", ["domain.cells=[40,40,1]", "advection=euler"]),
    "anisotropic_grid": ("dam_break_2d", ["domain.size=[0.584,0.0146,0.0146]", "domain.cells=[80,2,2]",
                                          "fluid.0.box.max=[0.146,0.0146,0.0146]"]),
}


@pytest.mark.parametrize("scene", sorted(HARD_SCENES))
def test_particle_count_conserved_and_all_particles_inside_in_hard_scenes(scene):
    name, overrides = HARD_SCENES[scene]
    case, solver = build(name, overrides)
    count = len(solver.positions)
    for _ in range(10):
        solver.step()
    assert len(solver.positions) == count
    assert np.array_equal(np.sort(solver.particle_ids), np.arange(count))
    assert metrics.particles_outside(solver.positions, case) == 0
    assert np.all(np.isfinite(solver.velocities))
    assert np.all(np.isfinite(solver.pressure))
