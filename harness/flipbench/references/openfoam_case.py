"""The interFoam case written from a flipbench case: the 2D cell grid and every OpenFOAM dictionary.

The interFoam case is the laminar damBreak tutorial's numerics (fvSchemes,
fvSolution, PIMPLE settings, water/air properties, wall conditions, an open
`atmosphere` top) on the case's own geometry: the domain's x-y extent on a
uniform grid of cubes one cell thick (empty front and back: 2D), the fluid
boxes set by setFields, obstacles cut out of the mesh, gravity from the case.
Obstacle cells are those whose centre lies in the box, as in the harness
(metrics.solid_mask), so the OpenFOAM grid is the harness grid at another h.
Departures from the tutorial: uniform mesh (the tutorial's is graded around
its obstacle), writes every 0.01 s, no sampling include.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..schema import Case

WRITE_INTERVAL = 0.01  # [s]
#: The tutorial's fluids (transportProperties); the water density comes from the case.
WATER_NU, AIR_NU, AIR_RHO, SIGMA = 1e-6, 1.48e-5, 1.0, 0.07
WALL_CONDITIONS = ("noSlip", "slip")
#: The case's `boundary.walls` as the OpenFOAM patch type of the wall patch.
FOAM_WALLS = {"no_slip": "noSlip", "free_slip": "slip"}


class OpenFoamFailed(Exception):
    """A tool exited non-zero, or the case cannot be expressed as a 2D interFoam case."""


@dataclass(frozen=True)
class FoamGrid:
    """The uniform 2D cell grid: nx x ny cubes of size h; solid[i, j] cells are not in the mesh."""

    nx: int
    ny: int
    h: float
    solid: np.ndarray  # (nx, ny) bool

    @property
    def cells(self) -> int:
        return int(self.nx * self.ny - self.solid.sum())


# --------------------------------------------------------------------------- geometry


def foam_grid(case: Case, cells_x: int) -> FoamGrid:
    """The grid for `case` with `cells_x` cells along x (cubes, so ny follows from the height)."""
    lx, ly, lz = case.domain.size
    g = np.asarray(case.physics.gravity, float)
    if g[2] != 0:
        raise OpenFoamFailed("a 2D interFoam case needs gravity in the x-y plane")
    h = lx / cells_x
    ny = round(ly / h)
    if abs(ny * h - ly) > 1e-6 * ly:
        raise OpenFoamFailed(f"{cells_x} cells along x give h = {h:.6g} m, which does not divide "
                             f"the height {ly} m (pick a multiple of {lx / ly:g})")
    solid = np.zeros((cells_x, ny), dtype=bool)
    centres_x, centres_y = (np.arange(cells_x) + 0.5) * h, (np.arange(ny) + 0.5) * h
    for box in case.obstacles:
        if box.min[2] > 1e-9 * lz or box.max[2] < lz * (1 - 1e-9):
            raise OpenFoamFailed("an obstacle does not span the slab in z: not a 2D case")
        inside_x = (centres_x >= box.min[0]) & (centres_x < box.max[0])
        inside_y = (centres_y >= box.min[1]) & (centres_y < box.max[1])
        solid |= inside_x[:, None] & inside_y[None, :]
    return FoamGrid(cells_x, ny, h, solid)


def _breaks(solid: np.ndarray, axis: int, n: int) -> list[int]:
    """Grid lines where the solid pattern changes along `axis`, plus both ends."""
    profile = solid if axis == 0 else solid.T
    change = np.flatnonzero(np.any(profile[1:] != profile[:-1], axis=1)) + 1
    return sorted({0, n, *change.tolist()})


def blocks(grid: FoamGrid) -> tuple[list[int], list[int], list[tuple[int, int]]]:
    """x and y grid lines and the (a, b) indices of the blocks between them that are not solid."""
    xs, ys = _breaks(grid.solid, 0, grid.nx), _breaks(grid.solid, 1, grid.ny)
    kept = [(a, b) for a in range(len(xs) - 1) for b in range(len(ys) - 1)
            if not grid.solid[xs[a], ys[b]]]
    return xs, ys, kept


# --------------------------------------------------------------------------- dictionaries

HEADER = """FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    location    "{location}";
    object      {name};
}}
// written by flipbench from the case file; numerics as interFoam/laminar/damBreak

