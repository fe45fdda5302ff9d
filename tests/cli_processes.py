"""Real `flipbench` processes for the robustness tests, optionally held at a pause point.

`start(..., pause="aside", markers=DIR)` runs the CLI with the environment of
flipbench.fault_points; `wait_paused` returns once that very process has
reached the point (its marker file exists), so a test that then kills or
releases it knows the situation it tests has arisen.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flipbench import fault_points


def start(args: list[str], cwd: Path, pause: str | None = None, markers: Path | None = None,
          skip: int = 0) -> subprocess.Popen:
    env = dict(os.environ)
    if pause is not None:
        assert markers is not None and markers.is_dir()
        env.update({fault_points.PAUSE_AT: pause, fault_points.PAUSE_DIR: str(markers),
                    fault_points.PAUSE_SKIP: str(skip)})
    return subprocess.Popen([sys.executable, "-m", "flipbench.cli", *args], cwd=cwd, text=True, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def wait_paused(process: subprocess.Popen, markers: Path, pause: str, timeout: float = 120.0) -> Path:
    """The marker of `process` at `pause`, once it is there; fails if the process ends first."""
    marker = markers / f"{pause}.{process.pid}"
    deadline = time.monotonic() + timeout
    while not marker.exists():
        if process.poll() is not None:
            pytest.fail(f"the process ended (exit {process.returncode}) before it reached {pause!r}: "
                        f"{process.stderr.read()[-2000:]}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"the process never reached the pause point {pause!r}")
        time.sleep(0.005)
    return marker


def kill_9(process: subprocess.Popen) -> None:
    """SIGKILL, and check that it was the kill that ended the process."""
    process.kill()
    process.wait(timeout=30)
    process.stderr.close()
    assert process.returncode == -9, process.returncode
