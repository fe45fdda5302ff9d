"""The threshold report: the thesis's Table 4 (density correction always vs adaptive), done properly.

For one case and solver, every density-correction mode is run `repeats`
times. Within a repeat the modes are stepped in lockstep (one step each, in
turn), and the order rotates between repeats (timing.interleaved_order), so
drift of a shared machine hits every mode alike. A run's cost is its mean
ms/step (total step time / steps: adaptive steps are bimodal, triggered or
not, and a per-run median would land on one mode of that mix); the table
gives the median of those over the repeats with its order-statistic
interval (`ci_low`/`ci_high`, exact coverage in `ci_coverage`), the share of steps in which the correction ran, the speed-up of
adaptive over always as the thesis defines it (1 - t_adaptive / t_always;
the runs of one repeat shared the machine step by step, so the ratio is taken
per repeat and its median gets the order-statistic interval) and what each
mode costs in accuracy, from the metrics sampled during the first repeat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import metrics, timing
from ..cases import LoadedCase, load_case
from ..simulation import step_interleaved
from ..solver_api import make_solver
from . import plots
from .runs import SampledRun, SolverFactory, TimedRun

#: Mode -> the overrides that select it. "off" keeps the stage listed but never runs it.
MODES: dict[str, tuple[str, ...]] = {
    "off": ("density_correction.mode=off",),
    "always": ("density_correction.mode=always", "density_correction.scope=global"),
    "adaptive": ("density_correction.mode=adaptive", "density_correction.scope=global"),
    "adaptive local": ("density_correction.mode=adaptive", "density_correction.scope=local"),
}
#: The thesis's claim (Table 4: 0.0451 s always vs 0.0357 s adaptive per frame).
THESIS_SPEEDUP = 1.0 - 0.0357 / 0.0451


@dataclass(frozen=True)
class ThresholdSpec:
    case: str  # case folder
    solver: str
    overrides: tuple[str, ...] = ()  # the variant (smaller grids for the Python solver), time window
    variant: str = "as in the case file"  # what the overrides change, in words, for the table
    repeats: int = 5
    threads: int | None = None


@dataclass
class ModeRuns:
    mode: str
    loaded: LoadedCase
    records: list[SampledRun] = field(default_factory=list)

    @property
    def run_costs_ms(self) -> list[float]:
        """Mean ms/step of each run."""
        return [float(np.mean(r.total_ms)) if r.total_ms else math.nan for r in self.records]

    @property
    def run_costs_s_per_sim_s(self) -> list[float]:
        """Wall seconds of step time per simulated second of each run (modes take different dt)."""
        out = []
        for r in self.records:
            sim = r.steps[-1]["time"] if r.steps else 0.0
            out.append(sum(r.total_ms) / 1e3 / sim if sim > 0 else math.nan)
        return out

    @property
    def sampled(self) -> SampledRun:
        return self.records[0]  # repeat 0 samples every output interval


@dataclass
class ThresholdResult:
    spec: ThresholdSpec
    case_name: str
    particles: int
    cells: tuple[int, int, int]
    modes: dict[str, ModeRuns]

    def speedup(self, mode: str = "adaptive", against: str = "always", per: str = "step") -> timing.Interval:
        """1 - t_mode/t_against, per step (`per="step"`) or per simulated second (`per="sim_s"`)."""
        if mode not in self.modes or against not in self.modes:
            return timing.Interval(math.nan, math.nan, math.nan, 0, 0.0)
        cost = (lambda m: m.run_costs_ms) if per == "step" else (lambda m: m.run_costs_s_per_sim_s)
        # Repeat i of every mode stepped in lockstep: pair them, so the load they shared cancels.
        ratio = timing.paired_ratio_interval(cost(self.modes[mode]), cost(self.modes[against]))
        return timing.speedup(ratio)


def mode_overrides(loaded: LoadedCase, mode: str) -> list[str]:
    """The mode's overrides, adding the density_correction effect when the case lacks it."""
    effects = list(loaded.case.effects)
    extra = [] if "density_correction" in effects else [f"effects=[{', '.join(effects + ['density_correction'])}]"]
    return extra + list(MODES[mode])


