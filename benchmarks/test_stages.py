"""Micro-benchmarks of the expensive stages, on both solvers, on the thesis's dense_blob scene.

Each benchmark re-runs one stage on a mid-run state with the solver's
`run_stage(name)` (which returns the stage's own wall time in ns; that median
is kept in extra_info next to pytest-benchmark's wall-clock statistics).

    tox -e bench                                  # saves .benchmarks/<machine>/NNNN_<commit>.json
    pytest benchmarks --benchmark-compare         # against the latest saved run
    pytest benchmarks --benchmark-compare=0001 --benchmark-compare-fail=median:10%

See docs/benchmarks.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

CASES = Path(__file__).resolve().parents[1] / "cases"
BLOB = str(CASES / "dense_blob")
#: The density stage must run on every call: force the correction on (the adaptive threshold may skip it).
ALWAYS = ("density_correction.mode=always",)
STAGES = ("p2g", "g2p", "pressure", "density_estimate", "density_correction")
#: Rounds per solver: the NumPy solver is ~30x slower, so fewer rounds keep `tox -e bench` short.
ROUNDS = {"cpp": 30, "python": 8}


@pytest.mark.parametrize("solver_name", ["cpp", "python"])
@pytest.mark.parametrize("stage", STAGES)
def test_stage(benchmark, warmed_solver, solver_name, stage):
    solver = warmed_solver(solver_name, BLOB, *ALWAYS)
    own_ns = []

    def run():
        own_ns.append(solver.run_stage(stage))

    benchmark.group = stage
    benchmark.extra_info.update({"solver": solver_name, "case": "dense_blob", "stage": stage,
                                 "particles": len(solver.positions),
                                 "threads": getattr(solver, "threads", None)})
    benchmark.pedantic(run, rounds=ROUNDS[solver_name], warmup_rounds=2, iterations=1)
    benchmark.extra_info["stage_ns_median"] = float(np.median(own_ns))
    assert min(own_ns) > 0  # the stage really ran
