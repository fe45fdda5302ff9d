"""Run one case on one solver and write its run folder DIR/<case>/<solver>/.

    result = run_case(load_case("cases/dam_break_2d"), "python", out_root="runs")
    result.exit_code  # 0 all checks pass, 1 a check failed, 2 crashed/interrupted

The run seeds the particles (seeding.py), builds the solver
(solver_api.make_solver), then steps it with simulation.Simulation; its
RunFolderSink measures the state at each output time (metrics/) and
rewrites the files (output.py) so that
whatever has been written is complete and readable if the run stops early
(Ctrl-C, a crash). At the end the case's checks are evaluated (checks.py).
The folder layout and every column are documented in docs/run-folder.md.
"""

from __future__ import annotations

import contextlib
import math
import statistics
import time as _time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import checks as checks_mod
from . import metrics, output, provenance
from . import run_folder as run_folder_mod
from .cases import LoadedCase, memory_problem
from .fault_points import pause
from .schema import Case
from .seeding import seed_particles
from .simulation import Simulation, Step
from .solver_api import ALL_STAGES, StepStats, case_problem, make_solver, solver_problem
from .vocabulary import STEP_COUNTER_KEYS, STEP_SIZE

SUMMARY_VERSION = 2
#: metrics.csv columns, in order (gauge columns level_<x> follow `column_height`).
METRICS_COLUMNS = (
    "time", "step", "particles", "particles_outside", "volume", "volume_drift", "volume_error",
    "rho_mean", "fluid_cells",
    "div_l2", "div_linf", "div_l2_norm", "div_linf_norm", "rho_p01", "rho_p50", "rho_p95",
    "rho_p99", "rho_max", "frac_rho_over_1p1", "speed_max", "kinetic_energy", "potential_energy",
    "front_x", "front_x_particles", "column_height", "density_correction_steps", "wall_ms_median",
)
#: Stage timing columns of steps.csv (ms_<stage>); NaN where the stage did not run.
STAGE_COLUMNS = tuple(f"ms_{s}" for s in ALL_STAGES)
#: steps.csv columns, in order.
STEPS_COLUMNS = (*(f.name for f in STEP_SIZE), *STAGE_COLUMNS, "total_ms", *STEP_COUNTER_KEYS)

SolverFactory = Callable[..., Any]
StepHook = Callable[[StepStats], None]


@dataclass
class RunOutcome:
    solver: str
    folder: Path
    status: str  # "completed" | "interrupted" | "crashed"
    checks: list[checks_mod.CheckResult] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    error: str | None = None

    @property
    def exit_code(self) -> int:
        if self.status != "completed":
            return 2
        return 0 if checks_mod.all_passed(self.checks) else 1


def run_folder(out_root: str | Path, case: Case, solver: str) -> Path:
    return Path(out_root) / case.name / solver


def step_row(stats: StepStats) -> dict[str, Any]:
    """One steps.csv row from a solver's StepStats (stage times in ms)."""
    row: dict[str, Any] = {f.name: stats.get(f.name, math.nan) for f in STEP_SIZE}
    stage_ns = stats.get("stage_ns", {})
    for stage, column in zip(ALL_STAGES, STAGE_COLUMNS):
        row[column] = stage_ns[stage] / 1e6 if stage in stage_ns else math.nan
    row["total_ms"] = stats["total_ns"] / 1e6
    for key in STEP_COUNTER_KEYS:
        row[key] = stats.get(key, math.nan)
    row["dc_triggered"] = int(bool(row["dc_triggered"]))
    return row


HISTOGRAM_COLUMNS = ("time", "step", "bin_lo", "bin_hi", "count")


