"""`flipbench report thesis`: the thesis's experiment (Table 4), the threshold map, the small blob.

Driven by a plan (report/plan.py, reports/thesis/plan.yaml). Sections:

- Table 4: the thesis's mean frame time, always ("threshold disabled") vs
  adaptive, next to ours in every mode, on 1 and 2 threads, for each frame
  definition of the plan; the speed-up 1 - t_adaptive/t_always per frame
  with its order-statistic interval from interleaved repeats, and the
  bound on it: the density-correction stage's share of an `always` frame.
- Threshold map (report/thesis_map.py).
- Small blob: the density stage's cost and accuracy, local vs global scope.

Each section that fails leaves a note and the exit code 2; the others are
still written.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from .. import metrics, output, timing
from ..cases import load_case
from ..solver_api import make_solver
from . import lockstep, metadata, plots, solvers_compared, thesis_map, threshold_diagnosis
from .document import Report, run_section
from .plan import LoadedPlan
from .runs import SolverFactory
from .threshold import MODES, THESIS_SPEEDUP, mode_overrides

EXIT_OK, EXIT_BROKEN = 0, 2
#: Thesis Table 4, mean frame time [s]: threshold disabled (our `always`) and adaptive.
THESIS_FRAME_S = {"always": 0.0451, "adaptive": 0.0357}
STAGE = "density_correction"


class ThesisReport:
    def __init__(self, loaded: LoadedPlan, out, factory: SolverFactory = make_solver,
                 log: Callable[[str], None] | None = None):
        self.loaded = loaded
        self.plan = loaded.plan
        self.out = out
        self.factory = factory
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.report = Report(out, self.plan.title)
        self.cases_used: list[tuple[str, tuple[str, ...]]] = []
        self.failed: list[str] = []
        self.timings: dict[str, float] = {}
        self.closing: list[str] = []
        self.load_at_start = metadata.load_now()
        self.git_at_start = metadata.git_now()

    def build(self) -> int:
        started = time.perf_counter()
        self.report.paragraph(f"Plan: {self.loaded.path.parent.name}/{self.loaded.path.name}. "
                              f"Machine load (1/5/15 min) at the start: {self.load_at_start}.")
        for note in self.plan.notes:
            self.report.paragraph(note)
        self._summary_at = len(self.report.blocks)
        for title, section, present in (
                ("Thesis Table 4: frame time, always vs adaptive", self.table4_section, self.plan.table4),
                ("Threshold map: alpha x beta", self.map_section, self.plan.threshold_map),
                ("Local vs global scope on a small blob", self.small_blob_section, self.plan.small_blob),
                ("Solvers compared", self.solvers_section, self.plan.solvers_compared)):
            if present is None:
                continue
            self.report.heading(title)
            self._run(title, section)
        self.timings["total"] = time.perf_counter() - started
        self.report.heading("Provenance")
        self._run("Provenance", self.provenance_section)
        summary = [("heading", (2, "Summary"))] + [("paragraph", text) for text in self.closing]
        self.report.blocks[self._summary_at:self._summary_at] = summary
        self.report.write()
        self.log(f"report: wrote {self.out}/report.md in {self.timings['total']:.0f} s")
        return EXIT_BROKEN if self.failed else EXIT_OK

    def _run(self, title: str, section: Callable[[], None]) -> None:
        run_section(self.report, self.out, title, section, self.failed, self.timings, self.log)

    def _variants(self, case: str, common: list[str], named: dict[str, list[str]]):
        base = load_case(case, common)
        out = {}
        for name, extra in named.items():
            overrides = common + extra
            out[name] = load_case(case, overrides)
            self.cases_used.append((case, tuple(overrides)))
        return base, out

    # ----------------------------------------------------------------- Table 4

    def table4_section(self) -> None:
        spec = self.plan.table4
        case = self.loaded.case_path(spec.case)
        rows, side = [], []
        self.report.paragraph(
            "The thesis (section 4.2, Table 4) gives one mean frame time per setting inside Unreal "
            "Engine: 0.0451 s with the threshold disabled (the correction runs every frame: our "
            "`always`) and 0.0357 s with the adaptive threshold, a speed-up of 20.84 %. Ours: the modes "
            f"of one frame definition and thread count step in lockstep, {spec.repeats} repeats in "
            "rotated order; a run's frame time is its total step time (the solver's own StepStats) "
            "divided by its number of frames; the table gives the median over the repeats and its "
            "order-statistic interval, and the speed-up 1 - t_adaptive/t_always from the per-repeat "
            "ratios. bound_pct is the density-correction stage's share of an `always` frame: skipping "
            "the stage on every frame can save at most that much.")
        for frame in spec.frames:
            for threads in spec.threads:
                common = list(spec.overrides) + list(frame.overrides)
                base = load_case(case, common)
                named = {m: mode_overrides(base, m) for m in spec.modes}
                _, variants = self._variants(case, common, named)
                frame_s = base.case.time.output_every
                self.log(f"report:   Table 4 {frame.name}, {threads} thread(s)")
                runs = lockstep.run_lockstep(variants, spec.solver, threads, spec.repeats, self.factory, self.log)
                per = f"frame:{frame_s}"
                for mode, r in runs.items():
                    cost = timing.median_interval(r.costs(per))
                    rows.append({"frame": frame.name, "threads": threads, "mode": mode,
                                 "frame_s": cost.median, "ci_low": cost.low, "ci_high": cost.high,
                                 "ci_coverage": cost.coverage, "runs": cost.n,
                                 "steps_per_frame": _steps_per_frame(r, frame_s),
                                 "dc_share": r.triggered_share,
                                 "thesis_frame_s": THESIS_FRAME_S.get(mode, math.nan)})
                side.append(self._table4_row(frame.name, threads, runs, per))
        self.report.table("table4_side_by_side", "Table 4 side by side: mean frame time [s]", side,
                          "thesis_*: the thesis's Table 4; ours_*: median over repeats; speedup: "
                          "1 - t_adaptive/t_always with its interval; bound: the stage's share of an "
                          "always frame.")
        self.report.table("table4_modes", "Every mode: frame time with its interval", rows)
        for row in side:
            self.closing.append(
                f"Table 4, {row['frame']} frames, {row['threads']} thread(s): always {row['ours_always_s']:.4f} s, "
                f"adaptive {row['ours_adaptive_s']:.4f} s per frame (thesis 0.0451 / 0.0357 s); speed-up "
                f"{row['speedup_pct']:+.1f} % ({100 * row['ci_coverage']:.0f} % interval {row['ci_low_pct']:+.1f} to "
                f"{row['ci_high_pct']:+.1f} %; thesis +{100 * THESIS_SPEEDUP:.2f} %); the correction ran in "
                f"{100 * row['adaptive_dc_share']:.0f} % of adaptive steps; the stage is "
                f"{row['bound_pct']:.1f} % of an always frame, which bounds the gain.")

    def _table4_row(self, frame: str, threads: int, runs, per: str) -> dict:
        med = {m: timing.median_interval(r.costs(per)).median for m, r in runs.items()}
        s = lockstep.speedup(runs["adaptive"], runs["always"], per)
        share = lockstep.stage_share(runs["always"], STAGE)
        return {"frame": frame, "threads": threads,
                "thesis_always_s": THESIS_FRAME_S["always"], "thesis_adaptive_s": THESIS_FRAME_S["adaptive"],
                "thesis_speedup_pct": 100 * THESIS_SPEEDUP,
                "ours_off_s": med.get("off", math.nan), "ours_always_s": med["always"],
                "ours_adaptive_s": med["adaptive"],
                "speedup_pct": 100 * s.median, "ci_low_pct": 100 * s.low, "ci_high_pct": 100 * s.high,
                "ci_coverage": s.coverage, "runs": s.n, "adaptive_dc_share": runs["adaptive"].triggered_share,
                "bound_pct": 100 * share}

    # ----------------------------------------------------------------- threshold map

    def map_section(self) -> None:
        spec = self.plan.threshold_map
        results = []
        for scene in spec.cases:
            case = self.loaded.case_path(scene.case)
            base = load_case(case, list(scene.overrides))
            named = {"off": mode_overrides(base, "off"), "always": mode_overrides(base, "always")}
            for alpha in spec.alpha:
                for beta in spec.beta:
                    named[thesis_map.point_name(alpha, beta)] = mode_overrides(base, "adaptive") + [
                        f"density_correction.alpha={alpha}", f"density_correction.beta={beta}"]
            _, variants = self._variants(case, list(scene.overrides), named)
            self.log(f"report:   threshold map on {scene.label}: {len(variants)} variants x {scene.repeats}")
            runs = lockstep.run_lockstep(variants, scene.solver, scene.threads, scene.repeats, self.factory, self.log)
            self.log(f"report:   where always keeps its max on {scene.label}")
            diagnosis = threshold_diagnosis.diagnose(case, list(scene.overrides), spec.settle_time, spec.density_limit,
                                                     scene.solver, scene.check_full_resolution)
            results.append(thesis_map.MapResult(scene, base, runs, diagnosis))
        self.closing += thesis_map.write_section(self.report, spec, results)

    # ----------------------------------------------------------------- small blob

    def small_blob_section(self) -> None:
        spec = self.plan.small_blob
        case = self.loaded.case_path(spec.case)
        base = load_case(case, list(spec.overrides))
        named = {"off": list(MODES["off"]), "global": mode_overrides(base, "adaptive"),
                 "local": mode_overrides(base, "adaptive")[:-1] + ["density_correction.scope=local"]}
        _, variants = self._variants(case, list(spec.overrides), named)
        runs = lockstep.run_lockstep(variants, spec.solver, spec.threads, spec.repeats, self.factory, self.log)
        self.closing += small_blob_rows(self.report, base, runs)

    # ----------------------------------------------------------------- solvers compared

    def solvers_section(self) -> None:
        spec = self.plan.solvers_compared
        rows, skipped = solvers_compared.run_section(spec, self.loaded.case_path, self.out, self.log)
        self.report.paragraph(
            "Each solver runs the same case file into its own run folder; the runs of one resolution "
            f"are interleaved ({spec.repeats} repeats, the solver order rotating), on "
            f"{spec.threads or 'default'} thread(s). front/height: RMS error against Martin & Moyce "
            "(1952) in their units, raw and after the best time shift; cost: wall seconds per simulated "
            "second (median), and its ratio to flipbench C++ in the same repeats. The SPH peer is "
            "measured by the harness's own metric code from its particles on the case grid "
            "(docs/peers.md).")
        for line in skipped:
            self.report.note(f"Skipped {line}")
        self.report.table("solvers_compared", "Solvers compared on the same case", rows)
        for line in solvers_compared.volume_notes(rows):
            self.report.note(line)
        for row in rows:
            if row["solver"] != "cpp" and math.isfinite(row.get("cost_vs_cpp", math.nan)):
                self.closing.append(
                    f"{row['case']} refine {row['refine']:g}: {row['solver']} front RMS {row['front_rms']:.3f} "
                    f"(shifted {row['front_rms_shifted']:.3f}) at {row['cost_vs_cpp']:.3g}x the cost of "
                    "flipbench C++ in the same repeats.")

    # ----------------------------------------------------------------- provenance

    def provenance_section(self) -> None:
        info = metadata.collect(threads=None, load_at_start=self.load_at_start,
                                git_at_start=self.git_at_start)
        self.report.table("machine", "Machine, commit and build",
                          metadata.machine_rows(info, "threads per run: as in each table (1 = one C++ thread)"))
        self.report.table("cases_used", "Cases run (resolved hash, seed, source files)",
                          metadata.case_rows(self.cases_used))
        self.report.table("section_times", "Wall time per section (s)",
                          [{"section": k, "seconds": round(v, 1)} for k, v in self.timings.items()])
        output.write_json(self.out / "metadata.json",
                          {"provenance": info, "plan": self.plan.model_dump(mode="json", by_alias=True),
                           "section_seconds": self.timings, "failed_sections": self.failed, "command": sys.argv})


def _steps_per_frame(runs: lockstep.VariantRuns, frame_s: float) -> float:
    record = runs.sampled
    sim = record.steps[-1]["time"] if record.steps else 0.0
    return len(record.steps) / (sim / frame_s) if sim > 0 else math.nan


def small_blob_rows(report: Report, base, runs: dict[str, lockstep.VariantRuns]) -> list[str]:
    """The small-blob table and figure; returns the closing sentences."""
    first = runs["off"].sampled.samples[0]
    fluid_cells = first.row.get("fluid_cells", math.nan)
    alpha = base.case.density_correction.alpha
    dense = _cells_above(first.histogram, alpha)
    local_dc = runs["local"].loaded.case.density_correction
    rows = []
    for name, r in runs.items():
        stage = timing.median_interval(r.costs("sim_s", STAGE))
        rows.append({"scope": name, "dc_ms_per_sim_s": 1e3 * stage.median, "ci_low": 1e3 * stage.low,
                     "ci_high": 1e3 * stage.high, "ci_coverage": stage.coverage, "runs": stage.n,
                     "total_s_per_sim_s": timing.median_interval(r.costs("sim_s")).median,
                     "dc_share": r.triggered_share,
                     "solve_cells_mean": _mean_solve_cells(r.sampled),
                     "rho_max": lockstep.max_after(r.sampled, "rho_max"),
                     "rho_p99_max": lockstep.max_after(r.sampled, "rho_p99"),
                     "time_above_1p1_s": lockstep.time_above(r.sampled, "rho_max", 1.1)})
    ratio = timing.paired_ratio_interval(runs["local"].costs("sim_s", STAGE), runs["global"].costs("sim_s", STAGE))
    report.paragraph(
        f"{base.case.name}: at t = 0, {dense} of the {fluid_cells:.0f} fluid cells "
        f"({100 * dense / fluid_cells:.1f} %) are above the threshold alpha = {alpha:g}: the over-dense region "
        "is a small part of the fluid. Both scopes run the adaptive threshold; off is the uncorrected flow. "
        f"The local scope solves on the triggered cells grown by margin = {local_dc.margin} cells along every "
        "axis, with q = 0 outside (as in air), and moves only the particles near that window "
        "(docs/method.md, stage 2). The density stage's cost is its total time per simulated second "
        "(StepStats stage time, 0 in steps where it did not run), median over interleaved repeats.")
    report.table("small_blob", "Small blob: density stage cost and accuracy by scope", rows,
                 "dc_ms_per_sim_s: density_correction stage ms per simulated second; solve_cells_mean: "
                 "mean solve cells over the steps in which the correction ran; rho: max over the samples.")
    report.figure(_blob_figure(runs), "small_blob", "Small blob: max rho/rho0 over time and the density "
                  "stage's ms per step, per scope (first repeat).")
    by_scope = {row["scope"]: row for row in rows}
    g, loc = by_scope["global"], by_scope["local"]
    return [(f"Small blob ({base.case.name}, {100 * dense / fluid_cells:.1f} % of the fluid cells over alpha at "
             f"t = 0; local margin {local_dc.margin}): the local scope's density stage costs "
             f"{ratio.median:.2f}x the global one's ({100 * ratio.coverage:.0f} % interval {ratio.low:.2f} to "
             f"{ratio.high:.2f}, {ratio.n} paired repeats; {loc['dc_ms_per_sim_s']:.1f} vs "
             f"{g['dc_ms_per_sim_s']:.1f} ms per simulated second, with {loc['solve_cells_mean']:.0f} vs "
             f"{g['solve_cells_mean']:.0f} solve cells per corrected step and the correction in "
             f"{100 * loc['dc_share']:.0f} vs {100 * g['dc_share']:.0f} % of steps); max rho/rho0 local "
             f"{loc['rho_max']:.3f} vs global {g['rho_max']:.3f} (difference {loc['rho_max'] - g['rho_max']:+.3f}), "
             f"p99 {loc['rho_p99_max']:.3f} vs {g['rho_p99_max']:.3f}.")]


def _cells_above(histogram, limit: float) -> int:
    """Cells in the HISTOGRAM_EDGES bins that lie wholly above `limit` (`limit` on an edge: exact)."""
    edges = metrics.HISTOGRAM_EDGES
    return int(np.asarray(histogram)[edges[:-1] >= limit - 1e-12].sum())


def _mean_solve_cells(record) -> float:
    cells = [row["dc_solve_cells"] for row in record.steps if row["dc_triggered"]]
    return float(np.mean(cells)) if cells else 0.0


def _blob_figure(runs: dict[str, lockstep.VariantRuns]):
    fig, axes = plots.subplots(2, columns=2)
    for name, r in runs.items():
        t, rho = lockstep.series(r.sampled, "rho_max")
        axes[0].plot(t, rho, label=name, marker=".", linewidth=1)
        steps = r.sampled.steps
        ms = [row[f"ms_{STAGE}"] if math.isfinite(row[f"ms_{STAGE}"]) else 0.0 for row in steps]
        axes[1].plot([row["time"] for row in steps], ms, label=name, linewidth=0.8)
    axes[0].set_ylabel("max ρ/ρ0 over fluid cells")
    axes[1].set_ylabel("density stage ms per step")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def build_thesis_report(loaded: LoadedPlan, out, **kwargs) -> int:
    from pathlib import Path

    return ThesisReport(loaded, Path(out), **kwargs).build()
