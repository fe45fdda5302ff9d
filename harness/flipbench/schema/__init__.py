"""Case schema v1: every key with its type, unit, default and description.

The pydantic models in this package are the single source of truth for the
case format; `cases/schema.json` is generated from them (`flipbench schema`)
and a test fails when the committed copy is stale. Loading YAML, `base:`
overlays and error reporting live in `cases.py` and `case_yaml.py`.

- `base`: bounded value types, limits (MAX_OUTPUTS, ...) and `Strict`;
- `scene`: domain, boundary, obstacles, fluid shapes, physics;
- `method`: transfer, solves, density correction, viscosity, time, output;
- `checks`: measurements, reference checks, cross-solver columns, checks;
- `case`: `Case`, the whole file, and `estimated_particles`.
"""

from .base import (
    MAX_OUTPUTS,
    MAX_VISCOSITY_SUBSTEPS,
    SCHEMA_VERSION,
    Bounded,
    Bounded3,
    DomainSize,
    Effect,
    FiniteFloat,
    Length,
    PositiveFloat,
    SolverName,
    Strict,
    Vec3,
)
from .case import Case, estimated_particles
from .checks import COMPARABLE_COLUMNS, Checks, Dam, Measurements, ReferenceCheck, ReferenceName
from .method import DensityCorrection, Output, PressureSolve, Solve, Time, Transfer, ViscositySolver
from .scene import (
    Boundary,
    Box,
    Domain,
    FluidShape,
    InitialVelocity,
    Obstacle,
    Physics,
    WallCondition,
)

__all__ = [
    "COMPARABLE_COLUMNS", "MAX_OUTPUTS", "MAX_VISCOSITY_SUBSTEPS", "SCHEMA_VERSION", "Boundary", "Bounded",
    "Bounded3", "Box", "Case", "Checks", "Dam", "DensityCorrection", "Domain", "DomainSize", "Effect",
    "FiniteFloat", "FluidShape", "InitialVelocity", "Length", "Measurements", "Obstacle", "Output",
    "Physics", "PositiveFloat", "PressureSolve", "ReferenceCheck", "ReferenceName", "Solve", "SolverName", "Strict", "Time",
    "Transfer", "Vec3", "ViscositySolver", "WallCondition", "estimated_particles",
]
