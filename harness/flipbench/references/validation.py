"""Validate one run folder against every reference that applies: table, JSON, plot.

    outcome = validate_run_folder(Path("runs/dam_break_2d/python"), case)
    outcome.passed   # every checks.references entry within its tolerance

Writes validation.json (the error table, the check results, interFoam's own
errors on the same references where a stored interFoam result exists) and
validation.png (the run against the data, Ritter and interFoam) into the run
folder. The numbers are those of references.registry, the same the run loop's
checks and the validation test tier use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import checks, output, provenance
from ..schema import Case
from . import (
    dam_break,
    data,
    evaluate_reference,
    evaluate_references,
    hydrostatic,
    judge_reference,
    openfoam,
    taylor_green,
)
from .errors import error_table

VALIDATION_JSON = "validation.json"
VALIDATION_PNG = "validation.png"


@dataclass
class Validation:
    folder: Path
    case: Case
    table: pd.DataFrame
    results: list[checks.CheckResult]
    openfoam_table: pd.DataFrame | None = None
    files: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """No reference check failed (not-evaluated ones are printed, as in checks.all_passed)."""
        return checks.all_passed(self.results)


def reference_results(case: Case, metrics: pd.DataFrame, folder: Path | None) -> list[checks.CheckResult]:
    """checks.references judged on one run (the tolerances of `case`)."""
    return [judge_reference(name, evaluate_reference(name, case, metrics, folder), spec)
            for name, spec in case.checks.references.items()]


def openfoam_errors(case: Case) -> pd.DataFrame | None:
    """interFoam's stored series for this case, measured against the same dam-break references."""
    series = openfoam.stored_series(case.name)
    if series is None:
        return None
    rows = (dam_break.martin_moyce_front(case, series) + dam_break.martin_moyce_height(case, series)
            + dam_break.ritter_front(case, series) + dam_break.lobovsky_levels(case, series))
    return error_table(rows)


def validate_run_folder(folder: Path, case: Case, metrics: pd.DataFrame | None = None) -> Validation:
    """Compare, judge, and write validation.json + validation.png into `folder`."""
    metrics = pd.read_csv(folder / "metrics.csv") if metrics is None else metrics
    table = evaluate_references(case, metrics, folder)
    foam = openfoam.stored_series(case.name)
    if foam is not None:
        table = pd.concat([table, error_table(dam_break.interfoam_rows(case, metrics, foam))], ignore_index=True)
    outcome = Validation(folder, case, table, reference_results(case, metrics, folder), openfoam_errors(case))
    png = folder / VALIDATION_PNG
    if plot_validation(png, case, metrics, folder):
        outcome.files.append(png)
    json_path = folder / VALIDATION_JSON
    output.write_json(json_path, {
        "case": case.name,
        "run_folder": str(folder),
        "passed": outcome.passed,
        "checks": [r.as_dict() for r in outcome.results],
        "errors": table.to_dict(orient="records"),
        "openfoam_errors": None if outcome.openfoam_table is None else outcome.openfoam_table.to_dict(orient="records"),
        "plot": png.name if png in outcome.files else None,
        "time_shift": None,  # none is applied to the judged errors; best_shift per row is reported only
        "created": provenance.timestamp(),
        "git": provenance.git_info(),
    })
    outcome.files.insert(0, json_path)
    return outcome


# --------------------------------------------------------------------------- plots


def _dam_panels(axes, case: Case, metrics: pd.DataFrame) -> None:
    """Front and residual height: the run, interFoam, and (without obstacles) M&M and Ritter."""
    scales = dam_break.column_scales(case)
    foam = openfoam.stored_series(case.name)
    front_ax, height_ax = axes
    T = scales.front_T(metrics["time"])
    front_ax.plot(T, metrics["front_x"] / scales.a, label="this run")
    if "front_x_particles" in metrics and metrics["front_x_particles"].notna().any():
        front_ax.plot(T, metrics["front_x_particles"] / scales.a, ":", label="this run, from particle bins")
    height_ax.plot(scales.tau(metrics["time"]), metrics["column_height"] / scales.height, label="this run")
    if dam_break.is_martin_moyce_column(case):
        mm = data.martin_moyce_front()
        front_ax.plot(mm["T"], mm["Z"], "ko", label="Martin & Moyce 1952")
        ritter_T = np.linspace(0, (scales.tank_length / scales.a - 1) / 2, 20)
        front_ax.plot(ritter_T, dam_break.ritter_curve(ritter_T), "k--", label="Ritter Z = 1 + 2T")
        mh = data.martin_moyce_height()
        height_ax.plot(mh["tau"], mh["H"], "ko", label="Martin & Moyce 1952")
    if foam is not None:
        front_ax.plot(scales.front_T(foam["time"]), foam["front_x"] / scales.a, "g-.", label="interFoam")
        height_ax.plot(scales.tau(foam["time"]), foam["column_height"] / scales.height, "g-.", label="interFoam")
    front_ax.axhline(scales.tank_length / scales.a, color="0.6", lw=0.8)
    front_ax.set(xlabel="T = n t sqrt(g/a)", ylabel="Z = x_front / a", title="surge front")
    height_ax.set(xlabel="tau = t sqrt(g/a)", ylabel="H = h / (n^2 a)", title="residual column height",
                  xlim=(0, max(float(scales.tau(metrics["time"]).max()) * 1.05, 0.1)))


