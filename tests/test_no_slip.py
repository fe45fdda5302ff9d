"""No-slip walls (`boundary.walls`, `obstacles[].walls`; docs/method.md "Boundaries").

Plate start-up (Stokes' first problem, seen from the plate): liquid filling a
channel 0 < y < 1 m moves at U along x when both walls start to hold it,
with viscosity only (no gravity, no pressure). Far from the x walls the flow
is u(y, t) = U [erf(y / 2 sqrt(nu t)) + erf((1 - y) / 2 sqrt(nu t)) - 1]
(the images of the second wall beyond the first are below 1e-9 U at t = 1 s).

Tolerance. The grid discretizes this with the ghost -u beyond each wall and
backward Euler; the 1D model of exactly that scheme (`finite_difference_profile`)
differs from erf by 0.0046 U at h = 1/32, dt = 0.01 s (0.0149 U at 1/16,
0.0022 U at 1/64). APIC transfers an affine profile exactly, so the solver adds
only the transfer's O(h^2) curvature error: the test allows the model's own
error plus 0.002 U (measured with the 1 m channel: 0.0046 U at 1/32, 0.0022 U
at 1/64, C++), and asks the error to at least halve from h = 1/32 to 1/64. The
channel is 1 m long at every refinement and the profile is taken in its
middle quarter: the x walls' zero normal velocity diffuses along x too, and a
channel 16 cells long (0.25 m at 1/64) let it slow the middle by 0.011 U. A wall
placed half a cell inside the fluid instead (the first tangential row zeroed)
misses erf by 0.088 U here, a free-slip wall by 0.91 U.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flipbench.cases import load_case
from flipbench.seeding import seed_particles
from flipbench.solver_api import make_solver
from scenes import CASES, NEEDS_CPP, SMALL_BLOB, SOLVERS, input_order

U, NU, T_END, DT = 0.01, 0.01, 1.0, 0.01  # [m/s], [m^2/s], [s], [s]
N = 32  # cells across the 1 m channel
TRANSFER_ERROR = 0.002  # [U]: APIC's curvature error on top of the grid scheme's
CHANNEL_LENGTH = 1.0  # [m] along x
MIDDLE = 0.125  # [m]: the profile is averaged over |x - L/2| <= MIDDLE


def plate_case(walls: str = "no_slip", obstacle_cells: int = 0, extra: list[str] | None = None, n: int = N):
    """A CHANNEL_LENGTH long channel, 1 m wide above an optional no-slip floor slab, n cells across.

    The length is fixed in metres, so the x walls, whose zero normal velocity diffuses along x
    (sqrt(nu t) = 0.1 m), are as far from the measured middle at every refinement.
    """
    h = 1.0 / n
    lx, ly, floor = CHANNEL_LENGTH, (n + obstacle_cells) * h, obstacle_cells * h
    obstacles = f"[{{min: [0, 0, 0], max: [{lx}, {floor}, {h}], walls: no_slip}}]" if obstacle_cells else "[]"
    overrides = [
        f"domain={{size: [{lx}, {ly}, {h}], cells: [{round(lx * n)}, {n + obstacle_cells}, 1]}}",
        # 1/32 m left empty before the far x wall (more than the 1 cm the liquid travels):
        # particles kept half a spacing from it (method.md stage 8) would otherwise stop
        # from the first step and drag the flow.
        f"fluid=[{{box: {{min: [0, {floor}, 0], max: [{lx - 1.0 / 32}, {ly}, {h}]}}, velocity: [{U}, 0, 0]}}]",
        f"obstacles={obstacles}",
        f"physics={{gravity: [0, 0, 0], density: 1000, viscosity: {NU}}}",
        "effects=[viscosity]",
        f"boundary={{walls: {walls}, front_back: free_slip}}",
        "transfer={scheme: apic}",
        f"time={{end: {T_END}, dt_max: {DT}, output_every: 0.5}}",
        "measurements={}", "checks={}", "jitter=0.0",
    ] + (extra or [])
    return load_case(CASES / "dam_break_2d", overrides).case


def stokes_first_problem(y: np.ndarray, t: float) -> np.ndarray:
    spread = 2.0 * math.sqrt(NU * t)
    return U * np.array([math.erf(a / spread) + math.erf((1.0 - a) / spread) - 1.0 for a in y])


def finite_difference_profile(n: int, t: float) -> np.ndarray:
    """Backward Euler on the n face rows of the channel, ghost -u beyond both walls."""
    c = NU * DT / (1.0 / n) ** 2
    matrix = np.diag(np.full(n, 1.0 + 2.0 * c)) - c * (np.eye(n, k=1) + np.eye(n, k=-1))
    matrix[0, 0] += c
    matrix[-1, -1] += c
    u = np.full(n, U)
    for _ in range(round(t / DT)):
        u = np.linalg.solve(matrix, u)
    return u


def channel_profile(case, solver_name: str, first_row: int = 0, n: int = N) -> np.ndarray:
    """u on the channel's n face rows at t = T_END, averaged over the x faces within MIDDLE of the
    channel's centre (away from the x walls)."""
    solver = make_solver(solver_name, case, seed_particles(case))
    solver.advance_to(T_END)
    u = np.asarray(solver.u)
    x = np.arange(u.shape[0]) / n
    middle = np.abs(x - 0.5 * CHANNEL_LENGTH) <= MIDDLE
    return u[middle, first_row:first_row + n, 0].mean(axis=0)


