"""Safety: YAML is data only, a case cannot write outside its run folder, bindings check arrays.

- No YAML tag can construct a Python object or run code, from a file or a
  `--set` override, and an alias bomb is refused instead of eating memory.
- Nothing in a case reaches the filesystem as a path: the name (the run
  sub-folder) is restricted to [A-Za-z0-9_-], tested end to end with
  `flipbench run`; `base:` only reads; solver names are a fixed choice.
- Both solvers refuse particle arrays of the wrong shape or dtype, of
  different lengths, or with NaN/Inf, with a ValueError/TypeError naming the
  problem: never a crash, never a silent run on garbage.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from flipbench import runner
from flipbench.cases import CaseError, load_case
from flipbench.seeding import Particles, seed_particles
from flipbench.solver_api import make_solver

ROOT = Path(__file__).resolve().parents[1]
TANK = ROOT / "cases" / "hydrostatic_tank" / "case.yaml"
TINY = ROOT / "cases" / "stress" / "tiny_grid" / "case.yaml"


def _flipbench(args: list[str], cwd: Path, memory_limit: int | None = None,
               timeout: float = 120) -> subprocess.CompletedProcess:
    def limit():  # runs in the child: cap its address space so a bomb cannot hurt the machine
        if memory_limit:
            resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    return subprocess.run([sys.executable, "-m", "flipbench.cli", *args], check=False, cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, preexec_fn=limit)


def _files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# --------------------------------------------------------------------------- YAML


PYTHON_TAGS = [
    '!!python/object/apply:os.system ["touch {marker}"]',
    '!!python/object/new:os.system ["touch {marker}"]',
    "!!python/name:os.system",
    "!!python/module:os",
    '!!python/object:pathlib.Path {{}}',
]


@pytest.mark.parametrize("tag", PYTHON_TAGS, ids=lambda t: t.split()[0].split(":")[1])
def test_python_object_tag_in_a_file_is_refused_and_never_runs(tmp_path, tag):
    marker = tmp_path / "PWNED"
    text = TANK.read_text().replace("name: hydrostatic_tank", "name: " + tag.format(marker=marker))
    (tmp_path / "case.yaml").write_text(text)
    with pytest.raises(CaseError) as info:
        load_case(tmp_path / "case.yaml")
    (issue,) = info.value.issues
    assert issue.path == ("name",) and "not allowed" in issue.message
    assert not marker.exists()


def test_python_object_tag_in_an_override_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "PWNED"
    with pytest.raises(CaseError) as info:
        load_case(TANK, [f"name=!!python/object/apply:os.system ['touch {marker}']"])
    (issue,) = info.value.issues
    assert str(issue).startswith("--set #1") and issue.path == ("name",)
    assert not marker.exists()


def _alias_bomb(levels: int = 9, fan_out: int = 10) -> str:
    """'Billion laughs': each anchor lists the previous one fan_out times (10^9 leaves)."""
    lines = ["schema: 1", "name: bomb", "domain: {size: [1, 1, 1], cells: [4, 4, 4]}",
             "description: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * fan_out) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_yaml_alias_bomb_is_refused_quickly_within_bounded_memory(tmp_path):
    (tmp_path / "case.yaml").write_text(_alias_bomb())
    try:
        result = _flipbench(["check", "case.yaml"], tmp_path, memory_limit=2 * 2**30, timeout=15)
    except subprocess.TimeoutExpired:
        pytest.fail("flipbench check was still expanding YAML aliases after 15 s")
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert lines and all(line.startswith("case.yaml:") for line in lines), lines


# --------------------------------------------------------------------------- paths


ESCAPING_NAMES = ["../escape", "../../escape", "/tmp/flipbench-escape", "a/b", "..", ".", "a\\b", "", "~root"]


@pytest.mark.parametrize("name", ESCAPING_NAMES)
def test_case_name_that_is_a_path_is_refused(name):
    with pytest.raises(CaseError) as info:
        load_case(TANK, [f"name='{name}'"])
    assert [i.path for i in info.value.issues] == [("name",)]


@pytest.mark.parametrize("name", ["../escape", "/tmp/flipbench-escape-e2e"])
def test_run_with_an_escaping_name_writes_nothing_anywhere(tmp_path, name):
    cwd = tmp_path / "work"
    cwd.mkdir()
    result = _flipbench(["run", str(TINY), "--solver", "python", "--out", "out", "--set", f"name={name}"], cwd)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "name" in result.stderr
    assert _files_under(tmp_path) == ["work"]
    assert not Path("/tmp/flipbench-escape-e2e").exists()


def test_run_writes_only_inside_out_case_solver(tmp_path, fake_solver_factory):
    loaded = load_case(TINY, ["time.max_steps=3"])
    result = runner.run_case(loaded, "python", tmp_path / "out", solver_factory=fake_solver_factory)
    assert result.status == "completed"
    written = _files_under(tmp_path)
    assert written and all(p == "out" or p.startswith("out/stress_tiny_grid") for p in written), written
    assert result.folder.resolve() == (tmp_path / "out" / "stress_tiny_grid" / "python").resolve()


def test_solver_name_is_a_fixed_choice(tmp_path):
    result = _flipbench(["run", str(TINY), "--solver", "../../x", "--out", "out"], tmp_path)
    assert result.returncode == 2 and "invalid choice" in result.stderr
    assert _files_under(tmp_path) == []


@pytest.mark.parametrize("base", ["/etc/passwd", "../../../../../../etc"])
def test_base_pointing_at_a_system_file_is_refused(tmp_path, base):
    case = tmp_path / "variant" / "case.yaml"
    case.parent.mkdir()
    case.write_text(f"base: {base}\nname: variant\n")
    with pytest.raises(CaseError) as info:
        load_case(case)
    assert info.value.issues and all("\n" not in str(i) for i in info.value.issues)
    assert _files_under(tmp_path) == ["variant", "variant/case.yaml"]


@pytest.mark.parametrize("base", ["/dev/zero", "/proc/self"])
def test_base_pointing_at_an_endless_file_is_refused_within_bounded_memory(tmp_path, base):
    case = tmp_path / "variant" / "case.yaml"
    case.parent.mkdir()
    case.write_text(f"base: {base}\nname: variant\n")
    result = _flipbench(["check", str(case)], tmp_path, memory_limit=2 * 2**30, timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert lines and all(":" in line for line in lines) and len(lines) <= 5, lines
    assert _files_under(tmp_path) == ["variant", "variant/case.yaml"]


SWEEP = """\
sweep: 1
name: {name}
threads: 1
studies:
  - name: tiny
    case: {case}
    solvers: [python]
    set: [time.max_steps=2]
    axes:
      transfer.scheme: [flip]
