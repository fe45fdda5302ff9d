"""The report's "Grid convergence" section: one `flipbench converge` study per spec.

The study is that of flipbench.converge (same runs, same GCI, same files,
under DIR/converge/); this module only lays out its summary in the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..cases import load_case
from ..converge import run_study, summary_rows, write_study

#: The summary rows shown (reference errors are always shown).
SHOWN_METRICS = ("front_x", "front_x_particles", "column_height", "volume_drift")


@dataclass(frozen=True)
class ConvergenceSpec:
    case: str
    solver: str
    refinements: tuple[float, float, float]
    overrides: tuple[str, ...] = ("output.particles=false", "output.grid=false")
    threads: int | None = 1


def summary_table(study) -> pd.DataFrame:
    rows = []
    for row in summary_rows(study):
        if row["kind"] == "metric" and row["quantity"] not in SHOWN_METRICS:
            continue
        label = row["quantity"] if row["kind"] == "reference" else f"{row['quantity']} (t = {row['time']:g} s)"
        rows.append({"quantity": label, "verdict": row["verdict"], "phi_fine": row["phi1"],
                     "phi_medium": row["phi2"], "phi_coarse": row["phi3"], "p": row["p"],
                     "extrapolated": row["extrapolated"], "gci_fine_pct": 100 * row["gci_fine"],
                     "gci_fine_abs": row["gci_fine_abs"]})
    return pd.DataFrame(rows)


def convergence_section(report, spec: ConvergenceSpec, out: Path, log) -> tuple[str, tuple[str, ...]]:
    """Run (or reuse) the study, add its table and plot; returns the case used, for provenance.

    `out` is the report's own scratch folder (OUT/converge), so a run there of another resolved
    case (an older solver default, a changed profile) is replaced, not refused as `flipbench
    converge` refuses it in a user's folder; a run of the same resolved case is still reused.
    """
    loaded = load_case(spec.case, list(spec.overrides))
    study = run_study(loaded, spec.solver, spec.refinements, out, threads=spec.threads, overwrite=True, log=log)
    files = write_study(study, out / loaded.case.name / spec.solver)
    spacing = ", ".join(f"{r.h * 1000:.3g} mm (refine {r.refine:g})" for r in study.runs)
    report.paragraph(
        f"{loaded.case.name} on {spec.solver} at h = {spacing}: the observed order p, the Richardson-"
        "extrapolated value and the fine-grid GCI (Celik et al. 2008, J. Fluids Eng. 130(7) 078001, "
        "safety factor 1.25) of the unshifted reference errors and of the dam-break measurements at "
        "the last output time. A verdict other than 'converging monotonically' means the three grids do "
        "not bracket an asymptotic value: the extrapolation and GCI are then not an error bar. "
        f"Every metric at every output time is in {files[0].name} (`flipbench converge`).")
    report.table(f"convergence_{loaded.case.name}_{spec.solver}", "Grid convergence", summary_table(study))
    report.image(files[2].read_bytes(), f"convergence_{loaded.case.name}_{spec.solver}",
                 "Each quantity against h, with its extrapolated value at h = 0 (dashed).")
    return spec.case, spec.overrides
