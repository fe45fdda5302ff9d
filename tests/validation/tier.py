"""The validation tier's runs: each (case, variant, solver) is run once per session.

Not a conftest.py: tests/conftest.py is imported by name elsewhere, and two modules
called conftest would shadow each other.

TIER_RUNS lists what the tier runs and with which `--set` overrides (coarser
where the full case would take minutes; each case README says so). The
tolerances are never set here: they are the case files' checks.references,
the numbers the gate uses. Run folders go to $FLIPBENCH_VALIDATION_OUT (kept,
with validation.json and validation.png) or to a pytest temp folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest
from flipbench import runner
from flipbench.cases import LoadedCase, load_case

ROOT = Path(__file__).resolve().parents[2]
#: Every tier run skips the particle files (not read by any reference) to save time.
COMMON = ("output.particles=false",)


@dataclass(frozen=True)
class TierRun:
    case: str
    variant: str  # label in the test id
    overrides: tuple[str, ...] = ()
    #: References this variant is known to miss the case tolerance on, and the measured why:
    #: the test then asserts that it does miss (strict xfail), so an improvement is noticed too.
    exceeds: tuple[str, ...] = ()
    why: str = ""

    def load(self) -> LoadedCase:
        return load_case(ROOT / "cases" / self.case, list(COMMON + self.overrides))


TIER_RUNS = (
    # 80 x 80 x 2 cells (h = 7.3 mm, 12,800 particles) instead of 160 x 160 x 4: ~20 s in NumPy.
    TierRun("dam_break_2d", "h7.3mm", ("domain.cells=[80,80,2]",)),
    # One cell in z instead of two (14,400 particles, same h = 10 mm): h cannot be coarser,
    # since 1.61 m and 0.6 m have no common divisor above 10 mm.
    TierRun("dam_break_lobovsky", "z1", ("domain.size=[1.61,0.6,0.01]", "domain.cells=[161,60,1]",
                                         "fluid.0.box.max=[0.6,0.3,0.01]")),
    # The case's tolerance is for its own transfer (flip); PIC's grid averaging dissipates
    # far more (E/E0 = 0.25 instead of 0.92 at t = 2 s on 32^2 cells, RMS error 0.46).
    TierRun("taylor_green_box", "pic", ("transfer.scheme=pic",),
            exceeds=("taylor_green_energy", "jaxcfd_taylor_green_energy"),
            why="PIC dissipates: measured E/E0 RMS error 0.46 (NumPy and C++) against the flip "
                "tolerance of the case file"),
    TierRun("taylor_green_box", "flip", ("transfer.scheme=flip",)),
    TierRun("taylor_green_box", "apic", ("transfer.scheme=apic",)),
    TierRun("hydrostatic_tank", "default"),
)


class RunCache:
    def __init__(self, root: Path):
        self.root = root
        self.folders: dict[tuple[TierRun, str], Path] = {}

    def folder(self, tier: TierRun, solver: str) -> Path:
        key = (tier, solver)
        if key not in self.folders:
            problem = runner.solver_problem(solver)
            if problem:
                pytest.skip(f"solver {solver} unavailable: {problem}")
            out = self.root / tier.variant
            # One thread: a validation run measures accuracy, and this box is shared.
            result = runner.run_case(tier.load(), solver, out, threads=1, overwrite=True)
            if result.status != "completed":  # not an AssertionError: an xfail must never absorb it
                raise RuntimeError(f"{tier.case}/{solver} {result.status}: {result.error}")
            self.folders[key] = result.folder
        return self.folders[key]


def run_cache(tmp_path_factory) -> RunCache:
    kept = os.environ.get("FLIPBENCH_VALIDATION_OUT")
    return RunCache(Path(kept) if kept else tmp_path_factory.mktemp("validation"))
