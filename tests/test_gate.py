"""The CI gate: exit 0 when nothing regressed, 1 with one line per regression, 2 when broken.

The comparison rules are tested on hand-made values, the command on results
folders written by the runner with the fake solver, and the real thing end to
end on one short entry: it passes against the committed baselines, and a
`--set pressure.max_iterations=1` run fails with exit 1. The whole suite
passing on main is the slow test (and `tox -e gate` in CI).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from flipbench import gate, gate_runs, runner
from flipbench.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "reference" / "baselines"


# --------------------------------------------------------------------------- rules


def _bound(value, limit, base):
    return gate.judge_metric("e", "cpp", "check:x", gate.Value(value, limit=limit),
                      None if base is None else {"value": base})


def test_check_within_its_limit_is_ok_and_without_baseline_only_reported():
    assert _bound(0.01, 0.05, 0.02).kind == "ok"
    assert _bound(0.01, 0.05, None).kind == "no_baseline"


def test_check_failing_now_but_passing_in_the_baseline_regresses():
    finding = _bound(0.06, 0.05, 0.01)
    assert finding.kind == "regression"
    assert finding.line() == ("REGRESSION: e cpp check:x: baseline 0.01, current 0.06, tolerance <= 0.05 "
                              "(passed in the baseline)")


def test_check_failing_without_baseline_regresses_on_the_cases_limit():
    assert _bound(0.06, 0.05, None).kind == "regression"


def test_nan_never_passes_a_check():
    assert _bound(math.nan, 0.05, 0.01).kind == "regression"


def test_known_failure_passes_until_it_gets_worse_by_a_tenth_of_its_limit():
    assert _bound(2.40, 0.5, 2.38).kind == "known_failure"
    assert _bound(2.44, 0.5, 2.38).kind == "regression"


def test_final_value_regresses_either_way_past_its_absolute_tolerance():
    def final(value):
        return gate.judge_metric("e", "python", "final:front_x", gate.Value(value, tolerance=0.03), {"value": 0.2})

    assert final(0.22).kind == "ok" and final(0.18).kind == "ok"
    assert final(0.24).kind == "regression" and final(0.16).kind == "regression"


def test_timing_ratio_regresses_only_when_its_whole_interval_is_past_the_tolerance():
    base = {"ratio": 0.8}
    slower_but_noisy = {"ratio": 1.1, "low": 0.95, "high": 1.3}
    clearly_slower = {"ratio": 1.3, "low": 1.05, "high": 1.5}
    assert gate.judge_ratio("p", "cpp", slower_but_noisy, base).kind == "ok"
    assert gate.judge_ratio("p", "cpp", clearly_slower, base).kind == "regression"
    assert gate.judge_ratio("p", "cpp", clearly_slower, None).kind == "no_baseline"


# --------------------------------------------------------------------------- committed baselines


def test_committed_baselines_cover_the_whole_suite_with_commit_and_machine():
    for entry in gate_runs.select()[0]:
        data = json.loads((BASELINES / f"{entry.name}.json").read_text())
        assert set(data["solvers"]) == set(gate.SOLVERS), entry.name
        assert data["provenance"]["git"]["commit"] and data["provenance"]["machine"]["cpu"]
        for solver in gate.SOLVERS:
            assert data["solvers"][solver]["metrics"], (entry.name, solver)
    timing = json.loads((BASELINES / "timing.json").read_text())
    for pair in gate_runs.select()[1]:
        for solver in gate.SOLVERS:
            assert math.isfinite(timing["pairs"][pair.name][solver]["ratio"])


def test_every_stress_entry_gates_stability_and_every_stress_case_is_in_the_suite():
    stress = {e.name for e in gate_runs.select()[0] if e.stress}
    assert stress == {f"stress_{p.parent.name}" for p in (ROOT / "cases" / "stress").glob("*/case.yaml")}


# --------------------------------------------------------------------------- the command, fake solver


ENTRY = "stress_single_particle"  # the fake solver keeps its invariants (a ballistic fall)


@pytest.fixture
def fake_results(tmp_path, fake_solver_factory):
    """A results folder for one stress entry, both solver slots run by the fake solver."""
    (entry,), _ = gate_runs.select([ENTRY])
    loaded = entry.load()
    for solver in gate.SOLVERS:
        runner.run_case(loaded, solver, tmp_path / "results", solver_factory=fake_solver_factory)
    return tmp_path / "results"


def _gate(capsys, *args) -> tuple[int, str, str]:
    code = main(["gate", "--only", ENTRY, *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_gate_on_unchanged_results_passes_after_update(tmp_path, fake_results, capsys):
    base = tmp_path / "baselines"
    code, out, _ = _gate(capsys, "--results", str(fake_results), "--baseline", str(base), "--update")
    assert code == 0 and (base / f"{ENTRY}.json").is_file()
    code, out, _ = _gate(capsys, "--results", str(fake_results), "--baseline", str(base))
    assert code == 0 and "REGRESSION" not in out


def test_missing_baseline_is_reported_and_not_a_failure(tmp_path, fake_results, capsys):
    code, out, _ = _gate(capsys, "--results", str(fake_results), "--baseline", str(tmp_path / "none"))
    assert code == 0 and f"no baseline: {ENTRY} cpp" in out


def _worsen(results: Path, solver: str, check: str, value: float) -> None:
    path = results / ENTRY / solver / "summary.json"
    summary = json.loads(path.read_text())
    for item in summary["checks"]:
        if item["name"] == check:
            item["value"], item["passed"] = value, False
    path.write_text(json.dumps(summary))


def test_worse_metric_exits_1_with_one_line_naming_case_solver_metric_values(tmp_path, fake_results, capsys):
    base = tmp_path / "baselines"
    _gate(capsys, "--results", str(fake_results), "--baseline", str(base), "--update")
    _worsen(fake_results, "python", "energy_growth_max", 0.5)
    code, out, _ = _gate(capsys, "--results", str(fake_results), "--baseline", str(base))
    regressions = [line for line in out.splitlines() if line.startswith("REGRESSION")]
    assert code == 1
    expected = (f"REGRESSION: {ENTRY} python check:energy_growth_max: baseline 0, current 0.5, "
                "tolerance <= 0.01 (passed in the baseline)")
    assert regressions == [expected]


def test_broken_run_exits_2(tmp_path, fake_results, capsys):
    (fake_results / ENTRY / "cpp" / "summary.json").unlink()
    code, _, err = _gate(capsys, "--results", str(fake_results), "--baseline", str(tmp_path / "b"))
    assert code == 2 and f"BROKEN: {ENTRY} cpp run" in err


def test_killed_run_still_marked_running_is_broken(tmp_path, fake_results, capsys):
    path = fake_results / ENTRY / "python" / "summary.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "status": "running"}))
    code, _, err = _gate(capsys, "--results", str(fake_results), "--baseline", str(tmp_path / "b"))
    assert code == 2 and "the run was interrupted" in err  # nobody holds its lock: it was killed


def test_update_refuses_to_write_baselines_from_a_broken_run(tmp_path, fake_results, capsys):
    (fake_results / ENTRY / "cpp" / "summary.json").unlink()
    base = tmp_path / "baselines"
    code, _, _ = _gate(capsys, "--results", str(fake_results), "--baseline", str(base), "--update")
    assert code == 2 and not base.exists()


@pytest.mark.parametrize("args, message", [
    (["--only", "no_such_entry"], "unknown gate entry no_such_entry"),
    (["--results", "/no/such/folder"], "no such folder"),
    (["--set", "transfer.schem=pic", "--out", "{tmp}"], "--set #1 'transfer.schem=pic':1:1"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    code = main(["gate", *[a.format(tmp=tmp_path) for a in args]])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_unreadable_baseline_is_bad_input(tmp_path, fake_results, capsys):
    base = tmp_path / "baselines"
    base.mkdir()
    (base / f"{ENTRY}.json").write_text("{ not json")
    code, _, err = _gate(capsys, "--results", str(fake_results), "--baseline", str(base))
    assert code == 2 and "not valid JSON" in err


# --------------------------------------------------------------------------- the real gate


def _real_gate(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flipbench.cli", "gate", "--only", "hydrostatic_tank",
                           "--out", str(tmp_path / "gate"), *extra], check=False, cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_gate_entry_passes_against_the_committed_baseline(tmp_path):
    result = _real_gate(tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "REGRESSION" not in result.stdout


def test_gate_fails_with_exit_1_on_a_deliberately_worsened_run(tmp_path):
    result = _real_gate(tmp_path, "--set", "pressure.max_iterations=1")
    assert result.returncode == 1, result.stdout + result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("REGRESSION")]
    for solver in gate.SOLVERS:
        assert f"REGRESSION: hydrostatic_tank {solver} check:velocity_max: baseline" in result.stdout
    assert all(" current " in line and " tolerance " in line for line in lines)


@pytest.mark.slow
def test_whole_gate_passes_on_main(tmp_path):
    result = subprocess.run([sys.executable, "-m", "flipbench.cli", "gate", "--out", str(tmp_path / "gate")],
                            check=False, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
