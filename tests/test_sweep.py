"""The sweep engine: expansion of axes, cache keys, resume after interruption, local pool and Dask."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from flipbench.sweep import Point, SweepError, load_sweep, run_points, run_sweep

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "dam_break_2d"


def fake_point(point: Point) -> dict:
    """Stands in for a simulation: a number that depends on the overrides, and who computed it."""
    return {"n_overrides": len(point.overrides), "pid": os.getpid(),
            "value": sum(len(s) for s in point.overrides)}


def fake_version(solver: str) -> str:
    return f"{solver}-test-1"


class Interrupt:
    """A point function that is interrupted (Ctrl-C) at its `at`-th call."""

    def __init__(self, at: int):
        self.at, self.calls = at, 0

    def __call__(self, point: Point) -> dict:
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return fake_point(point)


def write_sweep(tmp_path: Path, design: str = "grid", extra: str = "") -> Path:
    text = f"""
sweep: 1
name: tiny
studies:
  - name: dam
    case: {CASE}
    solvers: [cpp, python]
    set: [time.end=0.05]
    design: {design}
    axes:
      transfer.scheme: [flip, pic, apic]
      resolution:
        - [domain.refine=0.5]
        - [domain.refine=0.25, particles_per_cell=4]
{extra}"""
    path = tmp_path / "tiny.yaml"
    path.write_text(text)
    return path


def test_grid_design_makes_every_combination_per_solver(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path))
    assert len(sweep.points) == 3 * 2 * 2
    labels = {(p.solver, p.label_dict["transfer.scheme"], p.label_dict["resolution"]) for p in sweep.points}
    assert len(labels) == 12
    apic = next(p for p in sweep.points if p.label_dict["transfer.scheme"] == "apic")
    assert apic.overrides[0] == "time.end=0.05" and "transfer.scheme=apic" in apic.overrides


def test_star_design_varies_one_axis_at_a_time_from_the_first_values(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, design="star"))
    cpp = [p for p in sweep.points if p.solver == "cpp"]
    assert len(cpp) == 1 + 2 + 1  # baseline, two other schemes, one other resolution
    baseline = cpp[0].label_dict
    assert baseline == {"transfer.scheme": "flip", "resolution": "domain.refine=0.5"}
    for point in cpp[1:]:
        changed = [k for k, v in point.label_dict.items() if baseline[k] != v]
        assert len(changed) == 1


def test_values_are_written_as_set_overrides(tmp_path):
    path = tmp_path / "lists.yaml"
    path.write_text(f"sweep: 1\nstudies:\n  - case: {CASE}\n    axes:\n"
                    "      domain.cells: [[80, 80, 2]]\n      pressure.tolerance: [1.0e-4]\n")
    (point,) = load_sweep(path).points
    assert point.overrides == ("domain.cells=[80, 80, 2]", "pressure.tolerance=0.0001")


@pytest.mark.parametrize("body, message", [
    ("sweep: 2\nstudies: []\n", ":1:8: sweep: Input should be 1"),
    ("sweep: 1\nstudies: []\n", ":2:10: studies: List should have at least 1 item"),
    ("sweep: 1\nstudies:\n  - case: x\n    axes: {r: [[a=1], 0.5]}\n", "r.1: mixes override bundles"),
    ("sweep: 1\nstudies:\n  - case: x\n    design: random\n", ":4:13: studies.0.design: Input should be 'grid' or"),
    ("sweep: 1\nstudies:\n  - case: x\n    solver: [cpp]\n", "studies.0.solver: unknown key"),
    ("sweep: 1\nstudies: [\n", "YAML syntax error"),
])
def test_bad_sweep_files_fail_with_one_line(tmp_path, body, message):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_rerun_reads_everything_from_the_cache(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path))
    first = run_sweep(sweep, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    again = run_sweep(sweep, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    assert (first.ran, first.cached) == (12, 0)
    assert (again.ran, again.cached) == (0, 12)
    assert [r["result"] for r in first.records] == [r["result"] for r in again.records]
    assert (tmp_path / "out" / "results.csv").read_text().count("\n") == 13


def test_cache_key_changes_with_solver_version(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path))
    run_points(sweep.points, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    bumped = run_points(sweep.points, tmp_path / "out", fake_point, workers=1, progress=False,
                        versions=lambda s: f"{s}-test-2")
    assert bumped.ran == 12


def test_interrupted_sweep_resumes_with_only_the_missing_points(tmp_path):
    points = load_sweep(write_sweep(tmp_path)).points
    with pytest.raises(KeyboardInterrupt):
        run_points(points, tmp_path / "out", Interrupt(at=5), workers=1, progress=False, versions=fake_version)
    assert len(list((tmp_path / "out" / "points").glob("*.json"))) == 4
    assert not list((tmp_path / "out" / "points").glob(".*tmp*"))  # no torn files left behind
    resumed = run_points(points, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    assert (resumed.ran, resumed.cached) == (8, 4)


def test_failed_points_are_reported_and_retried_not_cached(tmp_path):
    points = load_sweep(write_sweep(tmp_path)).points

    def broken(point):
        if "transfer.scheme=apic" in point.overrides:
            raise RuntimeError("CFL step below dt_min\nsecond line")
        return fake_point(point)

    outcome = run_points(points, tmp_path / "out", broken, workers=1, progress=False, versions=fake_version)
    assert outcome.failed == 4
    assert all(r["error"] == "RuntimeError: CFL step below dt_min" for r in outcome.records if "error" in r)
    retry = run_points(points, tmp_path / "out", fake_point, workers=1, progress=False, versions=fake_version)
    assert (retry.ran, retry.failed) == (4, 0)


def test_local_pool_runs_points_in_other_processes(tmp_path):
    points = load_sweep(write_sweep(tmp_path)).points[:4]
    outcome = run_points(points, tmp_path / "out", fake_point, workers=2, progress=False, versions=fake_version)
    pids = {r["result"]["pid"] for r in outcome.records}
    assert os.getpid() not in pids and outcome.ran == 4
    assert [r["result"]["n_overrides"] for r in outcome.records] == [len(p.overrides) for p in points]


def test_dask_local_cluster_gives_the_same_results_as_the_local_pool(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] (the dist extra) is needed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests/
    points = load_sweep(write_sweep(tmp_path)).points[:4]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = run_points(points, tmp_path / "dask", fake_point, scheduler=cluster.scheduler_address,
                             progress=False, versions=fake_version)
    local = run_points(points, tmp_path / "local", fake_point, workers=1, progress=False, versions=fake_version)
    strip = [{k: v for k, v in r["result"].items() if k != "pid"} for r in on_dask.records]
    assert strip == [{k: v for k, v in r["result"].items() if k != "pid"} for r in local.records]
    assert os.getpid() not in {r["result"]["pid"] for r in on_dask.records}


def test_sweep_command_rejects_a_bad_file_with_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sweep: 1\nstudies:\n  - case: nowhere\n")
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", "sweep", str(bad), "--out", str(tmp_path)],
                          check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_cached_record_names_case_hash_solver_and_version(tmp_path):
    points = load_sweep(write_sweep(tmp_path)).points[:1]
    (record,) = run_points(points, tmp_path / "out", fake_point, workers=1, progress=False,
                           versions=fake_version).records
    stored = json.loads((tmp_path / "out" / "points" / f"{record['key']}.json").read_text())
    assert stored["solver_version"] == "cpp-test-1" and len(stored["case_hash"]) == 64
    assert stored["point"]["overrides"] == list(points[0].overrides)


def test_sweep_command_runs_real_points_and_resumes_from_the_cache(tmp_path):
    sweep = tmp_path / "cli.yaml"
    sweep.write_text(f"sweep: 1\nname: cli\nstudies:\n  - case: {CASE}\n    solvers: [python]\n"
                     "    set: [domain.refine=0.25, time.end=0.02]\n    axes:\n      transfer.scheme: [flip, pic]\n")
    command = [sys.executable, "-m", "flipbench.cli", "sweep", str(sweep), "--out", str(tmp_path / "out"),
               "--workers", "1", "--no-progress"]
    first = subprocess.run(command, check=False, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "2 points: 2 run, 0 from the cache, 0 failed" in first.stdout
    again = subprocess.run(command, check=False, capture_output=True, text=True, timeout=300)
    assert "2 points: 0 run, 2 from the cache, 0 failed" in again.stdout
    import pandas as pd

    table = pd.read_csv(tmp_path / "out" / "cli" / "results.csv")
    assert table["transfer.scheme"].tolist() == ["flip", "pic"]
    assert (table["steps"] > 0).all() and table["err_ritter_front"].notna().all()


# --------------------------------------------------------------------------- a point tests its axis values

SWEEPS = ROOT / "sweeps"

OLD_ACCURACY_STUDY = """sweep: 1
studies:
  - case: {case}
    set: [density_correction.mode=off]
    design: star
    axes:
      density_correction.mode: ["off", always, adaptive]
      alpha_beta:
        - {{label: "off", set: [density_correction.mode=off]}}
        - {{label: "a", set: [density_correction.mode=adaptive, density_correction.alpha=1.2]}}
