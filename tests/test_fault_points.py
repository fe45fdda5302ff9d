"""The test-only pause points: off without FLIPBENCH_PAUSE_AT, and a clear error for bad settings."""

from __future__ import annotations

import threading

import pytest
from flipbench import fault_points


def test_a_pause_point_not_named_in_the_environment_returns_at_once(monkeypatch, tmp_path):
    monkeypatch.setenv(fault_points.PAUSE_AT, "elsewhere")
    monkeypatch.setenv(fault_points.PAUSE_DIR, str(tmp_path))
    fault_points.pause("here")
    assert not list(tmp_path.iterdir())


def test_a_named_pause_point_waits_at_its_marker_until_it_is_removed(monkeypatch, tmp_path):
    monkeypatch.setenv(fault_points.PAUSE_AT, "here")
    monkeypatch.setenv(fault_points.PAUSE_DIR, str(tmp_path))
    monkeypatch.delenv(fault_points.PAUSE_SKIP, raising=False)
    waiting = threading.Thread(target=fault_points.pause, args=("here",))
    waiting.start()
    for _ in range(5000):
        if fault_points.markers(tmp_path, "here"):
            break
        waiting.join(0.001)
    assert waiting.is_alive() and len(fault_points.markers(tmp_path, "here")) == 1
    fault_points.markers(tmp_path, "here")[0].unlink()
    waiting.join(5.0)
    assert not waiting.is_alive()


@pytest.mark.parametrize("skip", ["two", "-1", "1.5"])
def test_a_skip_that_is_not_a_count_is_named_in_one_sentence(monkeypatch, tmp_path, skip):
    monkeypatch.setenv(fault_points.PAUSE_AT, "skip_check")
    monkeypatch.setenv(fault_points.PAUSE_DIR, str(tmp_path))
    monkeypatch.setenv(fault_points.PAUSE_SKIP, skip)
    with pytest.raises(RuntimeError, match=rf"FLIPBENCH_PAUSE_SKIP='{skip}' is not a count"):
        fault_points.pause("skip_check")


def test_a_missing_marker_folder_is_named_instead_of_a_traceback_from_touch(monkeypatch, tmp_path):
    monkeypatch.setenv(fault_points.PAUSE_AT, "dir_check")
    monkeypatch.setenv(fault_points.PAUSE_DIR, str(tmp_path / "absent"))
    monkeypatch.delenv(fault_points.PAUSE_SKIP, raising=False)
    with pytest.raises(RuntimeError, match="FLIPBENCH_PAUSE_DIR=.*absent.* is not a folder"):
        fault_points.pause("dir_check")
