"""The CI regression gate: run the gate suite, compare every metric with its committed baseline.

The suite is data, plans/gate.yaml (plans.py validates it; gate_runs.py
runs it, this module holds the rules and the baselines): the stress
cases (cases/stress, full length: they are short) plus short runs of the
main cases, each on both solvers, plus timing ratios measured interleaved
in the same process. Results go to OUT/<entry>/<solver>/
(ordinary run folders) and OUT/timing.json; `--results OUT` re-reads them.

What regresses (each rule one function below):

- **checks** (`check:<name>`, from the case's `checks:`): the case's limit is
  the absolute tolerance. A check that passes in the baseline (or has no
  baseline) regresses when it fails now. A check already failing in the
  baseline is a *known failure*: it regresses only if it gets worse by more
  than KNOWN_FAILURE_SLACK of its limit.
- **compared columns** (`final:<column>` for each column of `checks.compare`):
  the final value must stay within that absolute tolerance of the baseline,
  either way (a changed answer is a changed solver).
- **stability** (stress entries, `stability_violations`): the violations
  of stability.py; more than the baseline has (normally 0) regresses.
- **timing** (`timing:<pair>`): only ratios of two variants measured
  interleaved in this run, never absolute times; the ratio regresses when
  even the low end of its 95 % interval exceeds the baseline ratio by more
  than RATIO_TOLERANCE.

A metric with no baseline is reported as such and is not a failure (but a
failing check still is). A crashed run or unreadable results is exit 2.
`--update` rewrites reference/baselines/<entry>.json and timing.json with
the commit and machine (provenance.py).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from . import output, paths, provenance, run_folder, stability
from .gate_runs import Entry, GateError, TimingPair, threads
from .solver_api import SOLVER_NAMES

ROOT = paths.project_root()
DEFAULT_BASELINES = ROOT / "reference" / "baselines"
BASELINE_VERSION = 1
SOLVERS = SOLVER_NAMES
#: A known failure (failing in the baseline too) regresses past baseline + this share of its limit.
KNOWN_FAILURE_SLACK = 0.1
#: A timing ratio regresses when its interval's low end exceeds baseline * (1 + this).
RATIO_TOLERANCE = 0.25


# --------------------------------------------------------------------------- metrics of one run


@dataclass(frozen=True)
class Value:
    """One gated number: its value and the limit or tolerance the case gives it."""

    value: float
    limit: float | None = None  # checks: the case's bound
    tolerance: float | None = None  # final columns: allowed |change| from the baseline

    def as_dict(self) -> dict[str, Any]:
        return {"value": self.value, "limit": self.limit, "tolerance": self.tolerance}


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def run_metrics(folder: Path, stress: bool) -> dict[str, Value]:
    """The gated metrics of one run folder (summary.json, metrics.csv, case.json)."""
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    found: dict[str, Value] = {}
    for check in summary.get("checks", []):
        if check.get("passed") is None:
            continue  # not evaluated here: nothing to gate
        limit = 0.0 if check["limit"] == "exact" else _number(check["limit"])
        value = _number(check["value"])
        if check["passed"] is False and not value > limit:
            value = math.nan  # failed without a usable value (e.g. missing data)
        found[f"check:{check['name']}"] = Value(value, limit=limit)
    final = summary.get("final_metrics", {})
    case = json.loads((folder / "case.json").read_text(encoding="utf-8"))
    for column, tolerance in case.get("checks", {}).get("compare", {}).items():
        found[f"final:{column}"] = Value(_number(final.get(column)), tolerance=float(tolerance))
    if stress:
        found["stability_violations"] = Value(float(len(stability.check_run_folder(folder))), limit=0.0)
    return found


# --------------------------------------------------------------------------- comparison rules


@dataclass(frozen=True)
class Finding:
    entry: str
    solver: str
    metric: str
    kind: str  # ok | regression | known_failure | no_baseline | broken | note
    baseline: float | None
    current: float | None
    tolerance: str
    note: str = ""

    def line(self) -> str:
        if self.kind == "note":
            return f"note: {self.entry} {self.solver}: {self.note}"
        head = {"regression": "REGRESSION", "known_failure": "known failure", "no_baseline": "no baseline",
                "broken": "BROKEN", "ok": "ok"}[self.kind]
        text = (f"{head}: {self.entry} {self.solver} {self.metric}: baseline {_fmt(self.baseline)}, "
                f"current {_fmt(self.current)}, tolerance {self.tolerance}")
        return text + (f" ({self.note})" if self.note else "")


def _fmt(value: float | None) -> str:
    return "none" if value is None else f"{value:.6g}"


def _judge_bound(entry: str, solver: str, metric: str, current: Value, base: dict | None) -> Finding:
    """Lower is better, `current.limit` the case's absolute bound (checks, stability)."""
    limit = current.limit if current.limit is not None else 0.0
    tolerance = f"<= {limit:.6g}"
    value = current.value
    base_value = None if base is None else base.get("value")
    base_value = None if base_value is None else float(base_value)
    passes = value <= limit  # NaN fails
    if passes:
        kind = "ok" if base is not None else "no_baseline"
        return Finding(entry, solver, metric, kind, base_value, value, tolerance)
    if base_value is None or base_value <= limit:
        note = "no baseline; the case's limit applies" if base is None else "passed in the baseline"
        return Finding(entry, solver, metric, "regression", base_value, value, tolerance, note)
    allowed = base_value + KNOWN_FAILURE_SLACK * abs(limit)
    if value <= allowed:
        return Finding(entry, solver, metric, "known_failure", base_value, value, tolerance,
                       "failing in the baseline too")
    return Finding(entry, solver, metric, "regression", base_value, value, f"<= {allowed:.6g}",
                   "a known failure got worse")


