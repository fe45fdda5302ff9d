"""Nothing mixed, nothing half-deleted: real `flipbench run` processes racing and killed (issue 17
points 1-3). Slow (tens of processes): the `robustness` tier (tox -e robustness).

Each test holds the processes at a pause point of flipbench.fault_points
(tests/cli_processes.py), so the situation it tests is known to have arisen:

- 10 racing pairs: two runs of different seeds into one folder, both with --overwrite, both held
  at the lock until both are there, then released together. Exactly one may write it; the
  other exits 2 ("in use by pid N") or, if it got the lock after the first ended, replaces it
  whole. The folder is then one complete run, the case of a winner.
- a run holding the folder: a second writer is refused, naming the holder's pid.
- 10 kill -9 during --overwrite of a 400-file run: half with the old run renamed aside and half
  of it deleted (the delete cut short), half with the new run's output appended to its tables
  but not yet committed by summary.json. The folder's name then holds nothing, or the new run
  consistent up to its last committed output; never a half-deleted old run.
- the aside leftover of a killed delete goes at the next claim of the folder.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from cli_processes import kill_9, start, wait_paused
from flipbench import output, run_folder

pytestmark = pytest.mark.robustness

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "cases" / "stress" / "tiny_grid"
DAM = ROOT / "cases" / "dam_break_2d"
PAIRS = KILLS = 10


def _seed_of(folder: Path) -> int:
    return json.loads((folder / "case.json").read_text())["seed"]


def _run_tiny(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flipbench.cli", "run", str(TINY), "--solver", "python",
                           "--out", "out", *extra], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          check=False)


def test_racing_pairs_never_mix_a_folder(tmp_path):
    folder = tmp_path / "out" / "stress_tiny_grid" / "python"
    outcomes = {"one_refused_in_use": 0, "sequential_overwrite": 0, "mixed": 0}
    raced = 0
    for pair in range(PAIRS):
        markers = tmp_path / f"pair{pair}"
        markers.mkdir()
        procs = {seed: start(["run", str(TINY), "--solver", "python", "--out", "out", "--overwrite",
                              "--set", f"seed={seed}"], tmp_path, pause="claim", markers=markers)
                 for seed in (2 * pair + 1, 2 * pair + 2)}
        held = [wait_paused(proc, markers, "claim") for proc in procs.values()]
        raced += 1  # both are alive and at the lock at once: they overlap
        for marker in held:
            marker.unlink()  # released together, they race for the lock
        codes, errors = {}, {}
        for seed, proc in procs.items():
            _, errors[seed] = proc.communicate(timeout=300)
            codes[seed] = proc.returncode
        winners = [s for s, c in codes.items() if c in (0, 1)]
        refused = [s for s, c in codes.items() if c == 2]
        assert all("Traceback" not in e for e in errors.values()), errors
        assert len(winners) + len(refused) == 2, (codes, errors)
        for seed in refused:
            assert "in use by pid" in errors[seed], errors[seed]
        try:
            info = run_folder.inspect(folder)
        except run_folder.RunFolderBroken:
            outcomes["mixed"] += 1
            continue
        if _seed_of(info.folder) not in winners:
            outcomes["mixed"] += 1
        elif refused:
            outcomes["one_refused_in_use"] += 1
        else:
            outcomes["sequential_overwrite"] += 1
    print(f"racing pairs (all {raced} held at the lock together, then released): {outcomes}")
    assert raced == PAIRS
    assert outcomes["mixed"] == 0 and sum(outcomes.values()) == PAIRS


def test_a_second_writer_is_refused_while_the_first_holds_the_folder(tmp_path):
    folder = tmp_path / "out" / "stress_tiny_grid" / "python"
    markers = tmp_path / "markers"
    markers.mkdir()
    first = start(["run", str(TINY), "--solver", "python", "--out", "out", "--set", "seed=3"], tmp_path,
                  pause="claimed", markers=markers)
    held = wait_paused(first, markers, "claimed")  # it holds the lock and has not written yet
    second = _run_tiny(tmp_path, "--overwrite", "--set", "seed=4")
    assert second.returncode == 2 and f"in use by pid {first.pid}" in second.stderr, second.stderr[-2000:]
    held.unlink()
    _, err = first.communicate(timeout=300)
    assert first.returncode in (0, 1), err[-2000:]
    assert _seed_of(run_folder.inspect(folder).folder) == 3


def _consistent_new_run(folder: Path) -> bool:
    """A (killed) run whose files agree with its summary.json's commit."""
    summary = json.loads((folder / "summary.json").read_text())
    metrics = run_folder.read_table(folder, "metrics.csv", summary)
    steps = run_folder.read_table(folder, "steps.csv", summary)
    if len(metrics) != summary["outputs"] or len(steps) != summary["steps"]:
        return False
    if len(metrics) and int(metrics["step"].iloc[-1]) != summary["steps"]:
        return False
    pvd = folder / "series.pvd"
    named = output.read_pvd(pvd) if pvd.exists() else []
    return all((folder / name).is_file() for _, _, name in named)


