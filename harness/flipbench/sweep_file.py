"""Sweep files: a plan validated by the plan loader (flipbench.plans), and its expansion into points.

A sweep file lists *studies*; each names a case, the solvers, fixed `set`
overrides and *axes* (see flipbench.sweep and docs/reports.md). It is read
and validated as every plan is (`plans.load_yaml_model`: the case files'
YAML 1.2 reader, pydantic models, file:line:col positions); a problem is
raised as SweepError, one line `FILE:LINE:COL: field.path: what is wrong`
(the first problem found), before anything runs. Expansion is lazy (`Sweep.iter_points`), so a sweep of
millions of points starts at once; `Sweep.count` is computed, not counted.

A point must test what its axes say: when a later override of a point sets
a key that an earlier axis value set (e.g. a bundle axis whose first value is
`density_correction.mode=off` after a `density_correction.mode` axis), the
point would silently run the later value. Such a sweep is refused.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StringConstraints

from .case_yaml import CaseError, CaseIssue, FieldPath, Mark, mark_for
from .plans import load_yaml_model, validate_model
from .schema import SolverName

SWEEP_SCHEMA = 1
_OVERRIDE = re.compile(r"^[^=\s][^=]*=.*$")


def _is_override(text: str) -> str:
    if not _OVERRIDE.match(text):
        raise ValueError(f"{text!r} is not a key=value override")
    return text


Override = Annotated[str, AfterValidator(_is_override)]


class SweepError(Exception):
    """A problem in a sweep file; the message is one line naming the file, line and field."""


class _SweepModel(BaseModel):
    """Base of the sweep file's sections: unknown keys are errors, no coercion (`threads: '2'`)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class BundleValue(_SweepModel):
    label: str = Field(description="the value's name in tables and plots")
    set: list[Override] = Field(min_length=1, description="the key=value overrides this value stands for")


class StudyFile(_SweepModel):
    name: str | None = Field(None, description="study name (default: studyN)")
    case: str = Field(description="a case folder or case.yaml, relative to the sweep file")
    solvers: list[SolverName] = Field(["cpp"], min_length=1, description="solvers each point runs on")
    set: list[Override] = Field([], description="overrides applied to every point, before the axes")
    design: Literal["grid", "star"] = Field("grid", description="grid: every combination; star: one "
                                            "axis at a time from the first values")
    axes: dict[str, list[Any]] = Field({}, description="axis -> values (a case key, or a label whose "
                                       "values are override bundles)")


class SweepFile(_SweepModel):
    sweep: Literal[1] = Field(description="the sweep file version")
    name: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_\-]+$")] | None = Field(
        None, description="names the result folder OUT/<name>/ (default: the file's stem)")
    threads: Annotated[int, Field(ge=1)] | None = Field(1, description="solver threads per point")
    studies: list[StudyFile] = Field(min_length=1, description="the studies")


@dataclass(frozen=True)
class Point:
    """One run of a sweep: a case with overrides on one solver."""

    study: str
    case: str  # path of the case folder or case.yaml
    solver: str
    overrides: tuple[str, ...]
    labels: tuple[tuple[str, str], ...]  # (axis, value as written) pairs, for tables
    threads: int | None = 1
    tested: tuple[str, ...] = ()  # the overrides the axis values stand for (they must survive)

    @property
    def label_dict(self) -> dict[str, str]:
        return dict(self.labels)

    def describe(self) -> str:
        axes = ", ".join(f"{k}={v}" for k, v in self.labels) or "baseline"
        return f"{self.study}/{self.solver}: {axes}"


Option = tuple[str, tuple[str, ...]]  # (label, overrides)


@dataclass
class Study:
    name: str
    case: str
    solvers: list[str]
    fixed: tuple[str, ...]
    design: str
    axes: dict[str, list[Option]]
    threads: int | None

    def combinations(self) -> Iterator[list[tuple[str, str, tuple[str, ...]]]]:
        """Per point, (axis, label, overrides) per axis. star: the first values, then one axis at a time."""
        names = list(self.axes)
        if self.design == "grid":
            for combo in itertools.product(*(self.axes[n] for n in names)):
                yield [(n, label, sets) for n, (label, sets) in zip(names, combo)]
            return
        baseline = [(n, *self.axes[n][0]) for n in names]
        yield baseline
        for index, name in enumerate(names):
            for label, sets in self.axes[name][1:]:
                point = list(baseline)
                point[index] = (name, label, sets)
                yield point

    @property
    def count(self) -> int:
        sizes = [len(v) for v in self.axes.values()]
        combos = math.prod(sizes) if self.design == "grid" else 1 + sum(s - 1 for s in sizes)
        return combos * len(self.solvers)

    def points(self) -> Iterator[Point]:
        for combo in self.combinations():
            overrides = self.fixed + tuple(s for _, _, sets in combo for s in sets)
            labels = tuple((axis, label) for axis, label, _ in combo)
            tested = tuple(s for _, _, sets in combo for s in sets)
            for solver in self.solvers:
                yield Point(self.name, self.case, solver, overrides, labels, self.threads, tested)


@dataclass
class Sweep:
    name: str
    path: Path
    threads: int | None
    studies: list[Study] = field(default_factory=list)

    @property
    def count(self) -> int:
        return sum(s.count for s in self.studies)

    def iter_points(self) -> Iterator[Point]:
        for study in self.studies:
            yield from study.points()

    @property
    def points(self) -> list[Point]:
        """Every point, expanded (for small sweeps; large ones use iter_points)."""
        return list(self.iter_points())

    def probe_points(self) -> Iterator[Point]:
        """Per study, the baseline and each axis value once (one solver): what is validated up front."""
        for study in self.studies:
            star = dataclasses.replace(study, design="star", solvers=study.solvers[:1])
            yield from star.points()


