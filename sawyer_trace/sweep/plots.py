"""The sweep's figures: ``plots/<key>.png``, every metric that varies against each swept key."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from sawyer_trace.atomic import atomic_path
from sawyer_trace.sweep.results import csv_cell, is_number, plotted_metrics


def plot_metrics(folder: Path, rows: Sequence[dict], keys: Sequence[str]) -> list[str]:
    """``plots/<key>.png``: every metric that varies over the ok rows (per-joint breakdowns aside) against
    each swept key, one panel per metric. Matplotlib's Agg canvas on a figure of its own (no pyplot, no
    global backend switch)."""
    ok = [r for r in rows if r.get("ok")]
    metrics, _ = plotted_metrics(rows, keys)
    if not ok or not metrics or not keys:
        return []
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # a sweep that plots nothing never loads it
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    written = []
    for key in keys:
        xs = [r.get(key) for r in ok]
        numeric = all(is_number(x) for x in xs)
        labels = sorted({csv_cell(x) for x in xs}) if not numeric else []
        x: list = xs if numeric else [labels.index(csv_cell(v)) for v in xs]
        ncols = min(4, len(metrics))
        nrows = math.ceil(len(metrics) / ncols)
        height = 2.3 * nrows + 0.8
        fig = Figure(figsize=(3.2 * ncols, height))
        FigureCanvasAgg(fig)
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.5 / height, top=1 - 0.8 / height,
                            wspace=0.4, hspace=0.7)
        for i, metric in enumerate(metrics):
            ax = fig.add_subplot(nrows, ncols, i + 1)
            pairs = sorted((xi, r[metric]) for xi, r in zip(x, ok) if is_number(r.get(metric)))
            ax.plot([p[0] for p in pairs], [p[1] for p in pairs], "o", markersize=4)
            ax.set_title(metric, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.ticklabel_format(axis="y", useOffset=False)
            if numeric:
                ax.xaxis.set_major_locator(MaxNLocator(4))
            else:
                ax.set_xticks(range(len(labels)), labels)
        fig.suptitle(f"metrics against {key} ({len(ok)} ok variants)", fontsize=10)
        name = f"plots/{key}.png"
        with atomic_path(folder / name) as tmp:
            fig.savefig(tmp, format="png", dpi=72)
        written.append(name)
    return written
