"""The threshold map: for which alpha, beta does skipping the density correction pay, at what cost.

Every (alpha, beta) point of the plan runs the adaptive threshold
rho_i/rho0 > alpha + beta N_i/N_max (thesis eq. 17) over the whole run,
in lockstep with `always` and `off` (report/lockstep.py). Per point: the
speed-up 1 - t_point/t_always per simulated second (the modes take
different steps, so per step would flatter or hide), with its paired
interval; the share of steps corrected; the accuracy it costs. `off` is
the ceiling: no threshold can save more than never running the stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..cases import LoadedCase
from ..references import dam_break
from . import lockstep, plots
from .document import Report
from .plan import MapCase, ThresholdMap
from .threshold import THESIS_SPEEDUP
from .threshold_diagnosis import MaxDiagnosis


def point_name(alpha: float, beta: float) -> str:
    return f"a{alpha:g}_b{beta:g}"


@dataclass
class MapResult:
    scene: MapCase
    base: LoadedCase
    runs: dict[str, lockstep.VariantRuns]
    diagnosis: MaxDiagnosis | None = None  # where `always` keeps its max (threshold_diagnosis.py)


def front_error(loaded: LoadedCase, record) -> float:
    """RMS of the particle-free grid front Z = x/a against Martin & Moyce (NaN when it does not apply)."""
    frame = pd.DataFrame([s.row for s in record.samples])
    if "front_x" not in frame or frame["front_x"].isna().all():
        return math.nan
    rows = dam_break.martin_moyce_front(loaded.case, frame)
    return float(rows[0].rms) if rows else math.nan


def point_rows(result: MapResult, spec: ThresholdMap) -> list[dict]:
    rows = []
    always = result.runs["always"]
    for name, r in result.runs.items():
        loaded = r.loaded
        dc = loaded.case.density_correction
        s = lockstep.speedup(r, always, "sim_s")
        per_step = lockstep.speedup(r, always, "step")
        adaptive = name not in ("off", "always")
        sampled = r.sampled
        rows.append({
            "scene": result.scene.label, "point": name,
            "alpha": dc.alpha if adaptive else math.nan, "beta": dc.beta if adaptive else math.nan,
            "speedup_pct": 100 * s.median, "ci_low_pct": 100 * s.low, "ci_high_pct": 100 * s.high,
            "ci_coverage": s.coverage, "runs": s.n, "speedup_per_step_pct": 100 * per_step.median,
            "dc_share": r.triggered_share,
            "rho_max": lockstep.max_after(sampled, "rho_max"),
            "rho_p99_max": lockstep.max_after(sampled, "rho_p99"),
            "rho_max_after_settle": lockstep.max_after(sampled, "rho_max", spec.settle_time),
            "rho_p99_after_settle": lockstep.max_after(sampled, "rho_p99", spec.settle_time),
            "time_above_limit_s": lockstep.time_above(sampled, "rho_max", spec.density_limit),
            "volume_drift_abs_max": lockstep.max_after(sampled, "volume_drift", absolute=True),
            "volume_error_abs_max": lockstep.max_after(sampled, "volume_error", absolute=True),
            "front_rms": front_error(loaded, sampled),
        })
    return rows


def best_point(rows: list[dict], spec: ThresholdMap) -> dict | None:
    """The adaptive point with the largest speed-up whose max rho/rho0 after settle_time is within the limit."""
    ok = [r for r in rows if math.isfinite(r["alpha"]) and r["rho_max_after_settle"] <= spec.density_limit]
    return max(ok, key=lambda r: r["speedup_pct"]) if ok else None


def best_point_p99(rows: list[dict], spec: ThresholdMap) -> dict | None:
    """The adaptive point with the largest speed-up whose p99 rho/rho0 after settle_time stays within
    p99_margin of always's."""
    always = next(r for r in rows if r["point"] == "always")["rho_p99_after_settle"]
    ok = [r for r in rows if math.isfinite(r["alpha"]) and r["rho_p99_after_settle"] <= always + spec.p99_margin]
    return max(ok, key=lambda r: r["speedup_pct"]) if ok else None


