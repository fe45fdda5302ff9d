"""The report's first screen: three lines answering the question for the main C++ case.

(1) adaptive vs always: the speed-up 1 - t_adaptive/t_always with its interval
and how often the correction ran; (2) what that costs in accuracy against
off and always (max and p99 rho/rho0, max |volume drift| from the threshold
runs; front error against Martin & Moyce from the accuracy-vs-cost sweep's
dam-break points, which run long enough to reach the experiment's data);
(3) the verdict against the thesis's +20.84 %. Every number comes from this
report's runs; other cases and the Python solver follow as cross-checks.
"""

from __future__ import annotations

import math

from .threshold import THESIS_SPEEDUP, ThresholdResult, threads_text

FRONT_ERROR = "err_martin_moyce_1952_front"
MODES_SHOWN = ("off", "always", "adaptive")


def main_result(results: list[ThresholdResult], case: str) -> ThresholdResult | None:
    """The C++ run of the main case, else the first C++ run, else None."""
    cpp = [r for r in results if r.spec.solver == "cpp"]
    return next((r for r in cpp if r.case_name == case), cpp[0] if cpp else None)


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %" if math.isfinite(x) else "n/a"


def _share(result: ThresholdResult, mode: str) -> float:
    """Mean over the runs of the share of steps in which the correction ran."""
    records = result.modes[mode].records if mode in result.modes else []
    return sum(r.triggered_share for r in records) / len(records) if records else math.nan


def _window(result: ThresholdResult) -> str:
    """The variant and threads in words, without saying the threads twice."""
    threads = threads_text("cpp", result.spec.threads)
    return result.spec.variant if "thread" in result.spec.variant else f"{result.spec.variant}, {threads}"


def speed_line(result: ThresholdResult) -> str:
    s = result.speedup("adaptive")
    share, always_share = _share(result, "adaptive"), _share(result, "always")
    return (f"**Speed.** {result.case_name} on C++ ({result.particles:,} particles, "
            f"{'x'.join(map(str, result.cells))} cells as in the case file, {_window(result)}): adaptive vs always {_pct(s.median)} per step "
            f"({100 * s.coverage:.0f} % interval {_pct(s.low)} to {_pct(s.high)}, {s.n} interleaved runs "
            f"per mode); the correction ran in {100 * share:.0f} % of adaptive steps "
            f"({100 * always_share:.0f} % for always).")


def _front_errors(records: list[dict], study: str = "dam_break_2d") -> dict[str, float]:
    """Front error per density-correction mode from the sweep's points that change nothing else."""
    from .pareto import unshown_axis_value

    found: dict[str, float] = {}
    for record in records:
        point, result = record.get("point") or {}, record.get("result")
        if point.get("study") != study or not isinstance(result, dict) or FRONT_ERROR not in result:
            continue
        if unshown_axis_value(record) is not None or point.get("solver") != "cpp":
            continue
        labels = dict(point["labels"])
        others = [a for a in labels if "density_correction" not in a]
        baseline = _baseline_labels(records, study)
        if any(labels[a] != baseline.get(a) for a in others):
            continue  # another axis changed too: not a like-for-like comparison
        mode = next((o.partition("=")[2] for o in reversed(point["overrides"])
                     if o.startswith("density_correction.mode=")), None)
        if mode in MODES_SHOWN and mode not in found:
            found[mode] = float(result[FRONT_ERROR])
    return found


def _baseline_labels(records: list[dict], study: str) -> dict[str, str]:
    first = next((r for r in records if (r.get("point") or {}).get("study") == study), None)
    return dict(first["point"]["labels"]) if first else {}


def accuracy_line(result: ThresholdResult, records: list[dict]) -> str:
    def worst(mode: str, column: str, absolute: bool = False) -> float:
        runs = result.modes.get(mode)
        return runs.sampled.worst(column, absolute=absolute) if runs else math.nan

    def per_mode(column: str, fmt: str, absolute: bool = False) -> str:
        return " / ".join(format(worst(m, column, absolute), fmt) for m in MODES_SHOWN)

    text = (f"**Accuracy** (off / always / adaptive, worst over the run): max ρ/ρ0 "
            f"{per_mode('rho_max', '.3f')}, p99 ρ/ρ0 {per_mode('rho_p99', '.3f')}, max |volume error| (V against "
            f"the particles' rest volume) {per_mode('volume_error', '.3f', absolute=True)}")
    fronts = _front_errors(records)
    if fronts:
        shown = " / ".join(f"{fronts[m]:.3g}" if m in fronts else "n/a" for m in MODES_SHOWN)
        text += (f"; front error vs Martin & Moyce (RMS of Z, dam_break_2d on C++ in the accuracy-vs-cost "
                 f"sweep, its baseline settings) {shown}")
    else:
        text += "; front error vs Martin & Moyce: no dam-break sweep point with the density-correction modes"
    return text + "."


def verdict_line(result: ThresholdResult) -> str:
    s = result.speedup("adaptive")
    thesis = THESIS_SPEEDUP
    if s.n == 0 or not math.isfinite(s.median):
        return "**Verdict.** No adaptive/always comparison could be made."
    if s.low <= thesis <= s.high:
        verdict = "consistent with it: the thesis's value lies inside the measured interval"
    elif s.high < thesis:
        verdict = "the measured speed-up is smaller: the whole interval lies below it"
    else:
        verdict = "the measured speed-up is larger: the whole interval lies above it"
    return (f"**Verdict.** The thesis reports +{100 * thesis:.2f} % (Table 4: 0.0451 s always, 0.0357 s "
            f"adaptive per frame); measured {_pct(s.median)} [{_pct(s.low)}, {_pct(s.high)}]: {verdict}.")


def headline_lines(results: list[ThresholdResult], records: list[dict], main_case: str) -> list[str]:
    main = main_result(results, main_case)
    if main is None or "adaptive" not in main.modes or "always" not in main.modes:
        return []
    return [speed_line(main), accuracy_line(main, records), verdict_line(main)]


def surprising_notes(results: list[ThresholdResult]) -> list[str]:
    """Explanations for numbers a reader would not expect, where the runs show them."""
    notes = []
    for result in results:
        first = next(iter(result.modes.values()))
        packed = max((f.density_ratio for f in first.loaded.case.fluid), default=1.0)
        drift = {m: runs.sampled.worst("volume_drift", absolute=True) for m, runs in result.modes.items()}
        final = {m: runs.sampled.samples[-1].row.get("volume_error", math.nan) for m, runs in result.modes.items()}
        grown = {m: d for m, d in drift.items() if math.isfinite(d) and d > 0.05}
        if packed > 1.0 and grown:
            shown = ", ".join(f"{m} {d:.3f}" for m, d in drift.items())
            ends = ", ".join(f"{m} {e:+.3f}" for m, e in final.items())
            start = first.sampled.samples[0].row.get("volume_error", math.nan) + 1.0
            notes.append(f"{result.case_name} ({result.spec.solver}) is seeded at {packed:g} times rest density "
                         f"(its case file); at t = 0 its liquid measures {start:.3f} of its rest volume "
                         f"(1/{1 / start:.2f}, its mean density over the filled cells). As the packed blob "
                         f"relaxes towards rest density, faster where the density correction pushes it apart, "
                         f"its measured volume grows towards the rest volume: max |volume drift| (against "
                         f"t = 0) {shown}. This is the initial packing resolving, not liquid being created: "
                         f"the volume error against the rest volume at the last sample is {ends}.")
    return notes
