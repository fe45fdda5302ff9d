"""`flipbench bench`: spread statistics, rounding, --compare ratios, --json checked before timing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from flipbench.cli import main
from flipbench.commands import bench

DAM_BREAK_2D = Path(__file__).resolve().parents[1] / "cases" / "dam_break_2d" / "case.yaml"


def test_sample_stats_spread_and_rounding():
    stats = bench.sample_stats([1.0, 2.0, 3.0, 4.0, 100.0004])
    assert stats["median_ms"] == 3.0 and stats["min_ms"] == 1.0 and stats["max_ms"] == 100.0
    assert stats["iqr_ms"] == 2.0  # inclusive quartiles 2 and 4
    assert stats["std_ms"] == pytest.approx(43.6, abs=0.05)
    assert stats["mean_ms"] == 22.0
    assert bench.sample_stats([5.0])["iqr_ms"] == 0.0 and bench.sample_stats([5.0])["std_ms"] == 0.0


@pytest.mark.parametrize("value, text", [(24.6123, "24.6"), (0.020149, "0.0201"), (196.6, "197"),
                                         (1234.4, "1234"), (0.0, "0"), (None, "-")])
def test_significant_digits(value, text):
    assert bench.significant(value) == text


def _result(path: Path, median: float, stages: dict[str, float], **extra) -> Path:
    data = {"case": "dense_blob", "particles": 117649, "solver": "cpp", "threads": 2, "steps": 30,
            "commit": "abc", "median_ms": median, "iqr_ms": 0.5, "stages": stages,
            "stage_stats": {k: {"median_ms": v, "iqr_ms": 0.1} for k, v in stages.items()}, **extra}
    path.write_text(json.dumps(data))
    return path


def test_compare_prints_the_ratio_per_stage(tmp_path, capsys):
    base = _result(tmp_path / "a.json", 20.0, {"p2g": 8.0, "pressure": 10.0, "g2p": 2.0})
    new = _result(tmp_path / "b.json", 10.0, {"p2g": 4.0, "pressure": 5.0, "density_correction": 1.0})
    assert main(["bench", "--compare", str(base), str(new)]) == 0
    lines = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[3:]}
    assert lines["p2g"][-1] == "0.50" and lines["pressure"][-1] == "0.50" and lines["step"][-1] == "0.50"
    assert lines["g2p"][-1] == "-" and lines["density_correction"][-1] == "-"  # in one file only
    rows = {r["stage"]: r for r in bench.compare_results(json.loads(base.read_text()), json.loads(new.read_text()))}
    assert rows["p2g"]["ratio"] == 0.5 and rows["g2p"]["new_ms"] is None


def test_compare_refuses_different_scenes_and_broken_files(tmp_path, capsys):
    base = _result(tmp_path / "a.json", 20.0, {"p2g": 8.0})
    other = _result(tmp_path / "b.json", 10.0, {"p2g": 4.0}, case="dam_break_3d")
    assert main(["bench", "--compare", str(base), str(other)]) == 2
    assert "different scenes" in capsys.readouterr().err
    broken = tmp_path / "c.json"
    broken.write_text("{")
    assert main(["bench", "--compare", str(base), str(broken)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(broken) in err[0]
    assert main(["bench", str(DAM_BREAK_2D), "--compare", str(base), str(base)]) == 2


def test_json_onto_a_folder_is_refused_before_timing(tmp_path, monkeypatch, capsys):
    def no_solver(*args, **kwargs):
        raise AssertionError("a solver was built although --json names a folder")

    monkeypatch.setattr(bench, "make_solver", no_solver)
    assert main(["bench", str(DAM_BREAK_2D), "--json", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and str(tmp_path) in err
    assert main(["bench", str(DAM_BREAK_2D), "--json", str(tmp_path / "missing" / "b.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("threads", ["0", "100000"])
def test_bench_refuses_an_unusable_thread_count_in_one_line(threads, capsys):
    assert main(["bench", "dense_blob", "--threads", threads, "--steps", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--threads must be between 1 and" in err[0]


def _native_run(path: Path, particles: int, median: float) -> None:
    path.write_text(json.dumps({"case": "dense_blob", "solver": "cpp-native", "threads": 1, "steps": 5,
                                "particles": particles, "median_ms": median, "stages": {"p2g": median / 2}}))


def test_interleaved_summary_tables_builds_that_seed_different_counts(tmp_path):
    """A seeding change makes `bench --compare` refuse the pair; the summary still prints both, with both counts."""
    script = Path(__file__).resolve().parents[1] / "solvers" / "cpp" / "bench" / "interleaved_summary.py"
    (tmp_path / "json").mkdir()
    for n, (base, new) in enumerate([(10.0, 11.0), (12.0, 13.0)], start=1):
        _native_run(tmp_path / "json" / f"dense_blob_t1.base.{n}.json", 117649, base)
        _native_run(tmp_path / "json" / f"dense_blob_t1.new.{n}.json", 120050, new)
    done = subprocess.run([sys.executable, str(script), str(tmp_path), "aaa", "bbb", "dense_blob_t1"],
                          check=False, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "particles: base 117649, new 120050" in done.stdout
    assert "11.0" in done.stdout and "12.0" in done.stdout  # both builds' medians of the run medians
