"""Run plans as data: what the gate suite and the validation tier run, as validated YAML.

    suite = load_gate_plan()            # plans/gate.yaml
    tier = load_validation_plan()       # plans/validation.yaml

Each plan is one pydantic model; a bad plan is refused before anything
runs with one line per problem naming file:line:col and the key, the way
case files are (the YAML position machinery of case_yaml.py). Case paths are
relative to the repository root (the gate's baselines record them so).
`load_yaml_model` is the loader every plan kind uses (report plans:
report/plan.py; sweep files: sweep_file.py), `validate_model` validates a
part of a file (a sweep's axis value) with the same positions.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import paths
from .case_validation import issue_from_pydantic
from .case_yaml import CaseError, CaseIssue, FieldPath, Mark, mark_for, parse_yaml
from .cases import read_case_bytes
from .vocabulary import SOLVER_NAMES

ROOT = paths.project_root()
PLANS = ROOT / "plans"
GATE_PLAN = PLANS / "gate.yaml"
VALIDATION_PLAN = PLANS / "validation.yaml"

Model = TypeVar("Model", bound=BaseModel)
Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_\-]+$")]
Label = Annotated[str, Field(pattern=r"^[A-Za-z0-9_\-][A-Za-z0-9_.\-]*$")]  # a folder name, not a path
Overrides = list[Annotated[str, Field(pattern=r"^[^=\s][^=]*=.*$")]]  # KEY=VALUE, as --set and sweeps
Solver = Literal[SOLVER_NAMES]  # type: ignore[valid-type] - the registry's solvers (peers aside)


class PlanModel(BaseModel):
    """Base of every plan section: unknown keys are errors, and a loaded plan is not changed."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


# --------------------------------------------------------------------------- the gate


class GateEntry(PlanModel):
    name: Name = Field(description="Names the entry's runs OUT/<name>/<solver>/ and its baseline file.")
    case: str = Field(description="case.yaml, relative to the repository root.")
    set: Overrides = Field(default_factory=list, description="--set overrides of this entry, in order.")
    stress: bool = Field(False, description="A stress case: its stability violations are gated too.")


class GateTiming(PlanModel):
    name: Name = Field(description="The ratio's name in timing.json.")
    case: str = Field(description="case.yaml, relative to the repository root.")
    set: Overrides = Field(default_factory=list, description="Overrides of both variants.")
    numerator: Overrides = Field(description="Overrides of the variant whose median step time is on top.")
    denominator: Overrides = Field(description="... and of the one below.")
    steps: Annotated[int, Field(ge=1, le=10000)] = Field(description="Interleaved steps of each variant.")
    warmup: Annotated[int, Field(ge=0, le=1000)] = Field(3, description="Steps left out of the medians.")


class GatePlan(PlanModel):
    plan: Literal["gate"] = Field(description="The plan kind.")
    schema_: Literal[1] = Field(alias="schema", description="Plan file version.")
    threads: Annotated[int, Field(ge=1, le=256)] = Field(
        1, description="Threads per solver: one, so two solvers' runs never fight over the cores.")
    entries: list[GateEntry] = Field(min_length=1, description="Cases run on every solver.")
    timing: list[GateTiming] = Field(default_factory=list, description="Interleaved timing ratios.")


# --------------------------------------------------------------------------- the validation tier


class TierRun(PlanModel):
    case: Name = Field(description="Case folder name under cases/.")
    variant: Label = Field(description="Label in the test id and the run folder.")
    set: Overrides = Field(default_factory=list, description="--set overrides (after `common`).")
    why_coarser: str = Field("", description="Why this variant differs from the case file.")
    exceeds: list[str] = Field(default_factory=list, description=(
        "References this variant is known to miss the case tolerance on: the tier asserts "
        "that it does miss (strict xfail), so an improvement is noticed too."))
    why: str = Field("", description="The measured reason for `exceeds`.")


class ValidationPlan(PlanModel):
    plan: Literal["validation"] = Field(description="The plan kind.")
    schema_: Literal[1] = Field(alias="schema", description="Plan file version.")
    common: Overrides = Field(default_factory=list, description="Overrides of every run.")
    runs: list[TierRun] = Field(min_length=1, description="Each run once per solver and session.")


# --------------------------------------------------------------------------- loading


def load_yaml_model(path: str | os.PathLike, model: type[Model], what: str) -> tuple[Model, dict]:
    """Read `path` as one `model`; raise cases.CaseError (file:line:col per problem).

    The file is read as a case file is (a regular file of at most 1 MiB, YAML
    1.2 scalars, aliases bounded). Returns the model and the YAML marks (for
    checks across fields)."""
    file = str(path)
    try:
        text = read_case_bytes(Path(path), what).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"cannot read the {what}: not UTF-8 "
                                   f"({exc.reason} at byte {exc.start})")]) from None
    data, marks = parse_yaml(text, file)
    if not isinstance(data, dict):
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"a {what} must be a YAML mapping")])
    return validate_model(model, data, marks), marks


