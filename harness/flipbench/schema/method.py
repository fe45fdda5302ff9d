"""The method: transfer, solves, density correction, viscosity, time stepping and output."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, StrictBool, model_validator

from .base import MAX_OUTPUTS, PositiveFloat, Strict

#: density_correction.passes: one, the authors' single projection per step (the thesis's stage). Three
#: lower dense_blob's late-time max (always: above 1.1 at 30 % -> 0 % of the outputs in [1.5, 2] s, seed 1)
#: but do not remove it, at 1.8x its step and 2.7x the corrected dam break's run (docs/method.md stage 2).
PASSES_DEFAULT = 1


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
    preconditioner: Literal["mic0", "ic0", "none", "mic0_blocks"] = Field(
        "mic0",
        description="Incomplete-Cholesky preconditioner of the CG solve. mic0_blocks: MIC(0) of the "
        "matrix with the y-couplings across one fixed row boundary (where the unknowns summed over the "
        "planes reach half) left out, a block-diagonal preconditioner over two y bands whose sweeps two "
        "threads run without waiting for each other (docs/method.md stage 5); same matrix, other iterates. "
        "Measured slower than mic0 on dense_blob at 1 and 2 threads (about 1.65x the iterations: "
        "solvers/cpp/README.md, 'Blocked MIC(0)').",
    )


class PressureSolve(Solve):
    warm_start: StrictBool = Field(
        True,
        description="Start each pressure CG from the best multiple (in the A-norm) of the previous "
        "step's pressure, rounded to float32, instead of from 0 (docs/method.md stage 5). "
        "Same tolerance, fewer iterations; another iterate within that tolerance.",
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
    passes: Annotated[int, Field(strict=True, ge=1, le=16)] = Field(
        PASSES_DEFAULT,
        description="Corrections per step [-], each from a fresh density estimate of the moved particles "
        "(docs/method.md stage 2): one linearized pass removes only about half of a one-cell excess. "
        "`adaptive` runs a further pass only while some cell is still over the threshold.",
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
