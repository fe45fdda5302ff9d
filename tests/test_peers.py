"""The SPlisHSPlasH peer adapter: scene from a case, refusals, and a tiny real run.

The scene tests need no SPlisHSPlasH; the run test needs the `[peers]` extra
and is skipped, saying so, without it.
"""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import DAM_BREAK_2D, ROOT
from flipbench import metrics
from flipbench.cases import load_case
from flipbench.peers import splishsplash_scene as scene_mod
from flipbench.seeding import seed_particles

HAVE_PEER = importlib.util.find_spec("pysplishsplash") is not None
needs_peer = pytest.mark.skipif(not HAVE_PEER, reason="SPlisHSPlasH not installed (the [peers] extra)")
#: ~1,500 particles: a 40 x 40 x 1 dam break for 0.05 s.
TINY_DAM = ["domain.refine=0.25", "time.end=0.05", "checks.references={}"]


def test_quasi_2d_case_runs_as_2d_with_one_flipbench_particle_volume_per_sph_particle():
    case = load_case(DAM_BREAK_2D).case
    lay = scene_mod.layout(case)
    assert lay.two_d
    assert lay.particle_volume == pytest.approx(case.cell_size**3 / case.particles_per_cell, rel=1e-12)
    column = case.fluid[0].box
    area = (column.max[0] - column.min[0]) * (column.max[1] - column.min[1])
    sph_count = area / (2 * lay.radius) ** 2
    flipbench_count = len(seed_particles(case).positions)
    assert sph_count == pytest.approx(flipbench_count, rel=0.02)


def test_3d_case_spacing_is_flipbench_lattice_spacing():
    case = load_case(ROOT / "cases" / "dam_break_3d").case
    lay = scene_mod.layout(case)
    assert not lay.two_d
    assert 2 * lay.radius == pytest.approx(case.cell_size / case.particles_per_cell ** (1 / 3))


def test_time_step_is_capped_by_the_fall_speed_over_the_column():
    case = load_case(DAM_BREAK_2D).case
    lay = scene_mod.layout(case)
    expected = 0.4 * 2 * lay.radius / math.sqrt(2 * 9.81 * 0.292)
    assert scene_mod.time_step_cap(case, lay) == pytest.approx(min(expected, case.time.dt_max))


def test_scene_has_walls_obstacles_fluid_and_gravity(tmp_path):
    case = load_case(ROOT / "cases" / "dam_break_obstacle").case
    mesh = tmp_path / "box.obj"
    scene_mod.write_box_mesh(mesh)
    scene = scene_mod.scene(case, mesh)
    walls, obstacle = scene["RigidBodies"]
    assert walls["isWall"] and walls["mapInvert"] and walls["scale"][:2] == list(case.domain.size[:2])
    assert not obstacle["isWall"] and obstacle["translation"][:2] == list(case.obstacles[0].min[:2])
    assert scene["FluidBlocks"][0]["end"][:2] == list(case.fluid[0].box.max[:2])
    assert scene["Configuration"]["gravitation"] == list(case.physics.gravity)
    assert scene["Configuration"]["sim2D"] is True


@pytest.mark.parametrize("override, key", [
    ("effects=[gravity,pressure,density_correction]", "effects"),
    ("transfer.scheme=apic", "transfer"),
    ("advection=euler", "advection"),
    ("fluid.0.density_ratio=2.0", "fluid.density_ratio"),
])
def test_unsupported_settings_are_named(override, key):
    case = load_case(DAM_BREAK_2D, [override]).case
    assert key in [k for k, _ in scene_mod.unsupported(case)]


def test_run_refuses_an_unsupported_key_in_one_line_with_exit_2(tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from flipbench.cli import main; sys.exit(main(sys.argv[1:]))",
         "run", str(ROOT / "cases" / "dense_blob"), "--solver", "splishsplash", "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert done.returncode == 2, done.stderr
    if HAVE_PEER:
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "effects" in lines[0] and "splishsplash" in lines[0]
        assert not any(tmp_path.iterdir())
    else:
        assert "not installed" in done.stderr


@pytest.fixture(scope="module")
def tiny_dam_break_through_the_adapter(tmp_path_factory):
    """(start row, end row, mean v_y at the end) of the tiny dam break run through the peer to 0.05 s."""
    from flipbench.peers.splishsplash import SplishSplashSolver

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("FLIPBENCH_CACHE", str(tmp_path_factory.mktemp("cache")))
        case = load_case(DAM_BREAK_2D, TINY_DAM).case
        solver = SplishSplashSolver(case, None, threads=1)
        try:
            assert solver.count < 2000
            start = metrics.measure(case, metrics.Views.of(solver), after_step=False).row
            steps = solver.advance_to(0.05)
            assert solver.time == pytest.approx(0.05, abs=1e-12)
            assert all(s["time"] <= 0.05 + 1e-12 for s in steps)
            end = metrics.measure(case, metrics.Views.of(solver), initial_volume=start["volume"]).row
            mean_vy = float(np.mean(solver.velocities[:, 1]))
        finally:
            solver.close()
    return start, end, mean_vy


@needs_peer
def test_tiny_dam_break_runs_through_the_adapter_and_falls(tiny_dam_break_through_the_adapter):
    start, end, mean_vy = tiny_dam_break_through_the_adapter
    assert start["rho_p50"] == pytest.approx(1.0, abs=0.05)  # one SPH particle = one flipbench volume
    assert end["particles_outside"] == 0
    assert mean_vy < -0.1 * 9.81 * 0.05  # the column falls (its surface at about g t)
    assert end["speed_max"] > 0.5 * 9.81 * 0.05
    assert np.isfinite(end["kinetic_energy"]) and end["kinetic_energy"] > 0


@needs_peer
@pytest.mark.xfail(strict=True, reason="open finding: measured as mass / mean density, the SPH column expands "
                   "by 13.9 % in its first 0.05 s (rho_p50 1.00 -> 0.85, its top 0.292 -> 0.333 m), which "
                   "the old min(rho/rho0, 1) volume could not read; measured: SPlisHSPlasH's DFSPH with "
                   "volume-map walls expands per step (the seeded block is at SPH's rest density; a weightless "
                   "block touching walls grows 23 %, one touching none does not; 10x shorter steps expand "
                   "10x faster, SPlisHSPlasH's own 2D dam break too), docs/peers.md")
def test_tiny_dam_break_through_the_adapter_keeps_its_volume(tiny_dam_break_through_the_adapter):
    _, end, _ = tiny_dam_break_through_the_adapter
    assert abs(end["volume_drift"]) < 0.05