def _lobovsky_panels(axes, case: Case, metrics: pd.DataFrame) -> None:
    from ..metrics import gauge_column

    scales = dam_break.dam_scales(case)
    table = data.lobovsky_levels()
    foam = openfoam.stored_series(case.name)
    T = scales.lobovsky_T(metrics["time"])
    for ax, (x, column) in zip(axes, dam_break.lobovsky_gauges(case)):
        ax.plot(T, metrics[gauge_column(x)] / scales.height, label="this run")
        ax.plot(table["T"], table[column], "k.", ms=2, label=f"Lobovsky 2014 ({column})")
        if foam is not None and gauge_column(x) in foam:
            ax.plot(scales.lobovsky_T(foam["time"]), foam[gauge_column(x)] / scales.height, "g-.",
                    label="interFoam")
        ax.set(xlabel="T = t sqrt(g/H)", ylabel="h / H", title=f"gauge x = {x:g} m", xlim=(0, float(T.max())))


def _taylor_green_panel(ax, case: Case, metrics: pd.DataFrame) -> None:
    t = metrics["time"].to_numpy(float)
    ax.plot(t, taylor_green.run_energy_ratio(metrics), label=f"this run ({case.transfer.scheme})")
    ax.plot(t, taylor_green.analytic_energy_ratio(case, t), "k--", label="exp(-4 nu t)")
    try:
        jax = taylor_green.jaxcfd_energy_curve(case.name)
        ax.plot(jax["time"], jax["energy_ratio"], "g-.", label="jax-cfd (periodic)")
    except data.ReferenceDataMissing:
        pass
    ax.set(xlabel="t [s]", ylabel="E(t) / E(0)", title="Taylor-Green kinetic energy")


def _hydrostatic_panel(ax, case: Case, folder: Path) -> bool:
    grid = hydrostatic.last_grid_file(folder)
    if grid is None:
        return False
    fields, _, _ = output.read_image_vti(grid)
    fluid = fields["cell_type"] == 1
    h = case.cell_size
    wet = fluid.any(axis=(0, 2))
    y = (np.arange(fluid.shape[1]) + 0.5) * h
    p_sum = np.where(fluid, fields["pressure"], 0.0).sum(axis=(0, 2))
    ax.plot(p_sum[wet] / fluid.sum(axis=(0, 2))[wet], y[wet], "o", label="this run (row mean over fluid cells)")
    top = (hydrostatic.floor_columns(fields["cell_type"]).max() + 0.5) * h
    ax.plot(case.physics.density * abs(case.physics.gravity[1]) * (top - y[y < top]), y[y < top], "k--",
            label="rho0 |g| depth (p = 0 at the first air cell centre)")
    ax.set(xlabel="p [Pa]", ylabel="y [m]", title="hydrostatic pressure, final time")
    return True


def plot_validation(path: Path, case: Case, metrics: pd.DataFrame, folder: Path) -> bool:
    """The comparison plot of this case's references; False when none applies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = []
    if dam_break.is_martin_moyce_column(case) or (dam_break.column_scales(case) is not None
                                                  and openfoam.stored_series(case.name) is not None
                                                  and not dam_break.lobovsky_gauges(case)):
        panels.append(("dam", 2))
    if dam_break.dam_scales(case) is not None and dam_break.lobovsky_gauges(case):
        panels.append(("lobovsky", len(dam_break.lobovsky_gauges(case))))
    if taylor_green.is_taylor_green(case):
        panels.append(("tg", 1))
    if "hydrostatic_pressure" in case.checks.references and hydrostatic.last_grid_file(folder):
        panels.append(("hydro", 1))
    count = sum(n for _, n in panels)
    if count == 0:
        return False
    fig, axes = plt.subplots(1, count, figsize=(5 * count, 4), squeeze=False)
    axes = list(axes[0])
    draw = {"dam": lambda ax: _dam_panels(ax, case, metrics),
            "lobovsky": lambda ax: _lobovsky_panels(ax, case, metrics),
            "tg": lambda ax: _taylor_green_panel(ax[0], case, metrics),
            "hydro": lambda ax: _hydrostatic_panel(ax[0], case, folder)}
    for kind, n in panels:
        mine, axes = axes[:n], axes[n:]
        draw[kind](mine)
        for ax in mine:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(f"{case.name}: {folder.parent.name}/{folder.name}" if folder.parent.name else case.name)
    fig.tight_layout()
    with output.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return True
