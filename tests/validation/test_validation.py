"""Validation tier: each case against its references, per solver, with the case's own tolerances.

One test per (case, variant, solver, metric, tolerance); the tolerance is read
from the case file's checks (checks.references, and velocity_max for the
still tank), exactly what the gate enforces. Run: pytest -m validate tests/validation
"""

from __future__ import annotations

import pandas as pd
import pytest
from flipbench import checks
from flipbench.references import evaluate_reference, format_error_table, judge_reference
from flipbench.references.errors import error_table
from flipbench.references.validation import validate_run_folder
from tier import TIER_RUNS, RunCache, TierRun, run_cache

pytestmark = pytest.mark.validate

#: Non-reference checks that are part of a case's validation (the still tank's stillness).
STILLNESS_CHECKS = ("velocity_max",)


def _cases():
    """(tier run, solver, metric, tolerance) for every tolerance the case files give."""
    params = []
    for tier in TIER_RUNS:
        case = tier.load().case
        for solver in case.solvers:
            for name, spec in case.checks.references.items():
                limit = f"rms<={spec.rms_max:g}" + ("" if spec.max_max is None else f",max<={spec.max_max:g}")
                marks = [pytest.mark.xfail(strict=True, raises=AssertionError, reason=tier.why)] if name in tier.exceeds else []
                params.append(pytest.param(tier, solver, name, spec, marks=marks,
                                           id=f"{tier.case}-{tier.variant}-{solver}-{name}-{limit}"))
            for name in STILLNESS_CHECKS:
                limit = getattr(case.checks, name)
                if limit is not None:
                    params.append(pytest.param(tier, solver, name, limit,
                                               id=f"{tier.case}-{tier.variant}-{solver}-{name}<={limit:g}"))
    return params


@pytest.fixture(scope="session")
def tier_runs(tmp_path_factory) -> RunCache:
    return run_cache(tmp_path_factory)


@pytest.mark.parametrize("tier, solver, metric, tolerance", _cases())
def test_case_matches_its_reference_within_the_case_tolerance(tier: TierRun, solver, metric, tolerance,
                                                              tier_runs):
    folder = tier_runs.folder(tier, solver)
    case = tier.load().case
    metrics = pd.read_csv(folder / "metrics.csv")
    if metric in STILLNESS_CHECKS:
        result = checks.CHECKS[metric](checks.CheckContext(case, metrics, folder))
        assert result.passed, result.detail
        return
    validate_run_folder(folder, case, metrics)  # leaves validation.json and .png in the folder
    rows = evaluate_reference(metric, case, metrics, folder)
    result = judge_reference(metric, rows, tolerance)
    assert result.passed, f"{result.detail}\n{format_error_table(error_table(rows))}"
