"""interFoam (OpenFOAM v1912, Debian package `openfoam`) run from a flipbench case file.

    result = run_openfoam(loaded_case, cells_x=88)   # writes an interFoam case, runs it
    write_reference(result)                          # reference/openfoam/<case>.csv + .json

The case it writes (grid, dictionaries, wall patch) is `openfoam_case.py`.

Front position, column height and gauge levels are the harness's own
functions (metrics.dam_metrics) applied to alpha.water on the case's cell grid:
the depth integral of alpha.water per cell column, the front where it falls
to measurements.dam.front_depth, so they are measured exactly as the particle
runs are.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import metrics
from ..schema import Case, Domain
from .openfoam_case import (
    WRITE_INTERVAL,
    FoamGrid,
    OpenFoamFailed,
    blocks,
    case_walls,
    foam_grid,
    write_foam_case,
)

__all__ = [
    "FoamGrid", "FoamResult", "OpenFoamFailed", "OpenFoamMissing", "blocks", "case_walls", "default_cells_x",
    "foam_grid", "read_internal_field", "require_openfoam", "run_openfoam", "stored_series",
    "write_foam_case", "write_reference",
]

TOOLS = ("blockMesh", "setFields", "interFoam", "postProcess")
WM_PROJECT_DIR = "/usr/share/openfoam"


class OpenFoamMissing(Exception):
    """The OpenFOAM executables are not on PATH."""


@dataclass(frozen=True)
class FoamResult:
    case: Case
    grid: FoamGrid
    walls: str
    series: pd.DataFrame  # time, front_x, column_height[, level_<x>]
    version: str
    wall_time_s: float
    folder: Path


def require_openfoam() -> None:
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        raise OpenFoamMissing(
            f"OpenFOAM not found ({', '.join(missing)} not on PATH): install it with "
            "`apt-get install -y openfoam` (Debian package, v1912)")


# --------------------------------------------------------------------------- running

#: The tools in order, each run serially in the case folder with its log kept there.
COMMANDS = (["blockMesh"], ["setFields"], ["postProcess", "-func", "writeCellCentres", "-time", "0"],
            ["interFoam"])


def _run_tool(args: list[str], folder: Path) -> str:
    env = {**os.environ, "WM_PROJECT_DIR": WM_PROJECT_DIR}
    log = folder / f"log.{args[0]}"
    with open(log, "w", encoding="utf-8") as out:
        code = subprocess.run(args, cwd=folder, env=env, stdout=out, stderr=subprocess.STDOUT,
                              check=False).returncode
    text = log.read_text(encoding="utf-8", errors="replace")
    if code != 0:
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        hint = next((line for line in lines if "FOAM FATAL" in line or "Error" in line), lines[-1] if lines else "")
        raise OpenFoamFailed(f"{args[0]} failed (exit {code}) in {folder}: {hint} (see {log})")
    return text


def foam_version(log_text: str) -> str:
    """'v1912 (patch 200626)' from the banner line 'Build  : OPENFOAM=1912 patch=200626'."""
    match = re.search(r"OPENFOAM=(\d+)(?:\s+patch=(\S+))?", log_text)
    if not match:
        return "unknown"
    return f"v{match.group(1)}" + (f" (patch {match.group(2)})" if match.group(2) else "")


_NUMBER = r"[-+0-9.eE]+"


def read_internal_field(path: Path, cells: int) -> np.ndarray:
    """internalField of an ASCII volScalarField/volVectorField: (cells,) or (cells, 3)."""
    text = path.read_text(encoding="utf-8", errors="replace")
    start = text.index("internalField")
    head = text[start:start + 200]
    uniform = re.match(r"internalField\s+uniform\s+(\(([^)]*)\)|" + _NUMBER + r")", head)
    if uniform:
        values = np.array(uniform.group(2).split() if uniform.group(2) else [uniform.group(1)], float)
        return np.tile(values, (cells, 1)).squeeze()
    count = re.match(r"internalField\s+nonuniform\s+List<(\w+)>\s+(\d+)\s*\(", head)
    if not count:
        raise OpenFoamFailed(f"cannot read internalField of {path}")
    n, width = int(count.group(2)), {"scalar": 1, "vector": 3}.get(count.group(1))
    if width is None:
        raise OpenFoamFailed(f"cannot read List<{count.group(1)}> in {path}")
    tokens = text[start + count.end():].replace("(", " ").replace(")", " ").split(maxsplit=n * width)
    values = np.array(tokens[:n * width], float)
    return values.reshape(n, -1).squeeze()


def time_folders(folder: Path) -> list[tuple[float, Path]]:
    found = []
    for entry in folder.iterdir():
        try:
            found.append((float(entry.name), entry))
        except ValueError:
            continue
    return sorted(f for f in found if (f[1] / "alpha.water").is_file())


def grid_case(case: Case, grid: FoamGrid) -> Case:
    """`case` on the OpenFOAM grid (one cell in z), so flipbench.metrics measures it unchanged."""
    lx, ly, _ = case.domain.size
    domain = Domain(size=(lx, ly, grid.h), cells=(grid.nx, grid.ny, 1))
    return case.model_copy(update={"domain": domain})


def alpha_on_grid(alpha: np.ndarray, centres: np.ndarray, grid: FoamGrid) -> np.ndarray:
    """(nx, ny, 1) alpha.water on the cell grid; cells cut out for obstacles hold 0."""
    i = np.clip(np.floor(centres[:, 0] / grid.h), 0, grid.nx - 1).astype(int)
    j = np.clip(np.floor(centres[:, 1] / grid.h), 0, grid.ny - 1).astype(int)
    out = np.zeros((grid.nx, grid.ny, 1))
    out[i, j, 0] = alpha
    return out


def measure_series(folder: Path, case: Case, grid: FoamGrid) -> pd.DataFrame:
    """front_x, column_height (and gauge levels) at every written time, via flipbench.metrics."""
    centres = read_internal_field(folder / "0" / "C", grid.cells)
    on_grid = grid_case(case, grid)
    rows = []
    for t, path in time_folders(folder):
        alpha = alpha_on_grid(read_internal_field(path / "alpha.water", grid.cells), centres, grid)
        rows.append({"time": t, **metrics.dam_metrics(alpha, on_grid)})
    return pd.DataFrame(rows)


def run_openfoam(case: Case, cells_x: int, folder: Path, walls: str | None = None) -> FoamResult:
    """Write the interFoam case into `folder` (emptied first), run it serially, measure it.

    `walls` (noSlip | slip) defaults to the case's boundary condition (case_walls)."""
    require_openfoam()
    walls = case_walls(case) if walls is None else walls
    if case.measurements.dam is None:
        raise OpenFoamFailed(f"case {case.name} has no measurements.dam: nothing to measure")
    grid = foam_grid(case, cells_x)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    write_foam_case(folder, case, grid, walls)
    started = _time.perf_counter()
    logs = [_run_tool(args, folder) for args in COMMANDS]
    wall = _time.perf_counter() - started
    return FoamResult(case, grid, walls, measure_series(folder, case, grid), foam_version(logs[-1]), wall, folder)


