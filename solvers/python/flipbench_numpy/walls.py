"""No-slip walls, docs/method.md "Boundaries".

The tangential velocity half a cell from a no-slip solid face u has the ghost
-u beyond that face, so linear interpolation gives 0 on the face. Domain walls
have no face row beyond them: there the ghost enters as a factor of the
free-slip sample, (distance to the wall) / (h/2) within half a cell of it.
Obstacle interiors hold their ghosts in their solid faces, written after the
extrapolation; the viscous operator counts each ghost neighbour with 2 on its
diagonal (u - (-u)).
"""

from __future__ import annotations

import numpy as np

from .grid import axis_slice


def _ramps(grid, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, N) ramp per axis (1 on free-slip axes) and its slope d ramp / dx [1/m]."""
    ramp = np.ones_like(points)
    slope = np.zeros_like(points)
    for axis, no_slip in enumerate(grid.no_slip_axes):
        if not no_slip:
            continue
        g = points[axis] / grid.h
        n = grid.cells[axis]
        distance = np.minimum(g, n - g)
        ramp[axis] = np.clip(2.0 * distance, 0.0, 1.0)
        slope[axis] = np.where(ramp[axis] < 1.0, np.where(g < 0.5 * n, 2.0, -2.0) / grid.h, 0.0)
    return ramp, slope


def tangential_factors(grid, points: np.ndarray) -> np.ndarray | None:
    """(3, N): component a's factor, the product of the other axes' ramps; None without no-slip walls."""
    if not any(grid.no_slip_axes):
        return None
    ramp, _ = _ramps(grid, points)
    return np.stack([ramp[1] * ramp[2], ramp[0] * ramp[2], ramp[0] * ramp[1]])


def tangential_factor_gradient(grid, points: np.ndarray) -> np.ndarray:
    """(3, 3, N): d factor_a / d x_b."""
    ramp, slope = _ramps(grid, points)
    gradient = np.zeros((3, 3, points.shape[1]))
    for a in range(3):
        for b in range(3):
            if b == a:
                continue
            (c,) = {0, 1, 2} - {a, b}
            gradient[a, b] = slope[b] * ramp[c]
    return gradient


def ramped_affine(affine: np.ndarray, free_slip: np.ndarray, factors: np.ndarray, grid,
                  points: np.ndarray) -> np.ndarray:
    """APIC's (3, 3, N) c_p of the ramped sample w I(u): w grad I(u) + I(u) grad w."""
    return affine * factors[:, None, :] + free_slip[:, None, :] * tangential_factor_gradient(grid, points)


def _shifted(values: np.ndarray, axis: int, step: int, fill) -> np.ndarray:
    """values[i - step] along `axis` (fill beyond the array): the neighbour on the -step side."""
    out = np.full_like(values, fill)
    n = values.shape[axis]
    if step > 0:
        out[axis_slice(axis, slice(1, n))] = values[axis_slice(axis, slice(0, n - 1))]
    else:
        out[axis_slice(axis, slice(0, n - 1))] = values[axis_slice(axis, slice(1, n))]
    return out


def write_obstacle_ghosts(grid, faces) -> None:
    """Each ghost face takes -mean of its non-solid tangential neighbours (0 if none); in place."""
    if grid.ghost_faces is None or faces is None:
        return
    for axis in range(3):
        ghost = grid.ghost_faces[axis]
        open_face = ~grid.solid_faces[axis]
        total = np.zeros(ghost.shape)
        count = np.zeros(ghost.shape)
        for b in range(3):
            if b == axis:
                continue
            for step in (1, -1):
                neighbour_open = _shifted(open_face, b, step, False)
                total += np.where(neighbour_open, _shifted(faces[axis], b, step, 0.0), 0.0)
                count += neighbour_open
        faces[axis][ghost] = np.where(count[ghost] > 0, -total[ghost] / np.maximum(count[ghost], 1), 0.0)


def ghost_counts(grid, axis: int) -> np.ndarray | None:
    """Face-shaped count of ghost neighbours of each component-`axis` face; None without no-slip."""
    if not any(grid.no_slip_axes) and grid.ghost_faces is None:
        return None
    shape = grid.face_shapes[axis]
    counts = np.zeros(shape)
    for b in range(3):
        if b == axis:
            continue
        if grid.no_slip_axes[b]:
            counts[axis_slice(b, slice(0, 1))] += 1
            counts[axis_slice(b, slice(shape[b] - 1, shape[b]))] += 1
        if grid.ghost_faces is not None:
            for step in (1, -1):
                counts += _shifted(grid.ghost_faces[axis], b, step, False)
    return counts
