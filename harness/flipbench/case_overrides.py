"""`--set dotted.key=value` overrides: applied to the parsed case, blamed for the errors they cause."""

from __future__ import annotations

from typing import Any

import yaml

from .case_yaml import (
    MAX_YAML_VALUES,
    CaseError,
    CaseIssue,
    FieldPath,
    Mark,
    TooManyValues,
    YamlLoader,
    convert_node,
    printable,
)

MAX_SET_LENGTH = 4096


def _override_source(text: str, index: int) -> str:
    shown = text if len(text) <= 60 else text[:57] + "..."
    return f"--set #{index + 1} '{printable(shown)}'"


def _parse_override_value(raw: str, source: str, col: int, path: FieldPath) -> Any:
    """A --set value parsed as the case file is (same YAML rules, same alias-bomb bound)."""
    if not raw.strip():
        return None
    try:
        node = yaml.compose(raw, Loader=YamlLoader)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc)
        raise CaseError([CaseIssue(Mark(source, 1, col), path, f"YAML syntax error: {problem}")]) from None
    if node is None:
        return None
    issues: list[CaseIssue] = []
    try:
        value = convert_node(node, path, source, {}, YamlLoader(""), issues)
    except (TooManyValues, RecursionError):
        raise CaseError([CaseIssue(Mark(source, 1, col), path, f"the value expands to more than "
                                   f"{MAX_YAML_VALUES:,} values (nested aliases?)")]) from None
    if issues:
        raise CaseError([CaseIssue(Mark(source, 1, col), i.path, i.message) for i in issues])
    return value


def apply_override(data: dict, marks: dict[FieldPath, Mark], text: str, index: int) -> None:
    """Apply one `dotted.key=value` override; the value is parsed as YAML."""
    source = _override_source(text, index)
    if len(text) > MAX_SET_LENGTH:
        raise CaseError([CaseIssue(Mark(source, 1, 1), (), f"a --set item may be at most "
                                   f"{MAX_SET_LENGTH:,} characters (got {len(text):,})")])
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise CaseError([CaseIssue(Mark(source, 1, 1), (), "expected dotted.key=value")])
    path: FieldPath = tuple(int(p) if p.isdigit() else p for p in key.strip().split("."))
    value_col = len(key) + 2
    value = _parse_override_value(raw, source, value_col, path)
    target: Any = data
    for depth, part in enumerate(path[:-1]):
        try:
            if isinstance(target, dict) and part not in target:
                if isinstance(path[depth + 1], int):
                    raise KeyError(part)  # a list element of a list that is not there
                target[part] = {}
                marks[path[: depth + 1]] = Mark(source, 1, 1)
            target = target[part]
        except (IndexError, TypeError, KeyError):
            where = ".".join(map(str, path[: depth + 1]))
            raise CaseError([CaseIssue(Mark(source, 1, 1), path, f"cannot descend into {where}")]) from None
    if isinstance(target, dict) and isinstance(path[-1], int):
        raise CaseError([CaseIssue(Mark(source, 1, 1), path, "no such list element")])
    if isinstance(target, list) and not isinstance(path[-1], int):
        raise CaseError([CaseIssue(Mark(source, 1, 1), path, f"{'.'.join(map(str, path[:-1]))} is a "
                                   "list: give an element index")])
    try:
        target[path[-1]] = value
    except (IndexError, TypeError):
        raise CaseError([CaseIssue(Mark(source, 1, 1), path, "no such list element")]) from None
    for p in [p for p in marks if p[: len(path)] == path]:
        del marks[p]
    marks[path] = Mark(source, 1, value_col)
    marks[path + ("<key>",)] = Mark(source, 1, 1)


def blame_overrides(issues: list[CaseIssue], overrides: list[str] | tuple[str, ...]) -> list[CaseIssue]:
    """Point an issue at the last `--set` that changed its field (or a field inside it), not the file."""
    out = []
    for issue in issues:
        for index in range(len(overrides) - 1, -1, -1):
            if issue.mark.file.startswith("--set "):
                break
            key = overrides[index].partition("=")[0].strip()
            path = tuple(int(p) if p.isdigit() else p for p in key.split("."))
            n = min(len(path), len(issue.path))
            if path[:n] == issue.path[:n]:
                issue = CaseIssue(Mark(f"--set #{index + 1} '{overrides[index]}'", 1, 1), issue.path,
                                  f"{issue.message} (the case file sets this at {issue.mark})")
                break
        out.append(issue)
    return out
