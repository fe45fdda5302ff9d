"""Particle-to-grid estimates: the cell masks and the rho/rho0 the harness measures.

Density and fluid cells come from the particle *positions*, splatted with the
docs/method.md cell-centre weights (stage 1), never from a solver's own density
field, so that both solvers are measured the same way.
"""

from __future__ import annotations

import math

import numpy as np

from ..schema import Case

CELL_AIR, CELL_FLUID, CELL_SOLID = 0, 1, 2  # as solver_api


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
    solid = solid_mask(case)
    return density_ratio_of(liquid_fraction(positions, case), fluid_mask(positions, case, solid), solid, case)


def density_ratio_of(fraction: np.ndarray, fluid: np.ndarray, solid: np.ndarray, case: Case) -> np.ndarray:
    """density_ratio from the splat (liquid_fraction), fluid_mask and solid_mask already computed."""
    ratio = fraction.copy()
    ratio[fluid] += ghost_density(case, solid)[fluid]
    ratio[solid] = 0.0
    return ratio


def liquid_fraction(positions: np.ndarray, case: Case) -> np.ndarray:
    """(nx, ny, nz) the particles' own share of each cell, for the dam-break depths.

    The stage-1 splat without the obstacles' ghost density (obstacles are no
    liquid), so every particle adds exactly 1/N_max.
    """
    return _splat(positions, case)


def fluid_mask(positions: np.ndarray, case: Case, solid: np.ndarray | None = None) -> np.ndarray:
    """(nx, ny, nz) bool: cells holding a particle that are not solid (method.md cell types)."""
    solid = solid_mask(case) if solid is None else solid
    return (particle_counts(positions, case) >= 1) & ~solid


def filled_mask(fluid: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) bool: the cells the liquid fills, fluid cells none of whose 6 face neighbours is air.

    Air is a cell that is neither fluid nor solid; a neighbour beyond a domain
    wall is not air. A cell at the free surface is only partly covered, so its
    splat reads below the liquid's density; these cells are left out of the
    volume's mean density (quantities.mean_density).
    """
    air = np.pad(~fluid & ~solid, 1, constant_values=False)
    inner = (slice(1, -1),) * 3
    touches_air = np.zeros(fluid.shape, dtype=bool)
    for axis in range(3):
        for side in (slice(None, -2), slice(2, None)):
            touches_air |= air[inner[:axis] + (side,) + inner[axis + 1:]]
    return fluid & ~touches_air
