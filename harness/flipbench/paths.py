"""Where the project's data lives: cases/, reference/, sweeps/ and the report plans in reports/.

One answer for every module. In order:
1. `FLIPBENCH_ROOT`, if set;
2. the checkout this package is imported from (editable install);
3. the working folder or one of its parents, if it is a flipbench checkout
   (a wheel install run from a clone, as tox does);
4. the copy installed with the wheel (`flipbench/data/`, see solvers/cpp/CMakeLists.txt).
"""

from __future__ import annotations

import os
from pathlib import Path


def _is_project(folder: Path) -> bool:
    return (folder / "cases" / "schema.json").is_file() and (folder / "reference").is_dir()


def project_root() -> Path:
    override = os.environ.get("FLIPBENCH_ROOT")
    if override:
        return Path(override).resolve()
    here = Path(__file__).resolve()
    cwd = Path.cwd().resolve()
    for candidate in [*here.parents, cwd, *cwd.parents]:
        if _is_project(candidate):
            return candidate
    installed = here.parent / "data"
    if _is_project(installed):
        return installed
    return cwd


def cases_dir() -> Path:
    return project_root() / "cases"


def reference_dir() -> Path:
    return project_root() / "reference"


def sweeps_dir() -> Path:
    return project_root() / "sweeps"
