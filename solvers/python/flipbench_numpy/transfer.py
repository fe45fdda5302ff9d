"""Particle <-> grid transfers: trilinear weights, P2G and G2P.

One weight definition serves every transfer (docs/method.md "Interpolation
weights"): for a sample x and a staggered location with offset o (cells),
g = x/h - o, i0 = floor(g), f = g - i0; nodes i0 and i0+1 get 1-f and f, node
indices clamped to the array. Scatters use np.bincount (much faster than
np.add.at); gathers are fancy-indexed dot products. All float64.
"""

from __future__ import annotations

import numpy as np

from .grid import flat_index, flatten, unflatten


def staggered_offset(axis: int | None) -> np.ndarray:
    """Offset in cells of a face array (`axis`) or of cell centres (None)."""
    offset = np.full(3, 0.5)
    if axis is not None:
        offset[axis] = 0.0
    return offset


def _outer(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple:
    """Broadcast per-axis (N, 2) node arrays to (N, 2, 2, 2), x fastest."""
    return x[:, None, None, :], y[:, None, :, None], z[:, :, None, None]


class Stencil:
    """The 8 trilinear nodes and weights of N points in one staggered array."""

    def __init__(self, points: np.ndarray, h: float, shape, offset: np.ndarray):
        self.shape = tuple(shape)
        self.size = int(np.prod(self.shape))
        self.h = h
        self.offset = offset
        g = points / h - offset
        base = np.floor(g)
        frac = g - base
        base = base.astype(np.int64)
        last = np.asarray(self.shape) - 1
        self.axis_nodes = [np.clip(np.stack([base[:, a], base[:, a] + 1], 1), 0, last[a]) for a in range(3)]
        self.axis_weights = [np.stack([1.0 - frac[:, a], frac[:, a]], 1) for a in range(3)]
        n = len(points)
        self.index = flat_index(self.shape, *_outer(*self.axis_nodes)).reshape(n, 8)
        wx, wy, wz = _outer(*self.axis_weights)
        self.weight = (wx * wy * wz).reshape(n, 8)

    def scatter(self, values: np.ndarray | None = None) -> np.ndarray:
        """sum_p w_ip * values_p (or sum_p w_ip) per node, as a 3D array."""
        weights = self.weight if values is None else self.weight * values[:, None]
        return self.scatter_node_values(weights)

    def scatter_node_values(self, node_values: np.ndarray) -> np.ndarray:
        """Sum (N, 8) per-node contributions into the 3D array."""
        total = np.bincount(self.index.ravel(), weights=node_values.ravel(), minlength=self.size)
        return unflatten(total, self.shape)

    def gather(self, field: np.ndarray) -> np.ndarray:
        """Interpolate a 3D array of this stencil's shape to the points."""
        return np.einsum("pn,pn->p", flatten(field)[self.index], self.weight)

    def node_positions(self, axis: int) -> np.ndarray:
        """(N, 2) coordinates along `axis` of the two (clamped) nodes [m]."""
        return (self.axis_nodes[axis] + self.offset[axis]) * self.h

    def gradient(self, field: np.ndarray) -> np.ndarray:
        """(N, 3) exact gradient of the trilinear interpolant of `field` at the points."""
        values = flatten(field)[self.index]
        slope = np.array([-1.0, 1.0]) / self.h
        result = np.empty((len(values), 3))
        for axis in range(3):
            factors = [w for w in self.axis_weights]
            factors[axis] = np.broadcast_to(slope, factors[axis].shape)
            fx, fy, fz = _outer(*factors)
            result[:, axis] = np.einsum("pn,pn->p", values, (fx * fy * fz).reshape(-1, 8))
        return result


def face_stencils(points: np.ndarray, grid) -> list[Stencil]:
    """One stencil per velocity component (u, v, w faces)."""
    return [Stencil(points, grid.h, grid.face_shapes[a], staggered_offset(a)) for a in range(3)]


def cell_stencil(points: np.ndarray, grid) -> Stencil:
    return Stencil(points, grid.h, grid.cells, staggered_offset(None))


def affine_node_terms(stencil: Stencil, points: np.ndarray, c_row: np.ndarray) -> np.ndarray:
    """(N, 8) APIC term c_p,a . (x_face - x_p) at each node (Jiang et al. 2015, eq. 11)."""
    parts = [c_row[:, b, None] * (stencil.node_positions(b) - points[:, b, None]) for b in range(3)]
    dx, dy, dz = _outer(*parts)
    return (dx + dy + dz).reshape(-1, 8)


def particles_to_grid(stencils, points, velocities, affine=None):
    """P2G, DESIGN.md stage 3 (thesis eqs. 3-15; APIC: Jiang et al. 2015).

    u_a = sum_p w (v_p,a + c_p,a . (x_face - x_p)) / sum_p w where sum_p w > 0,
    else 0. Returns (faces, weight_sums), one 3D array per component.
    """
    faces, weight_sums = [], []
    for axis, stencil in enumerate(stencils):
        weight_sum = stencil.scatter()
        node_values = stencil.weight * velocities[:, axis, None]
        if affine is not None:
            node_values = node_values + stencil.weight * affine_node_terms(stencil, points, affine[:, axis])
        momentum = stencil.scatter_node_values(node_values)
        sampled = weight_sum > 0
        face = np.zeros_like(weight_sum)
        np.divide(momentum, weight_sum, out=face, where=sampled)
        faces.append(face)
        weight_sums.append(weight_sum)
    return faces, weight_sums


def grid_to_particles(stencils, faces, old_faces, velocities, scheme, flip_ratio):
    """G2P, DESIGN.md stage 7: PIC, or the FLIP blend of thesis eq. 29.

    pic/apic: v_p = interp(u)(x_p).
    flip: v_p = r (v_p + interp(u - u_old)(x_p)) + (1 - r) interp(u)(x_p).
    Returns the new (N, 3) velocities.
    """
    result = np.empty_like(velocities)
    for axis, stencil in enumerate(stencils):
        pic = stencil.gather(faces[axis])
        if scheme == "flip":
            delta = stencil.gather(faces[axis] - old_faces[axis])
            result[:, axis] = flip_ratio * (velocities[:, axis] + delta) + (1.0 - flip_ratio) * pic
        else:
            result[:, axis] = pic
    return result


def apic_affine(stencils, faces) -> np.ndarray:
    """APIC c_p,a = grad interp(u_a)(x_p), (N, 3, 3) indexed [p, a, b] (Jiang et al. 2015)."""
    return np.stack([stencil.gradient(faces[axis]) for axis, stencil in enumerate(stencils)], axis=1)
