"""Figures of robustness maps (matplotlib, imported only here).

Per axis: RMS e against the value, one line per archive, the diverged region of each archive
shaded in its colour and its diverged runs marked at the top. One chart of every archive's
bounded interval per axis. See docs/robustness.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


def _figure_name(axis: str) -> str:
    return "robustness-" + "".join(c if c.isalnum() else "-" for c in axis) + ".png"


def _finite(value: Any) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def axis_figure(result, axis: dict[str, Any], path: Path) -> Path:
    """RMS e against the axis value, one line per archive, diverged regions marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, plot = plt.subplots(figsize=(7.0, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    archives = list(dict.fromkeys(r["archive"] for r in result.runs))
    ceiling = max([r["rms_e"] for r in result.runs if r["axis"] == axis["name"]
                   and r["verdict"] == "bounded" and _finite(r["rms_e"]) and r["rms_e"] > 0]
                  or [1.0]) * 3.0
    for index, archive in enumerate(archives):
        colour = colours[index % len(colours)]
        rows = sorted((r for r in result.runs if r["archive"] == archive
                       and r["axis"] == axis["name"]), key=lambda r: r["value"])
        # the line breaks at diverged runs (nan), so an island stands alone
        shown = [r["rms_e"] if r["verdict"] == "bounded" and _finite(r["rms_e"]) and r["rms_e"] > 0
                 else math.nan for r in rows]
        plot.plot([r["value"] for r in rows], shown, "o-", ms=3, color=colour, label=archive)
        bad = [r["value"] for r in rows if r["verdict"] == "diverged"]
        plot.plot(bad, [ceiling] * len(bad), "x", color=colour, ms=6)
        boundary = result.boundary(archive, axis["name"])
        _shade(plot, boundary, axis, colour)
    if axis["geometric"]:
        plot.set_xscale("log")
    plot.set_yscale("log")
    plot.set_xlabel(axis["name"] + (" (factor)" if axis["kind"] == "scale" else
                                    " [s]" if axis["kind"] == "step" else ""))
    plot.set_ylabel("RMS e over the final window [rad]")
    plot.set_title(f"{axis['name']}: x = diverged, shaded = beyond the boundary")
    plot.grid(True, which="both", alpha=0.3)
    plot.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _shade(plot, boundary: dict[str, Any], axis: dict[str, Any], colour: str) -> None:
    """Shade the tested range outside an archive's bounded interval."""
    if not boundary["nominal_bounded"]:
        plot.axvspan(axis["low"], axis["high"], color=colour, alpha=0.08)
        return
    if boundary["lower_diverged"] is not None:
        plot.axvspan(axis["low"], boundary["lower"], color=colour, alpha=0.08)
    if boundary["upper_diverged"] is not None:
        plot.axvspan(boundary["upper"], axis["high"], color=colour, alpha=0.08)


def interval_figure(result, path: Path) -> Path:
    """Each archive's bounded interval per axis, as a fraction of the tested range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = result.config["axes"]
    archives = list(dict.fromkeys(r["archive"] for r in result.boundaries))
    figure, plots = plt.subplots(len(axes), 1, figsize=(7.5, 0.9 + 0.35 * len(archives) * len(axes)),
                                 squeeze=False)
    for plot, axis in zip(plots[:, 0], axes):
        for row_index, archive in enumerate(archives):
            row = result.boundary(archive, axis["name"])
            if row["nominal_bounded"]:
                plot.plot([row["lower"], row["upper"]], [row_index, row_index], lw=5,
                          color="tab:green", solid_capstyle="butt")
            plot.plot([row["nominal"]], [row_index], "k|", ms=10)
        plot.set_xlim(axis["low"], axis["high"])
        if axis["geometric"]:
            plot.set_xscale("log")
        plot.set_yticks(range(len(archives)), archives, fontsize=7)
        plot.set_ylim(-0.6, len(archives) - 0.4)
        plot.set_title(f"{axis['name']}: bounded interval (green), nominal (|)", fontsize=8)
        plot.tick_params(axis="x", which="both", labelsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def robustness_figures(result, out: Path) -> list[Path]:
    """Every figure of a map into ``out``: one per axis and the interval chart."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [axis_figure(result, axis, out / _figure_name(axis["name"]))
             for axis in result.config["axes"]]
    paths.append(interval_figure(result, out / "robustness-intervals.png"))
    return paths