def _judge_final(entry: str, solver: str, metric: str, current: Value, base: dict | None) -> Finding:
    """Two-sided: |current - baseline| <= the case's compare tolerance."""
    tolerance = f"+-{current.tolerance:.6g}"
    if base is None or base.get("value") is None:
        return Finding(entry, solver, metric, "no_baseline", None, current.value, tolerance)
    base_value = float(base["value"])
    same = abs(current.value - base_value) <= current.tolerance or (
        math.isnan(current.value) and math.isnan(base_value))
    return Finding(entry, solver, metric, "ok" if same else "regression", base_value, current.value, tolerance)


def judge_metric(entry: str, solver: str, metric: str, current: Value, base: dict | None) -> Finding:
    if metric.startswith("final:"):
        return _judge_final(entry, solver, metric, current, base)
    return _judge_bound(entry, solver, metric, current, base)


def judge_ratio(pair: str, solver: str, current: dict, base: dict | None) -> Finding:
    """Timing ratio: regression only when even its interval's low end is past baseline*(1+tol)."""
    metric = f"timing:{pair}"
    value, low = current.get("ratio"), current.get("low")
    if base is None or base.get("ratio") is None:
        return Finding(pair, solver, metric, "no_baseline", None, value, f"x{1 + RATIO_TOLERANCE:g}")
    allowed = float(base["ratio"]) * (1 + RATIO_TOLERANCE)
    tolerance = f"interval low <= {allowed:.4g}"
    if value is None or not math.isfinite(value):
        return Finding(pair, solver, metric, "regression", base["ratio"], value, tolerance, "not measured")
    kind = "regression" if low > allowed else "ok"
    return Finding(pair, solver, metric, kind, float(base["ratio"]), value, tolerance,
                   f"95 % interval [{low:.4g}, {current.get('high'):.4g}]")


# --------------------------------------------------------------------------- reading results


@dataclass
class Collected:
    """Current metrics per (entry, solver), timing ratios, and broken runs."""

    metrics: dict[tuple[str, str], dict[str, Value]] = field(default_factory=dict)
    ratios: dict[tuple[str, str], dict[str, Any]] = field(default_factory=dict)
    broken: list[Finding] = field(default_factory=list)
    case_hashes: dict[str, str] = field(default_factory=dict)


def _broken(entry: str, solver: str, why: str) -> Finding:
    return Finding(entry, solver, "run", "broken", None, None, "completed", why)


def collect(results: Path, entries: list[Entry], pairs: list[TimingPair]) -> Collected:
    """Read OUT/<entry>/<solver>/ and OUT/timing.json; a missing or crashed run is broken."""
    got = Collected()
    for entry in entries:
        for solver in SOLVERS:
            folder = results / entry.name / solver
            try:
                info = run_folder.inspect(folder)
            except run_folder.RunFolderBroken as exc:
                got.broken.append(_broken(entry.name, solver, str(exc)))
                continue
            got.case_hashes[entry.name] = info.summary.get("case_hash", "")
            try:
                got.metrics[(entry.name, solver)] = run_metrics(folder, entry.stress)
            except (OSError, ValueError, KeyError, TypeError, AttributeError, pd.errors.ParserError) as exc:
                got.broken.append(_broken(entry.name, solver, f"unreadable run folder {folder}: {exc}"))
    if pairs:
        _collect_timing(results / "timing.json", pairs, got)
    return got


