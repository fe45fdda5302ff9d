"""The shared vocabulary: a leaf module, one registry, and the solvers agreeing with it."""

from __future__ import annotations

import subprocess
import sys
import typing

import pytest
from flipbench import resources, schema, solver_api, vocabulary
from flipbench.runner import STEPS_COLUMNS


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(done.stdout.split())


def test_the_numpy_solver_imports_without_the_harness():
    loaded = _modules_after("import flipbench_numpy")
    harness = {m for m in loaded if m.startswith("flipbench.")}
    assert harness == {"flipbench.vocabulary"}
    assert "pydantic" not in loaded and "yaml" not in loaded


def test_the_vocabulary_imports_nothing_of_the_harness():
    loaded = _modules_after("import flipbench.vocabulary")
    assert {m for m in loaded if m.startswith("flipbench.")} == {"flipbench.vocabulary"}
    assert "pydantic" not in loaded and "numpy" not in loaded


def test_the_schema_lists_exactly_the_registered_solvers():
    assert typing.get_args(schema.SolverName) == (*vocabulary.SOLVERS, *vocabulary.PEER_SOLVERS)
    # Peers run only when named: a case's default solvers are flipbench's own.
    assert schema.Case.model_fields["solvers"].default_factory() == list(vocabulary.SOLVERS)


def test_every_registered_solver_has_measured_memory_costs():
    # The memory guard refuses a case before it runs from these (resources.py); a solver added to
    # the registry without them would fail every case that lists it.
    assert set(resources.BYTES_PER_PARTICLE) == set(resources.BYTES_PER_CELL) == set(vocabulary.ANY_SOLVER_NAMES)


def test_an_unknown_solver_is_named_with_the_registered_ones():
    allowed = ", ".join(vocabulary.ANY_SOLVER_NAMES)
    assert allowed.startswith("cpp, python")
    with pytest.raises(ValueError, match=f"unknown solver 'fortran' \\(allowed: {allowed}\\)"):
        solver_api.make_solver("fortran", None, None)
    assert f"allowed: {allowed}" in solver_api.solver_problem("fortran")


def test_a_registered_solver_that_does_not_import_is_reported(monkeypatch):
    monkeypatch.setitem(vocabulary.SOLVERS, "python", "flipbench.no_such_module:Nope")
    assert "not available" in solver_api.solver_problem("python")


def test_versions_are_read_from_the_class():
    assert solver_api.solver_version("python") == solver_api.solver_class("python").version
    if solver_api.solver_problem("cpp") is None:
        from flipbench import cpp_solver

        assert solver_api.solver_version("cpp") == str(cpp_solver._core_module().version())


def test_empty_step_stats_has_every_key_and_refuses_unknown_ones():
    stats = vocabulary.empty_step_stats(step=3)
    assert tuple(stats) == vocabulary.STEP_STATS_KEYS and stats["step"] == 3 and stats["stage_ns"] == {}
    with pytest.raises(KeyError, match="no_such"):
        vocabulary.empty_step_stats(no_such=1)


def test_steps_csv_columns_come_from_the_vocabulary():
    counters = STEPS_COLUMNS[-len(vocabulary.STEP_COUNTER_KEYS):]
    assert counters == vocabulary.STEP_COUNTER_KEYS
    assert [c for c in STEPS_COLUMNS if c.startswith("ms_")] == [f"ms_{s}" for s in vocabulary.ALL_STAGES]


def test_stage_table_is_the_eight_stages_plus_viscosity():
    assert vocabulary.STAGES == ("density_estimate", "density_correction", "p2g", "forces", "pressure",
                                 "extrapolate", "g2p", "advect")
    assert vocabulary.OPTIONAL_STAGES == ("viscosity",)
    assert vocabulary.STAGE_EFFECT == {"density_correction": "density_correction", "forces": "gravity",
                                       "viscosity": "viscosity", "pressure": "pressure"}
