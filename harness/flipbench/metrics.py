"""Every metric of docs/run-folder.md, defined once and computed from a solver's views.

The harness measures both solvers the same way: density, fluid cells, volume
and the dam-break measurements come from the particle *positions* (splatted
here with the docs/method.md cell-centre weights, or binned directly for
front_x_particles), never from a solver's own
density field; the divergence comes from the solver's face velocities on the
cells the solver projected (its `cell_type` view).

Entry point: `measure(case, views, ...)` returns a `Measurement` (one
metrics.csv row plus the density histogram counts). The small functions it
uses are public so that validation and reports can reuse a single definition.
Units are SI; density is the dimensionless ratio rho/rho0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .schema import Case

CELL_AIR, CELL_FLUID, CELL_SOLID = 0, 1, 2  # as solver_api

#: rho/rho0 above which a cell counts as over-dense in `frac_rho_over_1p1`.
OVERDENSE_RATIO = 1.1
#: Fixed histogram bin edges of rho/rho0 over fluid cells: 0.05 wide up to 2, then coarser.
#: (k / 20 rather than linspace, so that an edge is the double nearest to its decimal value.)
HISTOGRAM_EDGES = np.concatenate([np.arange(41) / 20, [2.5, 3, 4, 6, 8, 12, 16, np.inf]])
#: Speed used to normalise the divergence when nothing moves [m/s].
STILL_SPEED = 1.0


@dataclass(frozen=True)
class Views:
    """What a metric may read from a solver (any array-likes; copied to float64 here)."""

    positions: Any  # (N, 3)
    velocities: Any  # (N, 3)
    u: Any = None  # (nx+1, ny, nz); None before the first step
    v: Any = None
    w: Any = None
    cell_type: Any = None  # (nx, ny, nz) from the solver's last step
    pressure: Any = None  # (nx, ny, nz) [Pa]
    particle_ids: Any = None  # (N,) input index of each row

    @classmethod
    def of(cls, solver: Any) -> Views:
        """The views of a SolverProtocol object (copies, so later steps cannot change them)."""
        fields = [np.array(getattr(solver, name)) for name in ("positions", "velocities")]
        for name in ("u", "v", "w", "cell_type", "pressure", "particle_ids"):
            value = getattr(solver, name, None)
            fields.append(None if value is None else np.array(value))
        return cls(*fields)


@dataclass(frozen=True)
class Measurement:
    row: dict[str, float]  # one metrics.csv row (without time, step, timing columns)
    histogram: np.ndarray  # counts per HISTOGRAM_EDGES bin
    ratio: np.ndarray  # (nx, ny, nz) rho/rho0 of the positions, for grid_fields


# --------------------------------------------------------------------------- grid


def solid_mask(case: Case) -> np.ndarray:
    """(nx, ny, nz) bool: cell centre inside an obstacle box (min <= c < max)."""
    nx, ny, nz = case.cells
    h = case.cell_size
    centres = [(np.arange(n) + 0.5) * h for n in (nx, ny, nz)]
    solid = np.zeros((nx, ny, nz), dtype=bool)
    for box in case.obstacles:
        inside = [(c >= lo) & (c < hi) for c, lo, hi in zip(centres, box.min, box.max)]
        solid |= inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]
    return solid


def _flat(i: np.ndarray, j: np.ndarray, k: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Flat index of cell (i, j, k) in a C-ordered (nx, ny, nz) array."""
    return (i * shape[1] + j) * shape[2] + k


def _finite_rows(positions: np.ndarray) -> np.ndarray:
    """(M, 3) float64 positions without NaN/Inf rows (those are counted by particles_outside)."""
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return x[np.all(np.isfinite(x), axis=1)]


def particle_cells(positions: np.ndarray, case: Case) -> tuple[np.ndarray, ...]:
    """Cell index per axis of each (finite) particle: clamp(floor(x/h), 0, n-1)."""
    x = _finite_rows(positions) / case.cell_size
    return tuple(np.clip(np.floor(x[:, a]), 0, n - 1).astype(np.int64) for a, n in enumerate(case.cells))


