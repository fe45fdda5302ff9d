"""Why max rho/rho0 stays above the map's limit: where the max sits, and the estimate's own noise.

Two cheap measurements per threshold-map scene, both from this report's run:

- `where_max`: one extra `always` run (the map's scene, 1 thread) that, at
  every output after the settle time, finds the fluid cell holding max
  rho/rho0 and classes it as next to a wall (within one cell of a domain
  face), at the free surface (a face neighbour that is not fluid) or interior,
  and counts the fluid cells above the limit.
  Where the map coarsens the scene (`domain.refine`), the same run at the
  case's own resolution too.
- `rest_noise`: the scene's particles per cell seeded at rest (the case's
  jittered lattice) in the lower 40 % of its domain, not stepped: what the
  density estimate reads where nothing is compressed.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from .. import metrics
from ..cases import LoadedCase, load_case
from ..seeding import seed_particles
from ..simulation import Simulation
from ..solver_api import make_solver

#: Share of the domain's height (along gravity) the resting fill takes.
REST_FILL = 0.4


@dataclass
class MaxDiagnosis:
    samples: int  # outputs after the settle time
    where: Counter  # "wall" / "surface" / "interior" -> how many of them
    max_after: float  # max rho/rho0 over those outputs
    share_above_max: float  # largest share of fluid cells above the limit at one output
    rest_max: float  # the resting fill's max rho/rho0 ...
    rest_p99: float
    rest_cells: int  # ... over this many fluid cells
    full_max: float | None = None  # max rho/rho0 after settle at the case's own resolution (no refine)
    full_share: float | None = None


def _cell_class(fluid: np.ndarray, cell: tuple[int, ...]) -> str:
    shape = fluid.shape
    if any(n > 2 and (c <= 1 or c >= n - 2) for c, n in zip(cell, shape)):
        return "wall"
    for axis in range(3):
        for step in (-1, 1):
            near = list(cell)
            near[axis] += step
            if 0 <= near[axis] < shape[axis] and not fluid[tuple(near)]:
                return "surface"
    return "interior"


class _MaxSink:
    """Simulation sink: at each output after `settle`, classes the cell holding max rho/rho0."""

    def __init__(self, case, settle: float, limit: float):
        self.case, self.settle, self.limit = case, settle, limit
        self.where: Counter = Counter()
        self.top, self.share = 0.0, 0.0

    def on_output(self, simulation: Simulation, steps) -> None:
        if simulation.time < self.settle - 1e-9:
            return
        x = np.asarray(simulation.solver.positions, dtype=np.float64)
        ratio = metrics.density_ratio(x, self.case)
        fluid = metrics.fluid_mask(x, self.case)
        masked = np.where(fluid, ratio, -np.inf)
        cell = np.unravel_index(int(np.argmax(masked)), masked.shape)
        self.where[_cell_class(fluid, cell)] += 1
        self.top = max(self.top, float(masked[cell]))
        self.share = max(self.share, float((ratio[fluid] > self.limit).sum()) / max(int(fluid.sum()), 1))


def where_max(loaded: LoadedCase, settle: float, limit: float, solver: str = "cpp") -> _MaxSink:
    """One run of `loaded` sampled as the map samples it (every output time), on 1 thread."""
    case = loaded.case
    sink = _MaxSink(case, settle, limit)
    Simulation(make_solver(solver, case, seed_particles(case), threads=1), case, [sink]).run()
    return sink


def rest_noise(case_path, overrides: list[str]) -> tuple[float, float, int]:
    """(max, p99, cells) of rho/rho0 over a resting fill of the scene at its particles per cell."""
    case = load_case(case_path, overrides).case
    g = np.asarray(case.physics.gravity, dtype=float)
    down = int(np.argmax(np.abs(g))) if np.any(g) else 1
    size = np.asarray(case.domain.size, dtype=float)
    lo, hi = np.zeros(3), size.copy()
    if g[down] > 0:
        lo[down] = size[down] * (1 - REST_FILL)
    else:
        hi[down] = size[down] * REST_FILL
    low = ", ".join(f"{v:.9g}" for v in lo)
    high = ", ".join(f"{v:.9g}" for v in hi)
    fill = f"fluid=[{{box: {{min: [{low}], max: [{high}]}}}}]"
    rest = load_case(case_path, overrides + [fill, "obstacles=[]"]).case
    x = seed_particles(rest).positions
    ratio = metrics.density_ratio(x, rest)
    fluid = metrics.fluid_mask(x, rest)
    values = ratio[fluid]
    return float(values.max()), float(np.percentile(values, 99)), int(fluid.sum())


def diagnose(case_path, overrides: list[str], settle: float, limit: float, solver: str = "cpp",
             full_resolution: bool = False) -> MaxDiagnosis:
    always = load_case(case_path, overrides + ["density_correction.mode=always"])
    sink = where_max(always, settle, limit, solver)
    rest_max, rest_p99, rest_cells = rest_noise(case_path, overrides)
    found = MaxDiagnosis(sum(sink.where.values()), sink.where, sink.top, sink.share, rest_max, rest_p99, rest_cells)
    unrefined = [o for o in overrides if not o.replace(" ", "").startswith("domain.refine=")]
    if full_resolution and unrefined != overrides:  # the map coarsens the scene: is the case's own grid different?
        full = where_max(load_case(case_path, unrefined + ["density_correction.mode=always"]), settle, limit, solver)
        found.full_max, found.full_share = full.top, full.share
    return found