"""


def _dictionary(cls: str, location: str, name: str, body: str) -> str:
    return HEADER.format(cls=cls, location=location, name=name) + body.strip() + "\n"


def _vertex(xs: list[int], ys: list[int]):
    return lambda a, b, c: (c * len(ys) + b) * len(xs) + a


def block_mesh_dict(grid: FoamGrid) -> str:
    """Vertices in cell units (scale h); one hex per non-solid block; walls, atmosphere, empty."""
    xs, ys, kept = blocks(grid)
    v = _vertex(xs, ys)
    vertices = [f"    ({x} {y} {z})" for z in (0, 1) for y in ys for x in xs]
    hexes, walls, top = [], [], []
    solid_block = {(a, b) for a in range(len(xs) - 1) for b in range(len(ys) - 1)} - set(kept)
    for a, b in kept:
        corners = [v(a, b, 0), v(a + 1, b, 0), v(a + 1, b + 1, 0), v(a, b + 1, 0)]
        corners += [c + len(xs) * len(ys) for c in corners]
        hexes.append(f"    hex ({' '.join(map(str, corners))}) ({xs[a + 1] - xs[a]} {ys[b + 1] - ys[b]} 1) "
                     "simpleGrading (1 1 1)")
        sides = {  # neighbour block -> face (vertex list)
            (a - 1, b): (v(a, b, 0), v(a, b, 1), v(a, b + 1, 1), v(a, b + 1, 0)),
            (a + 1, b): (v(a + 1, b, 0), v(a + 1, b + 1, 0), v(a + 1, b + 1, 1), v(a + 1, b, 1)),
            (a, b - 1): (v(a, b, 0), v(a + 1, b, 0), v(a + 1, b, 1), v(a, b, 1)),
            (a, b + 1): (v(a, b + 1, 0), v(a, b + 1, 1), v(a + 1, b + 1, 1), v(a + 1, b + 1, 0)),
        }
        for (na, nb), face in sides.items():
            text = f"            ({' '.join(map(str, face))})"
            if nb == len(ys) - 1:
                top.append(text)  # the open top, as the tutorial's atmosphere patch
            elif na < 0 or na == len(xs) - 1 or nb < 0 or (na, nb) in solid_block:
                walls.append(text)
    body = f"""
scale {grid.h!r};

vertices
(
{chr(10).join(vertices)}
);

blocks
(
{chr(10).join(hexes)}
);

edges ();

defaultPatch {{ name frontAndBack; type empty; }}

boundary
(
    walls
    {{
        type wall;
        faces
        (
{chr(10).join(walls)}
        );
    }}
    atmosphere
    {{
        type patch;
        faces
        (
{chr(10).join(top)}
        );
    }}
);

mergePatchPairs ();
"""
    return _dictionary("dictionary", "system", "blockMeshDict", body)


def set_fields_dict(case: Case) -> str:
    """alpha.water = 1 and the shape's velocity in every fluid box (cells selected by centre)."""
    regions = []
    for shape in case.fluid:
        lo, hi = shape.box.min, shape.box.max
        ux, uy, _ = shape.velocity
        regions.append(f"""    boxToCell
    {{
        box ({lo[0]!r} {lo[1]!r} -1) ({hi[0]!r} {hi[1]!r} 1);
        fieldValues
        (
            volScalarFieldValue alpha.water 1
            volVectorFieldValue U ({ux!r} {uy!r} 0)
        );
    }}""")
    body = f"""
defaultFieldValues
(
    volScalarFieldValue alpha.water 0
    volVectorFieldValue U (0 0 0)
);

regions
(
{chr(10).join(regions)}
);
"""
    return _dictionary("dictionary", "system", "setFieldsDict", body)


def control_dict(case: Case) -> str:
    body = f"""
application     interFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {case.time.end!r};
deltaT          0.001;
writeControl    adjustable;
writeInterval   {WRITE_INTERVAL!r};
purgeWrite      0;
writeFormat     ascii;
writePrecision  6;
writeCompression off;
timeFormat      general;
timePrecision   6;
runTimeModifiable no;
adjustTimeStep  yes;
maxCo           1;
maxAlphaCo      1;
maxDeltaT       1;
"""
    return _dictionary("dictionary", "system", "controlDict", body)


FV_SCHEMES = """
ddtSchemes { default Euler; }
gradSchemes { default Gauss linear; }
divSchemes
{
    div(rhoPhi,U)  Gauss linearUpwind grad(U);
    div(phi,alpha)  Gauss vanLeer;
    div(phirb,alpha) Gauss linear;
    div(((rho*nuEff)*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes { default corrected; }
"""

