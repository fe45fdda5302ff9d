"""Bad input never crashes: mutated case files are refused with one positioned line per problem.

Hypothesis mutates the valid library cases (deleted and renamed keys, wrong
types, extreme and non-finite numbers, grids too large for memory, broken
YAML text). Every mutant must either load, or be refused with `CaseError`
whose issues each print as one `FILE:LINE:COL: field.path: message` line;
any other exception is a loader bug. The bulk runs in-process; a smaller
share goes through a real `flipbench check` / `flipbench run` subprocess,
which must exit 2 with exactly those lines, no traceback, and write nothing.

The example counts are set per test (FLIPBENCH_FUZZ_SCALE multiplies them);
the default tier runs well over 1,000 examples in all.
"""

from __future__ import annotations

import copy
import math
import os
import re
import subprocess
import sys
import tempfile
import typing
from pathlib import Path

import pytest
import yaml
from flipbench.cases import CaseError, find_cases, load_case
from flipbench.schema import Case
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parents[1]
SCALE = float(os.environ.get("FLIPBENCH_FUZZ_SCALE", "1"))
ISSUE_LINE = re.compile(r"^(?P<file>.+?):(?P<line>\d+):(?P<col>\d+): (?P<path>\S+): (?P<message>.+)$")


def _examples(n: int) -> int:
    return max(1, int(n * SCALE))


