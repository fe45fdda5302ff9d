"""Metrics against small grids whose answers are computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flipbench import metrics
from flipbench.schema import Case
from scenes import lattice_points


def make_case(cells=(4, 4, 1), h=0.5, ppc=8, obstacles=(), dam=None, gauges=(), gravity=(0, -9.81, 0)):
    size = [n * h for n in cells]
    return Case.model_validate({
        "schema": 1, "name": "hand", "domain": {"size": size, "cells": list(cells)},
        "particles_per_cell": ppc, "obstacles": [{"min": lo, "max": hi} for lo, hi in obstacles],
        "physics": {"gravity": list(gravity), "density": 1000.0},
        "measurements": {"dam": dam, "gauges": list(gauges)},
    })


def lattice(case, per_axis=2):
    """per_axis^3 particles per cell on a regular lattice at the sub-cell centres."""
    return lattice_points(case, per_axis)


# --------------------------------------------------------------------------- density


def test_uniform_lattice_has_density_ratio_one_in_every_cell_including_walls():
    case = make_case(cells=(3, 2, 2), ppc=8)
    ratio = metrics.density_ratio(lattice(case, 2), case)
    np.testing.assert_allclose(ratio, 1.0, rtol=0, atol=1e-12)


def test_single_particle_splats_trilinear_weights_to_cell_centres():
    case = make_case(cells=(4, 4, 4), h=1.0, ppc=2)
    # g = x/h - 0.5 = (0.75, 1.0, 1.0): 1/4 to cell i = 0, 3/4 to cell i = 1, all in j = k = 1
    ratio = metrics.density_ratio(np.array([[1.25, 1.5, 1.5]]), case)
    expected = np.zeros((4, 4, 4))
    expected[0, 1, 1], expected[1, 1, 1] = 0.25 / 2, 0.75 / 2
    np.testing.assert_allclose(ratio, expected, atol=1e-15)


def test_weight_beyond_a_wall_is_folded_back_and_air_cells_get_no_ghost_density():
    """A domain wall mirrors the particle: its 0.4 of the x weight beyond the wall is the mirror
    image's weight on the wall cell (the splat dropped it and added a fixed ghost density before)."""
    case = make_case(cells=(2, 2, 1), h=1.0, ppc=8)  # kappa = 1/8: a fixed ghost would show
    ratio = metrics.density_ratio(np.array([[0.1, 0.5, 0.5]]), case)
    assert ratio[0, 0, 0] == pytest.approx(1.0 / 8)
    assert ratio.sum() == pytest.approx(1.0 / 8)


def test_without_obstacles_the_density_is_the_liquid_fraction_and_sums_to_the_mass():
    """Walls mirror the particles, so without obstacles stage 1's density and the liquid fraction
    are one field, and it sums to N / N_max (each particle adds exactly 1/N_max): the mass that
    the volume divides by the mean density (tests/test_volume.py)."""
    case = make_case(cells=(5, 4, 2), h=0.5, ppc=8)
    rng = np.random.default_rng(3)
    points = rng.uniform(0.0, 1.0, size=(300, 3)) * np.asarray(case.domain.size)
    fraction = metrics.liquid_fraction(points, case)
    np.testing.assert_allclose(metrics.density_ratio(points, case), fraction, atol=1e-12)
    assert fraction.sum() == pytest.approx(300 / 8)


@pytest.mark.parametrize("per_axis", [2, 3])
def test_resting_layer_reads_one_next_to_one_two_and_three_walls(per_axis):
    """A lattice layer filling a corner region reads 1 in its cells on a floor, an edge and a corner.

    The old estimate folded a wall weight back (fine for this lattice) but never counted an
    obstacle: a cell next to one read 1 - kappa. Here the obstacle cells count as liquid at rest.
    """
    case = make_case(cells=(6, 6, 6), h=1.0, ppc=per_axis**3, obstacles=[((4, 0, 0), (6, 6, 6))])
    points = lattice(case, per_axis)
    points = points[(points[:, 0] < 4) & (points[:, 1] < 3)]  # a layer 3 cells deep against the obstacle
    ratio = metrics.density_ratio(points, case)
    buried = np.zeros(case.cells, dtype=bool)
    buried[:4, :2, :] = True  # cells of the layer that do not touch air (the top row does)
    np.testing.assert_allclose(ratio[buried], 1.0, atol=1e-12)
    assert metrics.ghost_weight(per_axis**3) == pytest.approx({2: 1 / 8, 3: 1 / 9}[per_axis])


