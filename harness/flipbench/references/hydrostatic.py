"""Hydrostatic pressure p = rho0 |g| depth, checked on the final grid file of a still tank.

The pressure is the solver's projection pressure written to the last
grid_NNNNN.vti (fields `pressure` [Pa] and `cell_type`). Depth is measured,
per cell column, from the free surface where the method puts p = 0: the
centre of the first AIR cell above the contiguous FLUID cells standing on the
floor (docs/method.md, stage 5). The physical liquid level is the top face of
the highest fluid cell, half a cell lower; the error against it (the O(h)
free-surface error of the method, about rho0 |g| h/2) is reported as an
info row. Errors are divided by rho0 |g| D, D the deepest fluid column.
Gravity must point along -y.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..schema import Case
from ..solver_api import CELL_FLUID
from .errors import ErrorRow, error_stats

UNITS = "p/(rho0 |g| D), fluid cells"


def last_grid_file(folder: Path) -> Path | None:
    files = sorted(Path(folder).glob("grid_*.vti"))
    return files[-1] if files else None


def floor_columns(cell_type: np.ndarray) -> np.ndarray:
    """(nx, nz) number of contiguous FLUID cells from the floor up (j = 0 upwards)."""
    fluid = cell_type == CELL_FLUID
    dry = ~fluid
    first_dry = np.where(dry.any(axis=1), dry.argmax(axis=1), fluid.shape[1])
    return first_dry


def hydrostatic_rows(case: Case, pressure: np.ndarray, cell_type: np.ndarray) -> list[ErrorRow]:
    """One checked row (method surface) and one info row (physical surface)."""
    g = np.asarray(case.physics.gravity, float)
    if not (g[1] < 0 and np.allclose(g[[0, 2]], 0)):
        return []
    h = case.cell_size
    rho_g = case.physics.density * abs(g[1])
    columns = floor_columns(np.asarray(cell_type))  # (nx, nz)
    j = np.arange(pressure.shape[1])[None, :, None]
    in_column = j < columns[:, None, :]
    y_centre = (j + 0.5) * h
    depth_scale = rho_g * float(columns.max()) * h
    rows = []
    for metric, surface_cells, checked in (("p vs rho0 |g| depth (method surface)", 1.5, True),
                                            ("p vs rho0 |g| depth (physical surface)", 1.0, False)):
        surface = (columns[:, None, :] - 1 + surface_cells) * h
        expected = rho_g * (surface - y_centre)
        errors = ((pressure - expected) / depth_scale)[in_column] if depth_scale > 0 else np.zeros(0)
        rms, worst, bias = error_stats(errors)
        rows.append(ErrorRow("hydrostatic_pressure", metric, rms, worst, bias, int(errors.size),
                             math.nan, math.nan, UNITS, checked))
    return rows


def hydrostatic_pressure(case: Case, folder: Path | None) -> list[ErrorRow]:
    """Rows from the run folder's final grid file (NaN row if it has none)."""
    from ..output import read_image_vti

    grid = last_grid_file(folder) if folder is not None else None
    if grid is None:
        return [ErrorRow("hydrostatic_pressure", "no grid_NNNNN.vti in the run folder (output.grid off?)",
                         math.nan, math.nan, math.nan, 0, math.nan, math.nan, UNITS)]
    fields, _, _ = read_image_vti(grid)
    return hydrostatic_rows(case, fields["pressure"], fields["cell_type"])
