"""A SPlisHSPlasH scene (JSON dict) from a validated flipbench case.

Pure functions, no SPlisHSPlasH import: `unsupported(case)` lists the settings
the peer cannot honour (refused up front, one line each), `scene(case, folder)`
writes what it can (docs/peers.md says why each choice is made).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..output import write_text
from ..schema import Case

#: Fraction of the particle spacing a particle may travel in one step, over the
#: free-fall speed sqrt(2 g H) of the tallest fluid box: above ~0.4 DFSPH's dam
#: break blew up here (docs/peers.md).
FALL_STEP_FRACTION = 0.4
#: A case at most this many cells deep, filled over its whole depth, runs in 2D.
QUASI_2D_MAX_CELLS = 4
#: DFSPH solver settings of SPlisHSPlasH's own 2D dam-break scene, with half its density
#: error bound (`maxError` is in percent of the rest density: 0.05 %).
DFSPH = {"minIterations": 2, "maxIterations": 100, "maxError": 0.05,
         "maxIterationsV": 100, "maxErrorV": 0.1, "enableDivergenceSolver": True}
#: SPlisHSPlasH enum values (its scene file format): DFSPH, Bender et al. 2019
#: volume-map boundaries, the standard CFL rule, no viscosity / standard viscosity.
SIMULATION_DFSPH = 4
BOUNDARY_BENDER2019 = 2
CFL_STANDARD = 1
VISCOSITY_NONE, VISCOSITY_STANDARD = 0, 1
#: Largest volume-map resolution per axis (its construction time grows with the cube).
MAP_MAX_RESOLUTION = 512
#: Particle radii per volume-map cell.
MAP_CELL_RADII = 5.0

_BOX_OBJ = """\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f 1 4 3
f 1 3 2
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 8 7
f 4 7 3
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


@dataclass(frozen=True)
class Layout:
    """How the case maps onto SPlisHSPlasH: 2D or 3D, particle radius, depth."""

    two_d: bool
    radius: float  # SPlisHSPlasH particleRadius [m]; spacing is 2 r
    depth: float  # domain extent along z [m] (the 2D particles stand for this depth)

    @property
    def particle_volume(self) -> float:
        spacing = 2.0 * self.radius
        return spacing * spacing * (self.depth if self.two_d else spacing)


def is_quasi_2d(case: Case) -> bool:
    """Thin in z, every fluid box spans the full depth, and no force along z."""
    depth = case.domain.size[2]
    full_depth = all(s.box.min[2] <= 0.0 and s.box.max[2] >= depth for s in case.fluid)
    return case.cells[2] <= QUASI_2D_MAX_CELLS and full_depth and case.physics.gravity[2] == 0.0


def layout(case: Case) -> Layout:
    """Particle radius so that one SPH particle carries the volume of one flipbench particle.

    flipbench seeds `particles_per_cell` particles per cube of side h, i.e. a
    volume h^3/N each. In 3D the SPH spacing is that cube's side; in 2D a
    particle stands for the whole depth D, so spacing^2 D = h^3/N.
    """
    h, n = case.cell_size, case.particles_per_cell
    volume = h**3 / n
    depth = case.domain.size[2]
    if is_quasi_2d(case):
        return Layout(True, 0.5 * math.sqrt(volume / depth), depth)
    return Layout(False, 0.5 * volume ** (1.0 / 3.0), depth)


def unsupported(case: Case) -> list[tuple[str, str]]:
    """(key, reason) for every case setting the peer cannot honour."""
    found: list[tuple[str, str]] = []
    if "density_correction" in case.effects:
        found.append(("effects", "density_correction is a grid stage; SPH has no counterpart"))
    if "pressure" not in case.effects:
        found.append(("effects", "DFSPH always solves for pressure; list the pressure effect"))
    if case.transfer.scheme != "flip" or case.transfer.flip_ratio != 0.95:
        found.append(("transfer", "particle/grid transfers do not exist in SPH"))
    if case.initial_velocity.field != "none":
        found.append(("initial_velocity.field", "only uniform velocities per fluid box are supported"))
    if any(s.density_ratio != 1.0 for s in case.fluid):
        found.append(("fluid.density_ratio", "SPH particles are seeded at rest density only"))
    if case.advection != "rk2":
        found.append(("advection", "SPH integrates its particles itself"))
    if not is_quasi_2d(case) and case.cells[2] <= QUASI_2D_MAX_CELLS:
        found.append(("domain.cells", ("a thin 3D slab that cannot run as 2D blows up in DFSPH "
                                       "(fluid must span the full depth with no z gravity)")))
    return found