def test_density_histogram_and_percentiles_of_known_fluid_cells():
    ratio = np.array([0.5, 1.0, 1.0, 1.2, 7.0]).reshape(5, 1, 1)
    fluid = np.array([True, True, True, True, False]).reshape(5, 1, 1)  # 7.0 is not fluid
    counts = metrics.density_histogram(ratio, fluid)
    edges = metrics.HISTOGRAM_EDGES
    expected = np.zeros(len(edges) - 1, dtype=int)
    expected[10] += 1  # [0.50, 0.55)
    expected[20] += 2  # [1.00, 1.05)
    expected[24] += 1  # [1.20, 1.25): 1.2 sits on an edge and belongs to the bin it opens
    np.testing.assert_array_equal(counts, expected)
    stats = metrics.density_stats(ratio, fluid)
    # linear percentiles over sorted [0.5, 1, 1, 1.2]: index 0.95*3 = 2.85 -> 1 + 0.85*0.2
    assert stats["rho_p50"] == pytest.approx(1.0)
    assert stats["rho_p95"] == pytest.approx(1.17)
    assert stats["rho_p99"] == pytest.approx(1.194)
    assert stats["rho_max"] == pytest.approx(1.2)
    assert stats["frac_rho_over_1p1"] == pytest.approx(0.25)


def test_histogram_bins_cover_every_positive_ratio():
    edges = metrics.HISTOGRAM_EDGES
    assert edges[0] == 0.0 and edges[-1] == math.inf and np.all(np.diff(edges) > 0)
    ratio = np.array([0.0, 1e-9, 1.999, 2.0, 15.0, 1e6]).reshape(-1, 1, 1)
    assert metrics.density_histogram(ratio, np.ones_like(ratio, dtype=bool)).sum() == 6


def test_density_stats_of_no_fluid_are_nan_with_zero_overdense_fraction():
    stats = metrics.density_stats(np.zeros((2, 1, 1)), np.zeros((2, 1, 1), dtype=bool))
    assert math.isnan(stats["rho_max"]) and stats["frac_rho_over_1p1"] == 0.0


# --------------------------------------------------------------------------- volume, cells