class RunFolderWriter:
    """Writes one run's folder: tables appended once per output, then summary.json as the commit.

    The order at each output (VTK files, table rows, series.pvd, summary.json)
    makes summary.json the last word: run_folder.read_table cuts every table at
    the rows it records, so after a kill all tables end at the same output.
    """

    def __init__(self, folder: Path, loaded: LoadedCase, solver_info: dict[str, Any],
                 threads: int | None):
        self.folder = folder
        self.loaded = loaded
        self.case = loaded.case
        self.metrics_rows: list[dict[str, Any]] = []
        self.pending_steps: list[dict[str, Any]] = []  # steps since the last output
        self.last_step = 0
        self.series = output.PvdSeries(folder / "series.pvd")
        self.initial_volume: float | None = None
        self.dc_steps = 0
        self.started = _time.perf_counter()
        self.header = self._header(solver_info, threads)
        output.write_json(folder / "case.json", self.case.model_dump(mode="json", by_alias=True))
        self.metrics_csv = run_folder_mod.AppendedCsv(folder / "metrics.csv", self.metrics_columns())
        self.steps_csv = run_folder_mod.AppendedCsv(folder / "steps.csv", list(STEPS_COLUMNS))
        self.histogram_csv = run_folder_mod.AppendedCsv(folder / "density_histogram.csv",
                                                    list(HISTOGRAM_COLUMNS))
        self.write_summary("running", [], None)  # from the start, the folder says what it is

    def _header(self, solver_info: dict[str, Any], threads: int | None) -> dict[str, Any]:
        return {
            "summary_version": SUMMARY_VERSION,
            "case": self.case.name,
            "case_path": str(self.loaded.path),
            "case_hash": self.loaded.hash,
            "case_files": self.loaded.file_hashes(),
            "overrides": list(self.loaded.overrides),
            "seed": self.case.seed,
            "solver": solver_info,
            "threads": threads,
            "provenance": provenance.collect(threads),
        }

    def add_steps(self, stats: list[StepStats]) -> None:
        for s in stats:
            self.pending_steps.append(step_row(s))
            self.dc_steps += int(bool(s.get("dc_triggered", False)))

    def add_output(self, time: float, step: int, views: metrics.Views, interval_ms: list[float]) -> None:
        """Measure the state at an output time, write its VTK files, append the tables, commit."""
        require_finite_state(views, time)
        measured = metrics.measure(self.case, views, self.initial_volume, after_step=step > 0)
        if self.initial_volume is None:
            self.initial_volume = measured.row["volume"]
        row = {"time": time, "step": step, **measured.row, "density_correction_steps": self.dc_steps,
               "wall_ms_median": statistics.median(interval_ms) if interval_ms else math.nan}
        self.metrics_rows.append(row)
        histogram = [{"time": time, "step": step, "bin_lo": lo, "bin_hi": hi, "count": int(count)}
                     for lo, hi, count in zip(metrics.HISTOGRAM_EDGES[:-1], metrics.HISTOGRAM_EDGES[1:],
                                              measured.histogram)]
        self._write_vtk(len(self.metrics_rows) - 1, time, views, measured.ratio, step > 0)
        self.flush_steps()
        self.histogram_csv.append(histogram)
        self.metrics_csv.append([row])
        self.series.write()
        pause("uncommitted")  # the output's rows are in the tables, summary.json does not count them yet
        self.write_summary("running", [], None)  # the commit; a killed run still has a readable one

    def flush_steps(self) -> None:
        """Append the steps taken since the last output (also after Ctrl-C or a crash)."""
        if self.pending_steps:
            self.steps_csv.append(self.pending_steps)
            self.last_step = self.pending_steps[-1]["step"]
            self.pending_steps = []

    def _write_vtk(self, index: int, time: float, views: metrics.Views, ratio: np.ndarray,
                   after_step: bool) -> None:
        files, names = [], []
        if self.case.output.particles:
            name = f"particles_{index:05d}.vtu"
            point_data = metrics.particle_fields(self.case, views, ratio)
            output.write_particles_vtu(self.folder / name, views.positions, point_data)
            files.append(name)
            names.append("particles")
        if self.case.output.grid:
            name = f"grid_{index:05d}.vti"
            fields = metrics.grid_fields(self.case, views, ratio, after_step)
            output.write_image_vti(self.folder / name, fields, self.case.cell_size)
            files.append(name)
            names.append("grid")
        if files:
            self.series.add(time, files, write=False, names=names, index=index)  # pvd written after the tables

    def metrics_columns(self) -> list[str]:
        gauges = [metrics.gauge_column(x) for x in self.case.measurements.gauges]
        columns = list(METRICS_COLUMNS)
        at = columns.index("column_height") + 1
        columns[at:at] = gauges
        return columns

    def metrics_frame(self) -> pd.DataFrame:
        columns = self.metrics_columns()
        extra = [c for c in (self.metrics_rows[0] if self.metrics_rows else {}) if c not in columns]
        return pd.DataFrame(self.metrics_rows, columns=columns + extra)

    def write_summary(self, status: str, results: list[checks_mod.CheckResult], error: str | None) -> dict:
        final = self.metrics_rows[-1] if self.metrics_rows else {}
        summary = {
            **self.header,
            "status": status,
            "error": error,
            "wall_time_s": _time.perf_counter() - self.started,
            "steps": self.last_step,
            "outputs": len(self.metrics_rows),
            "sim_time": final.get("time", 0.0),
            "final_metrics": final,
            "tables": {"metrics.csv": self.metrics_csv.record(), "steps.csv": self.steps_csv.record(),
                       "density_histogram.csv": self.histogram_csv.record()},
            "checks": [r.as_dict() for r in results],
            "checks_passed": checks_mod.all_passed(results),
        }
        output.write_json(self.folder / "summary.json", summary)
        return summary


def _not_measured(solver: Any, name: str) -> dict[str, str]:
    """Checks `solver` cannot be held to: a solver without a grid has no divergence."""
    if getattr(solver, "has_grid", True):
        return {}
    return {"divergence_linf_max": f"{name} has no grid: the divergence is not measured"}


def require_finite_state(views: metrics.Views, time: float) -> None:
    """Refuse to record a state with a NaN or infinite particle coordinate or velocity."""
    for name, values in (("position", views.positions), ("velocity", views.velocities)):
        if not np.isfinite(np.asarray(values)).all():
            raise FloatingPointError(f"a particle {name} is not finite at t = {time:.6g} s: "
                                     "the simulation is unstable")