def validate_model(model: type[Model], data: Any, marks: dict, at: FieldPath = ()) -> Model:
    """`data`, the part of a file at path `at`, as one `model`; CaseError with positions otherwise."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise CaseError([issue_from_pydantic(e, marks, model, at) for e in exc.errors()]) from None


def _missing_cases(cases: list[tuple[tuple, Path]], marks: dict) -> list[CaseIssue]:
    return [CaseIssue(mark_for(marks, where), where, f"no such case file {file}")
            for where, file in cases if not file.is_file()]


def _unique_names(items: list[tuple[tuple, str]], marks: dict) -> list[CaseIssue]:
    seen: set[str] = set()
    issues = []
    for where, name in items:
        if name in seen:
            issues.append(CaseIssue(mark_for(marks, where), where, f"'{name}' is listed twice"))
        seen.add(name)
    return issues


def load_gate_plan(path: str | os.PathLike = GATE_PLAN) -> GatePlan:
    plan, marks = load_yaml_model(path, GatePlan, "gate plan")
    named = [(("entries", i, "name"), e.name) for i, e in enumerate(plan.entries)]
    named += [(("timing", i, "name"), t.name) for i, t in enumerate(plan.timing)]
    cases = [(("entries", i, "case"), ROOT / e.case) for i, e in enumerate(plan.entries)]
    cases += [(("timing", i, "case"), ROOT / t.case) for i, t in enumerate(plan.timing)]
    issues = _unique_names(named, marks) + _missing_cases(cases, marks)
    if issues:
        raise CaseError(issues)
    return plan


def load_validation_plan(path: str | os.PathLike = VALIDATION_PLAN) -> ValidationPlan:
    plan, marks = load_yaml_model(path, ValidationPlan, "validation plan")
    named = [(("runs", i, "variant"), f"{r.case}/{r.variant}") for i, r in enumerate(plan.runs)]
    cases = [(("runs", i, "case"), ROOT / "cases" / r.case / "case.yaml") for i, r in enumerate(plan.runs)]
    issues = _unique_names(named, marks) + _missing_cases(cases, marks)
    if issues:
        raise CaseError(issues)
    return plan


# --------------------------------------------------------------------------- report profiles


class ProfileRun(PlanModel):
    """One run of a profile section: a case (folder under cases/) on a solver, a variant of it."""

    case: Name = Field(description="Case folder name under cases/.")
    solver: Solver = Field(description="Solver.")
    set: Overrides = Field(default_factory=list, description="--set overrides: the variant.")
    variant: str = Field("as in the case file", description="What the overrides change, in words.")
    threads: Annotated[int, Field(ge=1, le=256)] | None = Field(None, description="Solver threads.")
    repeats: Annotated[int, Field(ge=1, le=100)] = Field(5, description="Interleaved repeats (threshold).")
    steps: Annotated[int, Field(ge=1, le=10000)] = Field(20, description="Timed steps (stages).")
    warmup: Annotated[int, Field(ge=0, le=1000)] = Field(2, description="Untimed steps first (stages).")
    times: list[Annotated[float, Field(ge=0)]] = Field([0.0, 0.25, 0.5], description="Render times [s].")
    refinements: list[Annotated[float, Field(gt=0, le=16)]] = Field(
        default_factory=list, description="domain.refine of each grid (convergence).")


class ProfileSections(PlanModel):
    threshold: list[ProfileRun] = Field(default_factory=list, description="Threshold modes, interleaved.")
    stages: list[ProfileRun] = Field(default_factory=list, description="Per-stage timings.")
    accuracy_vs_cost: str = Field(description="Sweep file, relative to the repository root.")
    sweep_workers: Annotated[int, Field(ge=1, le=64)] = Field(
        1, description="Sweep points side by side (more disturbs each other's wall times).")
    renders: list[ProfileRun] = Field(default_factory=list, description="Rendered states.")
    convergence: list[ProfileRun] = Field(default_factory=list, description="Grid-convergence studies.")


class ProfilePlan(PlanModel):
    plan: Literal["profile"] = Field(description="The plan kind.")
    schema_: Literal[1] = Field(alias="schema", description="Plan file version.")
    name: Name = Field(description="The profile's name (reports/<name>/).")
    main_case: Name = Field("dense_blob", description="The headline's case (its C++ threshold run).")
    notes: list[str] = Field(default_factory=list, description="Paragraphs under the report's title.")
    sections: ProfileSections = Field(description="What each section of the report runs.")


def load_profile_plan(path: str | os.PathLike) -> ProfilePlan:
    plan, marks = load_yaml_model(path, ProfilePlan, "report profile")
    sections = plan.sections
    cases = [(("sections", name, i, "case"), ROOT / "cases" / run.case / "case.yaml")
             for name in ("threshold", "stages", "renders", "convergence")
             for i, run in enumerate(getattr(sections, name))]
    cases.append((("sections", "accuracy_vs_cost"), ROOT / sections.accuracy_vs_cost))
    issues = _missing_cases(cases, marks)
    issues += [CaseIssue(mark_for(marks, ("sections", "convergence", i, "refinements")),
                         ("sections", "convergence", i, "refinements"), "needs exactly 3 refinements")
               for i, run in enumerate(sections.convergence) if len(run.refinements) != 3]
    if issues:
        raise CaseError(issues)
    return plan
