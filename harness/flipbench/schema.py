"""Case schema v1: every key with its type, unit, default and description.

The pydantic models here are the single source of truth for the case format;
`cases/schema.json` is generated from them (`flipbench schema`) and a test
fails when the committed copy is stale. Loading YAML, `base:` overlays and
error reporting live in `cases.py`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, field_validator, model_validator

from .vocabulary import ANY_SOLVER_NAMES, SOLVER_NAMES

SCHEMA_VERSION = 1

Effect = Literal["gravity", "pressure", "density_correction", "viscosity"]
SolverName = Literal[ANY_SOLVER_NAMES]  # type: ignore[valid-type] - the registry's names
ReferenceName = Literal[
    "martin_moyce_1952_front",
    "martin_moyce_1952_height",
    "ritter_front",
    "lobovsky_2014_levels",
    "taylor_green_energy",
    "jaxcfd_taylor_green_energy",
    "hydrostatic_pressure",
]

PositiveFloat = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
#: Velocities and accelerations are bounded so that squares and sums stay far inside float32.
Bounded = Annotated[float, Field(strict=True, ge=-1e4, le=1e4, allow_inf_nan=False)]
Bounded3 = tuple[Bounded, Bounded, Bounded]
#: Most outputs a run may have (time.end / time.output_every): each writes files and table rows.
MAX_OUTPUTS = 10_000
#: Most explicit viscosity sub-steps per step (ceil(6 nu dt_max / h^2)); beyond, use implicit.
MAX_VISCOSITY_SUBSTEPS = 1000
Length = Annotated[float, Field(strict=True, ge=1e-4, le=1e4, allow_inf_nan=False)]  # 0.1 mm .. 10 km
DomainSize = tuple[Length, Length, Length]


class Strict(BaseModel):
    """Base: unknown keys are errors, no silent coercion of floats to ints."""

    model_config = ConfigDict(extra="forbid", strict=False, validate_default=True)


class Domain(Strict):
    size: DomainSize = Field(description="Box extent along x, y, z [m], 1e-4 to 1e4; the origin is at 0.")
    cells: tuple[
        Annotated[int, Field(strict=True, ge=1, le=4096)],
        Annotated[int, Field(strict=True, ge=1, le=4096)],
        Annotated[int, Field(strict=True, ge=1, le=4096)],
    ] = Field(description="Cells along x, y, z before `refine` [-]; cells must be cubes.")
    refine: Annotated[float, Field(strict=True, gt=0, le=16, allow_inf_nan=False)] = Field(
        1.0,
        description="Resolution knob [-]: cells per axis are round(cells * refine); "
        "particles scale with refine^3.",
    )

    @property
    def resolved_cells(self) -> tuple[int, int, int]:
        return tuple(max(1, round(c * self.refine)) for c in self.cells)  # type: ignore[return-value]

    @property
    def cell_size(self) -> float:
        return self.size[0] / self.resolved_cells[0]

    @model_validator(mode="after")
    def _cells_are_cubes(self) -> Domain:
        n = self.resolved_cells
        h = [s / c for s, c in zip(self.size, n)]
        if max(h) - min(h) > 1e-6 * max(h):
            raise ValueError(
                f"cells must be cubes: size/cells gives h = {h[0]:.6g}, {h[1]:.6g}, {h[2]:.6g} m"
            )
        return self


class Box(Strict):
    min: Vec3 = Field(description="Lower corner [m].")
    max: Vec3 = Field(description="Upper corner [m]; each component greater than `min`.")

    @model_validator(mode="after")
    def _ordered(self) -> Box:
        for axis, (lo, hi) in enumerate(zip(self.min, self.max)):
            if not hi > lo:
                raise ValueError(f"max[{axis}] = {hi} must exceed min[{axis}] = {lo}")
        return self


WallCondition = Literal["free_slip", "no_slip"]


class Obstacle(Box):
    walls: WallCondition | None = Field(
        None,
        description="Velocity condition on this obstacle's faces [-]: `free_slip` (normal velocity 0) "
        "or `no_slip` (tangential velocity 0 too); null inherits `boundary.walls`.",
    )


class Boundary(Strict):
    walls: WallCondition = Field(
        "free_slip",
        description="Velocity condition on the domain walls [-]: `free_slip` (normal velocity 0, "
        "tangential free) or `no_slip` (velocity 0 on the wall, docs/method.md \"Boundaries\").",
    )
    front_back: WallCondition | None = Field(
        None,
        description="Condition on the two walls normal to z [-]; null: as `walls`. `free_slip` there "
        "keeps a thin z slab two-dimensional, like OpenFOAM's empty front and back patches.",
    )

    @property
    def no_slip_axes(self) -> tuple[bool, bool, bool]:
        """Per axis: whether the two domain walls normal to it are no-slip."""
        side = self.walls == "no_slip"
        front_back = (self.front_back or self.walls) == "no_slip"
        return (side, side, front_back)

    def obstacle_no_slip(self, obstacle: Obstacle) -> bool:
        return (obstacle.walls or self.walls) == "no_slip"


class FluidShape(Strict):
    box: Box = Field(description="Axis-aligned box filled with particles.")
    velocity: Bounded3 = Field((0.0, 0.0, 0.0), description="Initial particle velocity [m/s], each component within +-1e4.")
    density_ratio: Annotated[float, Field(strict=True, gt=0, le=64, allow_inf_nan=False)] = Field(
        1.0,
        description="Seeding density relative to rest [-]: the shape is seeded with "
        "particles_per_cell * density_ratio particles per cell (dense_blob packs 4x).",
    )


class InitialVelocity(Strict):
    field: Literal["none", "taylor_green"] = Field(
        "none",
        description="Analytic velocity added to every particle: `taylor_green` is "
        "u = A sin(x) cos(y), v = -A cos(x) sin(y) (x, y in metres).",
    )
    amplitude: Bounded = Field(1.0, description="A [m/s], within +-1e4.")


class Physics(Strict):
    gravity: Bounded3 = Field((0.0, -9.81, 0.0),
                              description="Gravitational acceleration [m/s^2], each component within +-1e4.")
    density: Annotated[float, Field(strict=True, ge=0.1, le=1e5, allow_inf_nan=False)] = Field(
        1000.0, description="Rest density of the liquid [kg/m^3], 0.1 to 1e5 (outside, pressures "
        "under- or overflow the solves' tolerances).")
    viscosity: Annotated[float, Field(strict=True, ge=0, le=1e3, allow_inf_nan=False)] = Field(
        0.0, description="Kinematic viscosity [m^2/s]; used only with the `viscosity` effect."
    )


class Transfer(Strict):
    scheme: Literal["pic", "flip", "apic"] = Field("flip", description="Particle/grid transfer.")
    flip_ratio: Annotated[float, Field(strict=True, ge=0, le=1, allow_inf_nan=False)] = Field(
        0.95, description="FLIP share of the PIC/FLIP blend [-] (flip only)."
    )


class Solve(Strict):
    tolerance: Annotated[float, Field(strict=True, gt=0, lt=1, allow_inf_nan=False)] = Field(
        1e-6, description="Relative residual tolerance ||r|| / ||b|| of the CG solve [-]."
    )
    max_iterations: Annotated[int, Field(strict=True, ge=1, le=100000)] = Field(
        1000, description="CG iteration cap [-]."
    )
    preconditioner: Literal["mic0", "ic0", "none"] = Field(
        "mic0", description="Incomplete-Cholesky preconditioner of the CG solve."
    )


class DensityCorrection(Solve):
    mode: Literal["off", "always", "adaptive"] = Field(
        "adaptive",
        description="`off` never runs, `always` runs every step, `adaptive` runs when some "
        "fluid cell has rho/rho0 > alpha + beta * N_i / N_max (thesis eq. 17).",
    )
    alpha: Annotated[float, Field(strict=True, gt=0, le=100, allow_inf_nan=False)] = Field(
        1.05, description="Threshold offset [-]."
    )
    beta: Annotated[float, Field(strict=True, ge=0, le=100, allow_inf_nan=False)] = Field(
        0.0, description="Threshold slope on the particle-count ratio N_i / N_max [-]."
    )
    scope: Literal["global", "local"] = Field(
        "global",
        description="`global` solves on all fluid cells; `local` only on those within `margin` cells "
        "of a triggered cell (q = 0 outside, as in air), and moves only the particles near them.",
    )
    margin: Annotated[int, Field(strict=True, ge=0, le=64)] = Field(2, description="`local` scope: how far the "
        "solve window reaches beyond the triggered cells, along every axis (a box of 2 margin + 1 cells "
        "around each) [cells].")
    max_error: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] = Field(
        0.5,
        description="Bound c of the per-cell density error clamp(1 - rho/rho0, -c, c) that enters "
        "the solve [-]: the volume change one step asks of a cell (Kugelstadt et al.: 0.5).",
    )
    sides: Literal["compress_only", "two_sided"] = Field(
        "two_sided",
        description="`two_sided` also pulls under-dense cells together, except under-dense cells "
        "that touch air (thesis eq. 18); `compress_only` corrects over-dense cells only.",
    )
    resample_above: Annotated[float, Field(gt=1, le=100, allow_inf_nan=False)] | None = Field(
        2.0,
        description="rho/rho0 above which a cell's particles are re-placed on a jittered sub-lattice "
        "of the cell before the solve [-], velocities from the grid; null turns resampling off.",
    )


class ViscositySolver(Solve):
    method: Literal["explicit", "implicit"] = Field(
        "implicit", description="Explicit (sub-stepped) or implicit (CG) grid diffusion."
    )


class Time(Strict):
    end: Annotated[float, Field(strict=True, ge=0, le=1e4, allow_inf_nan=False)] = Field(
        1.0, description="Simulated end time [s]."
    )
    cfl: Annotated[float, Field(strict=True, gt=0, le=10, allow_inf_nan=False)] = Field(
        1.0, description="CFL number: dt = cfl * h / max|v| [-]."
    )
    dt_max: PositiveFloat = Field(0.002, description="Largest step [s].")
    dt_min: PositiveFloat = Field(1e-6, description="Smallest step [s]; a smaller CFL step is an error.")
    output_every: PositiveFloat = Field(0.01, description="Interval between outputs [s].")
    max_steps: Annotated[int, Field(strict=True, ge=1)] | None = Field(
        None, description="Stop after this many steps even before `end` (stress cases)."
    )

    @model_validator(mode="after")
    def _dt_range(self) -> Time:
        if self.dt_min > self.dt_max:
            raise ValueError(f"dt_min = {self.dt_min} must not exceed dt_max = {self.dt_max}")
        outputs = self.end / self.output_every
        if self.max_steps is not None:  # a step reaches at most one output time
            outputs = min(outputs, self.max_steps)
        if outputs > MAX_OUTPUTS:
            raise ValueError(f"end / output_every = {outputs:.3g} outputs, more than {MAX_OUTPUTS:,} "
                             "(raise output_every)")
        return self


class Output(Strict):
    particles: StrictBool = Field(True, description="Write particles_NNNNN.vtu at each output time.")
    grid: StrictBool = Field(True, description="Write grid_NNNNN.vti at each output time.")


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
    "particles", "particles_outside", "volume", "volume_drift", "fluid_cells",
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
    pressure: Solve = Field(default_factory=Solve)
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