def error_against_erf(solver_name: str, n: int) -> float:
    """max |u - erf profile| / U of the plate start-up on n cells across."""
    profile = channel_profile(plate_case(n=n), solver_name, n=n)
    return float(np.abs(profile - stokes_first_problem((np.arange(n) + 0.5) / n, T_END)).max()) / U


@pytest.mark.parametrize("solver_name", SOLVERS)
def test_plate_start_up_matches_stokes_first_problem_within_the_schemes_own_error(solver_name):
    exact = stokes_first_problem((np.arange(N) + 0.5) / N, T_END)
    scheme_error = float(np.abs(finite_difference_profile(N, T_END) - exact).max()) / U
    assert scheme_error < 0.006  # the ghost scheme itself (0.0046 U); a shifted wall gives 0.088 U
    error = error_against_erf(solver_name, N)
    assert error <= scheme_error + TRANSFER_ERROR, f"solver vs erf: {error:.4f} U"


@NEEDS_CPP
def test_plate_start_up_error_at_least_halves_when_the_grid_is_refined():
    coarse, fine = error_against_erf("cpp", N), error_against_erf("cpp", 2 * N)
    assert fine <= 0.5 * coarse, f"h = 1/{N}: {coarse:.4f} U, h = 1/{2 * N}: {fine:.4f} U"


@pytest.mark.parametrize("solver_name", SOLVERS)
def test_a_no_slip_obstacle_floor_holds_the_liquid_like_a_domain_wall(solver_name):
    """The floor is an obstacle slab 4 cells thick (ghost faces inside it); the ceiling the domain wall."""
    profile = channel_profile(plate_case(obstacle_cells=4, extra=["boundary.walls=no_slip"]), solver_name,
                              first_row=4)
    exact = stokes_first_problem((np.arange(N) + 0.5) / N, T_END)
    model_error = float(np.abs(finite_difference_profile(N, T_END) - exact).max()) / U
    error = float(np.abs(profile - exact).max()) / U
    assert error <= model_error + TRANSFER_ERROR, f"{error:.4f} U"


@pytest.mark.parametrize("solver_name", SOLVERS)
def test_free_slip_walls_leave_the_uniform_flow_alone(solver_name):
    """Flat across the channel (measured spread 3.5e-5 U; no slip makes it 0.91 U): the x walls
    slow all rows about alike, by 0.2 % at columns 4..12."""
    profile = channel_profile(plate_case(walls="free_slip"), solver_name)
    assert np.ptp(profile) <= 1e-3 * U
    assert np.abs(profile - U).max() <= 0.01 * U


def test_the_schema_default_is_free_slip_everywhere():
    case = load_case(CASES / "dam_break_obstacle").case
    assert case.boundary.walls == "free_slip"
    assert case.boundary.no_slip_axes == (False, False, False)
    assert not any(case.boundary.obstacle_no_slip(o) for o in case.obstacles)
    front_back = load_case(CASES / "dam_break_2d", ["boundary={walls: no_slip, front_back: free_slip}"]).case
    assert front_back.boundary.no_slip_axes == (True, True, False)


# --------------------------------------------------------------------------- resampling