# --------------------------------------------------------------------------- defaults and storage

#: Default mesh size: about the 7,744 cells (88 x 88 on the damBreak tank) at which interFoam's
#: front was measured 0.23 ahead of Martin & Moyce (reference/README.md); ~10 s to t = 0.3 s here.
DEFAULT_TARGET_CELLS = 7744


def default_cells_x(case: Case, target: int = DEFAULT_TARGET_CELLS) -> int:
    """The cells along x whose cube grid fits the domain and whose cell count is nearest `target`."""
    lx, ly, _ = case.domain.size
    best = None
    for nx in range(4, 2049):
        ny = ly * nx / lx
        if abs(ny - round(ny)) > 1e-6 * ny:
            continue
        score = abs(nx * round(ny) - target)
        if best is None or score < best[0]:
            best = (score, nx)
    if best is None:
        raise OpenFoamFailed(f"no cube grid up to 2048 cells fits the domain {lx} x {ly} m")
    return best[1]


def reference_files(case_name: str, out_dir: Path | None = None) -> tuple[Path, Path]:
    from .data import OPENFOAM_DIR, reference_path

    folder = out_dir if out_dir is not None else reference_path(OPENFOAM_DIR)
    return folder / f"{case_name}.csv", folder / f"{case_name}.json"


def write_reference(result: FoamResult, command: str, errors: pd.DataFrame,
                    out_dir: Path | None = None) -> tuple[Path, Path]:
    """<case>.csv (the series) and <case>.json (version, mesh, command, errors), atomically."""
    from .. import output, provenance

    csv_path, json_path = reference_files(result.case.name, out_dir)
    output.write_csv(csv_path, result.series)
    grid = result.grid
    output.write_json(json_path, {
        "case": result.case.name,
        "solver": "interFoam",
        "openfoam_version": result.version,
        "mesh": {"cells_x": grid.nx, "cells_y": grid.ny, "cells": grid.cells, "cell_size_m": grid.h,
                 "obstacle_cells_removed": int(grid.solid.sum()), "layers_z": 1},
        "walls": result.walls,
        "write_interval_s": WRITE_INTERVAL,
        "numerics": "interFoam/laminar/damBreak fvSchemes, fvSolution, transportProperties (sigma 0.07)",
        "liquid_definition": ("depth = sum of alpha.water h per cell column; front where it falls to "
                              f"{result.case.measurements.dam.front_depth:g} m (metrics.dam_metrics)"),
        "command": command,
        "tools": [" ".join(c) for c in COMMANDS],
        "wall_time_s": round(result.wall_time_s, 2),
        "errors": errors.to_dict(orient="records"),
        "git": provenance.git_info(),
        "machine": provenance.machine_info(1),
        "created": provenance.timestamp(),
    })
    return csv_path, json_path


def stored_series(case_name: str) -> pd.DataFrame | None:
    """The committed interFoam series of a case, or None if it was never generated."""
    csv_path, _ = reference_files(case_name)
    return pd.read_csv(csv_path) if csv_path.is_file() else None