# --------------------------------------------------------------------------- reading


def _fail(mark: Mark, path: tuple, message: str) -> SweepError:
    return SweepError(_line(CaseIssue(mark, path, message)))


def _line(issue: CaseIssue) -> str:
    """A CaseIssue as the sweep's one line (the file itself is `<sweep>`, not `<case>`)."""
    text = str(issue)
    return text.replace(": <case>: ", ": <sweep>: ", 1) if not issue.path else text


def _first_problem(exc: CaseError) -> SweepError:
    """The sweep's error: the first unknown key in the file if any (the likeliest typo), else its first problem."""
    unknown = [i for i in exc.issues if i.message.startswith("unknown key")]
    issue = min(unknown or exc.issues, key=lambda i: (i.mark.line, i.mark.col))
    return SweepError(_line(issue))


def _validated(model: type[BaseModel], data: Any, marks: dict, at: FieldPath) -> Any:
    try:
        return validate_model(model, data, marks, at)
    except CaseError as exc:
        raise _first_problem(exc) from None


def _value_text(value: Any) -> str:
    """A YAML value as `--set` expects it (flow style, one line)."""
    if isinstance(value, str):
        return value
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip().removesuffix("...").strip()


def _is_override_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, str) and "=" in v for v in value)


def _axis_options(name: str, values: list, marks: dict, where: tuple) -> list[Option]:
    """(label, overrides) per value: a bundle ({label, set} or a list of key=value) or a plain value."""
    if not values:
        raise _fail(mark_for(marks, where), where, "an axis needs at least one value")
    options: list[Option] = []
    kinds = set()
    for index, value in enumerate(values):
        at = where + (index,)
        if isinstance(value, dict):
            bundle = _validated(BundleValue, value, marks, at)
            options.append((bundle.label, tuple(bundle.set)))
            kinds.add("bundle")
        elif _is_override_list(value):
            options.append((" ".join(value), tuple(value)))
            kinds.add("bundle")
        else:
            options.append((_value_text(value), (f"{name}={_value_text(value)}",)))
            kinds.add("value")
        if len(kinds) > 1:
            raise _fail(mark_for(marks, at), at, "mixes override bundles and plain values (a bundle is a "
                        "list of key=value strings or {label, set})")
    return options


def _key(override: str) -> tuple[str, ...]:
    return tuple(override.partition("=")[0].strip().split("."))


def _overlaps(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    n = min(len(a), len(b))
    return a[:n] == b[:n]


def _value_pairs(study: Study) -> Iterator[tuple[str, Option, str, Option]]:
    """(earlier axis, value, later axis, value) for every pair of values that share a point."""
    names = list(study.axes)
    keys = {n: {_key(o)[0] for _, sets in study.axes[n] for o in sets} for n in names}
    for i, j in itertools.combinations(range(len(names)), 2):
        if not keys[names[i]] & keys[names[j]]:
            continue  # no shared top-level key: no value of one can override the other
        a, b = study.axes[names[i]], study.axes[names[j]]
        if study.design == "grid":
            pairs = itertools.product(a, b)
        else:  # star: a point changes one axis, the others keep their first value
            pairs = itertools.chain(((va, b[0]) for va in a), ((a[0], vb) for vb in b[1:]))
        for va, vb in pairs:
            yield names[i], va, names[j], vb


def _check_axes_survive(study: Study, marks: dict, where: tuple) -> None:
    """Refuse a point where a later axis value overrides a key an earlier axis value sets."""
    for axis, (label, sets), later_axis, (later_label, later_sets) in _value_pairs(study):
        for early in sets:
            for late in later_sets:
                if _overlaps(_key(early), _key(late)) and early.strip() != late.strip():
                    value_index = [o[0] for o in study.axes[later_axis]].index(later_label)
                    at = where + ("axes", later_axis, value_index)
                    raise _fail(mark_for(marks, at), at,
                                f"value {later_label!r} sets {late} after axis {axis}'s value {label!r} "
                                f"set {early}, so that point would not test {axis} (put both in one "
                                f"axis, or keep the key out of the later axis)")


def _study(spec: StudyFile, index: int, base_dir: Path, threads: int | None, marks: dict) -> Study:
    where = ("studies", index)
    axes = {name: _axis_options(name, values, marks, where + ("axes", name)) for name, values in spec.axes.items()}
    study = Study(spec.name or f"study{index}", str((base_dir / spec.case).resolve()), list(spec.solvers),
                  tuple(spec.set), spec.design, axes, threads)
    _check_axes_survive(study, marks, where)
    return study


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file; raise SweepError (one line, FILE:LINE:COL) on any problem.

    The axes are checked here; each point's case is validated when it is
    planned (flipbench.sweep), so a huge sweep starts at once.
    """
    path = Path(path)
    file = str(path)
    try:
        top, marks = load_yaml_model(path, SweepFile, "sweep file")
    except CaseError as exc:
        raise _first_problem(exc) from None
    name = top.name or path.stem
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        raise _fail(Mark(file, 1, 1), ("name",), f"{name!r} must match [A-Za-z0-9_-]+ (it names OUT/<name>/)")
    sweep = Sweep(name, path, top.threads)
    for index, spec in enumerate(top.studies):
        sweep.studies.append(_study(spec, index, path.parent, top.threads, marks))
    return sweep
