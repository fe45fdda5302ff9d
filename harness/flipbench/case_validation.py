"""Validation issues with positions: pydantic errors translated, and checks that need several fields."""

from __future__ import annotations

import difflib
import math
from typing import Any

from pydantic import BaseModel

from . import resources
from .case_yaml import CaseIssue, FieldPath, Mark, mark_for
from .schema import MAX_VISCOSITY_SUBSTEPS, Case, estimated_particles


def _model_at(root: type[BaseModel], path: FieldPath) -> type[BaseModel] | None:
    """The pydantic model under `root` that owns the mapping at `path`, for key suggestions."""
    model: Any = root
    for part in path:
        if isinstance(part, int) or model is None:
            continue
        info = model.model_fields.get(part)
        if info is None:
            return None
        model = _inner_model(info.annotation)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _inner_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _inner_model(arg)
        if found is not None:
            return found
    return None


def _keys_of(model: type[BaseModel]) -> list[str]:
    return [info.alias or name for name, info in model.model_fields.items()]


def _literal_choices(error: dict) -> list[str]:
    expected = (error.get("ctx") or {}).get("expected", "")
    return [v for v in expected.replace("'", "").replace(" or ", ", ").split(", ") if v]


def issue_from_pydantic(error: Any, marks: dict[FieldPath, Mark], model: type[BaseModel] = Case,
                        at: FieldPath = ()) -> CaseIssue:
    """One pydantic error of `model` (a case, or a plan validated at path `at` of its file) as a
    CaseIssue at the key's or value's YAML position, with the allowed keys or values."""
    loc = tuple("schema" if p == "schema_" else p for p in error["loc"])
    # pydantic appends the tag of the failing union member / list item type; drop non-path parts.
    local = tuple(p for p in loc if isinstance(p, int) or not str(p).startswith(("function-", "tuple[", "list[")))
    kind = error["type"]
    if local and local[-1] == "[key]":  # a mapping with a fixed set of keys (checks.references)
        path = at + local[:-1]
        allowed = _literal_choices(error)
        close = difflib.get_close_matches(str(path[-1]), allowed, n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(allowed)}"
        return CaseIssue(mark_for(marks, path, key=True), path, f"unknown key ({hint})")
    path = at + local
    if kind == "extra_forbidden":
        owner = _model_at(model, local[:-1])
        allowed = _keys_of(owner) if owner else []
        close = difflib.get_close_matches(str(local[-1]), allowed, n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(allowed)}"
        return CaseIssue(mark_for(marks, path, key=True), path, f"unknown key ({hint})")
    if kind == "missing":
        return CaseIssue(mark_for(marks, path[:-1]), path, "required key is missing")
    # model_type: pydantic names the model class, which the file does not know.
    message = "Input should be a valid dictionary" if kind == "model_type" \
        else error["msg"].removeprefix("Value error, ")
    if kind.endswith("_type") and not isinstance(error.get("input"), (dict, list)):
        got = repr(error.get("input"))
        message += f" (got {got if len(got) <= 40 else got[:37] + '...'})"
    if kind == "literal_error":
        got = error.get("input")
        allowed = _literal_choices(error)
        close = difflib.get_close_matches(str(got), allowed, n=1) if isinstance(got, str) else []
        message = f"{message} (got {got!r}" + (f"; did you mean '{close[0]}'?)" if close else ")")
    return CaseIssue(mark_for(marks, path), path, message)


def semantic_issues(case: Case, marks: dict[FieldPath, Mark]) -> list[CaseIssue]:
    """Checks that need several fields at once: geometry inside the domain, memory."""
    issues = []
    size = case.domain.size
    for kind, boxes in (("fluid", [(i, f.box) for i, f in enumerate(case.fluid)]),
                        ("obstacles", list(enumerate(case.obstacles)))):
        for index, box in boxes:
            path = (kind, index, "box") if kind == "fluid" else (kind, index)
            for axis in range(3):
                tol = 1e-9 * size[axis]
                if box.min[axis] < -tol or box.max[axis] > size[axis] + tol:
                    corner = "min" if box.min[axis] < -tol else "max"
                    issues.append(CaseIssue(
                        mark_for(marks, path + (corner, axis)), path,
                        f"lies outside the domain along axis {axis}: [{box.min[axis]}, "
                        f"{box.max[axis]}] is not within [0, {size[axis]}]"))
                    break
    issues += _gauge_issues(case, marks) + _viscosity_issues(case, marks)
    if issues:  # the memory estimate is meaningless for shapes outside the domain
        return issues
    return _memory_issues(case, marks)


def _gauge_issues(case: Case, marks: dict[FieldPath, Mark]) -> list[CaseIssue]:
    length = case.domain.size[0]
    return [CaseIssue(mark_for(marks, ("measurements", "gauges", i)), ("measurements", "gauges", i),
                      f"gauge x = {x} m lies outside the domain [0, {length}) along x")
            for i, x in enumerate(case.measurements.gauges) if not x < length]


def _viscosity_issues(case: Case, marks: dict[FieldPath, Mark]) -> list[CaseIssue]:
    """Explicit viscosity takes ceil(6 nu dt / h^2) sub-steps per step: bounded, or refused."""
    if not case.has("viscosity") or case.viscosity_solver.method != "explicit":
        return []
    substeps = math.ceil(6 * case.physics.viscosity * case.time.dt_max / case.cell_size**2)
    if substeps <= MAX_VISCOSITY_SUBSTEPS:
        return []
    return [CaseIssue(mark_for(marks, ("viscosity_solver", "method")), ("viscosity_solver", "method"),
                      f"explicit viscosity would take {substeps:,} sub-steps per step (6 nu dt_max / h^2), "
                      f"more than {MAX_VISCOSITY_SUBSTEPS:,}: use method: implicit or lower time.dt_max")]


def memory_problem(case: Case, solvers: list[str] | tuple[str, ...]) -> str | None:
    """Why no solver of `solvers` fits this case in the memory available, or None."""
    limit = resources.memory_limit()
    particles, cells = estimated_particles(case), math.prod(case.cells)
    need = min(resources.estimated_bytes(particles, cells, s) for s in solvers)
    if need <= limit:
        return None
    return (f"the case needs about {need / 2**30:.2f} GiB ({' or '.join(solvers)}), more than the "
            f"{limit / 2**30:.2f} GiB available (lower domain.cells, domain.refine or particles_per_cell, "
            "or set FLIPBENCH_MEMORY_LIMIT)")


def _memory_issues(case: Case, marks: dict[FieldPath, Mark]) -> list[CaseIssue]:
    try:
        problem = memory_problem(case, case.solvers)
    except resources.MemoryLimitError as exc:
        return [CaseIssue(Mark("environment", 1, 1), ("FLIPBENCH_MEMORY_LIMIT",), str(exc))]
    return [CaseIssue(mark_for(marks, ("domain", "cells")), ("domain", "cells"), problem)] if problem else []
