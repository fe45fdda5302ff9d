"""The scene: domain, walls, obstacles, fluid shapes, initial velocity and physics."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .base import Bounded, Bounded3, DomainSize, Strict, Vec3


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