def write_section(report: Report, spec: ThresholdMap, results: list[MapResult]) -> list[str]:
    """Tables, figure and statements; returns the closing sentences."""
    report.paragraph(
        f"alpha in {spec.alpha} x beta in {spec.beta}, each point the adaptive threshold over the whole "
        f"run of its scene, stepped in lockstep with `always` and `off`. speedup_pct: 1 - t_point/t_always "
        f"per simulated second, median of the per-repeat ratios with the order-statistic interval "
        f"(ci_coverage: its exact coverage; below 95 % with fewer than 6 repeats); per step next to it. "
        f"Accuracy from the first repeat's samples: max and p99 of rho/rho0 over fluid cells over time, "
        f"max rho/rho0 after t = {spec.settle_time:g} s, simulated time with max rho/rho0 above "
        f"{spec.density_limit:g}, max |volume drift| (against t = 0) and |volume error| (against the particles' "
        f"rest volume), and (dam break) the RMS front error Z = x/a against "
        f"Martin & Moyce. `off` never corrects: its speed-up is the most any threshold can give.")
    if any(beta >= 1 for beta in spec.beta):
        report.paragraph(
            "beta >= 1 all but switches the correction off: for a cell whose particles sit inside it, "
            "N_i/N_max is about rho_i/rho0, so rho/rho0 > alpha + beta N_i/N_max asks "
            "rho/rho0 (1 - beta) > alpha, which cannot hold for beta >= 1; those points measure (nearly) "
            "`off`, and their dc_share column says how often a cell still passed.")
    closing = []
    all_rows = []
    for result in results:
        rows = point_rows(result, spec)
        all_rows += rows
        for row in rows:
            row["variant"] = result.scene.variant
        closing.append(_statement(result, rows, spec))
    frame = pd.DataFrame(all_rows)
    report.table("threshold_map", "Threshold map: speed-up vs always and accuracy per (alpha, beta)", frame)
    report.figure(map_figure(results, all_rows, spec), "threshold_map",
                  "Speed-up vs always (per simulated second, with its interval) against the max rho/rho0 "
                  f"after t = {spec.settle_time:g} s, one curve per beta (alpha grows along it); star: the "
                  "thesis's point; open square: always; dashed: off; dotted: the thesis's +20.84 %.")
    for line in closing:
        report.paragraph(line)
    return closing


def _statement(result: MapResult, rows: list[dict], spec: ThresholdMap) -> str:
    label = f"{result.scene.label} ({result.scene.variant})"
    off = next(r for r in rows if r["point"] == "off")
    share = lockstep.stage_share(result.runs["always"], "density_correction")
    bound = (f"the correction stage is {100 * share:.1f} % of an always run's step time, the most a threshold "
             f"can save per step (off saves {off['speedup_per_step_pct']:+.1f} % per step); per simulated "
             f"second off saves {off['speedup_pct']:+.1f} % ({off['ci_low_pct']:+.1f} to "
             f"{off['ci_high_pct']:+.1f} %), more or less than the stage's share because the uncorrected "
             f"flow takes other steps")
    adaptive = [r for r in rows if math.isfinite(r["alpha"])]
    reached = [r for r in adaptive if r["speedup_pct"] >= 100 * THESIS_SPEEDUP]
    if reached:
        cheapest = min(reached, key=lambda r: r["rho_max_after_settle"])
        where = (f"+20.84 % is reached at {len(reached)} of {len(adaptive)} points; the most accurate of them, "
                 f"{cheapest['point']}, gives {cheapest['speedup_pct']:+.1f} % with max rho/rho0 "
                 f"{cheapest['rho_max']:.2f} over the run ({cheapest['rho_max_after_settle']:.2f} after "
                 f"t = {spec.settle_time:g} s, {cheapest['time_above_limit_s']:.2f} s above {spec.density_limit:g})")
    else:
        top = max(adaptive, key=lambda r: r["speedup_pct"])
        where = (f"+20.84 % is not reached: the largest speed-up is {top['speedup_pct']:+.1f} % at {top['point']} "
                 f"(max rho/rho0 {top['rho_max']:.2f} over the run, {top['rho_max_after_settle']:.2f} after "
                 f"t = {spec.settle_time:g} s), because the gain is bounded by the stage's cost")
    best = best_point(rows, spec)
    if best is None:
        always = next(r for r in rows if r["point"] == "always")
        pick = (f"no point keeps max rho/rho0 <= {spec.density_limit:g} after t = {spec.settle_time:g} s, "
                f"not even always ({always['rho_max_after_settle']:.2f})" + _why(result.diagnosis, spec))
    else:
        pick = (f"the largest speed-up with max rho/rho0 <= {spec.density_limit:g} after t = {spec.settle_time:g} s "
                f"is alpha = {best['alpha']:g}, beta = {best['beta']:g}: {best['speedup_pct']:+.1f} % "
                f"({best['ci_low_pct']:+.1f} to {best['ci_high_pct']:+.1f} %, correction in "
                f"{100 * best['dc_share']:.0f} % of steps)")
    tail = best_point_p99(rows, spec)
    always_p99 = next(r for r in rows if r["point"] == "always")["rho_p99_after_settle"]
    if tail is None:
        tail_pick = (f"no point keeps p99 rho/rho0 after t = {spec.settle_time:g} s within {spec.p99_margin:g} "
                     f"of always's ({always_p99:.3f})")
    else:
        tail_pick = (f"the largest speed-up whose p99 rho/rho0 after t = {spec.settle_time:g} s stays within "
                     f"{spec.p99_margin:g} of always's ({always_p99:.3f}) is alpha = {tail['alpha']:g}, beta = "
                     f"{tail['beta']:g}: {tail['speedup_pct']:+.1f} % ({tail['ci_low_pct']:+.1f} to "
                     f"{tail['ci_high_pct']:+.1f} %), p99 {tail['rho_p99_after_settle']:.3f}, max "
                     f"{tail['rho_max_after_settle']:.2f}, correction in {100 * tail['dc_share']:.0f} % of steps")
    return f"{label}: {where}; {pick}; {tail_pick}; {bound}."


