"""Compare two run folders metric by metric, aligned by output time.

    comparison = compare_runs("runs/dam_break_2d/cpp", "runs/dam_break_2d/python")
    comparison.passed  # False when some |a - b| exceeds its tolerance

Tolerances are absolute, per metrics.csv column: the case's `checks.compare`
(read from RUN_A's case.json), updated by explicit ones (`--tol col=value`).
A metric without a tolerance is reported but cannot fail. Timing columns
are not compared (speed is measured by benchmarks). Where both runs have
NaN (e.g. front_x without a dam) the difference is 0; where only one has,
it is infinite.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import output, run_folder

#: Columns that are not accuracy metrics: alignment keys and timings.
NOT_COMPARED = ("time", "step", "wall_ms_median")


class CompareError(Exception):
    """A run folder cannot be compared (missing files, no common output time, bad tolerance)."""


@dataclass(frozen=True)
class ComparedRun:
    folder: Path
    metrics: pd.DataFrame
    case: dict[str, Any]  # the resolved case (case.json), {} if absent
    summary: dict[str, Any]  # summary.json, {} if absent


@dataclass(frozen=True)
class MetricDiff:
    metric: str
    max_abs_diff: float
    time_of_max: float
    tolerance: float | None
    passed: bool | None  # None: no tolerance for this metric

    @property
    def status(self) -> str:
        return {True: "pass", False: "FAIL", None: "-"}[self.passed]


@dataclass(frozen=True)
class Comparison:
    a: ComparedRun
    b: ComparedRun
    aligned: pd.DataFrame  # long table: time, metric, a, b, diff
    diffs: list[MetricDiff]
    times: int  # output times present in both runs
    only_a: int  # output times of A without a partner in B
    only_b: int

    @property
    def passed(self) -> bool:
        return not any(d.passed is False for d in self.diffs)

    def as_dict(self) -> dict[str, Any]:
        return {
            "run_a": str(self.a.folder), "run_b": str(self.b.folder),
            "case_hash_a": self.a.summary.get("case_hash"), "case_hash_b": self.b.summary.get("case_hash"),
            "solver_a": self.a.summary.get("solver"), "solver_b": self.b.summary.get("solver"),
            "times_compared": self.times, "times_only_a": self.only_a, "times_only_b": self.only_b,
            "passed": self.passed,
            "metrics": {d.metric: {**asdict(d), "status": d.status} for d in self.diffs},
        }


def load_run(folder: str | Path) -> ComparedRun:
    """A completed, consistent run folder (run_folder.inspect), or CompareError saying why not."""
    try:
        info = run_folder.inspect(folder)
    except run_folder.RunFolderBroken as exc:
        raise CompareError(str(exc)) from None
    return ComparedRun(info.folder, info.metrics, info.case, info.summary)


def parse_tolerances(items: list[str]) -> dict[str, float]:
    """`col=value` strings to {col: value}; raise CompareError on a malformed or negative one."""
    out = {}
    for item in items:
        column, sep, raw = item.partition("=")
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not sep or not column.strip() or not value >= 0:
            raise CompareError(f"--tol {item!r}: expected column=value with a value >= 0")
        out[column.strip()] = value
    return out


def _align(a: pd.DataFrame, b: pd.DataFrame, tolerance: float) -> pd.DataFrame:
    """Rows of A and B at the same output time (within `tolerance` seconds), suffixes _a/_b."""
    left = a.sort_values("time").reset_index(drop=True)
    right = b.sort_values("time").reset_index(drop=True).rename(columns={"time": "time_b"})
    merged = pd.merge_asof(left, right, left_on="time", right_on="time_b", direction="nearest",
                           tolerance=tolerance, suffixes=("_a", "_b"))
    return merged[merged["time_b"].notna()].reset_index(drop=True)


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b|, 0 where both are NaN, inf where only one is."""
    diff = np.abs(a - b)
    both = np.isnan(a) & np.isnan(b)
    one = np.isnan(a) ^ np.isnan(b)
    diff[both] = 0.0
    diff[one] = np.inf
    return diff


def _time_tolerance(run: ComparedRun) -> float:
    every = (run.case.get("time") or {}).get("output_every")
    return 1e-6 * every if isinstance(every, (int, float)) and every > 0 else 1e-9


def compare_runs(folder_a: str | Path, folder_b: str | Path,
                 tolerances: dict[str, float] | None = None) -> Comparison:
    """Align A and B by time and measure max |a - b| per shared numeric column."""
    a, b = load_run(folder_a), load_run(folder_b)
    tol = dict((a.case.get("checks") or {}).get("compare") or {})
    tol.update(tolerances or {})
    shared = [c for c in a.metrics.columns if c in b.metrics.columns and c not in NOT_COMPARED
              and pd.api.types.is_numeric_dtype(a.metrics[c]) and pd.api.types.is_numeric_dtype(b.metrics[c])]
    missing = sorted(set(tol) - set(shared))
    if missing:
        raise CompareError(f"no such metric in both runs: {', '.join(missing)} "
                           f"(compared columns: {', '.join(shared)})")
    merged = _align(a.metrics, b.metrics, _time_tolerance(a))
    if merged.empty:
        raise CompareError(f"{a.folder} and {b.folder} share no output time")
    rows, diffs = [], []
    for column in shared:
        va = merged[f"{column}_a"].to_numpy(dtype=float)
        vb = merged[f"{column}_b"].to_numpy(dtype=float)
        diff = _difference(va, vb)
        worst = int(np.argmax(diff))
        limit = tol.get(column)
        passed = None if limit is None else bool(diff[worst] <= limit)
        diffs.append(MetricDiff(column, float(diff[worst]), float(merged["time"][worst]), limit, passed))
        rows.append(pd.DataFrame({"time": merged["time"], "metric": column, "a": va, "b": vb, "diff": diff}))
    aligned = pd.concat(rows, ignore_index=True)
    return Comparison(a, b, aligned, diffs, len(merged), len(a.metrics) - len(merged),
                      len(b.metrics) - len(merged))


def write_comparison(comparison: Comparison, out_dir: str | Path) -> tuple[Path, Path]:
    """compare.csv (long table) and compare.json (per-metric summary) in `out_dir`, atomically."""
    out = Path(out_dir)
    csv_path, json_path = out / "compare.csv", out / "compare.json"
    output.write_csv(csv_path, comparison.aligned)
    output.write_json(json_path, comparison.as_dict())
    return csv_path, json_path


def format_table(comparison: Comparison) -> str:
    diffs = comparison.diffs
    width = max(len(d.metric) for d in diffs)
    lines = [f"  {'metric':<{width}}  {'max |a-b|':>11}  {'at t [s]':>9}  {'tolerance':>10}  status"]
    for d in diffs:
        limit = "-" if d.tolerance is None else f"{d.tolerance:.3g}"
        lines.append(f"  {d.metric:<{width}}  {d.max_abs_diff:>11.4g}  {d.time_of_max:>9.4g}  "
                     f"{limit:>10}  {d.status}")
    return "\n".join(lines)
