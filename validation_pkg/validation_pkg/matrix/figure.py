"""matrix.png: scenarios down, metrics across, each cell coloured by its target."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from common_pkg.output_files import atomic_path
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (after the backend is chosen)
from validation_pkg.matrix.table import Cell, format_value, METRICS  # noqa: E402

PASS_RGB = (0.55, 0.82, 0.55)
FAIL_RGB = (0.93, 0.45, 0.42)
NEUTRAL_RGB = (0.88, 0.88, 0.88)


def write_matrix_figure(path: Path, cells: Sequence[Cell], title: str) -> Path:
    """Write the figure: one row per scenario and method, one column per metric."""
    rows, cols = len(cells), len(METRICS)
    fig_w = 1.9 + 1.05 * cols
    fig_h = 1.0 + 0.36 * max(rows, 1)
    fig, ax = plt.subplots(figsize=(fig_w, fig_h), dpi=110)
    colours = []
    for c in cells:
        verdicts = c.verdicts()
        colours.append([PASS_RGB if verdicts[m.key] else
                        NEUTRAL_RGB if verdicts[m.key] is None else FAIL_RGB
                        for m in METRICS])
    if rows:
        ax.imshow(colours, aspect='auto', interpolation='nearest')
    for i, c in enumerate(cells):
        for j, m in enumerate(METRICS):
            value = c.values.get(m.key, math.nan)
            text = 'error' if c.error else format_value(m, value)
            ax.text(j, i, text, ha='center', va='center', fontsize=8)
    ax.set_xticks(range(cols))
    ax.set_xticklabels([f'{m.label}\n{m.target or "(no target)"}' for m in METRICS],
                       fontsize=7)
    ax.xaxis.tick_top()
    ax.set_yticks(range(rows))
    ax.set_yticklabels([f'{c.scenario} · {c.method}' for c in cells], fontsize=8)
    ax.set_xticks([x - 0.5 for x in range(1, cols)], minor=True)
    ax.set_yticks([y - 0.5 for y in range(1, rows)], minor=True)
    ax.grid(which='minor', color='white', linewidth=1.5)
    ax.tick_params(which='minor', length=0)
    ax.set_title(title, fontsize=9, pad=28)
    fig.tight_layout()
    with atomic_path(path) as partial:   # a kill mid-way leaves no half PNG
        fig.savefig(partial)
    plt.close(fig)
    return path
