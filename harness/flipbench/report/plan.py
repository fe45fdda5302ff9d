"""Report plans: `reports/<name>/plan.yaml`, what one committed report runs, as validated data.

A plan names either a built-in profile (`profile: NAME`, any reports/NAME/
holding a profile.yaml, now quick and full: the threshold / stage /
accuracy-vs-cost report) or the sections of the thesis report (`table4`, `threshold_map`, `small_blob`). Case paths are relative to
the plan file. Bad plans are refused before anything runs, one line per
problem with file:line:col, the same way case files are (cases.CaseError).

The loader and the error positions are the project's plan machinery
(flipbench.plans.load_yaml_model); this module holds the report plan's
model and its checks across fields.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from .. import paths
from ..case_yaml import CaseError, CaseIssue, Mark, mark_for
from ..plans import Name, Overrides, PlanModel, Solver, load_yaml_model
from ..vocabulary import ANY_SOLVER_NAMES

AnySolver = Literal[ANY_SOLVER_NAMES]  # type: ignore[valid-type] - flipbench's solvers and the peers

PLAN_FILE = "plan.yaml"
PROFILE_FILE = "profile.yaml"
REPORTS = paths.project_root() / "reports"
#: The built-in profiles: every reports/<name>/ that holds a profile.yaml (quick, full).
PROFILE_NAMES = tuple(sorted(p.parent.name for p in REPORTS.glob(f"*/{PROFILE_FILE}")))
Profile = Literal[PROFILE_NAMES]  # type: ignore[valid-type] - read from the files, as the solvers from the registry

Mode = Literal["off", "always", "adaptive"]

class Frame(PlanModel):
    name: Name = Field(description="Label of this frame definition in the tables.")
    description: str = Field(description="What a frame is under these settings, in words.")
    overrides: Overrides = Field(default_factory=list, description="--set overrides that define it.")


class Table4(PlanModel):
    case: str = Field(description="Case folder, relative to the plan file.")
    solver: Solver = Field("cpp", description="Solver timed.")
    overrides: Overrides = Field(default_factory=list, description="Overrides common to every run.")
    modes: list[Mode] = Field(["off", "always", "adaptive"], min_length=2, description="Modes compared.")
    threads: list[Annotated[int, Field(ge=1, le=256)]] = Field([1, 2], min_length=1,
                                                               description="C++ thread counts timed.")
    repeats: Annotated[int, Field(ge=6, le=100)] = Field(6, description="Interleaved repeats (>= 6 for a "
                                                                        "95 % order-statistic interval).")
    frames: list[Frame] = Field(min_length=1, description="Frame definitions, each timed separately.")


class MapCase(PlanModel):
    case: str = Field(description="Case folder, relative to the plan file.")
    label: Name = Field(description="Short name in tables and figures.")
    solver: Solver = "cpp"
    overrides: Overrides = Field(default_factory=list, description="The variant swept (end time, grid).")
    variant: str = Field("as in the case file", description="What the overrides change, in words.")
    repeats: Annotated[int, Field(ge=1, le=100)] = Field(3, description="Interleaved repeats per point.")
    threads: Annotated[int, Field(ge=1, le=256)] | None = Field(1, description="C++ threads.")
    check_full_resolution: bool = Field(False, description="Also run `always` without the overrides' "
                                        "domain.refine, to say whether the coarsened grid changes max rho/rho0.")


class ThresholdMap(PlanModel):
    alpha: list[Annotated[float, Field(gt=0, le=100)]] = Field(min_length=1, description="alpha values.")
    beta: list[Annotated[float, Field(ge=0, le=100)]] = Field(min_length=1, description="beta values.")
    cases: list[MapCase] = Field(min_length=1, description="Scenes swept.")
    settle_time: Annotated[float, Field(ge=0)] = Field(
        0.2, description="Best point: the largest speed-up whose max rho/rho0 after this time [s] ...")
    density_limit: Annotated[float, Field(gt=1)] = Field(1.1, description="... stays at or below this.")
    p99_margin: Annotated[float, Field(ge=0, le=1)] = Field(
        0.02, description="Second best point: the largest speed-up whose p99 rho/rho0 after settle_time "
        "stays within this of always's.")
    thesis_point: tuple[float, float] = Field((1.2, 0.0), description="(alpha, beta) marked as the "
                                                                      "thesis's point in the figure.")


class SmallBlob(PlanModel):
    case: str = Field(description="Case folder, relative to the plan file.")
    solver: Solver = "cpp"
    overrides: Overrides = Field(default_factory=list)
    repeats: Annotated[int, Field(ge=1, le=100)] = 6
    threads: Annotated[int, Field(ge=1, le=256)] | None = 1


class ComparedCase(PlanModel):
    case: str = Field(description="Case folder, relative to the plan file.")
    label: Name = Field(description="Short name in tables.")
    overrides: Overrides = Field(default_factory=list, description="Overrides of every run (end time...).")


class SolversCompared(PlanModel):
    cases: list[ComparedCase] = Field(min_length=1, description="Scenes compared.")
    solvers: list[AnySolver] = Field(list(ANY_SOLVER_NAMES), min_length=1,
                               description="Registry names; unavailable ones are listed as skipped.")
    refine: list[Annotated[float, Field(gt=0, le=16)]] = Field([0.25, 0.5], min_length=1,
                                                               description="domain.refine values.")
    repeats: Annotated[int, Field(ge=1, le=20)] = Field(2, description="Interleaved repeats per solver.")
    threads: Annotated[int, Field(ge=1, le=256)] | None = Field(2, description="Threads per run.")
    openfoam: bool = Field(True, description="Also run interFoam on the same grid when installed.")


class ReportPlan(PlanModel):
    schema_: Literal[1] = Field(alias="schema", description="Plan file version.")
    name: Name = Field(description="The report's name: reports/<name>/.")
    title: str = Field(description="First heading of report.md.")
    profile: Profile | None = Field(None, description="A built-in profile report: reports/<profile>/profile.yaml.")
    table4: Table4 | None = None
    threshold_map: ThresholdMap | None = None
    small_blob: SmallBlob | None = None
    solvers_compared: SolversCompared | None = None
    notes: list[str] = Field(default_factory=list, description="Paragraphs printed under the title.")


@dataclass(frozen=True)
class LoadedPlan:
    plan: ReportPlan
    path: Path  # the plan.yaml

    def case_path(self, relative: str) -> str:
        return str((self.path.parent / relative).resolve())


def resolve_plan(name_or_path: str | os.PathLike) -> Path:
    """`thesis` -> reports/thesis/plan.yaml; a folder -> its plan.yaml; a file as given."""
    given = Path(name_or_path)
    if given.is_file():
        return given
    if given.is_dir():
        return given / PLAN_FILE
    return REPORTS / str(name_or_path) / PLAN_FILE


def load_plan(name_or_path: str | os.PathLike) -> LoadedPlan:
    """Read and validate a plan; raise cases.CaseError (one line per problem, file:line:col)."""
    path = resolve_plan(name_or_path)
    if not path.is_file():
        known = ", ".join(sorted(p.parent.name for p in REPORTS.glob(f"*/{PLAN_FILE}")))
        raise CaseError([CaseIssue(Mark(str(path), 1, 1), (), f"no such report plan (known: {known})")])
    plan, marks = load_yaml_model(path, ReportPlan, "report plan")
    issues = _cross_issues(plan, path, marks)
    if issues:
        raise CaseError(issues)
    return LoadedPlan(plan, path)


SECTIONS = ("table4", "threshold_map", "small_blob", "solvers_compared")  # a thesis-style plan's sections


def _cross_issues(plan: ReportPlan, path: Path, marks) -> list[CaseIssue]:
    """A plan is a profile or has thesis sections, not both; every case folder it names exists."""
    issues = []
    sections = [s for s in SECTIONS if getattr(plan, s) is not None]
    if (plan.profile is None) == (not sections):
        issues.append(CaseIssue(mark_for(marks, ()), (), "give either 'profile' or thesis sections "
                                f"({', '.join(SECTIONS)}), not both or neither"))
    if plan.name != path.parent.name and path.name == PLAN_FILE:
        issues.append(CaseIssue(mark_for(marks, ("name",)), ("name",),
                                f"must equal the folder name '{path.parent.name}'"))
    named = []
    if plan.table4:
        named.append((("table4", "case"), plan.table4.case))
    if plan.small_blob:
        named.append((("small_blob", "case"), plan.small_blob.case))
    if plan.solvers_compared:
        named += [(("solvers_compared", "cases", i, "case"), c.case)
                  for i, c in enumerate(plan.solvers_compared.cases)]
    if plan.threshold_map:
        named += [(("threshold_map", "cases", i, "case"), c.case) for i, c in enumerate(plan.threshold_map.cases)]
    for where, relative in named:
        if not (path.parent / relative / "case.yaml").is_file():
            issues.append(CaseIssue(mark_for(marks, where), where, f"no case.yaml in {relative}"))
    return issues
