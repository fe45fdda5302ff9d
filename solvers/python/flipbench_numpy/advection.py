"""Advection and boundary projection, DESIGN.md stage 8 (docs/method.md stage 8)."""

from __future__ import annotations

import numpy as np

from .transfer import face_stencils

OBSTACLE_PASSES = 3


def clamp_to_domain(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Per axis clamp into [eps, L - eps], eps = 1e-3 h; a clamped axis zeroes that velocity."""
    eps = 1e-3 * grid.h
    low, high = eps, grid.size - eps
    outside = (points < low) | (points > high)
    np.clip(points, low, high, out=points)
    if velocities is not None:
        velocities[outside] = 0.0


def push_out_of_obstacles(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Move particles inside an obstacle to eps beyond its nearest face; zero that component.

    Faces lying on the domain boundary are not exits (a deviation the method
    does not spell out: pushing through them would leave the domain).
    """
    eps = 1e-3 * grid.h
    for _ in range(OBSTACLE_PASSES):
        moved = False
        for lo, hi in grid.obstacles:
            inside = np.flatnonzero(np.all((points > lo) & (points < hi), axis=1))
            if len(inside) == 0:
                continue
            moved = True
            x = points[inside]
            distance = np.concatenate([x - lo, hi - x], axis=1)  # (M, 6): -x,-y,-z,+x,+y,+z
            exits = np.concatenate([lo > 0, hi < grid.size])
            distance[:, ~exits] = np.inf
            face = np.argmin(distance, axis=1)
            axis = face % 3
            target = np.where(face < 3, lo[axis] - eps, hi[axis] + eps)
            points[inside, axis] = target
            if velocities is not None:
                velocities[inside, axis] = 0.0
        if not moved:
            break


def keep_inside(grid, points: np.ndarray, velocities: np.ndarray | None) -> None:
    """Project particles back into the domain and out of solids, in place."""
    clamp_to_domain(grid, points, velocities)
    if grid.obstacles:
        push_out_of_obstacles(grid, points, velocities)
        clamp_to_domain(grid, points, velocities)


def grid_velocity(stencils, faces) -> np.ndarray:
    """(N, 3) interpolated grid velocity."""
    return np.stack([stencil.gather(faces[axis]) for axis, stencil in enumerate(stencils)], axis=1)


def advect(grid, points, velocities, faces, dt: float, method: str, stencils=None) -> None:
    """x_p += dt v (thesis, `euler`) or the grid midpoint rule (`rk2`), then keep_inside.

    rk2: x_mid = x_p + dt/2 interp(u)(x_p), x_p += dt interp(u)(x_mid).
    `stencils` are the face stencils at the current positions, if known.
    """
    if method == "euler":
        points += dt * velocities
    else:
        start = grid_velocity(stencils or face_stencils(points, grid), faces)
        midpoint = points + 0.5 * dt * start
        points += dt * grid_velocity(face_stencils(midpoint, grid), faces)
    keep_inside(grid, points, velocities)
