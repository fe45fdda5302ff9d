"""In-memory runs for reports: step a solver, keep its StepStats and the metrics at sample times.

`TimedRun` (a simulation.Simulation and its sink) advances one step per
call so that several runs (the modes of the threshold report) can be
interleaved step by step. Metrics come from
metrics.measure (defined once there); step rows from runner.step_row; step
times are the solver's own StepStats.total_ns, so measuring between steps
costs the timings nothing.

`measure_point` is the sweep's point function: a normal run-loop run
(runner.run_case, without VTK files) in a temporary folder, reduced to the
scalars the accuracy-vs-cost report plots.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import metrics, timing
from ..cases import LoadedCase, load_case
from ..runner import step_row
from ..seeding import seed_particles
from ..simulation import Simulation, Step
from ..solver_api import make_solver

SolverFactory = Callable[..., Any]


@dataclass
class Sample:
    """The metrics of one state (time, step, every metrics.measure column) and its histogram."""

    row: dict[str, float]
    histogram: np.ndarray
    positions: np.ndarray | None = None  # kept only when the run asks (renders)


@dataclass
class SampledRun:
    """One run kept in memory: its steps.csv rows, stage times and the sampled states."""

    solver: str
    solver_version: str
    threads: int | None
    steps: list[dict[str, Any]] = field(default_factory=list)  # runner.step_row rows
    stage_ns: list[dict[str, int]] = field(default_factory=list)  # per step, stages that ran
    samples: list[Sample] = field(default_factory=list)

    @property
    def total_ms(self) -> list[float]:
        return [row["total_ms"] for row in self.steps]

    @property
    def triggered_share(self) -> float:
        if not self.steps:
            return math.nan
        return sum(int(row["dc_triggered"]) for row in self.steps) / len(self.steps)

    def worst(self, column: str, absolute: bool = False) -> float:
        """Largest value of a metric over the samples after t = 0 (NaN-aware)."""
        values = np.array([s.row.get(column, math.nan) for s in self.samples[1:]], dtype=np.float64)
        values = np.abs(values) if absolute else values
        finite = values[np.isfinite(values)]
        return float(finite.max()) if finite.size else math.nan


def sample_times(case, every: float) -> list[float]:
    """Every multiple of `every` up to the case's end (the run also samples where it stops)."""
    count = math.floor(case.time.end / every + 1e-9)
    return [k * every for k in range(1, count + 1)]


class TimedRun:
    """One solver on one case, stepped until `time.end`, sampled every `sample_every` seconds
    (`end` and `max_steps` replace the case's stop rules, as in simulation.Simulation).

    A simulation.Simulation with this object as its sink: each step's row is
    kept, each output state (the samples) measured.
    """

    def __init__(self, loaded: LoadedCase, solver_name: str, threads: int | None = None,
                 sample_every: float | None = None, factory: SolverFactory = make_solver,
                 keep_positions: bool = False, end: float | None = None,
                 max_steps: int | None | str = "case"):
        self.case = loaded.case
        self.keep_positions = keep_positions
        self.solver = factory(solver_name, self.case, seed_particles(self.case), threads=threads)
        self.record = SampledRun(solver_name, str(getattr(self.solver, "version", "unknown")), threads)
        self.sample_every = sample_every or self.case.time.output_every
        self.initial_volume: float | None = None
        self.simulation = Simulation(self.solver, self.case, [self], end=end, max_steps=max_steps,
                                     outputs=sample_times(self.case, self.sample_every))
        self.simulation.start()

    @property
    def finished(self) -> bool:
        return self.simulation.finished

    def step(self) -> None:
        """Take one step (the caller checks `finished` first); sample when a sample time is reached."""
        self.simulation.step()

    def run(self) -> SampledRun:
        self.simulation.run()
        return self.record

    # -- sink
    def on_step(self, sim: Simulation, step: Step) -> None:
        self.record.steps.append(step_row(step.stats))
        self.record.stage_ns.append(dict(step.stats.get("stage_ns", {})))

    def on_output(self, sim: Simulation, steps: list[Step]) -> None:
        views = metrics.Views.of(self.solver)
        measured = metrics.measure(self.case, views, self.initial_volume, after_step=bool(steps))
        if self.initial_volume is None:
            self.initial_volume = measured.row["volume"]
        row = {"time": float(self.solver.time), "step": int(self.solver.steps), **measured.row}
        kept = np.asarray(views.positions) if self.keep_positions else None
        self.record.samples.append(Sample(row, measured.histogram, kept))


