"""NumpySolver: the step of docs/method.md as a list of stage functions.

Precision: float64 throughout (particles and grid); the harness's float32
initial particles are converted once at construction. Particles are stored
as (3, N) arrays (structure of arrays) and never reordered, so
`particle_ids` is the identity; the (N, 3) views are transposes.
"""

from __future__ import annotations

import time as _clock
from dataclasses import dataclass, field

import numpy as np
from flipbench.vocabulary import StepStats, empty_step_stats

from . import advection, density, extrapolation, pressure, resample, transfer, viscosity, walls
from .grid import Grid
from .memory import keep_freed_memory
from .poisson import PoissonSolver
from .timestep import StepSize, UnstableStepError, choose_step

# Bumped whenever a step's results change: report sweeps key their cached points
# on it (0.1.1: the step ends with the density correction; the lattice seeds
# each box's target count).
VERSION = "0.1.1"


def _particle_array(name: str, array, rows: int | None = None) -> np.ndarray:
    """The (3, N) float64 copy of an (N, 3) real, finite particle array; one clear error otherwise."""
    values = np.asarray(array)
    if values.dtype.kind not in "fiu":
        raise TypeError(f"particle {name} must be a real numeric (N, 3) array, not dtype {values.dtype}")
    if values.ndim != 2 or values.shape[1] != 3:
        raise ValueError(f"particle {name} must have shape (N, 3), not {values.shape}")
    if rows is not None and values.shape[0] != rows:
        raise ValueError(f"particle {name} have {values.shape[0]} rows but positions have {rows}")
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        raise ValueError(f"particle {name} must be finite: row {int(np.argmin(finite))} is not")
    return np.array(values, dtype=np.float64).T.copy()


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


@dataclass
class StepContext:
    """What the stages of one step share: its size and per-step caches."""

    size: StepSize
    stats: dict = field(default_factory=dict)
    grid_velocity: np.ndarray | None = None  # interp(u)(x_p) from G2P, (3, N)

    @property
    def dt(self) -> float:
        return self.size.dt


