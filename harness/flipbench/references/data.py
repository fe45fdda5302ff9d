"""Reference data sets on disk: CSV files whose `#` lines are their provenance.

Every file under `reference/` keeps the provenance header it came with
(paper, where the numbers were found, non-dimensionalisation, geometry);
`read_reference_csv` returns that header verbatim with the table.
The folder is the repository's `reference/`, or $FLIPBENCH_REFERENCE_DIR.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .. import paths

MARTIN_MOYCE_FRONT = "martin_moyce_1952_front.csv"
MARTIN_MOYCE_HEIGHT = "martin_moyce_1952_height.csv"
LOBOVSKY_LEVELS = "lobovsky_2014_water_levels.csv"
JAXCFD_DIR = "jaxcfd"
OPENFOAM_DIR = "openfoam"


class ReferenceDataMissing(Exception):
    """A stored reference file (data set or cached solver result) is not there."""


@dataclass(frozen=True)
class ReferenceTable:
    path: Path
    header: list[str]  # the provenance lines, '#' included, verbatim
    table: pd.DataFrame


def reference_dir() -> Path:
    """`reference/` of the project (flipbench.paths), or FLIPBENCH_REFERENCE_DIR."""
    override = os.environ.get("FLIPBENCH_REFERENCE_DIR")
    return Path(override) if override else paths.reference_dir()


def reference_path(*parts: str) -> Path:
    return reference_dir().joinpath(*parts)


def read_reference_csv(path: str | os.PathLike) -> ReferenceTable:
    """A CSV with leading '#' provenance lines, then one header row, then numbers."""
    path = Path(path)
    if not path.is_file():
        raise ReferenceDataMissing(f"reference file not found: {path}")
    lines = path.read_text(encoding="utf-8").splitlines()
    header = [line for line in lines if line.startswith("#")]
    body = "\n".join(line for line in lines if not line.startswith("#"))
    return ReferenceTable(path, header, pd.read_csv(io.StringIO(body)))


def martin_moyce_front() -> pd.DataFrame:
    """Columns T, Z (n^2 = 2): T = n t sqrt(g/a), Z = x_front / a."""
    return read_reference_csv(reference_path(MARTIN_MOYCE_FRONT)).table


def martin_moyce_height() -> pd.DataFrame:
    """Columns tau, H (n^2 = 2): tau = t sqrt(g/a), H = h / (n^2 a)."""
    return read_reference_csv(reference_path(MARTIN_MOYCE_HEIGHT)).table


def lobovsky_levels() -> pd.DataFrame:
    """Column T = t sqrt(g/H) and one h/H column per series (see the file header)."""
    return read_reference_csv(reference_path(LOBOVSKY_LEVELS)).table


def jaxcfd_energy_path(case_name: str) -> Path:
    """reference/jaxcfd/<case>_energy.csv: columns time [s], energy_ratio E(t)/E(0)."""
    return reference_path(JAXCFD_DIR, f"{case_name}_energy.csv")


def openfoam_path(case_name: str) -> Path:
    """reference/openfoam/<case>.csv: columns time [s], front_x [m], column_height [m]."""
    return reference_path(OPENFOAM_DIR, f"{case_name}.csv")