"""


@pytest.mark.parametrize("name", ["../../escaped", "{tmp}/absolute_escaped"])
def test_sweep_name_cannot_escape_the_output_folder(tmp_path, name):
    (tmp_path / "work").mkdir()
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SWEEP.format(name=name.format(tmp=tmp_path), case=TINY))
    result = _flipbench(["sweep", str(sweep), "--out", "out", "--workers", "1", "--no-progress"],
                        tmp_path / "work")
    escaped = [p for p in _files_under(tmp_path) if not p.startswith(("work", "sweep.yaml"))]
    assert escaped == [], escaped
    assert result.returncode == 2 and "name" in result.stderr


# --------------------------------------------------------------------------- solver bindings


SOLVERS = ["cpp", "python"]


def _tiny():
    case = load_case(TINY).case
    return case, seed_particles(case)


def _with_nan(array: np.ndarray, value: float) -> np.ndarray:
    out = array.copy()
    out[len(out) // 2, 1] = value
    return out


BAD_ARRAYS = {
    "positions_two_columns": lambda p: Particles(np.ascontiguousarray(p.positions[:, :2]), p.velocities),
    "positions_transposed": lambda p: Particles(np.ascontiguousarray(p.positions.T), p.velocities),
    "positions_flat": lambda p: Particles(p.positions.ravel(), p.velocities),
    "velocities_one_row_short": lambda p: Particles(p.positions, p.velocities[:-1].copy()),
    "positions_nan": lambda p: Particles(_with_nan(p.positions, np.nan), p.velocities),
    "positions_inf": lambda p: Particles(_with_nan(p.positions, np.inf), p.velocities),
    "velocities_nan": lambda p: Particles(p.positions, _with_nan(p.velocities, np.nan)),
    "velocities_minus_inf": lambda p: Particles(p.positions, _with_nan(p.velocities, -np.inf)),
    "positions_complex": lambda p: Particles(p.positions.astype(np.complex64), p.velocities),
    "positions_strings": lambda p: Particles(p.positions.astype(str), p.velocities),
    "positions_objects": lambda p: Particles(p.positions.astype(object), p.velocities),
}


@pytest.mark.parametrize("bad", sorted(BAD_ARRAYS))
@pytest.mark.parametrize("solver", SOLVERS)
def test_solver_refuses_bad_particle_arrays_with_a_clear_error(solver, bad):
    case, good = _tiny()
    with pytest.raises((ValueError, TypeError)) as info:
        make_solver(solver, case, BAD_ARRAYS[bad](good))
    message = str(info.value).lower()
    assert any(word in message for word in ("position", "velocit", "particle")), message


@pytest.mark.parametrize("solver", SOLVERS)
def test_solver_accepts_the_harness_particles(solver):
    case, good = _tiny()
    solver = make_solver(solver, case, good)
    assert solver.positions.shape == good.positions.shape
    assert np.all(np.isfinite(solver.positions))


STRIDED = {
    "reversed_rows": lambda a: a[::-1],
    "fortran_order": np.asfortranarray,
    "every_other_column": lambda a: np.repeat(a, 2, axis=1)[:, ::2],
}


@pytest.mark.parametrize("layout", sorted(STRIDED))
@pytest.mark.parametrize("solver", SOLVERS)
def test_solver_reads_non_contiguous_arrays_by_their_strides(solver, layout):
    case, good = _tiny()
    x, v = STRIDED[layout](good.positions), STRIDED[layout](good.velocities)
    built = make_solver(solver, case, Particles(x, v))
    ids = np.asarray(built.particle_ids)
    np.testing.assert_array_equal(np.asarray(built.positions, dtype=np.float32), x[ids])
    np.testing.assert_array_equal(np.asarray(built.velocities, dtype=np.float32), v[ids])


@pytest.mark.parametrize("view", ["positions", "velocities", "u", "cell_type"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_solver_views_cannot_be_written_through(solver, view):
    case, good = _tiny()
    built = make_solver(solver, case, good)
    built.step()
    array = getattr(built, view)
    with pytest.raises(ValueError, match="read-only"):
        array[(0,) * array.ndim] = 1


def test_memory_limit_override_is_respected_before_anything_runs(tmp_path):
    env = {**os.environ, "FLIPBENCH_MEMORY_LIMIT": "1000"}  # 1 kB: every real case is too big
    result = subprocess.run([sys.executable, "-m", "flipbench.cli", "run", str(TANK), "--out", "out"],
                            check=False, cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 2 and "GiB" in result.stderr and "Traceback" not in result.stderr
    assert _files_under(tmp_path) == []
