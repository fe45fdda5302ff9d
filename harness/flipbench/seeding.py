"""Deterministic initial particles, seeded once by the harness for every solver.

Each fluid box is filled with a lattice holding `particles_per_cell *
density_ratio` particles per cell (rows per axis: lattice.py, chosen so the
box's count matches that target), each point jittered inside its lattice
cell with numpy's PCG64 generator (the rows next to a domain wall only along
the wall, so they start half a step from it; no point is seeded closer than
the distance the solvers keep). Points that fall in an
earlier box of the union, or inside an obstacle, are dropped, so overlapping
shapes never duplicate particles. Both solvers receive the same float32
arrays, so they start from bit-identical particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lattice import lattice_counts
from .schema import Box, Case


@dataclass(frozen=True)
class Particles:
    positions: np.ndarray  # (N, 3) float32, metres
    velocities: np.ndarray  # (N, 3) float32, m/s

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


def _inside(points: np.ndarray, box: Box) -> np.ndarray:
    lo, hi = np.asarray(box.min), np.asarray(box.max)
    return np.all((points >= lo) & (points < hi), axis=1)


def _lattice(box: Box, per_cell: float, h: float, jitter: float, rng: np.random.Generator,
             size: np.ndarray) -> np.ndarray:
    """The jittered lattice of `box`; the rows next to a domain wall get no jitter along its normal.

    Those rows then lie half a step from the wall (clipped to the solvers' margin m where that
    is closer; docs/method.md "Initial particles"), which stage 1's wall mirror reads like the
    rest lattice: a still tank starts in the state it rests in.
    """
    lo, hi = np.asarray(box.min, dtype=np.float64), np.asarray(box.max, dtype=np.float64)
    extent = hi - lo
    cap = max(1.0, 1.0 / float(np.cbrt(per_cell)))  # no step above a cell unless under 1 per cell
    counts = np.asarray(lattice_counts(tuple(float(e) for e in extent / h), per_cell, cap), dtype=np.int64)
    step = extent / counts
    index = np.stack(np.meshgrid(*[np.arange(n) for n in counts], indexing="ij"), axis=-1).reshape(-1, 3)
    grid = lo + (index + 0.5) * step
    offset = (rng.random(grid.shape) - 0.5) * jitter * step
    wall_row = ((index == 0) & (lo <= 0.0)) | ((index == counts - 1) & (hi >= size))
    offset[wall_row] = 0.0
    return grid + offset


def taylor_green_velocity(points: np.ndarray, amplitude: float) -> np.ndarray:
    """u = A sin x cos y, v = -A cos x sin y, w = 0 (divergence free, x and y in metres)."""
    x, y = points[:, 0], points[:, 1]
    out = np.zeros_like(points)
    out[:, 0] = amplitude * np.sin(x) * np.cos(y)
    out[:, 1] = -amplitude * np.cos(x) * np.sin(y)
    return out


def wall_margin(case: Case) -> float:
    """Half the rest particle spacing, h / (2 cbrt(N_max)): the solvers keep particles this far
    from walls and obstacle faces (docs/method.md stage 8)."""
    return 0.5 * case.cell_size / float(np.cbrt(case.particles_per_cell))


def seed_particles(case: Case) -> Particles:
    """The initial particles of `case`; identical for identical cases and seeds."""
    rng = np.random.Generator(np.random.PCG64(case.seed))
    h = case.cell_size
    size = np.asarray(case.domain.size)
    margin = wall_margin(case)
    chunks_x, chunks_v = [], []
    for index, shape in enumerate(case.fluid):
        per_cell = case.particles_per_cell * shape.density_ratio
        points = _lattice(shape.box, per_cell, h, case.jitter, rng, size)
        keep = np.ones(len(points), dtype=bool)
        for earlier in case.fluid[:index]:
            keep &= ~_inside(points, earlier.box)
        for obstacle in case.obstacles:
            keep &= ~_inside(points, obstacle)
        points = np.clip(points[keep], margin, size - margin)
        velocity = np.broadcast_to(np.asarray(shape.velocity, dtype=np.float64), points.shape).copy()
        chunks_x.append(points)
        chunks_v.append(velocity)
    positions = np.concatenate(chunks_x) if chunks_x else np.zeros((0, 3))
    velocities = np.concatenate(chunks_v) if chunks_v else np.zeros((0, 3))
    if case.initial_velocity.field == "taylor_green":
        velocities = velocities + taylor_green_velocity(positions, case.initial_velocity.amplitude)
    return Particles(
        positions=np.ascontiguousarray(positions, dtype=np.float32),
        velocities=np.ascontiguousarray(velocities, dtype=np.float32),
    )
