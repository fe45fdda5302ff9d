"""Small scenes that several test files build: the solvers as a parameter, the shrunken library
cases they start from, particle lattices, and a solver's arrays in input order.

Only the construction lives here; what each test asserts stays in its own file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flipbench import runner
from flipbench.seeding import Particles

CASES = Path(__file__).resolve().parents[1] / "cases"
CPP_PROBLEM = runner.solver_problem("cpp")
NEEDS_CPP = pytest.mark.skipif(CPP_PROBLEM is not None, reason=str(CPP_PROBLEM))
#: Parametrize a test over both solvers; the C++ one is skipped (with the reason) where it is not built.
SOLVERS = ["python", pytest.param("cpp", marks=NEEDS_CPP)]
#: dense_blob on 10^3 cells with a small dt_max: a packed blob that triggers the density correction.
SMALL_BLOB = ["domain.cells=[10,10,10]", "time.dt_max=0.002"]


def lattice_points(case, per_cell) -> np.ndarray:
    """(M, 3) float64 points at the sub-cell centres of a lattice with `per_cell` sites per cell along
    each axis (an int, or one per axis), filling the whole domain in C order."""
    per_axis = (per_cell,) * 3 if np.isscalar(per_cell) else tuple(per_cell)
    h = case.cell_size
    axes = [(np.arange(n * m) + 0.5) * h / m for n, m in zip(case.cells, per_axis)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def at_rest(points: np.ndarray) -> Particles:
    """Particles at `points` with zero velocity (float32, as seeding makes them)."""
    x = np.asarray(points, dtype=np.float32)
    return Particles(positions=x, velocities=np.zeros_like(x))


def input_order(solver, array) -> np.ndarray:
    """A solver's per-particle array (float64) with its rows in input order (by particle_ids)."""
    return np.asarray(array, dtype=np.float64)[np.argsort(np.asarray(solver.particle_ids))]
