"""Dam-break measurements: depth profile, surge front, column height, water-level gauges."""

from __future__ import annotations

import math

import numpy as np

from ..schema import Case
from .grid import particle_cells

# The dam-break measurements read the depth-integrated liquid height of each
# cell column, H_i = mean_k sum_j min(rho_ijk/rho0, 1) h [m] (z-averaged: the
# slab is quasi-2D), not runs of cells over a density threshold, so a surge
# tongue thinner than one cell still counts as liquid. The same functions
# measure interFoam's alpha.water (references/openfoam.py) and the particles directly.


def depth_profile(ratio: np.ndarray, case: Case) -> np.ndarray:
    """(nx,) liquid height H_i [m] of each cell column: z-average of sum_j min(rho/rho0, 1) h."""
    return np.minimum(np.asarray(ratio, dtype=np.float64), 1.0).sum(axis=1).mean(axis=1) * case.cell_size


def particle_depth_profile(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx,) liquid height [m] from the particles: rest volume in each bin one cell wide / bin area."""
    i = particle_cells(positions, case)[0]
    rest_volume = case.particle_mass / case.physics.density
    area = case.cell_size * case.domain.size[2]
    return np.bincount(i, minlength=case.cells[0]) * rest_volume / area


def surge_front(depth: np.ndarray, h: float, threshold: float) -> float:
    """Right end [m] of the region, contiguous from x = 0, where the column depth exceeds `threshold`.

    Columns give only cell averages, so the tip is reconstructed: from the left
    face of the column before the last wet one, a linear profile with the depth
    and slope of the two columns upstream of it, holding the liquid of the tip
    columns (the last wet one, its upstream neighbour and the first dry one).
    Its length, or the point where it falls to `threshold`, is the front. That
    is exact for a flat tongue and a wedge; it conserves the tip volume, so the
    cloud-in-cell splat's smearing of the tip by half a cell moves it little
    (tests/test_metrics.py: analytic profiles within h/2 at three resolutions).
    Cell averages cannot tell a sheet thinner than a cell that covers exactly
    one column after deep water from a deep tongue ending inside that column:
    it is read as the tongue (up to 3/4 of a cell short).
    """
    depth = np.asarray(depth, dtype=np.float64)
    n = depth.size
    dry = np.flatnonzero(~(depth > threshold))
    if dry.size == 0:
        return n * h
    last = int(dry[0]) - 1
    if last < 0:
        return 0.0
    anchor = max(last - 1, 0)
    top = float(depth[anchor:last + 1].max())
    slope = 0.0
    if anchor >= 2:
        slope = max(0.0, (depth[anchor - 2] - depth[anchor - 1]) / h)
    # depth at the anchor's left face: extrapolated from upstream, but no deeper than the tip
    # columns allow (a thin sheet ahead of deep water is not a continuation of the deep water)
    face = depth[anchor - 1] - slope * h / 2 if anchor >= 1 else top
    face = max(min(face, top + slope * h / 2), top)
    volume = float(depth[anchor:last + 2].sum()) * h
    if slope * 2 * volume >= face * face:  # too steep to hold the tip's liquid: the wedge that does
        slope = face * face / (2 * volume)
    length = 2 * volume / (face + math.sqrt(max(face * face - 2 * slope * volume, 0.0)))
    if slope > 0:
        length = min(length, (face - threshold) / slope)
    return min(anchor * h + length, n * h)


def _front_depth(case: Case) -> float:
    return case.measurements.dam.front_depth


def front_x(ratio: np.ndarray, case: Case) -> float:
    """Surge front [m]: where the column depth H(x) first falls to measurements.dam.front_depth."""
    return surge_front(depth_profile(ratio, case), case.cell_size, _front_depth(case))


def front_x_particles(positions: np.ndarray, case: Case) -> float:
    """The same front from the particle positions (bins one cell wide, no splat, no clipping)."""
    return surge_front(particle_depth_profile(positions, case), case.cell_size, _front_depth(case))


def water_level(ratio: np.ndarray, case: Case, x: float) -> float:
    """Liquid height [m] at x: the column depths linearly interpolated between column centres."""
    centres = (np.arange(case.cells[0]) + 0.5) * case.cell_size
    return float(np.interp(x, centres, depth_profile(ratio, case)))


def column_height(ratio: np.ndarray, case: Case) -> float:
    """Liquid height [m] at the left wall (the depth of the wall column)."""
    return water_level(ratio, case, 0.0)


def gauge_column(x: float) -> str:
    """metrics.csv column name of the water-level gauge at x [m]."""
    return f"level_{x:g}"


def dam_metrics(ratio: np.ndarray, case: Case, positions: np.ndarray | None = None) -> dict[str, float]:
    """front_x, front_x_particles, column_height (NaN without measurements.dam; the particle
    front also without `positions`, e.g. for interFoam) and one level_<x> per gauge."""
    nan = float("nan")
    dam = case.measurements.dam is not None
    out = {
        "front_x": front_x(ratio, case) if dam else nan,
        "front_x_particles": front_x_particles(positions, case) if dam and positions is not None else nan,
        "column_height": column_height(ratio, case) if dam else nan,
    }
    for x in case.measurements.gauges:
        out[gauge_column(x)] = water_level(ratio, case, x)
    return out

