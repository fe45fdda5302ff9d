"""Density estimate and density correction, docs/method.md stages 1-2.

Thesis eqs. 17-19 after Kugelstadt, Longva, Thuerey and Bender, "Implicit
Density Projection for Volume Conserving Liquids", IEEE TVCG 27(4), 2021,
discretized as docs/method.md stages 1-2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .advection import keep_inside
from .grid import CELL_AIR, CELL_FLUID, axis_slice, faces_between
from .local_scope import local_window
from .poisson import PoissonSolver, cell_gradient_on_faces
from .transfer import Sampler


@dataclass
class DensityEstimate:
    ratio: np.ndarray  # rho_i / rho0 per cell
    counts: np.ndarray  # N_i: particles whose cell is i


def ghost_weight(particles_per_cell: int) -> float:
    """kappa of docs/method.md stage 1: the share of a cell-centre weight one solid neighbour gives.

    The particle lattice of spacing d = h / cbrt(N_max), continued into the
    solid from d/2 beyond its face, deposits sum_m max(0, 1/2 - (m + 1/2) d/h)
    per lattice line on the first fluid cell's centre; per line of the cell.
    """
    s = float(np.cbrt(particles_per_cell))
    offsets = (np.arange(int(np.ceil(s)) + 1) + 0.5) / s
    return float(np.maximum(0.0, 0.5 - offsets).sum() / s)


def ghost_density(grid, particles_per_cell: int) -> np.ndarray:
    """rho/rho0 the obstacles around each cell add when counted as liquid at rest (static).

    An obstacle cell at offset (dx, dy, dz) adds k(dx) k(dy) k(dz), k(0) = 1 -
    2 kappa, k(+-1) = kappa. Separable: one 3-tap sum per axis. Domain walls add
    nothing here: the splat mirrors the particles in them (`estimate_density`).
    """
    kappa = ghost_weight(particles_per_cell)
    taps = (kappa, 1.0 - 2.0 * kappa, kappa)
    field = np.pad(grid.solid_cells.astype(np.float64), 1, mode="edge")  # a wall mirrors the obstacles
    for axis in range(3):
        n = field.shape[axis] - 2
        field = sum(tap * np.take(field, np.arange(o, o + n), axis=axis) for o, tap in enumerate(taps))
    return field


def estimate_density(grid, sampler: Sampler, particles_per_cell: int, ghost: np.ndarray) -> DensityEstimate:
    """rho_i/rho0 (docs/method.md stage 1): sum_p w_ip / N_max, plus the ghost density of obstacles.

    rho_i = sum_p m_p w_ip / h^3 and rho0 = m_p N_max / h^3, so the mass and
    h^3 cancel. A weight on a node beyond a domain wall is folded back onto the
    wall cell (the stencil's clamped node): the splat of the particle's mirror
    image in the wall. FLUID cells add `ghost`; SOLID cells read 0. N_i counts
    the particles whose cell is i.
    """
    stencil = sampler.cell()
    ratio = stencil.scatter() / particles_per_cell
    counts = np.bincount(grid.flat_cell_of(sampler.points), minlength=ratio.size).reshape(grid.cells, order="F")
    fluid = (counts >= 1) & ~grid.solid_cells
    ratio[fluid] += ghost[fluid]
    ratio[grid.solid_cells] = 0.0
    return DensityEstimate(ratio=ratio, counts=counts)


def over_threshold(estimate: DensityEstimate, cell_type, settings, particles_per_cell) -> np.ndarray:
    """Triggered cells: FLUID with rho_i/rho0 > alpha + beta N_i/N_max (thesis eq. 17)."""
    limit = settings.alpha + settings.beta * estimate.counts / particles_per_cell
    return (cell_type == CELL_FLUID) & (estimate.ratio > limit)


def _touches_air(cell_type, grid) -> np.ndarray:
    """Cells with an AIR neighbour across a non-solid face."""
    air = cell_type == CELL_AIR
    touches = np.zeros(grid.cells, dtype=bool)
    for axis in range(3):
        lower, upper = faces_between(air, axis, outside=False)
        open_face = ~grid.solid_faces[axis]
        n = grid.cells[axis]
        touches |= (lower & open_face)[axis_slice(axis, slice(0, n))]  # air below this cell
        touches |= (upper & open_face)[axis_slice(axis, slice(1, n + 1))]  # air above it
    return touches


def solve_cells(triggered: np.ndarray, cell_type, settings, ratio=None, grid=None) -> np.ndarray:
    """FLUID cells, less (`two_sided`) the under-dense cells that touch air (they act as air, q = 0).

    `local` keeps only those within `margin` cells of a triggered cell (local_scope.py).
    """
    cells = cell_type == CELL_FLUID
    if settings.sides == "two_sided" and ratio is not None:
        cells = cells & ~((ratio < 1.0) & _touches_air(cell_type, grid))
    if settings.scope == "local":
        cells = local_window(triggered, cells, settings.margin)
    return cells


def density_error(ratio: np.ndarray, settings) -> np.ndarray:
    """The solve's right-hand side clamp(rho/rho0 - 1, -c, c) (two_sided) or
    min(max(0, rho/rho0 - 1), c) (compress_only), c = max_error."""
    lower = -settings.max_error if settings.sides == "two_sided" else 0.0
    return np.clip(ratio - 1.0, lower, settings.max_error)


@dataclass
class CorrectionResult:
    solve_cells: int
    iterations: int
    residual: float
    max_displacement: float  # largest |dx_p| / h before keeping particles inside
    resampled_cells: int


def correct_density(poisson: PoissonSolver, sampler, estimate, cell_type, triggered, settings,
                    resampler=None) -> CorrectionResult:
    """Move particles towards rest density (thesis eqs. 18-19; Kugelstadt et al. 2021).

    Solve sum_n (q_i - q_n)/h^2 = density_error(rho_i/rho0) on the solve cells
    (q = (dt^2/rho0) p2, q = 0 outside, Neumann at solid faces), then move each
    particle by dx = -interp(grad q)(x_p) and project it back inside. Velocities
    are not changed, so the projection does not zero them either. Before the
    solve, `resampler(cells)` may re-place the particles of degenerate cells
    and returns how many cells it did. Moves `sampler.points` (3, N) in place;
    the sampler is stale afterwards.
    """
    grid = poisson.grid
    cells = solve_cells(triggered, cell_type, settings, estimate.ratio, grid)
    resampled = resampler(cells) if resampler is not None else 0
    if resampled:
        sampler = Sampler(sampler.points, grid)
    q, result = poisson.solve(cells, density_error(estimate.ratio, settings), settings)
    moved = 0.0
    if result.iterations > 0:
        gradients = cell_gradient_on_faces(grid, q)
        points = sampler.points
        step = np.stack([stencil.gather(gradients[axis]) for axis, stencil in enumerate(sampler.faces())])
        points -= step
        moved = float(np.sqrt((step * step).sum(axis=0)).max(initial=0.0)) / grid.h
        keep_inside(grid, points, velocities=None)
    return CorrectionResult(int(cells.sum()), result.iterations, result.residual, moved, resampled)
