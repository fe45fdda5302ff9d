"""The one error computation every reference uses, and the table it fills.

A run is compared with a data set in the data's own non-dimensional units:
the run's curve is linearly interpolated onto the data's times (never
extrapolated: data points outside the run's time span, or outside the
reference's window, are not used), and the errors run - data give the RMS,
the largest |error|, the mean signed error (bias: > 0 means the run is
ahead/above) and the number of points used. These raw figures are what the
checks and the gate judge: no time shift or offset is applied to them.

Some published comparisons shift the data in time (e.g. Martin & Moyce's T,
whose origin depends on how fast the gate was removed). So that a run can be
compared with those, each data-time row also reports `best_shift`, the
DeltaT (in the data's time unit, within +-SHIFT_RANGE) that minimises the RMS
of run(T + DeltaT) - data(T) over the same data points, and that RMS
(`rms_shifted`); DeltaT < 0 means the run reaches the data's values earlier
(it is ahead). They are reported, never judged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

#: Columns of the error table, in order.
TABLE_COLUMNS = ("reference", "metric", "rms", "max", "bias", "points", "window_start",
                 "window_end", "units", "checked", "best_shift", "rms_shifted")
#: Time shifts searched for `best_shift`, in the data's time unit: +-SHIFT_RANGE in SHIFT_STEPS.
SHIFT_RANGE, SHIFT_STEPS = 1.0, 801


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
    best_shift: float = math.nan  # DeltaT minimising the RMS of run(T + DeltaT) - data(T); reported only
    rms_shifted: float = math.nan  # that RMS


def error_stats(errors: np.ndarray) -> tuple[float, float, float]:
    """(RMS, max |e|, mean e); NaN for no points or any non-finite error."""
    errors = np.asarray(errors, dtype=np.float64)
    if errors.size == 0 or not np.all(np.isfinite(errors)):
        return math.nan, math.nan, math.nan
    return (float(np.sqrt(np.mean(errors**2))), float(np.abs(errors).max()), float(errors.mean()))


def errors_on_data_times(reference: str, metric: str, units: str,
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
    shift, shifted = best_time_shift(t, y, run_t, run_y, t_end)
    return ErrorRow(reference, metric, rms, worst, bias, int(t.size), start, end, units, checked,
                    shift, shifted)


def best_time_shift(data_t: np.ndarray, data_y: np.ndarray, run_t: np.ndarray, run_y: np.ndarray,
                    t_end: float = math.inf) -> tuple[float, float]:
    """(DeltaT, RMS of run(T + DeltaT) - data(T)) minimising that RMS over the given data points.

    A shift is tried only if every shifted time stays inside the run's span and
    before `t_end` (the same points at every shift: never extrapolated).
    NaN, NaN without points or when no shift keeps them all inside.
    """
    if data_t.size == 0 or run_t.size == 0:
        return math.nan, math.nan
    best = (math.nan, math.inf)
    for shift in np.linspace(-SHIFT_RANGE, SHIFT_RANGE, SHIFT_STEPS):
        moved = data_t + shift
        if moved.min() < run_t[0] or moved.max() > run_t[-1] or moved.max() >= t_end:
            continue
        rms = error_stats(np.interp(moved, run_t, run_y) - data_y)[0]
        if math.isfinite(rms) and rms < best[1]:
            best = (float(shift), rms)
    return best if math.isfinite(best[1]) else (math.nan, math.nan)


def errors_on_run_times(reference: str, metric: str, units: str, run_t: np.ndarray,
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
    columns = ["reference", "metric", "rms", "max", "bias", "points", "window", "units", "checked",
               "best_shift", "rms_shifted"]
    return shown[columns].to_string(index=False, float_format=lambda v: f"{v:.4g}")
