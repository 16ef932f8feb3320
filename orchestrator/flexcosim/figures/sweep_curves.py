"""Curves of a two-parameter grid sweep: one measure against one parameter, a line per value
of the other (matplotlib, imported only here).

The observer's noise trade-off (docs/robustness.md#the-observers-noise-trade-off) is such a
grid: ``--vary controller.delta=... --vary sensor.noise_std=... --grid N`` draws the tracking
error and the control's total variation against the noise level, one line per observer time
scale. The line parameter is the first ``--vary``, the abscissa the second.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

#: Most lines in one panel: a sweep with more values of its first parameter is not a grid of
#: curves (a random sample), and gets no curve figure.
MAX_LINES = 8

#: The measures drawn, one panel each: (column, y label).
CURVE_MEASURES = (("rms_error", "RMS tracking error after transient [rad]"),
                  ("total_variation_rate", "total variation of u per second [N.m/s]"))


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def curve_groups(runs: list[dict[str, Any]], line: str, along: str
                 ) -> dict[float, list[dict[str, Any]]] | None:
    """The converged runs by value of ``line``, each sorted along ``along`` (a value with
    fewer than two converged runs has no line); None when the sweep is not a grid of a few
    lines or no line is left."""
    values = sorted({r[line] for r in runs if _number(r.get(line))})
    if not 2 <= len(values) <= MAX_LINES:
        return None
    groups = {v: sorted((r for r in runs if r[line] == v and r["status"] == "ok"
                         and _number(r.get(along))), key=lambda r: r[along]) for v in values}
    groups = {v: rows for v, rows in groups.items() if len(rows) >= 2}
    return groups or None


def curves_figure(result, out: Path) -> Path | None:
    """``sweep-curves.png`` of a sweep over exactly two numeric parameters on a grid, else
    None. Symmetric-log abscissa when it spans decades from 0 (noise 0, 1e-4, ... 1e-2)."""
    varied = list(result.varied)
    if len(varied) != 2:
        return None
    line, along = varied
    groups = curve_groups(result.runs, line, along)
    if groups is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    measures = [m for m in CURVE_MEASURES if any(_number(r.get(m[0])) for r in result.runs)]
    figure, panels = plt.subplots(1, len(measures), figsize=(5.5 * len(measures), 4.2),
                                  squeeze=False)
    for panel, (column, label) in zip(panels[0], measures):
        for value, rows in groups.items():
            panel.plot([r[along] for r in rows], [r[column] for r in rows], "o-", ms=4,
                       label=f"{line} = {value:g}")
        _abscissa(panel, [r[along] for rows in groups.values() for r in rows])
        panel.set_yscale("log")
        panel.set(xlabel=along, ylabel=label)
        panel.grid(alpha=0.3, which="both")
        panel.legend(fontsize=8)
    figure.suptitle(f"Sweep: {len(result.runs)} runs, a line per {line}", fontsize=10)
    figure.tight_layout()
    path = Path(out) / "sweep-curves.png"
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _abscissa(panel, values: list[float]) -> None:
    positive = sorted(v for v in values if v > 0)
    if positive and min(values) >= 0 and positive[-1] >= 100 * positive[0]:
        if min(values) == 0:
            panel.set_xscale("symlog", linthresh=positive[0])
        else:
            panel.set_xscale("log")
