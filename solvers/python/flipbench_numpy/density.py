"""Density estimate and density correction, DESIGN.md stages 1-2.

Thesis eqs. 17-19 after Kugelstadt, Longva, Thuerey and Bender, "Implicit
Density Projection for Volume Conserving Liquids", IEEE TVCG 27(4), 2021,
discretized as docs/method.md stages 1-2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .advection import keep_inside
from .grid import CELL_FLUID
from .poisson import PoissonSolver, cell_gradient_on_faces
from .transfer import Sampler


@dataclass
class DensityEstimate:
    ratio: np.ndarray  # rho_i / rho0 per cell
    counts: np.ndarray  # N_i: particles whose cell is i


def estimate_density(grid, sampler: Sampler, particles_per_cell: int) -> DensityEstimate:
    """rho_i/rho0 = sum_p w_ip / N_max with cell-centre weights (DESIGN.md stage 1).

    rho_i = sum_p m_p w_ip / h^3 and rho0 = m_p N_max / h^3, so the mass and
    h^3 cancel; N_i counts the particles whose cell is i.
    """
    ratio = sampler.cell().scatter() / particles_per_cell
    counts = np.bincount(grid.flat_cell_of(sampler.points), minlength=ratio.size)
    return DensityEstimate(ratio=ratio, counts=counts.reshape(grid.cells, order="F"))


def over_threshold(estimate: DensityEstimate, cell_type, settings, particles_per_cell) -> np.ndarray:
    """Triggered cells: FLUID with rho_i/rho0 > alpha + beta N_i/N_max (thesis eq. 17)."""
    limit = settings.alpha + settings.beta * estimate.counts / particles_per_cell
    return (cell_type == CELL_FLUID) & (estimate.ratio > limit)


def solve_cells(triggered: np.ndarray, cell_type, settings) -> np.ndarray:
    """All FLUID cells (`global`) or those within Chebyshev distance `margin` of a triggered one."""
    fluid = cell_type == CELL_FLUID
    if settings.scope == "global":
        return fluid
    window = 2 * settings.margin + 1
    near = ndimage.maximum_filter(triggered, size=window, mode="constant", cval=False)
    return fluid & near


@dataclass
class CorrectionResult:
    solve_cells: int
    iterations: int
    residual: float


def correct_density(poisson: PoissonSolver, sampler, estimate, cell_type, triggered, settings) -> CorrectionResult:
    """Push particles out of over-dense cells (thesis eqs. 18-19; Kugelstadt et al. 2021).

    Solve sum_n (q_i - q_n)/h^2 = max(0, rho_i/rho0 - 1) on the solve cells
    (q = (dt^2/rho0) p2, q = 0 outside, Neumann at solid faces), then move each
    particle by dx = -interp(grad q)(x_p) and project it back inside. Velocities
    are not changed, so the projection does not zero them either. Moves
    `sampler.points` (3, N) in place; the sampler is stale afterwards.
    """
    grid = poisson.grid
    cells = solve_cells(triggered, cell_type, settings)
    rhs = np.maximum(0.0, estimate.ratio - 1.0)
    q, result = poisson.solve(cells, rhs, settings)
    gradients = cell_gradient_on_faces(grid, q)
    points = sampler.points
    for axis, stencil in enumerate(sampler.faces()):
        points[axis] -= stencil.gather(gradients[axis])
    keep_inside(grid, points, velocities=None)
    return CorrectionResult(int(cells.sum()), result.iterations, result.residual)