class NumpySolver:
    """The method of docs/method.md in vectorized NumPy (SolverProtocol)."""

    name = "python"
    version = VERSION
    precision = "float64"

    def __init__(self, case, particles, threads: int | None = None):
        keep_freed_memory()  # big temporaries reuse the heap instead of page-faulting (memory.py)
        self.case = case
        self.grid = Grid(case)
        self._poisson = PoissonSolver(self.grid)  # allocates nothing until a solve runs
        self.threads = threads  # NumPy runs single-threaded here; accepted for the interface
        self._x = _particle_array("positions", particles.positions)
        count = self._x.shape[1]
        self._v = _particle_array("velocities", particles.velocities, rows=count)
        self._ids = np.arange(count, dtype=np.int64)
        self._c = np.zeros((3, 3, count)) if case.transfer.scheme == "apic" else None
        self._time, self._steps = 0.0, 0
        self._ghost = density.ghost_density(self.grid, case.particles_per_cell)
        self._faces = [np.zeros(s) for s in self.grid.face_shapes]
        self._pressure = np.zeros(self.grid.cells) if case.has("pressure") else None
        self._context: StepContext | None = None  # the last step's
        self._stages = self._enabled_stages()
        # Stage 1 on the initial particles: the first step's cell types and N_i (a step ends with 1 and 2).
        self._sampler_now: transfer.Sampler | None = None  # stencils at the current positions, None when stale
        self._density_estimate(None)
        self._estimate_current = True  # False after run_stage re-ran advect
        self._projected_cell_type = self._cell_type  # the `cell_type` view before any step

    def _enabled_stages(self):
        """The stages of docs/method.md in the order a step runs them; a stage whose effect is off is not listed.

        A step runs 3 to 8 on the estimate the previous step ended with (or the constructor's), then 1 and 2
        on the moved particles, so what it leaves is the corrected state (the IDP authors' loop). Density
        correction with `mode: off` never runs, so it is not listed either.
        """
        has = self.case.has
        correct = has("density_correction") and self.case.density_correction.mode != "off"
        stages = [
            ("p2g", self._p2g),
            ("forces", self._forces) if has("gravity") else None,
            ("viscosity", self._viscosity) if has("viscosity") else None,
            ("pressure", self._pressure_projection) if has("pressure") else None,
            ("extrapolate", self._extrapolate),
            ("g2p", self._g2p),
            ("advect", self._advect),
            ("density_estimate", self._density_estimate),
            ("density_correction", self._density_correction) if correct else None,
        ]
        return [stage for stage in stages if stage is not None]

    # ------------------------------------------------------------------ stages
    def _sampler(self) -> transfer.Sampler:
        """Stencils at the current positions, rebuilt after the particles moved (kept across steps)."""
        if self._sampler_now is None:
            self._sampler_now = transfer.Sampler(self._x, self.grid)
        return self._sampler_now

    def _density_estimate(self, ctx: StepContext | None) -> None:
        """docs/method.md stage 1: rho/rho0, N_i and the cell types the next step's stages 3-7 use."""
        self._estimate = density.estimate_density(self.grid, self._sampler(), self.case.particles_per_cell,
                                                  self._ghost)
        self._cell_type = self.grid.cell_types(self._estimate.counts)
        self._fluid_faces = self.grid.fluid_adjacent_faces(self._cell_type)

    def _density_correction(self, ctx: StepContext) -> None:
        """docs/method.md stage 2 (thesis eqs. 17-19): always, or adaptive when a cell passes eq. 17.

        `passes` times, each pass from a fresh stage-1 estimate of the moved particles; the step's
        trigger and solve set are its first pass's, iterations and resampled cells add up, the
        largest move is the largest of any pass, the residual is the last pass's.
        """
        settings = self.case.density_correction
        ctx.stats.update(dc_iterations=0, dc_resampled_cells=0, dc_residual=0.0, dc_max_displacement=0.0)
        for number in range(settings.passes):
            if number > 0:
                self._density_estimate(ctx)
            if not self._correct_density_once(ctx, settings, first=number == 0):
                break

    def _correct_density_once(self, ctx: StepContext, settings, first: bool) -> bool:
        """One pass of stage 2; False when it moved nothing (not triggered, or q = 0)."""
        triggered = density.over_threshold(self._estimate, self._cell_type, settings, self.case.particles_per_cell)
        over = int(triggered.sum())
        runs = settings.mode == "always" or (settings.mode == "adaptive" and over > 0)
        if first:
            ctx.stats.update(dc_cells_over=over, dc_triggered=runs)
        if not runs:
            return False
        result = density.correct_density(self._poisson, self._sampler(), self._estimate, self._cell_type,
                                         triggered, settings, self._resampler(settings))
        self._sampler_now = None  # the particles moved
        stats = ctx.stats
        if first:
            stats["dc_solve_cells"] = result.solve_cells
        stats.update(dc_iterations=stats["dc_iterations"] + result.iterations, dc_residual=result.residual,
                     dc_max_displacement=float(np.maximum(stats["dc_max_displacement"], result.max_displacement)),
                     dc_resampled_cells=stats["dc_resampled_cells"] + result.resampled_cells)
        return result.iterations > 0

    def _resampler(self, settings):
        """Stage 2's resampling of degenerate cells for this step, or None when it is off."""
        if settings.resample_above is None:
            return None
        resampler = resample.Resampler(self.grid, self.case.seed, self._steps + 1, settings.resample_above)
        return lambda cells: resampler(self._x, self._v, self._c, self._faces, self._estimate.ratio, cells)

    def _p2g(self, ctx: StepContext) -> None:
        """docs/method.md stage 3 (thesis eqs. 3-15): splat to faces; keep u_old (FLIP) and weight sums."""
        stencils = self._sampler().faces()
        self._faces, self._weight_sums = transfer.particles_to_grid(stencils, self._x, self._v, self._c)
        self._old_faces = [face.copy() for face in self._faces] if self.case.transfer.scheme == "flip" else None

    def _forces(self, ctx: StepContext) -> None:
        """docs/method.md stage 4 (effect `gravity`): v += g dt on fluid-adjacent faces."""
        for axis, g in enumerate(self.case.physics.gravity):
            self._faces[axis][self._fluid_faces[axis]] += g * ctx.dt

    def _viscosity(self, ctx: StepContext) -> None:
        """docs/method.md stage 5, optional `viscosity`: grid diffusion after forces, before projection."""
        physics = self.case.physics
        ctx.stats["viscosity_iterations"] = viscosity.apply_viscosity(
            self.grid, self._faces, self._fluid_faces, physics.viscosity, ctx.dt, self.case.viscosity_solver)

    def _pressure_projection(self, ctx: StepContext) -> None:
        """docs/method.md stage 5 (thesis eqs. 21-24): MIC(0)-PCG pressure solve, gradient subtraction."""
        self._pressure, result = pressure.project(
            self._poisson, self._faces, self._cell_type, self._fluid_faces, ctx.dt,
            self.case.physics.density, self.case.pressure,
            previous_pressure=self._pressure.astype(np.float32) if self.case.pressure.warm_start else None)
        ctx.stats.update(pressure_iterations=result.iterations, pressure_residual=result.residual)

    def _extrapolate(self, ctx: StepContext) -> None:
        """docs/method.md stage 6: two layers into air; solid faces zeroed (also without `pressure`)."""
        extrapolation.extrapolate(self.grid, self._faces, self._old_faces, self._weight_sums, self._fluid_faces)
        walls.write_obstacle_ghosts(self.grid, self._faces)  # no-slip obstacles only
        walls.write_obstacle_ghosts(self.grid, self._old_faces)

    def _g2p(self, ctx: StepContext) -> None:
        """docs/method.md stage 7: PIC, FLIP (thesis eq. 29) or APIC (Jiang et al. 2015)."""
        scheme = self.case.transfer
        factors = walls.tangential_factors(self.grid, self._x)  # None unless no-slip domain walls
        new_v, ctx.grid_velocity = transfer.grid_to_particles(
            self._sampler().faces(), self._faces, self._old_faces, self._v, scheme.scheme, scheme.flip_ratio,
            factors)
        if self._c is not None:
            self._c = transfer.apic_affine(self._sampler().faces(), self._faces)
            if factors is not None:
                free_slip = transfer.interpolate(self._sampler().faces(), self._faces)
                self._c = walls.ramped_affine(self._c, free_slip, factors, self.grid, self._x)
        self._v = new_v

    def _advect(self, ctx: StepContext) -> None:
        """docs/method.md stage 8: euler (the thesis) or rk2, then back inside, out of solids."""
        advection.advect(self.grid, self._x, self._v, self._faces, ctx.dt, self.case.advection, ctx.grid_velocity)
        self._sampler_now = ctx.grid_velocity = None  # the particles moved

    # ------------------------------------------------------------------ stepping
    def _empty_stats(self, size: StepSize) -> StepStats:
        """The StepStats record of flipbench.vocabulary, zeros for stages that do not run."""
        return empty_step_stats(step=self._steps + 1, time=size.landing_time, dt=size.dt,
                                max_speed=size.max_speed, cfl_dt=size.cfl_dt)

    def _step(self, stop: float | None = None) -> StepStats:
        size = choose_step(self._v, self.grid.h, self._time, self.case.time, stop)
        ctx = StepContext(size=size, stats=self._empty_stats(size))
        start = _clock.perf_counter_ns()
        if not self._estimate_current:  # run_stage re-ran advect since
            self._density_estimate(ctx)
        self._projected_cell_type = self._cell_type  # stage 1 replaces the array, never writes into it
        for name, stage in self._stages:
            begin = _clock.perf_counter_ns()
            stage(ctx)
            ctx.stats["stage_ns"][name] = _clock.perf_counter_ns() - begin
        ctx.stats["total_ns"] = _clock.perf_counter_ns() - start
        if not (np.isfinite(self._v).all() and np.isfinite(self._x).all()):
            raise UnstableStepError(f"a particle position or velocity is not finite after the step from "
                                    f"t = {self._time:.6g} s: the simulation is unstable")
        self._time, self._steps = size.landing_time, self._steps + 1
        self._context = ctx
        return ctx.stats

    def step(self) -> StepStats:
        """Advance one CFL step (never past the next output time)."""
        return self._step()

    def advance_to(self, t: float) -> list[StepStats]:
        """Step until `time == t` (the last step is shortened to land on t)."""
        records = []
        while self._time < t:
            records.append(self._step(stop=t))
        return records

    def run_stage(self, name: str) -> int:
        """Re-run one stage on the current state (after a step); its wall time in ns."""
        stages = dict(self._stages)
        if self._context is None or name not in stages:
            raise ValueError(f"stage {name!r} cannot run now (enabled: {', '.join(stages)}; step first)")
        begin = _clock.perf_counter_ns()
        stages[name](self._context)
        elapsed = _clock.perf_counter_ns() - begin
        if name == "advect":  # new positions: the next step starts with a fresh stage 1
            self._estimate_current = False
        elif name == "density_estimate":
            self._estimate_current = True
        return elapsed

    # ------------------------------------------------------------------ views
    time = property(lambda self: self._time)
    steps = property(lambda self: self._steps)
    positions = property(lambda self: _read_only(self._x.T))
    velocities = property(lambda self: _read_only(self._v.T))
    particle_ids = property(lambda self: _read_only(self._ids))
    density = property(lambda self: _read_only(self._estimate.ratio))
    cell_type = property(lambda self: _read_only(self._projected_cell_type))  # what stages 3-7 used
    u = property(lambda self: _read_only(self._faces[0]))
    v = property(lambda self: _read_only(self._faces[1]))
    w = property(lambda self: _read_only(self._faces[2]))

    @property
    def pressure(self) -> np.ndarray:
        """p [Pa] from the last projection (zeros without the `pressure` effect)."""
        return _read_only(self._pressure if self._pressure is not None else np.zeros(self.grid.cells))
