"""`flipbench report`: run every section of a profile and write DIR/report.md + DIR/index.html.

Sections, in order: the threshold report (thesis Table 4), the per-stage
breakdown, accuracy vs cost (a cached sweep), renders, provenance. A section
that fails is replaced by a note saying why and the report is still written;
the exit code is then 2 (a broken run), else 0.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import output, render
from ..cases import load_case
from ..solver_api import SOLVER_NAMES, make_solver
from ..sweep import Point, load_sweep, results_table, run_points, solver_version
from . import headline, metadata, pareto, stages, threshold
from .document import Report, run_section
from .profiles import Profile, RenderSpec
from .runs import SolverFactory, TimedRun

EXIT_OK, EXIT_BROKEN = 0, 2
SOLVERS = SOLVER_NAMES


def available_solvers() -> dict[str, str]:
    """Solver -> version, for every solver that can be imported here."""
    found = {}
    for name in SOLVERS:
        try:
            found[name] = solver_version(name)
        except Exception:  # noqa: BLE001, S112 - an unbuilt C++ module fails in many ways; the report says so
            continue
    return found


class ReportBuild:
    def __init__(self, out: str | Path, profile: Profile, scheduler: str | None = None,
                 factory: SolverFactory = make_solver, log: Callable[[str], None] | None = None,
                 solvers: dict[str, str] | None = None, point_fn: Callable[[Point], dict] | None = None):
        self.out = Path(out)
        self.profile = profile
        self.scheduler = scheduler
        self.factory = factory
        self.point_fn = point_fn
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.solvers = available_solvers() if solvers is None else solvers
        self.report = Report(self.out, "flipbench report: what accuracy costs in time")
        self.cases_used: list[tuple[str, tuple[str, ...]]] = []
        self.failed: list[str] = []
        self.headlines: list[str] = []  # one sentence per threshold run (cross-checks)
        self.threshold_results: list[threshold.ThresholdResult] = []
        self.sweep_records: list[dict] = []
        self.timings: dict[str, float] = {}
        self.load_at_start = metadata.load_now()
        self.git_at_start = metadata.git_now()

    # ----------------------------------------------------------------- driver

    def build(self) -> int:
        started = time.perf_counter()
        self._remove_stale_errors()
        self._introduction()
        for title, section in (("Density-correction threshold (thesis Table 4)", self.threshold_section),
                               ("Where a step's time goes", self.stages_section),
                               ("Accuracy vs cost", self.accuracy_section),
                               ("Grid convergence", self.convergence_section),
                               ("Pictures", self.render_section)):
            self.report.heading(title)
            self._run_section(title, section)
        self.timings["total"] = time.perf_counter() - started
        self.report.heading("Provenance")
        self._run_section("Provenance", self.provenance_section)
        self._insert_headlines()
        self.report.write()
        self.log(f"report: wrote {self.out / 'report.md'} and {self.out / 'index.html'} "
                 f"in {self.timings['total']:.0f} s")
        return EXIT_BROKEN if self.failed else EXIT_OK

    def _remove_stale_errors(self) -> None:
        """Delete the error-N.txt of an earlier build in this folder: each one left beside a report
        that no longer fails would read as a failure of this one."""
        for stale in self.out.glob("error-*.txt"):
            stale.unlink()

    def _run_section(self, title: str, section: Callable[[], None]) -> None:
        run_section(self.report, self.out, title, section, self.failed, self.timings, self.log)

    def _introduction(self) -> None:
        names = ", ".join(f"{n} {v}" for n, v in self.solvers.items()) or "none"
        self.report.paragraph(f"Profile: {self.profile.name}. Solvers available here: {names}.")
        missing = [s for s in SOLVERS if s not in self.solvers]
        if missing:
            self.report.note(f"Solver(s) not importable here, their rows are left out: {', '.join(missing)}.")
        self._headline_at = len(self.report.blocks)  # the headline goes first, above the caveats
        for note in self.profile.notes:
            self.report.note(note)

    def _insert_headlines(self) -> None:
        """The first screen: three lines for the main C++ case, then the other runs as cross-checks."""
        lines = headline.headline_lines(self.threshold_results, self.sweep_records, self.profile.main_case)
        blocks: list[tuple[str, Any]] = [("heading", (2, "Headline"))]
        blocks += [("paragraph", line) for line in lines]
        if not lines:
            blocks.append(("paragraph", "No C++ threshold comparison could be made (see below)."))
        main = headline.main_result(self.threshold_results, self.profile.main_case)
        others = [h for r, h in zip(self.threshold_results, self.headlines) if r is not main]
        if others:
            blocks.append(("heading", (3, "Cross-checks (other cases, smaller Python variants)")))
            blocks += [("paragraph", f"Cross-check: {h}") for h in others]
        blocks.append(("toc", None))
        self.report.blocks[self._headline_at:self._headline_at] = blocks

    def _keep(self, specs):
        return [s for s in specs if s.solver in self.solvers]

    # ----------------------------------------------------------------- sections

    def convergence_section(self) -> None:
        from .convergence import convergence_section

        specs = self._keep(self.profile.convergence)
        if not specs:
            self.report.note("No grid-convergence study: it needs the C++ solver.")
        for spec in specs:
            self.cases_used.append(convergence_section(self.report, spec, self.out / "converge", self.log))

    def threshold_section(self) -> None:
        self.report.paragraph(
            "Each case runs in every density-correction mode: off (the stage is listed but never runs), "
            "always (the thesis's 'threshold disabled'), adaptive (runs only when a fluid cell exceeds "
            "alpha + beta N_i/N_max) and adaptive with the local scope. Within a repeat the modes advance "
            "one step each in turn, and their order rotates between repeats, so machine drift hits all "
            "modes alike. A run's cost is its mean ms/step (adaptive steps are a mix of cheap and "
            "expensive ones); the table gives the median over the runs with an order-statistic interval "
            "(ci_low/ci_high; ci_coverage is its exact coverage for the number of runs). Speed-up is the thesis's "
            "1 - t_adaptive/t_always, from the ratio within each repeat (the runs of a repeat shared the "
            "machine step by step, so its load cancels), with the same order-statistic interval. Accuracy columns are the worst value "
            "over the first run's samples (max and p99 of rho/rho0 over fluid cells, max |volume drift|, "
            "max divergence in units of U/h). The modes take different numbers of steps (the correction "
            "changes velocities, hence the CFL step), so the cost per simulated second is given too.")
        results = []
        for spec in self._keep(self.profile.threshold):
            begin = time.perf_counter()
            result = threshold.run_threshold(spec, self.factory)
            self.log(f"report:   threshold {result.case_name} on {spec.solver}: {time.perf_counter() - begin:.0f} s")
            self.cases_used += [(spec.case, spec.overrides + tuple(threshold.mode_overrides(
                load_case(spec.case, list(spec.overrides)), m))) for m in result.modes]
            results.append(result)
            self.threshold_results.append(result)
            self.headlines.append(threshold.headline(result))
        if not results:
            self.report.note("No solver is available for the threshold report.")
            return
        self.report.table("threshold", "Density-correction modes: cost",
                          [row for r in results for row in threshold.cost_rows(r)],
                          "ms_per_step: median over runs of each run's mean ms/step; ci_low/ci_high: its "
                          "order-statistic interval, ci_coverage its exact coverage; dc_share: fraction of "
                          "steps in which the correction ran; speedup_pct: 100 (1 - t_mode/t_always) %.")
        for note in headline.surprising_notes(results):
            self.report.note(note)
        self.report.table("threshold_accuracy", "Density-correction modes: what each costs in accuracy",
                          [row for r in results for row in threshold.accuracy_rows(r)],
                          "Worst value over the samples of the first run (every output interval); "
                          "density is rho/rho0 over fluid cells; divergence in units of U/h.")
        self.report.table("threshold_speedup", "Adaptive vs always: speed-up 1 - t_adaptive/t_always",
                          speedup_rows(results))
        self.report.figure(threshold.step_time_figure(results), "threshold_step_time",
                           "Time per step against simulated time, first run of each mode; dots: steps in "
                           "which the density correction ran.")
        self.report.figure(threshold.max_density_figure(results), "threshold_max_density",
                           "Maximum rho/rho0 over fluid cells against time, per mode.")
        shown = set()
        for result in results:
            if result.case_name in shown:
                continue
            shown.add(result.case_name)
            self.report.figure(threshold.histogram_figure(result), f"threshold_histogram_{result.case_name}",
                               f"{result.case_name} ({result.spec.solver}): density histograms of fluid cells "
                               f"at three times, per mode.")

    def stages_section(self) -> None:
        results = []
        for spec in self._keep(self.profile.stages):
            begin = time.perf_counter()
            results.append(stages.run_stages(spec, self.factory))
            self.log(f"report:   stages {results[-1].case_name} on {spec.solver}: {time.perf_counter() - begin:.0f} s")
            self.cases_used.append((spec.case, spec.overrides))
        if not results:
            self.report.note("No solver is available for the stage breakdown.")
            return
        self.report.paragraph(
            "Median ms per stage (StepStats.stage_ns) after warm-up steps. A stage whose effect the case "
            "does not list is absent from stage_ns: the solver never called it, so it costs nothing. "
            "The last column checks that the absent stages are exactly those of the unlisted effects. "
            "viscosity is timed inside pressure and is not stacked.")
        self.report.table("stages", "Per-stage time breakdown (ms, median over steps)", stages.table_rows(results))
        self.report.figure(stages.breakdown_figure(results), "stages_breakdown",
                           "Per-stage median time, stacked; labels name the stages that did not run.")
        mismatched = [f"{r.case_name}/{r.spec.solver}" for r in results if not r.absent_matches_effects]
        if mismatched:
            self.report.note(f"Stages absent other than the unlisted effects' in: {', '.join(mismatched)}.")
        else:
            self.report.paragraph("In every run the stages that did not run are exactly those whose effect "
                                  "the case leaves out.")

    def accuracy_section(self) -> None:
        sweep = load_sweep(self.profile.sweep_file)
        points = self._sweep_points(sweep.points)
        if not points:
            self.report.note("No solver is available for the accuracy-vs-cost sweep.")
            return
        cache = self.out / "sweep"
        outcome = run_points(points, cache, self.point_fn, workers=self.profile.sweep_workers,
                             scheduler=self.scheduler, progress=True,  # a bar, or one line per point
                             versions=lambda s: self.solvers[s])
        self.cases_used += [(p.case, p.overrides) for p in points]
        self.sweep_records = outcome.records
        self.report.paragraph(
            f"Sweep {self.profile.sweep_file.name} ({len(points)} points: {outcome.ran} run now, "
            f"{outcome.cached} from the cache in {cache.name}/, {outcome.failed} failed"
            f"{', on ' + self.scheduler if self.scheduler else ''}). Cost is the solver's step time per "
            f"simulated second; errors are RMS against the references of the validation module, in "
            f"their non-dimensional units. Each point runs once and points are not interleaved, so on a "
            f"shared machine cost differences of a few tens of percent can be load, not the setting; "
            f"the errors are deterministic.")
        full = results_table(outcome.records)
        output.write_csv(self.out / "accuracy_points_full.csv", full)
        self.report.table("accuracy_points", "Every sweep point (all columns: accuracy_points_full.csv)",
                          _shown_point_columns(full, points))
        excluded: list[tuple[dict, str]] = []
        studies = pareto.studies_from_records(outcome.records, excluded)
        for record, reason in excluded:
            self.report.note(f"No conclusion is drawn from {pareto.point_label(record['point']['labels'])} "
                             f"({record['point']['study']}): {reason}.")
        for study in studies:
            self.report.heading(study.name, 3)
            self.report.paragraph(pareto.paragraph(study))
            self.report.table(f"pareto_{study.name}", f"{study.name}: Pareto front "
                              f"({pareto.ERROR_NAMES.get(study.error, study.error)} vs cost)",
                              pareto.front_rows(study))
        if studies:
            self.report.figure(pareto.pareto_figure(studies), "pareto",
                               "Error against wall time per simulated second; red: the Pareto front.")
        failed = [r for r in outcome.records if "error" in r]
        for record in failed:
            self.report.note(f"point failed: {' '.join(record['point']['overrides'])}: {record['error']}")

    def _sweep_points(self, points: list[Point]) -> list[Point]:
        """Points on available solvers; when C++ is missing its points move to Python (with a note)."""
        if "cpp" not in self.solvers and "python" in self.solvers and any(p.solver == "cpp" for p in points):
            self.report.note("The C++ solver is not available: the sweep's C++ points ran on the Python solver.")
            points = [dataclasses.replace(p, solver="python") if p.solver == "cpp" else p for p in points]
        return [p for p in points if p.solver in self.solvers]

    def render_section(self) -> None:
        reason = render.unavailable_reason()
        if reason is not None:
            self.report.note(f"Renders skipped: {reason}.")
            return
        self.report.paragraph("Particles coloured by the density ratio of their cell (metrics.density_ratio), "
                              "blue below rest density, red above; off-screen pyvista/VTK through EGL.")
        chosen: dict[str, RenderSpec] = {}
        for spec in self.profile.renders:
            if spec.solver in self.solvers and spec.case not in chosen:
                chosen[spec.case] = spec
        for spec in chosen.values():
            begin = time.perf_counter()
            self._render_case(spec)
            self.log(f"report:   renders {Path(spec.case).name} on {spec.solver}: {time.perf_counter() - begin:.0f} s")

    def _render_case(self, spec: RenderSpec) -> None:
        overrides = list(spec.overrides) + [f"time.end={max(spec.times)}"]
        loaded = load_case(spec.case, overrides)
        self.cases_used.append((spec.case, tuple(overrides)))
        every = _common_step(spec.times) or loaded.case.time.output_every
        run = TimedRun(loaded, spec.solver, 1, sample_every=every, factory=self.factory,  # not timed
                       keep_positions=True)
        record = run.run()
        for t in spec.times:
            sample = min(record.samples, key=lambda s: abs(s.row["time"] - t))
            title = f"{loaded.case.name} · {spec.solver} · t = {sample.row['time']:.3g} s"
            png = render.render_particles(sample.positions, loaded.case, title)
            self.report.image(png, f"render_{loaded.case.name}_{len(self.report.figures):02d}",
                              f"{title} ({spec.variant}, {len(sample.positions):,} particles)", group="renders")

    def provenance_section(self) -> None:
        info = metadata.collect(threads=None, load_at_start=self.load_at_start,
                                git_at_start=self.git_at_start)
        cores = (info.get("machine") or {}).get("cores")
        cpp = sorted({threshold.threads_text("cpp", s.threads) for s in self.profile.threshold + self.profile.stages
                      if s.solver == "cpp"})
        threads_note = (f"C++ timings: {', '.join(cpp)} (default = OpenMP on all {cores} cores); Python: 1 (NumPy); "
                        f"sweep points: {load_sweep(self.profile.sweep_file).threads} thread(s) each; renders: 1")
        self.report.table("machine", "Machine, commit and build", metadata.machine_rows(info, threads_note))
        self.report.table("cases_used", "Cases run (resolved hash, seed, source files)",
                          metadata.case_rows(self.cases_used))
        self.report.table("libraries", "Library versions", metadata.library_rows(info))
        self.report.table("section_times", "Wall time per section (s)",
                          [{"section": k, "seconds": round(v, 1)} for k, v in self.timings.items()])
        output.write_json(self.out / "metadata.json",
                          {"provenance": info, "profile": self.profile.name, "solvers": self.solvers,
                           "scheduler": self.scheduler, "section_seconds": self.timings,
                           "failed_sections": self.failed, "command": sys.argv})


def speedup_rows(results: list[threshold.ThresholdResult]) -> list[dict]:
    rows = []
    for r in results:
        costs = {m: _median(runs.run_costs_ms) for m, runs in r.modes.items()}
        for mode in ("adaptive", "adaptive local"):
            if mode not in r.modes:
                continue
            s, per_sim = r.speedup(mode), r.speedup(mode, per="sim_s")
            rows.append({"case": r.case_name, "solver": r.spec.solver, "variant": r.spec.variant,
                         "mode": mode, "always_ms": costs.get("always", math.nan), "mode_ms": costs[mode],
                         "speedup_pct": 100 * s.median, "ci_low_pct": 100 * s.low, "ci_high_pct": 100 * s.high,
                         "speedup_per_sim_s_pct": 100 * per_sim.median,
                         "per_sim_s_ci_low_pct": 100 * per_sim.low, "per_sim_s_ci_high_pct": 100 * per_sim.high,
                         "ci_coverage": s.coverage, "runs": s.n, "thesis_pct": 100 * threshold.THESIS_SPEEDUP})
    return rows


def _shown_point_columns(rows: list[dict], points: list[Point]) -> list[dict]:
    """The columns a reader compares: study, solver, the axes, cost, errors, drift, trigger share."""
    axes = list(dict.fromkeys(axis for p in points for axis, _ in p.labels))
    keep = ["study", "solver", *axes, "particles", "steps", "wall_s_per_sim_s", "ms_per_step_median"]
    errors = list(dict.fromkeys(k for row in rows for k in row if k.startswith("err_")))
    keep += errors + ["volume_drift_abs_max", "volume_error_abs_max", "dc_share", "error"]
    return [{k: row.get(k) for k in keep} for row in rows]


def _median(values: list[float]) -> float:
    import numpy as np

    finite = [v for v in values if math.isfinite(v)]
    return float(np.median(finite)) if finite else math.nan


def _common_step(times: tuple[float, ...]) -> float | None:
    """The largest output interval that lands on every requested time (times are short decimals)."""
    positive = sorted(t for t in times if t > 0)
    if not positive:
        return None
    step = positive[0]
    for t in positive[1:]:
        step = math.gcd(round(t * 1000), round(step * 1000)) / 1000
    return step or None


def build_report(out: str | Path, profile: Profile, **kwargs: Any) -> int:
    return ReportBuild(out, profile, **kwargs).build()
