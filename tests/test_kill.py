"""Nothing is lost: kill -9 in the middle of `flipbench run` or `flipbench sweep`, for real.

A SIGKILL gives the process no chance to clean up, so the only protection
is that every file is written under a temporary name and renamed. After the
kill, every file under its final name must parse completely (CSV, JSON,
VTU, VTI, PVD, and every file the PVD names must exist); temporary
leftovers (`.NAME.tmp-*`) are allowed. A re-run then completes: `run` with
--overwrite, `sweep` by resuming from its cache.

The kills land where they do the most harm, held there by the pause points
of flipbench.fault_points (tests/cli_processes.py): an output appended to
the tables but not yet committed by summary.json, a file written under its
temporary name but not yet renamed, a sweep with one point cached and three
not.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from cli_processes import kill_9, start, wait_paused
from flipbench import output

ROOT = Path(__file__).resolve().parents[1]
DAM = ROOT / "cases" / "dam_break_2d"
SMALL_DAM = ["--set", "domain.refine=0.25", "--set", "time.end=0.4"]  # 40x40x1 cells, 200 steps
TINY = ROOT / "cases" / "stress" / "tiny_grid"


def _rows(path: Path) -> int:
    try:
        return len(pd.read_csv(path))
    except (OSError, pd.errors.EmptyDataError, pd.errors.ParserError):
        return 0


def _assert_parses(path: Path) -> None:
    """The file is complete: its reader gets through all of it."""
    suffix = path.suffix
    if suffix == ".csv":
        pd.read_csv(path)
    elif suffix == ".json":
        json.loads(path.read_text(encoding="utf-8"))
    elif suffix == ".vti":
        fields, _, _ = output.read_image_vti(path)
        assert fields
    elif suffix == ".vtu":
        import meshio

        mesh = meshio.read(path)
        assert mesh.points.ndim == 2 and mesh.points.shape[1] == 3 and len(mesh.points) > 0
        assert {"velocity", "id"} <= set(mesh.point_data)
        assert all(len(values) == len(mesh.points) for values in mesh.point_data.values())
    elif suffix == ".pvd":
        for _, _, name in output.read_pvd(path):
            _assert_parses(path.parent / name)
    elif suffix == ".vtm":
        for name in output.read_vtm(path).values():
            _assert_parses(path.parent / name)
    elif suffix == ".txt":
        path.read_text(encoding="utf-8")
    else:
        pytest.fail(f"unexpected file {path}")


def _assert_every_final_file_parses(root: Path) -> int:
    finals = [p for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")]
    for path in finals:
        _assert_parses(path)
    return len(finals)


@pytest.mark.parametrize("solver, rows", [("python", 2), ("cpp", 5)])
def test_sigkill_during_run_leaves_only_complete_files_and_a_rerun_completes(tmp_path, solver, rows):
    args = ["run", str(DAM), "--solver", solver, "--out", "out", *SMALL_DAM, "--threads", "1"]
    folder, markers = tmp_path / "out" / "dam_break_2d" / solver, tmp_path / "markers"
    markers.mkdir()
    process = start(args, tmp_path, pause="uncommitted", markers=markers, skip=rows)
    wait_paused(process, markers, "uncommitted")  # output `rows` is in the tables, not in summary.json
    kill_9(process)
    assert _rows(folder / "metrics.csv") == rows + 1
    assert _assert_every_final_file_parses(folder) >= 3
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "running" and summary["outputs"] == rows
    from flipbench import run_folder  # every table ends at the output summary.json committed

    metrics = run_folder.read_table(folder, "metrics.csv", summary)
    steps = run_folder.read_table(folder, "steps.csv", summary)
    assert len(metrics) == summary["outputs"] and len(steps) == summary["steps"]
    assert int(metrics["step"].iloc[-1]) == summary["steps"]
    assert steps.empty or int(steps["step"].iloc[-1]) == summary["steps"]
    assert run_folder.effective_status(folder, summary) == "interrupted"  # nobody holds its lock
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", *args, "--overwrite"], check=False,
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["sim_time"] == pytest.approx(0.4)
    _assert_every_final_file_parses(folder)
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")], "--overwrite starts clean"


def test_sigkill_between_a_files_write_and_its_rename_leaves_only_whole_files(tmp_path):
    args = ["run", str(DAM), "--solver", "python", "--out", "out", *SMALL_DAM]
    folder, markers = tmp_path / "out" / "dam_break_2d" / "python", tmp_path / "markers"
    markers.mkdir()
    process = start(args, tmp_path, pause="rename", markers=markers, skip=12)  # a few outputs in
    wait_paused(process, markers, "rename")
    kill_9(process)
    (leftover,) = [p.name for p in folder.iterdir() if ".tmp-" in p.name]  # the file killed before its rename
    final = folder / leftover[1:leftover.index(".tmp-")]
    assert _assert_every_final_file_parses(folder) >= 3
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "running" and summary["outputs"] >= 1
    print(f"killed before renaming {leftover} to {final.name} ({'the previous version stays' if final.exists() else 'new'})")


def test_rerun_without_overwrite_refuses_to_touch_a_killed_run(tmp_path):
    args = ["run", str(DAM), "--solver", "python", "--out", "out", *SMALL_DAM]
    folder = tmp_path / "out" / "dam_break_2d" / "python"
    markers = tmp_path / "markers"
    markers.mkdir()
    process = start(args, tmp_path, pause="uncommitted", markers=markers, skip=1)
    wait_paused(process, markers, "uncommitted")
    kill_9(process)
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    refused = subprocess.run([sys.executable, "-m", "flipbench.cli", *args], check=False, cwd=tmp_path,
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "--overwrite" in refused.stderr
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


SWEEP = """\
sweep: 1
name: kill_test
threads: 1
studies:
  - name: tiny
    case: {case}
    solvers: [python]
    set: [time.max_steps=40, time.end=10]
    design: grid
    axes:
      transfer.flip_ratio: [0.6, 0.7, 0.8, 0.9]
"""


def test_sigkill_during_sweep_keeps_finished_points_and_a_rerun_resumes(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SWEEP.format(case=TINY))
    args = ["sweep", str(sweep), "--out", "out", "--workers", "1", "--no-progress"]
    points = tmp_path / "out" / "kill_test" / "points"

    def finished() -> int:
        return len([p for p in points.glob("*.json")]) if points.is_dir() else 0

    markers = tmp_path / "markers"
    markers.mkdir()
    process = start(args, tmp_path, pause="point_stored", markers=markers)
    wait_paused(process, markers, "point_stored")  # the first point is cached, three are not
    kill_9(process)
    kept = finished()
    assert kept == 1
    assert _assert_every_final_file_parses(tmp_path / "out") >= kept
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", *args], check=False, cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{kept} from the cache" in done.stdout, done.stdout
    assert finished() == 4
    assert len(pd.read_csv(tmp_path / "out" / "kill_test" / "results.csv")) == 4
    _assert_every_final_file_parses(tmp_path / "out")