"""


def _last_setting(overrides, key):
    return next(o for o in reversed(overrides) if o.partition("=")[0] == key)


@pytest.mark.parametrize("name", ["accuracy_vs_cost.yaml", "accuracy_vs_cost_quick.yaml"])
def test_every_shipped_sweep_point_runs_the_value_its_axis_tests(name):
    """Fails on the old accuracy_vs_cost.yaml, whose alpha_beta baseline switched the correction off again."""
    sweep = load_sweep(SWEEPS / name)  # refuses a later override of an axis value
    for point in sweep.points:
        for tested in point.tested:
            assert _last_setting(point.overrides, tested.partition("=")[0]) == tested, point.describe()
    modes = {_last_setting(p.overrides, "density_correction.mode") for p in sweep.points if p.study == "dam_break_2d"}
    assert {"density_correction.mode=off", "density_correction.mode=adaptive"} <= modes
    if name == "accuracy_vs_cost.yaml":
        assert "density_correction.mode=always" in modes


def test_a_later_axis_value_that_overrides_an_earlier_axis_is_refused_with_file_and_line(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text(OLD_ACCURACY_STUDY.format(case=CASE))
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    message = str(info.value)
    assert message.startswith(f"{path}:9:11: studies.0.axes.alpha_beta.0:"), message
    assert "density_correction.mode=off" in message and "would not test density_correction.mode" in message


def test_the_same_value_set_twice_is_not_an_override(tmp_path):
    path = tmp_path / "same.yaml"
    path.write_text(f"sweep: 1\nstudies:\n  - case: {CASE}\n    axes:\n      a: [[transfer.scheme=pic]]\n"
                    "      b: [[transfer.scheme=pic, particles_per_cell=4]]\n")
    assert len(load_sweep(path).points) == 1


def test_sweep_files_are_read_as_yaml_1_2_like_cases(tmp_path):
    path = tmp_path / "yaml12.yaml"
    path.write_text(f"sweep: 1\nstudies:\n  - case: {CASE}\n    axes:\n      density_correction.mode: [off, on]\n")
    overrides = {o for p in load_sweep(path).points for o in p.overrides}
    assert {"density_correction.mode=off", "density_correction.mode=on"} <= overrides
    path.write_text(f"sweep: 1\nstudies:\n  - case: {CASE}\n    axes:\n      seed: [010]\n")
    with pytest.raises(SweepError) as info:  # the case loader's YAML rules, with the same message
        load_sweep(path)
    assert str(info.value).startswith(f"{path}:5:14: studies.0.axes.seed.0: the number '010' is ambiguous")


@pytest.mark.parametrize("body, where", [
    ("sweep: 1\nstudies:\n  - case: x\n    solver: [cpp]\n", ":4:5: studies.0.solver: unknown key"),
    ("sweep: 1\nstudies:\n  - case: x\n    solvers: [fortran]\n", ":4:15: studies.0.solvers.0:"),
    ("sweep: 1\nthreads: 0\nstudies:\n  - case: x\n", ":2:10: threads:"),
    ("sweep: 1\nstudies:\n  - case: x\n    set: [time.end]\n", "studies.0.set.0: 'time.end' is not a key=value"),
    ("sweep: 1\nstudies:\n  - case: x\n    axes: {a: [{label: x, sets: [a=1]}]}\n", "studies.0.axes.a.0.sets: unknown"),
    ("sweep: 1\nstudies:\n  - {case: x, axes: {a: []}}\n", "studies.0.axes.a: an axis needs at least one value"),
    # Loaded by the plan loader (plans.load_yaml_model), like the gate and report plans:
    # both unknown keys are found in one pass; the sweep names the first in the file.
    ("sweep: 1\nextra: 1\nstudies:\n  - case: x\n    bogus: 2\n", ":2:1: extra: unknown key (allowed:"),
    ("sweep: 1\nstudies:\n  - case: x\n    solver: [cpp]\n", "studies.0.solver: unknown key (did you mean 'solvers'?)"),
    ("sweep: 1\nstudies:\n  - 5\n", ":3:5: studies.0: Input should be a valid dictionary"),
    ("sweep: 1\nstudies:\n  - solvers: [cpp]\n", "studies.0.case: required key is missing"),
    ("sweep: 1\nthreads: '2'\nstudies:\n  - case: x\n", ":2:10: threads: Input should be a valid integer"),
    ("", ":1:1: <sweep>: the file is empty"),
    ("- 1\n", ":1:1: <sweep>: a sweep file must be a YAML mapping"),
    ("sweep: 1\nstudies: [\n", ": <sweep>: YAML syntax error"),
])
def test_sweep_schema_errors_name_file_line_and_field(tmp_path, body, where):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    assert str(info.value).startswith(str(path)) and where in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def test_a_sweep_that_is_not_a_small_regular_file_is_refused_without_reading_it(tmp_path):
    with pytest.raises(SweepError, match="file not found"):
        load_sweep(tmp_path / "missing.yaml")
    with pytest.raises(SweepError, match=r"not a regular file \(a sweep file is a YAML file\)"):
        load_sweep(tmp_path)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # opened without blocking: refused, not waited on
    with pytest.raises(SweepError, match="not a regular file"):
        load_sweep(fifo)
    huge = tmp_path / "huge.yaml"
    huge.write_text("sweep: 1\n" + "#" * (1 << 20))
    with pytest.raises(SweepError, match="more than a sweep file may be"):
        load_sweep(huge)


def test_an_empty_out_is_refused(tmp_path):
    sweep = write_sweep(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "flipbench", "sweep", str(sweep), "--out", ""],
                          check=False, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "--out must name a folder" in proc.stderr
    assert not (tmp_path / "tiny").exists()


def test_a_huge_sweep_shows_progress_before_validating_every_point(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    values = ", ".join(str(s) for s in range(1, 2001))
    path.write_text(f"sweep: 1\nname: huge\nstudies:\n  - case: {CASE}\n    set: [time.end=0.01]\n"
                    f"    axes:\n      seed: [{values}]\n      jitter: [{', '.join(f'0.{i:03d}' for i in range(1000))}]\n")
    sweep = load_sweep(path)
    assert sweep.count == 2_000_000
    with pytest.raises(KeyboardInterrupt):
        run_points(sweep.iter_points(), tmp_path / "out", Interrupt(at=4), workers=1, versions=fake_version,
                   total=sweep.count, progress=True)
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("sweep [")]
    assert lines[0].startswith("sweep [1/2000000] ok") and len(lines) == 3
    assert len(list((tmp_path / "out" / "points").glob("*.json"))) == 3


def test_point_runs_write_under_out_and_are_removed(tmp_path, monkeypatch):
    pytest.importorskip("flipbench._core")
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    out = tmp_path / "out"
    stale = out / "work" / "point-999999999-left-by-kill"
    stale.mkdir(parents=True)
    points = [Point("dam", str(CASE), "cpp", ("domain.refine=0.25", "time.end=0.02"), (), 1)]
    outcome = run_points(points, out, workers=1, progress=False)
    assert outcome.failed == 0 and outcome.ran == 1
    assert not stale.exists() and list((out / "work").iterdir()) == []
    assert list((tmp_path / "tmp").iterdir()) == []  # nothing outside --out
    settings = outcome.records[0]["result"]["settings"]
    assert settings == {"domain.refine": 0.25, "time.end": 0.02}


WORKER_SCRIPT = """
import os, sys, time
sys.path.insert(0, {here!r})
from flipbench.sweep import Point, run_points
from sleepy import sleepy_point

