"""Bounded value types, limits and the strict base model that every case section uses."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..vocabulary import ANY_SOLVER_NAMES

SCHEMA_VERSION = 1

Effect = Literal["gravity", "pressure", "density_correction", "viscosity"]
SolverName = Literal[ANY_SOLVER_NAMES]  # type: ignore[valid-type] - the registry's names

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
