"""The one error computation every reference uses, and the table it fills.

A run is compared with a data set in the data's own non-dimensional units:
the run's curve is linearly interpolated onto the data's times (never
extrapolated: data points outside the run's time span, or outside the
reference's window, are not used), and the errors run - data give the RMS,
the largest |error|, the mean signed error (bias: > 0 means the run is
ahead/above) and the number of points used. No time shift or offset is fitted.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

#: Columns of the error table, in order.
TABLE_COLUMNS = ("reference", "metric", "rms", "max", "bias", "points", "window_start",
                 "window_end", "units", "checked")


@dataclass(frozen=True)
class ErrorRow:
    reference: str  # a schema.ReferenceName
    metric: str  # what was compared, e.g. "Z(T)" or "gauge H2 x=0.865 m"
    rms: float
    max: float
    bias: float
    points: int
    window_start: float  # first and last data time used, in the data's time unit
    window_end: float
    units: str  # "Z vs T" ...: the non-dimensional quantities compared
    checked: bool = True  # False: reported only (never held against checks.references)


def error_stats(errors: np.ndarray) -> tuple[float, float, float]:
    """(RMS, max |e|, mean e); NaN for no points or any non-finite error."""
    errors = np.asarray(errors, dtype=np.float64)
    if errors.size == 0 or not np.all(np.isfinite(errors)):
        return math.nan, math.nan, math.nan
    return (float(np.sqrt(np.mean(errors**2))), float(np.abs(errors).max()), float(errors.mean()))


def compare_on_data_times(reference: str, metric: str, units: str,
                          data_t: np.ndarray, data_y: np.ndarray,
                          run_t: np.ndarray, run_y: np.ndarray,
                          t_end: float = math.inf, checked: bool = True) -> ErrorRow:
    """Interpolate the run onto the data times inside [run start, min(run end, t_end)), compare.

    `t_end` is exclusive so that a window "before the front reaches the wall"
    never includes the instant it arrives.
    """
    data_t, data_y = np.asarray(data_t, float), np.asarray(data_y, float)
    run_t, run_y = np.asarray(run_t, float), np.asarray(run_y, float)
    order = np.argsort(run_t, kind="stable")
    run_t, run_y = run_t[order], run_y[order]
    if run_t.size == 0:
        use = np.zeros(data_t.shape, dtype=bool)
    else:
        use = (data_t >= run_t[0]) & (data_t <= run_t[-1]) & (data_t < t_end) & np.isfinite(data_y)
    t, y = data_t[use], data_y[use]
    errors = np.interp(t, run_t, run_y) - y if t.size else np.zeros(0)
    rms, worst, bias = error_stats(errors)
    start, end = (float(t[0]), float(t[-1])) if t.size else (math.nan, math.nan)
    return ErrorRow(reference, metric, rms, worst, bias, int(t.size), start, end, units, checked)


def compare_on_run_times(reference: str, metric: str, units: str, run_t: np.ndarray,
                         run_y: np.ndarray, exact_y: np.ndarray, t_end: float = math.inf,
                         checked: bool = True) -> ErrorRow:
    """Compare with an analytic solution evaluated at the run's own output times (< t_end)."""
    run_t, run_y, exact_y = (np.asarray(a, float) for a in (run_t, run_y, exact_y))
    use = run_t < t_end
    t = run_t[use]
    rms, worst, bias = error_stats(run_y[use] - exact_y[use])
    start, end = (float(t[0]), float(t[-1])) if t.size else (math.nan, math.nan)
    return ErrorRow(reference, metric, rms, worst, bias, int(t.size), start, end, units, checked)


def error_table(rows: list[ErrorRow]) -> pd.DataFrame:
    """The rows as a DataFrame with TABLE_COLUMNS."""
    return pd.DataFrame([asdict(r) for r in rows], columns=list(TABLE_COLUMNS))


def format_error_table(table: pd.DataFrame) -> str:
    """Fixed-width text for the terminal."""
    if table.empty:
        return "  (no reference applies to this case)"
    shown = table.copy()
    shown["window"] = [f"[{a:.3g}, {b:.3g}]" if math.isfinite(a) else "-"
                       for a, b in zip(shown["window_start"], shown["window_end"])]
    shown["checked"] = ["yes" if c else "info" for c in shown["checked"]]
    columns = ["reference", "metric", "rms", "max", "bias", "points", "window", "units", "checked"]
    return shown[columns].to_string(index=False, float_format=lambda v: f"{v:.4g}")
