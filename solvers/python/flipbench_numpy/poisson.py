"""The cell Poisson matrix shared by the pressure and density solves.

docs/method.md stages 2 and 5, multiplied through by h^2:
sum over non-solid neighbours n of (x_i - x_n) = h^2 * rhs_i on the solve
cells, x_n = 0 for neighbours outside the solve set (Dirichlet), solid
neighbours left out (Neumann). Closed, completely filled containers (no
solve cell has a non-solid neighbour outside the set) are singular: the
right-hand side has its mean over the solve set subtracted (so the system is
consistent), then the solve cell with the lowest flat index is pinned to 0
and its equation dropped (method.md, "Closed, completely filled containers").
"""

from __future__ import annotations

import numpy as np

from . import pcg
from .grid import axis_slice, flatten


def open_face_counts(grid) -> np.ndarray:
    """Per cell, how many of its six faces are not solid (the matrix diagonal)."""
    counts = np.zeros(grid.cells)
    for axis in range(3):
        n = grid.cells[axis]
        open_faces = ~grid.solid_faces[axis]
        counts += open_faces[axis_slice(axis, slice(0, n))]
        counts += open_faces[axis_slice(axis, slice(1, n + 1))]
    return counts


def _inner_open(grid, axis: int) -> np.ndarray:
    """Cell-shaped: is the face between cell i and i+e_a open (0 for the last row)?"""
    n = grid.cells[axis]
    open_faces = np.zeros(grid.cells, dtype=bool)
    open_faces[axis_slice(axis, slice(0, n - 1))] = ~grid.solid_faces[axis][axis_slice(axis, slice(1, n))]
    return open_faces


def _pin_if_closed(solve: np.ndarray, diag: np.ndarray, off) -> np.ndarray:
    """Drop the lowest solve cell when no solve cell has a Dirichlet neighbour."""
    neighbours_in_set = sum(-o for o in off)
    neighbours_in_set = neighbours_in_set + sum(-np.roll(o, 1, axis=a) for a, o in enumerate(off))
    has_dirichlet = np.any(solve & (diag > neighbours_in_set))
    if has_dirichlet or not solve.any():
        return solve
    pinned = solve.copy()
    lowest = np.flatnonzero(flatten(solve))[0]
    pinned[np.unravel_index(lowest, solve.shape, order="F")] = False
    return pinned


def poisson_matrix(grid, solve: np.ndarray) -> pcg.StencilMatrix:
    """The (pinned if needed) 7-point matrix on the cells where `solve` is True."""
    diag = np.where(solve, open_face_counts(grid), 0.0)
    off = _couplings(grid, solve)
    pinned = _pin_if_closed(solve, diag, off)
    if pinned is not solve:
        diag = np.where(pinned, diag, 0.0)
        off = _couplings(grid, pinned)
    return pcg.StencilMatrix(unknown=pinned, diag=diag, off=off)


def _couplings(grid, solve: np.ndarray):
    off = []
    for axis in range(3):
        both = solve & np.roll(solve, -1, axis=axis) & _inner_open(grid, axis)
        off.append(np.where(both, -1.0, 0.0))
    return tuple(off)


class PoissonSolver:
    """Solves on a grid's cell Poisson matrices, reusing the last few prepared systems.

    The pressure and the global density solve of a step share their FLUID
    set, and a still scene keeps it for many steps, so the prepared matrix
    and MIC(0) factor are cached by (solve set, preconditioner).
    """

    CACHE_SIZE = 2

    def __init__(self, grid):
        self.grid = grid
        self._systems: dict[tuple[bytes, str], pcg.LinearSystem] = {}

    def system(self, solve: np.ndarray, preconditioner: str) -> pcg.LinearSystem:
        key = (np.packbits(solve).tobytes(), preconditioner)
        if key not in self._systems:
            if len(self._systems) >= self.CACHE_SIZE:
                self._systems.pop(next(iter(self._systems)))
            self._systems[key] = pcg.LinearSystem(poisson_matrix(self.grid, solve), preconditioner)
        return self._systems[key]

    def solve(self, solve: np.ndarray, rhs: np.ndarray, settings, guess: np.ndarray | None = None):
        """x on the solve cells (0 elsewhere) for the matrix above and h^2 * rhs,
        started from the best multiple of `guess` (cell-shaped) if given (pcg.pcg).

        A closed set's rhs loses its mean first: the density solve's
        clamped error (method.md stage 2) does not sum to zero, and without this the pinned
        cell would absorb the whole excess (a sink); over-dense cells push and
        the rest absorb instead. The pressure's rhs already sums to zero.
        """
        system = self.system(solve, settings.preconditioner)
        if np.count_nonzero(system.matrix.unknown) < np.count_nonzero(solve):  # closed: one cell pinned
            rhs = rhs - rhs[solve].mean()
        return system.solve(self.grid.h**2 * np.where(system.matrix.unknown, rhs, 0.0), settings, guess)


def solve_poisson(grid, solve: np.ndarray, rhs: np.ndarray, settings):
    """One-off `PoissonSolver(grid).solve(...)`."""
    return PoissonSolver(grid).solve(solve, rhs, settings)


def cell_gradient_on_faces(grid, x: np.ndarray) -> list[np.ndarray]:
    """Face gradient (x_b - x_a)/h on every face, 0 on solid faces."""
    gradients = []
    for axis in range(3):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        padded = np.pad(x, pad)
        gradient = np.diff(padded, axis=axis) / grid.h
        gradient[grid.solid_faces[axis]] = 0.0
        gradients.append(gradient)
    return gradients