if __name__ == "__main__":
    points = [Point("s", {case!r}, "cpp", (f"seed={{i}}",), (), 1) for i in range(1, 5)]
    run_points(points, {out!r}, sleepy_point, workers=2, progress=False, versions=str)
"""

SLEEPY = """
import os, time
def sleepy_point(point):
    open(os.path.join({pids!r}, str(os.getpid())), "w").close()
    time.sleep(120)
    return {{}}
"""


def test_worker_processes_die_with_a_killed_sweep(tmp_path):
    import signal
    import time

    pids = tmp_path / "pids"
    pids.mkdir()
    (tmp_path / "sleepy.py").write_text(SLEEPY.format(pids=str(pids)))
    script = tmp_path / "parent.py"
    script.write_text(WORKER_SCRIPT.format(here=str(tmp_path), case=str(CASE), out=str(tmp_path / "out")))
    parent = subprocess.Popen([sys.executable, str(script)])
    try:
        deadline = time.monotonic() + 90
        while len(list(pids.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 10
    alive = workers
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [pid for pid in workers if _alive(pid)]
    assert alive == []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:  # a zombie (reaped later by init) counts as dead
        return stat.read().split(")")[-1].split()[0] != "Z"


def test_the_summary_names_failed_checks():
    from flipbench.sweep import format_summary

    records = [{"point": {"study": "dam", "solver": "cpp"}, "result": {"checks_failed": ["volume_drift_max"]}},
               {"point": {"study": "dam", "solver": "cpp"}, "result": {"checks_failed": []}},
               {"point": {"study": "dam", "solver": "cpp"}, "error": "RuntimeError: boom"}]
    text = format_summary(records)
    assert "dam" in text and "volume_drift_max (1)" in text
    row = text.splitlines()[1].split()
    assert row[:5] == ["dam", "cpp", "3", "2", "1"]