def _half_deleted(folder: Path) -> bool:
    return (folder / "series.pvd").is_file() and any(
        not (folder / name).is_file() for _, _, name in output.read_pvd(folder / "series.pvd"))


def test_kill_during_overwrite_never_leaves_a_half_deleted_run(tmp_path):
    sets = ["--set", "domain.refine=0.25", "--set", "time.end=0.1", "--set", "time.output_every=0.0005",
            "--set", "checks.references={}"]
    base = tmp_path / "base"
    made = subprocess.run([sys.executable, "-m", "flipbench.cli", "run", str(DAM), "--solver", "python",
                           "--out", str(base), *sets], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600, check=False)
    assert made.returncode in (0, 1), made.stderr[-2000:]
    old = base / "dam_break_2d" / "python"
    assert len(list(old.iterdir())) > 400
    counts = {"killed_in_delete": 0, "killed_before_commit": 0, "empty_or_absent": 0, "old_intact": 0,
              "new_consistent": 0, "half_deleted": 0, "mixed": 0}
    for kill in range(KILLS):
        out, markers = tmp_path / f"k{kill}", tmp_path / f"m{kill}"
        markers.mkdir()
        target = out / "dam_break_2d" / "python"
        shutil.copytree(old, target)
        in_delete = kill % 2 == 0
        point = "aside" if in_delete else "uncommitted"
        proc = start(["run", str(DAM), "--solver", "python", "--out", str(out), "--overwrite",
                      "--set", "seed=5", *sets], tmp_path, pause=point, markers=markers,
                     skip=0 if in_delete else kill // 2)
        wait_paused(proc, markers, point)
        if in_delete:  # the old run is renamed aside; delete half of it, as a kill inside rmtree would
            (aside,) = target.parent.glob(".python.old-*")
            assert not target.exists() and len(list(aside.iterdir())) > 400
            for path in sorted(aside.iterdir())[::2]:
                path.unlink()
            counts["killed_in_delete"] += 1
        else:  # output kill // 2 of the new run is in its tables, not yet in summary.json
            summary = json.loads((target / "summary.json").read_text())
            assert _seed_of(target) == 5 and summary["outputs"] == kill // 2
            assert len(pd.read_csv(target / "metrics.csv")) == summary["outputs"] + 1
            counts["killed_before_commit"] += 1
        kill_9(proc)
        if not target.exists() or not any(target.iterdir()):
            counts["empty_or_absent"] += 1
        elif _half_deleted(target):
            counts["half_deleted"] += 1
        elif _seed_of_or_none(target) == 1:
            counts["old_intact" if _complete(target) else "mixed"] += 1
        elif _seed_of_or_none(target) == 5 and _consistent_new_run(target):
            counts["new_consistent"] += 1
        else:
            counts["mixed"] += 1
    print(f"kills during --overwrite: {counts}")
    assert counts["killed_in_delete"] == counts["killed_before_commit"] == KILLS // 2
    assert counts["half_deleted"] == counts["mixed"] == 0
    # A kill in the delete leaves the name empty; one before a commit, the new run up to its last commit.
    assert counts["empty_or_absent"] == counts["new_consistent"] == KILLS // 2


def _complete(folder: Path) -> bool:
    try:
        run_folder.inspect(folder)
    except run_folder.RunFolderBroken:
        return False
    return True


def _seed_of_or_none(folder: Path) -> int | None:
    try:
        return _seed_of(folder)
    except (OSError, ValueError, KeyError):
        return None


def test_after_a_kill_in_the_delete_the_next_overwrite_starts_clean(tmp_path):
    """The aside leftover of a delete killed for real goes at the next claim of the folder."""
    folder = tmp_path / "out" / "stress_tiny_grid" / "python"
    first = _run_tiny(tmp_path)
    assert first.returncode in (0, 1), first.stderr[-2000:]
    markers = tmp_path / "markers"
    markers.mkdir()
    proc = start(["run", str(TINY), "--solver", "python", "--out", "out", "--overwrite"], tmp_path,
                 pause="aside", markers=markers)
    wait_paused(proc, markers, "aside")
    kill_9(proc)
    (leftover,) = folder.parent.glob(".python.old-*")
    assert (leftover / "summary.json").is_file() and not folder.exists()
    done = _run_tiny(tmp_path)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    assert sorted(p.name for p in folder.parent.iterdir()) == [".python.lock", "python"]
    assert len(pd.read_csv(folder / "metrics.csv")) == run_folder.inspect(folder).summary["outputs"]