def particle_counts(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx, ny, nz) int: N_i, the number of particles whose cell is i."""
    shape = case.cells
    flat = _flat(*particle_cells(positions, case), shape)
    return np.bincount(flat, minlength=math.prod(shape)).reshape(shape)


def ghost_weight(particles_per_cell: int) -> float:
    """kappa: the share of a cell-centre weight that a solid neighbour cell gives (method.md stage 1).

    The lattice of spacing d = h / cbrt(N_max) continued into the solid from d/2
    beyond the wall deposits sum_m max(0, 1/2 - (m + 1/2) d/h) on the centre of
    the first fluid cell, per lattice line; divided by the lines per cell it is
    1/8 at 8 particles per cell, 1/9 at 27, 0 at 1.
    """
    s = float(np.cbrt(particles_per_cell))
    offsets = (np.arange(int(np.ceil(s)) + 1) + 0.5) / s
    return float(np.maximum(0.0, 0.5 - offsets).sum() / s)


def ghost_density(case: Case, solid: np.ndarray | None = None) -> np.ndarray:
    """(nx, ny, nz) rho/rho0 that the obstacles around each cell contribute when counted as fluid at rest.

    Each obstacle cell at offset (dx, dy, dz) adds k(dx) k(dy) k(dz) with
    k(0) = 1 - 2 kappa and k(+-1) = kappa. Domain walls add nothing: the splat
    folds a weight beyond a wall back, the particle's mirror image (method.md stage 1).
    """
    solid = solid_mask(case) if solid is None else solid
    kappa = ghost_weight(case.particles_per_cell)
    kernel = np.array([kappa, 1.0 - 2.0 * kappa, kappa])
    field = np.pad(solid.astype(np.float64), 1, mode="edge")  # a wall mirrors the obstacles
    for axis in range(3):
        n = field.shape[axis] - 2
        parts = [np.take(field, np.arange(o, o + n), axis=axis) * kernel[o] for o in range(3)]
        field = parts[0] + parts[1] + parts[2]
    return field


def _splat(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx, ny, nz) sum_p w_ip / N_max with cell-centre weights; a weight on a node beyond a
    wall is folded back onto the wall cell (the particle's mirror image in the wall)."""
    shape = case.cells
    g = _finite_rows(positions) / case.cell_size - 0.5
    base = np.floor(g)
    frac = g - base
    base = base.astype(np.int64)
    total = np.zeros(math.prod(shape))
    for corner in np.ndindex(2, 2, 2):
        weight = np.ones(len(g))
        index = []
        for a, offset in enumerate(corner):
            node = base[:, a] + offset
            factor = frac[:, a] if offset else 1.0 - frac[:, a]
            weight *= factor
            index.append(np.clip(node, 0, shape[a] - 1))
        total += np.bincount(_flat(*index, shape), weights=weight, minlength=total.size)
    return total.reshape(shape) / case.particles_per_cell


