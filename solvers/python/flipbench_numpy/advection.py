"""Advection and boundary projection, docs/method.md stage 8.

Particles are stored as (3, N) arrays (structure of arrays).
"""

from __future__ import annotations

import numpy as np

from .transfer import Sampler, interpolate
from .walls import tangential_factors

OBSTACLE_PASSES = 3


def clamp_to_domain(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Per axis clamp into [m, L - m], m = grid.wall_margin (half a particle spacing);
    a clamped axis zeroes that velocity."""
    m = grid.wall_margin
    low, high = m, np.broadcast_to((grid.size - m)[:, None], points.shape)
    below = ~(points >= low)  # NaN counts as below, as in the C++ solver: never left outside
    above = points > high
    points[below] = low
    points[above] = high[above]
    if velocities is not None:
        velocities[below | above] = 0.0


def _exits(grid, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which faces (-x, -y, -z, +x, +y, +z) of an obstacle grown by m lead back into the domain.

    A face whose target lies less than m from the domain boundary is no exit:
    pushing through it would leave the clamp range (docs/method.md).
    """
    m = grid.wall_margin
    return np.concatenate([lo - m >= m, hi + m <= grid.size - m])


def push_out_of_obstacles(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Move particles inside an obstacle grown by m (the open box min - m < x < max + m) onto
    the nearest exit face of the grown box; zero that velocity component."""
    m = grid.wall_margin
    for _ in range(OBSTACLE_PASSES):
        moved = False
        for lo, hi in grid.obstacles:
            inside = np.flatnonzero(np.all((points > lo[:, None] - m) & (points < hi[:, None] + m), axis=0))
            if len(inside) == 0:
                continue
            moved = True
            x = points[:, inside]
            distance = np.concatenate([x - (lo[:, None] - m), (hi[:, None] + m) - x])  # (6, M)
            distance[~_exits(grid, lo, hi)] = np.inf
            face = np.argmin(distance, axis=0)
            axis = face % 3
            exits = np.isfinite(distance[face, np.arange(len(face))])
            inside, face, axis = inside[exits], face[exits], axis[exits]
            points[axis, inside] = np.where(face < 3, lo[axis] - m, hi[axis] + m)
            if velocities is not None:
                velocities[axis, inside] = 0.0
        if not moved:
            break


def keep_inside(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Project particles back into the domain and out of solids, in place."""
    clamp_to_domain(grid, points, velocities)
    if grid.obstacles:
        push_out_of_obstacles(grid, points, velocities)
        clamp_to_domain(grid, points, velocities)


def advect(grid, points, velocities, faces, dt: float, method: str, grid_velocity=None) -> None:
    """x_p += dt v (thesis, `euler`) or the grid midpoint rule (`rk2`), then keep_inside.

    rk2: x_mid = x_p + dt/2 interp(u)(x_p), x_p += dt interp(u)(x_mid);
    `grid_velocity` is interp(u)(x_p) if already known (G2P computes it).
    """
    if method == "euler":
        points += dt * velocities
    else:
        if grid_velocity is None:
            grid_velocity = interpolate(Sampler(points, grid).faces(), faces, tangential_factors(grid, points))
        midpoint = points + 0.5 * dt * grid_velocity
        points += dt * interpolate(Sampler(midpoint, grid).faces(), faces, tangential_factors(grid, midpoint))
    keep_inside(grid, points, velocities)
