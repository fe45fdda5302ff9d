"""References a run is compared with: experiments, analytic solutions, other solvers' results.

    table = evaluate_references(case, metrics, folder)   # pandas error table
    results = evaluate_reference_checks("runs/dam_break_2d/cpp")  # checks.references

Modules: data (files and provenance), errors (the one error computation),
dam_break (Martin & Moyce, Ritter, Lobovsky), taylor_green (analytic, jax-cfd),
hydrostatic (pressure), registry (name -> evaluator, the check hook),
validation (one run folder against all of them: table, JSON, plot), and the
reference solvers run from a case: openfoam (interFoam), jaxcfd (jax-cfd).
"""

from .data import ReferenceDataMissing, read_reference_csv, reference_dir
from .errors import TABLE_COLUMNS, ErrorRow, error_table, format_error_table
from .registry import (
                       EVALUATORS,
                       evaluate_reference,
                       evaluate_reference_checks,
                       evaluate_references,
                       judge_reference,
                       load_run,
                       reference_names,
)

__all__ = [
    "EVALUATORS", "TABLE_COLUMNS", "ErrorRow", "ReferenceDataMissing", "error_table",
    "evaluate_reference", "evaluate_reference_checks", "evaluate_references",
    "format_error_table", "judge_reference", "load_run", "read_reference_csv", "reference_dir",
    "reference_names",
]