def _collect_timing(path: Path, pairs: list[TimingPair], got: Collected) -> None:
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))["pairs"]
        if not isinstance(stored, dict):
            raise TypeError("`pairs` is not an object")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        got.broken.append(_broken("timing", "-", f"no readable {path}: {exc}"))
        return
    for pair in pairs:
        for solver in SOLVERS:
            per_pair = stored.get(pair.name)
            measured = per_pair.get(solver) if isinstance(per_pair, dict) else None
            if not isinstance(measured, dict) or "error" in measured or not all(
                    isinstance(measured.get(k), (int, float)) for k in ("ratio", "low", "high")):
                why = measured.get("error") if isinstance(measured, dict) and "error" in measured \
                    else "not measured"
                got.broken.append(_broken(pair.name, solver, f"timing failed: {why}"))
            else:
                got.ratios[(pair.name, solver)] = measured


# --------------------------------------------------------------------------- baselines


def _baseline_file(folder: Path, name: str) -> Path:
    return folder / f"{name}.json"


def read_baseline(folder: Path, name: str) -> dict | None:
    """A committed baseline, or None when there is none; an unreadable one is bad input."""
    path = _baseline_file(folder, name)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise GateError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("baseline_version") != BASELINE_VERSION:
        raise GateError(f"{path}: not a flipbench baseline (baseline_version {BASELINE_VERSION})")
    return data


def judge_against_baselines(got: Collected, baselines: Path, entries: list[Entry], pairs: list[TimingPair]) -> list[Finding]:
    """Every finding: broken runs first, then each metric of each run against its baseline."""
    findings = list(got.broken)
    for entry in entries:
        base = read_baseline(baselines, entry.name)
        for solver in SOLVERS:
            current = got.metrics.get((entry.name, solver))
            if current is None:
                continue
            stored = {} if base is None else base.get("solvers", {}).get(solver, {}).get("metrics", {})
            for metric, value in current.items():
                findings.append(judge_metric(entry.name, solver, metric, value, stored.get(metric)))
        if base is not None and got.case_hashes.get(entry.name) not in (None, base.get("case_hash")):
            findings.append(Finding(entry.name, "-", "case_hash", "note", None, None, "-",
                                    "the baseline was made from a different case or overrides "
                                    "(flipbench gate --update after an intended change)"))
    timing_base = read_baseline(baselines, "timing") if pairs else None
    for pair in pairs:
        for solver in SOLVERS:
            if (pair.name, solver) in got.ratios:
                stored = None if timing_base is None else timing_base["pairs"].get(pair.name, {}).get(solver)
                findings.append(judge_ratio(pair.name, solver, got.ratios[(pair.name, solver)], stored))
    return findings


def update_baselines(got: Collected, baselines: Path, entries: list[Entry], pairs: list[TimingPair],
                     overrides: list[str]) -> list[Path]:
    """Rewrite the baselines of `entries` (and timing.json) from `got`; return the files written."""
    stamp = provenance.collect(threads())
    written = []
    for entry in entries:
        solvers = {solver: {"metrics": {k: v.as_dict() for k, v in got.metrics[(entry.name, solver)].items()}}
                   for solver in SOLVERS if (entry.name, solver) in got.metrics}
        data = {"baseline_version": BASELINE_VERSION, "entry": entry.name, "case": entry.case,
                "overrides": [*entry.overrides, *overrides], "case_hash": got.case_hashes.get(entry.name),
                "provenance": stamp, "solvers": solvers}
        output.write_json(_baseline_file(baselines, entry.name), data)
        written.append(_baseline_file(baselines, entry.name))
    if pairs:
        old = read_baseline(baselines, "timing") or {"pairs": {}}
        merged = {**old["pairs"]}
        for pair in pairs:
            merged[pair.name] = {s: got.ratios[(pair.name, s)] for s in SOLVERS if (pair.name, s) in got.ratios}
        output.write_json(_baseline_file(baselines, "timing"),
                          {"baseline_version": BASELINE_VERSION, "provenance": stamp, "pairs": merged})
        written.append(_baseline_file(baselines, "timing"))
    return written
