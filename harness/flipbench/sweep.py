"""Sweeps: many variants of a case, each a list of `--set` overrides, run once and cached.

A sweep file (YAML, see docs/reports.md and sweeps/) lists *studies*; each
study names a case, the solvers, fixed overrides and *axes*:

    sweep: 1
    name: accuracy_vs_cost
    threads: 1
    studies:
      - name: dam_break
        case: ../cases/dam_break_2d       # relative to the sweep file
        solvers: [cpp]
        set: [time.end=0.3]
        design: star                      # grid: every combination; star: one axis at a time
        axes:
          transfer.scheme: [flip, pic, apic]    # a case key: each value becomes key=value
          resolution:                           # values that are lists of overrides: a bundle
            - [domain.refine=0.5]
            - [domain.refine=1.0, particles_per_cell=8]

Each point's result is cached as `OUT/points/<key>.json`, keyed by the
resolved case hash (it changes with every override), the solver, the solver
version, the overrides and the threads, so a re-run or an interrupted sweep
runs only what is missing (`sweep_cache.py`). Points run on a local process
pool, or on a Dask distributed cluster given its scheduler address
(`sweep_pool.py`). The file format and its errors are `sweep_file.py`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

from . import output
from .cases import CaseError
from .solver_api import solver_version
from .sweep_cache import (
    PlannedPoint,
    clean_stale_work,
    plan,
    plan_point,
    read_cached,
    store_result,
    work_root,
)
from .sweep_file import Point, Sweep, SweepError, load_sweep
from .sweep_pool import PointFn, Progress, dask_results, local_results

__all__ = ["Point", "Sweep", "SweepError", "format_summary", "load_sweep", "plan", "results_table",
           "run_points", "run_sweep", "solver_version"]


@dataclass
class SweepOutcome:
    records: list[dict]  # one per point, in point order; failed points carry "error"
    ran: int  # points computed in this call
    cached: int  # points read from the cache
    failed: int
    invalid: int = 0  # points whose case did not validate (bad input)


def _planned_stream(points: Iterable[Point], out: Path, versions: Callable[[str], str], order: list,
                    records: dict, bar: Progress, counts: dict) -> Iterator[PlannedPoint]:
    """Plan points one by one; cached ones and invalid ones are settled here, the rest yielded."""
    known: dict[str, str] = {}
    queued: set[str] = set()
    for point in points:
        try:
            planned = plan_point(point, versions, known)
        except CaseError as exc:
            slot = f"invalid-{len(order)}"
            order.append(slot)
            records[slot] = {"key": slot, "point": asdict(point), "error": f"bad input: {exc.issues[0]}",
                             "invalid": True}
            counts["invalid"] += 1
            bar.advance(point.describe(), "bad")
            continue
        order.append(planned.key)
        if planned.key in records or planned.key in queued:
            counts["duplicate"] += 1
            continue
        cached = read_cached(out, planned.key)
        if cached is not None:
            records[planned.key] = cached
            counts["cached"] += 1
            bar.advance(point.describe(), "cached")
            continue
        queued.add(planned.key)
        yield planned


def run_points(points: Iterable[Point], out: str | os.PathLike, point_fn: PointFn | None = None, *,
               workers: int | None = None, scheduler: str | None = None, progress: bool = True,
               versions: Callable[[str], str] = solver_version, total: int | None = None) -> SweepOutcome:
    """Run what the cache under `out` lacks; return every point's record in point order.

    Points are validated as they are planned, while earlier points run, so a
    large sweep shows progress at once; a point whose case is bad input is
    recorded as failed (`invalid`), not run. Each finished point is written at
    once (atomically), so an interrupted sweep keeps everything that finished.
    Failed points are reported and not cached, so the next call retries them.
    Point runs write under OUT/work/ and are removed when they end.
    """
    out = Path(out)
    if point_fn is None:
        clean_stale_work(out)
        point_fn = partial(run_point, work=str(work_root(out)))
    if total is None:
        points = list(points)
        total = len(points)
    workers = workers or max(1, os.cpu_count() or 1)
    order: list[str] = []
    records: dict[str, dict] = {}
    counts = {"cached": 0, "invalid": 0, "duplicate": 0}
    failed = ran = 0
    with Progress(total, progress) as bar:
        todo = _planned_stream(points, out, versions, order, records, bar, counts)
        results = (dask_results(todo, point_fn, scheduler) if scheduler
                   else local_results(todo, point_fn, min(workers, max(1, total))))
        for done, result in results:
            ran += 1
            if isinstance(result, BaseException):
                failed += 1
                records[done.key] = {"key": done.key, "point": asdict(done.point),
                                     "error": f"{type(result).__name__}: {result}".split("\n")[0]}
                bar.advance(done.point.describe(), "FAILED")
            else:
                records[done.key] = store_result(out, done, result)
                bar.advance(done.point.describe(), "ok")
        bar.done += counts["duplicate"]
    return SweepOutcome([records[k] for k in order], ran, counts["cached"], failed + counts["invalid"],
                        counts["invalid"])


def run_sweep(sweep: Sweep, out: str | os.PathLike, point_fn: PointFn | None = None, **kwargs) -> SweepOutcome:
    """run_points for a loaded sweep (expanded lazily), then write OUT/results.csv (one row per point)."""
    outcome = run_points(sweep.iter_points(), out, point_fn, total=sweep.count, **kwargs)
    output.write_csv(Path(out) / "results.csv", results_table(outcome.records))
    return outcome


def summary_rows(records: list[dict]) -> list[dict]:
    """Per study and solver: points, ok, failed, and the names of failed case checks."""
    rows: dict[tuple[str, str], dict] = {}
    for record in records:
        point = record["point"]
        row = rows.setdefault((point["study"], point["solver"]),
                              {"study": point["study"], "solver": point["solver"], "points": 0, "ok": 0,
                               "failed": 0, "checks_failed": {}})
        row["points"] += 1
        if "error" in record:
            row["failed"] += 1
            continue
        row["ok"] += 1
        for name in (record.get("result") or {}).get("checks_failed", []) or []:
            row["checks_failed"][name] = row["checks_failed"].get(name, 0) + 1
    return list(rows.values())


def format_summary(records: list[dict]) -> str:
    lines = [f"{'study':<20} {'solver':<7} {'points':>6} {'ok':>5} {'failed':>6}  failed checks (points)"]
    for row in summary_rows(records):
        checks = ", ".join(f"{k} ({v})" for k, v in sorted(row["checks_failed"].items())) or "none"
        lines.append(f"{row['study']:<20} {row['solver']:<7} {row['points']:>6} {row['ok']:>5} "
                     f"{row['failed']:>6}  {checks}")
    return "\n".join(lines)


def results_table(records: list[dict]) -> list[dict]:
    """Flat rows: study, solver, axis labels, then the scalar results."""
    rows = []
    for record in records:
        point = record["point"]
        row: dict[str, Any] = {"study": point["study"], "solver": point["solver"]}
        row.update({axis: value for axis, value in point["labels"]})
        row["overrides"] = " ".join(point["overrides"])
        result = record.get("result") or {}
        row.update({k: v for k, v in result.items() if isinstance(v, (int, float, str, bool)) or v is None})
        row["error"] = record.get("error", "")
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- the default point


def run_point(point: Point, work: str | None = None) -> dict:
    """Run one point (in a folder under `work`, removed after) and return its scalar results."""
    from .report.runs import measure_point  # imported here: workers import only what they run

    return measure_point(point.case, point.solver, list(point.overrides), point.threads, work=work)