def run_threshold(spec: ThresholdSpec, factory: SolverFactory = make_solver,
                  modes: tuple[str, ...] = tuple(MODES)) -> ThresholdResult:
    base = load_case(spec.case, list(spec.overrides))
    runs = {m: ModeRuns(m, load_case(spec.case, list(spec.overrides) + mode_overrides(base, m))) for m in modes}
    particles = 0
    for repeat in range(spec.repeats):
        order = timing.interleaved_order(list(modes), repeat)
        # Later repeats sample only t = 0 and the end: they are there for the timings.
        timed = {m: TimedRun(runs[m].loaded, spec.solver, spec.threads,
                             None if repeat == 0 else 2 * base.case.time.end + 1.0, factory)
                 for m in order}
        particles = len(next(iter(timed.values())).solver.positions)
        step_interleaved({m: timed[m].simulation for m in order}, rotate=False)
        for mode in order:
            runs[mode].records.append(timed[mode].record)
    return ThresholdResult(spec, base.case.name, particles, base.case.cells, runs)


# --------------------------------------------------------------------------- tables


def cost_rows(result: ThresholdResult) -> list[dict]:
    """Per mode: ms/step (median over runs of each run's mean) with its interval, trigger share, speed-up."""
    rows = []
    for mode, runs in result.modes.items():
        cost = timing.median_interval(runs.run_costs_ms)
        speed = result.speedup(mode) if mode.startswith("adaptive") else None
        per_sim = timing.median_interval(runs.run_costs_s_per_sim_s)
        steps = [len(r.steps) for r in runs.records]
        rows.append({
            "case": result.case_name,
            "solver": result.spec.solver,
            "variant": result.spec.variant,
            "particles": result.particles,
            "mode": mode,
            "ms_per_step": cost.median,
            "ci_low": cost.low,
            "ci_high": cost.high,
            "ci_coverage": cost.coverage,
            "runs": cost.n,
            "steps_per_run": int(np.median(steps)) if steps else 0,
            "s_per_sim_s": per_sim.median,
            "dc_share": float(np.mean([r.triggered_share for r in runs.records])),
            "speedup_pct": 100 * speed.median if speed else math.nan,
            "speedup_ci_low_pct": 100 * speed.low if speed else math.nan,
            "speedup_ci_high_pct": 100 * speed.high if speed else math.nan,
        })
    return rows


def accuracy_rows(result: ThresholdResult) -> list[dict]:
    """Per mode: the worst density, volume drift and divergence over the first run's samples."""
    rows = []
    for mode, runs in result.modes.items():
        sampled = runs.sampled
        rows.append({
            "case": result.case_name,
            "solver": result.spec.solver,
            "variant": result.spec.variant,
            "mode": mode,
            "rho_max": sampled.worst("rho_max"),
            "rho_p99": sampled.worst("rho_p99"),
            "frac_rho_over_1p1": sampled.worst("frac_rho_over_1p1"),
            "volume_drift_max": sampled.worst("volume_drift", absolute=True),
            "volume_error_max": sampled.worst("volume_error", absolute=True),
            "div_linf_norm_max": sampled.worst("div_linf_norm"),
            "samples": len(sampled.samples),
        })
    return rows


def threads_text(solver: str, threads: int | None) -> str:
    if solver == "python":
        return "NumPy, 1 thread"
    return "the solver's default threads" if threads is None else f"{threads} thread{'s' * (threads > 1)}"


