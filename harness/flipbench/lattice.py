"""Rows per axis of a box's seeding lattice, chosen so the box holds its target particle count.

Rounding each axis to `extent / spacing` rows (the first seeding) lost or
added particles whenever the per-cell count is not a cube or the box is a few
cells wide: the 4-per-cell tank held 975 particles for 1024 and started 4.8 %
under rest density. Here the rows of the three axes are chosen together:

1. count: |n_x n_y n_z - target| as small as the lattice allows; any candidate
   within `COUNT_SLACK` of the target (relative) of the best one is a near-tie;
2. among those, the least *rest ripple* (within `RIPPLE_SLACK`): an unjittered lattice of row
   step `s` (in cells) read through the cell-centre trilinear weights gives
   cells a density between (1 - r) and (1 + r) of its mean, r = s^2 f (1 - f),
   f = frac(1 / s) (0 when a whole number of rows fits a cell: s = 1, 1/2,
   1/3, ...; 0.096 per axis for the isotropic 4-per-cell step 0.63 h); the
   three axes multiply, so the score is prod(1 + r_a) - 1;
3. among those, the most isotropic (smallest largest-to-smallest step
   ratio), then the least ripple, the closest count, the smallest
   (n_x, n_y, n_z).

Bounds: no step longer than a cell (or than the ideal spacing, where fewer
than one particle per cell is asked for) and no two steps more than
`MAX_STEP_RATIO` apart (dropped when no candidate meets it); an axis of a
single row has no step and is exempt.
docs/method.md ("Initial particles") gives the measurements behind the
choice. solvers/cpp/bench/lattice_counts.hpp is the same rule for the native
benchmark's scenes; keep the two in step (tests/test_seeding.py checks that
they agree).
"""

from __future__ import annotations

import math

MAX_STEP_RATIO = 2.0  # the 4-per-cell lattice needs 2: its ripple-free steps are h and h/2
COUNT_SLACK = 1e-3  # a count within 0.1 % of the target of the best one is a near-tie
RIPPLE_SLACK = 0.01  # so is a rest ripple within 1 % of the least (the jitter's noise is ~10 %)
_EPS = 1e-9


def rest_ripple(step: float) -> float:
    """Largest |rho / mean - 1| of an unjittered row spacing `step` (cells) at the cell centres.

    The trilinear (tent) weights of rows `step` apart sum to a periodic
    function of the rows' phase against the cell centres; its extreme is
    step^2 f (1 - f) with f the fractional part of the rows per cell.
    """
    rows = 1.0 / step
    f = rows - math.floor(rows)
    return step * step * f * (1.0 - f)


def _quantised(value: float) -> int:
    """Scores compared on a 1e-9 grid, so ties do not hang on round-off (and C++ agrees)."""
    return math.floor(value * 1e9 + 0.5)


def _axis_range(extent: float, ideal_rows: float, cap: float) -> tuple[int, int]:
    """Rows an axis may take: no step above `cap`, and at most MAX_STEP_RATIO^(2/3) times the
    ideal rows (two steps at most MAX_STEP_RATIO apart whose product is the ideal one's cube).
    No lower bound but one row: an axis forced to more rows (a box thinner than a step) leaves
    the others fewer."""
    least = max(1, math.ceil(extent / cap - _EPS))
    return least, max(least, math.ceil(ideal_rows * 1.01 * MAX_STEP_RATIO ** (2.0 / 3.0)))


def _step_ratio(steps: list[float], counts: tuple[int, ...]) -> float:
    spaced = [s for s, n in zip(steps, counts) if n > 1]  # one row has no step
    return max(spaced) / min(spaced) if spaced else 1.0


def _ripple(counts: tuple[int, int, int], extent: tuple[float, float, float]) -> float:
    """prod(1 + r_a) - 1 over the axes with more than one row: the lattice's worst cell."""
    ripple = 1.0
    for e, n in zip(extent, counts):
        if n > 1:
            ripple *= 1.0 + rest_ripple(e / n)
    return ripple - 1.0


def _key(counts: tuple[int, int, int], extent: tuple[float, float, float], target: float) -> tuple:
    ratio = _step_ratio([e / n for e, n in zip(extent, counts)], counts)
    error = abs(counts[0] * counts[1] * counts[2] - target)
    return (_quantised(ratio), _quantised(_ripple(counts, extent)), _quantised(error), counts)


def _candidates(extent, ranges, target: float, slack: float, max_ratio: float):
    """Every (nx, ny, nz) within the ranges and the step ratio whose count is within `slack` of
    `target` (slack 0: for each (nx, ny) the nz just below and just above it)."""
    (x0, x1), (y0, y1), (z0, z1) = ranges
    for nx in range(x0, x1 + 1):
        for ny in range(y0, y1 + 1):
            if _step_ratio([extent[0] / nx, extent[1] / ny], (nx, ny)) > max_ratio:
                continue
            area = nx * ny
            low = min(z1, max(z0, math.floor((target - slack) / area)))
            high = min(z1, max(z0, math.ceil((target + slack) / area)))
            for nz in range(low, high + 1):
                counts = (nx, ny, nz)
                if _step_ratio([e / n for e, n in zip(extent, counts)], counts) <= max_ratio:
                    yield counts


def lattice_counts(extent: tuple[float, float, float], per_cell: float, cap: float = 1.0) -> tuple[int, int, int]:
    """Rows along x, y, z for a box `extent` cells wide seeded at `per_cell` particles per cell.

    `cap`: the longest step allowed, in cells (1: never more than a cell; the
    caller raises it to the ideal spacing when per_cell < 1).
    """
    target = per_cell * extent[0] * extent[1] * extent[2]
    ideal = [e * per_cell ** (1.0 / 3.0) for e in extent]
    ranges = [_axis_range(e, r, cap) for e, r in zip(extent, ideal)]
    for max_ratio in (MAX_STEP_RATIO * (1.0 + _EPS), math.inf):  # a box too thin for the bound: no bound
        errors = [abs(c[0] * c[1] * c[2] - target) for c in _candidates(extent, ranges, target, 0.0, max_ratio)]
        if errors:
            break
    slack = min(errors) + COUNT_SLACK * target
    near = [c for c in _candidates(extent, ranges, target, slack, max_ratio)
            if abs(c[0] * c[1] * c[2] - target) <= slack]
    ripples = [_quantised(_ripple(c, extent)) for c in near]
    smooth = [c for c, r in zip(near, ripples) if r <= min(ripples) + _quantised(RIPPLE_SLACK)]
    return min(_key(c, extent, target) for c in smooth)[3]
