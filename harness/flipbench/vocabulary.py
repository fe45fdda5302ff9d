"""The words every solver and the harness share: stages, step statistics, the solver interface.

A leaf module: it imports nothing from the harness (no pydantic), so the
NumPy solver, which is meant to stand alone as the executable spec, can use
it without pulling in the harness. Adding a step statistic or a stage is one
edit here plus its implementations in the solvers (the C++ solver's own
tables are solvers/cpp/src/state.cpp and python/module.cpp; a test checks
that they agree with this module).

Grid arrays are indexed `[i, j, k]` (x, y, z) whatever their memory order;
the staggering shows in the shapes: u is (nx+1, ny, nz), v (nx, ny+1, nz),
w (nx, ny, nz+1), cell fields (nx, ny, nz). The discretization both solvers
follow is docs/method.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, TypedDict, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

#: Every solver the harness can drive: name -> "module:Class" (imported only when built).
SOLVERS: dict[str, str] = {
    "cpp": "flipbench.cpp_solver:CppSolver",
    "python": "flipbench_numpy:NumpySolver",
}
SOLVER_NAMES: tuple[str, ...] = tuple(SOLVERS)
#: Solvers of other method families, run from the same case on request (`--solver NAME`,
#: the `[peers]` extra); never part of `all`, the gate or the default `solvers:`.
PEER_SOLVERS: dict[str, str] = {
    "splishsplash": "flipbench.peers.splishsplash:SplishSplashSolver",
}
#: Every name `--solver` and a case's `solvers:` accept.
ANY_SOLVER_NAMES: tuple[str, ...] = SOLVER_NAMES + tuple(PEER_SOLVERS)


class Stage(NamedTuple):
    name: str
    effect: str | None  # the case effect that enables it; None: always runs
    optional: bool  # not one of the eight stages of the step (timed on its own when enabled)


#: The stages of one step by their number in docs/method.md ("Stages"); a step runs 3-8, then 1 and 2.
STAGE_TABLE: tuple[Stage, ...] = (
    Stage("density_estimate", None, False),
    Stage("density_correction", "density_correction", False),
    Stage("p2g", None, False),
    Stage("forces", "gravity", False),
    Stage("viscosity", "viscosity", True),  # between forces and pressure
    Stage("pressure", "pressure", False),
    Stage("extrapolate", None, False),
    Stage("g2p", None, False),
    Stage("advect", None, False),
)
#: The eight stages of the step, by number.
STAGES: tuple[str, ...] = tuple(s.name for s in STAGE_TABLE if not s.optional)
#: Extra stages, timed on their own when their effect is on.
OPTIONAL_STAGES: tuple[str, ...] = tuple(s.name for s in STAGE_TABLE if s.optional)
#: Every stage name, by number (viscosity between forces and pressure).
ALL_STAGES: tuple[str, ...] = tuple(s.name for s in STAGE_TABLE)
#: Stage -> effect that enables it (stages not listed always run).
STAGE_EFFECT: dict[str, str] = {s.name: s.effect for s in STAGE_TABLE if s.effect is not None}

CELL_AIR, CELL_FLUID, CELL_SOLID = 0, 1, 2


class StepField(NamedTuple):
    name: str
    type: type
    zero: Any  # its value when the stage that sets it did not run
    description: str


#: The per-step counters of StepStats, in steps.csv column order (after the stage timings).
STEP_COUNTERS: tuple[StepField, ...] = (
    StepField("pressure_iterations", int, 0, "CG iterations (0 if pressure not run)"),
    StepField("pressure_residual", float, 0.0, "final relative residual ||r||/||b||"),
    StepField("dc_triggered", bool, False, "density correction ran this step"),
    StepField("dc_cells_over", int, 0, "fluid cells above the threshold"),
    StepField("dc_solve_cells", int, 0, "unknowns of the density solve (0 if not run)"),
    StepField("dc_iterations", int, 0, "CG iterations of the density solve"),
    StepField("dc_residual", float, 0.0, "final relative residual of the density solve"),
    StepField("dc_max_displacement", float, 0.0, "largest correction move of a particle [cells]"),
    StepField("dc_resampled_cells", int, 0, "cells whose particles were re-placed (resample_above)"),
    StepField("viscosity_iterations", int, 0, "CG iterations of the viscosity solve"),
)
#: The step-size fields of StepStats, in steps.csv column order (before the stage timings).
STEP_SIZE: tuple[StepField, ...] = (
    StepField("step", int, 0, "1-based index of the step just taken"),
    StepField("time", float, 0.0, "simulated time after the step [s]"),
    StepField("dt", float, 0.0, "step size [s]"),
    StepField("cfl_dt", float, 0.0, "the CFL limit cfl*h/max|v| at the start of the step [s]"),
    StepField("max_speed", float, 0.0, "max particle speed used for the CFL dt [m/s]"),
)
#: Names of the counters, in order.
STEP_COUNTER_KEYS: tuple[str, ...] = tuple(f.name for f in STEP_COUNTERS)

#: What every step returns: the step size, `stage_ns` (wall time per stage that ran [ns];
#: a stage whose effect the case does not list is absent), `total_ns` (the whole step
#: [ns]) and the counters.
StepStats = TypedDict(  # type: ignore[misc]
    "StepStats",
    {**{f.name: f.type for f in STEP_SIZE}, "stage_ns": dict, "total_ns": int,
     **{f.name: f.type for f in STEP_COUNTERS}},
)
STEP_STATS_KEYS: tuple[str, ...] = tuple(StepStats.__annotations__)


def empty_step_stats(**values: Any) -> StepStats:
    """A StepStats record with every counter at its zero, then `values`."""
    record: dict[str, Any] = {f.name: f.zero for f in STEP_SIZE}
    record.update(stage_ns={}, total_ns=0)
    record.update({f.name: f.zero for f in STEP_COUNTERS})
    unknown = set(values) - set(record)
    if unknown:
        raise KeyError(f"not StepStats keys: {', '.join(sorted(unknown))}")
    record.update(values)
    return record  # type: ignore[return-value]


@runtime_checkable
class SolverProtocol(Protocol):
    """What the harness drives, whichever solver is behind it.

    Solvers are constructed as `Solver(case, particles, threads=None)` from a
    validated case and the harness's initial particles.
    """

    name: str  # a key of SOLVERS
    version: str  # solver version (readable on the class), part of the sweep cache key
    precision: str  # "float32" | "float64": storage precision of particles and grid
    threads: int | None  # threads the solver uses (None: it does not say)

    def __init__(self, case: Any, particles: Any, threads: int | None = None) -> None: ...

    @property
    def time(self) -> float: ...
    @property
    def steps(self) -> int: ...

    def step(self) -> StepStats:
        """Advance one CFL step (never past the next output time)."""

    def advance_to(self, t: float) -> list[StepStats]:
        """Step until `time == t` (the last step is shortened to land on t)."""

    def run_stage(self, name: str) -> int:
        """Re-run one enabled stage on the current state (after a step); its wall time in ns."""

    # Read-only views (zero-copy for the C++ solver).
    @property
    def positions(self) -> np.ndarray: ...  # (N, 3)
    @property
    def velocities(self) -> np.ndarray: ...  # (N, 3)
    @property
    def particle_ids(self) -> np.ndarray: ...  # (N,) input index of each stored row
    @property
    def density(self) -> np.ndarray: ...  # (nx, ny, nz) rho/rho0 from the stage 1 that ended the last step
    # (with passes > 1, the last pass's re-estimate)
    @property
    def cell_type(self) -> np.ndarray: ...  # (nx, ny, nz) uint8: CELL_AIR/FLUID/SOLID the last projection used
    @property
    def u(self) -> np.ndarray: ...  # (nx+1, ny, nz) grid velocity after projection + extrapolation
    @property
    def v(self) -> np.ndarray: ...
    @property
    def w(self) -> np.ndarray: ...
    @property
    def pressure(self) -> np.ndarray: ...  # (nx, ny, nz) [Pa]
