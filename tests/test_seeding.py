"""The seeding lattice holds each box's target count (harness/flipbench/lattice.py).

The first seeding rounded each axis to extent / spacing rows on its own: the
4-per-cell tank got 975 particles for 1024 (its correction then compressed it
by 4.5 %), dense_blob 49^3 = 117,649 for 120,039 and small_blob 20,160 for
19,968.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from flipbench import metrics
from flipbench.cases import load_case
from flipbench.lattice import MAX_STEP_RATIO, lattice_counts, rest_ripple
from flipbench.seeding import seed_particles, wall_margin
from flipbench.solver_api import make_solver
from scenes import CASES, SOLVERS

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.parent for p in [*CASES.glob("*/case.yaml"), *CASES.glob("stress/*/case.yaml")])
TANK = [(CASES / "hydrostatic_tank", [f"particles_per_cell={n}"]) for n in (4, 8, 27)]
REFINED = [(CASES / name, ["domain.refine=2"]) for name in ("dense_blob", "dam_break_3d")]
COUNT_TOLERANCE = 1e-3  # relative; lattice.COUNT_SLACK: the count a near-tie may give up


def target_count(case) -> float:
    """sum over boxes of particles_per_cell * density_ratio * box volume / h^3 (no box of a
    shipped case overlaps another or an obstacle)."""
    h3 = case.cell_size**3
    return sum(case.particles_per_cell * s.density_ratio * np.prod(np.subtract(s.box.max, s.box.min)) / h3
               for s in case.fluid)


@pytest.mark.parametrize("path, overrides", [(p, []) for p in SHIPPED] + TANK + REFINED,
                         ids=[p.name for p in SHIPPED] + ["tank_4", "tank_8", "tank_27", "dense_blob_x2", "dam_3d_x2"])
def test_every_shipped_case_seeds_its_target_count(path, overrides):
    case = load_case(path, overrides).case
    target = target_count(case)
    count = seed_particles(case).count
    assert abs(count - target) <= COUNT_TOLERANCE * target, (count, target)


@pytest.mark.parametrize("ppc", [4, 8, 27])
def test_unjittered_tank_reads_one_in_every_filled_cell_walls_included(ppc):
    """The lattice's rows divide the cell (4 per cell: 1 x 2 x 2), so every cell that does not
    touch air reads 1, next to the floor and the side walls too (the isotropic 4-per-cell lattice,
    975 particles, read 0.83-1.10; 1023 on 31 x 11 x 3 rows would read 0.92-1.10)."""
    case = load_case(CASES / "hydrostatic_tank", [f"particles_per_cell={ppc}", "jitter=0"]).case
    x = seed_particles(case).positions.astype(np.float64)
    fluid = metrics.fluid_mask(x, case)
    filled = fluid.copy()
    filled[:, 7, :] = False  # the top row of the tank touches air
    assert filled[:, :7, :].all()
    np.testing.assert_allclose(metrics.density_ratio(x, case)[filled], 1.0, atol=1e-6)  # float32


@pytest.mark.parametrize("ppc", [4, 8, 27])
def test_tank_seeds_whole_rows_per_cell_with_wall_rows_unjittered(ppc):
    case = load_case(CASES / "hydrostatic_tank", [f"particles_per_cell={ppc}"]).case
    x = seed_particles(case).positions.astype(np.float64)
    h, m = case.cell_size, wall_margin(case)
    cells = np.floor(x / h).astype(int)
    counts = np.bincount(np.ravel_multi_index(cells.T, case.cells))
    assert set(counts[counts > 0]) == {ppc}
    assert x.min() >= m * (1 - 1e-6)
    floor_row = x[:, 1] < 1.5 * m  # the row next to the floor: at one height, at least m up
    assert np.ptp(x[floor_row, 1]) < 1e-6 * h and x[floor_row, 1].min() >= m * (1 - 1e-6)


@pytest.mark.parametrize("step", [1.0, 0.5, 1 / 3, 0.25, 0.63, 0.6667, 0.75, 0.8, 0.4149, 0.2534, 0.3])
def test_rest_ripple_is_the_extreme_of_a_direct_splat(step):
    phases = np.linspace(0.0, step, 4001)
    rows = np.arange(-int(4 / step) - 2, int(4 / step) + 3) * step
    weights = np.clip(1.0 - np.abs(rows[None, :] + phases[:, None]), 0.0, None).sum(axis=1) * step
    assert rest_ripple(step) == pytest.approx(np.abs(weights - 1.0).max(), abs=1e-6)


def _brute_force_best_error(extent, per_cell, cap):
    target = per_cell * math.prod(extent)
    best = math.inf
    upper = [max(1, math.ceil(4 * e * per_cell ** (1 / 3))) for e in extent]
    for counts in itertools.product(*[range(max(1, math.ceil(e / cap - 1e-9)), u + 1) for e, u in zip(extent, upper)]):
        steps = [e / n for e, n in zip(extent, counts) if n > 1]
        if not steps or max(steps) <= MAX_STEP_RATIO * (1 + 1e-9) * min(steps):
            best = min(best, abs(math.prod(counts) - target))
    return best, target


@pytest.mark.parametrize("extent, per_cell", [
    ((16, 8, 2), 4), ((4, 4, 4), 24), ((2, 3, 1), 14), ((1, 1, 1), 2), ((2.5, 1.5, 3), 3), ((3, 1, 1), 27),
    ((1.7, 2.2, 0.9), 8), ((5, 2, 1), 6.5), ((1, 1, 1), 64), ((6, 1, 2), 1), ((10, 10, 0.2), 8),
])
def test_lattice_counts_reach_the_best_count_within_the_bounds(extent, per_cell):
    cap = max(1.0, per_cell ** (-1 / 3))
    counts = lattice_counts(extent, per_cell, cap)
    steps = [e / n for e, n in zip(extent, counts)]
    assert max(steps) <= cap * (1 + 1e-9)
    spaced = [s for s, n in zip(steps, counts) if n > 1]
    assert max(spaced) <= MAX_STEP_RATIO * (1 + 1e-9) * min(spaced)
    best, target = _brute_force_best_error(extent, per_cell, cap)
    assert abs(math.prod(counts) - target) <= best + COUNT_TOLERANCE * target


@pytest.mark.parametrize("solver", SOLVERS)
def test_tank_at_4_per_cell_with_the_correction_always_keeps_its_volume(solver):
    """975 particles for 1024 started the tank at rho_mean 0.955; the two-sided correction brought
    every filled cell to 1 and compressed the tank by 4.53 % (C++), past its volume_drift_max."""
    case = load_case(CASES / "hydrostatic_tank", ["particles_per_cell=4", "density_correction.mode=always",
                                                  "effects=[gravity, pressure, density_correction]"]).case
    particles = seed_particles(case)
    s = make_solver(solver, case, particles, threads=1)
    start = metrics.Views(particles.positions.astype(np.float64), particles.velocities.astype(np.float64))
    initial = metrics.measure(case, start, initial_volume=None, after_step=False).row["volume"]
    drifts = []
    for k in range(1, 21):
        s.advance_to(k * case.time.output_every)
        drifts.append(metrics.measure(case, metrics.Views.of(s), initial_volume=initial, after_step=True).row["volume_drift"])
    assert s.time == pytest.approx(case.time.end)
    assert max(abs(d) for d in drifts) <= case.checks.volume_drift_max, drifts


def _native_bench() -> Path | None:
    built = sorted(ROOT.glob("build/*/bench/flipcore_bench"), key=lambda p: p.stat().st_mtime)
    return built[-1] if built else None


@pytest.mark.skipif(_native_bench() is None, reason="flipcore_bench is not built (FLIPBENCH_BENCH=ON)")
@pytest.mark.parametrize("scene, refine", [("dense_blob", 1.0), ("dam_break_3d", 1.0), ("dam_break_3d", 1.5),
                                           ("dam_break_3d", 2.0)])
def test_native_bench_seeds_the_harness_count(scene, refine, tmp_path):
    """flipcore_bench builds its scenes in code; `flipbench bench` seeds the YAML case. One count."""
    out = tmp_path / "bench.json"
    subprocess.run([str(_native_bench()), scene, "--steps", "1", "--warmup", "0", "--refine", str(refine),
                    "--json", str(out)], check=True, capture_output=True, timeout=300)
    case = load_case(CASES / scene, [f"domain.refine={refine}"] if scene != "dense_blob" else []).case
    assert json.loads(out.read_text())["particles"] == seed_particles(case).count
