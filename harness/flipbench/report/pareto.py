"""Accuracy vs cost: validation error against wall time per simulated second, and its Pareto front.

Input: the records of a sweep (flipbench.sweep), whose point function
(report.runs.measure_point) returns `wall_s_per_sim_s` and one `err_<reference>`
RMS error per reference that applies to the case (references module), plus
the volume drift. Per study, the *primary error* is the first reference in
PRIMARY_ERRORS that the points report; the Pareto front is the set of points
that no other point beats on both cost and that error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import yaml

from . import plots

#: Error columns in order of preference for the front: the experiment first, then analytics.
PRIMARY_ERRORS = (
    "err_martin_moyce_1952_front",
    "err_taylor_green_energy",
    "err_martin_moyce_1952_height",
    "err_lobovsky_2014_levels",
    "volume_drift_abs_max",
)
ERROR_NAMES = {
    "err_martin_moyce_1952_front": "front error vs Martin & Moyce (RMS, Z)",
    "err_martin_moyce_1952_height": "column height error vs Martin & Moyce (RMS, H/(n²a))",
    "err_ritter_front": "front error vs Ritter (RMS, Z)",
    "err_taylor_green_energy": "Taylor-Green energy error vs analytic (RMS of E/E0)",
    "err_jaxcfd_taylor_green_energy": "Taylor-Green energy error vs jax-cfd (RMS of E/E0)",
    "volume_drift_abs_max": "max |volume drift|",
    "volume_error_abs_max": "max |volume error| (against the rest volume)",
}
COST = "wall_s_per_sim_s"


@dataclass
class Study:
    name: str
    frame: pd.DataFrame  # one row per successful point: labels, cost, errors
    axes: list[str]
    error: str  # the primary error column

    @property
    def front(self) -> pd.DataFrame:
        mask = pareto_mask(self.frame[COST].to_numpy(), self.frame[self.error].to_numpy())
        return self.frame[mask].sort_values(COST)


def pareto_mask(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """True for points not dominated (another point no worse in both and better in one)."""
    cost, error = np.asarray(cost, dtype=np.float64), np.asarray(error, dtype=np.float64)
    ok = np.isfinite(cost) & np.isfinite(error)
    keep = np.zeros(cost.size, dtype=bool)
    for i in np.flatnonzero(ok):
        no_worse = ok & (cost <= cost[i]) & (error <= error[i])
        better = (cost < cost[i]) | (error < error[i])
        keep[i] = not np.any(no_worse & better)
    return keep


def _parsed(value_text: str) -> Any:
    from ..case_yaml import YamlLoader  # the case files' YAML 1.2 scalars

    try:
        return yaml.load(value_text, Loader=YamlLoader) if value_text.strip() else None
    except yaml.YAMLError:
        return value_text


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def unshown_axis_value(record: dict) -> str | None:
    """Why a point's recorded settings do not show what its axes test, or None when they do.

    The tested overrides (Point.tested; for old records, `axis=value` of the
    axes named by a case key) must be the last setting of their key among the
    point's overrides, and the resolved value the run recorded must match.
    """
    point = record["point"]
    tested = list(point.get("tested") or [f"{a}={v}" for a, v in point["labels"] if "." in a])
    overrides = list(point.get("overrides") or [])
    settings = (record.get("result") or {}).get("settings")
    for text in tested:
        key, _, value = text.partition("=")
        key = key.strip()
        last = next((o for o in reversed(overrides) if o.partition("=")[0].strip() == key), None)
        if last is None or last.strip() != text.strip():
            return f"{key} is tested as {value.strip()} but the point's last setting is {last or 'none'}"
        if isinstance(settings, dict) and key in settings and not _same(settings[key], _parsed(value)):
            return f"{key} is tested as {value.strip()} but the run recorded {settings[key]!r}"
    return None


def studies_from_records(records: list[dict], excluded: list[tuple[dict, str]] | None = None) -> list[Study]:
    """Group the successful points of a sweep by study and pick each study's primary error.

    Points whose recorded settings do not show their axis values are left
    out (appended to `excluded` with the reason): no conclusion is drawn from them.
    """
    by_study: dict[str, list[dict]] = {}
    axes: dict[str, list[str]] = {}
    first: dict[str, dict[str, str]] = {}
    for record in records:
        if "result" not in record:
            continue
        reason = unshown_axis_value(record)
        if reason is not None:
            if excluded is not None:
                excluded.append((record, reason))
            continue
        point = record["point"]
        labels = {a: v for a, v in point["labels"]}
        baseline = first.setdefault(point["study"], labels)
        row = {"solver": point["solver"], **labels,
               **{k: v for k, v in record["result"].items() if not isinstance(v, (dict, list))}}
        row["point"] = point_label([(a, v) for a, v in point["labels"] if baseline.get(a) != v])
        by_study.setdefault(point["study"], []).append(row)
        axes.setdefault(point["study"], [a for a, _ in point["labels"]])
    studies = []
    for name, rows in by_study.items():
        frame = pd.DataFrame(rows)
        error = next((c for c in PRIMARY_ERRORS if c in frame and frame[c].notna().any()), None)
        if error is not None:
            studies.append(Study(name, frame, axes[name], error))
    return studies


def point_label(labels: list) -> str:
    """`axis=value, ...` for the axes that differ from the study's first point ("baseline" if none)."""
    return ", ".join(f"{axis}={value}" for axis, value in labels) or "baseline"


