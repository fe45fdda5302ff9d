"""Run folders: one writer at a time, --overwrite never leaves half a run, appended tables with
summary.json as the commit, and readers (compare, validate --run, gate --results) that refuse
broken, running, killed or foreign runs with one line and exit 2 (issue 17 points 1-3, 5)."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pandas as pd
import pytest
from conftest import DAM_BREAK_2D, SMALL_DAM, FakeSolver, fake_factory
from flipbench import gate, gate_runs, run_folder, runner
from flipbench.cases import load_case
from flipbench.cli import main


@pytest.fixture
def loaded(small_dam):
    return small_dam


def _run(loaded, out, **kw):
    return runner.run_case(loaded, "fake", out, solver_factory=fake_factory, **kw)


def _last_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, never a traceback
    return err[0]


def test_a_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path, loaded, capsys):
    folder = runner.run_folder(tmp_path, loaded.case, "python")
    lock = run_folder.claim(folder)  # a live writer (this process) holds the folder
    try:
        with pytest.raises(run_folder.RunFolderInUse, match=f"in use by pid {os.getpid()}"):
            run_folder.claim(folder, overwrite=True)
        code = main(["run", str(DAM_BREAK_2D), "--solver", "python", "--out", str(tmp_path),
                     "--overwrite", *[a for s in SMALL_DAM for a in ("--set", s)]])
        assert code == 2 and f"in use by pid {os.getpid()}" in _last_line(capsys)
    finally:
        lock.release()
    run_folder.claim(folder).release()  # released: the next writer gets it


def test_overwrite_renames_the_old_run_aside_and_leaves_no_trace(tmp_path, loaded):
    first = _run(loaded, tmp_path)
    (tmp_path / loaded.case.name / ".fake.old-killed").mkdir()  # a delete killed half-way earlier
    second = _run(loaded, tmp_path, overwrite=True)
    assert second.status == "completed" and first.folder == second.folder
    assert sorted(p.name for p in first.folder.parent.iterdir()) == [".fake.lock", "fake"]


def test_overwrite_interrupted_during_the_delete_leaves_no_half_run_under_the_name(tmp_path, loaded,
                                                                                   monkeypatch):
    _run(loaded, tmp_path)
    folder = runner.run_folder(tmp_path, loaded.case, "fake")

    def killed(path, ignore_errors=False):
        victims = sorted(p for p in path.iterdir())
        for p in victims[: len(victims) // 2]:
            p.unlink()
        raise KeyboardInterrupt  # as if killed while deleting

    monkeypatch.setattr(run_folder.shutil, "rmtree", killed)
    with pytest.raises(KeyboardInterrupt):
        run_folder.claim(folder, overwrite=True)
    assert not folder.exists(), "the half-deleted run is not under the run's name"
    monkeypatch.undo()
    run_folder.claim(folder).release()
    assert list(folder.parent.glob(".fake.old-*")) == []  # the next writer removes the leftover


def test_tables_are_appended_per_output_never_rewritten(tmp_path, loaded):
    seen: list[tuple[int, int]] = []
    folder = runner.run_folder(tmp_path, loaded.case, "fake")

    def watch(_stats):
        info = os.stat(folder / "steps.csv")
        seen.append((info.st_ino, info.st_size))

    result = _run(loaded, tmp_path, on_step=watch)
    assert result.status == "completed"
    inodes = {inode for inode, _ in seen}
    sizes = [size for _, size in seen]
    assert len(inodes) == 1, "steps.csv was replaced, not appended to"
    assert sizes == sorted(sizes) and sizes[-1] < os.stat(folder / "steps.csv").st_size
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["tables"]["steps.csv"]["rows"] == len(pd.read_csv(folder / "steps.csv")) == summary["steps"]
    assert summary["outputs"] == len(pd.read_csv(folder / "metrics.csv"))


def test_rows_past_the_commit_are_not_part_of_the_run(tmp_path, loaded):
    folder = _run(loaded, tmp_path).folder
    summary = json.loads((folder / "summary.json").read_text())
    with open(folder / "metrics.csv", "a") as f:
        f.write("9.0,999,1,0")  # a killed append: a partial row of an output never committed
    table = run_folder.read_table(folder, "metrics.csv", summary)
    assert len(table) == summary["outputs"] and table["time"].iloc[-1] == pytest.approx(0.05)


def _mark_running(folder):
    path = folder / "summary.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "status": "running"}))


def test_a_running_summary_without_a_lock_holder_is_reported_interrupted(tmp_path, loaded, capsys):
    a = _run(loaded, tmp_path / "a").folder
    b = _run(loaded, tmp_path / "b").folder
    _mark_running(b)  # killed: nobody holds its lock
    assert run_folder.effective_status(b, json.loads((b / "summary.json").read_text())) == "interrupted"
    assert main(["compare", str(a), str(b), "--out", str(tmp_path)]) == 2
    assert "interrupted" in _last_line(capsys)
    lock = run_folder.RunFolderLock(b).acquire()  # now a live writer holds it
    try:
        assert main(["compare", str(a), str(b), "--out", str(tmp_path)]) == 2
        assert f"still going (pid {os.getpid()})" in _last_line(capsys)
    finally:
        lock.release()


@pytest.mark.parametrize("damage", ["truncated_steps", "truncated_metrics", "mixed_case", "crashed",
                                    "missing_vtk"])
def test_compare_refuses_a_damaged_run(tmp_path, loaded, capsys, damage):
    a = _run(loaded, tmp_path / "a").folder
    b = _run(loaded, tmp_path / "b").folder
    if damage.startswith("truncated"):
        name = "steps.csv" if damage == "truncated_steps" else "metrics.csv"
        lines = (b / name).read_text().splitlines()
        (b / name).write_text("\n".join(lines[:-2]) + "\n")
    elif damage == "mixed_case":
        case = json.loads((b / "case.json").read_text())
        (b / "case.json").write_text(json.dumps({**case, "seed": 99}))
    elif damage == "crashed":
        summary = json.loads((b / "summary.json").read_text())
        (b / "summary.json").write_text(json.dumps({**summary, "status": "crashed", "error": "boom"}))
    else:
        next(b.glob("grid_*.vti")).unlink()
    assert main(["compare", str(a), str(b), "--out", str(tmp_path)]) == 2
    assert str(b) in _last_line(capsys)


def test_gate_reports_truncated_tables_as_broken_not_ok_or_regression(tmp_path, capsys,
                                                                       fake_solver_factory):
    (entry,), _ = gate_runs.select(["stress_single_particle"])
    for solver in gate.SOLVERS:
        runner.run_case(entry.load(), solver, tmp_path / "r", solver_factory=fake_solver_factory)
    for solver, name in (("cpp", "steps.csv"), ("python", "metrics.csv")):
        path = tmp_path / "r" / entry.name / solver / name
        path.write_text("\n".join(path.read_text().splitlines()[:-1]) + "\n")
    code = main(["gate", "--only", entry.name, "--results", str(tmp_path / "r"),
                 "--baseline", str(tmp_path / "none")])
    err = capsys.readouterr().err
    assert code == 2
    assert f"BROKEN: {entry.name} cpp run" in err and f"BROKEN: {entry.name} python run" in err
    assert "rows, but summary.json records" in err


def _validate_args(run_path, *sets):
    return ["validate", str(DAM_BREAK_2D), "--solver", "python", "--run", str(run_path),
            *[a for s in (*SMALL_DAM, *sets) for a in ("--set", s)]]


def _python_run(loaded, out):
    """A run folder in the python slot, made by the fake solver."""
    return runner.run_case(loaded, "python", out, solver_factory=fake_factory)


def test_validate_refuses_a_killed_run_and_writes_nothing_into_it(tmp_path, loaded, capsys):
    folder = _python_run(loaded, tmp_path).folder
    _mark_running(folder)
    assert main(_validate_args(folder)) == 2
    assert "interrupted" in _last_line(capsys)
    assert not (folder / "validation.json").exists()


def test_validate_refuses_a_run_of_another_case(tmp_path, loaded, capsys):
    folder = _python_run(loaded, tmp_path).folder
    assert main(_validate_args(folder, "seed=7")) == 2
    line = _last_line(capsys)
    assert "was not run from this case" in line and "seed" in line
    assert not (folder / "validation.json").exists()


class NanSolver(FakeSolver):
    """Velocities turn NaN on the step that lands on the first output, as an overflowing solve would."""

    def step(self):
        stats = super().step()
        if abs(self._time - self.case.time.output_every) < 1e-12:
            self._v[:] = np.nan
        return stats


def test_the_run_loop_refuses_to_record_a_non_finite_state(tmp_path, loaded):
    result = runner.run_case(loaded, "fake", tmp_path,
                             solver_factory=lambda n, c, p, threads=None: NanSolver(c, p, threads))
    assert result.status == "crashed" and result.exit_code == 2
    assert "not finite" in result.error


def test_numpy_solver_raises_on_a_non_finite_velocity():
    from flipbench.seeding import seed_particles
    from flipbench_numpy import NumpySolver
    from flipbench_numpy.timestep import UnstableStepError

    case = load_case(DAM_BREAK_2D, SMALL_DAM).case
    solver = NumpySolver(case, seed_particles(case))
    solver.step()
    solver._v[0, 0] = np.nan
    with pytest.raises(UnstableStepError, match="not finite"):
        solver.step()


def test_run_onto_a_file_or_a_symlinked_folder_is_one_line_exit_2(tmp_path, capsys):
    sets = [a for s in SMALL_DAM for a in ("--set", s)]
    (tmp_path / "file").write_text("x")
    assert main(["run", str(DAM_BREAK_2D), "--solver", "python", "--out", str(tmp_path / "file"), *sets]) == 2
    assert "file" in _last_line(capsys)
    (tmp_path / "o" / "dam_break_2d").mkdir(parents=True)
    (tmp_path / "o" / "dam_break_2d" / "python").symlink_to(tmp_path / "nowhere")
    assert main(["run", str(DAM_BREAK_2D), "--solver", "python", "--out", str(tmp_path / "o"), *sets]) == 2
    assert "symbolic link" in _last_line(capsys)


def test_a_full_disk_mid_run_is_a_crashed_run_with_a_summary(tmp_path, loaded, monkeypatch):
    calls = {"n": 0}
    real = os.write

    def full(fd, data):
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError(28, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(run_folder.os, "write", full)
    result = _run(loaded, tmp_path)
    assert result.status == "crashed" and "No space left on device" in result.error
    summary = json.loads((result.folder / "summary.json").read_text())
    assert summary["status"] == "crashed"


@pytest.mark.parametrize("threads", ["0", "100000", str(2**31)])
def test_threads_out_of_range_are_refused_before_running(tmp_path, capsys, threads):
    code = main(["run", str(DAM_BREAK_2D), "--solver", "cpp", "--out", str(tmp_path), "--threads", threads,
                 *[a for s in SMALL_DAM for a in ("--set", s)]])
    assert code == 2 and "--threads must be between 1 and" in _last_line(capsys)
    assert not any(tmp_path.iterdir())


def test_stdout_that_cannot_be_written_is_exit_2_not_a_traceback(tmp_path):
    import subprocess
    import sys

    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "flipbench.cli", "schema"], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=60, check=False)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_copying_a_run_keeps_it_readable(tmp_path, loaded):
    """A copied folder has no lock file beside it: completed stays completed."""
    folder = _run(loaded, tmp_path / "a").folder
    copy = tmp_path / "elsewhere" / "fake"
    shutil.copytree(folder, copy)
    assert run_folder.inspect(copy).summary["status"] == "completed"


@pytest.mark.parametrize("entry", ["[]", "{}", "null", '{"key": "other", "result": {}}'])
def test_a_broken_sweep_cache_entry_is_run_again_not_read(tmp_path, entry):
    from flipbench.sweep import load_sweep, run_points
    from test_sweep import fake_point, fake_version, write_sweep

    points = load_sweep(write_sweep(tmp_path)).points
    run_points(points, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    victim = min((tmp_path / "out" / "points").glob("*.json"))
    victim.write_text(entry)
    again = run_points(points, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    assert (again.ran, again.cached) == (1, len(points) - 1)
    assert json.loads(victim.read_text())["key"] == victim.stem


@pytest.mark.parametrize("damage", ["truncated", "directory"])
def test_validate_of_a_run_with_a_damaged_grid_file_is_one_line_exit_2(tmp_path, capsys, damage):
    case = DAM_BREAK_2D.parents[1] / "hydrostatic_tank"
    sets = ["time.end=0.02", "domain.refine=0.5"]
    loaded_tank = load_case(case, sets)
    folder = runner.run_case(loaded_tank, "python", tmp_path, solver_factory=fake_factory).folder
    grid = max(folder.glob("grid_*.vti"))
    if damage == "truncated":
        grid.write_bytes(grid.read_bytes()[:200])
    else:
        grid.unlink()
        grid.mkdir()
    code = main(["validate", str(case), "--solver", "python", "--run", str(folder),
                 *[a for s in sets for a in ("--set", s)]])
    out = capsys.readouterr()
    assert code == 2, out
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and "grid_" in lines[0] and "internal error" not in lines[0]


@pytest.mark.robustness  # loads the report machinery: not a fast-tier test
def test_report_onto_a_file_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert main(["report", "--quick", "--out", str(tmp_path / "afile")]) == 2
    line = _last_line(capsys)
    assert "afile" in line and "internal error" not in line
