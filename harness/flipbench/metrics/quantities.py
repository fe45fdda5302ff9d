"""The scalar metrics of one state: particles, energies, volume, divergence, density statistics.

Units are SI; density is the dimensionless ratio rho/rho0.
"""

from __future__ import annotations

import math

import numpy as np

from ..schema import Case

#: rho/rho0 above which a cell counts as over-dense in `frac_rho_over_1p1`.
OVERDENSE_RATIO = 1.1
#: Fixed histogram bin edges of rho/rho0 over fluid cells: 0.05 wide up to 2, then coarser.
#: (k / 20 rather than linspace, so that an edge is the double nearest to its decimal value.)
HISTOGRAM_EDGES = np.concatenate([np.arange(41) / 20, [2.5, 3, 4, 6, 8, 12, 16, np.inf]])
#: Speed used to normalise the divergence when nothing moves [m/s].
STILL_SPEED = 1.0


# --------------------------------------------------------------------------- particles


def particles_outside(positions: np.ndarray, case: Case) -> int:
    """Particles outside the closed domain box, strictly inside an obstacle, or not finite."""
    x = np.asarray(positions, dtype=np.float64)
    size = np.asarray(case.domain.size)
    bad = ~np.all(np.isfinite(x), axis=1)
    bad |= np.any((x < 0.0) | (x > size), axis=1)
    for box in case.obstacles:
        bad |= np.all((x > np.asarray(box.min)) & (x < np.asarray(box.max)), axis=1)
    return int(bad.sum())


def max_speed(velocities: np.ndarray) -> float:
    v = np.asarray(velocities, dtype=np.float64)
    return float(np.sqrt((v * v).sum(axis=1)).max()) if len(v) else 0.0


def kinetic_energy(velocities: np.ndarray, case: Case) -> float:
    """sum 1/2 m |v|^2 [J]."""
    v = np.asarray(velocities, dtype=np.float64)
    return 0.5 * case.particle_mass * float((v * v).sum())


def potential_energy(positions: np.ndarray, case: Case) -> float:
    """sum -m g.x [J]: zero at the origin plane normal to gravity (y = 0 for g along -y)."""
    x = np.asarray(positions, dtype=np.float64)
    g = np.asarray(case.physics.gravity, dtype=np.float64)
    return -case.particle_mass * float((x @ g).sum()) if len(x) else 0.0


# --------------------------------------------------------------------------- grid metrics


def rest_volume(particles: int, case: Case) -> float:
    """N h^3 / particles_per_cell [m^3]: the volume the particles' mass fills at rest density."""
    return particles * case.cell_size**3 / case.particles_per_cell


def mean_density(ratio: np.ndarray, filled: np.ndarray) -> float:
    """rho_bar: the mean rho/rho0 (density_ratio, ghost density included) over the filled cells
    (grid.filled_mask); NaN when no cell is filled (a spray, a film one cell thick)."""
    values = ratio[filled]
    return float(values.mean()) if values.size else float("nan")


def volume(particles: int, rho_mean: float, case: Case) -> float:
    """V = mass / mean density = (N / N_max) h^3 / rho_bar [m^3] (docs/run-folder.md).

    The splat's noise has zero mean, so a resting jittered liquid reads its
    rest volume within the noise of a mean, and a liquid compressed by c reads
    1/c of it. With no filled cell (rho_bar NaN) the grid resolves no density,
    and the liquid counts at rest density: V = N h^3 / N_max, its rest volume.
    """
    rest = rest_volume(particles, case)
    return rest / rho_mean if math.isfinite(rho_mean) else rest


def volume_error(vol: float, particles: int, case: Case) -> float:
    """V / V_rest - 1: the measured volume against the rest volume of the same mass (NaN without particles).

    Unlike the drift V(t)/V(0) - 1 it does not inherit the state at t = 0: a liquid seeded
    packed (dense_blob) starts far below its rest volume and reads ~0 only once it has relaxed.
    """
    rest = rest_volume(particles, case)
    return vol / rest - 1.0 if rest > 0 else float("nan")


def divergence(u: np.ndarray, v: np.ndarray, w: np.ndarray, h: float) -> np.ndarray:
    """(nx, ny, nz) cell divergence of MAC face velocities [1/s] (thesis eq. 21)."""
    u, v, w = (np.asarray(a, dtype=np.float64) for a in (u, v, w))
    return (np.diff(u, axis=0) + np.diff(v, axis=1) + np.diff(w, axis=2)) / h


def floor_speed(case: Case) -> float:
    """sqrt(|g| h), the speed a still liquid gains falling one cell [m/s]: the smallest U the
    divergence is normalised by, so that a nearly still box is not divided by its noise."""
    return math.sqrt(math.hypot(*case.physics.gravity) * case.cell_size)


def divergence_stats(div: np.ndarray, fluid: np.ndarray, h: float, speed: float,
                     floor: float = 0.0) -> dict[str, float]:
    """RMS and max |div| over fluid cells, in 1/s and in units of U/h.

    U = max(speed, floor) (floor: `floor_speed`), or 1 m/s when both are 0.
    """
    values = div[fluid]
    if values.size == 0:
        l2 = linf = 0.0
    else:
        l2 = float(np.sqrt(np.mean(values * values)))
        linf = float(np.abs(values).max())
    scale_speed = max(speed, floor)
    scale = h / (scale_speed if scale_speed > 0 else STILL_SPEED)
    return {"div_l2": l2, "div_linf": linf, "div_l2_norm": l2 * scale, "div_linf_norm": linf * scale}


def density_histogram(ratio: np.ndarray, fluid: np.ndarray) -> np.ndarray:
    """Counts of fluid-cell rho/rho0 per HISTOGRAM_EDGES bin ([lo, hi), the last one closed)."""
    counts, _ = np.histogram(ratio[fluid], bins=HISTOGRAM_EDGES)
    return counts


def density_stats(ratio: np.ndarray, fluid: np.ndarray) -> dict[str, float]:
    """p01, p50, p95, p99 (linear interpolation), max and fraction above 1.1 of fluid-cell rho/rho0.

    p01 is the under-dense tail (torn-open or thinned regions), p99 the over-dense one.
    """
    values = ratio[fluid]
    if values.size == 0:
        nan = float("nan")
        return {"rho_p01": nan, "rho_p50": nan, "rho_p95": nan, "rho_p99": nan, "rho_max": nan,
                "frac_rho_over_1p1": 0.0}
    p01, p50, p95, p99 = np.percentile(values, [1, 50, 95, 99])
    return {
        "rho_p01": float(p01),
        "rho_p50": float(p50),
        "rho_p95": float(p95),
        "rho_p99": float(p99),
        "rho_max": float(values.max()),
        "frac_rho_over_1p1": float(np.mean(values > OVERDENSE_RATIO)),
    }