FV_SOLUTION = """
solvers
{
    "alpha.water.*"
    {
        nAlphaCorr      2;
        nAlphaSubCycles 1;
        cAlpha          1;
        MULESCorr       yes;
        nLimiterIter    5;
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-8;
        relTol          0;
    }
    "pcorr.*" { solver PCG; preconditioner DIC; tolerance 1e-5; relTol 0; }
    p_rgh { solver PCG; preconditioner DIC; tolerance 1e-07; relTol 0.05; }
    p_rghFinal { $p_rgh; relTol 0; }
    U { solver smoothSolver; smoother symGaussSeidel; tolerance 1e-06; relTol 0; }
}
PIMPLE
{
    momentumPredictor   no;
    nOuterCorrectors    1;
    nCorrectors         3;
    nNonOrthogonalCorrectors 0;
}
relaxationFactors { equations { ".*" 1; } }
"""


def transport_properties(case: Case) -> str:
    nu = case.physics.viscosity if case.has("viscosity") else WATER_NU
    body = f"""
phases (water air);
water {{ transportModel Newtonian; nu {nu!r}; rho {case.physics.density!r}; }}
air {{ transportModel Newtonian; nu {AIR_NU!r}; rho {AIR_RHO!r}; }}
sigma {SIGMA!r};
"""
    return _dictionary("dictionary", "constant", "transportProperties", body)


def gravity_field(case: Case) -> str:
    gx, gy, gz = case.physics.gravity
    return _dictionary("uniformDimensionedVectorField", "constant", "g",
                       f"dimensions [0 1 -2 0 0 0 0];\nvalue ({gx!r} {gy!r} {gz!r});")


def initial_fields(walls: str) -> dict[str, str]:
    """0/U, 0/alpha.water, 0/p_rgh with the tutorial's boundary conditions (walls: noSlip|slip)."""
    def field(cls: str, name: str, dims: str, internal: str, wall: str, top: str) -> str:
        body = f"""
dimensions      {dims};
internalField   uniform {internal};
boundaryField
{{
    walls {{ {wall} }}
    atmosphere {{ {top} }}
    frontAndBack {{ type empty; }}
}}
"""
        return _dictionary(cls, "0", name, body)

    return {
        "U": field("volVectorField", "U", "[0 1 -1 0 0 0 0]", "(0 0 0)", f"type {walls};",
                   "type pressureInletOutletVelocity; value uniform (0 0 0);"),
        "alpha.water": field("volScalarField", "alpha.water", "[0 0 0 0 0 0 0]", "0",
                             "type zeroGradient;", "type inletOutlet; inletValue uniform 0; value uniform 0;"),
        "p_rgh": field("volScalarField", "p_rgh", "[1 -1 -2 0 0 0 0]", "0",
                       "type fixedFluxPressure; value uniform 0;", "type totalPressure; p0 uniform 0;"),
    }


def write_foam_case(folder: Path, case: Case, grid: FoamGrid, walls: str = "noSlip") -> None:
    """Every file interFoam needs, under `folder` (0/, constant/, system/)."""
    if walls not in WALL_CONDITIONS:
        raise OpenFoamFailed(f"walls must be one of {', '.join(WALL_CONDITIONS)}, not {walls!r}")
    files = {
        "system/blockMeshDict": block_mesh_dict(grid),
        "system/setFieldsDict": set_fields_dict(case),
        "system/controlDict": control_dict(case),
        "system/fvSchemes": _dictionary("dictionary", "system", "fvSchemes", FV_SCHEMES),
        "system/fvSolution": _dictionary("dictionary", "system", "fvSolution", FV_SOLUTION),
        "constant/transportProperties": transport_properties(case),
        "constant/turbulenceProperties": _dictionary("dictionary", "constant", "turbulenceProperties",
                                                     "simulationType laminar;"),
        "constant/g": gravity_field(case),
        **{f"0/{name}": text for name, text in initial_fields(walls).items()},
    }
    for relative, text in files.items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def case_walls(case: Case) -> str:
    """The wall patch type matching the case's boundary (one patch: one condition for all walls)."""
    boundary = case.boundary
    if (boundary.front_back or boundary.walls) == "no_slip":
        raise OpenFoamFailed("the interFoam case is 2D with empty front and back: set "
                             "boundary.front_back: free_slip to compare a no-slip case")
    kinds = {boundary.walls} | {obstacle.walls or boundary.walls for obstacle in case.obstacles}
    if len(kinds) > 1:
        raise OpenFoamFailed("the interFoam case has one wall patch: obstacles[].walls must equal boundary.walls")
    return FOAM_WALLS[boundary.walls]