def headline(result: ThresholdResult) -> str:
    """One sentence: adaptive vs always for this case and solver, next to the thesis's number."""
    s = result.speedup("adaptive")
    if s.n == 0 or not math.isfinite(s.median):
        return f"{result.case_name} ({result.spec.solver}): no adaptive/always comparison."
    share = float(np.mean([r.triggered_share for r in result.modes["adaptive"].records]))
    per_sim = result.speedup("adaptive", per="sim_s")
    threads = threads_text(result.spec.solver, result.spec.threads)
    return (f"{result.case_name} on {result.spec.solver} ({result.particles:,} particles, "
            f"{'x'.join(map(str, result.cells))} cells, {threads}): speed-up of adaptive over always "
            f"(1 - t_adaptive/t_always) per step {100 * s.median:+.1f} % ({100 * s.coverage:.0f} % interval "
            f"{100 * s.low:+.1f} to "
            f"{100 * s.high:+.1f} %, {s.n} interleaved runs each; the correction ran in {100 * share:.0f} % "
            f"of adaptive steps), per simulated second {100 * per_sim.median:+.1f} % ({100 * per_sim.low:+.1f} "
            f"to {100 * per_sim.high:+.1f} %). The thesis reports +{100 * THESIS_SPEEDUP:.2f} %.")


# --------------------------------------------------------------------------- figures


def max_density_figure(results: list[ThresholdResult]):
    fig, axes = plots.subplots(len(results), columns=2)
    for ax, result in zip(axes, results):
        series = {mode: [s.row["rho_max"] for s in runs.sampled.samples] for mode, runs in result.modes.items()}
        labels = plots.legend_labels(series)
        for mode, runs in result.modes.items():
            t = [s.row["time"] for s in runs.sampled.samples]
            label, style = labels[mode]
            ax.plot(t, series[mode], label=label, color=plots.mode_colour(mode), marker=".", linewidth=1.2,
                    linestyle=style)
        ax.set_title(f"{result.case_name} · {result.spec.solver} ({result.particles:,} particles)", fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("max ρ/ρ0 over fluid cells")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def histogram_times(result: ThresholdResult, count: int = 3) -> list[float]:
    """Sample times for the histograms: the first after t = 0, the middle one, the last."""
    times = [s.row["time"] for s in next(iter(result.modes.values())).sampled.samples][1:]
    if not times:
        return []
    picks = sorted({times[0], times[len(times) // 2], times[-1]})
    return picks[:count]


def histogram_figure(result: ThresholdResult):
    times = histogram_times(result)
    fig, axes = plots.subplots(max(1, len(times)), columns=3, size=(4.4, 3.2))
    for ax, t in zip(axes, times):
        upper = 2.0
        picked = {mode: min(runs.sampled.samples, key=lambda s: abs(s.row["time"] - t))
                  for mode, runs in result.modes.items()}
        labels = plots.legend_labels({mode: sample.histogram for mode, sample in picked.items()})
        for mode, sample in picked.items():
            label, style = labels[mode]
            plots.histogram_steps(ax, metrics.HISTOGRAM_EDGES, sample.histogram, label, plots.mode_colour(mode),
                                  style)
            upper = max(upper, plots.occupied_upper_edge(metrics.HISTOGRAM_EDGES, sample.histogram))
        ax.set_xlim(0, upper)
        ax.set_title(f"{result.case_name} · {result.spec.solver} · t = {t:.3g} s", fontsize=9)
        ax.set_xlabel("ρ/ρ0")
        ax.set_ylabel("fraction of fluid cells per unit ρ/ρ0")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def step_time_figure(results: list[ThresholdResult]):
    """ms per step against simulated time, per mode (first run); dots mark steps where the correction ran."""
    fig, axes = plots.subplots(len(results), columns=2)
    for ax, result in zip(axes, results):
        for mode, runs in result.modes.items():
            steps = runs.sampled.steps
            t = np.array([row["time"] for row in steps])
            ms = np.array([row["total_ms"] for row in steps])
            ran = np.array([bool(row["dc_triggered"]) for row in steps])
            colour = plots.mode_colour(mode)
            ax.plot(t, ms, color=colour, linewidth=0.9, label=mode)
            ax.plot(t[ran], ms[ran], ".", color=colour, markersize=3)
        ax.set_title(f"{result.case_name} · {result.spec.solver} ({result.spec.variant})", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("ms per step")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
