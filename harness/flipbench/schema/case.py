"""The case: one scene with its method options and checks, and estimates derived from it."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import ConfigDict, Field, field_validator

from ..vocabulary import SOLVER_NAMES
from .base import Effect, SolverName, Strict
from .checks import Checks, Measurements
from .method import DensityCorrection, Output, PressureSolve, Time, Transfer, ViscositySolver
from .scene import Boundary, Domain, FluidShape, InitialVelocity, Obstacle, Physics


class Case(Strict):
    """One simulation scene: geometry, physics, method options and what to check."""

    schema_: Literal[1] = Field(alias="schema", description="Schema version; must be 1.")

    @field_validator("schema_", mode="before")
    @classmethod
    def _integer_version(cls, value):
        if type(value) is not int:  # True and 1.0 equal 1, but are not a version number
            raise ValueError(f"must be the integer 1 (got {value!r})")
        return value
    name: str = Field(description="Case name; also the run sub-folder name.", pattern=r"^[A-Za-z0-9_\-]+$")
    description: str = Field("", description="One line saying what the case reproduces.")
    domain: Domain
    fluid: list[FluidShape] = Field(default_factory=list, description="Union of fluid shapes.")
    obstacles: list[Obstacle] = Field(default_factory=list, description="Solid boxes.")
    boundary: Boundary = Field(default_factory=Boundary)
    particles_per_cell: Annotated[int, Field(strict=True, ge=1, le=64)] = Field(
        8, description="Rest particle count per cell N_max [-]; sets the particle mass."
    )
    seed: Annotated[int, Field(strict=True, ge=0, lt=2**63)] = Field(1, description="Seed of the jittered lattice.")
    jitter: Annotated[float, Field(strict=True, ge=0, le=1, allow_inf_nan=False)] = Field(
        0.5, description="Jitter of each particle within its lattice cell [fraction of spacing]."
    )
    initial_velocity: InitialVelocity = Field(default_factory=InitialVelocity)
    physics: Physics = Field(default_factory=Physics)
    effects: list[Effect] = Field(
        default_factory=lambda: ["gravity", "pressure"], description="Stages to run, by name."
    )
    transfer: Transfer = Field(default_factory=Transfer)
    advection: Literal["euler", "rk2"] = Field(
        "rk2", description="`euler` moves with the particle velocity; `rk2` through the grid."
    )
    density_correction: DensityCorrection = Field(default_factory=DensityCorrection)
    pressure: PressureSolve = Field(default_factory=PressureSolve)
    viscosity_solver: ViscositySolver = Field(default_factory=ViscositySolver)
    time: Time = Field(default_factory=Time)
    output: Output = Field(default_factory=Output)
    measurements: Measurements = Field(default_factory=Measurements)
    solvers: list[SolverName] = Field(
        default_factory=lambda: list(SOLVER_NAMES), min_length=1,
        description="Solvers that run this case (at least one)."
    )
    checks: Checks = Field(default_factory=Checks)

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    @field_validator("effects", "solvers")
    @classmethod
    def _unique(cls, value: list[str]) -> list[str]:
        dupes = sorted({v for v in value if value.count(v) > 1})
        if dupes:
            raise ValueError(f"listed twice: {', '.join(dupes)}")
        return value

    # Derived quantities shared by both solvers and the harness.
    @property
    def cell_size(self) -> float:
        return self.domain.cell_size

    @property
    def cells(self) -> tuple[int, int, int]:
        return self.domain.resolved_cells

    @property
    def particle_mass(self) -> float:
        """m_p such that rho0 = m_p * particles_per_cell / h^3 equals physics.density."""
        return self.physics.density * self.cell_size**3 / self.particles_per_cell

    def has(self, effect: str) -> bool:
        return effect in self.effects


def estimated_particles(case: Case) -> int:
    """Upper estimate of the seeded particle count (before removing obstacle overlap)."""
    h3 = case.cell_size**3
    total = 0.0
    for shape in case.fluid:
        volume = math.prod(hi - lo for lo, hi in zip(shape.box.min, shape.box.max))
        total += volume / h3 * case.particles_per_cell * shape.density_ratio
    return int(total)
