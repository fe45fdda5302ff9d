"""Taylor-Green energy decay: the analytic E(t)/E(0) = exp(-4 nu t) and stored jax-cfd curves.

For u = A sin x cos y, v = -A cos x sin y (unit wavenumber, x in metres) the
Navier-Stokes solution decays as exp(-2 nu t), so the kinetic energy ratio is
exp(-4 nu t). The run's ratio is kinetic_energy / kinetic_energy at t = 0
(particle kinetic energy, metrics.csv). nu is the case's viscosity when it
lists the `viscosity` effect, else 0 (the exact energy is then constant).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..schema import Case
from . import data
from .errors import ErrorRow, errors_on_data_times, errors_on_run_times

UNITS = "E(t)/E(0) vs t [s]"


def is_taylor_green(case: Case) -> bool:
    return case.initial_velocity.field == "taylor_green"


def effective_viscosity(case: Case) -> float:
    return case.physics.viscosity if case.has("viscosity") else 0.0


def analytic_energy_ratio(case: Case, t: np.ndarray) -> np.ndarray:
    return np.exp(-4.0 * effective_viscosity(case) * np.asarray(t, float))


def run_energy_ratio(metrics: pd.DataFrame) -> np.ndarray:
    energy = metrics["kinetic_energy"].to_numpy(float)
    return energy / energy[0] if energy.size and energy[0] > 0 else np.full(energy.shape, np.nan)


def taylor_green_energy(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    if not is_taylor_green(case):
        return []
    t = metrics["time"].to_numpy(float)
    return [errors_on_run_times("taylor_green_energy", "E/E0 vs exp(-4 nu t)", UNITS,
                                 t, run_energy_ratio(metrics), analytic_energy_ratio(case, t))]


def jaxcfd_energy_curve(case_name: str) -> pd.DataFrame:
    """The stored jax-cfd curve (raises data.ReferenceDataMissing if it was never generated)."""
    return data.read_reference_csv(data.jaxcfd_energy_path(case_name)).table


def jaxcfd_taylor_green_energy(case: Case, metrics: pd.DataFrame) -> list[ErrorRow]:
    """The run's E/E0 interpolated onto the stored jax-cfd output times."""
    if not is_taylor_green(case):
        return []
    curve = jaxcfd_energy_curve(case.name)
    return [errors_on_data_times("jaxcfd_taylor_green_energy", "E/E0 vs jax-cfd", UNITS,
                                  curve["time"], curve["energy_ratio"],
                                  metrics["time"], run_energy_ratio(metrics))]
