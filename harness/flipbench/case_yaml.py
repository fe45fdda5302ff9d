"""YAML with source positions, and the FILE:LINE:COL issues every loader reports.

`parse_yaml` reads YAML 1.2 scalars (only true/false are booleans; numbers that
YAML 1.1 reads differently from how they look are refused) into plain data and a
map from field path to source position. Every problem becomes one `CaseIssue`
that prints as `FILE:LINE:COL: field.path: what is wrong`; loaders collect them
and raise `CaseError`. Cases, plans and sweeps all parse through here.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

import yaml

FieldPath = tuple[Any, ...]  # a field path: ("domain", "cells", 0)


@dataclass(frozen=True)
class Mark:
    file: str
    line: int  # 1-based
    col: int  # 1-based

    def __str__(self) -> str:
        return f"{printable(self.file)}:{self.line}:{self.col}"


def printable(text: str) -> str:
    """`text` with control characters (a newline in a path) escaped, so a message stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


@dataclass(frozen=True)
class CaseIssue:
    mark: Mark
    path: FieldPath
    message: str

    def __str__(self) -> str:
        dotted = ".".join(_path_part(p) for p in self.path) or "<case>"
        message = " ".join(self.message.split())  # always one line
        return f"{self.mark}: {dotted}: {message}"


def _path_part(part: Any) -> str:
    """A field name as printed; odd keys are quoted so the path stays one token."""
    text = str(part)
    if re.fullmatch(r"[A-Za-z0-9_\-]+", text):
        return text
    return json.dumps(text).replace(" ", "\\u0020")


class CaseError(Exception):
    """One or more problems in a case; `str()` is one line per problem."""

    def __init__(self, issues: list[CaseIssue]):
        self.issues = issues
        super().__init__("\n".join(str(i) for i in issues))


def mark_for(marks: dict[FieldPath, Mark], path: FieldPath, key: bool = False) -> Mark:
    """The position of `path` (its key with `key`), else of its nearest parent."""
    if key and path + ("<key>",) in marks:
        return marks[path + ("<key>",)]
    for n in range(len(path), -1, -1):
        if path[:n] in marks:
            return marks[path[:n]]
    return next(iter(marks.values()))


# --------------------------------------------------------------------------- YAML


class YamlLoader(yaml.SafeLoader):
    """SafeLoader (no Python object tags) with YAML 1.2 booleans.

    YAML 1.1 reads `off`/`on`/`yes`/`no` as booleans, which would turn
    `mode: off` into False; only true/false are booleans here.
    """


YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
# Numbers as YAML 1.2 reads them (`1e-6` is a float). Forms YAML 1.1 reads differently
# from what they look like (`010` is octal 8, `1:30` is 90, `1_000`, `0x1F`) are refused.
AMBIGUOUS_TAG = "tag:flipbench,2026:ambiguous-number"
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in _NUMBER_TAGS]
    for first, resolvers in YamlLoader.yaml_implicit_resolvers.items()
}
_DIGITS = list("-+0123456789.")
YamlLoader.add_implicit_resolver(
    AMBIGUOUS_TAG, re.compile(r"""^(?:[-+]?0[0-9_]+(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?
    |[-+]?0[bBoOxX][0-9a-fA-F_]+
    |[-+]?(?:[0-9][0-9_]*)?\.?[0-9_]*_[0-9_]*(?:[eE][-+]?[0-9]+)?)$""", re.VERBOSE), _DIGITS)
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$"), _DIGITS)
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"), [*_DIGITS, "I", "N", "i", "n"])


def parse_yaml(text: str, file: str) -> tuple[Any, dict[FieldPath, Mark]]:
    """Parse YAML into plain data plus a map from field path to source position."""
    try:
        node = yaml.compose(text, Loader=YamlLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = Mark(file, mark.line + 1, mark.column + 1) if mark else Mark(file, 1, 1)
        problem = (exc.problem or str(exc)).strip()
        raise CaseError([CaseIssue(where, (), f"YAML syntax error: {problem}")]) from None
    except yaml.reader.ReaderError as exc:  # e.g. a NUL byte: reports a character offset
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        raise CaseError([CaseIssue(Mark(file, line, col), (), f"YAML syntax error: {exc.reason}")]) from None
    except RecursionError:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), "YAML nesting is too deep")]) from None
    if node is None:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), "the file is empty (expected a mapping)")])
    marks: dict[FieldPath, Mark] = {}
    constructor = YamlLoader("")
    issues: list[CaseIssue] = []
    try:
        data = convert_node(node, (), file, marks, constructor, issues)
    except RecursionError:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), "YAML nesting is too deep")]) from None
    except TooManyValues:
        raise CaseError([CaseIssue(Mark(file, 1, 1), (), f"YAML expands to more than "
                                   f"{MAX_YAML_VALUES:,} values (nested aliases?)")]) from None
    if issues:
        raise CaseError(issues)
    return data, marks


def _mark(node: yaml.Node, file: str) -> Mark:
    return Mark(file, node.start_mark.line + 1, node.start_mark.column + 1)


_PLAIN_TAGS = {
    "tag:yaml.org,2002:" + t for t in ("str", "int", "float", "bool", "null", "seq", "map")
}


#: A case has a few hundred values; more means an alias bomb ("billion laughs").
MAX_YAML_VALUES = 100_000


class TooManyValues(Exception):
    pass


def convert_node(node, path, file, marks, constructor, issues, counter=None):
    marks[path] = _mark(node, file)
    counter = counter if counter is not None else [0]
    counter[0] += 1  # aliases are counted each time they are used: an alias bomb trips this
    if len(marks) > MAX_YAML_VALUES or counter[0] > MAX_YAML_VALUES:
        raise TooManyValues
    if node.tag == AMBIGUOUS_TAG:
        issues.append(CaseIssue(_mark(node, file), path, f"the number {node.value!r} is ambiguous "
                                "(YAML 1.1 reads leading zeros as octal, 1:30 as 90, and allows _ "
                                "and 0x/0b): write it in plain decimal, or quote it for a string"))
        return None
    if node.tag not in _PLAIN_TAGS:
        issues.append(CaseIssue(_mark(node, file), path,
                                f"YAML tag {node.tag!r} is not allowed (plain values only)"))
        return None
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                issues.append(CaseIssue(_mark(key_node, file), path, "keys must be plain names"))
                continue
            key = key_node.value
            if key in out:
                issues.append(CaseIssue(_mark(key_node, file), path + (key,), "key given twice"))
                continue
            out[key] = convert_node(value_node, path + (key,), file, marks, constructor, issues, counter)
            marks[path + (key, "<key>")] = _mark(key_node, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [
            convert_node(item, path + (i,), file, marks, constructor, issues, counter)
            for i, item in enumerate(node.value)
        ]
    try:
        return constructor.construct_object(node, deep=True)
    except yaml.YAMLError as exc:
        issues.append(CaseIssue(_mark(node, file), path, f"cannot read value: {exc}".split("\n")[0]))
        return None
