"""The C++ reference solver (flipbench._core) behind the harness's SolverProtocol.

`case_config(case)` turns a validated `schema.Case` into the plain dict the
binding takes (the schema's own sections); `CppSolver` adds nothing
numerical: every step runs in C++ with the GIL released, and the array properties are the module's zero-copy,
read-only NumPy views (positions/velocities are (N, 3) with strides (1, N);
grid fields are indexed [i, j, k] in Fortran order).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .schema import Case
from .seeding import Particles
from .vocabulary import StepStats

#: The case sections the C++ core reads, passed in the schema's own shape (module.cpp).
CORE_SECTIONS = frozenset({"obstacles", "boundary", "particles_per_cell", "seed", "physics", "effects", "transfer", "advection",
                           "density_correction", "pressure", "viscosity_solver", "time"})


def case_config(case: Case) -> dict[str, Any]:
    """The binding's config: the case's sections as the schema spells them, plus the resolved
    cells and cell size h."""
    config = case.model_dump(mode="json", include=CORE_SECTIONS)
    config.update(cells=list(case.cells), h=case.cell_size)
    return config


def default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: libgomp reads its wait policy once, when flipbench._core loads it. Passive
#: threads sleep in the kernel between parallel regions (the solver's own
#: barriers spin, then yield); libgomp's default spins a few milliseconds
#: first, OMP_WAIT_POLICY=active for ever. dense_blob on 2 threads
#: (solvers/cpp/README.md, "Two threads"): on an idle machine the default is
#: 1.11x faster than passive (10.79 against 11.96 ms/step); with two busy
#: processes on the two cores it is 4.8x slower (84 against 17.5; active 138),
#: as a spinning thread takes the core the other one needs. Passive never
#: falls off that cliff. A policy (or GOMP_SPINCOUNT) the user set wins.
OMP_WAIT_POLICY = "passive"


def _core_module():
    os.environ.setdefault("OMP_WAIT_POLICY", OMP_WAIT_POLICY)
    from . import _core  # built by `pip install .` (scikit-build-core + nanobind)

    return _core


class _CoreVersion:
    """`CppSolver.version`: the built module's version, readable on the class (sweep cache keys)."""

    def __get__(self, instance: object, owner: type) -> str:
        return str(_core_module().version())


class CppSolver:
    """SolverProtocol over flipbench._core.Solver."""

    name = "cpp"
    precision = "float32"
    version = _CoreVersion()

    def __init__(self, case: Case, particles: Particles, threads: int | None = None) -> None:
        core = _core_module()
        self.case = case
        self._solver = core.Solver(case_config(case), particles.positions, particles.velocities,
                                   int(threads) if threads is not None else default_threads())

    # -- stepping
    @property
    def time(self) -> float:
        return self._solver.time

    @property
    def steps(self) -> int:
        return self._solver.steps

    def step(self) -> StepStats:
        return self._solver.step()

    def advance_to(self, t: float) -> list[StepStats]:
        return self._solver.advance_to(float(t))

    def run_stage(self, name: str) -> int:
        """Re-run one stage on the current state (micro-benchmarks); returns nanoseconds."""
        return self._solver.run_stage(name)

    def stage_enabled(self, name: str) -> bool:
        return self._solver.stage_enabled(name)

    @property
    def last_stats(self) -> StepStats:
        return self._solver.last_stats

    @property
    def memory_bytes(self) -> dict[str, int]:
        """Bytes held by the C++ buffers: {"particles": ..., "grid": ...}."""
        return dict(self._solver.memory_bytes)

    @property
    def threads(self) -> int:
        return self._solver.threads

    @threads.setter
    def threads(self, value: int) -> None:
        self._solver.threads = int(value)

    # -- zero-copy read-only views
    @property
    def positions(self) -> np.ndarray:
        return self._solver.positions

    @property
    def velocities(self) -> np.ndarray:
        return self._solver.velocities

    @property
    def particle_ids(self) -> np.ndarray:
        return self._solver.particle_ids

    @property
    def density(self) -> np.ndarray:
        return self._solver.density

    @property
    def cell_type(self) -> np.ndarray:
        return self._solver.cell_type

    @property
    def u(self) -> np.ndarray:
        return self._solver.u

    @property
    def v(self) -> np.ndarray:
        return self._solver.v

    @property
    def w(self) -> np.ndarray:
        return self._solver.w

    @property
    def pressure(self) -> np.ndarray:
        return self._solver.pressure


def unstable_step_error() -> type[Exception]:
    """The exception a step raises when it cannot be made stable (a RuntimeError)."""
    return _core_module().UnstableStepError
