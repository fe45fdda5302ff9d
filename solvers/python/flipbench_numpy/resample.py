"""Resampling of degenerate cells before the density solve (docs/method.md stage 2).

A cell far above rest density may hold particles stacked on one spot, which
no displacement field separates. Its N_i particles are re-placed one per
sub-cell of a k x k x k sub-lattice of the cell (the smallest k with
k^3 >= N_i), in a random order of the sub-cells, jittered by half a sub-cell,
shifted so that the cell's centre of mass does not move (a falling cloud is
not lifted back to the cell centre), and take the grid velocity there as G2P
samples it, no-slip walls' ramp included (APIC: its gradient too). The random numbers
are a counter-based hash (splitmix64's finalizer) of the case seed, the step,
the cell and the particle's rank by input index, so the C++ solver gets the
same positions. Particles are never added or removed.
"""

from __future__ import annotations

import numpy as np

from .advection import keep_inside
from .grid import flatten
from .transfer import Sampler, apic_affine, interpolate
from .walls import ramped_affine, tangential_factors

SUBCELL_JITTER = 0.5  # jitter amplitude [fraction of a sub-cell]
_GOLDEN, _M1, _M2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def mix(x) -> np.ndarray:
    """splitmix64's finalizer of x + the golden-ratio increment (uint64, wrapping)."""
    with np.errstate(over="ignore"):
        z = np.asarray(x, dtype=np.uint64) + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def unit_interval(bits: np.ndarray) -> np.ndarray:
    """[0, 1) doubles from the top 53 bits."""
    return (bits >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def sublattice_size(count: int) -> int:
    k = 1
    while k**3 < count:
        k += 1
    return k


def _cell_positions(cell: np.ndarray, count: int, cell_key: np.uint64) -> np.ndarray:
    """(3, count) new positions [cells] in `cell` for its particles of rank 0..count-1."""
    k = sublattice_size(count)
    subcells = np.arange(k**3, dtype=np.uint64)
    order = np.lexsort((subcells, mix(cell_key ^ subcells)))[:count]  # by hash, ties by index
    coord = np.stack([order % k, (order // k) % k, order // (k * k)]).astype(np.float64)
    counters = (np.arange(3 * count, dtype=np.uint64).reshape(count, 3).T + np.uint64(1)) << np.uint64(32)
    u = unit_interval(mix(cell_key ^ counters))
    return cell[:, None] + (coord + 0.5 + SUBCELL_JITTER * (u - 0.5)) / k


class Resampler:
    """Re-places the particles of solve cells above `threshold` (one step's worth)."""

    def __init__(self, grid, seed: int, step: int, threshold: float):
        self.grid, self.threshold = grid, threshold
        self.step_key = mix(mix(np.uint64(seed)) ^ np.uint64(step))

    def __call__(self, points, velocities, affine, faces, ratio, solve) -> int:
        """Moves rows of `points`/`velocities` (3, N) (and `affine` (3, 3, N)) in place; returns cells."""
        grid = self.grid
        degenerate = np.flatnonzero(flatten(solve & (ratio > self.threshold)))
        if len(degenerate) == 0:
            return 0
        flat_cell = grid.flat_cell_of(points)
        rows = np.flatnonzero(np.isin(flat_cell, degenerate))
        rows = rows[np.argsort(flat_cell[rows], kind="stable")]  # by cell, then by input index
        cells_of_rows = flat_cell[rows]
        starts = np.searchsorted(cells_of_rows, degenerate)
        ends = np.searchsorted(cells_of_rows, degenerate, side="right")
        for cell, begin, end in zip(degenerate, starts, ends):
            index = np.array(np.unravel_index(cell, grid.cells, order="F"), dtype=np.float64)
            cell_key = mix(self.step_key ^ np.uint64(cell))
            mine = rows[begin:end]
            placed = _cell_positions(index, end - begin, cell_key)
            shift = (points[:, mine] / grid.h - placed).sum(axis=1) / len(mine)  # keep the centre of mass
            points[:, mine] = (placed + shift[:, None]) * grid.h
        moved = np.ascontiguousarray(points[:, rows])
        keep_inside(grid, moved, velocities=None)
        points[:, rows] = moved
        stencils = Sampler(moved, grid).faces()
        factors = tangential_factors(grid, moved)  # as G2P: no-slip domain walls ramp the sample
        velocities[:, rows] = interpolate(stencils, faces, factors)
        if affine is not None:
            c = apic_affine(stencils, faces)
            affine[:, :, rows] = c if factors is None else ramped_affine(c, interpolate(stencils, faces), factors,
                                                                          grid, moved)
        return len(degenerate)
