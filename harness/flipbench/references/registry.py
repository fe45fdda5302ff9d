"""Reference name (schema.ReferenceName) -> evaluator, and the `checks.references` gate.

An evaluator takes (case, metrics table, run folder) and returns ErrorRows;
it returns [] when the reference does not apply to the case. Every name is
registered with the run loop's check registry (checks.register_reference),
so `flipbench run` and the gate evaluate `checks.references` with the same
numbers as `flipbench validate` and the validation tier.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from .. import checks
from ..schema import Case, ReferenceCheck
from . import dam_break, hydrostatic, taylor_green
from .data import ReferenceDataMissing
from .errors import ErrorRow, error_table

Evaluator = Callable[[Case, pd.DataFrame, "Path | None"], list[ErrorRow]]


def _metrics_only(fn: Callable[[Case, pd.DataFrame], list[ErrorRow]]) -> Evaluator:
    return lambda case, metrics, folder: fn(case, metrics)


EVALUATORS: dict[str, Evaluator] = {
    "martin_moyce_1952_front": _metrics_only(dam_break.martin_moyce_front),
    "martin_moyce_1952_height": _metrics_only(dam_break.martin_moyce_height),
    "ritter_front": _metrics_only(dam_break.ritter_front),
    "lobovsky_2014_levels": _metrics_only(dam_break.lobovsky_levels),
    "taylor_green_energy": _metrics_only(taylor_green.taylor_green_energy),
    "jaxcfd_taylor_green_energy": _metrics_only(taylor_green.jaxcfd_taylor_green_energy),
    "hydrostatic_pressure": lambda case, metrics, folder: hydrostatic.hydrostatic_pressure(case, folder),
}
#: Evaluated only when the case's checks.references names them (they need a case-specific setup).
ON_REQUEST = ("hydrostatic_pressure",)


def reference_names(case: Case) -> list[str]:
    """The references `validate` reports for this case: all that apply, plus those it checks."""
    names = [n for n in EVALUATORS if n not in ON_REQUEST or n in case.checks.references]
    return names


def evaluate_reference(name: str, case: Case, metrics: pd.DataFrame,
                       folder: Path | None = None) -> list[ErrorRow]:
    """Rows of one reference; a missing stored file gives one row with 0 points that says so."""
    try:
        return EVALUATORS[name](case, metrics, folder)
    except ReferenceDataMissing as exc:
        return [ErrorRow(name, str(exc), math.nan, math.nan, math.nan, 0, math.nan, math.nan, "-")]


def evaluate_references(case: Case, metrics: pd.DataFrame, folder: Path | None = None) -> pd.DataFrame:
    """The error table of every reference that applies to the case."""
    rows = []
    for name in reference_names(case):
        rows.extend(evaluate_reference(name, case, metrics, folder))
    return error_table(rows)


def judge_reference(name: str, rows: list[ErrorRow], spec: ReferenceCheck) -> checks.CheckResult:
    """Pass if every checked row has points, rms <= rms_max and (if given) max <= max_max.

    A reference that does not apply to the case (e.g. Martin & Moyce tolerances inherited through
    `base:` by a variant with an obstacle) is reported as not evaluated (passed = None).
    """
    checked = [r for r in rows if r.checked]
    label = f"reference:{name}"
    if not checked:
        return checks.CheckResult(label, None, None, spec.rms_max, "does not apply to this case")
    failures, worst_rms = [], -math.inf
    for row in checked:
        ok_rms = row.points > 0 and math.isfinite(row.rms) and row.rms <= spec.rms_max
        ok_max = spec.max_max is None or (math.isfinite(row.max) and row.max <= spec.max_max)
        worst_rms = max(worst_rms, row.rms) if math.isfinite(row.rms) else math.inf
        if not (ok_rms and ok_max):
            failures.append(row.metric)
    limits = f"rms <= {spec.rms_max:g}" + ("" if spec.max_max is None else f", max <= {spec.max_max:g}")
    detail = "; ".join(f"{r.metric}: rms {r.rms:.4g} max {r.max:.4g} ({r.points} pts)" if r.points else
                       f"{r.metric}: no data point within the run (it ends before the reference data start)"
                       for r in checked)
    if failures:
        detail = f"failed {', '.join(failures)} ({limits}): {detail}"
    else:
        detail = f"{detail} ({limits})"
    return checks.CheckResult(label, not failures, worst_rms, spec.rms_max, detail)


def _check_hook(name: str) -> checks.ReferenceFn:
    def evaluate(ctx: checks.CheckContext, spec: ReferenceCheck) -> checks.CheckResult:
        return judge_reference(name, evaluate_reference(name, ctx.case, ctx.metrics, ctx.folder), spec)
    evaluate.__name__ = f"reference_{name}"
    return evaluate


for _name in EVALUATORS:
    checks.register_reference(_name)(_check_hook(_name))


# --------------------------------------------------------------------------- run folders


def load_run(run_dir: str | Path) -> tuple[Case, pd.DataFrame]:
    """The case (case.json) and metrics.csv of a run folder DIR/<case>/<solver>/."""
    folder = Path(run_dir)
    metrics_file, case_file = folder / "metrics.csv", folder / "case.json"
    for required in (metrics_file, case_file):
        if not required.is_file():
            raise FileNotFoundError(f"{required} not found: is {folder} a run folder?")
    case = Case.model_validate(json.loads(case_file.read_text(encoding="utf-8")))
    return case, pd.read_csv(metrics_file)


def evaluate_reference_checks(run_dir: str | Path, case: Case | None = None) -> list[checks.CheckResult]:
    """Judge the case's checks.references on a run folder (the case defaults to its case.json)."""
    stored, metrics = load_run(run_dir)
    case = case or stored
    return [judge_reference(name, evaluate_reference(name, case, metrics, Path(run_dir)), spec)
            for name, spec in case.checks.references.items()]
