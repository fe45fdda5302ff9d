"""Report section "Solvers compared": flipbench next to solvers of other families, same case.

For each case and resolution of the plan, every solver runs the case into
a real run folder (`runner.run_case`, so the peer goes through the same
loop and metrics as flipbench); the runs of one resolution are interleaved
(the solver order rotates from repeat to repeat) so that their cost ratios
share the machine's load. Errors against the case's references
(Martin & Moyce front and residual height) come from the validation code
(references.evaluate_references), raw and after the best time shift; cost
is wall seconds per simulated second, median over repeats, and its ratio
to flipbench C++ of the same repeat. interFoam joins when OpenFOAM is
installed, on the same grid, with the wall condition of the case.
"""

from __future__ import annotations

import math
import statistics
import tempfile
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from .. import runner
from ..cases import load_case
from ..references import dam_break, evaluate_references, openfoam
from ..references.errors import error_table
from ..run_folder import inspect
from ..solver_api import solver_problem
from ..timing import interleaved_order

FRONT, HEIGHT = "martin_moyce_1952_front", "martin_moyce_1952_height"


def _errors(table: pd.DataFrame) -> dict[str, float]:
    """Front / residual-height RMS, raw and shifted, from an error table."""
    out = {}
    for reference, label in ((FRONT, "front"), (HEIGHT, "height")):
        rows = table[table["reference"] == reference] if not table.empty else table
        first = rows.iloc[0] if len(rows) else None
        out[f"{label}_rms"] = float(first["rms"]) if first is not None else math.nan
        out[f"{label}_rms_shifted"] = float(first["rms_shifted"]) if first is not None else math.nan
    return out


def _interfoam(case) -> dict | None:
    """interFoam on the case's own grid (x cells) with the case's wall condition
    (openfoam.case_walls, which refuses what one 2D patch cannot express), or None when
    OpenFOAM is not installed."""
    try:
        openfoam.require_openfoam()
    except openfoam.OpenFoamMissing:
        return None
    with tempfile.TemporaryDirectory(prefix="flipbench-foam-") as folder:
        result = openfoam.run_openfoam(case, case.cells[0], Path(folder) / "case")
    series = result.series
    table = error_table(dam_break.martin_moyce_front(case, series) + dam_break.martin_moyce_height(case, series))
    sim = float(series["time"].max())
    return {"solver": f"interFoam {result.version}", "particles": math.nan, "cells": result.grid.cells,
            "volume_drift_max": math.nan, "wall_s_per_sim_s": result.wall_time_s / sim if sim > 0 else math.nan,
            "cost_vs_cpp": math.nan, **_errors(table)}


#: A |volume drift| above this in a compared run gets a note: its fronts and heights describe a
#: liquid that did not keep its volume.
VOLUME_NOTE_ABOVE = 0.05


def volume_notes(rows: list[dict]) -> list[str]:
    """One sentence per compared run whose liquid changed its volume by more than VOLUME_NOTE_ABOVE."""
    notes = []
    for row in rows:
        drift = row.get("volume_drift_max", math.nan)
        if math.isfinite(drift) and drift > VOLUME_NOTE_ABOVE:
            known = (" (SPlisHSPlasH's DFSPH with volume-map walls expands the liquid at short steps: "
                     "docs/peers.md, \"Open finding (volume)\")" if row["solver"] == "splishsplash" else "")
            notes.append(f"{row['solver']} on {row['case']} refine {row['refine']:g} changed its volume by up to "
                         f"{100 * drift:.1f} % in this run{known}: its front and height errors describe that "
                         f"liquid, not the method's.")
    return notes


def run_section(spec, case_path: Callable[[str], str], out: Path,
                log: Callable[[str], None]) -> tuple[list[dict], list[str]]:
    """All rows of the section and the solvers skipped (with why)."""
    rows, skipped = [], []
    solvers = []
    for name in spec.solvers:
        problem = solver_problem(name)
        if problem:
            skipped.append(f"{name}: {problem}")
        else:
            solvers.append(name)
    for scene in spec.cases:
        for refine in spec.refine:
            loaded = load_case(case_path(scene.case), [*scene.overrides, f"domain.refine={refine}"])
            case = loaded.case
            costs: dict[str, list[float]] = {s: [] for s in solvers}
            first: dict[str, dict] = {}
            for repeat in range(spec.repeats):
                for name in interleaved_order(solvers, repeat):
                    log(f"report:   solvers compared: {scene.label} refine {refine} {name} (repeat {repeat + 1})")
                    root = out / "runs" / f"{scene.label}_refine{refine:g}" / f"repeat{repeat + 1}"
                    result = runner.run_case(loaded, name, root, threads=spec.threads, overwrite=True)
                    if result.status != "completed":
                        raise RuntimeError(f"{name} on {scene.label} refine {refine}: {result.status} "
                                           f"({result.error})")
                    summary = result.summary
                    costs[name].append(summary["wall_time_s"] / summary["sim_time"])
                    if name not in first:
                        metrics = inspect(result.folder).metrics
                        first[name] = {"particles": int(metrics["particles"].iloc[0]),
                                       "volume_drift_max": float(metrics["volume_drift"].abs().max()),
                                       **_errors(evaluate_references(case, metrics, result.folder))}
            cpp = costs.get("cpp")
            for name in solvers:
                ratios = [a / b for a, b in zip(costs[name], cpp)] if cpp else []
                rows.append({"case": scene.label, "refine": refine, "cells": "x".join(map(str, case.cells)),
                             "solver": name, **first[name],
                             "wall_s_per_sim_s": statistics.median(costs[name]),
                             "cost_vs_cpp": statistics.median(ratios) if ratios else math.nan})
            if spec.openfoam:
                foam = _interfoam(case)
                if foam is None:
                    skipped.append("interFoam: OpenFOAM is not installed (apt-get install openfoam)")
                else:
                    rows.append({"case": scene.label, "refine": refine, **foam,
                                 "cells": foam["cells"]})
    return rows, sorted(set(skipped))