def _solver_info(solver: Any, name: str) -> dict[str, Any]:
    return {"name": getattr(solver, "name", name), "version": getattr(solver, "version", None),
            "precision": getattr(solver, "precision", None), "threads": getattr(solver, "threads", None)}


class RunFolderSink:
    """Simulation sink: each step into the run folder's writer; each output state measured and written."""

    def __init__(self, writer: RunFolderWriter):
        self.writer = writer

    def on_step(self, sim: Simulation, step: Step) -> None:
        self.writer.add_steps([step.stats])  # kept even when a later step crashes

    def on_output(self, sim: Simulation, steps: list[Step]) -> None:
        ms = [s.stats["total_ns"] / 1e6 for s in steps]
        self.writer.add_output(sim.time, sim.steps, metrics.Views.of(sim.solver), ms)


class StepHookSink:
    """Simulation sink calling `hook(stats)` after every step (progress output)."""

    def __init__(self, hook: StepHook):
        self.hook = hook

    def on_step(self, sim: Simulation, step: Step) -> None:
        self.hook(step.stats)


def _simulate(solver: Any, writer: RunFolderWriter, on_step: StepHook | None) -> None:
    """Step to the end, measuring and writing at t = 0, each output time and where it stopped."""
    sinks: list[Any] = [RunFolderSink(writer)]
    if on_step is not None:
        sinks.append(StepHookSink(on_step))
    Simulation(solver, writer.case, sinks).run()


def preflight(case: Case, name: str, out_root: str | Path, overwrite: bool) -> str | None:
    """One line saying why `run_case` would refuse to start, or None (nothing is written)."""
    problem = solver_problem(name) or case_problem(name, case) or memory_problem(case, [name])
    if problem:
        return problem
    folder = run_folder(out_root, case, name)
    holder = run_folder_mod.lock_holder(folder)
    if holder is not None:
        return f"{folder} is in use by pid {holder or '?'} (another run is writing it)"
    if folder.is_symlink():
        return f"{folder} is a symbolic link; give --out a real folder"
    if folder.exists() and not (folder.is_dir() and not any(folder.iterdir())) and not overwrite:
        if not folder.is_dir():
            return f"{folder} exists and is not a folder"
        return f"{folder} already holds a run (pass --overwrite to replace it)"
    return None


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that a run records itself as interrupted."""


def run_case(loaded: LoadedCase, solver_name: str, out_root: str | Path = "runs", *,
             threads: int | None = None, overwrite: bool = False, on_step: StepHook | None = None,
             solver_factory: SolverFactory = make_solver) -> RunOutcome:
    """Run `loaded` on `solver_name`; raises run_folder.RunFolderError before anything runs.

    The run folder's lock is held from before it is emptied until summary.json
    has its final status.
    """
    case = loaded.case
    folder = run_folder(out_root, case, solver_name)
    lock = run_folder_mod.claim(folder, overwrite)
    try:
        return _run_locked(loaded, solver_name, folder, threads, on_step, solver_factory)
    finally:
        lock.release()


def _run_locked(loaded: LoadedCase, solver_name: str, folder: Path, threads: int | None,
                on_step: StepHook | None, solver_factory: SolverFactory) -> RunOutcome:
    case = loaded.case
    try:
        writer = RunFolderWriter(folder, loaded, {"name": solver_name}, threads)
    except OSError as exc:
        if exc.errno is None:  # not the file system (e.g. io.UnsupportedOperation)
            raise
        raise run_folder_mod.RunFolderError(
            f"cannot write the run folder {folder}: {run_folder_mod.os_reason(exc)}") from None
    status, error, solver = "completed", None, None
    try:
        solver = solver_factory(solver_name, case, seed_particles(case), threads=threads)
        writer.header["solver"] = _solver_info(solver, solver_name)
        if writer.header["solver"]["threads"] is not None:  # what the solver actually uses
            writer.header["provenance"]["machine"]["threads"] = writer.header["solver"]["threads"]
        _simulate(solver, writer, on_step)
    except Terminated:
        status, error = "interrupted", "terminated (SIGTERM)"
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted by the user (Ctrl-C)"
    except Exception as exc:  # noqa: BLE001 - any failure is a broken run (exit 2), recorded
        status = "crashed"
        if isinstance(exc, OSError) and exc.errno is not None:  # a full or read-only disk: no error.txt
            error = f"cannot write the run folder: {run_folder_mod.os_reason(exc)}"
        else:
            error = " ".join(f"{type(exc).__name__}: {exc}".split())
            with contextlib.suppress(OSError):
                output.write_text(folder / "error.txt", traceback.format_exc())
    try:
        if status != "completed":
            writer.flush_steps()  # steps taken since the last output are kept too
        results = checks_mod.evaluate_checks(case, writer.metrics_frame(), folder,
                                             not_measured=_not_measured(solver, solver_name))
        summary = writer.write_summary(status, results, error)
    except OSError as exc:
        status = "crashed"
        error = error or f"cannot write the run folder: {run_folder_mod.os_reason(exc)}"
        results, summary = [], {"case": case.name, "status": status, "error": error, "steps": 0,
                                "sim_time": 0.0}
    return RunOutcome(solver_name, folder, status, results, summary, error)
