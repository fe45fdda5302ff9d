"""Every metric of docs/run-folder.md, defined once and computed from a solver's views.

The harness measures both solvers the same way: density, fluid cells, volume
and the dam-break measurements come from the particle *positions* (splatted
with the docs/method.md cell-centre weights, or binned directly for
front_x_particles), never from a solver's own
density field; the divergence comes from the solver's face velocities on the
cells the solver projected (its `cell_type` view).

Entry point: `measure(case, views, ...)` returns a `Measurement` (one
metrics.csv row plus the density histogram counts). The small functions it
uses are public so that validation and reports can reuse a single definition.
Units are SI; density is the dimensionless ratio rho/rho0.

Modules: `grid` (particle-to-grid estimates: masks, counts, rho/rho0, liquid
fraction, the filled cells), `quantities` (the scalar metrics of a state:
particles, energies, volume = mass / mean density, divergence, density
statistics), `dam_break` (depth profile, surge front, column height, gauges)
and `measurement` (`measure` and the VTK fields). Import any of their names
from `flipbench.metrics`.
"""

from .dam_break import (
    column_height,
    dam_metrics,
    depth_profile,
    front_x,
    front_x_particles,
    gauge_column,
    particle_depth_profile,
    surge_front,
    water_level,
)
from .grid import (
    CELL_AIR,
    CELL_FLUID,
    CELL_SOLID,
    density_ratio,
    filled_mask,
    fluid_mask,
    ghost_density,
    ghost_weight,
    liquid_fraction,
    particle_cells,
    particle_counts,
    solid_mask,
)
from .measurement import Measurement, Views, grid_fields, measure, particle_fields
from .quantities import (
    HISTOGRAM_EDGES,
    OVERDENSE_RATIO,
    STILL_SPEED,
    density_histogram,
    density_stats,
    divergence,
    divergence_stats,
    floor_speed,
    kinetic_energy,
    max_speed,
    mean_density,
    particles_outside,
    potential_energy,
    volume,
)

__all__ = [
    "CELL_AIR", "CELL_FLUID", "CELL_SOLID", "HISTOGRAM_EDGES", "OVERDENSE_RATIO", "STILL_SPEED",
    "Measurement", "Views",
    "column_height", "dam_metrics", "density_histogram", "density_ratio", "density_stats", "depth_profile",
    "divergence", "divergence_stats", "filled_mask", "floor_speed", "fluid_mask", "front_x", "front_x_particles",
    "gauge_column", "ghost_density", "ghost_weight", "grid_fields", "kinetic_energy", "liquid_fraction",
    "max_speed", "mean_density", "measure", "particle_cells", "particle_counts", "particle_depth_profile", "particle_fields",
    "particles_outside", "potential_energy", "solid_mask", "surge_front", "volume", "water_level",
]
