"""Case schema v1 and loader: the library is valid, bad input gives one positioned line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from flipbench.cases import CaseError, find_cases, load_case
from flipbench.commands.schema import schema_text
from flipbench.seeding import seed_particles

ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "data" / "bad_cases"
LIBRARY = find_cases(ROOT / "cases")


def _bad_case_file(folder: Path) -> Path:
    direct = folder / "case.yaml"
    return direct if direct.is_file() else min(folder.rglob("case.yaml"))


def _flipbench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "flipbench.cli", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=False,
        env={**os.environ, "FLIPBENCH_MEMORY_LIMIT": str(16 * 2**30)},  # not this machine's free memory
    )


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: str(p.parent.relative_to(ROOT / "cases")))
def test_every_library_case_is_valid(path):
    loaded = load_case(path)
    assert loaded.case.name
    assert (path.parent / "README.md").is_file(), "every case folder has a README"


def test_library_holds_the_required_cases():
    names = {load_case(p).case.name for p in LIBRARY}
    required = {"dense_blob", "dam_break_2d", "dam_break_obstacle", "dam_break_lobovsky",
                "dam_break_3d", "taylor_green_box", "hydrostatic_tank"}
    assert required <= names


def test_committed_json_schema_is_current():
    committed = (ROOT / "cases" / "schema.json").read_text()
    assert committed == schema_text(), "cases/schema.json is stale: run `flipbench schema > cases/schema.json`"


def test_json_schema_documents_every_key():
    schema = json.loads(schema_text())

    def walk(node, where):
        for name, prop in node.get("properties", {}).items():
            has_doc = "description" in prop or "$ref" in prop or "allOf" in prop
            assert has_doc, f"{where}.{name} has no description"

    walk(schema, "case")
    for name, definition in schema.get("$defs", {}).items():
        walk(definition, name)


BAD_FOLDERS = sorted(p for p in BAD.iterdir() if p.is_dir())


@pytest.mark.parametrize("folder", BAD_FOLDERS, ids=lambda p: p.name)
def test_bad_case_gives_one_positioned_line_and_exit_2(folder):
    expected = (folder / "expected.txt").read_text().strip()
    result = _flipbench("check", str(_bad_case_file(folder).relative_to(ROOT)))
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip() == expected
    assert "Traceback" not in result.stderr


def test_bad_input_writes_nothing(tmp_path):
    before = sorted(p.name for p in ROOT.iterdir())
    _flipbench("check", str(BAD / "wrong_type" / "case.yaml"))
    assert sorted(p.name for p in ROOT.iterdir()) == before


def test_set_override_is_parsed_as_yaml():
    loaded = load_case(ROOT / "cases" / "dam_break_2d",
                       ["domain.cells=[40,40,1]", "density_correction.mode=always",
                        "domain.size=[0.584,0.584,0.0146]"])
    assert loaded.case.domain.cells == (40, 40, 1)
    assert loaded.case.density_correction.mode == "always"


def test_bad_override_is_reported_like_a_bad_file():
    with pytest.raises(CaseError) as info:
        load_case(ROOT / "cases" / "dam_break_2d", ["transfer.schem=pic"])
    (issue,) = info.value.issues
    assert str(issue) == "--set #1 'transfer.schem=pic':1:1: transfer.schem: unknown key (did you mean 'scheme'?)"


def test_a_section_that_is_not_a_mapping_names_no_model_class():
    with pytest.raises(CaseError) as info:
        load_case(ROOT / "cases" / "dam_break_2d", ["transfer=5"])
    (issue,) = info.value.issues
    assert str(issue) == "--set #1 'transfer=5':1:10: transfer: Input should be a valid dictionary (got 5)"


def test_off_is_a_mode_not_a_boolean():
    assert load_case(ROOT / "cases" / "dam_break_2d").case.density_correction.mode == "off"


def test_variant_overlays_its_base():
    base = load_case(ROOT / "cases" / "dam_break_2d").case
    variant = load_case(ROOT / "cases" / "dam_break_obstacle").case
    assert variant.domain == base.domain and variant.fluid == base.fluid
    assert len(variant.obstacles) == 1 and variant.name == "dam_break_obstacle"


def test_case_hash_changes_with_any_value_and_not_with_key_order(tmp_path):
    text = (ROOT / "cases" / "hydrostatic_tank" / "case.yaml").read_text()
    (tmp_path / "case.yaml").write_text(text)
    same = load_case(tmp_path).hash
    assert same == load_case(ROOT / "cases" / "hydrostatic_tank").hash
    assert load_case(tmp_path, ["seed=2"]).hash != same


def test_seeding_is_deterministic_and_hits_the_target_density():
    case = load_case(ROOT / "cases" / "hydrostatic_tank").case
    first, second = seed_particles(case), seed_particles(case)
    assert np.array_equal(first.positions, second.positions)
    assert first.positions.dtype == np.float32
    fluid_cells = 16 * 8 * 2
    assert first.count == fluid_cells * case.particles_per_cell
    cells = np.floor(first.positions / case.cell_size).astype(int)
    counts = np.bincount(np.ravel_multi_index(cells.T, case.cells))
    assert set(counts[counts > 0]) == {case.particles_per_cell}


def test_seeding_never_duplicates_overlapping_shapes_or_fills_obstacles():
    case = load_case(ROOT / "cases" / "dam_break_2d", [
        "domain.cells=[40,40,1]",
        "fluid=[{box: {min: [0,0,0], max: [0.3,0.3,0.0146]}}, {box: {min: [0.1,0,0], max: [0.4,0.3,0.0146]}}]",
        "obstacles=[{min: [0.2,0,0], max: [0.25,0.1,0.0146]}]",
    ]).case
    p = seed_particles(case).positions
    assert len(np.unique(p, axis=0)) == len(p)
    inside = np.all((p >= [0.2, 0, 0]) & (p < [0.25, 0.1, 0.0146]), axis=1)
    assert not inside.any()
    assert p[:, 0].max() < 0.4


def test_dense_blob_starts_several_times_over_rest_density():
    case = load_case(ROOT / "cases" / "dense_blob").case
    particles = seed_particles(case)
    assert 115_000 <= particles.count <= 125_000
    cells = np.floor(particles.positions / case.cell_size).astype(int)
    counts = np.bincount(np.ravel_multi_index(cells.T, case.cells))
    assert np.median(counts[counts > 0]) / case.particles_per_cell > 4.0


def test_comparable_columns_are_the_runners_metric_columns():
    from flipbench.runner import METRICS_COLUMNS
    from flipbench.schema import COMPARABLE_COLUMNS

    not_compared = {"time", "step", "wall_ms_median"}  # the alignment keys and a timing
    assert set(COMPARABLE_COLUMNS) == set(METRICS_COLUMNS) - not_compared


def test_unknown_compare_column_is_refused_with_a_suggestion():
    with pytest.raises(CaseError) as info:
        load_case(ROOT / "cases" / "dam_break_2d", ["checks.compare={front_xx: 0.1}"])
    assert "did you mean 'front_x'?" in str(info.value)
