"""Dam-break references: Martin & Moyce (1952), Ritter (1892), Lobovsky et al. (2014).

Inputs are a metrics table (metrics.csv of a run, or the same columns from
OpenFOAM: time [s], front_x [m], column_height [m], level_<x> [m]) and the
case, whose `measurements.dam` gives a (column width) and n^2 a (height).
Units follow the data sets (reference/README.md):
Martin & Moyce  T = n t sqrt(g/a), Z = x_front/a, tau = t sqrt(g/a), H = h/(n^2 a);
Lobovsky        T = t sqrt(g/H), level h/H with H = n^2 a.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..metrics import gauge_column
from ..schema import Case
from . import data
from .errors import ErrorRow, errors_on_data_times, errors_on_run_times

#: Martin & Moyce's tables are for n^2 = 2; a column whose ratio is further off is not compared.
MARTIN_MOYCE_RATIO = 2.0
RATIO_TOLERANCE = 0.01
#: Gauge positions of the Lobovsky H = 0.3 m series as TNL-SPH places them [m], and their columns.
LOBOVSKY_GAUGES = {0.300: "h_H1_2", 0.865: "h_H2_3", 1.114: "h_H3_3", 1.3625: "h_H4_4"}
GAUGE_MATCH = 1e-3  # a case gauge within 1 mm of a Lobovsky gauge uses its series [m]


@dataclass(frozen=True)
class DamScales:
    a: float  # initial column width [m]
    height: float  # initial column height n^2 a [m]
    g: float  # |gravity| [m/s^2]
    tank_length: float  # x extent of the domain [m]

    @property
    def n(self) -> float:
        return math.sqrt(self.height / self.a)

    def front_T(self, t: np.ndarray) -> np.ndarray:
        return self.n * np.asarray(t, float) * math.sqrt(self.g / self.a)

    def tau(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(t, float) * math.sqrt(self.g / self.a)

    def lobovsky_T(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(t, float) * math.sqrt(self.g / self.height)


def column_scales(case: Case) -> DamScales | None:
    """The column's scales (None without measurements.dam or gravity)."""
    dam = case.measurements.dam
    g = float(np.linalg.norm(case.physics.gravity))
    if dam is None or g == 0:
        return None
    return DamScales(dam.width, dam.height, g, case.domain.size[0])


def dam_scales(case: Case) -> DamScales | None:
    """The column's scales, or None when the dry-bed references do not apply (no dam measured,
    no gravity, or obstacles in the way of the surge)."""
    return None if case.obstacles else column_scales(case)


def is_martin_moyce_column(case: Case) -> bool:
    scales = dam_scales(case)
    return scales is not None and abs(scales.height / scales.a - MARTIN_MOYCE_RATIO) <= RATIO_TOLERANCE * MARTIN_MOYCE_RATIO


def wall_arrival_time(metrics: pd.DataFrame, tank_length: float) -> float:
    """First output time [s] at which the floor is liquid up to the far wall (inf if never)."""
    front = metrics["front_x"].to_numpy(float)
    reached = np.flatnonzero(front >= tank_length * (1 - 1e-6))
    return float(metrics["time"].iloc[reached[0]]) if reached.size else math.inf


def _front_window(metrics: pd.DataFrame, scales: DamScales) -> tuple[np.ndarray, float]:
    """Run T and the exclusive window end: before the run's front reaches the far wall."""
    T = scales.front_T(metrics["time"])
    return T, float(scales.front_T(wall_arrival_time(metrics, scales.tank_length)))


