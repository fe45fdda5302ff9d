"""Pressure projection, docs/method.md stage 5 (thesis eqs. 21-24)."""

from __future__ import annotations

import numpy as np

from .grid import CELL_FLUID, axis_slice
from .poisson import PoissonSolver, cell_gradient_on_faces


def divergence(grid, faces) -> np.ndarray:
    """Cell divergence d_i = sum_a (u_a[i+1] - u_a[i]) / h (thesis eq. 21)."""
    total = np.zeros(grid.cells)
    for axis in range(3):
        n = grid.cells[axis]
        face = faces[axis]
        total += face[axis_slice(axis, slice(1, n + 1))] - face[axis_slice(axis, slice(0, n))]
    return total / grid.h


def project(poisson: PoissonSolver, faces, cell_type, fluid_faces, dt: float, rest_density: float, settings,
            previous_pressure: np.ndarray | None = None):
    """Make the velocity divergence-free in FLUID cells (thesis eqs. 21-24).

    Zero solid faces; solve sum_n (p_i - p_n)/h^2 = -(rho0/dt) d_i on FLUID
    cells (p = 0 in AIR, Neumann at solid faces, MIC(0)-PCG), started from the
    best multiple of `previous_pressure` (the last step's p, the warm start of
    docs/method.md stage 5; None: from 0); then every fluid-adjacent face gets
    u -= (dt/rho0) (p_b - p_a)/h. Updates `faces` in place; returns
    (pressure [Pa], SolveResult).
    """
    grid = poisson.grid
    grid.zero_solid_faces(faces)
    fluid = cell_type == CELL_FLUID
    rhs = -(rest_density / dt) * divergence(grid, faces)
    p, result = poisson.solve(fluid, rhs, settings, previous_pressure)
    scale = dt / rest_density
    for axis, gradient in enumerate(cell_gradient_on_faces(grid, p)):
        faces[axis] -= np.where(fluid_faces[axis], scale * gradient, 0.0)
    return p, result