def test_resampled_particles_take_the_grid_velocity_with_the_wall_ramp_numpy():
    """Resampling (method.md stage 2) samples the grid as G2P does: within half a cell of a no-slip
    floor u carries the ramp 2 y / h, and APIC's c_p its gradient. It took the free-slip sample
    before. (The C++ solver: density_correction_test.cpp, ResampledVelocitiesCarryTheNoSlipWallRamp.)"""
    from flipbench_numpy.grid import Grid
    from flipbench_numpy.resample import Resampler

    case = load_case(CASES / "dense_blob", [*SMALL_BLOB, "boundary.walls=no_slip", "transfer.scheme=apic"]).case
    grid, h = Grid(case), case.cell_size
    points = np.tile(np.array([[4.5], [0.5], [4.5]]) * h, 40)  # stacked on the centre of floor cell (4, 0, 4)
    velocities, affine = np.zeros((3, 40)), np.zeros((3, 3, 40))
    faces = [np.full(shape, 1.0 if axis == 0 else 0.0) for axis, shape in enumerate(grid.face_shapes)]
    ratio, solve = np.zeros(grid.cells), np.zeros(grid.cells, dtype=bool)
    ratio[4, 0, 4], solve[4, 0, 4] = 5.0, True
    assert Resampler(grid, case.seed, 1, case.density_correction.resample_above)(
        points, velocities, affine, faces, ratio, solve) == 1
    y, z = points[1] / h, points[2] / h
    assert (z > 3).all() and (y < 0.5).any()  # only the floor's ramp applies, and to some particles
    ramp = np.minimum(1.0, 2.0 * y)
    np.testing.assert_allclose(velocities[0], ramp, rtol=0, atol=1e-12)
    assert not velocities[1:].any()
    np.testing.assert_allclose(affine[0, 1], np.where(ramp < 1, 2.0 / h, 0.0), rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- cross-solver

TIGHT = ["pressure.tolerance=1e-8", "pressure.max_iterations=2000",
         "viscosity_solver.tolerance=1e-10", "viscosity_solver.max_iterations=2000"]
NO_SLIP_DAM = ["domain.cells=[40,40,1]", "boundary.walls=no_slip",
               "obstacles=[{min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146]}]",
               "physics.viscosity=1e-3", "effects=[gravity, pressure, viscosity]"] + TIGHT
CROSS_VARIANTS = {
    "pic_euler": ["transfer.scheme=pic", "advection=euler"],
    "flip_rk2": ["transfer.scheme=flip", "advection=rk2"],
    "apic_rk2_explicit_viscosity": ["transfer.scheme=apic", "advection=rk2", "viscosity_solver.method=explicit"],
    "free_slip_obstacle_in_no_slip_box": [
        "transfer.scheme=flip", "advection=rk2",
        "obstacles=[{min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146], walls: free_slip}]"],
}


@NEEDS_CPP
@pytest.mark.parametrize("variant", sorted(CROSS_VARIANTS))
def test_both_solvers_agree_with_no_slip_walls_after_10_steps(variant):
    case = load_case(CASES / "dam_break_2d", NO_SLIP_DAM + CROSS_VARIANTS[variant]).case
    particles = seed_particles(case)
    cpp, python = make_solver("cpp", case, particles), make_solver("python", case, particles)
    for _ in range(10):
        cpp.step()
        python.step()
    size = np.asarray(case.domain.size)
    positions = float((np.abs(input_order(cpp, cpp.positions) - input_order(python, python.positions)) / size).max())
    v_cpp, v_py = input_order(cpp, cpp.velocities), input_order(python, python.velocities)
    velocities = float(np.abs(v_cpp - v_py).max() / np.abs(v_py).max())
    assert max(positions, velocities) <= 1e-4, {"positions": positions, "velocities": velocities}
    # The walls act: the same run with free slip differs by far more than the tolerance.
    free = load_case(CASES / "dam_break_2d", NO_SLIP_DAM + CROSS_VARIANTS[variant]
                     + ["boundary.walls=free_slip"]).case
    free_cpp = make_solver("cpp", free, particles)
    for _ in range(10):
        free_cpp.step()
    assert float(np.abs(input_order(free_cpp, free_cpp.velocities) - v_cpp).max() / np.abs(v_py).max()) > 1e-3


# --------------------------------------------------------------------------- OpenFOAM patch type

@pytest.mark.parametrize(("overrides", "patch"), [
    ([], "slip"),
    (["boundary={walls: no_slip, front_back: free_slip}"], "noSlip"),
])
def test_the_openfoam_case_writes_the_wall_patch_type_of_the_case(tmp_path, overrides, patch):
    from flipbench.references import openfoam

    case = load_case(CASES / "dam_break_2d", overrides).case
    walls = openfoam.case_walls(case)
    openfoam.write_foam_case(tmp_path, case, openfoam.foam_grid(case, 16), walls)
    velocity = (tmp_path / "0" / "U").read_text()
    assert walls == patch
    assert f"type {patch};" in " ".join(velocity.split())


@pytest.mark.parametrize("overrides", [
    ["boundary.walls=no_slip"],  # no-slip front and back cannot be a 2D (empty) interFoam case
    ["obstacles=[{min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146], walls: no_slip}]"],  # two conditions
])
def test_the_openfoam_case_refuses_wall_conditions_it_cannot_express(overrides):
    from flipbench.references import openfoam

    case = load_case(CASES / "dam_break_2d", overrides).case
    with pytest.raises(openfoam.OpenFoamFailed):
        openfoam.case_walls(case)