def martin_moyce_front(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    """Z(T) against Martin & Moyce, over data points before the run's front reaches the far wall
    and inside the tank (a data Z beyond the far wall cannot be reached here)."""
    if not is_martin_moyce_column(case):
        return []
    scales = dam_scales(case)
    table = data.martin_moyce_front()
    T, t_end = _front_window(metrics, scales)
    inside = table["Z"].to_numpy(float) < scales.tank_length / scales.a
    return [errors_on_data_times(
        "martin_moyce_1952_front", "front Z(T)", "Z = x/a vs T = n t sqrt(g/a)",
        table["T"].to_numpy(float)[inside], table["Z"].to_numpy(float)[inside],
        T, metrics["front_x"].to_numpy(float) / scales.a, t_end=t_end)]


def martin_moyce_height(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    """H(tau) of the residual column at the back wall against Martin & Moyce."""
    if not is_martin_moyce_column(case):
        return []
    scales = dam_scales(case)
    table = data.martin_moyce_height()
    return [errors_on_data_times(
        "martin_moyce_1952_height", "residual height H(tau)", "H = h/(n^2 a) vs tau = t sqrt(g/a)",
        table["tau"], table["H"], scales.tau(metrics["time"]),
        metrics["column_height"].to_numpy(float) / scales.height)]


def ritter_front(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    """Z against Ritter's dry-bed front Z = 1 + 2T (an upper bound: the bias is expected < 0),
    at the run's output times after t = 0, before the run's front reaches the far wall and
    while Ritter's front is inside the tank (T < (L/a - 1)/2)."""
    scales = dam_scales(case)
    if scales is None:
        return []
    T, t_end = _front_window(metrics, scales)
    t_end = min(t_end, (scales.tank_length / scales.a - 1) / 2)
    later = T > 0
    return [errors_on_run_times(
        "ritter_front", "front Z(T) vs 1 + 2T", "Z = x/a vs T = n t sqrt(g/a)",
        T[later], metrics["front_x"].to_numpy(float)[later] / scales.a, 1 + 2 * T[later], t_end=t_end)]


def ritter_curve(T: np.ndarray) -> np.ndarray:
    return 1 + 2 * np.asarray(T, float)


def lobovsky_gauges(case: Case) -> list[tuple[float, str]]:
    """(case gauge x, data column) for every case gauge at a Lobovsky position."""
    matched = []
    for x in case.measurements.gauges:
        for x_data, column in LOBOVSKY_GAUGES.items():
            if abs(x - x_data) <= GAUGE_MATCH:
                matched.append((x, column))
    return matched


def lobovsky_levels(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    """h/H(T) at each gauge against the Lobovsky et al. series, one row per gauge."""
    scales = dam_scales(case)
    gauges = lobovsky_gauges(case)
    if scales is None or not gauges:
        return []
    table = data.lobovsky_levels()
    T = scales.lobovsky_T(metrics["time"])
    rows = []
    for x, column in gauges:
        level = metrics[gauge_column(x)].to_numpy(float) / scales.height
        rows.append(errors_on_data_times(
            "lobovsky_2014_levels", f"level at x = {x:g} m ({column})", "h/H vs T = t sqrt(g/H)",
            table["T"], table[column], T, level))
    return rows


def interfoam_rows(case: Case, metrics: pd.DataFrame, foam: pd.DataFrame) -> list[ErrorRow]:
    """The run against interFoam's stored series of the same case (info rows, never gated:
    interFoam is another model, not the truth), in Martin & Moyce units, on interFoam's times;
    the front before either front reaches the far wall."""
    scales = column_scales(case)
    if scales is None:
        return []
    T, t_end = _front_window(metrics, scales)
    foam_T, foam_end = _front_window(foam, scales)
    return [
        errors_on_data_times("interfoam", "front Z(T) vs interFoam", "Z = x/a vs T = n t sqrt(g/a)",
                              foam_T, foam["front_x"].to_numpy(float) / scales.a,
                              T, metrics["front_x"].to_numpy(float) / scales.a,
                              t_end=min(t_end, foam_end), checked=False),
        errors_on_data_times("interfoam", "height H(tau) vs interFoam", "H = h/(n^2 a) vs tau = t sqrt(g/a)",
                              scales.tau(foam["time"]), foam["column_height"].to_numpy(float) / scales.height,
                              scales.tau(metrics["time"]), metrics["column_height"].to_numpy(float) / scales.height,
                              checked=False),
    ]