def density_ratio(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx, ny, nz) rho/rho0 as stage 1 estimates it (method.md).

    Trilinear cell-centre splat / particles_per_cell, a weight on a node beyond
    a wall folded back onto the wall cell (the particle's mirror image); FLUID
    cells add the ghost density of the obstacles around them; SOLID cells read 0.
    """
    ratio = _splat(positions, case)
    solid = solid_mask(case)
    fluid = (particle_counts(positions, case) >= 1) & ~solid
    ratio[fluid] += ghost_density(case, solid)[fluid]
    ratio[solid] = 0.0
    return ratio


def liquid_fraction(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx, ny, nz) the particles' own share of each cell, for the volume and the depths.

    The stage-1 splat without the obstacles' ghost density (obstacles are no
    liquid), so every particle adds exactly 1/N_max.
    """
    return _splat(positions, case)


def fluid_mask(positions: np.ndarray, case: Case, solid: np.ndarray | None = None) -> np.ndarray:
    """(nx, ny, nz) bool: cells holding a particle that are not solid (method.md cell types)."""
    solid = solid_mask(case) if solid is None else solid
    return (particle_counts(positions, case) >= 1) & ~solid


# --------------------------------------------------------------------------- particles


def particles_outside(positions: np.ndarray, case: Case) -> int:
    """Particles outside the closed domain box, strictly inside an obstacle, or not finite."""
    x = np.asarray(positions, dtype=np.float64)
    size = np.asarray(case.domain.size)
    bad = ~np.all(np.isfinite(x), axis=1)
    bad |= np.any((x < 0.0) | (x > size), axis=1)
    for box in case.obstacles:
        bad |= np.all((x > np.asarray(box.min)) & (x < np.asarray(box.max)), axis=1)
    return int(bad.sum())


def max_speed(velocities: np.ndarray) -> float:
    v = np.asarray(velocities, dtype=np.float64)
    return float(np.sqrt((v * v).sum(axis=1)).max()) if len(v) else 0.0


def kinetic_energy(velocities: np.ndarray, case: Case) -> float:
    """sum 1/2 m |v|^2 [J]."""
    v = np.asarray(velocities, dtype=np.float64)
    return 0.5 * case.particle_mass * float((v * v).sum())


def potential_energy(positions: np.ndarray, case: Case) -> float:
    """sum -m g.x [J]: zero at the origin plane normal to gravity (y = 0 for g along -y)."""
    x = np.asarray(positions, dtype=np.float64)
    g = np.asarray(case.physics.gravity, dtype=np.float64)
    return -case.particle_mass * float((x @ g).sum()) if len(x) else 0.0


# --------------------------------------------------------------------------- grid metrics


def volume(ratio: np.ndarray, case: Case) -> float:
    """V = sum_i min(f_i, 1) h^3 [m^3], f = liquid_fraction (the old rho/rho0 without ghost density)."""
    return float(np.minimum(ratio, 1.0).sum()) * case.cell_size**3


def divergence(u: np.ndarray, v: np.ndarray, w: np.ndarray, h: float) -> np.ndarray:
    """(nx, ny, nz) cell divergence of MAC face velocities [1/s] (thesis eq. 21)."""
    u, v, w = (np.asarray(a, dtype=np.float64) for a in (u, v, w))
    return (np.diff(u, axis=0) + np.diff(v, axis=1) + np.diff(w, axis=2)) / h


def floor_speed(case: Case) -> float:
    """sqrt(|g| h), the speed a still liquid gains falling one cell [m/s]: the smallest U the
    divergence is normalised by, so that a nearly still box is not divided by its noise."""
    return math.sqrt(math.hypot(*case.physics.gravity) * case.cell_size)


def divergence_stats(div: np.ndarray, fluid: np.ndarray, h: float, speed: float,
                     floor: float = 0.0) -> dict[str, float]:
    """RMS and max |div| over fluid cells, in 1/s and in units of U/h.

    U = max(speed, floor) (floor: `floor_speed`), or 1 m/s when both are 0.
    """
    values = div[fluid]
    if values.size == 0:
        l2 = linf = 0.0
    else:
        l2 = float(np.sqrt(np.mean(values * values)))
        linf = float(np.abs(values).max())
    scale_speed = max(speed, floor)
    scale = h / (scale_speed if scale_speed > 0 else STILL_SPEED)
    return {"div_l2": l2, "div_linf": linf, "div_l2_norm": l2 * scale, "div_linf_norm": linf * scale}


def density_histogram(ratio: np.ndarray, fluid: np.ndarray) -> np.ndarray:
    """Counts of fluid-cell rho/rho0 per HISTOGRAM_EDGES bin ([lo, hi), the last one closed)."""
    counts, _ = np.histogram(ratio[fluid], bins=HISTOGRAM_EDGES)
    return counts


def density_stats(ratio: np.ndarray, fluid: np.ndarray) -> dict[str, float]:
    """p01, p50, p95, p99 (linear interpolation), max and fraction above 1.1 of fluid-cell rho/rho0.

    p01 is the under-dense tail (torn-open or thinned regions), p99 the over-dense one.
    """
    values = ratio[fluid]
    if values.size == 0:
        nan = float("nan")
        return {"rho_p01": nan, "rho_p50": nan, "rho_p95": nan, "rho_p99": nan, "rho_max": nan,
                "frac_rho_over_1p1": 0.0}
    p01, p50, p95, p99 = np.percentile(values, [1, 50, 95, 99])
    return {
        "rho_p01": float(p01),
        "rho_p50": float(p50),
        "rho_p95": float(p95),
        "rho_p99": float(p99),
        "rho_max": float(values.max()),
        "frac_rho_over_1p1": float(np.mean(values > OVERDENSE_RATIO)),
    }


# --------------------------------------------------------------------------- dam break
#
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


# --------------------------------------------------------------------------- all of it


def _has_faces(views: Views) -> bool:
    return all(a is not None and np.size(a) > 0 for a in (views.u, views.v, views.w, views.cell_type))


def measure(case: Case, views: Views, initial_volume: float | None = None,
            after_step: bool = True) -> Measurement:
    """All metrics of one state. `initial_volume` is V(0) for the drift (None: this is t = 0).

    The divergence needs the solver's projected faces, so it is NaN before the
    first step (`after_step=False`) and whenever the views lack faces.
    """
    positions = np.asarray(views.positions, dtype=np.float64)
    velocities = np.asarray(views.velocities, dtype=np.float64)
    solid = solid_mask(case)
    ratio = density_ratio(positions, case)
    fraction = liquid_fraction(positions, case)
    fluid = fluid_mask(positions, case, solid)
    vol = volume(fraction, case)
    v0 = vol if initial_volume is None else initial_volume
    speed = max_speed(velocities)
    row: dict[str, float] = {
        "particles": len(positions),
        "particles_outside": particles_outside(positions, case),
        "volume": vol,
        "volume_drift": vol / v0 - 1.0 if v0 > 0 else 0.0,
        "fluid_cells": int(fluid.sum()),
    }
    if after_step and _has_faces(views):
        div = divergence(views.u, views.v, views.w, case.cell_size)
        row.update(divergence_stats(div, np.asarray(views.cell_type) == CELL_FLUID, case.cell_size, speed,
                                    floor_speed(case)))
    else:
        row.update(dict.fromkeys(("div_l2", "div_linf", "div_l2_norm", "div_linf_norm"), float("nan")))
    row.update(density_stats(ratio, fluid))
    row["speed_max"] = speed
    row["kinetic_energy"] = kinetic_energy(velocities, case)
    row["potential_energy"] = potential_energy(positions, case)
    row.update(dam_metrics(fraction, case, positions))
    return Measurement(row=row, histogram=density_histogram(ratio, fluid), ratio=ratio)


def particle_fields(case: Case, views: Views, ratio: np.ndarray) -> dict[str, np.ndarray]:
    """Point data of particles_NNNNN.vtu: velocity, speed, rho/rho0 of the particle's cell, id."""
    velocities = np.asarray(views.velocities, dtype=np.float64)
    ids = views.particle_ids if views.particle_ids is not None else np.arange(len(views.positions))
    scaled = np.nan_to_num(np.asarray(views.positions, dtype=np.float64) / case.cell_size)  # keep every row
    cells = tuple(np.clip(np.floor(scaled[:, a]), 0, n - 1).astype(np.int64) for a, n in enumerate(case.cells))
    return {"velocity": velocities.astype(np.float32),
            "speed": np.linalg.norm(velocities, axis=1).astype(np.float32),
            "density_ratio": np.asarray(ratio, dtype=np.float32)[cells],
            "id": np.asarray(ids, dtype=np.int64)}


def grid_fields(case: Case, views: Views, ratio: np.ndarray | None = None,
                after_step: bool = True) -> dict[str, np.ndarray]:
    """Cell fields written to grid_NNNNN.vti: density ratio, cell type, pressure, divergence.

    `velocity` (cell-centre average of the faces) is added when the faces exist.
    `ratio` is density_ratio(positions) if already computed. The cell type is
    the solver's after a step, and computed from the positions before the
    first one. Floats are float32 (the files are for viewing; metrics.csv
    holds the float64 numbers).
    """
    shape = case.cells
    positions = np.asarray(views.positions, dtype=np.float64)
    ratio = density_ratio(positions, case) if ratio is None else ratio
    fields: dict[str, np.ndarray] = {"density_ratio": ratio}
    solver_cells = views.cell_type is not None and np.size(views.cell_type) == math.prod(shape)
    if after_step and solver_cells:
        fields["cell_type"] = np.asarray(views.cell_type, dtype=np.uint8)
    else:
        solid = solid_mask(case)
        cell_type = np.where(fluid_mask(positions, case, solid), CELL_FLUID, CELL_AIR)
        fields["cell_type"] = np.where(solid, CELL_SOLID, cell_type).astype(np.uint8)
    p = views.pressure
    p = np.zeros(shape) if p is None or np.size(p) != math.prod(shape) else p
    fields["pressure"] = np.asarray(p, dtype=np.float64)
    if _has_faces(views):
        # Only fluid cells are projected: elsewhere the number means nothing, so it is NaN (masked in ParaView).
        div = divergence(views.u, views.v, views.w, case.cell_size)
        fields["divergence"] = np.where(fields["cell_type"] == CELL_FLUID, div, np.nan)
        u, v, w = (np.asarray(a, dtype=np.float64) for a in (views.u, views.v, views.w))
        centre = [0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1]), 0.5 * (w[:, :, 1:] + w[:, :, :-1])]
        fields["velocity"] = np.stack(centre, axis=-1)
    else:
        fields["divergence"] = np.full(shape, np.nan)
    return {k: v.astype(np.float32) if v.dtype.kind == "f" else v for k, v in fields.items()}