def _fuzz_settings(n: int):
    return settings(max_examples=_examples(n), deadline=None, derandomize=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# --------------------------------------------------------------------------- the seeds


def _seed_documents() -> list[dict]:
    """Every library case without `base:`, as the keys its file sets and as the full resolved case."""
    docs = []
    for path in find_cases(ROOT / "cases"):
        if "base" in yaml.safe_load(path.read_text()):
            continue  # mutants are written elsewhere, where a relative base would not resolve
        case = load_case(path).case
        docs.append(case.model_dump(mode="json", by_alias=True, exclude_unset=True))
        docs.append(case.model_dump(mode="json", by_alias=True))
    return docs


SEEDS = _seed_documents()


def _schema_keys(model: type[BaseModel] = Case, seen: set | None = None) -> set[str]:
    """Every key name any schema model accepts (a renamed key must not land on one)."""
    seen = set() if seen is None else seen
    keys = set()
    for name, info in model.model_fields.items():
        keys |= {name, info.alias or name}
        for inner in _models_in(info.annotation):
            if inner not in seen:
                seen.add(inner)
                keys |= _schema_keys(inner, seen)
    return keys


def _models_in(annotation) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


SCHEMA_KEYS = _schema_keys() | {"base"}
#: Mappings whose keys are free-form in schema v1 (checks.compare takes any metrics.csv column).
FREE_FORM = {("checks", "compare")}


def _paths(node, prefix=()) -> list[tuple]:
    """Every path into a document (dict keys and list indices), the root excluded."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        out.append(prefix + (key,))
        out.extend(_paths(value, prefix + (key,)))
    return out


def _get(doc, path):
    for part in path:
        doc = doc[part]
    return doc


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# --------------------------------------------------------------------------- mutations


EXTREME_NUMBERS = st.sampled_from([
    0, -1, -0.0, 1e-300, 5e-324, 1e-12, 1e12, 1e300, 1.7976931348623157e308, -1e300,
    2**31, 2**63, -(2**63), 10**30, 4096, 4097, 65536, 0.5,
])
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
WRONG_TYPES = st.one_of(
    st.text(max_size=8), st.booleans(), st.none(), st.integers(-10, 10**6),
    st.floats(allow_nan=False, allow_infinity=False), st.just([]), st.just([1, 2]),
    st.just({"a": 1}), st.just(["x", "y", "z"]), st.just([[0, 0, 0]]),
)
NEW_KEYS = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=12).filter(
    lambda k: k not in SCHEMA_KEYS)


@st.composite
def mutant(draw) -> tuple[dict, tuple, str]:
    """(mutated document, the mutated path, what was done) from one random seed document."""
    doc = copy.deepcopy(draw(st.sampled_from(SEEDS)))
    paths = _paths(doc)
    kind = draw(st.sampled_from(["delete", "rename", "wrong_type", "extreme", "non_finite"]))
    numeric = [p for p in paths if _is_number(_get(doc, p))]
    if kind in ("extreme", "non_finite"):
        path = draw(st.sampled_from(numeric))
    elif kind == "rename":
        path = draw(st.sampled_from([p for p in paths if p[:-1] not in FREE_FORM]))
    else:
        path = draw(st.sampled_from(paths))
    parent, key = _get(doc, path[:-1]), path[-1]
    if kind == "delete":
        del parent[key]
    elif kind == "rename" and isinstance(parent, dict):
        new = draw(NEW_KEYS)
        parent[new] = parent.pop(key)
        path = path[:-1] + (new,)
    elif kind == "rename":  # a list element has no key to rename: wrap it in a mapping instead
        parent[key] = {draw(NEW_KEYS): parent[key]}
        kind = "nest"
    elif kind == "wrong_type":
        parent[key] = draw(WRONG_TYPES)
    elif kind == "extreme":
        parent[key] = draw(EXTREME_NUMBERS)
    else:
        parent[key] = draw(NON_FINITE)
    return doc, path, kind


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _dump(doc: dict) -> str:
    # nan/inf are written as .nan/.inf, which YAML reads back as floats
    return yaml.dump(doc, Dumper=_DUMPER, sort_keys=False, default_flow_style=None, width=100)


BREAKERS = ["{", "[", "]", "}", ": ", ":", "- ", "\t", "&a ", "*nowhere ", "!!python/object:os.system ",
            '"', "'", "%YAML 9.9\n", "@", "`", "? ", "|\n", "\n  x", "\x00", "\ufeff", "!!binary ",
            "<<: *a\n", "---\n", "...\n", "#"]


@st.composite
def broken_text(draw) -> str:
    """A seed case's YAML with its text damaged: a stray token inserted, truncated or a line doubled."""
    text = _dump(draw(st.sampled_from(SEEDS)))
    how = draw(st.sampled_from(["insert", "truncate", "duplicate_line", "indent"]))
    at = draw(st.integers(0, len(text)))
    if how == "insert":
        return text[:at] + draw(st.sampled_from(BREAKERS)) + text[at:]
    if how == "truncate":
        return text[:at]
    lines = text.splitlines(keepends=True)
    i = draw(st.integers(0, len(lines) - 1))
    if how == "duplicate_line":
        return "".join(lines[: i + 1] + lines[i:])
    return "".join(lines[:i] + ["   " + lines[i]] + lines[i + 1:])


# --------------------------------------------------------------------------- what a refusal looks like


def assert_clean_refusal(error: CaseError, file: Path, text: str, path_required: bool = True) -> None:
    """One line per issue, each `FILE:LINE:COL: field: message` pointing into the file."""
    assert error.issues, "a CaseError must carry at least one issue"
    lines = text.count("\n") + 2
    for issue in error.issues:
        line = str(issue)
        assert "\n" not in line, f"an issue spans several lines: {line!r}"
        match = ISSUE_LINE.match(line)
        assert match, f"not FILE:LINE:COL: field: message: {line!r}"
        assert match["file"] == str(file)
        assert 1 <= int(match["line"]) <= lines and int(match["col"]) >= 1, line
        if path_required and "YAML" not in match["message"]:
            assert match["path"] != "<case>", f"the issue names no field: {line!r}"


def _load_text(text: str, folder: Path):
    file = folder / "case.yaml"
    file.write_text(text, encoding="utf-8")
    return file, load_case(file)


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory(prefix="flipbench-fuzz-") as folder:
        yield Path(folder)


# --------------------------------------------------------------------------- in-process bulk


@_fuzz_settings(1000)
@given(mutant())
def test_mutated_case_loads_or_is_refused_with_positioned_lines(scratch, drawn):
    doc, path, kind = drawn
    text = _dump(doc)
    try:
        _, loaded = _load_text(text, scratch)
    except CaseError as error:
        assert_clean_refusal(error, scratch / "case.yaml", text)
        return
    assert kind in ("delete", "wrong_type", "extreme"), f"a {kind} mutation at {path} was accepted"
    assert isinstance(loaded.case, Case)


@_fuzz_settings(150)
@given(mutant().filter(lambda m: m[2] == "non_finite"))
def test_non_finite_number_is_refused_naming_its_field(scratch, drawn):
    doc, path, _ = drawn
    text = _dump(doc)
    with pytest.raises(CaseError) as info:
        _load_text(text, scratch)
    assert_clean_refusal(info.value, scratch / "case.yaml", text)
    named = [i.path for i in info.value.issues]
    assert path in named, f"NaN/Inf at {path} not named; issues name {named}"


@_fuzz_settings(100)
@given(mutant().filter(lambda m: m[2] == "rename"))
def test_renamed_key_is_refused_naming_the_new_key(scratch, drawn):
    doc, path, _ = drawn
    text = _dump(doc)
    with pytest.raises(CaseError) as info:
        _load_text(text, scratch)
    assert_clean_refusal(info.value, scratch / "case.yaml", text)
    named = [i.path for i in info.value.issues]
    assert any(p[: len(path)] == path for p in named), f"renamed key {path} not named; issues name {named}"


@_fuzz_settings(200)
@given(broken_text())
def test_broken_yaml_is_refused_or_still_valid(scratch, text):
    try:
        _load_text(text, scratch)
    except CaseError as error:
        assert_clean_refusal(error, scratch / "case.yaml", text, path_required=False)


@_fuzz_settings(50)
@given(st.sampled_from(SEEDS), st.tuples(*[st.integers(1024, 4096)] * 3))
def test_grid_too_large_for_memory_is_refused_with_an_estimate(scratch, seed, cells):
    doc = copy.deepcopy(seed)
    doc["domain"] = {"size": [0.01 * c for c in cells], "cells": list(cells)}  # 1 cm cubes
    doc["fluid"] = []  # the grid alone must be refused (particles only make it worse)
    text = _dump(doc)
    with pytest.raises(CaseError) as info:
        _load_text(text, scratch)
    assert_clean_refusal(info.value, scratch / "case.yaml", text)
    memory = [i for i in info.value.issues if i.path == ("domain", "cells")]
    assert memory and re.search(r"needs about [\d.]+ GiB", memory[0].message), info.value


# --------------------------------------------------------------------------- loader bugs, minimal


MINIMAL_BAD = {
    "huge_domain": "schema: 1\nname: x\ndomain: {size: [1.0e300, 1.0e300, 1.0e300], cells: [1, 1, 1]}\n"
                   "fluid:\n  - box: {min: [0, 0, 0], max: [1.0e300, 1.0e300, 1.0e300]}\n",
    "tiny_domain": "schema: 1\nname: x\ndomain: {size: [1.0e-200, 1.0e-200, 1.0e-200], cells: [1, 1, 1]}\n"
                   "fluid:\n  - box: {min: [0, 0, 0], max: [1.0e-200, 1.0e-200, 1.0e-200]}\n",
    "deep_nesting": "schema: 1\nname: " + "[" * 2000 + "]" * 2000 + "\n",
}


@pytest.mark.parametrize("name", sorted(MINIMAL_BAD))
def test_minimal_loader_counterexample_is_refused_cleanly(scratch, name):
    text = MINIMAL_BAD[name]
    with pytest.raises(CaseError) as info:
        _load_text(text, scratch)
    assert_clean_refusal(info.value, scratch / "case.yaml", text, path_required=False)


# --------------------------------------------------------------------------- through the CLI


def _flipbench(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flipbench.cli", *args], check=False, cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def _expected_lines(file: Path) -> list[str] | None:
    """What `flipbench check` must print on stderr for `file`, from the in-process loader."""
    try:
        load_case(file)
    except CaseError as error:
        return [str(i) for i in error.issues]
    return None


@_fuzz_settings(2)
@given(st.lists(st.one_of(mutant().map(lambda m: _dump(m[0])), broken_text()), min_size=40, max_size=40))
def test_check_subprocess_prints_exactly_the_loader_lines_and_writes_nothing(drawn):
    with tempfile.TemporaryDirectory() as cases, tempfile.TemporaryDirectory() as cwd:
        files = []
        for index, text in enumerate(drawn):
            file = Path(cases) / f"m{index:02d}" / "case.yaml"
            file.parent.mkdir()
            file.write_text(text, encoding="utf-8")
            files.append(file)
        expected = {f: _expected_lines(f) for f in files}
        result = _flipbench(["check", "-q", *map(str, files)], Path(cwd))
        assert "Traceback" not in result.stderr
        bad = [f for f in files if expected[f] is not None]
        assert result.returncode == (2 if bad else 0), result.stderr
        assert result.stderr.splitlines() == [line for f in files for line in expected[f] or []]
        assert not any(Path(cwd).iterdir()), "flipbench check wrote into its working folder"


@_fuzz_settings(4)
@given(mutant().filter(lambda m: m[2] in ("rename", "non_finite")))
def test_run_subprocess_refuses_a_bad_case_before_writing_anything(drawn):
    with tempfile.TemporaryDirectory() as cases, tempfile.TemporaryDirectory() as cwd:
        file = Path(cases) / "case.yaml"
        file.write_text(_dump(drawn[0]), encoding="utf-8")
        result = _flipbench(["run", str(file), "--out", "out"], Path(cwd))
        assert result.returncode == 2, result.stdout + result.stderr
        assert "Traceback" not in result.stderr
        assert result.stderr.splitlines() == _expected_lines(file)
        assert not any(Path(cwd).iterdir()), "a refused run wrote files"
        assert sorted(p.name for p in Path(cases).iterdir()) == ["case.yaml"]