def error_columns(frame: pd.DataFrame) -> list[str]:
    volume = [c for c in ("volume_drift_abs_max", "volume_error_abs_max") if c in frame.columns]
    return [c for c in frame.columns if c.startswith("err_")] + volume


def front_rows(study: Study) -> list[dict]:
    rows = []
    for _, r in study.front.iterrows():
        row = {"study": study.name, "solver": r["solver"], **{a: r[a] for a in study.axes},
               "s_per_sim_s": r[COST], "ms_per_step": r["ms_per_step_median"]}
        row.update({c: r[c] for c in error_columns(study.frame) if c in r})
        rows.append(row)
    return rows


def pareto_figure(studies: list[Study]):
    fig, axes = plots.subplots(len(studies), columns=2, size=(6.0, 4.4))
    for ax, study in zip(axes, studies):
        frame, front = study.frame, study.front
        ax.scatter(frame[COST], frame[study.error], color="#999999", s=22, label="sweep point", zorder=2)
        ax.step(front[COST], front[study.error], where="post", color="#d62728", linewidth=1.5,
                marker="o", label="Pareto front", zorder=3)
        for i, (_, r) in enumerate(frame.iterrows()):  # every point labelled; alternate sides against overlap
            ax.annotate(_short(r["point"]), (r[COST], r[study.error]), fontsize=6.5,
                        xytext=(4, 3 if i % 2 == 0 else -9), textcoords="offset points")
        ax.set_xscale("log")
        plots.label_log_axis(ax, "x")
        ax.set_xlabel("wall time per simulated second [s]")
        ax.set_ylabel(ERROR_NAMES.get(study.error, study.error), fontsize=8)
        ax.set_title(study.name, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _short(label: str) -> str:
    return label.replace("density_correction.", "dc.").replace("transfer.scheme=", "").replace("domain.", "")


# --------------------------------------------------------------------------- the paragraph


def _percent(a: float, b: float) -> float:
    return 100.0 * (a / b - 1.0) if b else math.nan


def _cost_change(before: float, after: float) -> str:
    """'costs 30 % less per simulated second', or '12x as much' beyond doubling."""
    if not (math.isfinite(before) and math.isfinite(after)) or before <= 0:
        return "has a cost that could not be measured"
    if after >= 2 * before:
        return f"costs {after / before:.2g}x as much per simulated second"
    percent = _percent(after, before)
    return f"costs {abs(percent):.0f} % {'more' if percent >= 0 else 'less'} per simulated second"


def _change(before: float, after: float) -> str:
    if not (math.isfinite(before) and math.isfinite(after)):
        return "an error that could not be measured"
    if before == 0:
        return f"an error of {after:.3g} (from 0)"
    ratio = after / before
    if 0.9 <= ratio <= 1.1:
        return f"about the same error ({before:.3g} to {after:.3g})"
    verb = "cuts" if ratio < 1 else "raises"
    return f"{verb} the error from {before:.3g} to {after:.3g} ({ratio:.2g}x)"


def baseline_of(study: Study) -> pd.Series | None:
    """The star design's baseline: the first point (every axis at its first value)."""
    return study.frame.iloc[0] if len(study.frame) else None


def paragraph(study: Study) -> str:
    """Plain language, from the numbers: the front's ends, then each variant against the baseline."""
    front = study.front
    what = ERROR_NAMES.get(study.error, study.error)
    if front.empty:
        return f"{study.name}: no point has both a cost and a {what}."
    cheap, best = front.iloc[0], front.sort_values(study.error).iloc[0]
    base = baseline_of(study)
    setting = ", ".join(f"{a}={base[a]}" for a in study.axes)
    intro = f"In {study.name} (baseline {setting}; measured by {what}), "
    if len(front) == 1:
        parts = [(f"{intro}one point, {cheap['point']}, is both the cheapest and the most accurate: "
                  f"{cheap[COST]:.3g} s of wall time per simulated second with an error of "
                  f"{cheap[study.error]:.3g}.")]
    else:
        parts = [(f"{intro}the cheapest point on the Pareto front is {cheap['point']} at {cheap[COST]:.3g} s "
                  f"of wall time per simulated second with an error of {cheap[study.error]:.3g}; the most "
                  f"accurate is {best['point']} at {best[COST]:.3g} s/s with {best[study.error]:.3g}.")]
    for _, r in study.frame.iloc[1:].iterrows():
        changed = [a for a in study.axes if r[a] != base[a]]
        if len(changed) != 1 or r["solver"] != base["solver"]:
            continue  # a grid design point: no single-axis reading
        axis = changed[0]
        parts.append(f"{axis}={r[axis]} instead of {base[axis]} {_cost_change(base[COST], r[COST])} "
                     f"and {_change(base[study.error], r[study.error])}.")
    on_front = len(front)
    parts.append(f"{on_front} of {len(study.frame)} points are on the front; the others are beaten on both "
                 f"cost and error by some front point.")
    return " ".join(parts)
