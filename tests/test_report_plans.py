"""reports/: plan files (validation with file:line errors), `flipbench report NAME`, the thesis report."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from flipbench.cases import CaseError, load_case
from flipbench.report import lockstep, thesis_map, threshold_diagnosis
from flipbench.report.plan import load_plan
from flipbench.report.runs import Sample, SampledRun
from flipbench.report.thesis import build_thesis_report
from flipbench.solver_api import make_solver

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def test_committed_plans_load_and_the_thesis_plan_sweeps_what_the_issue_asks():
    assert {p.parent.name for p in (ROOT / "reports").glob("*/plan.yaml")} >= {"thesis", "quick", "full"}
    assert load_plan("quick").plan.profile == "quick" and load_plan("full").plan.profile == "full"
    plan = load_plan("thesis").plan
    assert plan.table4.repeats >= 6 and plan.table4.threads == [1, 2]
    assert plan.table4.modes == ["off", "always", "adaptive"] and len(plan.table4.frames) == 2
    assert plan.threshold_map.alpha == [1.0, 1.02, 1.05, 1.1, 1.2, 1.5, 2.0]
    assert plan.threshold_map.beta == [0, 0.25, 0.5, 1.0]
    assert {c.label for c in plan.threshold_map.cases} == {"thesis_table3", "dam_break_2d"}


def test_thesis_case_follows_table3():
    from flipbench.seeding import seed_particles

    case = load_case(CASES / "thesis_table3").case
    assert seed_particles(case).count == 120_000
    assert case.particle_mass == pytest.approx(0.07e-3, rel=1e-12)  # 0.07 g
    assert case.cells == (25, 25, 25) and case.cell_size == pytest.approx(0.01)
    assert case.transfer.flip_ratio == 0.05 and case.advection == "euler"


def _write(tmp_path: Path, text: str, name: str = "bad") -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "plan.yaml").write_text(text)
    return folder


def _problems(path) -> list[str]:
    with pytest.raises(CaseError) as caught:
        load_plan(path)
    return str(caught.value).splitlines()


def test_plan_errors_name_file_line_and_field(tmp_path):
    folder = _write(tmp_path, "schema: 1\nname: bad\ntitle: t\ntabel4: {}\n")
    (line,) = _problems(folder)
    assert line == f"{folder / 'plan.yaml'}:4:1: tabel4: unknown key (did you mean 'table4'?)"
    folder = _write(tmp_path, f"schema: 1\nname: few\ntitle: t\ntable4:\n  case: {CASES / 'thesis_table3'}\n"
                    f"  repeats: 3\n  frames: [{{name: a, description: b}}]\n", "few")
    (line,) = _problems(folder)
    assert line.startswith(f"{folder / 'plan.yaml'}:6:12: table4.repeats: ") and "6" in line


def test_plan_refuses_a_mistyped_solver_and_a_bad_override(tmp_path):
    folder = _write(tmp_path, f"schema: 1\nname: bad\ntitle: t\nsolvers_compared:\n"
                    f"  cases: [{{case: {CASES / 'dam_break_2d'}, label: d, overrides: [' =1']}}]\n"
                    f"  solvers: [cpp, splishplash]\n")
    lines = _problems(folder)
    assert any(":6:" in p and "solvers_compared.solvers.1" in p and "splishsplash" in p for p in lines), lines
    assert any(":5:" in p and "solvers_compared.cases.0.overrides.0" in p for p in lines), lines


def test_plan_refuses_missing_cases_both_kinds_and_a_wrong_name(tmp_path):
    folder = _write(tmp_path, "schema: 1\nname: other\ntitle: t\nprofile: quick\n"
                    "small_blob: {case: ../nowhere}\n")
    lines = _problems(folder)
    assert any("not both or neither" in p for p in lines)
    assert any(":2:7: name: must equal the folder name 'bad'" in p for p in lines)
    assert any(":5:20: small_blob.case: no case.yaml in ../nowhere" in p for p in lines)


def test_report_command_refuses_an_unknown_plan_with_one_line_and_exit_2(tmp_path):
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", "report", "nosuch", "--out", str(tmp_path)],
                          check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "no such report plan (known:" in done.stderr and "thesis" in done.stderr
    assert not any(tmp_path.iterdir())  # nothing written


def _record(times, rho) -> SampledRun:
    record = SampledRun("cpp", "v", 1)
    record.samples = [Sample({"time": t, "rho_max": r}, None) for t, r in zip(times, rho)]
    return record


def test_accuracy_reductions_leave_out_t0_and_hold_samples():
    record = _record([0.0, 0.1, 0.2, 0.3], [5.0, 1.3, 1.05, 1.2])
    assert lockstep.max_after(record, "rho_max") == 1.3  # t = 0 is the seeded state, not the run
    assert lockstep.max_after(record, "rho_max", 0.2) == 1.2
    assert lockstep.time_above(record, "rho_max", 1.1) == pytest.approx(0.2)  # (0, 0.1] and (0.2, 0.3]


def test_best_point_is_the_fastest_within_the_density_limit():
    plan = load_plan("thesis").plan.threshold_map
    rows = [{"alpha": math.nan, "speedup_pct": 40.0, "rho_max_after_settle": 3.0},  # off: not a point
            {"alpha": 1.0, "speedup_pct": 5.0, "rho_max_after_settle": 1.02},
            {"alpha": 1.5, "speedup_pct": 15.0, "rho_max_after_settle": 1.1},
            {"alpha": 2.0, "speedup_pct": 30.0, "rho_max_after_settle": 1.3}]
    assert thesis_map.best_point(rows, plan)["alpha"] == 1.5
    assert thesis_map.best_point(rows[:1] + rows[3:], plan) is None


def test_best_p99_point_is_the_fastest_whose_tail_stays_near_always():
    plan = load_plan("thesis").plan.threshold_map
    rows = [{"point": "always", "alpha": math.nan, "speedup_pct": 0.0, "rho_p99_after_settle": 1.10},
            {"point": "a1", "alpha": 1.0, "speedup_pct": 5.0, "rho_p99_after_settle": 1.10},
            {"point": "a1.5", "alpha": 1.5, "speedup_pct": 15.0, "rho_p99_after_settle": 1.10 + plan.p99_margin},
            {"point": "a2", "alpha": 2.0, "speedup_pct": 30.0, "rho_p99_after_settle": 1.2}]
    assert thesis_map.best_point_p99(rows, plan)["point"] == "a1.5"
    assert thesis_map.best_point_p99(rows[:1] + rows[3:], plan) is None


def test_max_cells_are_classed_and_a_resting_fill_reads_its_sampling_noise():
    fluid = np.ones((10, 10, 10), dtype=bool)
    fluid[:, 8:, :] = False  # air above y = 8
    assert threshold_diagnosis._cell_class(fluid, (5, 1, 5)) == "wall"  # the row above the floor
    assert threshold_diagnosis._cell_class(fluid, (5, 7, 5)) == "surface"
    assert threshold_diagnosis._cell_class(fluid, (5, 4, 5)) == "interior"
    top, p99, cells = threshold_diagnosis.rest_noise(CASES / "small_blob", [])
    assert cells == 48 * 13 * 4  # the lower 40 % of 32 rows: 12.8, so 13 rows hold particles
    assert 1.0 < p99 < top < 1.2  # a jittered lattice at rest: not uniform, not compressed


class CountingFactory:
    def __init__(self):
        self.built = []

    def __call__(self, name, case, particles, threads=None):
        dc = case.density_correction
        self.built.append((dc.mode, dc.alpha, dc.beta, dc.scope))
        return make_solver(name, case, particles, threads=threads)


TINY_THESIS = ["domain.refine=0.24", "time.end=0.05"]
TINY_DAM = ["effects=[gravity, pressure, density_correction]", "domain.refine=0.25", "time.end=0.05"]


@pytest.fixture(scope="module")
def tiny_thesis(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plans") / "tiny"
    folder.mkdir()
    plan = {
        "schema": 1, "name": "tiny", "title": "tiny thesis report",
        "table4": {"case": str(CASES / "thesis_table3"), "solver": "python", "overrides": TINY_THESIS,
                   "threads": [1], "repeats": 6,
                   "frames": [{"name": "cfl_substeps", "description": "CFL"},
                              {"name": "one_step", "description": "one", "overrides": ["time.cfl=10"]}]},
        "threshold_map": {"alpha": [1.0, 1.5], "beta": [0, 1.0], "settle_time": 0.02, "cases": [
            {"case": str(CASES / "thesis_table3"), "label": "thesis", "solver": "python",
             "overrides": TINY_THESIS, "repeats": 2},
            {"case": str(CASES / "dam_break_2d"), "label": "dam", "solver": "python", "overrides": TINY_DAM,
             "repeats": 2}]},
        "small_blob": {"case": str(CASES / "small_blob"), "solver": "python",
                       "overrides": ["domain.refine=0.5", "time.end=0.05"], "repeats": 2},
    }
    (folder / "plan.yaml").write_text(json.dumps(plan))  # JSON is YAML
    out = tmp_path_factory.mktemp("thesis-report")
    factory = CountingFactory()
    code = build_thesis_report(load_plan(folder), out, factory=factory, log=lambda _: None)
    return code, out, factory


def test_thesis_report_gives_table4_side_by_side(tiny_thesis):
    code, out, _ = tiny_thesis
    assert code == 0, (out / "error-1.txt").read_text() if (out / "error-1.txt").exists() else ""
    side = pd.read_csv(out / "table4_side_by_side.csv")
    assert list(side["frame"]) == ["cfl_substeps", "one_step"]
    assert (side["thesis_always_s"] == 0.0451).all() and (side["thesis_adaptive_s"] == 0.0357).all()
    assert side["speedup_pct"].notna().all() and (side["runs"] == 6).all() and (side["ci_coverage"] >= 0.95).all()
    assert ((side["bound_pct"] > 0) & (side["bound_pct"] < 100)).all()
    modes = pd.read_csv(out / "table4_modes.csv")
    assert set(modes["mode"]) == {"off", "always", "adaptive"}
    one = modes[(modes["frame"] == "one_step")]
    assert (one["steps_per_frame"] <= modes[modes["frame"] == "cfl_substeps"]["steps_per_frame"].max()).all()
    text = (out / "report.md").read_text()
    assert "## Summary" in text and "Table 4, cfl_substeps frames, 1 thread(s)" in text


def test_thesis_report_maps_every_alpha_beta_against_always_and_off(tiny_thesis):
    _, out, factory = tiny_thesis
    frame = pd.read_csv(out / "threshold_map.csv")
    for scene in ("thesis", "dam"):
        mine = frame[frame["scene"] == scene].set_index("point")
        assert len(mine) == 2 * 2 + 2
        assert mine.loc["off", "dc_share"] == 0.0 and mine.loc["always", "dc_share"] == 1.0
        assert mine.loc["always", "speedup_pct"] == pytest.approx(0.0)
        assert set(zip(mine["alpha"].dropna(), mine["beta"].dropna())) == {(1.0, 0), (1.0, 1.0), (1.5, 0), (1.5, 1.0)}
        # a higher threshold never corrects more often on the same scene
        assert mine.loc["a1.5_b0", "dc_share"] <= mine.loc["a1_b0", "dc_share"]
    assert frame[frame["scene"] == "dam"]["front_rms"].notna().all()
    assert frame[frame["scene"] == "thesis"]["front_rms"].isna().all()  # no dam column there
    # each point really ran with its alpha and beta
    assert ("adaptive", 1.5, 1.0, "global") in factory.built
    assert (out / "threshold_map.png").stat().st_size > 0
    text = (out / "report.md").read_text()
    assert "the largest speed-up with max rho/rho0 <= 1.1" in text or "no point keeps max rho/rho0 <= 1.1" in text
    if "no point keeps max rho/rho0 <= 1.1" in text:  # then the report says where the max sat
        assert "in a separate always run" in text and "seeded at rest" in text
    assert "stays within 0.02 of always's" in text or "no point keeps p99" in text
    assert (frame["rho_p99_after_settle"] <= frame["rho_max_after_settle"] + 1e-12).all()


def test_thesis_report_compares_scopes_and_records_provenance(tiny_thesis):
    _, out, factory = tiny_thesis
    blob = pd.read_csv(out / "small_blob.csv").set_index("scope")
    assert list(blob.index) == ["off", "global", "local"]
    assert blob.loc["off", "dc_ms_per_sim_s"] == 0.0 and blob.loc["global", "dc_ms_per_sim_s"] > 0
    assert ("adaptive", 1.2, 0.0, "local") in factory.built
    assert blob.loc["local", "solve_cells_mean"] < blob.loc["global", "solve_cells_mean"] / 4
    assert "% of the fluid cells over alpha at t = 0; local margin 2" in (out / "report.md").read_text()
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["provenance"]["git"]["commit"] and meta["provenance"]["machine"]
    assert meta["plan"]["name"] == "tiny" and not meta["failed_sections"]


def test_a_compared_run_that_lost_or_gained_volume_gets_a_note_with_its_own_figure():
    from flipbench.report.solvers_compared import volume_notes
    rows = [{"solver": "cpp", "case": "dam", "refine": 0.25, "volume_drift_max": 0.002},
            {"solver": "splishsplash", "case": "dam", "refine": 0.25, "volume_drift_max": 0.139},
            {"solver": "python", "case": "dam", "refine": 0.5, "volume_drift_max": 0.08},
            {"solver": "interFoam 1912", "case": "dam", "refine": 0.5, "volume_drift_max": float("nan")}]
    notes = volume_notes(rows)
    assert len(notes) == 2
    assert notes[0].startswith("splishsplash on dam refine 0.25 changed its volume by up to 13.9 %")
    assert "Open finding (volume)" in notes[0]
    assert notes[1].startswith("python on dam refine 0.5 changed its volume by up to 8.0 %")
    assert "SPlisHSPlasH" not in notes[1]
