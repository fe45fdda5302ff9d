"""Run several variants of a case in lockstep, repeated, for paired timing ratios.

The generalisation of the threshold report's mode loop to any set of
variants (the alpha x beta points of a threshold map, the scopes of the
small-blob case): within a repeat every variant advances one step in turn,
the order rotates between repeats (timing.interleaved_order), so the load
of a shared machine falls on all variants alike and the ratio of two
variants' costs within one repeat cancels it. Repeat 0 samples the metrics
every output interval; later repeats are for the timings only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .. import timing
from ..cases import LoadedCase
from ..simulation import step_interleaved
from ..solver_api import make_solver
from .runs import SampledRun, SolverFactory, TimedRun


@dataclass
class VariantRuns:
    name: str
    loaded: LoadedCase
    records: list[SampledRun] = field(default_factory=list)

    def costs(self, per: str = "step", stage: str | None = None) -> list[float]:
        """Per run: mean ms per step (`per="step"`), s per simulated second (`"sim_s"`) or per frame
        of `frame` s (`"frame:<seconds>"`); of the whole step or of one stage (ms_<stage> column)."""
        out = []
        for r in self.records:
            column = "total_ms" if stage is None else f"ms_{stage}"
            ms = np.array([row[column] for row in r.steps], dtype=float)
            ms = np.where(np.isfinite(ms), ms, 0.0)  # a stage that did not run in a step cost nothing
            sim = r.steps[-1]["time"] if r.steps else 0.0
            if not r.steps:
                out.append(math.nan)
            elif per == "step":
                out.append(float(ms.mean()))
            elif per == "sim_s":
                out.append(float(ms.sum()) / 1e3 / sim if sim > 0 else math.nan)
            else:
                frame = float(per.split(":", 1)[1])
                out.append(float(ms.sum()) / 1e3 / (sim / frame) if sim > 0 else math.nan)
        return out

    @property
    def sampled(self) -> SampledRun:
        return self.records[0]

    @property
    def triggered_share(self) -> float:
        return float(np.mean([r.triggered_share for r in self.records]))


def run_lockstep(variants: dict[str, LoadedCase], solver: str, threads: int | None, repeats: int,
                 factory: SolverFactory = make_solver, log: Callable[[str], None] | None = None
                 ) -> dict[str, VariantRuns]:
    runs = {name: VariantRuns(name, loaded) for name, loaded in variants.items()}
    names = list(variants)
    for repeat in range(repeats):
        order = timing.interleaved_order(names, repeat)
        timed = {}
        for name in order:
            case = variants[name].case
            timed[name] = TimedRun(variants[name], solver, threads,
                                   None if repeat == 0 else 2 * case.time.end + 1.0, factory)
        step_interleaved({name: timed[name].simulation for name in order}, rotate=False)
        for name in order:
            runs[name].records.append(timed[name].record)
        del timed  # free the solvers before the next repeat builds its own
        if log:
            log(f"report:     repeat {repeat + 1}/{repeats} done")
    return runs


def speedup(mode: VariantRuns, against: VariantRuns, per: str = "step", stage: str | None = None) -> timing.Interval:
    """1 - t_mode/t_against from the per-repeat ratios (paired: same repeat, same machine load)."""
    return timing.speedup(timing.paired_ratio_interval(mode.costs(per, stage), against.costs(per, stage)))


def stage_share(runs: VariantRuns, stage: str) -> float:
    """Median over repeats of one stage's share of the total step time (the most skipping it saves)."""
    shares = [s / t for s, t in zip(runs.costs("sim_s", stage), runs.costs("sim_s")) if t > 0]
    return float(np.median(shares)) if shares else math.nan


def series(record: SampledRun, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(time, value) of one metric over a run's samples after t = 0."""
    t = np.array([s.row["time"] for s in record.samples[1:]], dtype=float)
    v = np.array([s.row.get(column, math.nan) for s in record.samples[1:]], dtype=float)
    return t, v


def max_after(record: SampledRun, column: str, after: float = 0.0, absolute: bool = False) -> float:
    """Largest sampled value at t >= after (t = 0 left out); of |value| with `absolute`."""
    t, v = series(record, column)
    v = np.abs(v) if absolute else v
    keep = (t >= after - 1e-9) & np.isfinite(v)
    return float(v[keep].max()) if keep.any() else math.nan


def time_above(record: SampledRun, column: str, limit: float) -> float:
    """Simulated seconds during which the sampled value was above `limit` (sample-and-hold)."""
    t = np.array([s.row["time"] for s in record.samples], dtype=float)
    v = np.array([s.row.get(column, math.nan) for s in record.samples], dtype=float)
    if len(t) < 2:
        return math.nan
    return float(np.sum(np.diff(t)[v[1:] > limit]))