def stage_medians_ms(record: SampledRun, warmup: int = 0) -> dict[str, float]:
    """Median ms per stage over the steps after `warmup`; a stage that never ran is absent."""
    return timing.stage_medians_ms([{"stage_ns": row} for row in record.stage_ns], warmup)


# --------------------------------------------------------------------------- sweep points


def validation_errors(loaded: LoadedCase, frame, folder) -> dict[str, float]:
    """RMS error against every reference that applies (references module), keyed `<reference>`.

    A reference with several rows (Lobovsky's gauges) gets one key per row;
    rows with no points (a stored file missing) are left out.
    """
    from ..references import evaluate_references

    table = evaluate_references(loaded.case, frame, folder)
    errors: dict[str, float] = {}
    for row in table.itertuples(index=False):
        if row.points and row.points > 0:
            many = int((table["reference"] == row.reference).sum()) > 1
            errors[f"{row.reference}:{row.metric}" if many else row.reference] = float(row.rms)
    return errors


def measure_point(case_path: str, solver: str, overrides: list[str], threads: int | None,
                  work: str | None = None) -> dict:
    """Run the case through the run loop (no VTK output) and return the sweep's scalars.

    The run folder is a temporary folder under `work` (the sweep's OUT/work/,
    named point-<pid>-* so a later sweep can remove it if this process is killed).
    """
    from ..runner import run_case

    quiet = ["output.particles=false", "output.grid=false"]
    loaded = load_case(case_path, list(overrides) + quiet)
    if work is not None:
        Path(work).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"point-{os.getpid()}-", dir=work) as tmp:
        result = run_case(loaded, solver, tmp, threads=threads)
        if result.status != "completed":
            raise RuntimeError(f"{loaded.case.name} on {solver} {result.status}: {result.error}")
        folder = result.folder
        frame = pd.read_csv(folder / "metrics.csv")
        steps = pd.read_csv(folder / "steps.csv")
        errors = validation_errors(loaded, frame, folder)
    scalars = point_scalars(loaded, result.summary, frame, steps, errors)
    scalars["settings"] = recorded_settings(loaded, overrides)
    return scalars


def recorded_settings(loaded: LoadedCase, overrides: list[str]) -> dict[str, Any]:
    """The resolved value of every key the point's overrides name, as the run used it."""
    data = loaded.case.model_dump(mode="json", by_alias=True)
    settings: dict[str, Any] = {}
    for text in overrides:
        key = text.partition("=")[0].strip()
        value: Any = data
        for part in key.split("."):
            try:
                value = value[int(part)] if isinstance(value, list) else value[part]
            except (KeyError, IndexError, ValueError, TypeError):
                value = None
                break
        settings[key] = value
    return settings


def point_scalars(loaded: LoadedCase, summary: dict, frame, steps, errors: dict[str, float]) -> dict:
    """The accuracy-vs-cost columns of one finished run."""
    sim_time = float(frame["time"].iloc[-1]) if len(frame) else 0.0
    step_s = float(steps["total_ms"].sum()) / 1e3 if len(steps) else math.nan
    after = frame.iloc[1:] if len(frame) > 1 else frame
    scalars = {
        "case": loaded.case.name,
        "case_hash": loaded.hash,
        "solver_version": (summary.get("solver") or {}).get("version"),
        "particles": int(frame["particles"].iloc[0]) if len(frame) else 0,
        "steps": len(steps),
        "sim_time": sim_time,
        "wall_s_per_sim_s": step_s / sim_time if sim_time > 0 else math.nan,
        "ms_per_step_median": float(steps["total_ms"].median()) if len(steps) else math.nan,
        "volume_drift_abs_max": float(after["volume_drift"].abs().max()),
        "volume_drift_final": float(frame["volume_drift"].iloc[-1]),
        "volume_error_abs_max": float(after["volume_error"].abs().max()) if "volume_error" in after else math.nan,
        "volume_error_final": float(frame["volume_error"].iloc[-1]) if "volume_error" in frame else math.nan,
        "rho_max": float(after["rho_max"].max()),
        "div_linf_norm_max": float(after["div_linf_norm"].max()) if "div_linf_norm" in after else math.nan,
        "dc_share": float(steps["dc_triggered"].mean()) if len(steps) else math.nan,
        "checks_passed": bool(summary.get("checks_passed", False)),
        "checks_failed": [c.get("name") for c in summary.get("checks", []) or []
                          if isinstance(c, dict) and c.get("status") == "FAIL"],
    }
    scalars.update({f"err_{k}": float(v) for k, v in errors.items()})
    return scalars
