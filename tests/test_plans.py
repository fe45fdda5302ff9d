"""Run plans as data (plans/*.yaml): they load, and a bad one is refused with file:line:col."""

from __future__ import annotations

import pytest
from flipbench import gate, gate_runs, plans
from flipbench.cases import CaseError


def test_the_gate_plan_is_the_suite_the_baselines_were_made_from():
    suite, timing = gate_runs.select()
    for entry in suite:
        assert (gate.DEFAULT_BASELINES / f"{entry.name}.json").is_file(), entry.name
    assert {e.name for e in suite if e.stress} == {e.name for e in suite if e.name.startswith("stress_")}
    assert [p.name for p in timing] == ["dense_blob_adaptive_over_always", "dense_blob_always_over_off"]
    assert gate_runs.threads() == 1


def test_the_validation_plan_loads_with_unique_run_folders():
    plan = plans.load_validation_plan()
    assert plan.common == ["output.particles=false"]
    assert len({r.variant for r in plan.runs}) == len(plan.runs)


def _write(tmp_path, text):
    path = tmp_path / "plan.yaml"
    path.write_text(text, encoding="utf-8")
    return path


GOOD = """plan: gate
schema: 1
entries:
  - {name: one, case: cases/dense_blob/case.yaml}
"""


def test_an_unknown_key_is_named_at_its_line_with_the_closest_allowed_one(tmp_path):
    path = _write(tmp_path, GOOD + "  - {name: two, case: cases/dense_blob/case.yaml, stres: true}\n")
    with pytest.raises(CaseError) as err:
        plans.load_gate_plan(path)
    assert str(err.value) == f"{path}:5:51: entries.1.stres: unknown key (did you mean 'stress'?)"


def test_a_bad_value_a_missing_case_and_a_duplicate_name_are_all_reported(tmp_path):
    path = _write(tmp_path, GOOD + "timing:\n  - {name: t, case: x.yaml, numerator: [a=1], denominator: [a=2], "
                                   "steps: 0}\n")
    with pytest.raises(CaseError, match=r"plan.yaml:6:.*timing.0.steps: Input should be greater than or equal to 1"):
        plans.load_gate_plan(path)
    path = _write(tmp_path, GOOD + "  - {name: one, case: cases/no_such/case.yaml}\n")
    with pytest.raises(CaseError) as err:
        plans.load_gate_plan(path)
    lines = str(err.value).splitlines()
    assert lines[0] == f"{path}:5:12: entries.1.name: 'one' is listed twice"
    assert lines[1].startswith(f"{path}:5:23: entries.1.case: no such case file ")


def test_a_bad_gate_plan_is_a_gate_error_not_a_traceback(tmp_path, monkeypatch):
    path = _write(tmp_path, "plan: gate\nschema: 2\nentries: []\n")
    load = gate_runs._suite.__wrapped__  # the uncached function
    monkeypatch.setattr(gate_runs, "_suite", lambda plan_file=path: load(plan_file))
    with pytest.raises(gate_runs.GateError, match="plan.yaml:2:9: schema"):
        gate_runs.select([])


def test_the_report_profiles_load_with_every_section():
    from flipbench.report import plan, profiles

    assert plan.PROFILE_NAMES == ("full", "quick")  # read from reports/*/profile.yaml
    for name in plan.PROFILE_NAMES:
        profile = profiles.load_profile(name)
        assert profile.name == name and profile.threshold and profile.stages and profile.renders
        assert profile.sweep_file.is_file()
        assert {s.solver for s in profile.threshold} == {"cpp", "python"}


def test_a_bad_profile_names_the_line_of_the_missing_case(tmp_path):
    path = _write(tmp_path, """plan: profile
schema: 1
name: mine
sections:
  accuracy_vs_cost: sweeps/accuracy_vs_cost_quick.yaml
  threshold:
    - {case: no_such_case, solver: cpp}
""")
    with pytest.raises(CaseError, match=r"plan.yaml:7:14: sections.threshold.0.case: no such case file"):
        plans.load_profile_plan(path)
