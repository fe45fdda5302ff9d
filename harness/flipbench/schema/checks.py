"""What a run measures and how it is judged: the `measurements:` and `checks:` sections."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from .base import PositiveFloat, Strict

ReferenceName = Literal[
    "martin_moyce_1952_front",
    "martin_moyce_1952_height",
    "ritter_front",
    "lobovsky_2014_levels",
    "taylor_green_energy",
    "jaxcfd_taylor_green_energy",
    "hydrostatic_pressure",
]


class Dam(Strict):
    width: PositiveFloat = Field(description="Initial column width a [m] (Martin & Moyce).")
    height: PositiveFloat = Field(description="Initial column height n^2 a [m].")
    front_depth: PositiveFloat = Field(
        0.001, description="Liquid depth [m] below which the floor counts as dry for front_x and "
        "front_x_particles (the depth-integrated height of a cell column)."
    )


class Measurements(Strict):
    dam: Dam | None = Field(
        None, description="Dam-break column; enables front_x, front_x_particles and column_height."
    )
    gauges: list[PositiveFloat] = Field(
        default_factory=list, description="x positions of water-level gauges [m], distinct, inside the domain."
    )

    @field_validator("gauges")
    @classmethod
    def _distinct(cls, value: list[float]) -> list[float]:
        names = [f"{x:g}" for x in value]  # as their metrics.csv columns level_<x> print them
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"gauges listed twice (same column level_<x>): {', '.join(dupes)}")
        return value


class ReferenceCheck(Strict):
    rms_max: PositiveFloat = Field(description="Largest accepted RMS error, in the data's units.")
    max_max: PositiveFloat | None = Field(None, description="Largest accepted pointwise error.")


#: metrics.csv columns a cross-solver tolerance may name (plus level_<x> gauge columns);
#: tests/test_cases.py checks this list against what the runner writes.
COMPARABLE_COLUMNS = (
    "particles", "particles_outside", "volume", "volume_drift", "volume_error", "rho_mean", "fluid_cells",
    "div_l2", "div_linf", "div_l2_norm", "div_linf_norm", "rho_p01", "rho_p50", "rho_p95",
    "rho_p99", "rho_max", "frac_rho_over_1p1", "speed_max", "kinetic_energy", "potential_energy",
    "front_x", "front_x_particles", "column_height", "density_correction_steps",
)


class Checks(Strict):
    particle_count: Literal["exact", "none"] = Field("exact", description="Particle count check.")
    volume_drift_max: PositiveFloat | None = Field(
        None, description="Largest |V(t)/V(0) - 1| over the run [-]."
    )
    divergence_linf_max: PositiveFloat | None = Field(
        None, description="Largest post-projection divergence over fluid cells, in units of U/h "
        "with U = max(speed_max, sqrt(|g| h)) [-]."
    )
    density_max: PositiveFloat | None = Field(
        None, description="Largest rho/rho0 at the final time [-]."
    )
    velocity_max: PositiveFloat | None = Field(
        None, description="Largest particle speed at the final time [m/s] (still tanks)."
    )
    energy_growth_max: PositiveFloat | None = Field(
        None, description="Largest (E(t) - E(0)) / E(0) of kinetic + potential energy [-]."
    )
    references: dict[ReferenceName, ReferenceCheck] = Field(
        default_factory=dict, description="Reference data sets and their error tolerances."
    )
    compare: dict[str, PositiveFloat] = Field(
        default_factory=dict,
        description="Cross-solver tolerances per metrics.csv column (flipbench compare).",
    )

    @field_validator("compare")
    @classmethod
    def _known_columns(cls, value: dict[str, float]) -> dict[str, float]:
        import difflib
        import re

        for column in value:
            if column not in COMPARABLE_COLUMNS and not re.fullmatch(r"level_[0-9.e+-]+", column):
                close = difflib.get_close_matches(column, COMPARABLE_COLUMNS, n=1)
                hint = f"did you mean '{close[0]}'?" if close else "see docs/run-folder.md"
                raise ValueError(f"'{column}' is not a metrics.csv column ({hint})")
        return value
