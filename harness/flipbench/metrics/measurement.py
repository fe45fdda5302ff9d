"""All metrics of one state (`measure`), and the cell and particle fields of the VTK files.

The divergence comes from the solver's face velocities on the cells the solver
projected (its `cell_type` view); everything else from the particles (grid.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..schema import Case
from .dam_break import dam_metrics
from .grid import (
    CELL_AIR,
    CELL_FLUID,
    CELL_SOLID,
    density_ratio,
    density_ratio_of,
    filled_mask,
    fluid_mask,
    liquid_fraction,
    solid_mask,
)
from .quantities import (
    density_histogram,
    density_stats,
    divergence,
    divergence_stats,
    floor_speed,
    kinetic_energy,
    max_speed,
    mean_density,
    particles_outside,
    potential_energy,
    volume,
    volume_error,
)


@dataclass(frozen=True)
class Views:
    """What a metric may read from a solver (any array-likes; copied to float64 here)."""

    positions: Any  # (N, 3)
    velocities: Any  # (N, 3)
    u: Any = None  # (nx+1, ny, nz); None before the first step
    v: Any = None
    w: Any = None
    cell_type: Any = None  # (nx, ny, nz) from the solver's last step (t = 0: its constructor's stage 1)
    pressure: Any = None  # (nx, ny, nz) [Pa]
    particle_ids: Any = None  # (N,) input index of each row

    @classmethod
    def of(cls, solver: Any) -> Views:
        """The views of a SolverProtocol object (copies, so later steps cannot change them)."""
        fields = [np.array(getattr(solver, name)) for name in ("positions", "velocities")]
        for name in ("u", "v", "w", "cell_type", "pressure", "particle_ids"):
            value = getattr(solver, name, None)
            fields.append(None if value is None else np.array(value))
        return cls(*fields)


@dataclass(frozen=True)
class Measurement:
    row: dict[str, float]  # one metrics.csv row (without time, step, timing columns)
    histogram: np.ndarray  # counts per HISTOGRAM_EDGES bin
    ratio: np.ndarray  # (nx, ny, nz) rho/rho0 of the positions, for grid_fields


def _has_faces(views: Views) -> bool:
    return all(a is not None and np.size(a) > 0 for a in (views.u, views.v, views.w, views.cell_type))


def measure(case: Case, views: Views, initial_volume: float | None = None,
            after_step: bool = True) -> Measurement:
    """All metrics of one state. `initial_volume` is V(0) for the drift (None: this is t = 0).

    The divergence needs the solver's projected faces, so it is NaN before the
    first step (`after_step=False`) and whenever the views lack faces.
    """
    positions = np.asarray(views.positions, dtype=np.float64)
    velocities = np.asarray(views.velocities, dtype=np.float64)
    solid = solid_mask(case)  # each particle-to-grid estimate once: the ratio is built from the others
    fraction = liquid_fraction(positions, case)
    fluid = fluid_mask(positions, case, solid)
    ratio = density_ratio_of(fraction, fluid, solid, case)
    rho_mean = mean_density(ratio, filled_mask(fluid, solid))
    particles = int(np.isfinite(positions).all(axis=1).sum())  # the mass the grid sees
    vol = volume(particles, rho_mean, case)
    v0 = vol if initial_volume is None else initial_volume
    speed = max_speed(velocities)
    row: dict[str, float] = {
        "particles": len(positions),
        "particles_outside": particles_outside(positions, case),
        "volume": vol,
        "volume_drift": vol / v0 - 1.0 if v0 > 0 else 0.0,
        "volume_error": volume_error(vol, particles, case),
        "rho_mean": rho_mean,
        "fluid_cells": int(fluid.sum()),
    }
    if after_step and _has_faces(views):
        div = divergence(views.u, views.v, views.w, case.cell_size)
        row.update(divergence_stats(div, np.asarray(views.cell_type) == CELL_FLUID, case.cell_size, speed,
                                    floor_speed(case)))
    else:
        row.update(dict.fromkeys(("div_l2", "div_linf", "div_l2_norm", "div_linf_norm"), float("nan")))
    row.update(density_stats(ratio, fluid))
    row["speed_max"] = speed
    row["kinetic_energy"] = kinetic_energy(velocities, case)
    row["potential_energy"] = potential_energy(positions, case)
    row.update(dam_metrics(fraction, case, positions))
    return Measurement(row=row, histogram=density_histogram(ratio, fluid), ratio=ratio)


def particle_fields(case: Case, views: Views, ratio: np.ndarray) -> dict[str, np.ndarray]:
    """Point data of particles_NNNNN.vtu: velocity, speed, rho/rho0 of the particle's cell, id."""
    velocities = np.asarray(views.velocities, dtype=np.float64)
    ids = views.particle_ids if views.particle_ids is not None else np.arange(len(views.positions))
    scaled = np.nan_to_num(np.asarray(views.positions, dtype=np.float64) / case.cell_size)  # keep every row
    cells = tuple(np.clip(np.floor(scaled[:, a]), 0, n - 1).astype(np.int64) for a, n in enumerate(case.cells))
    return {"velocity": velocities.astype(np.float32),
            "speed": np.linalg.norm(velocities, axis=1).astype(np.float32),
            "density_ratio": np.asarray(ratio, dtype=np.float32)[cells],
            "id": np.asarray(ids, dtype=np.int64)}


def grid_fields(case: Case, views: Views, ratio: np.ndarray | None = None,
                after_step: bool = True) -> dict[str, np.ndarray]:
    """Cell fields written to grid_NNNNN.vti: density ratio, cell type, pressure, divergence.

    `velocity` (cell-centre average of the faces) is added when the faces exist.
    `ratio` is density_ratio(positions) if already computed. The cell type is
    the solver's after a step, and computed from the positions before the
    first one. Floats are float32 (the files are for viewing; metrics.csv
    holds the float64 numbers).
    """
    shape = case.cells
    positions = np.asarray(views.positions, dtype=np.float64)
    ratio = density_ratio(positions, case) if ratio is None else ratio
    fields: dict[str, np.ndarray] = {"density_ratio": ratio}
    solver_cells = views.cell_type is not None and np.size(views.cell_type) == math.prod(shape)
    if after_step and solver_cells:
        fields["cell_type"] = np.asarray(views.cell_type, dtype=np.uint8)
    else:
        solid = solid_mask(case)
        cell_type = np.where(fluid_mask(positions, case, solid), CELL_FLUID, CELL_AIR)
        fields["cell_type"] = np.where(solid, CELL_SOLID, cell_type).astype(np.uint8)
    p = views.pressure
    p = np.zeros(shape) if p is None or np.size(p) != math.prod(shape) else p
    fields["pressure"] = np.asarray(p, dtype=np.float64)
    if _has_faces(views):
        # Only fluid cells are projected: elsewhere the number means nothing, so it is NaN (masked in ParaView).
        div = divergence(views.u, views.v, views.w, case.cell_size)
        fields["divergence"] = np.where(fields["cell_type"] == CELL_FLUID, div, np.nan)
        u, v, w = (np.asarray(a, dtype=np.float64) for a in (views.u, views.v, views.w))
        centre = [0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1]), 0.5 * (w[:, :, 1:] + w[:, :, :-1])]
        fields["velocity"] = np.stack(centre, axis=-1)
    else:
        fields["divergence"] = np.full(shape, np.nan)
    return {k: v.astype(np.float32) if v.dtype.kind == "f" else v for k, v in fields.items()}
