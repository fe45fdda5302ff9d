"""Preconditioned conjugate gradient on 7-point stencil matrices (float64).

Semantics of docs/method.md stage 5, shared by the pressure, density and
viscosity solves: start from x = 0, or from the best multiple of a guess
(`pcg(..., guess=)`, the pressure's warm start); stop when ||r||_2 <= tol *
||b||_2 (the recursively updated residual, tested before each iteration) or
after `max_iterations`; ||b|| = 0 gives x = 0 in 0 iterations; the reported
residual is ||b - A x|| / ||b|| recomputed from the final iterate.

Preconditioner: MIC(0) (tau = 0.97, safety sigma = 0.25) or IC(0) (tau = 0)
in the lexicographic order of `grid.flat_index` (Bridson, "Fluid Simulation
for Computer Graphics", 2nd ed., sec. 5.5). The factor's diagonal is a
recurrence along that order; each cell depends only on its -x, -y, -z
neighbours, so it is computed one hyperplane i+j+k = s at a time. The
triangular solves use SuperLU on the (already triangular) factor with the
natural ordering, which does no fill-in and no pivoting.

"mic0_blocks": MIC(0) of the matrix with the y-couplings between rows
j_b - 1 and j_b removed (`split_blocks`), a block-diagonal preconditioner over
two y bands whose sweeps the C++ solver runs on two threads without handover;
j_b is the first row at which the unknowns summed over the planes reach half.
The matrix of the CG itself is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .grid import flat_index, flatten

MIC_TAU = {"mic0": 0.97, "ic0": 0.0, "mic0_blocks": 0.97}
MIC_SAFETY = 0.25


@dataclass
class StencilMatrix:
    """Symmetric matrix on the unknowns of a box-shaped array.

    `diag[i]` is A_ii; `off[a][i]` is A_{i, i+e_a} (0 where either end is not
    an unknown). All arrays have the box's 3D shape.
    """

    unknown: np.ndarray
    diag: np.ndarray
    off: tuple[np.ndarray, np.ndarray, np.ndarray]

    @property
    def shape(self):
        return self.unknown.shape

    def unknown_cells(self) -> np.ndarray:
        """Flat indices of the unknowns, ascending (the elimination order)."""
        return np.flatnonzero(flatten(self.unknown))

    def to_csr(self, cells: np.ndarray) -> sp.csr_matrix:
        size = int(np.prod(self.shape))
        rank = np.full(size, -1, dtype=np.int64)
        rank[cells] = np.arange(len(cells))
        rows, cols, vals = [np.arange(len(cells))], [np.arange(len(cells))], [flatten(self.diag)[cells]]
        for axis in range(3):
            coefficient = flatten(self.off[axis])
            lower = np.flatnonzero(coefficient)
            upper = lower + _stride(self.shape, axis)
            for a, b in ((lower, upper), (upper, lower)):
                rows.append(rank[a])
                cols.append(rank[b])
                vals.append(coefficient[lower])
        n = len(cells)
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _stride(shape, axis: int) -> int:
    unit = [0, 0, 0]
    unit[axis] = 1
    return int(flat_index(shape, *unit))


@dataclass(frozen=True)
class Hyperplanes:
    """Cells sorted by plane i+j+k = s, and each cell's -x, -y, -z neighbour.

    `order[bounds[s]:bounds[s+1]]` are the cells of plane s; `below[a]` holds
    the flat index of the -e_a neighbour of each cell in `order` (`size`, a
    padding slot that reads 0, where there is none).
    """

    order: np.ndarray
    bounds: np.ndarray
    below: tuple[np.ndarray, np.ndarray, np.ndarray]


@lru_cache(maxsize=16)
def _hyperplanes(shape) -> Hyperplanes:
    size = int(np.prod(shape))
    ijk = np.unravel_index(np.arange(size), shape, order="F")
    level = ijk[0] + ijk[1] + ijk[2]
    order = np.argsort(level, kind="stable")
    bounds = np.searchsorted(level[order], np.arange(sum(shape) - 1))
    bounds = np.append(bounds, size)
    below = tuple(np.where(ijk[a][order] > 0, order - _stride(shape, a), size) for a in range(3))
    return Hyperplanes(order, bounds, below)


def mic0_inverse_diagonal(matrix: StencilMatrix, tau: float) -> np.ndarray:
    """Flat 1/E of the MIC(0) factor (Bridson's `precon`), 0 off the unknowns.

    E_i^2 = A_ii - sum_a (A_{n,i}^2 + tau A_{n,i} sum_{b!=a} A_{n,n+e_b}) precon_n^2
    over the -e_a neighbours n (Bridson, Fig. 5.7); E_i^2 < sigma A_ii falls back to A_ii.
    """
    size = int(np.prod(matrix.shape))
    planes = _hyperplanes(matrix.shape)
    pad = lambda a: np.append(flatten(a), 0.0)
    off = [pad(o) for o in matrix.off]
    weights = []  # per axis, in plane order: the coefficient of precon_n^2
    for a in range(3):
        coupling = off[a][planes.below[a]]
        others = sum(off[b][planes.below[a]] for b in range(3) if b != a)
        weights.append(coupling * coupling + tau * coupling * others)
    diag = flatten(matrix.diag)[planes.order]
    unknown = flatten(matrix.unknown)[planes.order]
    precon = np.zeros(size + 1)
    for lo, hi in zip(planes.bounds[:-1], planes.bounds[1:]):
        e = diag[lo:hi].copy()
        for a in range(3):
            e -= weights[a][lo:hi] * precon[planes.below[a][lo:hi]] ** 2
        e = np.where(e < MIC_SAFETY * diag[lo:hi], diag[lo:hi], e)
        precon[planes.order[lo:hi]] = np.where(unknown[lo:hi], 1.0 / np.sqrt(np.where(e > 0, e, 1.0)), 0.0)
    return precon[:size]


def block_split_row(unknown: np.ndarray) -> int:
    """j_b of "mic0_blocks": the first y row at which the cumulative unknown
    count over all planes reaches half, plus one (the C++ plan_blocks)."""
    running = np.cumsum(np.count_nonzero(unknown, axis=(0, 2)))
    return int(np.argmax(running >= 0.5 * running[-1])) + 1


def split_blocks(matrix: StencilMatrix) -> StencilMatrix:
    """The matrix with its y-couplings between rows j_b - 1 and j_b set to 0
    (the diagonal kept): what "mic0_blocks" factors."""
    off_y = matrix.off[1].copy()
    off_y[:, block_split_row(matrix.unknown) - 1, :] = 0.0
    return StencilMatrix(matrix.unknown, matrix.diag, (matrix.off[0], off_y, matrix.off[2]))


def make_preconditioner(matrix: StencilMatrix, csr: sp.csr_matrix, cells: np.ndarray, kind: str):
    """z = M^-1 r for M = L L^T, L = F E^-1 + E (F the strict lower part of A,
    or of `split_blocks(A)` for "mic0_blocks")."""
    if kind == "none" or csr.shape[0] == 0:
        return lambda r: r
    if kind == "mic0_blocks":
        matrix = split_blocks(matrix)
        csr = matrix.to_csr(cells)
    precon = mic0_inverse_diagonal(matrix, MIC_TAU[kind])[cells]
    factor = sp.tril(csr, k=-1, format="csc") @ sp.diags(precon) + sp.diags(1.0 / precon)
    lu = spla.splu(sp.csc_matrix(factor), permc_spec="NATURAL", diag_pivot_thresh=0.0)
    return lambda r: lu.solve(lu.solve(r), trans="T")


@dataclass
class SolveResult:
    x: np.ndarray  # on the unknowns, in `cells` order
    iterations: int
    residual: float  # ||b - A x|| / ||b|| from the final iterate


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b without BLAS: OpenBLAS threads its ddot above 10k entries, which on a
    shared 2-core machine made one dot take milliseconds instead of microseconds."""
    return float(np.einsum("i,i->", a, b))


def _norm(a: np.ndarray) -> float:
    return float(np.sqrt(_dot(a, a)))


def scaled_guess(csr, b: np.ndarray, guess: np.ndarray) -> np.ndarray | None:
    """alpha g with alpha = (g.b) / (g.A g), the multiple of the guess g nearest the
    solution in the A-norm (never farther from it than x = 0); None when g carries
    nothing (g.b = 0 or g.A g <= 0)."""
    g = np.asarray(guess, dtype=np.float64)
    gb, gag = _dot(g, b), _dot(g, csr @ g)
    if not gag > 0.0 or gb == 0.0:
        return None
    return (gb / gag) * g


def pcg(csr, b: np.ndarray, precondition, tolerance: float, max_iterations: int,
        guess: np.ndarray | None = None) -> SolveResult:
    """Conjugate gradient with the stopping rule of docs/method.md stage 5.

    `guess` (on the unknowns): start from its best multiple (`scaled_guess`).
    """
    x = np.zeros_like(b)
    b_norm = _norm(b)
    if b_norm == 0.0:
        return SolveResult(x, 0, 0.0)
    start = scaled_guess(csr, b, guess) if guess is not None else None
    if start is not None:
        x = start
        r = b - csr @ x
    else:
        r = b.copy()
    if _norm(r) <= tolerance * b_norm:
        return SolveResult(x, 0, _norm(b - csr @ x) / b_norm)
    z = precondition(r)
    p = z.copy()
    rz = _dot(r, z)
    iterations = 0
    while iterations < max_iterations:
        ap = csr @ p
        curvature = _dot(p, ap)
        if not curvature > 0.0:  # breakdown: p = 0 or a singular direction
            break
        alpha = rz / curvature
        x += alpha * p
        r -= alpha * ap
        iterations += 1
        if _norm(r) <= tolerance * b_norm:
            break
        z = precondition(r)
        rz_new = _dot(r, z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    residual = _norm(b - csr @ x) / b_norm
    return SolveResult(x, iterations, residual)


class LinearSystem:
    """A matrix prepared for repeated PCG solves: its CSR form and preconditioner."""

    def __init__(self, matrix: StencilMatrix, preconditioner: str):
        self.matrix = matrix
        self.cells = matrix.unknown_cells()
        self.csr = matrix.to_csr(self.cells)
        self.precondition = make_preconditioner(matrix, self.csr, self.cells, preconditioner)

    def solve(self, rhs: np.ndarray, settings, guess: np.ndarray | None = None) -> tuple[np.ndarray, SolveResult]:
        """x for A x = rhs on the unknowns, as a 3D array (0 elsewhere).

        `settings` is a schema `Solve` (tolerance, max_iterations); `guess`, a
        3D array like rhs, is the start (`pcg`).
        """
        start = flatten(guess)[self.cells] if guess is not None else None
        result = pcg(self.csr, flatten(rhs)[self.cells], self.precondition,
                     settings.tolerance, settings.max_iterations, start)
        full = np.zeros(rhs.size)
        full[self.cells] = result.x
        return full.reshape(rhs.shape, order="F"), result


def solve(matrix: StencilMatrix, rhs: np.ndarray, settings) -> tuple[np.ndarray, SolveResult]:
    """One-off solve with the preconditioner named in `settings`."""
    return LinearSystem(matrix, settings.preconditioner).solve(rhs, settings)
