"""The volume metric: mass / mean density over the cells the liquid fills (docs/run-folder.md).

Each test names the definition it would catch: today's measure before this one,
sum_i min(f_i, 1) h^3, read the seeding's jitter as lost volume; a rest volume
N h^3 / N_max ignores compression; a mean over all fluid cells counts the
partly covered surface cells; a mean of the liquid fraction misses the
obstacles' ghost density.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from flipbench import checks, metrics
from flipbench.schema import Case
from flipbench.seeding import seed_particles
from scenes import lattice_points


def make_case(cells, h=0.01, ppc=8, fill=0.5, jitter=0.5, seed=1, obstacles=(), drift_max=None):
    """A box of `cells` with liquid filling the lower `fill` of it (for the harness seeding)."""
    size = [n * h for n in cells]
    return Case.model_validate({
        "schema": 1, "name": "volume", "domain": {"size": size, "cells": list(cells)},
        "fluid": [{"box": {"min": [0, 0, 0], "max": [size[0], size[1] * fill, size[2]]}}],
        "particles_per_cell": ppc, "seed": seed, "jitter": jitter,
        "obstacles": [{"min": lo, "max": hi} for lo, hi in obstacles],
        "checks": {"volume_drift_max": drift_max},
    })


def measured(case, points):
    points = np.asarray(points, dtype=np.float64)
    return metrics.measure(case, metrics.Views(points, np.zeros_like(points)), after_step=False).row


def rest_volume(case, points):
    return len(points) * case.cell_size**3 / case.particles_per_cell


def lattice_below(case, per_cell, height):
    """The lattice of `per_cell` sites per cell and axis, cut at y < height [m]."""
    points = lattice_points(case, per_cell)
    return points[points[:, 1] < height]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_jittered_seeding_reads_the_volume_of_the_same_particles_on_a_perfect_lattice(seed):
    """The harness seeding with jitter 0.5 and without: the same N particles, the same liquid.

    Tolerance: three standard errors of the mean rho/rho0 over the filled cells of the
    jittered field, sigma_cell / sqrt(n) (an upper bound: the splat conserves mass, so the
    cells' errors are anticorrelated and the real spread is smaller; ~2e-4 measured against
    a bound of ~4e-3 on 896 cells). The old measure differed by the over-full excess
    E = sum max(f - 1, 0), ~1.4 % here: the test checks that E is far outside the tolerance.
    """
    jittered, perfect = make_case((32, 16, 4), seed=seed), make_case((32, 16, 4), seed=seed, jitter=0.0)
    points_j = seed_particles(jittered).positions
    points_p = seed_particles(perfect).positions
    assert len(points_j) == len(points_p) == 32 * 8 * 4 * 8
    row_j, row_p = measured(jittered, points_j), measured(perfect, points_p)
    assert row_p["volume"] == pytest.approx(rest_volume(perfect, points_p), rel=1e-6)  # the lattice reads 1

    positions = np.asarray(points_j, dtype=np.float64)
    solid = metrics.solid_mask(jittered)
    filled = metrics.filled_mask(metrics.fluid_mask(positions, jittered, solid), solid)
    values = metrics.density_ratio(positions, jittered)[filled]
    tolerance = 3 * values.std(ddof=1) / math.sqrt(values.size)
    assert row_j["volume"] / row_p["volume"] - 1 == pytest.approx(0.0, abs=tolerance)
    assert row_j["rho_mean"] == pytest.approx(1.0, abs=tolerance)

    excess = np.maximum(metrics.liquid_fraction(positions, jittered) - 1.0, 0.0).sum()
    assert excess * jittered.cell_size**3 / row_p["volume"] > 2 * tolerance  # the old measure's error


@pytest.mark.parametrize(("per_cell", "factor"), [((2, 3, 2), 1.5), ((3, 3, 3), 27 / 8), ((2, 4, 2), 2.0)])
def test_uniformly_compressed_lattice_reads_its_rest_volume_divided_by_the_compression(per_cell, factor):
    """A lattice of 8 per cell squeezed (per_cell sites per cell and axis) is liquid at rho/rho0 =
    factor: V = V_rest / factor, the box it fills, floor and walls included. A rest volume
    N h^3 / N_max would read V_rest."""
    case = make_case((8, 8, 4), ppc=8)
    points = lattice_below(case, per_cell, 5 * case.cell_size)
    row = measured(case, points)
    assert row["rho_mean"] == pytest.approx(factor, rel=1e-12)
    assert row["volume"] == pytest.approx(rest_volume(case, points) / factor, rel=1e-12)
    assert row["volume"] == pytest.approx(8 * 5 * 4 * case.cell_size**3, rel=1e-12)


@pytest.mark.parametrize("rows", [7, 11])  # surfaces at 3.5 h and 5.5 h: the top cell row half covered
def test_partly_covered_surface_cells_do_not_bias_the_volume(rows):
    """Two fill heights of a resting lattice read their exact volume W D H. The half-covered
    top row reads rho/rho0 = 0.5 and is left out of the mean (it touches air); a mean over
    all fluid cells would read 9 % (11 rows) to 14 % (7 rows) more, more the shallower the liquid."""
    case = make_case((8, 8, 4), ppc=8)
    height = rows * case.cell_size / 2
    points = lattice_below(case, 2, height)
    row = measured(case, points)
    assert row["volume"] == pytest.approx(8 * 4 * case.cell_size**2 * height, rel=1e-12)
    assert row["rho_mean"] == pytest.approx(1.0, rel=1e-12)
    solid = metrics.solid_mask(case)
    fluid = metrics.fluid_mask(points, case, solid)
    filled = metrics.filled_mask(fluid, solid)
    top = rows // 2
    assert fluid[:, top].all() and not filled[:, top].any() and filled[:, :top].all()
    ratio = metrics.density_ratio(points, case)
    assert ratio[:, top] == pytest.approx(0.5)
    assert rest_volume(case, points) / ratio[fluid].mean() > 1.08 * row["volume"]  # the wrong mean


def test_liquid_against_an_obstacle_reads_its_volume_with_the_ghost_density():
    """Liquid at rest filling the space beside an obstacle: the cells next to it read 1 only with
    the obstacle's ghost density (the liquid fraction alone reads 1 - kappa there)."""
    case = make_case((8, 8, 4), ppc=8, obstacles=[((0.05, 0.0, 0.0), (0.08, 0.08, 0.04))])
    points = lattice_below(case, 2, 0.04)
    points = points[points[:, 0] < 0.05]
    row = measured(case, points)
    assert row["volume"] == pytest.approx(5 * 4 * 4 * case.cell_size**3, rel=1e-12)
    assert row["rho_mean"] == pytest.approx(1.0, rel=1e-12)
    solid = metrics.solid_mask(case)
    filled = metrics.filled_mask(metrics.fluid_mask(points, case, solid), solid)
    assert filled[4, 0].all()  # the obstacle is not air: the cells beside it are filled
    assert metrics.liquid_fraction(points, case)[4, 0] == pytest.approx(1 - metrics.ghost_weight(8))


