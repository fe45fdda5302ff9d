"""Stability assertions for one run: the invariants of docs/method.md "Stability".

A run is stable when, at every recorded state and step,

- positions and velocities are finite (no NaN, no Inf: a non-finite
  position counts as outside, a non-finite velocity makes speed and energy
  non-finite);
- the particle count equals the seeded count exactly;
- every particle is inside the domain and outside every solid;
- total kinetic + potential energy never exceeds its initial value by more
  than `checks.energy_growth_max` (1 % when the case does not say);
- |V(t)/V(0) - 1| stays within `checks.volume_drift_max` (when given);
- dt is positive and never above the CFL limit cfl*h/max|v| of its step
  (the solver's reported `cfl_dt`, and the limit recomputed here from
  max|v|: in `watch` from the particle velocities the step started from).

Every quantity comes from the one definition in metrics/ (particle
counts, particles outside, energies, volume drift) and checks.py (energy
growth); this module only states the bounds. It checks either a finished
run folder (metrics.csv + steps.csv, states at output times) or a solver
stepped in-process by `watch` (a Simulation with the StabilityWatcher
sink), which measures after every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from . import metrics
from .checks import energy_growth
from .runner import step_row
from .schema import Case
from .seeding import seed_particles
from .simulation import Simulation

#: Energy growth bound when the case's checks give none (docs/method.md "Stability": bounded by its initial total).
DEFAULT_ENERGY_GROWTH = 0.01
#: Relative slack on dt <= the CFL limit: float32 velocities, the limit recomputed in float64.
CFL_SLACK = 1e-6


@dataclass(frozen=True)
class Violation:
    """One broken invariant at one state or step."""

    check: str  # finite | particle_count | inside | energy_growth | volume_drift | cfl
    step: int
    time: float
    value: float
    limit: float
    detail: str

    def __str__(self) -> str:
        return f"{self.check} at step {self.step} (t = {self.time:.6g} s): {self.detail}"


def _violation(check: str, row: Any, value: float, limit: float, detail: str) -> Violation:
    return Violation(check, int(row["step"]), float(row["time"]), float(value), float(limit), detail)


def _finite(value: Any) -> bool:
    return math.isfinite(float(value))


# --------------------------------------------------------------------------- per-state checks


def _state_violations(case: Case, metrics_frame: pd.DataFrame, expected: int) -> list[Violation]:
    out: list[Violation] = []
    growth = energy_growth(metrics_frame) if len(metrics_frame) else pd.Series(dtype=float)
    energy_limit = case.checks.energy_growth_max or DEFAULT_ENERGY_GROWTH
    drift_limit = case.checks.volume_drift_max
    for index, row in metrics_frame.iterrows():
        state = ("speed_max", "kinetic_energy", "potential_energy", "volume")
        bad = [name for name in state if not _finite(row[name])]
        if bad:
            out.append(_violation("finite", row, math.nan, 0, f"not finite: {', '.join(bad)}"))
        if int(row["particles"]) != expected:
            out.append(_violation("particle_count", row, row["particles"], expected,
                                  f"{int(row['particles'])} particles, seeded {expected}"))
        if int(row["particles_outside"]) > 0:
            out.append(_violation("inside", row, row["particles_outside"], 0,
                                  f"{int(row['particles_outside'])} particles outside the domain, "
                                  "inside a solid or not finite"))
        g = float(growth.loc[index])
        if not bad and not (g <= energy_limit):  # a non-finite energy is already reported above
            out.append(_violation("energy_growth", row, g, energy_limit,
                                  f"(E - E0)/|E0| = {g:.4g} above {energy_limit:.4g}"))
        drift = abs(float(row["volume_drift"]))
        if drift_limit is not None and not (drift <= drift_limit):
            out.append(_violation("volume_drift", row, drift, drift_limit,
                                  f"|V/V0 - 1| = {drift:.4g} above {drift_limit:.4g}"))
    return out


def cfl_limit(case: Case, speed: float) -> float:
    """cfl * h / max|v| [s], the largest step the CFL condition allows (infinite at rest)."""
    return case.time.cfl * case.cell_size / speed if speed > 0 else math.inf


def _step_violations(case: Case, steps_frame: pd.DataFrame) -> list[Violation]:
    """dt > 0 and dt <= the CFL limit, both as the solver reported it (cfl_dt) and as
    recomputed here from the max|v| of the step (so a wrong cfl_dt cannot hide a big step)."""
    out: list[Violation] = []
    for _, row in steps_frame.iterrows():
        dt, reported = float(row["dt"]), float(row["cfl_dt"])
        speed = float(row["max_speed"]) if "max_speed" in row else math.nan
        limit = min(reported, cfl_limit(case, speed)) if math.isfinite(speed) else reported
        if not (dt > 0 and math.isfinite(dt)):
            out.append(_violation("cfl", row, dt, limit, f"dt = {dt!r} is not a positive number"))
        elif math.isnan(limit) or dt > limit * (1 + CFL_SLACK):
            out.append(_violation("cfl", row, dt, limit, f"dt = {dt:.6g} s above the CFL limit {limit:.6g} s"))
    return out


def check_run(case: Case, metrics_frame: pd.DataFrame, steps_frame: pd.DataFrame,
              expected_particles: int | None = None) -> list[Violation]:
    """Every violation in a run's metrics (states) and steps tables, in time order.

    `expected_particles` defaults to the count the harness seeds for `case`.
    A run that recorded no state at all is itself a violation.
    """
    expected = seed_particles(case).count if expected_particles is None else expected_particles
    if metrics_frame.empty:
        return [Violation("finite", 0, 0.0, math.nan, 0, "the run recorded no state")]
    found = _state_violations(case, metrics_frame, expected) + _step_violations(case, steps_frame)
    return sorted(found, key=lambda v: (v.time, v.step))


def check_run_folder(folder: str | Path) -> list[Violation]:
    """check_run on a run folder written by runner.run_case (case.json, metrics.csv, steps.csv)."""
    import json

    folder = Path(folder)
    case = Case.model_validate(json.loads((folder / "case.json").read_text(encoding="utf-8")))
    return check_run(case, pd.read_csv(folder / "metrics.csv"), pd.read_csv(folder / "steps.csv"))


# --------------------------------------------------------------------------- in-process


@dataclass
class Watched:
    """What `watch` recorded: a metrics row per state (t = 0, then every step) and a steps row per step."""

    metrics: pd.DataFrame
    steps: pd.DataFrame
    violations: list[Violation]


class StabilityWatcher:
    """Simulation sink: a metrics row for the initial state and after every step, a steps row
    per step whose max_speed is recomputed from the state the step started from."""

    def __init__(self, case: Case):
        self.case = case
        self.states: list[dict[str, Any]] = []
        self.step_rows: list[dict[str, Any]] = []
        self.initial_volume: float | None = None
        self.speed = math.nan  # max|v| of the last measured state

    def _measure(self, sim: Any, after_step: bool) -> None:
        views = metrics.Views.of(sim.solver)
        measured = metrics.measure(self.case, views, self.initial_volume, after_step=after_step).row
        self.initial_volume = measured["volume"] if self.initial_volume is None else self.initial_volume
        self.states.append({"time": sim.time, "step": sim.steps, **measured})
        self.speed = metrics.max_speed(views.velocities)

    def on_output(self, sim: Any, steps: list) -> None:
        if not self.states:
            self._measure(sim, after_step=False)

    def on_step(self, sim: Any, step: Any) -> None:
        self.step_rows.append({**step_row(step.stats), "max_speed": self.speed})
        self._measure(sim, after_step=True)


def watch(solver: Any, case: Case, steps: int, expected_particles: int) -> Watched:
    """Step `solver` up to `steps` times, measuring the state after each step, then check it all.

    Stops early at the case's end time. A solver exception propagates: a
    crash is not a stability violation but a broken run.
    """
    watcher = StabilityWatcher(case)
    Simulation(solver, case, [watcher], max_steps=solver.steps + steps).run()
    frame = pd.DataFrame(watcher.states)
    rows = watcher.step_rows
    steps_frame = pd.DataFrame(rows, columns=None if rows else ["step", "time", "dt", "cfl_dt"])
    return Watched(frame, steps_frame, check_run(case, frame, steps_frame, expected_particles))
