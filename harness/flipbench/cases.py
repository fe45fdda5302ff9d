"""Load a case: YAML with source positions, `base:` overlays, `--set` overrides.

Every problem becomes one `CaseIssue` that prints as
`FILE:LINE:COL: field.path: what is wrong (what is allowed)`; the loader
collects them all and raises `CaseError`, so the CLI can print them and exit 2
before anything runs or is written. The YAML reading and the issue type live
in `case_yaml.py`, `--set` in `case_overrides.py`, the translation of
validation errors and the cross-field checks in `case_validation.py`.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .case_overrides import apply_override, blame_overrides
from .case_validation import issue_from_pydantic, memory_problem, semantic_issues
from .case_yaml import CaseError, CaseIssue, FieldPath, Mark, parse_yaml
from .schema import Case

__all__ = [
    "CaseError", "CaseIssue", "LoadedCase", "Mark", "case_hash", "find_cases", "load_case",
    "memory_problem", "read_case_bytes", "resolve_case_path",
]


@dataclass
class LoadedCase:
    case: Case
    path: Path  # the case.yaml that was loaded
    files: list[Path] = field(default_factory=list)  # it and its bases, in load order
    overrides: list[str] = field(default_factory=list)

    @property
    def hash(self) -> str:
        """sha256 of the resolved case (after bases and overrides), key-order independent."""
        return case_hash(self.case)

    def file_hashes(self) -> dict[str, str]:
        return {str(p): hashlib.sha256(read_case_bytes(p)).hexdigest() for p in self.files}


def case_hash(case: Case) -> str:
    payload = json.dumps(case.model_dump(mode="json", by_alias=True), sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


# --------------------------------------------------------------------------- bases


def resolve_case_path(path: str | os.PathLike) -> Path:
    """Accept a case folder or its case.yaml."""
    p = Path(path)
    return p / "case.yaml" if p.is_dir() else p


def _display(path: Path) -> str:
    """A path as the user would type it: relative to the working folder when inside it."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _merge(base: Any, over: Any) -> Any:
    """Deep-merge mappings; lists and scalars in `over` replace those in `base`."""
    if isinstance(base, dict) and isinstance(over, dict):
        merged = dict(base)
        for key, value in over.items():
            merged[key] = _merge(base[key], value) if key in base else value
        return merged
    return over


#: A case file is a few kilobytes; a larger one is refused before it is parsed.
MAX_CASE_BYTES = 1 << 20


def read_case_bytes(path: Path, what: str = "case") -> bytes:
    """The bytes of a regular case file (or plan, `what`) of at most MAX_CASE_BYTES; CaseError otherwise.

    Opened without blocking and checked to be a regular file before reading,
    so a FIFO, /dev/zero or a terminal is refused instead of waited on or read forever.
    """
    file = _display(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), "file not found")]) from None
    except OSError as exc:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"cannot read file: {exc.strerror}")]) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"not a regular file (a {what} is a YAML file)")])
        if info.st_size > MAX_CASE_BYTES:
            raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"the file is {info.st_size:,} bytes, more "
                                       f"than a {what} may be ({MAX_CASE_BYTES:,})")])
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(MAX_CASE_BYTES + 1)
    except OSError as exc:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"cannot read file: {exc.strerror}")]) from None
    finally:
        os.close(fd)
    if len(data) > MAX_CASE_BYTES:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"the file is larger than a {what} may be "
                                   f"({MAX_CASE_BYTES:,} bytes)")])
    return data


def _read_with_bases(path: Path, chain: tuple[Path, ...]) -> tuple[dict, dict[FieldPath, Mark], list[Path]]:
    file = _display(path)
    try:
        text = read_case_bytes(path).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"cannot read file: not UTF-8 ({exc.reason} "
                                   f"at byte {exc.start})")]) from None
    data, marks = parse_yaml(text, file)
    if not isinstance(data, dict):
        raise CaseError([CaseIssue(marks[()], (), "a case must be a YAML mapping")])
    base_ref = data.pop("base", None)
    if base_ref is None:
        return data, marks, [path]
    base_mark = marks[("base",)]
    if not isinstance(base_ref, str) or not base_ref or os.path.isabs(base_ref):
        raise CaseError([CaseIssue(base_mark, ("base",), "must be a relative path to another case folder")])
    base_path = resolve_case_path(path.parent / base_ref).resolve()
    if base_path in chain:
        cycle = " -> ".join(_display(p) for p in chain + (base_path,))
        raise CaseError([CaseIssue(base_mark, ("base",), f"base cycle: {cycle}")])
    if not base_path.is_file():
        raise CaseError([CaseIssue(base_mark, ("base",), f"base case not found: {_display(base_path)}")])
    base_data, base_marks, files = _read_with_bases(base_path, chain + (base_path,))
    merged_marks = {**base_marks, **marks}
    return _merge(base_data, data), merged_marks, files + [path]


def load_case(path: str | os.PathLike, overrides: list[str] | tuple[str, ...] = ()) -> LoadedCase:
    """Load, overlay, override and validate one case; raise CaseError on any problem."""
    case_path = resolve_case_path(path)
    data, marks, files = _read_with_bases(case_path.resolve(), (case_path.resolve(),))
    for index, text in enumerate(overrides):
        apply_override(data, marks, text, index)
    try:
        case = Case.model_validate(data)
    except ValidationError as exc:
        issues, seen = [], set()
        for error in exc.errors():
            issue = issue_from_pydantic(error, marks)
            if issue.path not in seen:
                seen.add(issue.path)
                issues.append(issue)
        raise CaseError(blame_overrides(issues, overrides)) from None
    issues = semantic_issues(case, marks)
    if issues:
        raise CaseError(blame_overrides(issues, overrides))
    return LoadedCase(case=case, path=case_path, files=files, overrides=list(overrides))


def find_cases(root: str | os.PathLike) -> list[Path]:
    """Every case.yaml under `root`, sorted."""
    return sorted(Path(root).rglob("case.yaml"))