def test_volume_drift_is_relative_to_the_initial_volume():
    case = make_case(cells=(2, 2, 1), h=1.0, ppc=8)
    full = lattice(case, 2)  # 32 particles, V = 4 m^3
    state = metrics.Views(full[: len(full) // 2], np.zeros((len(full) // 2, 3)))
    measured = metrics.measure(case, state, initial_volume=4.0, after_step=False)
    # the first half of the lattice (x < 1) fills cell column i = 0 exactly: V = 2 (both cells
    # touch air, so none is filled and the liquid counts at rest density)
    assert measured.row["volume"] == pytest.approx(2.0)
    assert measured.row["volume_drift"] == pytest.approx(-0.5)
    assert measured.row["fluid_cells"] == 2


def test_volume_error_compares_with_the_rest_volume_of_the_same_mass_where_the_drift_reads_zero():
    case = make_case(cells=(2, 2, 2), h=1.0, ppc=8)
    for per_axis, packing in ((2, 1.0), (3, 27 / 8)):  # at rest, then packed 3.375x
        points = lattice(case, per_axis)
        measured = metrics.measure(case, metrics.Views(points, np.zeros_like(points)), after_step=False)
        assert measured.row["volume"] == pytest.approx(8.0)  # every cell full either way
        assert measured.row["volume_drift"] == 0.0  # t = 0: its own reference
        assert measured.row["volume_error"] == pytest.approx(1.0 / packing - 1.0)


def test_measure_computes_each_grid_estimate_once_with_the_stand_alone_results(monkeypatch):
    """measure() splats, counts and masks once and builds rho/rho0 from them: bit for bit the same
    numbers as density_ratio, liquid_fraction and fluid_mask called on their own (obstacle, jittered lattice)."""
    from flipbench.metrics import grid

    case = make_case(cells=(6, 6, 6), h=1.0, ppc=8, obstacles=[((4, 0, 0), (6, 3, 6))])
    points = lattice(case, 3) + np.random.default_rng(3).uniform(-0.1, 0.1, (6**3 * 27, 3))
    points = np.clip(points, 0.01, 5.99)[lattice(case, 3)[:, 1] < 4.0]
    calls = {"_splat": 0, "particle_counts": 0, "solid_mask": 0}

    def counted(name, real):
        def call(*args, **kwargs):
            calls[name] += 1
            return real(*args, **kwargs)
        return call

    for name in calls:
        monkeypatch.setattr(grid, name, counted(name, getattr(grid, name)))
    monkeypatch.setattr("flipbench.metrics.measurement.solid_mask", grid.solid_mask)
    got = metrics.measure(case, metrics.Views(points, np.zeros_like(points)), after_step=False)
    assert calls == {"_splat": 1, "particle_counts": 1, "solid_mask": 1}
    monkeypatch.undo()
    ratio = metrics.density_ratio(points, case)
    assert np.array_equal(got.ratio, ratio) and ratio[metrics.solid_mask(case)].max() == 0.0
    assert ratio[metrics.fluid_mask(points, case)].max() > 1.0  # the obstacles' ghost density is in
    fluid, solid = metrics.fluid_mask(points, case), metrics.solid_mask(case)
    rho_mean = metrics.mean_density(ratio, metrics.filled_mask(fluid, solid))
    assert got.row["rho_mean"] == rho_mean and got.row["volume"] == metrics.volume(len(points), rho_mean, case)
    assert got.row["fluid_cells"] == int(metrics.fluid_mask(points, case).sum())
    assert np.array_equal(got.histogram, metrics.density_histogram(ratio, metrics.fluid_mask(points, case)))


def test_solid_cells_are_never_fluid():
    case = make_case(cells=(4, 4, 1), h=1.0, obstacles=[([1, 0, 0], [2, 2, 1])])
    solid = metrics.solid_mask(case)
    assert solid.sum() == 2 and solid[1, 0, 0] and solid[1, 1, 0]
    inside = np.array([[1.5, 0.5, 0.5], [0.5, 0.5, 0.5]])
    fluid = metrics.fluid_mask(inside, case)
    assert fluid.sum() == 1 and fluid[0, 0, 0]


def test_particles_outside_counts_domain_obstacles_and_non_finite():
    case = make_case(cells=(4, 4, 1), h=1.0, obstacles=[([1, 0, 0], [2, 2, 1])])
    x = np.array([
        [0.5, 0.5, 0.5],  # inside
        [4.0, 4.0, 1.0],  # on the far corner: inside the closed domain
        [-1e-6, 1.0, 0.5],  # outside
        [1.5, 1.5, 0.5],  # inside the obstacle
        [2.0, 1.0, 0.5],  # on the obstacle face: not inside it
        [np.nan, 1.0, 0.5],  # not finite
    ])
    assert metrics.particles_outside(x, case) == 3


# --------------------------------------------------------------------------- divergence


def face_grids(case):
    nx, ny, nz = case.cells
    h = case.cell_size
    xu = np.arange(nx + 1)[:, None, None] * h * np.ones((1, ny, nz))
    yv = np.arange(ny + 1)[None, :, None] * h * np.ones((nx, 1, nz))
    return xu, yv, np.zeros((nx, ny, nz + 1))


def test_divergence_of_a_linear_field_is_its_constant_trace():
    case = make_case(cells=(3, 4, 2), h=0.5)
    xu, yv, w = face_grids(case)
    div = metrics.divergence(2.0 * xu, -3.0 * yv, w, case.cell_size)  # du/dx + dv/dy = 2 - 3
    np.testing.assert_allclose(div, -1.0, atol=1e-12)


def test_divergence_stats_of_one_non_zero_face_by_hand():
    case = make_case(cells=(3, 1, 1), h=0.5)
    u = np.zeros((4, 1, 1))
    u[1] = 1.0  # flow out of cell 0 into cell 1: div = +1/h, -1/h, 0
    div = metrics.divergence(u, np.zeros((3, 2, 1)), np.zeros((3, 1, 2)), case.cell_size)
    np.testing.assert_allclose(div.ravel(), [2.0, -2.0, 0.0])
    stats = metrics.divergence_stats(div, np.ones((3, 1, 1), dtype=bool), case.cell_size, speed=2.0)
    assert stats["div_linf"] == pytest.approx(2.0)
    assert stats["div_l2"] == pytest.approx(math.sqrt(8.0 / 3.0))
    assert stats["div_linf_norm"] == pytest.approx(2.0 * 0.5 / 2.0)  # in units of U/h
    only_third = np.array([False, False, True]).reshape(3, 1, 1)
    assert metrics.divergence_stats(div, only_third, 0.5, 2.0)["div_linf"] == 0.0


def test_divergence_of_still_liquid_is_normalised_by_one_metre_per_second():
    div = np.full((1, 1, 1), 4.0)
    stats = metrics.divergence_stats(div, np.ones((1, 1, 1), dtype=bool), h=0.25, speed=0.0)
    assert stats["div_linf_norm"] == pytest.approx(1.0)


def test_measure_reads_divergence_on_the_solvers_fluid_cells_only_after_a_step():
    case = make_case(cells=(3, 1, 1), h=0.5)
    u = np.zeros((4, 1, 1))
    u[1] = 1.0
    cell_type = np.array([metrics.CELL_AIR, metrics.CELL_FLUID, metrics.CELL_AIR], dtype=np.uint8).reshape(3, 1, 1)
    x = np.array([[0.75, 0.25, 0.25]])
    views = metrics.Views(x, np.array([[1.0, 0.0, 0.0]]), u, np.zeros((3, 2, 1)), np.zeros((3, 1, 2)), cell_type)
    assert metrics.measure(case, views).row["div_linf"] == pytest.approx(2.0)
    assert math.isnan(metrics.measure(case, views, after_step=False).row["div_linf"])


# --------------------------------------------------------------------------- energy


def test_kinetic_and_potential_energy_by_hand():
    case = make_case(cells=(2, 2, 1), h=1.0, ppc=8)  # m = 1000 * 1 / 8 = 125 kg
    x = np.array([[0.5, 1.0, 0.5], [1.5, 0.5, 0.5]])
    v = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    assert metrics.kinetic_energy(v, case) == pytest.approx(0.5 * 125 * (5 + 9))
    assert metrics.potential_energy(x, case) == pytest.approx(125 * 9.81 * (1.0 + 0.5))


def test_potential_energy_follows_the_gravity_direction():
    case = make_case(cells=(2, 2, 1), h=1.0, ppc=8, gravity=(-2.0, 0.0, 0.0))
    assert metrics.potential_energy(np.array([[1.5, 0.5, 0.5]]), case) == pytest.approx(125 * 2.0 * 1.5)


# --------------------------------------------------------------------------- dam break


def test_depth_profile_is_the_clipped_depth_integral_averaged_over_z():
    case = make_case(cells=(3, 4, 2), h=0.1)
    ratio = np.zeros((3, 4, 2))
    ratio[0, :, :] = [[1.5, 1.0], [1.0, 1.0], [0.4, 0.2], [0.0, 0.1]]  # 1.5 counts as 1
    ratio[1, 0, :] = [0.3, 0.3]  # a layer a third of a cell thick
    np.testing.assert_allclose(metrics.depth_profile(ratio, case), [0.235, 0.03, 0.0], atol=1e-15)


def test_front_counts_a_floor_layer_thinner_than_half_a_cell():
    """The old rule (floor cells with rho/rho0 >= 0.5) ended this front at x = 0.5 m."""
    case = make_case(cells=(8, 3, 2), h=0.25, dam={"width": 0.5, "height": 0.5})
    ratio = np.zeros((8, 3, 2))
    ratio[0:2, 0:2, :] = 1.0
    ratio[2:4, 0, :] = 0.2  # a 5 cm sheet: well above front_depth = 1 mm
    ratio[6, 0, :] = 1.0  # a detached splash further right does not count
    assert metrics.front_x(ratio, case) == pytest.approx(4 * 0.25)


def test_front_stops_where_the_depth_falls_to_front_depth():
    dam = {"width": 0.5, "height": 0.5, "front_depth": 0.06}
    case = make_case(cells=(8, 3, 1), h=0.25, dam=dam)
    ratio = np.zeros((8, 3, 1))
    ratio[0:3, 0, 0] = 1.0
    ratio[3:5, 0, 0] = 0.2  # a 5 cm sheet: thinner than front_depth, dry
    # The tip reconstruction takes in the first dry column's liquid (the splat smears a tip into
    # it): the sheet moves the front by its share, 0.05/0.25 of a cell, not to its end at 1.25 m.
    assert metrics.front_x(ratio, case) == pytest.approx(3 * 0.25 + 0.05)


def test_column_height_is_the_depth_of_the_wall_column():
    case = make_case(cells=(2, 6, 1), h=0.1, dam={"width": 0.1, "height": 0.3})
    ratio = np.zeros((2, 6, 1))
    ratio[0, :, 0] = [1.0, 1.0, 0.7, 0.3, 1.0, 1.0]  # liquid above a gap still counts
    assert metrics.column_height(ratio, case) == pytest.approx(0.5)


def test_dry_floor_gives_zero_front_and_height():
    case = make_case(cells=(4, 4, 1), h=0.1, dam={"width": 0.1, "height": 0.2})
    ratio = np.zeros((4, 4, 1))
    assert metrics.front_x(ratio, case) == 0.0 and metrics.column_height(ratio, case) == 0.0
    assert metrics.front_x_particles(np.zeros((0, 3)), case) == 0.0


def test_liquid_up_to_the_far_wall_gives_the_tank_length():
    case = make_case(cells=(4, 4, 1), h=0.1, dam={"width": 0.1, "height": 0.2})
    ratio = np.zeros((4, 4, 1))
    ratio[:, 0, 0] = 0.5
    assert metrics.front_x(ratio, case) == pytest.approx(0.4)


def test_water_level_interpolates_the_column_depths_between_centres():
    case = make_case(cells=(4, 5, 1), h=0.1, gauges=[0.25, 0.3, 0.39])
    ratio = np.zeros((4, 5, 1))
    ratio[2, :, 0] = [1.0, 1.0, 0.5, 0.5, 0.0]  # depth 0.3 at x = 0.25
    ratio[3, :, 0] = [1.0, 0.0, 0.0, 0.0, 0.0]  # depth 0.1 at x = 0.35
    out = metrics.dam_metrics(ratio, case)
    assert out["level_0.25"] == pytest.approx(0.3)
    assert out["level_0.3"] == pytest.approx(0.2)
    assert out["level_0.39"] == pytest.approx(0.1)  # beyond the last centre: its depth
    assert math.isnan(out["front_x"]) and math.isnan(out["column_height"])  # no dam
    assert math.isnan(out["front_x_particles"])


# Analytic liquid profiles y < P(x) in the dam_break_2d tank (a = 0.146 m, n^2 a = 0.292 m),
# each with its exact front: where P falls to front_depth = 1 mm.
TANK, A, H0, G, DEPTH = 0.584, 0.146, 0.292, 9.81, 1e-3
RESOLUTIONS = (40, 80, 160)


def ritter(t):
    """Ritter's dry-bed solution at t [s] (before the rarefaction reaches the back wall)."""
    c0 = math.sqrt(G * H0)

    def profile(x):
        xi = (x - A) / t
        return np.where(xi < -c0, H0, np.where(xi < 2 * c0, (2 * c0 - xi) ** 2 / (9 * G), 0.0))
    return profile, A + t * (2 * c0 - 3 * math.sqrt(G * DEPTH))


def wedge(tip, slope=0.2):
    return (lambda x: np.clip(slope * (tip - x), 0.0, H0)), tip - DEPTH / slope


def tongue(tip, thickness):
    """The column plus a flat floor layer `thickness` deep up to `tip`."""
    return (lambda x: np.where(x < A, H0, np.where(x < tip, thickness, 0.0))), tip


def profiles(n):
    h = TANK / n
    tips = [0.3 + f * h for f in (0.05, 0.5, 0.93)]  # the tip at several places in its cell
    yield from (("ritter", *ritter(t)) for t in (0.03, 0.05, 0.08))
    yield from ((f"wedge@{tip:.4f}", *wedge(tip)) for tip in tips)
    yield from ((f"tongue@{tip:.4f}", *tongue(tip, 0.3 * h)) for tip in tips)


def tank_case(n, ppc=8):
    h = TANK / n
    return make_case(cells=(n, n, 1), h=h, ppc=ppc, dam={"width": A, "height": H0})


def rasterize(profile, case, samples=64):
    """(nx, ny, 1) exact area fraction of each cell below y = profile(x)."""
    nx, ny, _ = case.cells
    h = case.cell_size
    x = (np.arange(nx * samples) + 0.5) * h / samples
    fill = np.clip(profile(x)[:, None] / h - np.arange(ny)[None, :], 0.0, 1.0)
    return fill.reshape(nx, samples, ny).mean(axis=1)[:, :, None]


def seed_layer(profile, case, per_cell=(2, 16, 2)):
    """Particles on a lattice of per_cell sites per cell, kept where y < profile(x)."""
    x = lattice_points(case, per_cell)
    return x[x[:, 1] < profile(x[:, 0])]


@pytest.mark.parametrize("n", RESOLUTIONS)
def test_rasterized_profiles_give_the_exact_front_within_half_a_cell(n):
    case = tank_case(n)
    h = case.cell_size
    for name, profile, exact in profiles(n):
        front = metrics.front_x(rasterize(profile, case), case)
        assert abs(front - exact) <= h / 2, f"{name} at {n} cells: front {front:.5f} m, exact {exact:.5f} m"


@pytest.mark.parametrize("n", RESOLUTIONS)
def test_particle_layers_give_the_same_front_as_the_profile(n):
    """Particles seeded in the profile: both the particle front and the grid front (on the
    harness's splat of the same particles) within h/2 of the exact front."""
    case = tank_case(n, ppc=64)
    h = case.cell_size
    for name, profile, exact in profiles(n):
        positions = seed_layer(profile, case)
        row = metrics.dam_metrics(metrics.liquid_fraction(positions, case), case, positions)
        for column in ("front_x", "front_x_particles"):
            assert abs(row[column] - exact) <= h / 2, f"{name} at {n} cells: {column} {row[column]:.5f} m, exact {exact:.5f} m"


def test_measured_dam_break_column_matches_its_seeded_geometry():
    """A seeded 0.5 x 1.0 m column on a 0.25 m grid: front 0.5 m, height 1.0 m."""
    case = make_case(cells=(8, 8, 1), h=0.25, dam={"width": 0.5, "height": 1.0})
    x = lattice(case, 2)
    column = x[(x[:, 0] < 0.5) & (x[:, 1] < 1.0)]
    views = metrics.Views(column, np.zeros_like(column))
    row = metrics.measure(case, views, after_step=False).row
    # The splat smears the edge into the next column; the tip reconstruction puts it back to
    # within h/2 (here 0.14 h); the particle bins see the edge exactly.
    assert abs(row["front_x"] - 0.5) <= 0.25 / 2
    assert row["front_x_particles"] == pytest.approx(0.5)
    assert row["column_height"] == pytest.approx(1.0)
    assert row["volume"] == pytest.approx(0.5 * 1.0 * 0.25)
    assert row["fluid_cells"] == 8


def test_divergence_of_a_nearly_still_box_is_normalised_by_the_floor_speed():
    """A closed still box moves at noise speeds (1e-6 m/s): dividing by them made a
    divergence of 1e-4 1/s look like 5 U/h; the floor sqrt(|g| h) is the scale instead."""
    case = make_case(cells=(1, 1, 1), h=0.01)
    floor = metrics.floor_speed(case)
    assert floor == pytest.approx(math.sqrt(9.81 * 0.01))
    div = np.full((1, 1, 1), 1e-4)
    stats = metrics.divergence_stats(div, np.ones((1, 1, 1), dtype=bool), 0.01, speed=1e-6, floor=floor)
    assert stats["div_linf_norm"] == pytest.approx(1e-4 * 0.01 / floor)
    fast = metrics.divergence_stats(div, np.ones((1, 1, 1), dtype=bool), 0.01, speed=2.0, floor=floor)
    assert fast["div_linf_norm"] == pytest.approx(1e-4 * 0.01 / 2.0)  # above the floor: the speed