def _why(d: MaxDiagnosis | None, spec: ThresholdMap) -> str:
    """What the diagnosis run found about the max (empty without one)."""
    if d is None or d.samples == 0:
        return ""
    text = (f": in a separate always run, sampled as the map samples, the max sat in an interior cell at "
            f"{d.where.get('interior', 0)}, within one cell of a wall at {d.where.get('wall', 0)} and at the free "
            f"surface at {d.where.get('surface', 0)} of the {d.samples} outputs after t = {spec.settle_time:g} s, "
            f"and at most {100 * d.share_above_max:.1f} % of the fluid cells were above {spec.density_limit:g} "
            f"at one output")
    if d.full_max is not None:
        text += (f"; at the case's own resolution the same run reads max {d.full_max:.2f} after "
                 f"t = {spec.settle_time:g} s ({100 * d.full_share:.1f} % of cells above), so the coarsened grid "
                 + ("is not the cause" if d.full_max > spec.density_limit else "is the cause"))
    text += (f"; the scene's particles seeded at rest (a jittered lattice, {d.rest_cells} fluid cells) already "
             f"read max {d.rest_max:.3f}, p99 {d.rest_p99:.3f}")
    return text


def map_figure(results: list[MapResult], rows: list[dict], spec: ThresholdMap):
    fig, axes = plots.subplots(len(results), columns=2, size=(5.6, 4.0))
    frame = pd.DataFrame(rows)
    for ax, result in zip(axes, results):
        mine = frame[frame["scene"] == result.scene.label]
        points = mine[np.isfinite(mine["alpha"])]
        for beta, group in points.groupby("beta"):
            group = group.sort_values("alpha")
            y = group["speedup_pct"].to_numpy()
            err = np.vstack([y - group["ci_low_pct"].to_numpy(), group["ci_high_pct"].to_numpy() - y])
            ax.errorbar(group["rho_max_after_settle"], y, yerr=np.abs(err), marker="o", markersize=3,
                        linewidth=1, capsize=2, label=f"beta = {beta:g}")
        thesis = points[(points["alpha"] == spec.thesis_point[0]) & (points["beta"] == spec.thesis_point[1])]
        if len(thesis):
            ax.plot(thesis["rho_max_after_settle"], thesis["speedup_pct"], "*", color="black", markersize=12,
                    label=f"thesis point (alpha {spec.thesis_point[0]:g}, beta {spec.thesis_point[1]:g})")
        always = mine[mine["point"] == "always"]
        if len(always):
            ax.plot(always["rho_max_after_settle"], always["speedup_pct"], "s", color="black", markersize=6,
                    fillstyle="none", label="always")
        off = mine[mine["point"] == "off"]
        if len(off):
            ax.axhline(float(off["speedup_pct"].iloc[0]), linestyle="--", color="grey", label="off (never corrects)")
        ax.axhline(100 * THESIS_SPEEDUP, linestyle=":", color="red", label="thesis +20.84 %")
        ax.set_title(f"{result.scene.label} ({result.scene.variant})", fontsize=9)
        ax.set_xlabel(f"max ρ/ρ0 after t = {spec.settle_time:g} s")
        ax.set_ylabel("speed-up vs always [%]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