def test_a_spray_without_filled_cells_counts_at_rest_density():
    """Droplets with air between them: no cell is filled, the grid resolves no density, so
    rho_mean is NaN and V is the rest volume N h^3 / N_max (not the ~1/8 splat density of a lone
    particle, which would read 8x the liquid). The drift stays finite and the check evaluates."""
    case = make_case((8, 8, 4), ppc=8, drift_max=0.01)
    h = case.cell_size
    cells = np.stack(np.meshgrid(*[np.arange(0, n, 2) for n in (8, 8, 4)], indexing="ij"), -1).reshape(-1, 3)
    points = (cells + 0.5) * h
    assert metrics.filled_mask(metrics.fluid_mask(points, case), metrics.solid_mask(case)).sum() == 0
    row = measured(case, points)
    assert math.isnan(row["rho_mean"])
    assert row["volume"] == pytest.approx(rest_volume(case, points), rel=1e-12)
    assert metrics.volume(len(points), math.nan, case) == row["volume"]

    moved = metrics.measure(case, metrics.Views(points + 0.2 * h, np.zeros_like(points)),
                            initial_volume=row["volume"]).row
    assert moved["volume_drift"] == pytest.approx(0.0, abs=1e-12)
    frame = pd.DataFrame([{"time": 0.0, "step": 0, **row}, {"time": 0.1, "step": 1, **moved}])
    result = checks.volume_drift_max(checks.CheckContext(case, frame))
    assert result.passed is True and result.value == pytest.approx(0.0, abs=1e-12)


def test_mean_density_is_nan_without_filled_cells_and_the_mean_of_them_otherwise():
    ratio = np.array([0.5, 1.2, 0.8, 3.0]).reshape(4, 1, 1)
    filled = np.array([False, True, True, False]).reshape(4, 1, 1)
    assert metrics.mean_density(ratio, filled) == pytest.approx(1.0)
    assert math.isnan(metrics.mean_density(ratio, np.zeros_like(filled)))
