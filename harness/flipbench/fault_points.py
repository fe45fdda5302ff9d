"""Pause points: where the robustness tests stop a real `flipbench` process to race or kill it.

A writer calls `pause("name")` at the moments a kill or a second writer would
do the most harm (the folder renamed aside for its delete, a table appended
but not yet committed, a temporary file written but not yet renamed). With
FLIPBENCH_PAUSE_AT=name and FLIPBENCH_PAUSE_DIR=DIR in the environment, the
process creates DIR/<name>.<pid> on reaching the point (after skipping the
first FLIPBENCH_PAUSE_SKIP hits, default 0) and waits until that file is
removed, so a test knows the situation it is about to test has arisen and can
kill or release the process there. Without FLIPBENCH_PAUSE_AT a pause point
is one dictionary lookup; nothing else reads these variables.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

PAUSE_AT, PAUSE_DIR, PAUSE_SKIP = "FLIPBENCH_PAUSE_AT", "FLIPBENCH_PAUSE_DIR", "FLIPBENCH_PAUSE_SKIP"
#: A paused process nobody releases or kills goes on after this long (a test failed meanwhile).
MAX_PAUSE_S = 300.0
_hits: dict[str, int] = {}


def pause(name: str) -> None:
    """Wait at the pause point `name` if the environment asks for it (see the module doc)."""
    if os.environ.get(PAUSE_AT) != name:
        return
    _hits[name] = _hits.get(name, 0) + 1
    if _hits[name] <= _skip():
        return
    marker = _folder() / f"{name}.{os.getpid()}"
    marker.touch()
    deadline = time.monotonic() + MAX_PAUSE_S
    while marker.exists() and time.monotonic() < deadline:
        time.sleep(0.002)


def _skip() -> int:
    raw = os.environ.get(PAUSE_SKIP) or "0"
    if not raw.strip().isdigit():
        raise RuntimeError(f"{PAUSE_SKIP}={raw!r} is not a count of hits to skip (a whole number >= 0)")
    return int(raw)


def _folder() -> Path:
    folder = Path(os.environ.get(PAUSE_DIR) or ".")
    if not folder.is_dir():
        raise RuntimeError(f"{PAUSE_DIR}={str(folder)!r} is not a folder: the pause point "
                           f"cannot leave its marker there")
    return folder


def markers(folder: Path, name: str) -> list[Path]:
    """The marker files of processes paused at `name` in `folder` (for the tests)."""
    return sorted(Path(folder).glob(f"{name}.*"))
