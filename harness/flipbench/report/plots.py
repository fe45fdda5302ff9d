"""matplotlib (Agg) figure helpers shared by the report sections."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # reports run headless, in CI and on Dask workers

import matplotlib.pyplot as plt
import numpy as np

#: One colour per density-correction mode, the same in every figure.
MODE_COLOURS = {"off": "#7f7f7f", "always": "#d62728", "adaptive": "#1f77b4", "adaptive local": "#2ca02c"}


def subplots(count: int, columns: int = 2, size: tuple[float, float] = (5.2, 3.6)):
    """A figure with `count` axes in rows of `columns`; unused axes are hidden."""
    columns = max(1, min(columns, count))
    rows = max(1, math.ceil(count / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(size[0] * columns, size[1] * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[count:]:
        ax.set_visible(False)
    return fig, flat[:count]


def histogram_steps(ax, edges: np.ndarray, counts: np.ndarray, label: str, colour: str | None) -> None:
    """Fraction of fluid cells per unit rho/rho0 (bins above 2 are wider), as a step line.

    Dividing by the bin width keeps the wide upper bins from looking taller
    than they are; the open last bin is drawn 1 wide.
    """
    edges = np.array(edges, dtype=np.float64)
    if not math.isfinite(edges[-1]):
        edges[-1] = edges[-2] + 1.0
    total = counts.sum()
    fraction = counts / total if total else counts.astype(np.float64)
    ax.stairs(fraction / np.diff(edges), edges, label=label, color=colour, linewidth=1.4)


def plain_log_axis(axis) -> None:
    """A log axis labelled 0.1, 1, 10 instead of 10^-1 ..., minor ticks unlabelled (they would overlap)."""
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    axis.set_major_formatter(FormatStrFormatter("%g"))
    axis.set_minor_formatter(NullFormatter())


def mode_colour(mode: str) -> str | None:
    return MODE_COLOURS.get(mode)


def occupied_upper_edge(edges: np.ndarray, counts: np.ndarray) -> float:
    """Upper edge of the last non-empty bin (the open last bin drawn 1 wide), for axis limits."""
    occupied = np.flatnonzero(counts)
    if occupied.size == 0:
        return float(edges[1])
    i = int(occupied[-1])
    return float(edges[i + 1]) if math.isfinite(edges[i + 1]) else float(edges[i]) + 1.0
