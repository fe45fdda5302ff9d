"""What `flipbench report` runs: the full profile (about 4 min on 2 idle cores) and --quick (~1 min, CI).

The profiles are data: reports/<name>/profile.yaml, a named list of sections
with their runs (validated by plans.ProfilePlan, file:line errors); this
module turns one into the sections' run specs. A new profile is a new file.

Threads: both profiles time the C++ solver on one thread, so a step's time
does not depend on whether sibling OpenMP threads were descheduled by other
jobs on a small shared machine; thread scaling is measured separately
(`tox -e bench`).

Each section lists specs for both solvers; the report keeps those whose
solver is importable and says which it dropped. The Python solver runs
smaller variants of the cases (said in the tables' `variant` column): it is
about 30x slower than C++, and the threshold comparison needs many runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .. import paths, plans
from .convergence import ConvergenceSpec
from .plan import PROFILE_FILE
from .stages import StageSpec
from .threshold import ThresholdSpec

ROOT = paths.project_root()
CASES = ROOT / "cases"
SWEEPS = ROOT / "sweeps"
REPORTS = ROOT / "reports"


@dataclass(frozen=True)
class RenderSpec:
    case: str
    solver: str
    overrides: tuple[str, ...] = ()
    times: tuple[float, ...] = (0.0, 0.25, 0.5)
    variant: str = "as in the case file"


@dataclass(frozen=True)
class Profile:
    name: str
    threshold: tuple[ThresholdSpec, ...]
    stages: tuple[StageSpec, ...]
    sweep_file: Path
    renders: tuple[RenderSpec, ...]
    sweep_workers: int = 1  # points side by side would disturb each other's wall times
    main_case: str = "dense_blob"  # the headline's case (its C++ threshold run)
    notes: tuple[str, ...] = field(default_factory=tuple)
    convergence: tuple[ConvergenceSpec, ...] = ()  # grid-convergence studies


def _case_path(name: str) -> str:
    return str(CASES / name)


def load_profile(name: str, path: Path | None = None) -> Profile:
    """The profile `reports/<name>/profile.yaml` (validated by plans.ProfilePlan) as run specs."""
    plan = plans.load_profile_plan(path or REPORTS / name / PROFILE_FILE)
    s = plan.sections
    return Profile(
        name=plan.name,
        threshold=tuple(ThresholdSpec(_case_path(r.case), r.solver, tuple(r.set), r.variant, repeats=r.repeats,
                                      threads=r.threads) for r in s.threshold),
        stages=tuple(StageSpec(_case_path(r.case), r.solver, tuple(r.set), r.variant, steps=r.steps,
                               warmup=r.warmup, threads=r.threads) for r in s.stages),
        sweep_file=ROOT / s.accuracy_vs_cost,
        renders=tuple(RenderSpec(_case_path(r.case), r.solver, tuple(r.set), tuple(r.times), r.variant)
                      for r in s.renders),
        sweep_workers=s.sweep_workers,
        main_case=plan.main_case,
        notes=tuple(plan.notes),
        convergence=tuple(ConvergenceSpec(_case_path(r.case), r.solver, tuple(r.refinements),
                                          overrides=ConvergenceSpec.overrides + tuple(r.set), threads=r.threads)
                          for r in s.convergence),
    )