def time_step_cap(case: Case, lay: Layout) -> float:
    """min(dt_max, 0.4 d / sqrt(2 g H)) with H the highest fluid box top."""
    g = math.sqrt(sum(c * c for c in case.physics.gravity)) if "gravity" in case.effects else 0.0
    top = max((s.box.max[1] for s in case.fluid), default=0.0)
    fall_speed = math.sqrt(2.0 * g * top) if g > 0 and top > 0 else 0.0
    cap = case.time.dt_max
    if fall_speed > 0:
        cap = min(cap, FALL_STEP_FRACTION * 2.0 * lay.radius / fall_speed)
    return cap


def _box(lo: list[float], hi: list[float], lay: Layout) -> tuple[list[float], list[float]]:
    """A box in SPlisHSPlasH coordinates (2D: z collapsed to a unit slab around 0)."""
    if lay.two_d:
        return [lo[0], lo[1], -0.5], [hi[0], hi[1], 0.5]
    return list(lo), list(hi)


def _rigid(obj: Path, lo: list[float], hi: list[float], wall: bool, lay: Layout) -> dict[str, Any]:
    lo, hi = _box(lo, hi, lay)
    scale = [b - a for a, b in zip(lo, hi)]
    # About MAP_CELL_RADII particle radii per map cell, as SPlisHSPlasH's own scenes: a map
    # cell of one flipbench cell (8 r here) left a still tank expanding by 4 % and splashing.
    resolution = [min(MAP_MAX_RESOLUTION, max(4, math.ceil(s / (MAP_CELL_RADII * lay.radius))))
                  for s in scale]
    if lay.two_d:
        resolution[2] = 8  # one layer lets particles through the walls (seen here); 8 do not
    return {"geometryFile": str(obj), "translation": lo, "scale": scale, "isDynamic": False,
            "isWall": wall, "mapInvert": wall, "mapThickness": 0.0, "mapResolution": resolution}


def write_box_mesh(path: Path) -> None:
    """The unit cube every wall and obstacle is scaled from (OBJ, outward normals)."""
    write_text(path, _BOX_OBJ)  # temp + rename: concurrent runs share the cache folder


def scene(case: Case, obj: Path) -> dict[str, Any]:
    """The scene dict for `case`; `obj` is where write_box_mesh put the cube."""
    lay = layout(case)
    gravity = list(case.physics.gravity) if "gravity" in case.effects else [0.0, 0.0, 0.0]
    viscous = "viscosity" in case.effects and case.physics.viscosity > 0
    material: dict[str, Any] = {"id": "Fluid", "density0": case.physics.density,
                                "viscosityMethod": VISCOSITY_STANDARD if viscous else VISCOSITY_NONE}
    if viscous:
        material["Standard viscosity"] = {"viscosity": case.physics.viscosity}
    size = list(case.domain.size)
    bodies = [_rigid(obj, [0.0, 0.0, 0.0], size, True, lay)]
    bodies += [_rigid(obj, list(b.min), list(b.max), False, lay) for b in case.obstacles]
    blocks = []
    for shape in case.fluid:
        lo, hi = _box(list(shape.box.min), list(shape.box.max), lay)
        blocks.append({"id": "Fluid", "denseMode": 0, "start": lo, "end": hi,
                       "initialVelocity": list(shape.velocity)})
    return {
        "Configuration": {
            "sim2D": lay.two_d, "particleRadius": lay.radius, "simulationMethod": SIMULATION_DFSPH,
            "gravitation": gravity, "cflMethod": CFL_STANDARD, "cflFactor": min(case.time.cfl, 1.0),
            "cflMaxTimeStepSize": time_step_cap(case, lay), "timeStepSize": 1e-4,
            "boundaryHandlingMethod": BOUNDARY_BENDER2019,
            # The worker stops it; never let the peer stop first.
            "stopAt": case.time.end + 1.0, "enablePartioExport": False, "enableVTKExport": False,
            "DFSPH": DFSPH,
        },
        "Materials": [material],
        "RigidBodies": bodies,
        "FluidBlocks": blocks,
    }
